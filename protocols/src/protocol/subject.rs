//! What a protocol needs to know about the subject in the machine: [`SubjectSetup`].

use serde::{Deserialize, Serialize};

use super::capture::{NeutralCapture, RomCapture};
use super::error::{ProtocolError, finite};
use super::limits::{FLEXION_SIGN, MAX_ANGLE_SPAN_DEG, MIN_ROM_SPAN_DEG};

/// The subject's set-up, captured in idle mode before the measuring protocols (paper sect. 2.2).
/// Keys of refused values are prefixed `subject.`.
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
        let key = "subject.length_b_deg";
        if self.length_b_deg.is_nan() {
            return Err(ProtocolError::invalid(
                key,
                "none",
                "moving B to the subject's length needs its angle B: give --length-b-deg",
            ));
        }
        finite(key, self.length_b_deg)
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
        let key = "subject.neutral_angle_a_deg";
        let v = self.neutral_angle_a_deg.ok_or_else(|| {
            ProtocolError::invalid(
                key,
                "none",
                format!("{protocol} needs it: capture neutral first"),
            )
        })?;
        finite(key, v)
    }

    /// The flexion extreme of the ROM, required by `protocol`: at least [`MIN_ROM_SPAN_DEG`] in
    /// the flexion direction from neutral.
    pub(crate) fn rom_flexion_deg(&self, protocol: &str) -> Result<f64, ProtocolError> {
        let key = "subject.rom_flexion_angle_a_deg";
        let neutral = self.neutral_deg(protocol)?;
        let v = self.rom_flexion_angle_a_deg.ok_or_else(|| {
            ProtocolError::invalid(
                key,
                "none",
                format!("{protocol} needs it: run the ROM test first"),
            )
        })?;
        let span = (finite(key, v)? - neutral) * FLEXION_SIGN;
        if span < MIN_ROM_SPAN_DEG {
            return Err(ProtocolError::invalid(
                key,
                v,
                format!(
                    "must lie at least {MIN_ROM_SPAN_DEG} deg from neutral ({neutral}) in flexion"
                ),
            ));
        }
        if span > MAX_ANGLE_SPAN_DEG {
            return Err(ProtocolError::invalid(
                key,
                v,
                format!("must lie within {MAX_ANGLE_SPAN_DEG} deg of neutral ({neutral})"),
            ));
        }
        Ok(v)
    }

    /// The extension extreme of the ROM (neutral when the ROM test recorded none beyond it).
    pub(crate) fn rom_extension_deg(&self, protocol: &str) -> Result<f64, ProtocolError> {
        let key = "subject.rom_extension_angle_a_deg";
        let neutral = self.neutral_deg(protocol)?;
        match self.rom_extension_angle_a_deg {
            None => Ok(neutral),
            Some(v) => {
                let span = (neutral - finite(key, v)?) * FLEXION_SIGN;
                if !(0.0..=MAX_ANGLE_SPAN_DEG).contains(&span) {
                    return Err(ProtocolError::invalid(
                        key,
                        v,
                        format!(
                            "must lie on the extension side of neutral ({neutral}), within {MAX_ANGLE_SPAN_DEG} deg"
                        ),
                    ));
                }
                Ok(v)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::Sample;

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
