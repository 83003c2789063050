//! Savitzky-Golay smoothing of first order with a symmetric odd window (paper sect. 2.3.3:
//! 51 samples for angles, 21 for torques, on the uniformly sampled 50 Hz signals).
//!
//! Inside the signal, a first-order fit over a symmetric window evaluated at its centre is the
//! window's mean. **Edges**: the first and last `window / 2` samples take the value of the straight
//! line fitted to the first (last) full window, evaluated at their own position. This is what Octave's
//! `sgolayfilt` does (the paper's tool; the end-to-end cross-check compares every row with it),
//! keeps the output as long as the input and does not bias the ends of a ramp the way shrinking
//! windows or zero padding would. The coefficients of any order come from nalgebra ([`Filter`]).

/// Window for angle signals, samples (sect. 2.3.3).
pub const ANGLE_WINDOW: usize = 51;
/// Window for torque signals, samples (sect. 2.3.3).
pub const TORQUE_WINDOW: usize = 21;

/// Why a signal could not be smoothed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SavgolError {
    /// The window is even or shorter than 3.
    #[error("window {0} must be odd and at least 3")]
    BadWindow(usize),
    /// The signal is shorter than the window.
    #[error("signal of {len} samples is shorter than the window of {window}")]
    TooShort {
        /// Samples in the signal.
        len: usize,
        /// The window.
        window: usize,
    },
    /// A sample is NaN or infinite (it would spread over a whole window).
    #[error("non-finite sample at index {0}")]
    NonFinite(usize),
}

/// The polynomial order of the paper's filter (sect. 2.3.3).
pub const FIRST_ORDER: usize = 1;

/// A Savitzky-Golay filter: the least-squares polynomial of `order` over an odd window, as
/// coefficients (nalgebra: the hat matrix `Q Qᵀ` of the window's Vandermonde matrix `A = Q R`).
#[derive(Debug, Clone)]
pub struct Filter {
    window: usize,
    /// Row `j`: the weights giving the polynomial's value at window position `j`.
    hat: nalgebra::DMatrix<f64>,
}

impl Filter {
    /// The filter of `order` (below `window`) over the odd `window`.
    pub fn new(window: usize, order: usize) -> Result<Self, SavgolError> {
        if window < 3 || window.is_multiple_of(2) || order >= window {
            return Err(SavgolError::BadWindow(window));
        }
        let half = (window / 2) as f64;
        // Positions scaled to [-1, 1] keep the Vandermonde matrix well conditioned.
        let a = nalgebra::DMatrix::<f64>::from_fn(window, order + 1, |j, k| {
            ((j as f64 - half) / half).powi(k as i32)
        });
        let q = a.qr().q();
        Ok(Self {
            window,
            hat: &q * q.transpose(),
        })
    }

    /// `x` filtered; as long as `x`. Inside, each sample is the centre value of the polynomial
    /// fitted to the window around it; the first and last `window / 2` samples take the value of
    /// the polynomial fitted to the first (last) whole window at their own position, as Octave's
    /// `sgolayfilt` does.
    pub fn apply(&self, x: &[f64]) -> Result<Vec<f64>, SavgolError> {
        let window = self.window;
        if x.len() < window {
            return Err(SavgolError::TooShort {
                len: x.len(),
                window,
            });
        }
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            return Err(SavgolError::NonFinite(i));
        }
        let half = window / 2;
        let n = x.len();
        // The hat matrix is symmetric: row j is column j, contiguous in nalgebra's storage.
        let row = |j: usize, w: &[f64]| -> f64 {
            self.hat.column(j).iter().zip(w).map(|(c, v)| c * v).sum()
        };
        let mut y = vec![0.0; n];
        for (i, yi) in y.iter_mut().enumerate().take(n - half).skip(half) {
            *yi = row(half, &x[i - half..=i + half]);
        }
        for j in 0..half {
            y[j] = row(j, &x[..window]);
            y[n - half + j] = row(half + 1 + j, &x[n - window..]);
        }
        Ok(y)
    }
}

/// First-order Savitzky-Golay smoothing of `x` with the odd `window` (sect. 2.3.3); output as long
/// as `x`.
pub fn smooth(x: &[f64], window: usize) -> Result<Vec<f64>, SavgolError> {
    Filter::new(window, FIRST_ORDER)?.apply(x)
}

/// [`smooth`] applied to every maximal run of finite samples of `x` separately.
///
/// Non-finite samples stay NaN, and so does every run shorter than `window` (it cannot be filtered
/// as the paper does), so a gap never spreads and never passes unfiltered. An invalid `window`
/// gives an all-NaN output.
pub fn smooth_finite_runs(x: &[f64], window: usize) -> Vec<f64> {
    let mut y = vec![f64::NAN; x.len()];
    let mut i = 0;
    while i < x.len() {
        if !x[i].is_finite() {
            i += 1;
            continue;
        }
        let mut j = i;
        while j < x.len() && x[j].is_finite() {
            j += 1;
        }
        if let Ok(run) = smooth(&x[i..j], window) {
            y[i..j].copy_from_slice(&run);
        }
        i = j;
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_passes_unchanged_including_edges() {
        let x: Vec<f64> = (0..80).map(|i| 0.2 * i as f64 - 3.0).collect();
        let y = smooth(&x, ANGLE_WINDOW).unwrap();
        for (a, b) in x.iter().zip(&y) {
            assert!((a - b).abs() < 1e-12, "{a} {b}");
        }
    }

    #[test]
    fn interior_is_the_window_mean_and_noise_shrinks() {
        // Deterministic alternating noise on a constant: the 21-window mean leaves 1/21 of it.
        let x: Vec<f64> = (0..100)
            .map(|i| 5.0 + if i % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let y = smooth(&x, TORQUE_WINDOW).unwrap();
        for v in &y[10..90] {
            assert!((v - 5.0).abs() <= 1.0 / 21.0 + 1e-12);
        }
        assert!((y[50] - x[40..=60].iter().sum::<f64>() / 21.0).abs() < 1e-12);
    }

    #[test]
    fn finite_runs_are_smoothed_separately() {
        let mut x: Vec<f64> = (0..40).map(f64::from).collect();
        x[25] = f64::NAN;
        let y = smooth_finite_runs(&x, 5);
        for i in 0..25 {
            assert!((y[i] - x[i]).abs() < 1e-12);
        }
        assert!(y[25].is_nan());
        for i in 26..40 {
            assert!((y[i] - x[i]).abs() < 1e-12);
        }
        let y = smooth_finite_runs(&x, 21);
        assert!(y[..25].iter().all(|v| v.is_finite()));
        assert!(
            y[25..].iter().all(|v| v.is_nan()),
            "run of 14 < 21 stays NaN"
        );
        assert!(smooth_finite_runs(&x, 4).iter().all(|v| v.is_nan()));
    }

    #[test]
    fn a_quadratic_filter_keeps_a_parabola_and_matches_sgolayfilt_coefficients() {
        // sgolay(2, 5) of Octave's signal package, centre row: [-3 12 17 12 -3] / 35.
        let f = Filter::new(5, 2).unwrap();
        let centre = [-3.0, 12.0, 17.0, 12.0, -3.0].map(|c| c / 35.0);
        for (c, e) in f.hat.row(2).iter().zip(centre) {
            assert!((c - e).abs() < 1e-14, "{c} {e}");
        }
        let x: Vec<f64> = (0..30)
            .map(|i| 0.5 * (i as f64).powi(2) - 3.0 * i as f64)
            .collect();
        for (a, b) in x.iter().zip(f.apply(&x).unwrap()) {
            assert!((a - b).abs() < 1e-9, "{a} {b}");
        }
    }

    #[test]
    fn bad_inputs_give_reasons() {
        assert_eq!(smooth(&[0.0; 10], 4), Err(SavgolError::BadWindow(4)));
        assert_eq!(smooth(&[0.0; 10], 1), Err(SavgolError::BadWindow(1)));
        assert_eq!(
            smooth(&[0.0; 10], 21),
            Err(SavgolError::TooShort {
                len: 10,
                window: 21
            })
        );
        let mut x = vec![0.0; 30];
        x[7] = f64::NAN;
        assert_eq!(smooth(&x, 21), Err(SavgolError::NonFinite(7)));
        let y = smooth(&[1.0, 2.0, 3.0], 3).unwrap();
        assert!(
            y.iter()
                .zip([1.0, 2.0, 3.0])
                .all(|(a, b)| (a - b).abs() < 1e-14),
            "{y:?}"
        );
    }
}
