//! Test harness: a machine that does exactly what it is told, stepped in lock-step with a
//! protocol (the commanded angle is fed back as the measured one).

use super::subject::SubjectSetup;
use super::{Protocol, StepInput};
use crate::sample::{SAMPLE_PERIOD_S, Sample};
use crate::setpoint::{AxisSetpoint, Setpoint};

/// A subject with neutral at -50 deg, flexion ROM to -10 deg, extension to -60 deg.
pub(crate) fn subject() -> SubjectSetup {
    SubjectSetup {
        neutral_angle_a_deg: Some(-50.0),
        rom_flexion_angle_a_deg: Some(-10.0),
        rom_extension_angle_a_deg: Some(-60.0),
        length_b_deg: 3.0,
    }
}

/// One cycle: what the protocol saw and what it asked.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Row {
    pub(crate) sample: Sample,
    pub(crate) setpoint: Setpoint,
}

/// The ideal machine.
pub(crate) struct Lockstep {
    cycle: u64,
    angle_a_deg: f64,
    angle_b_deg: f64,
}

impl Lockstep {
    pub(crate) fn new(angle_a_deg: f64, angle_b_deg: f64) -> Self {
        Lockstep {
            cycle: 0,
            angle_a_deg,
            angle_b_deg,
        }
    }

    fn sample(&self) -> Sample {
        let mut s = Sample {
            cycle: self.cycle,
            t_s: self.cycle as f64 * SAMPLE_PERIOD_S,
            torque_a_nm: Some(0.0),
            torque_b_nm: Some(0.0),
            angle_a_deg: Some(self.angle_a_deg),
            angle_b_deg: Some(self.angle_b_deg),
            angle_s_deg: Some(0.0),
            ..Sample::default()
        };
        s.drive_a.position_deg = Some(self.angle_a_deg);
        s.drive_b.position_deg = Some(self.angle_b_deg);
        s
    }

    fn apply(&mut self, sp: &Setpoint) {
        if let AxisSetpoint::Position { angle_deg, .. } = sp.a {
            self.angle_a_deg = angle_deg;
        }
        match sp.b {
            AxisSetpoint::Position { angle_deg, .. } => self.angle_b_deg = angle_deg,
            AxisSetpoint::Profile {
                angle_deg,
                velocity_deg_s,
            } => {
                let max = velocity_deg_s * SAMPLE_PERIOD_S;
                self.angle_b_deg += (angle_deg - self.angle_b_deg).clamp(-max, max);
            }
            _ => {}
        }
        self.cycle += 1;
    }

    /// Step `p` until it finishes or `max_steps` pass.
    pub(crate) fn run(
        &mut self,
        p: &mut dyn Protocol,
        max_steps: usize,
        warning: impl FnMut(&Sample) -> bool,
        stop: impl FnMut(usize) -> bool,
    ) -> Vec<Row> {
        self.run_paused(p, max_steps, warning, stop, |_| false)
    }

    /// [`Lockstep::run`] with the operator's pause held on the steps where `paused` says so.
    pub(crate) fn run_paused(
        &mut self,
        p: &mut dyn Protocol,
        max_steps: usize,
        mut warning: impl FnMut(&Sample) -> bool,
        mut stop: impl FnMut(usize) -> bool,
        mut paused: impl FnMut(usize) -> bool,
    ) -> Vec<Row> {
        let mut rows = Vec::new();
        for i in 0..max_steps {
            let sample = self.sample();
            let input = StepInput {
                sample: &sample,
                warning: warning(&sample),
                stop_requested: stop(i),
                paused: paused(i),
            };
            let setpoint = p.step(&input);
            rows.push(Row { sample, setpoint });
            self.apply(&setpoint);
            if p.is_finished() {
                break;
            }
        }
        rows
    }
}

/// The commanded angle of A, if in CSP.
pub(crate) fn angle_a(sp: &Setpoint) -> Option<f64> {
    match sp.a {
        AxisSetpoint::Position { angle_deg, .. } => Some(angle_deg),
        _ => None,
    }
}

/// The commanded velocity of A, if in CSP.
pub(crate) fn velocity_a(sp: &Setpoint) -> Option<f64> {
    match sp.a {
        AxisSetpoint::Position { velocity_deg_s, .. } => Some(velocity_deg_s),
        _ => None,
    }
}

/// The commanded torque of A, if in CST.
pub(crate) fn torque_a(sp: &Setpoint) -> Option<f64> {
    match sp.a {
        AxisSetpoint::Torque { torque_nm } => Some(torque_nm),
        _ => None,
    }
}
