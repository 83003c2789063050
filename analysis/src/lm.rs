//! A bounded Levenberg-Marquardt least-squares solver for a handful of parameters.
//!
//! Projected LM with an active set: a parameter that sits on a bound while the gradient pushes it
//! outwards is frozen for the step; the step of the free parameters is computed in the coordinates
//! where every Jacobian column has unit norm (Marquardt's scaling `D = diag(JᵀJ)`), from the
//! eigen-decomposition of the scaled `JᵀJ` (nalgebra), damped as GNU Octave's `lsqcurvefit` damps
//! it ([`Damping::Octave`], the default) or as textbook LM ([`Damping::Marquardt`]); the trial
//! point is projected onto the box, and the step is kept when the sum of squared residuals drops
//! (the dampings tried are Octave's table around the last kept one). Iterates are always feasible.
//!
//! Stopping, as `lsqcurvefit` and MINPACK do, on whichever comes first ([`LmStop`]):
//! - an accepted step reduced the summed squared residuals `S` by less than `ftol * S` (Octave's
//!   `TolFun`; the paper sets 1e-10, sect. 2.4.1);
//! - an accepted step moved every parameter by less than `xtol * max(|p_i|, 1)` (`TolX`, 1e-10);
//! - first-order optimality: the residuals are orthogonal to every free Jacobian column to within
//!   the cosine `gtol` (MINPACK's `gtol`);
//! - the projected gradient vanishes exactly, or no step decreases `S` any more at a stationary
//!   point ([`LmStop::Stationary`]).
//!
//! Requiring the step *and* the reduction to be small at once (the rule before issue 15) let a
//! run crawl along a flat valley for its whole budget where Octave stops after about 100 iterations.

// Index loops read like the linear algebra they implement.
#![allow(clippy::needless_range_loop)]

/// The Jacobian `d r_i / d p_k` of `m` residuals by `N` parameters: `m` rows, stored column by
/// column.
pub type Jacobian<const N: usize> = nalgebra::OMatrix<f64, nalgebra::Dyn, nalgebra::Const<N>>;

/// A least-squares problem with `N` parameters: residuals and their Jacobian.
pub trait LeastSquares<const N: usize> {
    /// Number of residuals.
    fn residual_count(&self) -> usize;
    /// Residuals at `p` written into `r` (`r.len() == self.len()`).
    fn residuals(&self, p: &[f64; N], r: &mut [f64]);
    /// Residuals and their Jacobian at `p` (`jac` has one row per residual).
    fn residuals_and_jacobian(&self, p: &[f64; N], r: &mut [f64], jac: &mut Jacobian<N>);
}

/// Box constraints `lower <= p <= upper`, element-wise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds<const N: usize> {
    /// Lower bounds.
    pub lower: [f64; N],
    /// Upper bounds.
    pub upper: [f64; N],
}

impl<const N: usize> Bounds<N> {
    /// `p` projected onto the box.
    pub fn project(&self, p: [f64; N]) -> [f64; N] {
        let mut q = p;
        for i in 0..N {
            q[i] = q[i].max(self.lower[i]).min(self.upper[i]);
        }
        q
    }
}

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmOptions {
    /// Relative reduction of `S` in an accepted step under which the run has converged (`TolFun`).
    pub ftol: f64,
    /// Relative parameter step (to `max(|p_i|, 1)`) under which the run has converged (`TolX`).
    pub xtol: f64,
    /// Largest cosine between the residuals and a free Jacobian column accepted as optimal.
    pub gtol: f64,
    /// Maximum number of iterations (Jacobian evaluations).
    pub max_iterations: usize,
    /// How the damping shapes the step.
    pub damping: Damping,
}

impl Default for LmOptions {
    fn default() -> Self {
        Self {
            ftol: 1e-10,
            xtol: 1e-10,
            gtol: OPTIMAL_COSINE,
            max_iterations: 2000,
            damping: Damping::default(),
        }
    }
}

/// Why the solver stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LmStop {
    /// The last accepted step reduced `S` by less than `ftol` relative.
    SmallReduction,
    /// The last accepted step moved every parameter by less than `xtol` relative.
    SmallStep,
    /// First-order optimality: every free Jacobian column is orthogonal to the residuals to within
    /// `gtol`.
    Optimal,
    /// The projected gradient is exactly zero (an exact fit or a vertex of the box).
    ZeroGradient,
    /// No step decreases the residuals any more and the residuals are orthogonal to every free
    /// Jacobian column to within [`STATIONARY_COSINE`]: the minimum to machine precision (the final,
    /// rejected step changed nothing).
    Stationary,
    /// No damping made the residuals decrease although the gradient does not vanish (a kink).
    NoDecrease,
    /// The iteration budget ran out.
    MaxIterations,
    /// The residuals at the starting point are not finite.
    NonFiniteStart,
}

impl LmStop {
    /// Whether the stop satisfies the convergence criterion.
    pub fn converged(self) -> bool {
        matches!(
            self,
            LmStop::SmallReduction
                | LmStop::SmallStep
                | LmStop::Optimal
                | LmStop::ZeroGradient
                | LmStop::Stationary
        )
    }
}

/// Result of a solver run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmReport<const N: usize> {
    /// Final parameters (always inside the bounds).
    pub params: [f64; N],
    /// Sum of squared residuals at `params`.
    pub sum_sq: f64,
    /// Iterations used.
    pub iterations: usize,
    /// Why it stopped.
    pub stop: LmStop,
}

const LAMBDA_MAX: f64 = 1e32;
/// The damping of the first iteration (optim's `__lm_svd__`: `epsLlast = 1`). Starting at 1e-3
/// saves a third of the iterations, but from the paper's initial guess of the cross-check's
/// `nu = 0.5` branch it leads into a minimum 25 times worse than Octave's: the heavily damped
/// first steps follow Octave's path into its basin.
const LAMBDA_START: f64 = 1.0;
/// The dampings tried in turn, as factors on the last kept one, and their floor (optim's
/// `__lm_svd__`: `epstab = [.1, 1, 1e2, 1e4, 1e6]`, `epsL >= 1e-7`).
const LAMBDA_TABLE: [f64; 5] = [0.1, 1.0, 1e2, 1e4, 1e6];
const LAMBDA_MIN: f64 = 1e-7;
/// Growth per further try once the table is exhausted.
const LAMBDA_GROWTH: f64 = 1e2;

/// Default `gtol`: the largest cosine between the residuals and a free Jacobian column at which a
/// run has reached first-order optimality.
pub const OPTIMAL_COSINE: f64 = 1e-8;

/// Largest `|J_iᵀ r| / (|J_i| |r|)` over free parameters accepted as stationary when no step
/// decreases the residuals any more (MINPACK's `gtol`).
pub const STATIONARY_COSINE: f64 = 1e-6;

/// MINPACK's gradient measure: the largest cosine between the residuals and a free Jacobian column.
fn max_cosine<const N: usize>(a: &[[f64; N]; N], g: &[f64; N], s: f64, free: &[bool; N]) -> f64 {
    let mut worst: f64 = 0.0;
    for i in 0..N {
        if free[i] && a[i][i] > 0.0 && s > 0.0 {
            worst = worst.max(g[i].abs() / (a[i][i] * s).sqrt());
        }
    }
    worst
}

/// Minimise `Σ r_i(p)²` over the box `bounds`, starting from `p0` (projected onto the box first).
pub fn minimize<const N: usize, P: LeastSquares<N>>(
    problem: &P,
    p0: [f64; N],
    bounds: &Bounds<N>,
    options: &LmOptions,
) -> LmReport<N> {
    let m = problem.residual_count();
    let mut p = bounds.project(p0);
    let mut r = vec![0.0; m];
    let mut r_trial = vec![0.0; m];
    let mut jac = Jacobian::<N>::zeros(m);
    let mut jac_trial = Jacobian::<N>::zeros(m);
    problem.residuals_and_jacobian(&p, &mut r, &mut jac);
    let mut s = sum_sq(&r);
    let (mut a, mut g) = normal_equations(&jac, &r);
    if !s.is_finite() || !finite_jacobian(&a) {
        return LmReport {
            params: p,
            sum_sq: s,
            iterations: 0,
            stop: LmStop::NonFiniteStart,
        };
    }
    let mut scale = [0.0; N];
    update_scale(&mut scale, &a);
    // λ is relative to the scaling D (Marquardt), so it starts dimensionless.
    let mut lambda = LAMBDA_START;
    let mut iterations = 1;
    loop {
        let free = free_set(&p, &g, bounds);
        if (0..N).all(|i| !free[i] || g[i] == 0.0) {
            return LmReport {
                params: p,
                sum_sq: s,
                iterations,
                stop: LmStop::ZeroGradient,
            };
        }
        if iterations >= options.max_iterations {
            return LmReport {
                params: p,
                sum_sq: s,
                iterations,
                stop: LmStop::MaxIterations,
            };
        }
        // Inner loop: try the dampings of Octave's table around the last kept one until a step
        // decreases S, then keep growing it a hundredfold per try up to LAMBDA_MAX.
        let system = ScaledSystem::new(&a, &g, &scale, &free, options.damping);
        let mut tries = 0usize;
        let accepted = loop {
            let factor = LAMBDA_TABLE.get(tries).copied().unwrap_or_else(|| {
                LAMBDA_TABLE[LAMBDA_TABLE.len() - 1]
                    * LAMBDA_GROWTH.powi((tries + 1 - LAMBDA_TABLE.len()) as i32)
            });
            tries += 1;
            let lambda_try = (lambda * factor).max(LAMBDA_MIN);
            if lambda_try > LAMBDA_MAX {
                break None;
            }
            let Some(delta) = system.step(lambda_try) else {
                continue;
            };
            let mut trial = p;
            for i in 0..N {
                trial[i] += delta[i];
            }
            let trial = bounds.project(trial);
            let mut h = [0.0; N];
            for i in 0..N {
                h[i] = trial[i] - p[i];
            }
            // Predicted decrease of S for the projected step under the linear model.
            let mut pred = 0.0;
            for i in 0..N {
                let mut ah = 0.0;
                for k in 0..N {
                    ah += a[i][k] * h[k];
                }
                pred -= h[i] * (2.0 * g[i] + ah);
            }
            if h.iter().all(|v| *v == 0.0) {
                // The projection ate the whole step: damp towards steepest descent.
                continue;
            }
            // With the Jacobian: its cost is the residuals' (one power per sample), and a kept
            // step needs it next.
            problem.residuals_and_jacobian(&trial, &mut r_trial, &mut jac_trial);
            let s_trial = sum_sq(&r_trial);
            if s_trial.is_finite() && s_trial < s && pred > 0.0 {
                lambda = lambda_try;
                break Some((trial, h, s_trial));
            }
        };
        let Some((trial, h, s_trial)) = accepted else {
            let stop = if max_cosine(&a, &g, s, &free) < STATIONARY_COSINE {
                LmStop::Stationary
            } else {
                LmStop::NoDecrease
            };
            return LmReport {
                params: p,
                sum_sq: s,
                iterations,
                stop,
            };
        };
        let small_step = (0..N).all(|i| h[i].abs() < options.xtol * p[i].abs().max(1.0));
        let small_reduction = (s - s_trial).abs() < options.ftol * s;
        p = trial;
        s = s_trial;
        std::mem::swap(&mut r, &mut r_trial);
        std::mem::swap(&mut jac, &mut jac_trial);
        iterations += 1;
        (a, g) = normal_equations(&jac, &r);
        if !finite_jacobian(&a) {
            return LmReport {
                params: p,
                sum_sq: s,
                iterations,
                stop: LmStop::NoDecrease,
            };
        }
        update_scale(&mut scale, &a);
        let stop = if small_reduction {
            Some(LmStop::SmallReduction)
        } else if small_step {
            Some(LmStop::SmallStep)
        } else if max_cosine(&a, &g, s, &free_set(&p, &g, bounds)) < options.gtol {
            Some(LmStop::Optimal)
        } else {
            None
        };
        if let Some(stop) = stop {
            return LmReport {
                params: p,
                sum_sq: s,
                iterations,
                stop,
            };
        }
    }
}

fn sum_sq(r: &[f64]) -> f64 {
    dot(r, r)
}

/// `JᵀJ` and `Jᵀr` from dot products of the Jacobian's columns.
///
/// Hand-written rather than nalgebra's `tr_mul`: with it the benchmark branch's whole fit took
/// 254 instead of 237 us (a 200 x 5 Jacobian, 37 products per fit).
fn normal_equations<const N: usize>(jac: &Jacobian<N>, r: &[f64]) -> ([[f64; N]; N], [f64; N]) {
    let m = jac.nrows();
    let column = |i: usize| &jac.as_slice()[i * m..(i + 1) * m];
    let mut a = [[0.0; N]; N];
    let mut g = [0.0; N];
    for i in 0..N {
        g[i] = dot(column(i), r);
        for k in i..N {
            a[i][k] = dot(column(i), column(k));
            a[k][i] = a[i][k];
        }
    }
    (a, g)
}

/// `Σ a_i b_i` with eight partial sums (independent lanes, so the compiler vectorises it).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut lanes = [0.0; 8];
    let (a8, b8) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f64 = a8
        .remainder()
        .iter()
        .zip(b8.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in a8.zip(b8) {
        for l in 0..8 {
            lanes[l] += x[l] * y[l];
        }
    }
    lanes.iter().sum::<f64>() + tail
}

/// Whether every Jacobian entry is finite, read from `JᵀJ`: a NaN or infinite entry makes its
/// column's squared norm NaN or infinite (and so does one too large to square).
fn finite_jacobian<const N: usize>(a: &[[f64; N]; N]) -> bool {
    (0..N).all(|i| a[i][i].is_finite())
}

/// Marquardt's scaling: the current diagonal of `JᵀJ`. (Moré's running maximum was tried and
/// freezes `phi_TP` after one huge `nu < 1` derivative near a sample.)
fn update_scale<const N: usize>(scale: &mut [f64; N], a: &[[f64; N]; N]) {
    for i in 0..N {
        scale[i] = a[i][i];
    }
}

/// Parameters free to move: not on a bound with the descent direction pointing outwards.
fn free_set<const N: usize>(p: &[f64; N], g: &[f64; N], bounds: &Bounds<N>) -> [bool; N] {
    let mut free = [true; N];
    for i in 0..N {
        let at_lower = p[i] <= bounds.lower[i] && g[i] > 0.0;
        let at_upper = p[i] >= bounds.upper[i] && g[i] < 0.0;
        let pinned = bounds.lower[i] >= bounds.upper[i];
        free[i] = !(at_lower || at_upper || pinned);
    }
    free
}

/// How the damping shapes a step, in the coordinates where every Jacobian column has unit norm
/// (singular values `s_i` of the scaled Jacobian, `g_i` the residuals' component along the left
/// singular vector `i`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Damping {
    /// Levenberg-Marquardt with Marquardt's scaling: `s_i g_i / (s_i² + λ)`.
    Marquardt,
    /// GNU Octave's `lm_svd_feasible` (optim's `__lm_svd__`, `lsqcurvefit`'s solver):
    /// `g_i / sqrt(s_i² + λ)`, so a nearly flat direction still gets a step of `g_i / sqrt(λ)`
    /// instead of shrinking with `s_i`; along a valley where two parameters trade off (eq. (2) at
    /// `nu ≈ 1`, where `C` and `k_TP` act alike) it reaches the bound Octave reaches.
    #[default]
    Octave,
}

/// The normal equations of one iterate in unit-column coordinates, decomposed once for every
/// damping tried from it.
struct ScaledSystem<const N: usize> {
    /// `1 / |J_i|` for free parameters, 0 for held ones.
    inv_norm: [f64; N],
    /// The scaled gradient `N Jᵀr`.
    gs: nalgebra::DVector<f64>,
    /// The scaled `N JᵀJ N`, held parameters replaced by identity rows.
    m: nalgebra::DMatrix<f64>,
    /// Its eigen-decomposition, for [`Damping::Octave`].
    eig: Option<nalgebra::SymmetricEigen<f64, nalgebra::Dyn>>,
}

impl<const N: usize> ScaledSystem<N> {
    fn new(
        a: &[[f64; N]; N],
        g: &[f64; N],
        scale: &[f64; N],
        free: &[bool; N],
        damping: Damping,
    ) -> Self {
        use nalgebra::{DMatrix, DVector};
        // Column scaling to unit norm; a parameter held on its bound gets an identity row and
        // no gradient, so its step is zero.
        let inv_norm: [f64; N] = std::array::from_fn(|i| {
            if free[i] {
                1.0 / scale[i].max(1e-300).sqrt()
            } else {
                0.0
            }
        });
        let m = DMatrix::<f64>::from_fn(N, N, |i, k| {
            if free[i] && free[k] {
                a[i][k] * inv_norm[i] * inv_norm[k]
            } else if i == k {
                1.0
            } else {
                0.0
            }
        });
        let gs = DVector::<f64>::from_fn(N, |i, _| g[i] * inv_norm[i]);
        let eig = (damping == Damping::Octave).then(|| m.clone().symmetric_eigen());
        Self {
            inv_norm,
            gs,
            m,
            eig,
        }
    }

    /// The step damped by `lambda`; `None` if it is not finite or the damped matrix is not
    /// positive definite.
    fn step(&self, lambda: f64) -> Option<[f64; N]> {
        use nalgebra::{DMatrix, DVector};
        let y = match &self.eig {
            None => {
                let damped = &self.m + DMatrix::<f64>::identity(N, N) * lambda;
                -damped.cholesky()?.solve(&self.gs)
            }
            Some(eig) => {
                let top = eig.eigenvalues.max().max(0.0);
                let coeff = eig.eigenvectors.transpose() * &self.gs;
                let w = DVector::<f64>::from_fn(N, |i, _| {
                    let sigma2 = eig.eigenvalues[i];
                    if sigma2 <= 1e-14 * top {
                        0.0
                    } else {
                        coeff[i] / (sigma2.sqrt() * (sigma2 + lambda).sqrt())
                    }
                });
                -(&eig.eigenvectors * w)
            }
        };
        let delta: [f64; N] = std::array::from_fn(|i| y[i] * self.inv_norm[i]);
        delta.iter().all(|v| v.is_finite()).then_some(delta)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rosenbrock as least squares: r = (10 (y - x²), 1 - x).
    struct Rosenbrock;
    impl LeastSquares<2> for Rosenbrock {
        fn residual_count(&self) -> usize {
            2
        }
        fn residuals(&self, p: &[f64; 2], r: &mut [f64]) {
            r[0] = 10.0 * (p[1] - p[0] * p[0]);
            r[1] = 1.0 - p[0];
        }
        fn residuals_and_jacobian(&self, p: &[f64; 2], r: &mut [f64], j: &mut Jacobian<2>) {
            self.residuals(p, r);
            *j = Jacobian::<2>::from_row_slice(&[-20.0 * p[0], 10.0, -1.0, 0.0]);
        }
    }

    #[test]
    fn finds_the_rosenbrock_minimum() {
        let b = Bounds {
            lower: [-5.0, -5.0],
            upper: [5.0, 5.0],
        };
        let rep = minimize(&Rosenbrock, [-1.2, 1.0], &b, &LmOptions::default());
        assert!(rep.stop.converged(), "{rep:?}");
        assert!((rep.params[0] - 1.0).abs() < 1e-8 && (rep.params[1] - 1.0).abs() < 1e-8);
    }

    #[test]
    fn stops_on_an_active_bound() {
        let b = Bounds {
            lower: [-5.0, -5.0],
            upper: [0.5, 5.0],
        };
        let rep = minimize(&Rosenbrock, [-1.2, 1.0], &b, &LmOptions::default());
        assert!(rep.stop.converged(), "{rep:?}");
        assert_eq!(rep.params[0], 0.5);
        assert!((rep.params[1] - 0.25).abs() < 1e-8, "{rep:?}");
    }
}
