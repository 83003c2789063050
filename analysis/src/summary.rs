//! Per-trial (per-subject) summary as tables 7-9: median and quartiles of every parameter and figure
//! over the accepted branches, flexion against extension with the paired signed-rank test over
//! cycles where both branches were accepted (sect. 2.4.2). Between groups (sexes), compare
//! per-subject medians with [`mann_whitney_u`](super::stats::mann_whitney::mann_whitney_u).

use super::branches::BranchKind;
use super::characteristic::{BranchAnalysis, BranchFit};
use super::stats::quantiles::{Quartiles, quartiles};
use super::stats::wilcoxon::wilcoxon_signed_rank;
use super::stats::{StatsError, TestResult};

/// A quantity reported per branch (rows of table 9).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// `C`, N m deg^-nu.
    C,
    /// `phi_TP`, deg.
    PhiTp,
    /// `nu`.
    Nu,
    /// `M_TP`, N m.
    MTp,
    /// `k_TP`, N m / deg.
    KTp,
    /// `k_lin`, N m / deg.
    KLin,
    /// `k_TP+5`, N m / deg.
    KTpPlus5,
    /// `k_TP+15`, N m / deg.
    KTpPlus15,
    /// `k_M0`, N m / deg.
    KM0,
    /// `phi_M0`, deg.
    PhiM0,
}

impl Quantity {
    /// All quantities in the order of table 9.
    pub const ALL: [Quantity; 10] = [
        Quantity::C,
        Quantity::PhiTp,
        Quantity::Nu,
        Quantity::MTp,
        Quantity::KTp,
        Quantity::KLin,
        Quantity::KTpPlus5,
        Quantity::KTpPlus15,
        Quantity::KM0,
        Quantity::PhiM0,
    ];

    /// Value for a fitted branch (NaN when there is no zero-torque angle, or the working point
    /// lies beyond the branch's data: left out of the quartiles).
    pub fn of(self, b: &BranchFit) -> f64 {
        let f = &b.figures;
        match self {
            Quantity::C => b.fit.c,
            Quantity::PhiTp => b.fit.phi_tp_deg,
            Quantity::Nu => b.fit.nu,
            Quantity::MTp => b.fit.m_tp_nm,
            Quantity::KTp => b.fit.k_tp,
            Quantity::KLin => f.k_lin.unwrap_or(f64::NAN),
            Quantity::KTpPlus5 => f.k_tp_plus5.unwrap_or(f64::NAN),
            Quantity::KTpPlus15 => f.k_tp_plus15.unwrap_or(f64::NAN),
            Quantity::KM0 => f.k_m0.unwrap_or(f64::NAN),
            Quantity::PhiM0 => f.phi_m0_deg.unwrap_or(f64::NAN),
        }
    }
}

/// Summary of one quantity.
#[derive(Debug, Clone, PartialEq)]
pub struct QuantitySummary {
    /// The quantity.
    pub quantity: Quantity,
    /// Quartiles over accepted flexion branches (finite values only).
    pub flexion: Option<Quartiles>,
    /// Quartiles over accepted extension branches.
    pub extension: Option<Quartiles>,
    /// Accepted flexion branches with a finite value: the `n` behind [`Self::flexion`].
    pub n_flexion: usize,
    /// Accepted extension branches with a finite value: the `n` behind [`Self::extension`].
    pub n_extension: usize,
    /// Flexion against extension, paired by cycle.
    pub paired: Result<TestResult, StatsError>,
}

/// Counts of branches behind a summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BranchCounts {
    /// Flexion branches.
    pub flexion: usize,
    /// Accepted flexion branches.
    pub flexion_accepted: usize,
    /// Extension branches.
    pub extension: usize,
    /// Accepted extension branches.
    pub extension_accepted: usize,
}

/// Summarise the branches of one or more trials of a subject.
pub fn summarize(branches: &[BranchAnalysis]) -> (BranchCounts, Vec<QuantitySummary>) {
    let mut counts = BranchCounts::default();
    for b in branches {
        let ok = b.accepted().is_some() as usize;
        match b.branch.kind {
            BranchKind::Flexion => {
                counts.flexion += 1;
                counts.flexion_accepted += ok;
            }
            BranchKind::Extension => {
                counts.extension += 1;
                counts.extension_accepted += ok;
            }
        }
    }
    let summaries = Quantity::ALL
        .into_iter()
        .map(|q| {
            let values = |kind: BranchKind| -> Vec<f64> {
                branches
                    .iter()
                    .filter(|b| b.branch.kind == kind)
                    .filter_map(|b| b.accepted().map(|f| q.of(f)))
                    .collect()
            };
            let (mut x, mut y) = (Vec::new(), Vec::new());
            for f in branches
                .iter()
                .filter(|b| b.branch.kind == BranchKind::Flexion)
            {
                let partner = branches.iter().find(|e| {
                    e.branch.kind == BranchKind::Extension && e.branch.cycle == f.branch.cycle
                });
                if let (Some(a), Some(b)) = (f.accepted(), partner.and_then(|e| e.accepted())) {
                    let (va, vb) = (q.of(a), q.of(b));
                    if va.is_finite() && vb.is_finite() {
                        x.push(va);
                        y.push(vb);
                    }
                }
            }
            let (flexion, extension) = (values(BranchKind::Flexion), values(BranchKind::Extension));
            let finite = |v: &[f64]| v.iter().filter(|x| x.is_finite()).count();
            QuantitySummary {
                quantity: q,
                flexion: quartiles(&flexion),
                extension: quartiles(&extension),
                n_flexion: finite(&flexion),
                n_extension: finite(&extension),
                paired: wilcoxon_signed_rank(&x, &y),
            }
        })
        .collect();
    (counts, summaries)
}
