//! Protocol time from the samples: elapsed seconds since the protocol's first sample.
//!
//! Time comes only from `Sample::t_s` (or, when that is not finite, from `Sample::cycle` times the
//! sample period). One step advances at most [`MAX_STEP_S`], and time never runs backwards, so a
//! corrupt time stamp can neither make a trajectory jump nor stall it for good.

use crate::sample::{SAMPLE_PERIOD_S, Sample};

/// Longest time one step may advance a protocol, s (two sample periods: one skipped tick).
pub const MAX_STEP_S: f64 = 2.0 * SAMPLE_PERIOD_S;

/// Elapsed protocol time, advanced by each sample.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct StepClock {
    origin: Option<(f64, u64)>,
    last_raw_s: f64,
    /// `elapsed_s - raw` (changes only when a step was bounded; 0 otherwise, so that the
    /// elapsed time is exactly `t_s - t0`).
    offset_s: f64,
    elapsed_s: f64,
}

impl StepClock {
    /// Advance to `sample`; returns the step, s (0 on the first sample).
    pub(crate) fn tick(&mut self, sample: &Sample) -> f64 {
        let Some((t0, cycle0)) = self.origin else {
            self.origin = Some((sample.t_s, sample.cycle));
            return 0.0;
        };
        let raw = if sample.t_s.is_finite() && t0.is_finite() {
            sample.t_s - t0
        } else {
            sample.cycle.saturating_sub(cycle0) as f64 * SAMPLE_PERIOD_S
        };
        let step = raw - self.last_raw_s;
        let dt = step.clamp(0.0, MAX_STEP_S);
        self.last_raw_s = raw;
        if dt == step {
            self.elapsed_s = raw + self.offset_s;
        } else {
            self.elapsed_s += dt;
            self.offset_s = self.elapsed_s - raw;
        }
        dt
    }

    /// Elapsed protocol time at the current sample, s.
    pub(crate) fn elapsed_s(&self) -> f64 {
        self.elapsed_s
    }

    /// The time the current step's setpoint is for: the next SYNC, s.
    pub(crate) fn target_s(&self) -> f64 {
        self.elapsed_s + SAMPLE_PERIOD_S
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(t_s: f64, cycle: u64) -> Sample {
        Sample {
            t_s,
            cycle,
            ..Sample::default()
        }
    }

    #[test]
    fn follows_sample_time() {
        let mut c = StepClock::default();
        assert_eq!(c.tick(&at(5.0, 250)), 0.0);
        assert!((c.tick(&at(5.02, 251)) - 0.02).abs() < 1e-12);
        assert!((c.elapsed_s() - 0.02).abs() < 1e-12);
    }

    #[test]
    fn bounded_steps_and_no_rewind() {
        let mut c = StepClock::default();
        c.tick(&at(0.0, 0));
        assert_eq!(c.tick(&at(1e9, 1)), MAX_STEP_S);
        assert_eq!(c.tick(&at(0.04, 2)), 0.0);
        assert!((c.tick(&at(0.06, 3)) - 0.02).abs() < 1e-12);
        // NaN time: fall back on the cycle counter
        assert!((c.tick(&at(f64::NAN, 4)) - 0.02).abs() < 1e-12);
        assert!(c.elapsed_s().is_finite());
    }
}
