//! From a recorded trial to one eq. (2) fit and its figures per branch.
//!
//! The trial is cut into branches first ([`split_branches`]), and of each cyclic branch only its
//! constant-velocity core is used ([`constant_velocity_rows`], sect. 2.3.1: the jerk-limited start
//! and stop of a stroke carry the inertia of machine and trunk); then each branch's angle and torque
//! are smoothed **on their own** (sect. 2.3.3: first-order Savitzky-Golay, 51 / 21 samples, with the
//! filter polynomial's own fit at the branch's first and last half window; every finite run
//! separately, [`savgol::smooth_finite_runs`]) and fitted ([`fit_branch_with`]). A filter window
//! never reaches across a flexion/extension reversal: smoothing the whole series rounds the
//! triangle wave of the angle at each reversal and shifts the ends of every branch by degrees
//! (issue 15: extension fits on the `C` bound, `k_TP+15` 2.8x the truth). Every branch gets either
//! a fit or a reason, never a silent zero.
//!
//! The torque is the machine torque `M_A` (`torque_a_nm`, [`analyze`], labelled
//! [`TorqueSource::MachineA`]) unless the caller has `M_L4/5` from the inverse statics of eq. (1),
//! which needs the machine geometry and the L4/5 joint centre from marker data ([`analyze_torque`]
//! with [`TorqueSource::JointL45`]). The angle is the lumbar angle when the
//! trial has one, else the machine angle `phi_A` ([`AngleSource`]).

use super::branches::{Branch, BranchKind, constant_velocity_rows, split_branches};
use super::figures::Figures;
use super::fit::{Eq2Fit, FitError, FitOptions, fit_branch_with};
use super::savgol::{self, ANGLE_WINDOW, TORQUE_WINDOW};
use super::stats::quantiles::median;
use super::trial::Phase;
use super::trial::Samples;
use safety::SafetyLevel;
use std::num::NonZeroUsize;
use std::ops::Range;

/// Which angle the characteristic is plotted against.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AngleSource {
    /// `lumbar_deg`: the paper's lumbar angle phi (instrument or motion capture).
    Lumbar,
    /// `angle_a_deg`: the machine's axis A (no lumbar angle recorded).
    MachineA,
}

/// Which torque the characteristic is of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TorqueSource {
    /// `torque_a_nm`, the strain gauge on axis A; not yet `M_L4/5` (eq. 1 not applied).
    MachineA,
    /// `M_L4/5` by eq. (1) ([`statics`](super::statics)) from `M_A`, the machine geometry and the
    /// L4/5 joint centre of the marker data.
    JointL45,
}

/// Analysis settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalysisOptions {
    /// Angle to use; `None` picks [`AngleSource::Lumbar`] when the trial has a lumbar angle.
    pub angle: Option<AngleSource>,
    /// Savitzky-Golay window for the angle, samples.
    pub angle_window: usize,
    /// Savitzky-Golay window for the torque, samples.
    pub torque_window: usize,
    /// Fit settings.
    pub fit: FitOptions,
    /// Threads that fit the branches (1: all on the caller's). The branches are independent, so
    /// the result does not depend on it; `tbm analyze` uses every core.
    pub threads: NonZeroUsize,
}

impl Default for AnalysisOptions {
    fn default() -> Self {
        Self {
            angle: None,
            angle_window: ANGLE_WINDOW,
            torque_window: TORQUE_WINDOW,
            fit: FitOptions::default(),
            threads: NonZeroUsize::MIN,
        }
    }
}

/// How the samples were smoothed before the fit; reported with every trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Smoothing {
    /// Savitzky-Golay window of the angle, samples.
    pub angle_window: usize,
    /// Savitzky-Golay window of the torque, samples.
    pub torque_window: usize,
}

impl std::fmt::Display for Smoothing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "first-order Savitzky-Golay, angle {} / torque {} samples, each branch on its own \
             (no window crosses a reversal; the filter's own line at the branch ends)",
            self.angle_window, self.torque_window
        )
    }
}

/// Why a branch has no fit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BranchFailure {
    /// Samples of the branch are missing, non-finite, or in a finite run too short to filter.
    #[error(
        "{count} of the branch's samples are missing or unfilterable (first at row {first_row})"
    )]
    MissingSamples {
        /// How many.
        count: usize,
        /// Row of the first one.
        first_row: usize,
    },
    /// The branch is not a whole half-cycle: something ended it early.
    #[error("cut short by {0}")]
    CutShort(CutShort),
    /// The branch covers less than [`MIN_SPAN_SHARE`] of the trial's reference span.
    #[error(
        "covers {span_deg:.1} deg of axis A, less than {:.0} % of the {reference_deg:.1} deg of the trial's whole branches",
        MIN_SPAN_SHARE * 100.0
    )]
    TooShort {
        /// The branch's span of the machine angle `phi_A`, deg.
        span_deg: f64,
        /// The median span of the trial's branches of the same kind that were not cut short, deg.
        reference_deg: f64,
    },
    /// Too little of the branch is at constant velocity to smooth and fit (sect. 2.3.1): a fast
    /// stroke whose jerk-limited start and stop take nearly all of it.
    #[error(
        "only {samples} of its {branch_samples} samples are at constant velocity, fewer than the {needed} the smoothing needs"
    )]
    ShortSteady {
        /// Samples at constant velocity.
        samples: usize,
        /// Samples of the whole branch.
        branch_samples: usize,
        /// The longer of the two filter windows.
        needed: usize,
    },
    /// The fit failed.
    #[error("fit: {0}")]
    Fit(FitError),
}

impl BranchFailure {
    /// Whether the branch was left out on purpose (cut short or too short) rather than failing:
    /// the report calls it *rejected*.
    pub fn is_rejection(&self) -> bool {
        matches!(
            self,
            Self::CutShort(_) | Self::TooShort { .. } | Self::ShortSteady { .. }
        )
    }
}

/// What ended a branch early.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum CutShort {
    /// The safety supervisor tripped inside the branch or on the sample after it.
    #[error("a trip (safety tripped at row {row})")]
    Trip {
        /// First tripped row.
        row: usize,
    },
    /// The protocol stopped (operator stop) before the branch reached its reversal.
    #[error("a stop (phase stop from row {row})")]
    Stop {
        /// First row after the branch.
        row: usize,
    },
    /// The protocol paused (warning or operator pause) inside the branch.
    #[error("a pause (phase hold from row {row})")]
    Pause {
        /// First row after the branch.
        row: usize,
    },
    /// The record ends inside the branch (the controller died, or the file is torn).
    #[error("the end of the record (the controller died or the file is torn)")]
    EndOfRecord,
}

/// Least share of the trial's reference span a branch must cover (of the machine angle `phi_A`,
/// whichever angle is fitted): a reversal forced early by a warning, or a branch whose start
/// or end is missing, is not the protocol's characteristic.
pub const MIN_SPAN_SHARE: f64 = 0.9;

/// Least share of the peak torque that counts as loaded when a torque ramp is cut into its rise
/// and release (the settling before and the rest after carry no characteristic).
pub const RAMP_LOADED_SHARE: f64 = 0.02;

/// A fitted branch and its figures.
#[derive(Debug, Clone, PartialEq)]
pub struct BranchFit {
    /// The eq. (2) fit.
    pub fit: Eq2Fit,
    /// Its figures (sect. 3.1.2).
    pub figures: Figures,
    /// `R` on the raw (unsmoothed) samples of the branch: the median absolute residual of the
    /// fitted curve, N m ([`Eq2Fit::residual_median_nm`] is on the smoothed data that were fitted,
    /// as sect. 2.4.1).
    pub residual_median_raw_nm: f64,
}

/// One branch and what became of it.
#[derive(Debug, Clone, PartialEq)]
pub struct BranchAnalysis {
    /// The branch.
    pub branch: Branch,
    /// Its fit, or why there is none.
    pub outcome: Result<BranchFit, BranchFailure>,
}

impl BranchAnalysis {
    /// The fit if it exists and is accepted (`R < 0.6 N m`).
    pub fn accepted(&self) -> Option<&BranchFit> {
        self.outcome.as_ref().ok().filter(|b| b.fit.accepted)
    }

    /// Why the branch is not accepted, in a few words that group alike branches (`None`:
    /// accepted); the report's `reason` column has the details.
    pub fn why_not(&self) -> Option<String> {
        let words = match &self.outcome {
            Ok(f) if f.fit.accepted => return None,
            Ok(_) => return Some(format!("R >= {} N m", crate::fit::ACCEPT_R_NM)),
            Err(BranchFailure::CutShort(CutShort::Trip { .. })) => "cut short by a trip",
            Err(BranchFailure::CutShort(CutShort::Stop { .. })) => "cut short by a stop",
            Err(BranchFailure::CutShort(CutShort::Pause { .. })) => "cut short by a pause",
            Err(BranchFailure::CutShort(CutShort::EndOfRecord)) => "cut at the record's end",
            Err(BranchFailure::TooShort { .. }) => "too short",
            Err(BranchFailure::ShortSteady { .. }) => "too little constant velocity",
            Err(BranchFailure::MissingSamples { .. }) => "samples missing",
            Err(BranchFailure::Fit(_)) => "no fit",
        };
        Some(words.to_string())
    }
}

/// The analysis of one trial.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialAnalysis {
    /// The angle used.
    pub angle: AngleSource,
    /// The torque used.
    pub torque: TorqueSource,
    /// The smoothing applied before the fit.
    pub smoothing: Smoothing,
    /// Every branch in time order.
    pub branches: Vec<BranchAnalysis>,
}

/// Smooth, split and fit a trial's machine torque `M_A`.
pub fn analyze(samples: &Samples, options: &AnalysisOptions) -> TrialAnalysis {
    analyze_torque(
        samples,
        &samples.torque_a_nm,
        TorqueSource::MachineA,
        options,
    )
}

/// Smooth, split and fit `torque_nm` (one value per sample, e.g. `M_L4/5` from
/// [`statics::joint_torque_series`](super::statics::joint_torque_series)), labelled `source`.
pub fn analyze_torque(
    samples: &Samples,
    torque_nm: &[f64],
    source: TorqueSource,
    options: &AnalysisOptions,
) -> TrialAnalysis {
    let angle = options.angle.unwrap_or(if samples.has_lumbar() {
        AngleSource::Lumbar
    } else {
        AngleSource::MachineA
    });
    let raw_angle = match angle {
        AngleSource::Lumbar => &samples.lumbar_deg,
        AngleSource::MachineA => &samples.angle_a_deg,
    };
    let n = raw_angle.len().min(torque_nm.len());
    let mut branches = split_branches(&samples.cycle[..n.min(samples.cycle.len())], &samples.phase);
    branches.extend(ramp_branches(&samples.phase, &torque_nm[..n]));
    branches.sort_by_key(|b| b.rows.start);
    // What is smoothed and fitted: the constant-velocity core of a cyclic branch (a torque ramp
    // is torque-controlled: all of it).
    let fitted: Vec<Branch> = branches
        .iter()
        .map(|b| {
            let ramp = samples.phase.get(b.rows.start) == Some(&Phase::Ramp);
            let rows = if ramp {
                b.rows.clone()
            } else {
                constant_velocity_rows(&samples.angle_a_deg, &samples.t_s, b.rows.clone())
            };
            Branch { rows, ..b.clone() }
        })
        .collect();
    let phi = smooth_by_branch(&raw_angle[..n], &fitted, options.angle_window);
    let torque = smooth_by_branch(&torque_nm[..n], &fitted, options.torque_window);
    let cuts: Vec<Option<CutShort>> = branches.iter().map(|b| cut_short(samples, b, n)).collect();
    let span_a = |b: &Branch| {
        let (lo, hi) = samples.angle_a_deg[b.rows.clone()]
            .iter()
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(*v), hi.max(*v))
            });
        hi - lo
    };
    let reference_deg = |kind| {
        let spans: Vec<f64> = branches
            .iter()
            .zip(&cuts)
            .filter(|(b, cut)| b.kind == kind && cut.is_none())
            .map(|(b, _)| span_a(b))
            .filter(|v| v.is_finite())
            .collect();
        median(&spans)
    };
    let reference = [
        reference_deg(BranchKind::Flexion),
        reference_deg(BranchKind::Extension),
    ];
    // What stops a branch short of its fit; the rows to fit otherwise.
    let candidates: Vec<Result<Range<usize>, BranchFailure>> = branches
        .iter()
        .zip(cuts)
        .zip(&fitted)
        .map(|((branch, cut), core)| {
            let rows = core.rows.start.min(n)..core.rows.end.min(n);
            let bad: Vec<usize> = rows
                .clone()
                .filter(|&i| !phi[i].is_finite() || !torque[i].is_finite())
                .collect();
            let span_deg = span_a(branch);
            let reference_deg = reference[(branch.kind == BranchKind::Extension) as usize];
            if let Some(cut) = cut {
                Err(BranchFailure::CutShort(cut))
            } else if let Some(reference_deg) =
                reference_deg.filter(|r| span_deg < MIN_SPAN_SHARE * r)
            {
                Err(BranchFailure::TooShort {
                    span_deg,
                    reference_deg,
                })
            } else if rows.len() < branch.rows.len()
                && rows.len() < options.angle_window.max(options.torque_window)
            {
                Err(BranchFailure::ShortSteady {
                    samples: rows.len(),
                    branch_samples: branch.rows.len(),
                    needed: options.angle_window.max(options.torque_window),
                })
            } else if let Some(&first_row) = bad.first() {
                Err(BranchFailure::MissingSamples {
                    count: bad.len(),
                    first_row,
                })
            } else {
                Ok(rows)
            }
        })
        .collect();
    let fit = |rows: &Range<usize>| {
        fit_branch_with(&phi[rows.clone()], &torque[rows.clone()], &options.fit)
            .map(|fit| {
                let abs_raw: Vec<f64> = rows
                    .clone()
                    .filter(|&i| raw_angle[i].is_finite() && torque_nm[i].is_finite())
                    .map(|i| (fit.eval(raw_angle[i]) - torque_nm[i]).abs())
                    .collect();
                BranchFit {
                    figures: fit.figures(),
                    residual_median_raw_nm: median(&abs_raw).unwrap_or(f64::NAN),
                    fit,
                }
            })
            .map_err(BranchFailure::Fit)
    };
    let outcomes = map_on_threads(candidates, options.threads, |candidate| {
        candidate.and_then(|rows| fit(&rows))
    });
    let branches = branches
        .into_iter()
        .zip(outcomes)
        .map(|(branch, outcome)| BranchAnalysis { branch, outcome })
        .collect();
    TrialAnalysis {
        angle,
        torque: source,
        smoothing: Smoothing {
            angle_window: options.angle_window,
            torque_window: options.torque_window,
        },
        branches,
    }
}

/// `f` over `items` in order, spread over up to `threads` scoped threads in interleaved shares
/// (neighbouring branches are of a size, so the shares are even); on the caller's thread for one.
fn map_on_threads<T: Send, U: Send>(
    items: Vec<T>,
    threads: NonZeroUsize,
    f: impl Fn(T) -> U + Sync,
) -> Vec<U> {
    let threads = threads.get().min(items.len());
    if threads <= 1 {
        return items.into_iter().map(f).collect();
    }
    let mut shares: Vec<Vec<(usize, T)>> = (0..threads).map(|_| Vec::new()).collect();
    for (i, item) in items.into_iter().enumerate() {
        shares[i % threads].push((i, item));
    }
    let f = &f;
    let mut done: Vec<(usize, U)> = std::thread::scope(|scope| {
        let workers: Vec<_> = shares
            .into_iter()
            .map(|share| {
                scope.spawn(move || {
                    share
                        .into_iter()
                        .map(|(i, item)| (i, f(item)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        workers
            .into_iter()
            // A worker panics only if `f` does; pass the panic on as the serial map would.
            .flat_map(|w| w.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    done.sort_by_key(|(i, _)| *i);
    done.into_iter().map(|(_, u)| u).collect()
}

/// What ended `branch` early, if anything: a trip in it or on the sample after it, a record that
/// ends inside it, and for the half-cycles of a cyclic protocol the phase that follows (a flexion
/// must reverse into the extension of its cycle; a hold is a pause; a flexion followed by a stop
/// was stopped). An extension followed by a stop is the protocol's normal end; one stopped early
/// is caught by its span ([`MIN_SPAN_SHARE`]).
fn cut_short(samples: &Samples, branch: &Branch, n: usize) -> Option<CutShort> {
    let end = branch.rows.end.min(n);
    let tripped = (branch.rows.start..(end + 1).min(n))
        .find(|&i| samples.safety.get(i) == Some(&SafetyLevel::Tripped));
    if let Some(row) = tripped {
        return Some(CutShort::Trip { row });
    }
    if end >= n {
        return Some(CutShort::EndOfRecord);
    }
    let (next_phase, next_cycle) = (samples.phase[end], samples.cycle[end]);
    match (branch.kind, next_phase) {
        (_, Phase::Hold) if samples.phase[branch.rows.start] != Phase::Ramp => {
            Some(CutShort::Pause { row: end })
        }
        (BranchKind::Flexion, Phase::Stop) if samples.phase[branch.rows.start] != Phase::Ramp => {
            Some(CutShort::Stop { row: end })
        }
        (BranchKind::Flexion, Phase::Extension) if next_cycle == branch.cycle => None,
        (BranchKind::Flexion, Phase::Flexion) => Some(CutShort::Pause { row: end }),
        _ => None,
    }
}

/// The branches of the torque ramps of a trial (phase `ramp`, sect. 2.5.12): in each maximal run
/// of ramp samples, the rise from the first loaded sample (|M| at least [`RAMP_LOADED_SHARE`] of
/// the run's peak) to the peak is a flexion branch, and the release from the peak to the last
/// loaded sample an extension branch, both of cycle 1. A release of fewer than two samples is
/// left out.
pub fn ramp_branches(phase: &[Phase], torque_nm: &[f64]) -> Vec<Branch> {
    let n = phase.len().min(torque_nm.len());
    let mut out = Vec::new();
    let mut i = 0;
    while i < n {
        if phase[i] != Phase::Ramp {
            i += 1;
            continue;
        }
        let mut j = i;
        while j < n && phase[j] == Phase::Ramp {
            j += 1;
        }
        let run = i..j;
        i = j;
        let Some((peak, peak_nm)) = run
            .clone()
            .filter(|&k| torque_nm[k].is_finite())
            .map(|k| (k, torque_nm[k].abs()))
            .max_by(|a, b| a.1.total_cmp(&b.1))
        else {
            continue;
        };
        let loaded = |k: &usize| torque_nm[*k].abs() >= RAMP_LOADED_SHARE * peak_nm;
        let Some(first) = run.clone().find(loaded) else {
            continue;
        };
        let last = run.clone().rev().find(loaded).unwrap_or(peak);
        out.push(Branch {
            cycle: 1,
            kind: BranchKind::Flexion,
            rows: first..peak + 1,
        });
        if last > peak + 1 {
            out.push(Branch {
                cycle: 1,
                kind: BranchKind::Extension,
                rows: peak + 1..last + 1,
            });
        }
    }
    out
}

/// `x` smoothed with `window` inside each branch on its own ([`savgol::smooth_finite_runs`] on the
/// branch's rows); NaN outside every branch. The filter never reaches across a branch boundary.
pub fn smooth_by_branch(x: &[f64], branches: &[Branch], window: usize) -> Vec<f64> {
    let mut y = vec![f64::NAN; x.len()];
    for b in branches {
        let rows = b.rows.start.min(x.len())..b.rows.end.min(x.len());
        y[rows.clone()].copy_from_slice(&savgol::smooth_finite_runs(&x[rows], window));
    }
    y
}

#[cfg(test)]
mod tests;
