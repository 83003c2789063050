//! Derived stiffness figures of a fitted branch (paper sect. 3.1.2, table 9).
//!
//! `k_TP` (the parameter), `k_lin = (M(phi_TP + 5) - M(phi_TP)) / 5`, the tangent slopes
//! `k_TP+5`, `k_TP+15` at `phi_TP + 5 deg` and `+ 15 deg`, and the zero-torque angle `phi_M0` with its
//! slope `k_M0`. `phi_M0` is searched in and near the data: over `[min(phi) - Δphi, max(phi) + Δphi]`,
//! on a grid of [`ROOT_GRID_CELLS`] cells, then refined by bisection to [`ROOT_TOL_DEG`].
//!
//! The working-point figures exist only where the branch has data: a slope at `phi_TP + 15 deg`
//! of a branch that ends before it would be eq. (2) extrapolated, not the subject's stiffness
//! (`None`: beyond the data).

use super::eq2::Eq2Params;

/// Offset of the first working point from the turning point, deg (sect. 3.1.2).
pub const TP_PLUS_5_DEG: f64 = 5.0;
/// Offset of the second working point from the turning point, deg (sect. 3.1.2).
pub const TP_PLUS_15_DEG: f64 = 15.0;
/// Grid cells scanned for a sign change of M when searching `phi_M0`.
pub const ROOT_GRID_CELLS: usize = 512;
/// Bisection tolerance on `phi_M0`, deg.
pub const ROOT_TOL_DEG: f64 = 1e-10;

/// Why there is no zero-torque angle.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum NoRoot {
    /// M does not change sign over the searched interval.
    #[error("M has no zero in [{lo_deg}, {hi_deg}] deg (M from {m_lo_nm} to {m_hi_nm} N m)")]
    NoSignChange {
        /// Start of the searched interval, deg.
        lo_deg: f64,
        /// End of the searched interval, deg.
        hi_deg: f64,
        /// M at the start, N m.
        m_lo_nm: f64,
        /// M at the end, N m.
        m_hi_nm: f64,
    },
    /// M changes sign more than once (only possible for non-monotone parameters).
    #[error("M changes sign {0} times: the zero-torque angle is ambiguous")]
    Ambiguous(usize),
    /// The parameters or the data range are not finite.
    #[error("parameters or data range are not finite")]
    NonFinite,
}

/// The figures of one branch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Figures {
    /// `k_TP`, the fitted parameter, N m / deg (the slope at TP for `nu > 1`).
    pub k_tp: f64,
    /// Finite-difference slope between `phi_TP` and `phi_TP + 5 deg`, N m / deg (`None`: one of
    /// the two beyond the data).
    pub k_lin: Option<f64>,
    /// Slope at `phi_TP + 5 deg`, N m / deg (`None`: beyond the data).
    pub k_tp_plus5: Option<f64>,
    /// Slope at `phi_TP + 15 deg`, N m / deg (`None`: beyond the data).
    pub k_tp_plus15: Option<f64>,
    /// Slope at the zero-torque angle, N m / deg.
    pub k_m0: Result<f64, NoRoot>,
    /// Zero-torque angle `phi_M0`, deg.
    pub phi_m0_deg: Result<f64, NoRoot>,
}

impl Figures {
    /// Figures of `p` for data spanning `[phi_min_deg, phi_max_deg]`.
    pub fn of(p: &Eq2Params, phi_min_deg: f64, phi_max_deg: f64) -> Self {
        let tp = p.phi_tp_deg;
        let phi_m0_deg = zero_torque_deg(p, phi_min_deg, phi_max_deg);
        let inside = |phi: f64| (phi_min_deg..=phi_max_deg).contains(&phi);
        let (tp5, tp15) = (tp + TP_PLUS_5_DEG, tp + TP_PLUS_15_DEG);
        Self {
            k_tp: p.k_tp,
            k_lin: (inside(tp) && inside(tp5)).then(|| (p.eval(tp5) - p.eval(tp)) / TP_PLUS_5_DEG),
            k_tp_plus5: inside(tp5).then(|| p.slope(tp5)),
            k_tp_plus15: inside(tp15).then(|| p.slope(tp15)),
            k_m0: phi_m0_deg.map(|phi| p.slope(phi)),
            phi_m0_deg,
        }
    }
}

/// The angle where eq. (2) crosses zero torque, searched in and near `[phi_min_deg, phi_max_deg]`.
pub fn zero_torque_deg(p: &Eq2Params, phi_min_deg: f64, phi_max_deg: f64) -> Result<f64, NoRoot> {
    let span = phi_max_deg - phi_min_deg;
    let (lo, hi) = (phi_min_deg - span, phi_max_deg + span);
    let finite = p.to_array().iter().all(|v| v.is_finite());
    if !finite || !lo.is_finite() || !hi.is_finite() || hi < lo {
        return Err(NoRoot::NonFinite);
    }
    let at = |i: usize| lo + (hi - lo) * i as f64 / ROOT_GRID_CELLS as f64;
    let mut brackets = Vec::new();
    let mut prev = (at(0), p.eval(at(0)));
    if prev.1 == 0.0 {
        brackets.push((prev.0, prev.0));
    }
    for i in 1..=ROOT_GRID_CELLS {
        let x = at(i);
        let m = p.eval(x);
        if m == 0.0 {
            brackets.push((x, x));
        } else if prev.1 != 0.0 && (m > 0.0) != (prev.1 > 0.0) {
            brackets.push((prev.0, x));
        }
        prev = (x, m);
    }
    match brackets.len() {
        0 => Err(NoRoot::NoSignChange {
            lo_deg: lo,
            hi_deg: hi,
            m_lo_nm: p.eval(lo),
            m_hi_nm: p.eval(hi),
        }),
        1 => Ok(bisect(p, brackets[0].0, brackets[0].1)),
        k => Err(NoRoot::Ambiguous(k)),
    }
}

fn bisect(p: &Eq2Params, mut a: f64, mut b: f64) -> f64 {
    let mut fa = p.eval(a);
    for _ in 0..200 {
        if b - a <= ROOT_TOL_DEG {
            break;
        }
        let mid = 0.5 * (a + b);
        let fm = p.eval(mid);
        if fm == 0.0 {
            return mid;
        }
        if (fm > 0.0) == (fa > 0.0) {
            a = mid;
            fa = fm;
        } else {
            b = mid;
        }
    }
    0.5 * (a + b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_of_a_convex_branch() {
        let p = Eq2Params {
            c: 0.01,
            phi_tp_deg: -15.0,
            nu: 2.0,
            k_tp: 0.2,
            m_tp_nm: 2.0,
        };
        let f = Figures::of(&p, -30.0, 10.0);
        assert_eq!(f.k_tp, 0.2);
        assert!((f.k_lin.unwrap() - (0.01 * 5.0 + 0.2)).abs() < 1e-12);
        assert!((f.k_tp_plus5.unwrap() - (0.01 * 2.0 * 5.0 + 0.2)).abs() < 1e-12);
        assert!((f.k_tp_plus15.unwrap() - (0.01 * 2.0 * 15.0 + 0.2)).abs() < 1e-12);
        let phi0 = f.phi_m0_deg.unwrap();
        assert!(p.eval(phi0).abs() < 1e-9, "M(phi0) = {}", p.eval(phi0));
        // Below TP: -0.01 x² + 0.2 x + 2 = 0 with x < 0  ->  x = 10 - sqrt(300)
        assert!((phi0 - (-15.0 + 10.0 - 300f64.sqrt())).abs() < 1e-8);
        assert!((f.k_m0.unwrap() - p.slope(phi0)).abs() < 1e-15);
    }

    #[test]
    fn no_root_near_the_data_is_a_reason() {
        let p = Eq2Params {
            c: 0.001,
            phi_tp_deg: 0.0,
            nu: 1.5,
            k_tp: 0.01,
            m_tp_nm: 50.0,
        };
        assert!(matches!(
            zero_torque_deg(&p, -10.0, 10.0),
            Err(NoRoot::NoSignChange { .. })
        ));
        let mut q = p;
        q.m_tp_nm = f64::NAN;
        assert_eq!(zero_torque_deg(&q, -10.0, 10.0), Err(NoRoot::NonFinite));
    }
}
