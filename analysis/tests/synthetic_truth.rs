//! `tbm analyze` against synthetic truth: cyclic trials whose characteristic is known (eq. 2,
//! different flexion and extension branches joined continuously at both reversals), 5 trials × 5
//! cycles at each torque noise σ of 0.1–2 N m, through the whole analysis (trial reader,
//! per-branch smoothing, fit, figures).
//!
//! The reference is the fit of the **raw** samples by GNU Octave's `lsqcurvefit` with the
//! paper's procedure (when Octave is installed; required with `TBM_REQUIRE_OCTAVE`), and our own
//! fit of the raw samples with the same starts. Claims (issue 15, point 1), for the default (the
//! paper's single start) and for the multi-start option alike:
//! - at every noise level and for each branch kind, the RMS curve error against the truth is at
//!   most [`CURVE_RATIO`] × the references' + [`CURVE_FLOOR_NM`] (the default against Octave's
//!   fit of the raw samples by the same procedure, the multi-start against both references);
//! - on every branch, `k_TP+15` lies within [`K15_REL`] of the truth, or no further from it than
//!   [`CURVE_RATIO`] × a reference's own miss of the same raw samples by the same procedure.
//!
//! With the default, the smoothed fits also miss `k_TP+15` by more than [`K15_REL`] on no more
//! branches than Octave's raw-sample fits do: the paper's start ends in a concave local minimum on
//! some extension branches, in Octave as here (and the branches where it does are the same).
//!
//! The table it prints is the one in the closing note of issue 15.

mod common;

use analysis::branches::BranchKind;
use analysis::characteristic::{AnalysisOptions, analyze};
use analysis::eq2::Eq2Params;
use analysis::figures::Figures;
use analysis::fit::{FitOptions, Starts, fit_branch_with};
use analysis::synthetic::{EXAMPLE_EXTENSION, EXAMPLE_FLEXION, cyclic_trial_csv};
use analysis::trial::read_samples;
use common::{fit_with_octave, octave_ready};

/// Allowed ratio of our error to the raw-sample reference's (issue 15's acceptance).
const CURVE_RATIO: f64 = 1.5;
/// Allowed absolute excess of the curve error, N m (issue 15's acceptance).
const CURVE_FLOOR_NM: f64 = 0.05;
/// Allowed relative miss of `k_TP+15` (issue 15's acceptance).
const K15_REL: f64 = 0.15;
/// Torque noise levels, N m.
const SIGMAS_NM: [f64; 5] = [0.1, 0.3, 0.6, 1.0, 2.0];
/// Trials per noise level and cycles per trial.
const TRIALS: u64 = 5;
const CYCLES: u32 = 5;
/// The angle range of every branch, deg, and its samples (40 deg at 10 deg/s, 50 Hz).
const RANGE_DEG: (f64, f64) = (-35.0, 5.0);
const SAMPLES_PER_BRANCH: usize = 200;

/// Flexion and extension truth: continuous at both reversals, the extension branch below.
const FLEX: Eq2Params = EXAMPLE_FLEXION;
const EXT: Eq2Params = EXAMPLE_EXTENSION;

fn truth(kind: BranchKind) -> Eq2Params {
    match kind {
        BranchKind::Flexion => FLEX,
        BranchKind::Extension => EXT,
    }
}

fn k15_truth(kind: BranchKind) -> f64 {
    Figures::of(&truth(kind), RANGE_DEG.0, RANGE_DEG.1)
        .k_tp_plus15
        .expect("the truth's phi_TP + 15 lies in the synthetic range")
}

/// A fitted curve judged against the truth on one branch.
#[derive(Debug, Clone, Copy)]
struct Judged {
    /// Summed squared curve error at the branch's sample angles, N² m².
    sq_err: f64,
    /// `k_TP+15`, N m / deg.
    k15: f64,
}

impl Judged {
    fn of(p: &Eq2Params, phi: &[f64], kind: BranchKind) -> Self {
        let t = truth(kind);
        Self {
            sq_err: phi.iter().map(|&x| (p.eval(x) - t.eval(x)).powi(2)).sum(),
            // The fitted curve's own slope there (judged against the truth's, in range).
            k15: p.slope(p.phi_tp_deg + analysis::figures::TP_PLUS_15_DEG),
        }
    }

    fn k15_miss(&self, kind: BranchKind) -> f64 {
        (self.k15 - k15_truth(kind)).abs()
    }
}

/// One branch of one trial.
struct Branch {
    sigma_index: usize,
    kind: BranchKind,
    phi_raw: Vec<f64>,
    m_raw: Vec<f64>,
    /// `tbm analyze` (smoothed per branch) with the default and the multi-start option.
    smoothed: [Option<Judged>; 2],
    /// Our fit of the raw samples, default and multi-start.
    raw: [Option<Judged>; 2],
    /// Octave's fit of the raw samples (the paper's procedure).
    octave: Option<Judged>,
}

const PROCEDURES: [(&str, Starts); 2] = [
    ("default (paper's start)", Starts::Paper),
    ("multi-start", Starts::PaperAndGrid),
];

fn branches() -> Vec<Branch> {
    let mut out = Vec::new();
    for (sigma_index, &sigma) in SIGMAS_NM.iter().enumerate() {
        for trial in 0..TRIALS {
            let seed = 1000 * (sigma_index as u64 + 1) + trial;
            let text = cyclic_trial_csv(
                CYCLES,
                &FLEX,
                &EXT,
                RANGE_DEG,
                SAMPLES_PER_BRANCH,
                sigma,
                seed,
            );
            let samples = read_samples(text.as_bytes()).expect("synthetic trial reads");
            let analyses = PROCEDURES.map(|(_, starts)| {
                analyze(
                    &samples,
                    &AnalysisOptions {
                        fit: FitOptions { starts },
                        ..AnalysisOptions::default()
                    },
                )
            });
            assert_eq!(analyses[0].branches.len(), 2 * CYCLES as usize);
            for (i, b) in analyses[0].branches.iter().enumerate() {
                let rows = b.branch.rows.clone();
                let kind = b.branch.kind;
                let phi_raw = samples.lumbar_deg[rows.clone()].to_vec();
                let m_raw = samples.torque_a_nm[rows].to_vec();
                let smoothed = [0, 1].map(|k| {
                    analyses[k].branches[i]
                        .outcome
                        .as_ref()
                        .ok()
                        .map(|f| Judged::of(&f.fit.params(), &phi_raw, kind))
                });
                let raw = PROCEDURES.map(|(_, starts)| {
                    fit_branch_with(&phi_raw, &m_raw, &FitOptions { starts })
                        .ok()
                        .map(|f| Judged::of(&f.params(), &phi_raw, kind))
                });
                out.push(Branch {
                    sigma_index,
                    kind,
                    phi_raw,
                    m_raw,
                    smoothed,
                    raw,
                    octave: None,
                });
            }
        }
    }
    out
}

/// RMS curve error over `sel` of the curves `pick` gives, N m (NaN if one is missing).
fn rms(sel: &[&Branch], pick: impl Fn(&Branch) -> Option<Judged>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for b in sel {
        let Some(j) = pick(b) else {
            return f64::NAN;
        };
        sum += j.sq_err;
        n += b.phi_raw.len();
    }
    (sum / n as f64).sqrt()
}

#[test]
fn smoothed_fits_are_as_close_to_the_truth_as_fits_of_the_raw_samples() {
    let mut all = branches();
    if octave_ready() {
        let data: Vec<(Vec<f64>, Vec<f64>)> = all
            .iter()
            .map(|b| (b.phi_raw.clone(), b.m_raw.clone()))
            .collect();
        let run = fit_with_octave("truth", &data, 0, 1);
        for (b, f) in all.iter_mut().zip(run.fits) {
            b.octave = Some(Judged::of(&Eq2Params::from_array(f.p), &b.phi_raw, b.kind));
        }
    } else {
        eprintln!(
            "SKIPPED the Octave reference: octave-cli with the optim package is not installed; the raw-sample reference is our own fit"
        );
    }
    let mut failures = Vec::new();
    let kinds = [BranchKind::Flexion, BranchKind::Extension];
    eprintln!(
        "curve error vs truth, RMS (N m), flexion/extension; k_TP+15 truth {:.3}/{:.3} N m/deg",
        k15_truth(BranchKind::Flexion),
        k15_truth(BranchKind::Extension)
    );
    eprintln!(
        "{:<6} {:>13} {:>13} {:>13} {:>13} {:>13}",
        "sigma", "tbm, paper", "raw, paper", "octave raw", "tbm, multi", "raw, multi"
    );
    for (si, sigma) in SIGMAS_NM.iter().enumerate() {
        let mut cells = vec![String::new(); 5];
        for (ki, &kind) in kinds.iter().enumerate() {
            let sel: Vec<&Branch> = all
                .iter()
                .filter(|b| b.sigma_index == si && b.kind == kind)
                .collect();
            let octave = all[0].octave.is_some().then(|| rms(&sel, |b| b.octave));
            let values = [
                rms(&sel, |b| b.smoothed[0]),
                rms(&sel, |b| b.raw[0]),
                octave.unwrap_or(f64::NAN),
                rms(&sel, |b| b.smoothed[1]),
                rms(&sel, |b| b.raw[1]),
            ];
            for (cell, v) in cells.iter_mut().zip(values) {
                let sep = if ki == 0 { "" } else { "/" };
                *cell += &format!("{sep}{v:.3}");
            }
            // The curve claim: the default against Octave's same procedure (or ours without
            // Octave), the multi-start against both references.
            let claims = [
                (0, vec![("octave raw", octave.unwrap_or(values[1]))]),
                (
                    1,
                    [("raw, multi", Some(values[4])), ("octave raw", octave)]
                        .into_iter()
                        .filter_map(|(n, v)| v.map(|v| (n, v)))
                        .collect(),
                ),
            ];
            for (k, refs) in claims {
                let ours = values[if k == 0 { 0 } else { 3 }];
                for (name, reference) in refs {
                    let allowed = CURVE_RATIO * reference + CURVE_FLOOR_NM;
                    if ours.is_nan() || ours > allowed {
                        failures.push(format!(
                            "{}: sigma {sigma} {kind:?}: curve error {ours:.4} N m > {allowed:.4} ({CURVE_RATIO} x {name} {reference:.4} + {CURVE_FLOOR_NM})",
                            PROCEDURES[k].0
                        ));
                    }
                }
            }
            // k_TP+15 on every branch, for both procedures: within K15_REL of the truth, or no
            // further from it than CURVE_RATIO x a reference's miss with the same procedure on
            // the same raw samples.
            let truth_k15 = k15_truth(kind);
            for (k, (name, _)) in PROCEDURES.iter().enumerate() {
                for (i, b) in sel.iter().enumerate() {
                    let Some(ours) = b.smoothed[k] else {
                        failures.push(format!("{name}: sigma {sigma} {kind:?} #{i}: no fit"));
                        continue;
                    };
                    let miss = ours.k15_miss(kind);
                    if miss <= K15_REL * truth_k15 {
                        continue;
                    }
                    let reference_misses: Vec<f64> = [b.raw[k], b.octave]
                        .into_iter()
                        .flatten()
                        .map(|j| j.k15_miss(kind))
                        .collect();
                    if !reference_misses.iter().any(|m| miss <= CURVE_RATIO * m) {
                        failures.push(format!(
                            "{name}: sigma {sigma} {kind:?} #{i}: k_TP+15 {:.4} vs truth {truth_k15:.4} (references miss by {reference_misses:?})",
                            ours.k15
                        ));
                    }
                }
            }
        }
        eprintln!(
            "{:<6} {:>13} {:>13} {:>13} {:>13} {:>13}",
            format!("{sigma}"),
            cells[0],
            cells[1],
            cells[2],
            cells[3],
            cells[4]
        );
    }
    // The default: no more k_TP+15 misses over 15 % than the reference's of the raw samples.
    let missed = |pick: &dyn Fn(&Branch) -> Option<Judged>| {
        all.iter()
            .filter(|b| pick(b).is_none_or(|j| j.k15_miss(b.kind) > K15_REL * k15_truth(b.kind)))
            .count()
    };
    let ours_missed = missed(&|b| b.smoothed[0]);
    let reference_missed = if all[0].octave.is_some() {
        missed(&|b| b.octave)
    } else {
        missed(&|b| b.raw[0])
    };
    eprintln!(
        "k_TP+15 more than {:.0} % off the truth: tbm analyze (paper's start) {ours_missed}, the raw-sample reference {reference_missed}, tbm analyze --multi-start {} of {} branches",
        K15_REL * 100.0,
        missed(&|b| b.smoothed[1]),
        all.len()
    );
    if ours_missed > reference_missed {
        failures.push(format!(
            "default: k_TP+15 missed on {ours_missed} branches, the reference misses {reference_missed}"
        ));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
