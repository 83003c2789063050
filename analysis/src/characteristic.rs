//! From a recorded trial to one eq. (2) fit and its figures per branch.
//!
//! The trial is cut into branches first ([`split_branches`]); then each branch's angle and torque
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

use super::branches::{Branch, split_branches};
use super::figures::Figures;
use super::fit::{Eq2Fit, FitError, FitOptions, fit_branch_with};
use super::savgol::{self, ANGLE_WINDOW, TORQUE_WINDOW};
use super::trial::Samples;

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
}

impl Default for AnalysisOptions {
    fn default() -> Self {
        Self {
            angle: None,
            angle_window: ANGLE_WINDOW,
            torque_window: TORQUE_WINDOW,
            fit: FitOptions::default(),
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
    /// The fit failed.
    #[error("fit: {0}")]
    Fit(FitError),
}

/// A fitted branch and its figures.
#[derive(Debug, Clone, PartialEq)]
pub struct BranchFit {
    /// The eq. (2) fit.
    pub fit: Eq2Fit,
    /// Its figures (sect. 3.1.2).
    pub figures: Figures,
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
    let branches = split_branches(&samples.cycle, &samples.phase);
    let phi = smooth_by_branch(&raw_angle[..n], &branches, options.angle_window);
    let torque = smooth_by_branch(&torque_nm[..n], &branches, options.torque_window);
    let branches = branches
        .into_iter()
        .map(|branch| {
            let rows = branch.rows.start.min(n)..branch.rows.end.min(n);
            let bad: Vec<usize> = rows
                .clone()
                .filter(|&i| !phi[i].is_finite() || !torque[i].is_finite())
                .collect();
            let outcome = if let Some(&first_row) = bad.first() {
                Err(BranchFailure::MissingSamples {
                    count: bad.len(),
                    first_row,
                })
            } else {
                fit_branch_with(&phi[rows.clone()], &torque[rows], &options.fit)
                    .map(|fit| BranchFit {
                        figures: fit.figures(),
                        fit,
                    })
                    .map_err(BranchFailure::Fit)
            };
            BranchAnalysis { branch, outcome }
        })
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
