//! Idle mode: drive A in torque mode with zero target torque, so the machine applies no force and
//! the investigator moves the table by hand (paper sect. 2.2); motor B holds. Neutral and ROM
//! capture run during idle ([`super::capture`]).

use serde::{Deserialize, Serialize};

use super::axis_b::AxisB;
use super::error::{ProtocolError, positive_at_most};
use super::limits::MAX_DURATION_S;
use super::run::Run;
use super::subject::SubjectSetup;
use super::{Outcome, Progress, Protocol, StepInput};
use crate::setpoint::{AxisSetpoint, Phase, Setpoint};

/// Parameters of idle mode (`protocol = "idle"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct IdleParams {
    /// End after this long, s; absent: run until the operator stops it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
}

impl IdleParams {
    /// Check every value.
    pub fn validate(&self) -> Result<(), ProtocolError> {
        if let Some(d) = self.duration_s {
            positive_at_most("idle.duration_s", d, MAX_DURATION_S)?;
        }
        Ok(())
    }
}

/// The running idle mode.
#[derive(Debug, Clone)]
pub struct Idle {
    /// Its clock, phase, outcome and warnings.
    run: Run,
    duration_s: Option<f64>,
    b: AxisB,
}

impl Idle {
    /// Validate and start.
    pub fn new(params: &IdleParams, subject: &SubjectSetup) -> Result<Self, ProtocolError> {
        params.validate()?;
        let length_b_deg = subject.length_b_deg_if_given(false)?;
        Ok(Idle {
            duration_s: params.duration_s,
            run: Run::new(Phase::Idle),
            b: AxisB::new(None, length_b_deg, 0.0),
        })
    }
}

impl Protocol for Idle {
    fn step(&mut self, input: &StepInput<'_>) -> Setpoint {
        let dt = self.run.clock.tick(input.sample);
        if self.run.outcome.is_none() {
            if input.stop_requested {
                self.run.outcome = Some(Outcome::Stopped);
            } else if self
                .duration_s
                .is_some_and(|d| self.run.clock.target_s() > d)
            {
                self.run.outcome = Some(Outcome::Completed);
            }
        }
        let (phase, b) = if self.run.outcome.is_some() {
            (Phase::Stop, self.b.hold(input.sample))
        } else {
            (Phase::Idle, self.b.step(input.sample, dt, None))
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
        let elapsed_s = self.run.clock.elapsed_s();
        self.run
            .progress(0, 0, self.duration_s.map(|d| (d - elapsed_s).max(0.0)))
    }

    fn outcome(&self) -> Option<Outcome> {
        self.run.outcome
    }

    fn hand_guided(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::super::harness::{Lockstep, subject};
    use super::*;

    #[test]
    fn zero_torque_until_stopped() {
        let mut p = Idle::new(&IdleParams::default(), &subject()).unwrap();
        let mut run = Lockstep::new(-50.0, 3.0);
        let rows = run.run(&mut p, 500, |_| false, |i| i == 400);
        assert_eq!(rows.len(), 401);
        for r in &rows[..400] {
            assert_eq!(r.setpoint.a, AxisSetpoint::Torque { torque_nm: 0.0 });
            assert_eq!(
                r.setpoint.b,
                AxisSetpoint::Position {
                    angle_deg: 3.0,
                    velocity_deg_s: 0.0
                }
            );
            assert_eq!(r.setpoint.phase, Phase::Idle);
        }
        assert_eq!(rows[400].setpoint.phase, Phase::Stop);
        assert_eq!(p.outcome(), Some(Outcome::Stopped));
        assert_eq!(p.progress().remaining_s, None);
    }

    #[test]
    fn ends_after_its_duration() {
        let params = IdleParams {
            duration_s: Some(1.0),
        };
        let mut p = Idle::new(&params, &subject()).unwrap();
        let rows = Lockstep::new(-50.0, 3.0).run(&mut p, 500, |_| false, |_| false);
        assert_eq!(p.outcome(), Some(Outcome::Completed));
        assert!((rows.last().unwrap().sample.t_s - 1.0).abs() < 0.021);
        assert_eq!(
            IdleParams {
                duration_s: Some(-1.0)
            }
            .validate()
            .unwrap_err()
            .key(),
            Some("idle.duration_s")
        );
    }
}
