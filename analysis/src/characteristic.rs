//! From a recorded trial to one eq. (2) fit and its figures per branch.
//!
//! The whole angle and torque series are smoothed first (sect. 2.3.3: first-order Savitzky-Golay,
//! 51 / 21 samples; each finite run separately, [`savgol::smooth_finite_runs`]), then cut into
//! branches ([`split_branches`]) and fitted ([`fit_branch_with`]). Every branch gets either a fit or
//! a reason, never a silent zero.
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
    let phi = savgol::smooth_finite_runs(raw_angle, options.angle_window);
    let torque = savgol::smooth_finite_runs(torque_nm, options.torque_window);
    let n = phi.len().min(torque.len());
    let branches = split_branches(&samples.cycle, &samples.phase)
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
        branches,
    }
}

#[cfg(test)]
mod tests;
