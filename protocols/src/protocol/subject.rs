//! What a protocol needs to know about the subject in the machine: [`SubjectSetup`].

use serde::{Deserialize, Serialize};

use super::capture::{NeutralCapture, RomCapture};
use super::error::{ProtocolError, SubjectField};
use super::limits::{FLEXION_SIGN, MAX_ANGLE_SPAN_DEG, MIN_ROM_SPAN_DEG};

/// The subject's set-up, captured in idle mode before the measuring protocols (paper sect. 2.2).
/// A refused value is named by its [`SubjectField`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubjectSetup {
    /// Angle of A in the subject's neutral posture (marked by the operator), deg; `None` before
    /// the neutral capture.
    pub neutral_angle_a_deg: Option<f64>,
    /// The flexion extreme of angle A reached in the ROM test, deg; `None` before the ROM test.
    pub rom_flexion_angle_a_deg: Option<f64>,
    /// The extension extreme of angle A reached in the ROM test, deg; `None` before the ROM test.
    pub rom_extension_angle_a_deg: Option<f64>,
    /// Angle of B that fits the subject's body length, deg.
    pub length_b_deg: f64,
}

impl SubjectSetup {
    /// The set-up from the idle-mode captures (what was not captured stays `None`).
    pub fn from_captures(neutral: &NeutralCapture, rom: &RomCapture, length_b_deg: f64) -> Self {
        SubjectSetup {
            neutral_angle_a_deg: neutral.marked_deg(),
            rom_flexion_angle_a_deg: rom.flexion_extreme_deg(),
            rom_extension_angle_a_deg: rom.extension_extreme_deg(),
            length_b_deg,
        }
    }

    /// The angle of B for the subject's length, for a protocol that moves B to it (the length
    /// set-up, a length curve): NaN (not given) is refused.
    pub(crate) fn length_b_deg(&self) -> Result<f64, ProtocolError> {
        let v = self.length_b_deg;
        if v.is_nan() {
            return Err(ProtocolError::subject(
                SubjectField::LengthB,
                None,
                "moving B to the subject's length needs it",
            ));
        }
        finite_field(SubjectField::LengthB, v)
    }

    /// The angle of B for the subject's length where B only holds (NaN when not given): the
    /// fallback of [`super::axis_b::AxisB`] when no angle of B is known.
    pub(crate) fn length_b_deg_if_given(&self, curve: bool) -> Result<f64, ProtocolError> {
        if curve {
            self.length_b_deg()
        } else if self.length_b_deg.is_nan() {
            Ok(f64::NAN)
        } else {
            self.length_b_deg()
        }
    }

    /// The neutral angle of A, required by `protocol`.
    pub(crate) fn neutral_deg(&self, protocol: &str) -> Result<f64, ProtocolError> {
        let v = self.neutral_angle_a_deg.ok_or_else(|| {
            ProtocolError::subject(SubjectField::Neutral, None, format!("{protocol} needs it"))
        })?;
        finite_field(SubjectField::Neutral, v)
    }

    /// The flexion extreme of the ROM, required by `protocol`: at least [`MIN_ROM_SPAN_DEG`] in
    /// the flexion direction from neutral.
    pub(crate) fn rom_flexion_deg(&self, protocol: &str) -> Result<f64, ProtocolError> {
        let field = SubjectField::RomFlexion;
        let neutral = self.neutral_deg(protocol)?;
        let v = self
            .rom_flexion_angle_a_deg
            .ok_or_else(|| ProtocolError::subject(field, None, format!("{protocol} needs it")))?;
        let span = (finite_field(field, v)? - neutral) * FLEXION_SIGN;
        if span < MIN_ROM_SPAN_DEG {
            return Err(ProtocolError::subject(
                field,
                Some(v),
                if span > 0.0 {
                    format!(
                        "only {span:.1} deg into flexion from neutral {neutral:.1}, {MIN_ROM_SPAN_DEG} needed"
                    )
                } else {
                    format!(
                        "{:.1} deg on the extension side of neutral {neutral:.1}, must be {MIN_ROM_SPAN_DEG} into flexion",
                        -span
                    )
                },
            ));
        }
        if span > MAX_ANGLE_SPAN_DEG {
            return Err(ProtocolError::subject(
                field,
                Some(v),
                format!(
                    "{span:.1} deg from neutral {neutral:.1}, beyond the machine's {MAX_ANGLE_SPAN_DEG}"
                ),
            ));
        }
        Ok(v)
    }

    /// The extension extreme of the ROM (neutral when the ROM test recorded none beyond it).
    pub(crate) fn rom_extension_deg(&self, protocol: &str) -> Result<f64, ProtocolError> {
        let field = SubjectField::RomExtension;
        let neutral = self.neutral_deg(protocol)?;
        match self.rom_extension_angle_a_deg {
            None => Ok(neutral),
            Some(v) => {
                let span = (neutral - finite_field(field, v)?) * FLEXION_SIGN;
                if !(0.0..=MAX_ANGLE_SPAN_DEG).contains(&span) {
                    return Err(ProtocolError::subject(
                        field,
                        Some(v),
                        format!(
                            "must lie on the extension side of neutral {neutral:.1}, within {MAX_ANGLE_SPAN_DEG} deg"
                        ),
                    ));
                }
                Ok(v)
            }
        }
    }
}

/// `value` of `field` is finite.
fn finite_field(field: SubjectField, value: f64) -> Result<f64, ProtocolError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ProtocolError::subject(
            field,
            Some(value),
            "not a number of degrees",
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::Sample;

    /// A refused set-up reads in the operator's words: what, the value, the bound, where to set
    /// it (the UI's Setup screen and the `tbm run` option), never the set-up's internal key.
    #[test]
    fn refusals_say_what_and_where_not_the_key() {
        let tiny = SubjectSetup {
            neutral_angle_a_deg: Some(-50.84),
            rom_flexion_angle_a_deg: Some(-50.74),
            rom_extension_angle_a_deg: None,
            length_b_deg: f64::NAN,
        };
        let e = tiny.rom_flexion_deg("cyclic_flexion").unwrap_err();
        assert_eq!(e.key(), Some("subject.rom_flexion_angle_a_deg"));
        assert_eq!(
            e.to_string(),
            "ROM flexion extreme -50.7 deg: only 0.1 deg into flexion from neutral -50.8, 2 \
             needed; record the ROM in idle (Setup: B, move, E) or give --rom-flexion-deg"
        );
        let wrong_side = SubjectSetup {
            rom_flexion_angle_a_deg: Some(-53.0),
            ..tiny
        };
        assert_eq!(
            wrong_side
                .rom_flexion_deg("cyclic_flexion")
                .unwrap_err()
                .to_string(),
            "ROM flexion extreme -53.0 deg: 2.2 deg on the extension side of neutral -50.8, \
             must be 2 into flexion; record the ROM in idle (Setup: B, move, E) or give \
             --rom-flexion-deg"
        );
        let none = SubjectSetup {
            neutral_angle_a_deg: None,
            ..tiny
        };
        assert_eq!(
            none.rom_flexion_deg("cyclic_flexion")
                .unwrap_err()
                .to_string(),
            "neutral angle A not set: cyclic_flexion needs it; mark it in idle (Setup: N) or give \
             --neutral-deg"
        );
        assert_eq!(
            tiny.length_b_deg().unwrap_err().to_string(),
            "angle B for the subject's length not set: moving B to the subject's length needs \
             it; type B's target for the subject's length (Setup: G) or give --length-b-deg"
        );
        let nan = SubjectSetup {
            neutral_angle_a_deg: Some(f64::NAN),
            ..tiny
        };
        assert_eq!(
            nan.neutral_deg("x").unwrap_err().to_string(),
            "neutral angle A NaN deg: not a number of degrees; mark it in idle (Setup: N) or give \
             --neutral-deg"
        );
        for e in [
            tiny.rom_flexion_deg("x").unwrap_err(),
            none.neutral_deg("x").unwrap_err(),
            tiny.length_b_deg().unwrap_err(),
        ] {
            assert!(!e.to_string().contains("subject."), "{e}");
            // The operator's reply carries at most 191 bytes (`ipc::Text`); the remedy is last.
            assert!(
                e.to_string().len() <= 180,
                "{} bytes: {e}",
                e.to_string().len()
            );
        }
    }

    #[test]
    fn captures_make_a_setup_the_cyclic_flexion_accepts() {
        let (mut n, mut r) = (NeutralCapture::new(), RomCapture::new());
        let empty = SubjectSetup::from_captures(&n, &r, 2.0);
        assert!(empty.neutral_deg("x").is_err());
        assert!(empty.length_b_deg().is_ok());
        for a in [-50.0, -55.0, -20.0, -12.0, -48.0] {
            let s = Sample {
                angle_a_deg: Some(a),
                ..Sample::default()
            };
            n.observe(&s);
            r.observe(&s);
            if a == -50.0 {
                n.mark();
            }
        }
        let setup = SubjectSetup::from_captures(&n, &r, 2.0);
        assert_eq!(setup.neutral_angle_a_deg, Some(-50.0));
        assert_eq!(setup.rom_flexion_deg("x"), Ok(-12.0));
        assert_eq!(setup.rom_extension_deg("x"), Ok(-55.0));
        let spec =
            crate::protocol::ProtocolSpec::from_toml("protocol = \"cyclic_flexion\"").unwrap();
        assert!(spec.build(&setup).is_ok());
    }
}
