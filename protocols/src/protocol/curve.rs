//! The length-compensation curve of motor B: a piecewise-linear table of the B offset over the
//! angle of A, validated (monotone x, bounded slope and offset).

use serde::{Deserialize, Serialize};

use super::error::{ProtocolError, finite};
use super::limits::{MAX_CURVE_OFFSET_B_DEG, MAX_CURVE_POINTS, MAX_CURVE_SLOPE};

/// A validated piecewise-linear curve: B offset from the subject's length angle (deg) over the
/// angle of A from neutral (deg). Outside the table it holds the end values.
#[derive(Debug, Clone, PartialEq)]
pub struct LengthCurve {
    points: Vec<[f64; 2]>,
}

/// How motor B behaves during a protocol (TOML table `[motor_b]`, key `mode`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case", deny_unknown_fields)]
pub enum MotorBMode {
    /// Hold the angle B had at the start of the protocol (CSP).
    Hold {},
    /// Follow a length-compensation curve over phi_A (CSP, rate-limited).
    Curve {
        /// `[angle A from neutral, deg; B offset from the subject's length angle, deg]`, with
        /// strictly increasing angles.
        points: Vec<[f64; 2]>,
    },
}

impl Default for MotorBMode {
    fn default() -> Self {
        MotorBMode::Hold {}
    }
}

impl MotorBMode {
    /// The validated curve (`None` for [`MotorBMode::Hold`]); `key` names the points.
    pub fn curve(&self, key: &str) -> Result<Option<LengthCurve>, ProtocolError> {
        match self {
            MotorBMode::Hold {} => Ok(None),
            MotorBMode::Curve { points } => LengthCurve::new(key, points).map(Some),
        }
    }
}

impl LengthCurve {
    /// Check `points` (key prefix `key`, e.g. `cyclic_flexion.motor_b.points`).
    pub fn new(key: &str, points: &[[f64; 2]]) -> Result<Self, ProtocolError> {
        if points.len() < 2 || points.len() > MAX_CURVE_POINTS {
            return Err(ProtocolError::invalid(
                key,
                format!("{} points", points.len()),
                format!("needs 2..={MAX_CURVE_POINTS} points"),
            ));
        }
        for (i, [x, y]) in points.iter().enumerate() {
            finite(&format!("{key}[{i}]"), *x)?;
            finite(&format!("{key}[{i}]"), *y)?;
            if y.abs() > MAX_CURVE_OFFSET_B_DEG {
                return Err(ProtocolError::invalid(
                    &format!("{key}[{i}]"),
                    y,
                    format!("B offset must be within +-{MAX_CURVE_OFFSET_B_DEG} deg"),
                ));
            }
        }
        for (i, w) in points.windows(2).enumerate() {
            let ([x0, y0], [x1, y1]) = (w[0], w[1]);
            let k = format!("{key}[{}]", i + 1);
            if x1 <= x0 {
                return Err(ProtocolError::invalid(
                    &k,
                    x1,
                    "angles of A must strictly increase",
                ));
            }
            let slope = (y1 - y0) / (x1 - x0);
            if !slope.is_finite() || slope.abs() > MAX_CURVE_SLOPE {
                return Err(ProtocolError::invalid(
                    &k,
                    format!("slope {slope}"),
                    format!("slope must be within +-{MAX_CURVE_SLOPE} deg B per deg A"),
                ));
            }
        }
        Ok(LengthCurve {
            points: points.to_vec(),
        })
    }

    /// B offset at `x_deg` (angle A from neutral), deg.
    pub fn offset_deg(&self, x_deg: f64) -> f64 {
        let p = &self.points;
        let (first, last) = (p[0], p[p.len() - 1]);
        if x_deg.is_nan() || x_deg <= first[0] {
            return first[1];
        }
        if x_deg >= last[0] {
            return last[1];
        }
        let i = p.partition_point(|q| q[0] <= x_deg).clamp(1, p.len() - 1);
        let ([x0, y0], [x1, y1]) = (p[i - 1], p[i]);
        y0 + (y1 - y0) * (x_deg - x0) / (x1 - x0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_and_clamps() {
        let c = LengthCurve::new("c", &[[0.0, 0.0], [10.0, 5.0], [20.0, 5.0]]).unwrap();
        assert_eq!(c.offset_deg(-5.0), 0.0);
        assert_eq!(c.offset_deg(5.0), 2.5);
        assert_eq!(c.offset_deg(15.0), 5.0);
        assert_eq!(c.offset_deg(99.0), 5.0);
        assert_eq!(c.offset_deg(f64::NAN), 0.0);
    }

    #[test]
    fn refuses_bad_tables_naming_the_point() {
        let bad: &[(&[[f64; 2]], &str)] = &[
            (&[[0.0, 0.0]], "c"),
            (&[[0.0, 0.0], [0.0, 1.0]], "c[1]"),
            (&[[0.0, 0.0], [-1.0, 0.0]], "c[1]"),
            (&[[0.0, 0.0], [1.0, 5.0]], "c[1]"),
            (&[[0.0, f64::NAN], [1.0, 0.0]], "c[0]"),
            (&[[0.0, 0.0], [f64::INFINITY, 0.0]], "c[1]"),
            (&[[0.0, 0.0], [100.0, 40.0]], "c[1]"),
        ];
        for (pts, key) in bad {
            let e = LengthCurve::new("c", pts).unwrap_err();
            assert_eq!(e.key(), Some(*key), "{pts:?}: {e}");
        }
    }
}
