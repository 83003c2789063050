//! [`ProtocolSpec`]: a protocol's TOML description, with the paper's defaults, validated, and
//! built against the subject into a running [`Protocol`].
//!
//! ```toml
//! protocol = "cyclic_flexion"   # idle | length_setup | static_hold | cyclic_flexion | torque_ramp
//! velocity_deg_s = 10.0
//! amplitude_pct = 80.0
//! repetitions = 20
//!
//! [motor_b]
//! mode = "curve"                # hold | curve
//! points = [[0.0, 0.0], [30.0, 4.0]]
//! ```
//! Every key is optional (the default is used) and an unknown key is refused.

use serde::{Deserialize, Serialize};

use super::Protocol;
use super::cyclic::{CyclicFlexion, CyclicFlexionParams};
use super::error::ProtocolError;
use super::hold::{StaticHold, StaticHoldParams};
use super::idle::{Idle, IdleParams};
use super::length_setup::{LengthSetup, LengthSetupParams};
use super::ramp::{TorqueRamp, TorqueRampParams};
use super::subject::SubjectSetup;

/// One protocol and its parameters (TOML key `protocol` names it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "protocol", rename_all = "snake_case")]
pub enum ProtocolSpec {
    /// No force on A: the investigator moves the table (neutral and ROM capture).
    Idle(IdleParams),
    /// Motor B to the subject's length (PP), A idle.
    LengthSetup(LengthSetupParams),
    /// Hold an angle of A for repetitions with rests.
    StaticHold(StaticHoldParams),
    /// Constant-velocity flexion-extension cycles.
    CyclicFlexion(CyclicFlexionParams),
    /// The paper's simulation protocol: settle, torque ramp, release.
    TorqueRamp(TorqueRampParams),
}

impl ProtocolSpec {
    /// Every protocol with its default parameters.
    pub fn all_defaults() -> [ProtocolSpec; 5] {
        [
            ProtocolSpec::Idle(IdleParams::default()),
            ProtocolSpec::LengthSetup(LengthSetupParams::default()),
            ProtocolSpec::StaticHold(StaticHoldParams::default()),
            ProtocolSpec::CyclicFlexion(CyclicFlexionParams::default()),
            ProtocolSpec::TorqueRamp(TorqueRampParams::default()),
        ]
    }

    /// The TOML name of the protocol.
    pub fn name(&self) -> &'static str {
        match self {
            ProtocolSpec::Idle(_) => "idle",
            ProtocolSpec::LengthSetup(_) => "length_setup",
            ProtocolSpec::StaticHold(_) => "static_hold",
            ProtocolSpec::CyclicFlexion(_) => "cyclic_flexion",
            ProtocolSpec::TorqueRamp(_) => "torque_ramp",
        }
    }

    /// Parse a protocol file and check every value that does not depend on the subject.
    pub fn from_toml(text: &str) -> Result<Self, ProtocolError> {
        let spec: ProtocolSpec =
            toml::from_str(text).map_err(|e| ProtocolError::Parse(e.to_string()))?;
        spec.validate()?;
        Ok(spec)
    }

    /// The protocol as a TOML file (every key written out).
    pub fn to_toml(&self) -> Result<String, ProtocolError> {
        toml::to_string(self).map_err(|e| ProtocolError::Parse(e.to_string()))
    }

    /// Check every value that does not depend on the subject.
    pub fn validate(&self) -> Result<(), ProtocolError> {
        match self {
            ProtocolSpec::Idle(p) => p.validate(),
            ProtocolSpec::LengthSetup(p) => p.validate(),
            ProtocolSpec::StaticHold(p) => {
                p.validate()?;
                p.motor_b.curve("static_hold.motor_b.points").map(drop)
            }
            ProtocolSpec::CyclicFlexion(p) => p.validate().map(drop),
            ProtocolSpec::TorqueRamp(p) => {
                p.validate()?;
                p.motor_b.curve("torque_ramp.motor_b.points").map(drop)
            }
        }
    }

    /// The angle of A the protocol moves to against `subject`, deg: a cyclic flexion's flexion
    /// amplitude (its percent of the ROM from neutral), a static hold's angle; `None` for the
    /// others, or where the set-up does not fit (the start says why).
    pub fn target_angle_a_deg(&self, subject: &SubjectSetup) -> Option<f64> {
        match self {
            ProtocolSpec::CyclicFlexion(p) => CyclicFlexion::new(p, subject)
                .ok()
                .map(|c| c.flexion_angle_deg()),
            ProtocolSpec::StaticHold(p) => p.angle_a_deg,
            ProtocolSpec::Idle(_) | ProtocolSpec::LengthSetup(_) | ProtocolSpec::TorqueRamp(_) => {
                None
            }
        }
    }

    /// Check everything against the subject and start the protocol (its first
    /// [`Protocol::step`] is its start).
    pub fn build(&self, subject: &SubjectSetup) -> Result<Box<dyn Protocol>, ProtocolError> {
        Ok(match self {
            ProtocolSpec::Idle(p) => Box::new(Idle::new(p, subject)?),
            ProtocolSpec::LengthSetup(p) => Box::new(LengthSetup::new(p, subject)?),
            ProtocolSpec::StaticHold(p) => Box::new(StaticHold::new(p, subject)?),
            ProtocolSpec::CyclicFlexion(p) => Box::new(CyclicFlexion::new(p, subject)?),
            ProtocolSpec::TorqueRamp(p) => Box::new(TorqueRamp::new(p, subject)?),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::curve::MotorBMode;
    use super::super::harness::subject;
    use super::*;

    #[test]
    fn defaults_round_trip_through_toml() {
        for spec in ProtocolSpec::all_defaults() {
            let text = spec.to_toml().unwrap();
            assert!(
                text.contains(&format!("protocol = \"{}\"", spec.name())),
                "{text}"
            );
            assert_eq!(ProtocolSpec::from_toml(&text).unwrap(), spec, "{text}");
            // and the bare name gives the same defaults
            let bare =
                ProtocolSpec::from_toml(&format!("protocol = \"{}\"\n", spec.name())).unwrap();
            assert_eq!(bare, spec);
            spec.build(&subject()).unwrap();
        }
    }

    #[test]
    fn paper_defaults() {
        let ProtocolSpec::CyclicFlexion(c) =
            ProtocolSpec::from_toml("protocol = \"cyclic_flexion\"").unwrap()
        else {
            panic!()
        };
        assert_eq!(
            (c.velocity_deg_s, c.amplitude_pct, c.repetitions),
            (10.0, 80.0, 20)
        );
        let ProtocolSpec::TorqueRamp(r) =
            ProtocolSpec::from_toml("protocol = \"torque_ramp\"").unwrap()
        else {
            panic!()
        };
        assert_eq!((r.settle_s, r.rate_nm_s, r.peak_nm), (2.0, 6.0, 30.0));
    }

    #[test]
    fn a_curve_round_trips() {
        let text = "protocol = \"cyclic_flexion\"\nrepetitions = 3\n\n[motor_b]\nmode = \"curve\"\npoints = [[0.0, 0.0], [30.0, 4.0]]\n";
        let spec = ProtocolSpec::from_toml(text).unwrap();
        let ProtocolSpec::CyclicFlexion(c) = &spec else {
            panic!()
        };
        assert_eq!(
            c.motor_b,
            MotorBMode::Curve {
                points: vec![[0.0, 0.0], [30.0, 4.0]]
            }
        );
        assert_eq!(
            ProtocolSpec::from_toml(&spec.to_toml().unwrap()).unwrap(),
            spec
        );
    }

    #[test]
    fn the_target_angle_is_the_amplitude_of_the_rom_or_the_hold_angle() {
        let subject = SubjectSetup {
            neutral_angle_a_deg: Some(-50.0),
            rom_flexion_angle_a_deg: Some(-20.0),
            rom_extension_angle_a_deg: None,
            length_b_deg: f64::NAN,
        };
        // The paper's 80 % of the ROM from neutral (sect. 2.2): -50 + 0.8 * 30.
        let cyclic = ProtocolSpec::CyclicFlexion(CyclicFlexionParams::default());
        let t = cyclic.target_angle_a_deg(&subject).unwrap();
        assert!((t - -26.0).abs() < 1e-9, "{t}");
        let no_rom = SubjectSetup {
            rom_flexion_angle_a_deg: None,
            ..subject
        };
        assert_eq!(cyclic.target_angle_a_deg(&no_rom), None);
        let ramp = ProtocolSpec::TorqueRamp(TorqueRampParams::default());
        assert_eq!(ramp.target_angle_a_deg(&subject), None);
    }

    #[test]
    fn refuses_unknown_keys_and_protocols() {
        for text in [
            "protocol = \"cyclic_flexion\"\nvelocity = 10.0\n",
            "protocol = \"cyclic_flexion\"\n[motor_b]\nmode = \"hold\"\npoints = []\n",
            "protocol = \"torque_ramp\"\nrepetitions = 3\n",
            "protocol = \"yoga\"\n",
            "velocity_deg_s = 10.0\n",
            "protocol = \"cyclic_flexion\"\nrepetitions = -1\n",
            "protocol = \"cyclic_flexion\"\nvelocity_deg_s = \"fast\"\n",
            "protocol = \"idle\"\nduration_s = nan\n",
        ] {
            let e = ProtocolSpec::from_toml(text).unwrap_err();
            assert!(
                matches!(e, ProtocolError::Parse(_)) || e.key().is_some(),
                "{text}: {e}"
            );
        }
        // nan and inf parse in TOML: the validation names the key
        let e = ProtocolSpec::from_toml("protocol = \"idle\"\nduration_s = nan\n").unwrap_err();
        assert_eq!(e.key(), Some("idle.duration_s"));
        let e = ProtocolSpec::from_toml("protocol = \"cyclic_flexion\"\nvelocity_deg_s = inf\n")
            .unwrap_err();
        assert_eq!(e.key(), Some("cyclic_flexion.velocity_deg_s"));
    }

    #[test]
    fn every_invalid_value_is_refused_with_its_key() {
        let cases = [
            (
                "cyclic_flexion",
                "velocity_deg_s = 0.0",
                "cyclic_flexion.velocity_deg_s",
            ),
            (
                "cyclic_flexion",
                "velocity_deg_s = 30.5",
                "cyclic_flexion.velocity_deg_s",
            ),
            (
                "cyclic_flexion",
                "amplitude_pct = 0.0",
                "cyclic_flexion.amplitude_pct",
            ),
            (
                "cyclic_flexion",
                "amplitude_pct = 100.1",
                "cyclic_flexion.amplitude_pct",
            ),
            (
                "cyclic_flexion",
                "repetitions = 0",
                "cyclic_flexion.repetitions",
            ),
            (
                "cyclic_flexion",
                "repetitions = 101",
                "cyclic_flexion.repetitions",
            ),
            (
                "cyclic_flexion",
                "accel_max_deg_s2 = 0.0",
                "cyclic_flexion.accel_max_deg_s2",
            ),
            (
                "cyclic_flexion",
                "jerk_max_deg_s3 = -inf",
                "cyclic_flexion.jerk_max_deg_s3",
            ),
            (
                "cyclic_flexion",
                "[motor_b]\nmode = \"curve\"\npoints = [[0.0, 0.0], [-1.0, 0.0]]",
                "cyclic_flexion.motor_b.points[1]",
            ),
            (
                "cyclic_flexion",
                "[motor_b]\nmode = \"curve\"\npoints = [[0.0, 0.0], [1.0, 2.0]]",
                "cyclic_flexion.motor_b.points[1]",
            ),
            ("torque_ramp", "peak_nm = 81.0", "torque_ramp.peak_nm"),
            ("torque_ramp", "peak_nm = 0.0", "torque_ramp.peak_nm"),
            ("torque_ramp", "rate_nm_s = 0.0", "torque_ramp.rate_nm_s"),
            (
                "torque_ramp",
                "release_rate_nm_s = nan",
                "torque_ramp.release_rate_nm_s",
            ),
            ("torque_ramp", "settle_s = -1.0", "torque_ramp.settle_s"),
            (
                "torque_ramp",
                "[motor_b]\nmode = \"curve\"\npoints = [[0.0, 0.0]]",
                "torque_ramp.motor_b.points",
            ),
            ("static_hold", "hold_s = 0.0", "static_hold.hold_s"),
            ("static_hold", "rest_s = inf", "static_hold.rest_s"),
            ("static_hold", "repetitions = 0", "static_hold.repetitions"),
            (
                "static_hold",
                "approach_velocity_deg_s = 0.0",
                "static_hold.approach_velocity_deg_s",
            ),
            (
                "static_hold",
                "[motor_b]\nmode = \"curve\"\npoints = [[0.0, 99.0], [1.0, 99.0]]",
                "static_hold.motor_b.points[0]",
            ),
            ("idle", "duration_s = 0.0", "idle.duration_s"),
            (
                "length_setup",
                "velocity_deg_s = 0.0",
                "length_setup.velocity_deg_s",
            ),
            (
                "length_setup",
                "tolerance_deg = 0.0",
                "length_setup.tolerance_deg",
            ),
            ("length_setup", "timeout_s = 1e9", "length_setup.timeout_s"),
        ];
        for (protocol, line, key) in cases {
            let text = format!("protocol = \"{protocol}\"\n{line}\n");
            let e = ProtocolSpec::from_toml(&text).unwrap_err();
            assert_eq!(e.key(), Some(key), "{text}: {e}");
            assert!(e.to_string().contains(key), "{e}");
        }
        // subject-dependent: the hold angle must lie within the ROM
        let spec =
            ProtocolSpec::from_toml("protocol = \"static_hold\"\nangle_a_deg = 10.0\n").unwrap();
        let e = spec.build(&subject()).unwrap_err();
        assert_eq!(e.key(), Some("static_hold.angle_a_deg"));
    }
}
