//! Torque ramp (the paper's simulation protocol, sect. 2.5.12): settle with M_A = 0, then M_A
//! from 0 at a constant rate to a peak, then release, in CST.
//!
//! Release: the torque ramps back down to zero at `release_rate_nm_s` (default the rise rate),
//! so the mobile table returns smoothly instead of springing back. All of it is phase `ramp`
//! (cycle 0 while settling, 1 after); the sync pulse is raised on the first step (the start of
//! the paper's 7 s). On the supervisor's warning during the rise the torque stops increasing
//! (it holds for that step) and the release starts from there. A stop request removes the torque
//! at once (phase `stop`, as every step after the end). Positive torque drives flexion ([`FLEXION_SIGN`]).
//!
//! The operator's pause ([`StepInput::paused`]) stops the ramp's clock: the torque of the moment
//! is held (settling, rising or releasing alike) and, on resume, the ramp goes on from there.

use serde::{Deserialize, Serialize};

use super::axis_b::AxisB;
use super::curve::MotorBMode;
use super::error::{ProtocolError, non_negative_at_most, positive_at_most};
use super::limits::{FLEXION_SIGN, MAX_DURATION_S, TORQUE_LIMIT_A_NM};
use super::run::Run;
use super::subject::SubjectSetup;
use super::{Outcome, Progress, Protocol, StepInput};
use crate::setpoint::{AxisSetpoint, Phase, Setpoint};

/// Settling time with M_A = 0 before the ramp, s (paper sect. 2.5.12: "during the first 2 s").
pub const PAPER_SETTLE_S: f64 = 2.0;
/// Rate of the torque ramp, N m/s (paper sect. 2.5.12: 6.0 N m/s).
pub const PAPER_RATE_NM_S: f64 = 6.0;
/// Peak of the torque ramp, N m (paper sect. 2.5.12: 30 N m).
pub const PAPER_PEAK_NM: f64 = 30.0;

/// Parameters of the torque ramp (`protocol = "torque_ramp"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TorqueRampParams {
    /// Settling time with zero torque, s (may be 0).
    pub settle_s: f64,
    /// Rate of the rise, N m/s.
    pub rate_nm_s: f64,
    /// Peak torque, N m (0 < peak <= [`TORQUE_LIMIT_A_NM`]).
    pub peak_nm: f64,
    /// Rate of the release back to zero, N m/s.
    pub release_rate_nm_s: f64,
    /// Motor B during the ramp (a curve follows the *measured* angle of A).
    pub motor_b: MotorBMode,
}

impl Default for TorqueRampParams {
    fn default() -> Self {
        TorqueRampParams {
            settle_s: PAPER_SETTLE_S,
            rate_nm_s: PAPER_RATE_NM_S,
            peak_nm: PAPER_PEAK_NM,
            release_rate_nm_s: PAPER_RATE_NM_S,
            motor_b: MotorBMode::Hold {},
        }
    }
}

/// Fastest torque rate a ramp may ask for, N m/s (0 to the limit in one second).
pub const MAX_RATE_NM_S: f64 = TORQUE_LIMIT_A_NM;

impl TorqueRampParams {
    /// Check every value.
    pub fn validate(&self) -> Result<(), ProtocolError> {
        non_negative_at_most("torque_ramp.settle_s", self.settle_s, MAX_DURATION_S)?;
        positive_at_most("torque_ramp.rate_nm_s", self.rate_nm_s, MAX_RATE_NM_S)?;
        positive_at_most("torque_ramp.peak_nm", self.peak_nm, TORQUE_LIMIT_A_NM)?;
        positive_at_most(
            "torque_ramp.release_rate_nm_s",
            self.release_rate_nm_s,
            MAX_RATE_NM_S,
        )?;
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Stage {
    Settle,
    Rise,
    /// Releasing from `from_nm`, starting at `t0_s`.
    Release {
        from_nm: f64,
        t0_s: f64,
    },
    Done,
}

/// The running torque ramp.
#[derive(Debug, Clone)]
pub struct TorqueRamp {
    /// Its clock, phase, outcome and warnings.
    run: Run,
    settle_s: f64,
    rate_nm_s: f64,
    peak_nm: f64,
    release_rate_nm_s: f64,
    b: AxisB,
    stage: Stage,
    /// Time spent paused, s: the ramp's own time is the protocol's time less this.
    paused_s: f64,
    last_nm: f64,
    sync_sent: bool,
}

impl TorqueRamp {
    /// Validate and prepare.
    pub fn new(params: &TorqueRampParams, subject: &SubjectSetup) -> Result<Self, ProtocolError> {
        params.validate()?;
        let curve = params.motor_b.curve("torque_ramp.motor_b.points")?;
        let neutral = if curve.is_some() {
            subject.neutral_deg("torque_ramp with a motor_b curve")?
        } else {
            0.0
        };
        Ok(TorqueRamp {
            settle_s: params.settle_s,
            rate_nm_s: params.rate_nm_s,
            peak_nm: params.peak_nm,
            release_rate_nm_s: params.release_rate_nm_s,
            run: Run::new(Phase::Ramp),
            b: {
                let length_b_deg = subject.length_b_deg_if_given(curve.is_some())?;
                AxisB::new(curve, length_b_deg, neutral)
            },
            stage: Stage::Settle,
            paused_s: 0.0,
            last_nm: 0.0,
            sync_sent: false,
        })
    }

    /// The ramp's own time at the current step's target, s (paused time left out).
    fn ramp_s(&self) -> f64 {
        self.run.clock.target_s() - self.paused_s
    }

    fn peak_s(&self) -> f64 {
        self.settle_s + self.peak_nm / self.rate_nm_s
    }

    /// The torque magnitude at `t_s`, moving on through the stages.
    fn level_nm(&mut self, t_s: f64) -> f64 {
        if self.stage == Stage::Settle && t_s > self.settle_s {
            self.stage = Stage::Rise;
        }
        if self.stage == Stage::Rise && t_s >= self.peak_s() {
            self.stage = Stage::Release {
                from_nm: self.peak_nm,
                t0_s: self.peak_s(),
            };
        }
        match self.stage {
            Stage::Settle | Stage::Done => 0.0,
            Stage::Rise => (self.rate_nm_s * (t_s - self.settle_s)).clamp(0.0, self.peak_nm),
            Stage::Release { from_nm, t0_s } => {
                let level = from_nm - self.release_rate_nm_s * (t_s - t0_s).max(0.0);
                if level <= 0.0 {
                    self.stage = Stage::Done;
                    self.run.outcome = Some(Outcome::Completed);
                }
                level.clamp(0.0, self.peak_nm)
            }
        }
    }
}

impl Protocol for TorqueRamp {
    fn step(&mut self, input: &StepInput<'_>) -> Setpoint {
        let dt = self.run.clock.tick(input.sample);
        if input.paused && self.run.outcome.is_none() {
            self.paused_s += dt;
        }
        let t = self.ramp_s();
        if input.stop_requested && self.run.outcome.is_none() {
            self.stage = Stage::Done;
            self.run.outcome = Some(Outcome::Stopped);
        }
        if input.warning && self.stage == Stage::Rise {
            // Stop increasing: hold this step's torque, then release from it.
            self.stage = Stage::Release {
                from_nm: self.last_nm,
                t0_s: t,
            };
            self.run.warning_events += 1;
        }
        let level = self.level_nm(t);
        let level = if level.is_finite() { level } else { 0.0 };
        self.last_nm = level;
        let rising = matches!(self.stage, Stage::Rise | Stage::Release { .. });
        let phase = if self.run.outcome.is_some() {
            Phase::Stop
        } else {
            Phase::Ramp
        };
        self.run.phase = phase;
        let sync_pulse = !self.sync_sent;
        self.sync_sent = true;
        let b = if self.run.outcome.is_some() {
            self.b.hold(input.sample)
        } else {
            self.b.step(input.sample, dt, input.sample.angle_a_deg)
        };
        Setpoint {
            a: AxisSetpoint::Torque {
                torque_nm: FLEXION_SIGN * level,
            },
            b,
            phase,
            cycle_index: u32::from(rising || self.run.outcome == Some(Outcome::Completed)),
            sync_pulse,
        }
    }

    fn progress(&self) -> Progress {
        let t = self.ramp_s();
        let release_s = |from_nm: f64| from_nm / self.release_rate_nm_s;
        let remaining_s = match self.stage {
            Stage::Settle | Stage::Rise => (self.peak_s() - t).max(0.0) + release_s(self.peak_nm),
            Stage::Release { from_nm, t0_s } => (t0_s + release_s(from_nm) - t).max(0.0),
            Stage::Done => 0.0,
        };
        self.run
            .progress(u32::from(self.stage != Stage::Settle), 1, Some(remaining_s))
    }

    fn outcome(&self) -> Option<Outcome> {
        self.run.outcome
    }

    fn pausable(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::super::harness::{Lockstep, subject, torque_a};
    use super::*;
    use crate::sample::SAMPLE_PERIOD_S;

    #[test]
    fn paper_ramp_settle_slope_peak_release() {
        let mut p = TorqueRamp::new(&TorqueRampParams::default(), &subject()).unwrap();
        let rows = Lockstep::new(-50.0, 3.0).run(&mut p, 10_000, |_| false, |_| false);
        assert_eq!(p.outcome(), Some(Outcome::Completed));
        let m: Vec<f64> = rows
            .iter()
            .map(|r| torque_a(&r.setpoint).unwrap())
            .collect();
        // 2 s of zero: the setpoints for t <= 2 s (the sample before it) are 0
        let target_s = |i: usize| rows[i].sample.t_s + SAMPLE_PERIOD_S;
        let settle = m.iter().take_while(|x| **x == 0.0).count();
        assert!(
            (target_s(settle) - 2.0).abs() < 0.021,
            "{}",
            target_s(settle)
        );
        assert!((0..settle).all(|i| target_s(i) <= 2.0 + 1e-9));
        assert!(
            rows[..settle]
                .iter()
                .all(|r| r.setpoint.cycle_index == 0 && r.setpoint.phase == Phase::Ramp)
        );
        // slope 6 N m/s during the rise
        for w in m[settle + 1..].windows(2).take(200) {
            let slope = (w[1] - w[0]) / SAMPLE_PERIOD_S;
            assert!((slope - 6.0).abs() < 1e-6, "{slope}");
        }
        let peak = m.iter().cloned().fold(0.0, f64::max);
        assert!((peak - 30.0).abs() < 1e-9);
        let i_peak = m.iter().position(|x| *x == peak).unwrap();
        assert!(
            (rows[i_peak].sample.t_s + SAMPLE_PERIOD_S - 7.0).abs() < 1e-6,
            "peak at 7 s"
        );
        // release at the same rate, down to 0
        let down = (m[i_peak + 10] - m[i_peak + 11]) / SAMPLE_PERIOD_S;
        assert!((down - 6.0).abs() < 1e-6);
        assert_eq!(*m.last().unwrap(), 0.0);
        assert!((rows.last().unwrap().sample.t_s - 12.0).abs() < 0.03);
        assert!(
            rows[0].setpoint.sync_pulse
                && rows.iter().filter(|r| r.setpoint.sync_pulse).count() == 1
        );
        assert!(m.iter().all(|x| (0.0..=30.0).contains(x)));
    }

    #[test]
    fn pause_holds_the_torque_and_the_ramp_goes_on() {
        let mut p = TorqueRamp::new(&TorqueRampParams::default(), &subject()).unwrap();
        // 4 s in (2 s into the rise: 12 N m), pause for 100 steps (2 s).
        let (from, to) = (200, 300);
        let rows = Lockstep::new(-50.0, 3.0).run_paused(
            &mut p,
            10_000,
            |_| false,
            |_| false,
            |i| (from..to).contains(&i),
        );
        assert_eq!(p.outcome(), Some(Outcome::Completed));
        let m: Vec<f64> = rows
            .iter()
            .map(|r| torque_a(&r.setpoint).unwrap())
            .collect();
        let held = m[from];
        assert!((held - 12.0).abs() < 0.13, "{held}");
        assert!(m[from..to].iter().all(|x| *x == held), "torque held");
        assert!(
            (m[to] - held - 6.0 * SAMPLE_PERIOD_S).abs() < 1e-6,
            "rise goes on"
        );
        let peak = m.iter().cloned().fold(0.0, f64::max);
        assert!((peak - 30.0).abs() < 1e-9);
        // 12 s plus the pause
        assert!((rows.last().unwrap().sample.t_s - 14.0).abs() < 0.03);
    }

    #[test]
    fn warning_stops_the_rise_and_releases() {
        let mut p = TorqueRamp::new(&TorqueRampParams::default(), &subject()).unwrap();
        let rows = Lockstep::new(-50.0, 3.0).run(&mut p, 10_000, |s| s.t_s >= 4.0, |_| false);
        assert_eq!(p.outcome(), Some(Outcome::Completed));
        assert_eq!(p.progress().warning_events, 1);
        let m: Vec<f64> = rows
            .iter()
            .map(|r| torque_a(&r.setpoint).unwrap())
            .collect();
        let peak = m.iter().cloned().fold(0.0, f64::max);
        assert!((peak - 12.0).abs() < 0.01, "{peak}");
        // never increases after the warning
        let i = rows.iter().position(|r| r.sample.t_s >= 4.0).unwrap();
        assert!(m[i..].windows(2).all(|w| w[1] <= w[0]));
    }

    #[test]
    fn stop_removes_torque_at_once() {
        let mut p = TorqueRamp::new(&TorqueRampParams::default(), &subject()).unwrap();
        let rows = Lockstep::new(-50.0, 3.0).run(&mut p, 10_000, |_| false, |i| i == 250);
        assert_eq!(p.outcome(), Some(Outcome::Stopped));
        assert_eq!(rows.len(), 251);
        assert_eq!(torque_a(&rows[250].setpoint), Some(0.0));
        assert_eq!(rows[250].setpoint.phase, Phase::Stop);
    }

    #[test]
    fn refuses_bad_values_naming_the_key() {
        let d = TorqueRampParams::default;
        let cases = [
            (
                TorqueRampParams {
                    settle_s: -0.1,
                    ..d()
                },
                "torque_ramp.settle_s",
            ),
            (
                TorqueRampParams {
                    settle_s: f64::NAN,
                    ..d()
                },
                "torque_ramp.settle_s",
            ),
            (
                TorqueRampParams {
                    rate_nm_s: 0.0,
                    ..d()
                },
                "torque_ramp.rate_nm_s",
            ),
            (
                TorqueRampParams {
                    peak_nm: 0.0,
                    ..d()
                },
                "torque_ramp.peak_nm",
            ),
            (
                TorqueRampParams {
                    peak_nm: 80.5,
                    ..d()
                },
                "torque_ramp.peak_nm",
            ),
            (
                TorqueRampParams {
                    peak_nm: f64::INFINITY,
                    ..d()
                },
                "torque_ramp.peak_nm",
            ),
            (
                TorqueRampParams {
                    release_rate_nm_s: -6.0,
                    ..d()
                },
                "torque_ramp.release_rate_nm_s",
            ),
        ];
        for (params, key) in cases {
            let e = TorqueRamp::new(&params, &subject()).unwrap_err();
            assert_eq!(e.key(), Some(key), "{e}");
        }
        assert!(
            TorqueRamp::new(
                &TorqueRampParams {
                    peak_nm: 80.0,
                    ..d()
                },
                &subject()
            )
            .is_ok()
        );
    }
}
