//! Neutral and ROM capture, done in idle mode (paper sect. 2.2): the investigator moves the table
//! by hand; [`NeutralCapture`] keeps the angle the operator marks, [`RomCapture`] the extremes of
//! angle A reached in both directions.

use super::limits::FLEXION_SIGN;
use crate::sample::Sample;

/// Records the angle of A the operator marks as the subject's neutral posture.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NeutralCapture {
    latest_deg: Option<f64>,
    marked_deg: Option<f64>,
}

impl NeutralCapture {
    /// Nothing seen, nothing marked.
    pub fn new() -> Self {
        Self::default()
    }

    /// Feed one sample; a stale or non-finite angle forgets the latest one (a mark then fails).
    pub fn observe(&mut self, sample: &Sample) {
        self.latest_deg = sample.angle_a_deg.filter(|a| a.is_finite());
    }

    /// The operator marks neutral now: the angle of the latest sample, or `None` (nothing marked)
    /// when it was stale.
    pub fn mark(&mut self) -> Option<f64> {
        if let Some(a) = self.latest_deg {
            self.marked_deg = Some(a);
        }
        self.latest_deg
    }

    /// The marked neutral angle, deg.
    pub fn marked_deg(&self) -> Option<f64> {
        self.marked_deg
    }
}

/// Records the extremes of angle A reached during the ROM test.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RomCapture {
    min_deg: Option<f64>,
    max_deg: Option<f64>,
}

impl RomCapture {
    /// No extremes yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Feed one sample (stale and non-finite angles are ignored).
    pub fn observe(&mut self, sample: &Sample) {
        if let Some(a) = sample.angle_a_deg.filter(|a| a.is_finite()) {
            self.min_deg = Some(self.min_deg.map_or(a, |m| m.min(a)));
            self.max_deg = Some(self.max_deg.map_or(a, |m| m.max(a)));
        }
    }

    /// Smallest and largest angle of A seen, deg.
    pub fn extremes_deg(&self) -> Option<(f64, f64)> {
        self.min_deg.zip(self.max_deg)
    }

    /// The flexion extreme (per [`FLEXION_SIGN`]), deg.
    pub fn flexion_extreme_deg(&self) -> Option<f64> {
        if FLEXION_SIGN > 0.0 {
            self.max_deg
        } else {
            self.min_deg
        }
    }

    /// The extension extreme (per [`FLEXION_SIGN`]), deg.
    pub fn extension_extreme_deg(&self) -> Option<f64> {
        if FLEXION_SIGN > 0.0 {
            self.min_deg
        } else {
            self.max_deg
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(a: Option<f64>) -> Sample {
        Sample {
            angle_a_deg: a,
            ..Sample::default()
        }
    }

    #[test]
    fn neutral_is_the_marked_angle() {
        let mut n = NeutralCapture::new();
        assert_eq!(n.mark(), None);
        n.observe(&at(Some(-48.0)));
        n.observe(&at(Some(-49.5)));
        assert_eq!(n.mark(), Some(-49.5));
        n.observe(&at(None));
        assert_eq!(n.mark(), None);
        assert_eq!(n.marked_deg(), Some(-49.5));
    }

    #[test]
    fn rom_keeps_both_extremes() {
        let mut r = RomCapture::new();
        assert_eq!(r.extremes_deg(), None);
        for a in [
            Some(-50.0),
            Some(-20.0),
            None,
            Some(f64::NAN),
            Some(-58.0),
            Some(-30.0),
        ] {
            r.observe(&at(a));
        }
        assert_eq!(r.extremes_deg(), Some((-58.0, -20.0)));
        assert_eq!(r.flexion_extreme_deg(), Some(-20.0));
        assert_eq!(r.extension_extreme_deg(), Some(-58.0));
    }
}
