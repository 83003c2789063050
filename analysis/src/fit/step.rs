//! The turning point of a fit whose power term has become a step.
//!
//! With `nu` near zero, `C sign(phi - phi_TP) |phi - phi_TP|^nu` is a step of height `2 C` at
//! `phi_TP`. The sum of squares is then flat in `phi_TP` between two samples, and its gradient
//! with respect to `phi_TP` vanishes: a gradient solver (ours, or Octave's `lsqcurvefit`) leaves
//! `phi_TP` in whichever gap it reached when `nu` fell, a choice of path, not of the data. Here the
//! gaps are searched instead: for `nu` and `phi_TP` fixed the model is linear in `C`, `k_TP` and
//! `M_TP`, so each candidate `phi_TP` (every gap between neighbouring samples) gets its exact
//! bounded linear least-squares solution, and the best one is handed back for a final polish.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use crate::eq2::N_PARAMS;
use crate::lm::Bounds;

/// Below this `nu` the power term counts as a step (its values over a branch's degrees differ from
/// `±1` by a few per cent at most), and the turning point is searched over the gaps.
pub const STEP_NU: f64 = 0.01;

/// Index of the linear parameters `C`, `k_TP`, `M_TP` in the paper's order.
const LINEAR: [usize; 3] = [0, 3, 4];

/// The best parameters with `nu` held at `p[2]` and `phi_TP` in a gap between samples, with their
/// summed squared residual; `None` when no candidate is feasible.
pub fn best_gap(
    phi_deg: &[f64],
    torque_nm: &[f64],
    p: &[f64; N_PARAMS],
    bounds: &Bounds<N_PARAMS>,
) -> Option<([f64; N_PARAMS], f64)> {
    let nu = p[2];
    let mut sorted: Vec<f64> = phi_deg.to_vec();
    sorted.sort_by(f64::total_cmp);
    sorted.dedup();
    let candidates = sorted
        .windows(2)
        .map(|w| 0.5 * (w[0] + w[1]))
        .filter(|tp| (bounds.lower[1]..=bounds.upper[1]).contains(tp));
    let mut best: Option<([f64; N_PARAMS], f64)> = None;
    for tp in candidates {
        let Some((lin, ssr)) = linear_part(phi_deg, torque_nm, tp, nu, bounds) else {
            continue;
        };
        if best.as_ref().is_none_or(|(_, s)| ssr < *s) {
            best = Some(([lin[0], tp, nu, lin[1], lin[2]], ssr));
        }
    }
    best
}

/// The bounded least-squares `C`, `k_TP`, `M_TP` for fixed `phi_TP` and `nu`, and their summed
/// squared residual: the normal equations of the three columns, solved over every active set of
/// the box (each parameter free, on its lower or on its upper bound) and the best feasible kept.
fn linear_part(
    phi_deg: &[f64],
    torque_nm: &[f64],
    tp: f64,
    nu: f64,
    bounds: &Bounds<N_PARAMS>,
) -> Option<([f64; 3], f64)> {
    let mut a = Matrix3::<f64>::zeros();
    let mut b = Vector3::<f64>::zeros();
    let mut mm = 0.0;
    for (phi, m) in phi_deg.iter().zip(torque_nm) {
        let x = phi - tp;
        let power = if x == 0.0 {
            0.0
        } else {
            x.signum() * x.abs().powf(nu)
        };
        let col = Vector3::new(power, x, 1.0);
        a += col * col.transpose();
        b += col * *m;
        mm += m * m;
    }
    let lo = LINEAR.map(|i| bounds.lower[i]);
    let hi = LINEAR.map(|i| bounds.upper[i]);
    let ssr = |q: &Vector3<f64>| mm - 2.0 * b.dot(q) + (q.transpose() * a * q)[(0, 0)];
    let mut best: Option<(Vector3<f64>, f64)> = None;
    // 0: free, 1: on the lower bound, 2: on the upper bound.
    for code in 0..27usize {
        let states = [code % 3, (code / 3) % 3, code / 9];
        let mut q = Vector3::zeros();
        let free: Vec<usize> = (0..3).filter(|&j| states[j] == 0).collect();
        for j in 0..3 {
            q[j] = match states[j] {
                1 => lo[j],
                2 => hi[j],
                _ => 0.0,
            };
        }
        if !free.is_empty() {
            let k = free.len();
            let fixed = a * q;
            let af = DMatrix::from_fn(k, k, |r, c| a[(free[r], free[c])]);
            let bf = DVector::from_fn(k, |r, _| b[free[r]] - fixed[free[r]]);
            let Some(sol) = af.cholesky().map(|ch| ch.solve(&bf)) else {
                continue;
            };
            for (r, &j) in free.iter().enumerate() {
                q[j] = sol[r];
            }
        }
        if (0..3).any(|j| !(lo[j]..=hi[j]).contains(&q[j])) {
            continue;
        }
        let s = ssr(&q);
        if s.is_finite() && best.as_ref().is_none_or(|(_, bs)| s < *bs) {
            best = Some((q, s));
        }
    }
    best.map(|(q, s)| ([q[0], q[1], q[2]], s.max(0.0)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eq2::Eq2Params;

    fn ssr(phi: &[f64], m: &[f64], p: &[f64; N_PARAMS]) -> f64 {
        let q = Eq2Params::from_array(*p);
        phi.iter()
            .zip(m)
            .map(|(x, y)| (q.eval(*x) - y).powi(2))
            .sum()
    }

    fn wide() -> Bounds<N_PARAMS> {
        Bounds {
            lower: [0.0, -50.0, 0.0, 0.0, -100.0],
            upper: [10.0, 50.0, 10.0, 10.0, 100.0],
        }
    }

    #[test]
    fn a_step_in_the_data_is_found_in_its_gap() {
        let phi: Vec<f64> = (0..100).map(|i| -30.0 + 0.4 * f64::from(i)).collect();
        let truth = [0.5, -7.1, 0.0, 0.2, 1.0];
        let m: Vec<f64> = phi
            .iter()
            .map(|x| Eq2Params::from_array(truth).eval(*x))
            .collect();
        // Start the search from a turning point far from the truth.
        let start = [0.1, 10.0, 0.0, 0.1, 0.0];
        let (p, s) = best_gap(&phi, &m, &start, &wide()).unwrap();
        assert!((p[1] - (-7.0)).abs() < 0.21, "{p:?}");
        assert!(s < 1e-18, "{s}");
        assert!(
            (p[0] - 0.5).abs() < 1e-9 && (p[3] - 0.2).abs() < 1e-9,
            "{p:?}"
        );
    }

    #[test]
    fn the_reported_sum_of_squares_is_that_of_the_parameters() {
        let phi: Vec<f64> = (0..60).map(|i| -20.0 + 0.5 * f64::from(i)).collect();
        let m: Vec<f64> = phi
            .iter()
            .enumerate()
            .map(|(i, x)| 0.3 * x + if i % 3 == 0 { 0.2 } else { -0.1 })
            .collect();
        let (p, s) = best_gap(&phi, &m, &[0.0, 0.0, 0.005, 0.0, 0.0], &wide()).unwrap();
        assert!(
            (s - ssr(&phi, &m, &p)).abs() <= 1e-9 * s.max(1.0),
            "{s} {p:?}"
        );
    }

    #[test]
    fn the_bounds_hold() {
        let phi: Vec<f64> = (0..50).map(f64::from).collect();
        // A falling line: k_TP would want to be negative; its lower bound 0 holds it.
        let m: Vec<f64> = phi.iter().map(|x| 5.0 - 0.2 * x).collect();
        let b = wide();
        let (p, _) = best_gap(&phi, &m, &[0.0, 0.0, 0.0, 0.0, 0.0], &b).unwrap();
        for i in 0..N_PARAMS {
            assert!(b.lower[i] <= p[i] && p[i] <= b.upper[i], "{i}: {p:?}");
        }
    }
}
