//! The linear least-squares line `M = A0 * phi + B0` through a branch (paper sect. 2.4.1).
//!
//! It gives the fit's initial guesses and bounds: `A0` is the mean slope, `phi0 = -B0 / A0` the
//! angle of zero torque. Computed on centred data with nalgebra vectors (the same solution as Octave's `[phi 1] \ M`).

/// A fitted line `torque_nm = a0 * phi_deg + b0_nm`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// Mean slope `A0`, N m / deg.
    pub a0: f64,
    /// Intercept `B0`, N m.
    pub b0_nm: f64,
}

/// Why no line could be fitted.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum RegressionError {
    /// Angle and torque slices differ in length.
    #[error("{phi} angles but {torque} torques")]
    LengthMismatch {
        /// Number of angles.
        phi: usize,
        /// Number of torques.
        torque: usize,
    },
    /// Fewer than two samples.
    #[error("{0} samples; a line needs at least 2")]
    TooFewSamples(usize),
    /// A sample is NaN or infinite.
    #[error("non-finite value at sample {0}")]
    NonFinite(usize),
    /// All angles are equal: the slope is undefined.
    #[error("all angles are equal: zero angle range")]
    ZeroAngleRange,
}

impl Line {
    /// Least-squares line through `(phi_deg[i], torque_nm[i])`.
    pub fn fit(phi_deg: &[f64], torque_nm: &[f64]) -> Result<Self, RegressionError> {
        if phi_deg.len() != torque_nm.len() {
            return Err(RegressionError::LengthMismatch {
                phi: phi_deg.len(),
                torque: torque_nm.len(),
            });
        }
        let n = phi_deg.len();
        if n < 2 {
            return Err(RegressionError::TooFewSamples(n));
        }
        if let Some(i) = (0..n).find(|&i| !phi_deg[i].is_finite() || !torque_nm[i].is_finite()) {
            return Err(RegressionError::NonFinite(i));
        }
        // The normal equations of the centred design [phi - mean(phi), 1] are diagonal: the slope
        // is a ratio of two dot products (nalgebra vectors), exact for a flat line.
        let phi = nalgebra::DVector::<f64>::from_column_slice(phi_deg);
        let m = nalgebra::DVector::<f64>::from_column_slice(torque_nm);
        let (mean_phi, mean_m) = (phi.mean(), m.mean());
        let dx = phi.add_scalar(-mean_phi);
        let sxx = dx.norm_squared();
        if !sxx.is_finite() || sxx <= 0.0 {
            return Err(RegressionError::ZeroAngleRange);
        }
        let a0 = dx.dot(&m.add_scalar(-mean_m)) / sxx;
        Ok(Self {
            a0,
            b0_nm: mean_m - a0 * mean_phi,
        })
    }

    /// Angle of zero torque `phi0 = -B0 / A0`, deg; `None` for a flat line.
    pub fn zero_torque_deg(&self) -> Option<f64> {
        let phi0 = -self.b0_nm / self.a0;
        (self.a0 != 0.0 && phi0.is_finite()).then_some(phi0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_line_is_recovered() {
        let phi: Vec<f64> = (0..20).map(|i| -30.0 + i as f64).collect();
        let m: Vec<f64> = phi.iter().map(|p| 0.4 * p + 6.0).collect();
        let l = Line::fit(&phi, &m).unwrap();
        assert!((l.a0 - 0.4).abs() < 1e-12 && (l.b0_nm - 6.0).abs() < 1e-10);
        assert!((l.zero_torque_deg().unwrap() + 15.0).abs() < 1e-10);
    }

    #[test]
    fn degenerate_inputs_give_reasons() {
        assert_eq!(
            Line::fit(&[1.0], &[1.0]),
            Err(RegressionError::TooFewSamples(1))
        );
        assert_eq!(
            Line::fit(&[1.0, 1.0], &[1.0, 2.0]),
            Err(RegressionError::ZeroAngleRange)
        );
        assert_eq!(
            Line::fit(&[1.0, f64::NAN], &[1.0, 2.0]),
            Err(RegressionError::NonFinite(1))
        );
        let flat = Line::fit(&[1.0, 2.0], &[3.0, 3.0]).unwrap();
        assert_eq!(flat.zero_torque_deg(), None);
    }
}
