//! Motor B during a protocol: hold its start angle, or follow the length-compensation curve over
//! phi_A, always in CSP and never faster than [`MAX_VELOCITY_B_DEG_S`].

use super::curve::LengthCurve;
use super::limits::MAX_VELOCITY_B_DEG_S;
use crate::sample::Sample;
use crate::setpoint::AxisSetpoint;

/// The set-point source of axis B for one protocol run.
#[derive(Debug, Clone)]
pub(crate) struct AxisB {
    curve: Option<LengthCurve>,
    /// Reference of the curve's offsets: the subject's length angle, deg.
    length_b_deg: f64,
    /// Reference of the curve's x: neutral angle of A, deg.
    neutral_a_deg: f64,
    target_deg: Option<f64>,
}

impl AxisB {
    /// Hold at the start angle, or follow `curve` (offsets from `length_b_deg` over angle A from
    /// `neutral_a_deg`).
    pub(crate) fn new(curve: Option<LengthCurve>, length_b_deg: f64, neutral_a_deg: f64) -> Self {
        AxisB {
            curve,
            length_b_deg,
            neutral_a_deg,
            target_deg: None,
        }
    }

    /// Take the start angle from the sample (sensor B, else drive B position, else the subject's
    /// length angle), once; NaN while none of them is known.
    fn start(&mut self, sample: &Sample) -> f64 {
        if let Some(t) = self.target_deg {
            return t;
        }
        let v = [sample.angle_b_deg, sample.drive_b.position_deg]
            .into_iter()
            .flatten()
            .find(|x| x.is_finite())
            .unwrap_or(self.length_b_deg);
        if v.is_finite() {
            self.target_deg = Some(v);
        }
        v
    }

    /// The setpoint of B for this step of `dt_s`, with A at `angle_a_deg` (commanded or
    /// measured; `None` when unknown: B then holds).
    pub(crate) fn step(
        &mut self,
        sample: &Sample,
        dt_s: f64,
        angle_a_deg: Option<f64>,
    ) -> AxisSetpoint {
        let current = self.start(sample);
        if !current.is_finite() {
            // No angle of B at all and no length given: B is not commanded anywhere.
            return AxisSetpoint::Disabled;
        }
        let wanted = match (&self.curve, angle_a_deg.filter(|a| a.is_finite())) {
            (Some(c), Some(a)) => self.length_b_deg + c.offset_deg(a - self.neutral_a_deg),
            _ => current,
        };
        let max_step = MAX_VELOCITY_B_DEG_S * dt_s.max(0.0);
        let step = (wanted - current).clamp(-max_step, max_step);
        let step = if step.is_finite() { step } else { 0.0 };
        let next = current + step;
        self.target_deg = Some(next);
        let velocity_deg_s = if dt_s > 0.0 { step / dt_s } else { 0.0 };
        AxisSetpoint::Position {
            angle_deg: next,
            velocity_deg_s,
        }
    }

    /// Hold where B is now (the safe end).
    pub(crate) fn hold(&mut self, sample: &Sample) -> AxisSetpoint {
        let angle_deg = self.start(sample);
        if !angle_deg.is_finite() {
            return AxisSetpoint::Disabled;
        }
        AxisSetpoint::Position {
            angle_deg,
            velocity_deg_s: 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn with_no_angle_of_b_and_no_length_b_is_not_commanded() {
        let mut b = AxisB::new(None, f64::NAN, 0.0);
        let blind = Sample::default();
        assert_eq!(b.hold(&blind), AxisSetpoint::Disabled);
        assert_eq!(b.step(&blind, 0.02, Some(0.0)), AxisSetpoint::Disabled);
        // Once an angle is seen, B holds it.
        let seen = Sample {
            angle_b_deg: Some(104.0),
            ..Sample::default()
        };
        assert_eq!(
            b.hold(&seen),
            AxisSetpoint::Position {
                angle_deg: 104.0,
                velocity_deg_s: 0.0
            }
        );
    }

    #[test]
    fn holds_its_start_angle() {
        let mut b = AxisB::new(None, 7.0, 0.0);
        let s = Sample {
            angle_b_deg: Some(3.0),
            ..Sample::default()
        };
        let moved = Sample {
            angle_b_deg: Some(4.0),
            ..Sample::default()
        };
        assert_eq!(
            b.step(&s, 0.02, Some(10.0)),
            AxisSetpoint::Position {
                angle_deg: 3.0,
                velocity_deg_s: 0.0
            }
        );
        assert_eq!(
            b.step(&moved, 0.02, Some(20.0)),
            AxisSetpoint::Position {
                angle_deg: 3.0,
                velocity_deg_s: 0.0
            }
        );
        // stale sample at start: the subject's length angle
        let mut b = AxisB::new(None, 7.0, 0.0);
        assert_eq!(
            b.hold(&Sample::default()),
            AxisSetpoint::Position {
                angle_deg: 7.0,
                velocity_deg_s: 0.0
            }
        );
    }

    #[test]
    fn follows_the_curve_rate_limited() {
        let c = LengthCurve::new("c", &[[0.0, 0.0], [10.0, 5.0]]).unwrap();
        let mut b = AxisB::new(Some(c), 2.0, -50.0);
        let s = Sample {
            angle_b_deg: Some(2.0),
            ..Sample::default()
        };
        // A at neutral + 4 deg: B wants 2 + 2 = 4, moves at most 10 deg/s * 0.02 s per step
        let AxisSetpoint::Position {
            angle_deg,
            velocity_deg_s,
        } = b.step(&s, 0.02, Some(-46.0))
        else {
            panic!()
        };
        assert!((angle_deg - 2.2).abs() < 1e-12 && (velocity_deg_s - 10.0).abs() < 1e-9);
        let mut last = 0.0;
        for _ in 0..20 {
            if let AxisSetpoint::Position { angle_deg, .. } = b.step(&s, 0.02, Some(-46.0)) {
                last = angle_deg;
            }
        }
        assert!((last - 4.0).abs() < 1e-12);
        // A unknown: hold
        assert_eq!(
            b.step(&s, 0.02, None),
            AxisSetpoint::Position {
                angle_deg: 4.0,
                velocity_deg_s: 0.0
            }
        );
    }
}
