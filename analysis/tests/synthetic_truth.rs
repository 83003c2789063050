//! `tbm analyze` against synthetic truth: cyclic trials whose characteristic is known (eq. 2,
//! different flexion and extension branches joined continuously at both reversals), 5 trials × 5
//! cycles at each torque noise σ of 0.1–2 N m, through the whole analysis (trial reader,
//! per-branch smoothing, fit, figures).
//!
//! The reference is the same fit on the **raw** samples: GNU Octave's `lsqcurvefit` when it is
//! installed (required with `TBM_REQUIRE_OCTAVE`), and always our own fit of the raw samples (the
//! Octave cross-check shows it reaches Octave's minimum). Claims (issue 15, point 1):
//! - at every noise level and for each branch kind, the RMS curve error against the truth is at
//!   most [`CURVE_RATIO`] × the reference's + [`CURVE_FLOOR_NM`];
//! - on every branch, `k_TP+15` lies within [`K15_REL`] of the truth, or no further from it than
//!   [`CURVE_RATIO`] × the reference's own miss of the same raw samples.
//!
//! The table it prints is the one in the closing note of issue 15.

mod common;

use analysis::branches::BranchKind;
use analysis::characteristic::{AnalysisOptions, analyze};
use analysis::eq2::Eq2Params;
use analysis::figures::Figures;
use analysis::fit::{FitOptions, Starts, fit_branch_with};
use analysis::synthetic::cyclic_trial_csv;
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

const FLEX: Eq2Params = Eq2Params {
    c: 0.02,
    phi_tp_deg: -15.0,
    nu: 2.2,
    k_tp: 0.15,
    m_tp_nm: 2.0,
};
/// Continuous with [`FLEX`] at both reversals (a real loop is closed); the extension branch lies
/// below the flexion branch, as the paper's hysteresis.
const EXT: Eq2Params = Eq2Params {
    c: 0.067_786,
    phi_tp_deg: -20.0,
    nu: 1.8,
    k_tp: 0.1,
    m_tp_nm: -5.190_8,
};

fn truth(kind: BranchKind) -> Eq2Params {
    match kind {
        BranchKind::Flexion => FLEX,
        BranchKind::Extension => EXT,
    }
}

/// One branch of one trial: its raw samples and what the analysis made of it.
struct Row {
    sigma_index: usize,
    kind: BranchKind,
    phi_raw: Vec<f64>,
    /// Our analysis (smoothed per branch): the fitted curve at the raw angles and `k_TP+15`.
    ours: Option<(Vec<f64>, f64)>,
    /// Our fit of the raw samples.
    raw: Option<(Vec<f64>, f64)>,
    /// Our fit of the raw samples from the paper's single start (Octave's procedure).
    raw_paper: Option<(Vec<f64>, f64)>,
    /// Its summed squared residual, N² m².
    raw_paper_sum_sq: f64,
}

fn curve_and_k15(p: &Eq2Params, phi: &[f64]) -> (Vec<f64>, f64) {
    let (lo, hi) = (RANGE_DEG.0, RANGE_DEG.1);
    (
        phi.iter().map(|&x| p.eval(x)).collect(),
        Figures::of(p, lo, hi).k_tp_plus15,
    )
}

/// Sum of squared curve errors against the truth and the count, for RMS over many branches.
fn sq_err(curve: &[f64], phi: &[f64], kind: BranchKind) -> f64 {
    let t = truth(kind);
    curve
        .iter()
        .zip(phi)
        .map(|(m, &x)| (m - t.eval(x)).powi(2))
        .sum()
}

#[test]
fn smoothed_fits_are_as_close_to_the_truth_as_fits_of_the_raw_samples() {
    let mut rows = Vec::new();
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
            let analysis = analyze(&samples, &AnalysisOptions::default());
            assert_eq!(analysis.branches.len(), 2 * CYCLES as usize);
            for b in &analysis.branches {
                let phi_raw = samples.lumbar_deg[b.branch.rows.clone()].to_vec();
                let m_raw = &samples.torque_a_nm[b.branch.rows.clone()];
                let ours = b
                    .outcome
                    .as_ref()
                    .ok()
                    .map(|f| curve_and_k15(&f.fit.params(), &phi_raw));
                let raw = fit_branch_with(&phi_raw, m_raw, &FitOptions::default())
                    .ok()
                    .map(|f| curve_and_k15(&f.params(), &phi_raw));
                let paper = fit_branch_with(
                    &phi_raw,
                    m_raw,
                    &FitOptions {
                        starts: Starts::Paper,
                    },
                )
                .ok();
                let raw_paper_sum_sq = paper.as_ref().map_or(f64::NAN, |f| f.sum_sq_nm2);
                let raw_paper = paper.map(|f| curve_and_k15(&f.params(), &phi_raw));
                rows.push((
                    Row {
                        sigma_index,
                        kind: b.branch.kind,
                        phi_raw,
                        ours,
                        raw,
                        raw_paper,
                        raw_paper_sum_sq,
                    },
                    m_raw.to_vec(),
                ));
            }
        }
    }
    let octave = octave_ready().then(|| {
        let data: Vec<(Vec<f64>, Vec<f64>)> = rows
            .iter()
            .map(|(r, m)| (r.phi_raw.clone(), m.clone()))
            .collect();
        let run = fit_with_octave("truth", &data, 0, 1);
        let worse = run
            .fits
            .iter()
            .zip(&rows)
            .filter(|(f, (r, _))| f.sum_sq > 1.01 * r.raw_paper_sum_sq)
            .count();
        eprintln!(
            "Octave's lsqcurvefit ended in a minimum with a sum of squares over 1 % above ours (same start, same procedure) on {worse} of {} branches",
            rows.len()
        );
        run.fits
            .into_iter()
            .zip(&rows)
            .map(|(f, (r, _))| curve_and_k15(&Eq2Params::from_array(f.p), &r.phi_raw))
            .collect::<Vec<_>>()
    });
    if octave.is_none() {
        eprintln!(
            "SKIPPED the Octave column: octave-cli with the optim package is not installed; the raw-sample reference is our own fit"
        );
    }
    let rows: Vec<Row> = rows.into_iter().map(|(r, _)| r).collect();

    let mut failures = Vec::new();
    let kinds = [BranchKind::Flexion, BranchKind::Extension];
    eprintln!(
        "curve error vs truth, RMS (N m), flexion/extension; k_TP+15 truth {:.3}/{:.3} N m/deg",
        curve_and_k15(&FLEX, &[]).1,
        curve_and_k15(&EXT, &[]).1
    );
    eprintln!(
        "{:<8} {:>14} {:>14} {:>14} {:>18}",
        "sigma", "tbm analyze", "ours on raw", "octave on raw", "ours, paper start"
    );
    for (si, sigma) in SIGMAS_NM.iter().enumerate() {
        let mut cells = [String::new(), String::new(), String::new(), String::new()];
        for (ki, &kind) in kinds.iter().enumerate() {
            let sel: Vec<(usize, &Row)> = rows
                .iter()
                .enumerate()
                .filter(|(_, r)| r.sigma_index == si && r.kind == kind)
                .collect();
            let rms = |curve: &dyn Fn(usize, &Row) -> Option<Vec<f64>>| -> f64 {
                let (mut sum, mut n) = (0.0, 0usize);
                for (i, r) in &sel {
                    match curve(*i, r) {
                        Some(c) => {
                            sum += sq_err(&c, &r.phi_raw, kind);
                            n += r.phi_raw.len();
                        }
                        None => return f64::NAN,
                    }
                }
                (sum / n as f64).sqrt()
            };
            let ours = rms(&|_, r| r.ours.as_ref().map(|o| o.0.clone()));
            let raw = rms(&|_, r| r.raw.as_ref().map(|o| o.0.clone()));
            let oct = octave.as_ref().map(|o| rms(&|i, _| Some(o[i].0.clone())));
            let sep = if ki == 0 { "" } else { "/" };
            cells[0] += &format!("{sep}{ours:.3}");
            cells[1] += &format!("{sep}{raw:.3}");
            let paper = rms(&|_, r| r.raw_paper.as_ref().map(|o| o.0.clone()));
            cells[3] += &format!("{sep}{paper:.3}");
            cells[2] += &match oct {
                Some(v) => format!("{sep}{v:.3}"),
                None => format!("{sep}-"),
            };
            for (name, reference) in [("ours on raw", Some(raw)), ("octave on raw", oct)] {
                let Some(reference) = reference else { continue };
                let allowed = CURVE_RATIO * reference + CURVE_FLOOR_NM;
                if ours.is_nan() || ours > allowed {
                    failures.push(format!(
                        "sigma {sigma} {kind:?}: curve error {ours:.4} N m > {allowed:.4} ({CURVE_RATIO} x {name} {reference:.4} + {CURVE_FLOOR_NM})"
                    ));
                }
            }
            // k_TP+15 on every branch.
            let k15_truth = curve_and_k15(&truth(kind), &[]).1;
            for (i, r) in &sel {
                let Some((_, k15)) = &r.ours else {
                    failures.push(format!("sigma {sigma} {kind:?} branch {i}: no fit"));
                    continue;
                };
                let miss = (k15 - k15_truth).abs();
                if miss <= K15_REL * k15_truth {
                    continue;
                }
                let ref_miss = octave
                    .as_ref()
                    .map(|o| (o[*i].1 - k15_truth).abs())
                    .or(r.raw.as_ref().map(|o| (o.1 - k15_truth).abs()));
                if !ref_miss.is_some_and(|m| miss <= CURVE_RATIO * m) {
                    failures.push(format!(
                        "sigma {sigma} {kind:?} branch {i}: k_TP+15 {k15:.4} vs truth {k15_truth:.4} (reference miss {ref_miss:?})"
                    ));
                }
            }
        }
        eprintln!(
            "{:<8} {:>14} {:>14} {:>14} {:>18}",
            format!("{sigma}"),
            cells[0],
            cells[1],
            cells[2],
            cells[3]
        );
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
