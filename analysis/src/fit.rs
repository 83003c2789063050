//! The fit of eq. (2) to one branch, exactly as the paper's sect. 2.4.1 prescribes.
//!
//! 1. Linear regression `M = A0 phi + B0` ([`Line`]) gives the initial guesses
//!    `C = A0, phi_TP = phi0 = -B0/A0, nu = 1, k_TP = A0, M_TP = 0` (projected onto the bounds when
//!    outside) and the first-run bounds ([`first_run_bounds`]).
//! 2. Bounded least squares ([`lm::minimize`]) to the paper's tolerance `1e-10`.
//! 3. If a parameter *touches* a bound (distance to it under 0.001 of the bound interval), a second
//!    run with the widened bounds ([`second_run_bounds`]). The paper does not say where the second
//!    run starts; here it starts from the first run's solution, so its summed squared residual never
//!    exceeds the first run's.
//! 4. The median absolute residual `R`; the fit is *accepted* when `R < 0.6 N m`.
//!
//! The default is the paper's procedure to the letter ([`Starts::Paper`]), so that figures compare
//! with the paper's. Beyond the paper, as an option ([`Starts::PaperAndGrid`], `tbm analyze
//! --multi-start`): the same two-run procedure is also started from a small grid of initial
//! guesses and the lowest converged sum of squares wins, because eq. (2) has local minima the
//! paper's single start (`nu = 1`) can fall into.

use super::eq2::{Eq2Params, N_PARAMS};
use super::figures::Figures;
use super::lm::{self, Bounds, Jacobian, LeastSquares, LmOptions, LmStop};
use super::regression::{Line, RegressionError};
use super::stats::quantiles::median;

/// Convergence tolerance on the relative reduction of the summed squared residuals and on the
/// relative parameter step (`TolFun`, `TolX`, sect. 2.4.1).
pub const TOLERANCE: f64 = 1e-10;
/// Relative distance to a bound under which the bound counts as touched (sect. 2.4.1).
pub const TOUCH_RELATIVE: f64 = 1e-3;
/// Acceptance limit on the median absolute residual `R`, N m (sect. 2.4.1).
pub const ACCEPT_R_NM: f64 = 0.6;
/// Fewest samples a branch must have: more than the five parameters.
pub const MIN_SAMPLES: usize = N_PARAMS + 1;
/// Iteration budget per run.
pub const MAX_ITERATIONS: usize = 2000;
/// Iteration budget for screening an extra start ([`Starts::PaperAndGrid`]).
pub const SCREEN_ITERATIONS: usize = 40;
/// Tolerance for screening an extra start.
pub const SCREEN_TOLERANCE: f64 = 1e-6;

/// A parameter of eq. (2), in the paper's order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Param {
    /// `C`, N m deg^-nu.
    C,
    /// `phi_TP`, deg.
    PhiTp,
    /// `nu`.
    Nu,
    /// `k_TP`, N m / deg.
    KTp,
    /// `M_TP`, N m.
    MTp,
}

impl Param {
    /// All parameters in vector order.
    pub const ALL: [Param; N_PARAMS] = [Param::C, Param::PhiTp, Param::Nu, Param::KTp, Param::MTp];
}

/// Which bound a parameter touched.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The lower bound.
    Lower,
    /// The upper bound.
    Upper,
}

/// A parameter that touched one of its bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Touch {
    /// The parameter.
    pub param: Param,
    /// The bound it touched.
    pub side: Side,
}

/// Why a branch could not be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// Angle and torque slices differ in length.
    #[error("{phi} angles but {torque} torques")]
    LengthMismatch {
        /// Number of angles.
        phi: usize,
        /// Number of torques.
        torque: usize,
    },
    /// Too few samples for five parameters.
    #[error("{n} samples; eq. (2) needs at least {min}")]
    TooFewSamples {
        /// Samples given.
        n: usize,
        /// Samples needed.
        min: usize,
    },
    /// A NaN or infinite angle or torque.
    #[error("non-finite value at sample {index} (angle {phi_deg}, torque {torque_nm})")]
    NonFinite {
        /// Index of the first offending sample.
        index: usize,
        /// Its angle, deg.
        phi_deg: f64,
        /// Its torque, N m.
        torque_nm: f64,
    },
    /// All angles are equal.
    #[error("zero angle range: all angles are equal")]
    ZeroAngleRange,
    /// Angle or torque range overflows.
    #[error("angle or torque range is not finite")]
    RangeOverflow,
    /// The regression slope `A0` is not positive: the bounds of sect. 2.4.1 are empty.
    #[error("mean slope A0 = {a0} N m/deg is not positive; the paper's bounds need A0 > 0")]
    NonPositiveSlope {
        /// The regression slope, N m / deg.
        a0: f64,
    },
    /// The bounds of a parameter are empty (e.g. `10 A0` below the lower `C` bound).
    #[error("empty bounds for {param:?}: [{lower}, {upper}]")]
    EmptyBounds {
        /// The parameter.
        param: Param,
        /// Its lower bound.
        lower: f64,
        /// Its upper bound.
        upper: f64,
    },
    /// The solver did not meet the convergence criterion; the unconverged fit is attached.
    #[error("no convergence after {iterations} iterations ({stop:?})")]
    NoConvergence {
        /// Iterations of the last run.
        iterations: usize,
        /// Why the solver stopped.
        stop: LmStop,
        /// The last iterate, with `converged = false`.
        fit: Box<Eq2Fit>,
    },
}

/// A fitted branch: eq. (2) parameters, quality and how the fit went.
#[derive(Debug, Clone, PartialEq)]
pub struct Eq2Fit {
    /// `C`, N m deg^-nu.
    pub c: f64,
    /// Exponent `nu`.
    pub nu: f64,
    /// Turning-point angle, deg.
    pub phi_tp_deg: f64,
    /// Linear slope `k_TP`, N m / deg.
    pub k_tp: f64,
    /// Torque at the turning point, N m.
    pub m_tp_nm: f64,
    /// `R`: median of the absolute residuals, N m.
    pub residual_median_nm: f64,
    /// Sum of squared residuals, N² m².
    pub sum_sq_nm2: f64,
    /// `R < 0.6 N m` (sect. 2.4.1).
    pub accepted: bool,
    /// Whether the widened second run was made.
    pub second_run: bool,
    /// Bounds touched by the first run (the trigger of the second run).
    pub touched_first_run: Vec<Touch>,
    /// Bounds touched by the final run.
    pub touched: Vec<Touch>,
    /// Iterations, both runs together, of the winning start.
    pub iterations: usize,
    /// Which start won: 0 is the paper's initial guess, `1..` the extra starts of
    /// [`Starts::PaperAndGrid`].
    pub start: usize,
    /// The final run met a convergence criterion; `false` only when it stopped on the iteration
    /// cap ([`MAX_ITERATIONS`]), which is reported, not rejected.
    pub converged: bool,
    /// Why the final run stopped.
    pub stop: LmStop,
    /// The regression line of step 1.
    pub regression: Line,
    /// Bounds of the final run, paper order.
    pub bounds: Bounds<N_PARAMS>,
    /// Number of samples fitted.
    pub n_samples: usize,
    /// Smallest angle of the data, deg.
    pub phi_min_deg: f64,
    /// Largest angle of the data, deg.
    pub phi_max_deg: f64,
}

impl Eq2Fit {
    /// The five parameters.
    pub fn params(&self) -> Eq2Params {
        Eq2Params {
            c: self.c,
            phi_tp_deg: self.phi_tp_deg,
            nu: self.nu,
            k_tp: self.k_tp,
            m_tp_nm: self.m_tp_nm,
        }
    }

    /// Fitted torque at `phi_deg`, N m.
    pub fn eval(&self, phi_deg: f64) -> f64 {
        self.params().eval(phi_deg)
    }

    /// Fitted slope dM/dphi at `phi_deg`, N m / deg (see [`Eq2Params::slope`]).
    pub fn slope(&self, phi_deg: f64) -> f64 {
        self.params().slope(phi_deg)
    }

    /// The derived figures of sect. 3.1.2.
    pub fn figures(&self) -> Figures {
        Figures::of(&self.params(), self.phi_min_deg, self.phi_max_deg)
    }
}

/// Ranges of a branch used by the bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BranchRanges {
    /// `min(phi)`, deg.
    pub phi_min_deg: f64,
    /// `Δphi = max(phi) - min(phi)`, deg.
    pub phi_range_deg: f64,
    /// `min(M)`, N m.
    pub m_min_nm: f64,
    /// `ΔM = max(M) - min(M)`, N m.
    pub m_range_nm: f64,
}

/// First-run bounds of sect. 2.4.1, paper order:
/// `C ∈ [0.001, 10 A0]`, `phi_TP ∈ min(phi) ± Δphi`, `nu ∈ [0, 10]`, `k_TP ∈ [0, 10 A0]`,
/// `M_TP ∈ min(M) ± 4 ΔM`.
pub fn first_run_bounds(a0: f64, r: &BranchRanges) -> Bounds<N_PARAMS> {
    Bounds {
        lower: [
            0.001,
            r.phi_min_deg - r.phi_range_deg,
            0.0,
            0.0,
            r.m_min_nm - 4.0 * r.m_range_nm,
        ],
        upper: [
            10.0 * a0,
            r.phi_min_deg + r.phi_range_deg,
            10.0,
            10.0 * a0,
            r.m_min_nm + 4.0 * r.m_range_nm,
        ],
    }
}

/// Widened second-run bounds of sect. 2.4.1 from the first run's (`isbv`):
/// `C ∈ [0.0001, 10 ub]`, `phi_TP ∈ [lb - Δphi/2, ub + Δphi/2]`, `nu ∈ [1e-12, 2 ub]`,
/// `k_TP ∈ [1e-12, 10 ub]`, `M_TP ∈ [lb - ΔM/2, ub + ΔM/2]`.
pub fn second_run_bounds(first: &Bounds<N_PARAMS>, r: &BranchRanges) -> Bounds<N_PARAMS> {
    let (lb, ub) = (first.lower, first.upper);
    Bounds {
        lower: [
            0.0001,
            lb[1] - 0.5 * r.phi_range_deg,
            1e-12,
            1e-12,
            lb[4] - 0.5 * r.m_range_nm,
        ],
        upper: [
            10.0 * ub[0],
            ub[1] + 0.5 * r.phi_range_deg,
            2.0 * ub[2],
            10.0 * ub[3],
            ub[4] + 0.5 * r.m_range_nm,
        ],
    }
}

/// Bounds that `p` touches (relative distance under [`TOUCH_RELATIVE`]).
pub fn touched_bounds(p: &[f64; N_PARAMS], b: &Bounds<N_PARAMS>) -> Vec<Touch> {
    let mut out = Vec::new();
    for (i, param) in Param::ALL.into_iter().enumerate() {
        let width = b.upper[i] - b.lower[i];
        if (p[i] - b.lower[i]).abs() <= TOUCH_RELATIVE * width {
            out.push(Touch {
                param,
                side: Side::Lower,
            });
        } else if (b.upper[i] - p[i]).abs() <= TOUCH_RELATIVE * width {
            out.push(Touch {
                param,
                side: Side::Upper,
            });
        }
    }
    out
}

/// Eq. (2) residuals `model - data` over one branch.
struct Eq2Problem<'a> {
    phi_deg: &'a [f64],
    torque_nm: &'a [f64],
}

impl LeastSquares<N_PARAMS> for Eq2Problem<'_> {
    fn residual_count(&self) -> usize {
        self.phi_deg.len()
    }

    fn residuals(&self, p: &[f64; N_PARAMS], r: &mut [f64]) {
        let q = Eq2Params::from_array(*p);
        for ((ri, phi), m) in r.iter_mut().zip(self.phi_deg).zip(self.torque_nm) {
            *ri = q.eval(*phi) - m;
        }
    }

    fn residuals_and_jacobian(
        &self,
        p: &[f64; N_PARAMS],
        r: &mut [f64],
        jac: &mut Jacobian<N_PARAMS>,
    ) {
        Eq2Params::from_array(*p).eval_with_gradient_columns(self.phi_deg, r, jac.as_mut_slice());
        for (ri, m) in r.iter_mut().zip(self.torque_nm) {
            *ri -= m;
        }
    }
}

fn check_bounds(b: &Bounds<N_PARAMS>) -> Result<(), FitError> {
    for (i, param) in Param::ALL.into_iter().enumerate() {
        if !b.lower[i].is_finite() || !b.upper[i].is_finite() || b.lower[i] >= b.upper[i] {
            return Err(FitError::EmptyBounds {
                param,
                lower: b.lower[i],
                upper: b.upper[i],
            });
        }
    }
    Ok(())
}

/// Which initial guesses to fit from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Starts {
    /// Only the paper's initial guess: the procedure of sect. 2.4.1 to the letter (default).
    #[default]
    Paper,
    /// The paper's guess plus [`grid_starts`]: each extra start is screened with a short run
    /// ([`SCREEN_ITERATIONS`]), the best one is followed through both runs, and the lower converged
    /// sum of squares of it and the paper's start wins, so the result is never worse than
    /// [`Starts::Paper`] (eq. (2) has local minima, and from the paper's `nu = 1` guess about one
    /// random synthetic branch in twenty ends in a clearly worse one).
    PaperAndGrid,
}

/// Options of [`fit_branch_with`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FitOptions {
    /// Initial guesses to use.
    pub starts: Starts,
}

/// Extra initial guesses: `nu ∈ {0.5, 2, 3.5}` × `phi_TP` at 1/4, 1/2, 3/4 of the angle range, with
/// `C` sized so that the power term spans half the torque range, `k_TP = A0 / 4` and `M_TP` on the
/// regression line.
pub fn grid_starts(line: &Line, r: &BranchRanges) -> Vec<[f64; N_PARAMS]> {
    let mut out = Vec::new();
    for nu in [0.5, 2.0, 3.5] {
        for frac in [0.25, 0.5, 0.75] {
            let tp = r.phi_min_deg + frac * r.phi_range_deg;
            let span = r.phi_range_deg * frac.max(1.0 - frac);
            let c = 0.5 * r.m_range_nm / span.powf(nu);
            out.push([c, tp, nu, 0.25 * line.a0, line.a0 * tp + line.b0_nm]);
        }
    }
    out
}

/// The outcome of the first run and, when a bound was touched, the second.
struct TwoRuns {
    run: lm::LmReport<N_PARAMS>,
    bounds: Bounds<N_PARAMS>,
    second_run: bool,
    touched_first_run: Vec<Touch>,
    iterations: usize,
}

fn two_runs(
    problem: &Eq2Problem<'_>,
    x0: [f64; N_PARAMS],
    b1: &Bounds<N_PARAMS>,
    b2: &Bounds<N_PARAMS>,
    options: &LmOptions,
) -> TwoRuns {
    let run1 = step_gap_searched(problem, lm::minimize(problem, x0, b1, options), b1, options);
    let touched_first_run = touched_bounds(&run1.params, b1);
    if touched_first_run.is_empty() {
        return TwoRuns {
            run: run1,
            bounds: *b1,
            second_run: false,
            touched_first_run,
            iterations: run1.iterations,
        };
    }
    let run2 = step_gap_searched(
        problem,
        lm::minimize(problem, run1.params, b2, options),
        b2,
        options,
    );
    TwoRuns {
        run: run2,
        bounds: *b2,
        second_run: true,
        touched_first_run,
        iterations: run1.iterations + run2.iterations,
    }
}

/// A run that ended with its power term a step ([`step::STEP_NU`]) has its turning point searched
/// over the gaps between samples ([`step::best_gap`]) and polished from the best one; the lower
/// converged sum of squares is kept. Any other run is returned as it is.
fn step_gap_searched(
    problem: &Eq2Problem<'_>,
    run: lm::LmReport<N_PARAMS>,
    bounds: &Bounds<N_PARAMS>,
    options: &LmOptions,
) -> lm::LmReport<N_PARAMS> {
    if run.params[2].is_nan() || run.params[2] >= step::STEP_NU {
        return run;
    }
    let Some((p, s)) = step::best_gap(problem.phi_deg, problem.torque_nm, &run.params, bounds)
    else {
        return run;
    };
    if s >= run.sum_sq {
        return run;
    }
    let polished = lm::minimize(problem, p, bounds, options);
    if polished.stop.converged() && polished.sum_sq < run.sum_sq {
        lm::LmReport {
            iterations: run.iterations + polished.iterations,
            ..polished
        }
    } else {
        run
    }
}

/// Fit eq. (2) to one branch (angles in deg, torques in N m) as sect. 2.4.1, from the paper's
/// initial guess ([`Starts::Paper`]).
///
/// `Ok` means converged, or stopped on the iteration cap with finite parameters
/// ([`Eq2Fit::converged`] says which); acceptance (`R < 0.6 N m`) is in [`Eq2Fit::accepted`].
/// `Err(NoConvergence)` is a run that could not decrease its residuals at a non-stationary point.
/// Never panics.
pub fn fit_branch(phi_deg: &[f64], torque_nm: &[f64]) -> Result<Eq2Fit, FitError> {
    fit_branch_with(phi_deg, torque_nm, &FitOptions::default())
}

/// [`fit_branch`] with a choice of starts ([`Starts::Paper`] for the paper's procedure alone).
pub fn fit_branch_with(
    phi_deg: &[f64],
    torque_nm: &[f64],
    options: &FitOptions,
) -> Result<Eq2Fit, FitError> {
    let n = phi_deg.len();
    if n != torque_nm.len() {
        return Err(FitError::LengthMismatch {
            phi: n,
            torque: torque_nm.len(),
        });
    }
    if n < MIN_SAMPLES {
        return Err(FitError::TooFewSamples {
            n,
            min: MIN_SAMPLES,
        });
    }
    if let Some(index) = (0..n).find(|&i| !phi_deg[i].is_finite() || !torque_nm[i].is_finite()) {
        return Err(FitError::NonFinite {
            index,
            phi_deg: phi_deg[index],
            torque_nm: torque_nm[index],
        });
    }
    let (phi_min, phi_max) = min_max(phi_deg);
    let (m_min, m_max) = min_max(torque_nm);
    let ranges = BranchRanges {
        phi_min_deg: phi_min,
        phi_range_deg: phi_max - phi_min,
        m_min_nm: m_min,
        m_range_nm: m_max - m_min,
    };
    if !ranges.phi_range_deg.is_finite() || !ranges.m_range_nm.is_finite() {
        return Err(FitError::RangeOverflow);
    }
    if ranges.phi_range_deg <= 0.0 {
        return Err(FitError::ZeroAngleRange);
    }
    let line = Line::fit(phi_deg, torque_nm).map_err(|e| match e {
        RegressionError::ZeroAngleRange => FitError::ZeroAngleRange,
        _ => FitError::RangeOverflow,
    })?;
    if !line.a0.is_finite() || line.a0 <= 0.0 {
        return Err(FitError::NonPositiveSlope { a0: line.a0 });
    }
    let phi0 = line.zero_torque_deg().unwrap_or(phi_min);
    let paper_start = [line.a0, phi0, 1.0, line.a0, 0.0];
    let extra_starts = match options.starts {
        Starts::Paper => Vec::new(),
        Starts::PaperAndGrid => grid_starts(&line, &ranges),
    };

    let problem = Eq2Problem { phi_deg, torque_nm };
    let lm_options = LmOptions {
        ftol: TOLERANCE,
        xtol: TOLERANCE,
        max_iterations: MAX_ITERATIONS,
        ..LmOptions::default()
    };
    let b1 = first_run_bounds(line.a0, &ranges);
    check_bounds(&b1)?;
    let b2 = second_run_bounds(&b1, &ranges);
    check_bounds(&b2)?;
    let mut best = (0, two_runs(&problem, paper_start, &b1, &b2, &lm_options));
    // Screen the extra starts cheaply; follow only the most promising through both runs.
    let screen = LmOptions {
        ftol: SCREEN_TOLERANCE,
        xtol: SCREEN_TOLERANCE,
        max_iterations: SCREEN_ITERATIONS,
        ..LmOptions::default()
    };
    let screened = extra_starts
        .iter()
        .enumerate()
        .map(|(i, x0)| (i + 1, lm::minimize(&problem, *x0, &b1, &screen)))
        .filter(|(_, rep)| rep.sum_sq.is_finite())
        .min_by(|a, b| a.1.sum_sq.total_cmp(&b.1.sum_sq));
    if let Some((i, rep)) = screened {
        let runs = two_runs(&problem, rep.params, &b1, &b2, &lm_options);
        let (c_new, c_old) = (runs.run.stop.converged(), best.1.run.stop.converged());
        if (c_new && !c_old) || (c_new == c_old && runs.run.sum_sq < best.1.run.sum_sq) {
            best = (i, runs);
        }
    }
    let (start, runs) = best;
    let TwoRuns {
        run,
        bounds,
        second_run,
        touched_first_run,
        iterations,
    } = runs;
    let mut r = vec![0.0; n];
    problem.residuals(&run.params, &mut r);
    let abs_r: Vec<f64> = r.iter().map(|v| v.abs()).collect();
    let residual_median_nm = median(&abs_r).unwrap_or(f64::NAN);
    let q = Eq2Params::from_array(run.params);
    let fit = Eq2Fit {
        c: q.c,
        nu: q.nu,
        phi_tp_deg: q.phi_tp_deg,
        k_tp: q.k_tp,
        m_tp_nm: q.m_tp_nm,
        residual_median_nm,
        sum_sq_nm2: run.sum_sq,
        accepted: residual_median_nm < ACCEPT_R_NM,
        second_run,
        touched_first_run,
        touched: touched_bounds(&run.params, &bounds),
        iterations,
        start,
        converged: run.stop.converged(),
        stop: run.stop,
        regression: line,
        bounds,
        n_samples: n,
        phi_min_deg: phi_min,
        phi_max_deg: phi_max,
    };
    if fit.converged || run.stop == LmStop::MaxIterations {
        Ok(fit)
    } else {
        Err(FitError::NoConvergence {
            iterations: run.iterations,
            stop: run.stop,
            fit: Box::new(fit),
        })
    }
}

fn min_max(v: &[f64]) -> (f64, f64) {
    v.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
            (lo.min(*x), hi.max(*x))
        })
}

mod step;

#[cfg(test)]
mod tests;
