//! The set-up move of motor B to the subject's length (paper sect. 2.2, 2.3.1: "subject-specific
//! length adjustments"), in profile position (PP), while A idles with zero torque.
//!
//! It completes when angle B (sensor B, else drive B's position) stays within the tolerance of
//! the target for [`SETTLED_SAMPLES`] samples in a row, and times out otherwise. A stop request or
//! the time-out sends B to where it is now (its own profile brakes it); with no fresh angle of B
//! at all, B is disabled.

use serde::{Deserialize, Serialize};

use super::error::{ProtocolError, positive_at_most};
use super::limits::{MAX_DURATION_S, MAX_VELOCITY_B_DEG_S};
use super::run::Run;
use super::subject::SubjectSetup;
use super::{Outcome, Progress, Protocol, StepInput};
use crate::sample::Sample;
use crate::setpoint::{AxisSetpoint, Phase, Setpoint};

/// Samples in a row within the tolerance that complete the move (0.1 s).
pub const SETTLED_SAMPLES: u32 = 5;

/// Largest tolerance of the set-up move, deg.
pub const MAX_TOLERANCE_DEG: f64 = 2.0;

/// Parameters of the set-up move of B (`protocol = "length_setup"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LengthSetupParams {
    /// Profile velocity of B, deg/s.
    pub velocity_deg_s: f64,
    /// The move is done within this of the target, deg.
    pub tolerance_deg: f64,
    /// Give up after this long, s.
    pub timeout_s: f64,
}

impl Default for LengthSetupParams {
    fn default() -> Self {
        LengthSetupParams {
            velocity_deg_s: 5.0,
            tolerance_deg: 0.2,
            timeout_s: 60.0,
        }
    }
}

impl LengthSetupParams {
    /// Check every value.
    pub fn validate(&self) -> Result<(), ProtocolError> {
        positive_at_most(
            "length_setup.velocity_deg_s",
            self.velocity_deg_s,
            MAX_VELOCITY_B_DEG_S,
        )?;
        positive_at_most(
            "length_setup.tolerance_deg",
            self.tolerance_deg,
            MAX_TOLERANCE_DEG,
        )?;
        positive_at_most("length_setup.timeout_s", self.timeout_s, MAX_DURATION_S)?;
        Ok(())
    }
}

/// The running set-up move of B.
#[derive(Debug, Clone)]
pub struct LengthSetup {
    /// Its clock, phase, outcome and warnings.
    run: Run,
    params: LengthSetupParams,
    target_deg: f64,
    settled: u32,
    /// Latest fresh angle of B, deg.
    seen_deg: Option<f64>,
}

impl LengthSetup {
    /// Validate and prepare (target: the subject's `length_b_deg`).
    pub fn new(params: &LengthSetupParams, subject: &SubjectSetup) -> Result<Self, ProtocolError> {
        params.validate()?;
        Ok(LengthSetup {
            params: params.clone(),
            target_deg: subject.length_b_deg()?,
            run: Run::new(Phase::Idle),
            settled: 0,
            seen_deg: None,
        })
    }

    fn angle_b(sample: &Sample) -> Option<f64> {
        [sample.angle_b_deg, sample.drive_b.position_deg]
            .into_iter()
            .flatten()
            .find(|x| x.is_finite())
    }
}

impl Protocol for LengthSetup {
    fn step(&mut self, input: &StepInput<'_>) -> Setpoint {
        self.run.clock.tick(input.sample);
        let angle = Self::angle_b(input.sample);
        if angle.is_some() {
            self.seen_deg = angle;
        }
        if self.run.outcome.is_none() {
            let within =
                angle.is_some_and(|b| (b - self.target_deg).abs() <= self.params.tolerance_deg);
            self.settled = if within { self.settled + 1 } else { 0 };
            if input.stop_requested {
                self.run.outcome = Some(Outcome::Stopped);
            } else if self.settled >= SETTLED_SAMPLES {
                self.run.outcome = Some(Outcome::Completed);
            } else if self.run.clock.elapsed_s() > self.params.timeout_s {
                self.run.outcome = Some(Outcome::TimedOut);
            }
        }
        let v = self.params.velocity_deg_s;
        let (phase, b) = match self.run.outcome {
            None => (
                Phase::Idle,
                AxisSetpoint::Profile {
                    angle_deg: self.target_deg,
                    velocity_deg_s: v,
                },
            ),
            Some(Outcome::Completed) => (
                Phase::Stop,
                AxisSetpoint::Profile {
                    angle_deg: self.target_deg,
                    velocity_deg_s: v,
                },
            ),
            Some(_) => (
                Phase::Stop,
                match self.seen_deg {
                    Some(b) => AxisSetpoint::Profile {
                        angle_deg: b,
                        velocity_deg_s: v,
                    },
                    None => AxisSetpoint::Disabled,
                },
            ),
        };
        self.run.phase = phase;
        Setpoint {
            a: AxisSetpoint::Torque { torque_nm: 0.0 },
            b,
            phase,
            cycle_index: 0,
            sync_pulse: false,
        }
    }

    fn progress(&self) -> Progress {
        let remaining_s = match (self.run.outcome, self.seen_deg) {
            (Some(_), _) => 0.0,
            (None, Some(b)) => (b - self.target_deg).abs() / self.params.velocity_deg_s,
            (None, None) => self.params.timeout_s - self.run.clock.elapsed_s(),
        };
        self.run.progress(0, 0, Some(remaining_s.max(0.0)))
    }

    fn outcome(&self) -> Option<Outcome> {
        self.run.outcome
    }
}

#[cfg(test)]
mod tests {
    use super::super::harness::{Lockstep, subject};
    use super::*;

    #[test]
    fn moves_b_to_the_subject_length_in_pp() {
        let params = LengthSetupParams::default();
        let mut p = LengthSetup::new(&params, &subject()).unwrap();
        let rows = Lockstep::new(-50.0, -7.0).run(&mut p, 10_000, |_| false, |_| false);
        assert_eq!(p.outcome(), Some(Outcome::Completed));
        // 10 deg at 5 deg/s, then settled
        let t = rows.last().unwrap().sample.t_s;
        assert!((t - 2.0).abs() < 0.15, "{t}");
        for r in &rows {
            assert_eq!(r.setpoint.a, AxisSetpoint::Torque { torque_nm: 0.0 });
            assert_eq!(
                r.setpoint.b,
                AxisSetpoint::Profile {
                    angle_deg: 3.0,
                    velocity_deg_s: 5.0
                }
            );
        }
    }

    #[test]
    fn times_out_and_stops() {
        let params = LengthSetupParams {
            timeout_s: 1.0,
            ..Default::default()
        };
        let mut p = LengthSetup::new(&params, &subject()).unwrap();
        let stale = Sample::default();
        let mut last = Setpoint::default();
        for i in 0..100u64 {
            let s = Sample {
                cycle: i,
                t_s: i as f64 * 0.02,
                ..stale
            };
            last = p.step(&StepInput {
                sample: &s,
                warning: false,
                stop_requested: false,
                paused: false,
            });
        }
        assert_eq!(p.outcome(), Some(Outcome::TimedOut));
        assert_eq!(last.b, AxisSetpoint::Disabled);
        let mut p = LengthSetup::new(&params, &subject()).unwrap();
        let s = Sample {
            angle_b_deg: Some(1.0),
            ..stale
        };
        let sp = p.step(&StepInput {
            sample: &s,
            warning: false,
            stop_requested: true,
            paused: false,
        });
        assert_eq!(p.outcome(), Some(Outcome::Stopped));
        assert_eq!(
            sp.b,
            AxisSetpoint::Profile {
                angle_deg: 1.0,
                velocity_deg_s: 5.0
            }
        );
        assert_eq!(sp.phase, Phase::Stop);
    }

    #[test]
    fn refuses_bad_values_naming_the_key() {
        let d = LengthSetupParams::default;
        let cases = [
            (
                LengthSetupParams {
                    velocity_deg_s: 0.0,
                    ..d()
                },
                "length_setup.velocity_deg_s",
            ),
            (
                LengthSetupParams {
                    velocity_deg_s: 11.0,
                    ..d()
                },
                "length_setup.velocity_deg_s",
            ),
            (
                LengthSetupParams {
                    tolerance_deg: f64::NAN,
                    ..d()
                },
                "length_setup.tolerance_deg",
            ),
            (
                LengthSetupParams {
                    timeout_s: -1.0,
                    ..d()
                },
                "length_setup.timeout_s",
            ),
        ];
        for (params, key) in cases {
            assert_eq!(
                LengthSetup::new(&params, &subject()).unwrap_err().key(),
                Some(key)
            );
        }
        let bad = SubjectSetup {
            length_b_deg: f64::NAN,
            ..subject()
        };
        assert_eq!(
            LengthSetup::new(&d(), &bad).unwrap_err().key(),
            Some("subject.length_b_deg")
        );
    }
}
