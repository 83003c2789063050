//! Cross-check of the eq. (2) fit against GNU Octave's `lsqcurvefit` (optim package), the tool
//! the paper used (sect. 2.4.1), on synthetic branches with known parameters and noise: convex,
//! concave (`nu < 1`) and nearly linear ones whose first run touches the lower `C` bound.
//!
//! Claims tested on every branch, for the default fit (the paper's procedure, one start):
//! - our summed squared residual is no larger than Octave's, up to a relative
//!   [`SSR_REL_EPS`] (both solvers stop at a 1e-10 change tolerance, not at the exact minimum);
//! - ours is a minimum to Octave's solver: `lsqcurvefit` started from our solution (within the
//!   bounds our fit ended in) finds no lower sum of squares;
//! - where both converge, they end in the same minimum (sums of squares within
//!   [`SAME_MINIMUM_REL`]) and every parameter agrees within 1 % (plus [`PARAM_ABS_OF_BOUNDS`] of
//!   its first-run bound interval, for values at zero such as `k_TP` on its bound); a fit with
//!   `nu` near 0 is a step function whose `phi_TP` is not determined, so only its sum of squares
//!   is compared, and as S is piecewise constant in `phi_TP` there, the two may stop on
//!   different plateaus: then ours must be the lower (and a minimum to Octave, as above);
//! - the first run touches a bound, and a second run is made, exactly where Octave's does;
//! - the multi-start option is never worse than the default.
//!
//! The script is `analysis/octave/eq2_lsqcurvefit.m`. Without `octave-cli` and its optim package
//! the test prints one `SKIPPED` line; with `TBM_REQUIRE_OCTAVE` set (CI) it fails instead.
//! It also prints the time per fit of both (Octave's measured with tic/toc inside Octave, so its
//! start-up is excluded); timing is printed, never asserted.

mod common;

use std::time::Instant;

use analysis::characteristic::{AnalysisOptions, analyze, smooth_by_branch};
use analysis::report::{TrialInput, build};
use analysis::savgol::{ANGLE_WINDOW, TORQUE_WINDOW};
use analysis::synthetic::bench_trial_csv;
use analysis::trial::{Phase, read_samples};
use common::{
    OctaveRun, fit_with_octave, octave_ready, refit_with_octave_from, signal_ready,
    trial_with_octave,
};

use analysis::eq2::Eq2Params;
use analysis::fit::{BranchRanges, FitOptions, Starts, first_run_bounds, fit_branch_with};
use analysis::regression::Line;
use analysis::synthetic::{Noise, branch};

/// Relative slack on "our sum of squares is no larger than Octave's".
const SSR_REL_EPS: f64 = 1e-7;
/// Two fits with sums of squares this close (relative) sit in the same minimum.
const SAME_MINIMUM_REL: f64 = 1e-4;
/// Parameter agreement where both fits sit in the same minimum (sect. 2.4.1's cross-check aim).
const PARAM_REL: f64 = 0.01;
/// Absolute floor of the parameter comparison, as a fraction of the first-run bound interval
/// (for values at or near zero, e.g. `k_TP` on its lower bound).
const PARAM_ABS_OF_BOUNDS: f64 = 1e-6;
/// A fitted `nu` below this is a step function (see the test).
const DEGENERATE_NU: f64 = 0.01;
/// Samples per branch (a 40 deg branch at 10 deg/s and 50 Hz).
const N: usize = 200;
/// Fits of the timing branch inside Octave.
const OCTAVE_REPS: usize = 20;
/// Fits of the timing branch on our side.
const OUR_REPS: usize = 500;

struct Case {
    name: &'static str,
    p: Eq2Params,
    phi_deg: (f64, f64),
    noise_nm: f64,
}

fn cases() -> Vec<Case> {
    let e = |c, phi_tp_deg, nu, k_tp, m_tp_nm| Eq2Params {
        c,
        phi_tp_deg,
        nu,
        k_tp,
        m_tp_nm,
    };
    let mut v = vec![
        Case {
            name: "convex nu 2.2",
            p: e(0.02, -15.0, 2.2, 0.15, 2.0),
            phi_deg: (-35.0, 5.0),
            noise_nm: 0.1,
        },
        Case {
            name: "convex nu 2.2 ext",
            p: e(0.02, -15.0, 2.2, 0.15, 0.5),
            phi_deg: (5.0, -35.0),
            noise_nm: 0.2,
        },
        Case {
            name: "convex nu 1.5",
            p: e(0.05, -20.0, 1.5, 0.1, 1.0),
            phi_deg: (-35.0, 0.0),
            noise_nm: 0.1,
        },
        Case {
            name: "convex nu 3",
            p: e(0.0005, -18.0, 3.0, 0.2, 3.0),
            phi_deg: (-35.0, 5.0),
            noise_nm: 0.15,
        },
        Case {
            name: "convex nu 4",
            p: e(0.00002, -20.0, 4.0, 0.3, 2.0),
            phi_deg: (-30.0, 10.0),
            noise_nm: 0.1,
        },
        Case {
            name: "concave nu 0.5",
            p: e(0.8, -15.0, 0.5, 0.2, 4.0),
            phi_deg: (-35.0, 5.0),
            noise_nm: 0.1,
        },
        Case {
            name: "concave nu 0.7",
            p: e(0.5, -10.0, 0.7, 0.1, 1.0),
            phi_deg: (-30.0, 10.0),
            noise_nm: 0.05,
        },
        Case {
            name: "concave nu 0.6 ext",
            p: e(0.6, -22.0, 0.6, 0.15, 3.0),
            phi_deg: (0.0, -40.0),
            noise_nm: 0.2,
        },
        Case {
            name: "C bound: almost linear",
            p: e(0.0003, -15.0, 2.0, 0.25, 1.0),
            phi_deg: (-35.0, 5.0),
            noise_nm: 0.1,
        },
        Case {
            name: "C bound: linear",
            p: e(0.0, -15.0, 1.0, 0.3, 0.0),
            phi_deg: (-30.0, 10.0),
            noise_nm: 0.1,
        },
        Case {
            name: "low noise convex",
            p: e(0.01, -12.0, 2.5, 0.05, 0.0),
            phi_deg: (-35.0, 5.0),
            noise_nm: 0.01,
        },
        Case {
            name: "noisy convex",
            p: e(0.02, -15.0, 2.0, 0.1, 2.0),
            phi_deg: (-35.0, 5.0),
            noise_nm: 0.5,
        },
    ];
    // The simulated spine's range: a stiff, strongly convex branch.
    v.push(Case {
        name: "stiff convex",
        p: e(0.004, -25.0, 2.8, 0.6, 5.0),
        phi_deg: (-26.0, -12.0),
        noise_nm: 0.1,
    });
    v
}

fn bounds_of(phi: &[f64], m: &[f64]) -> analysis::lm::Bounds<5> {
    let line = Line::fit(phi, m).unwrap();
    let min_max = |v: &[f64]| {
        v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, x| {
            (a.0.min(*x), a.1.max(*x))
        })
    };
    let ((lo, hi), (mlo, mhi)) = (min_max(phi), min_max(m));
    first_run_bounds(
        line.a0,
        &BranchRanges {
            phi_min_deg: lo,
            phi_range_deg: hi - lo,
            m_min_nm: mlo,
            m_range_nm: mhi - mlo,
        },
    )
}

fn close(a: f64, b: f64, abs_floor: f64) -> bool {
    (a - b).abs() <= PARAM_REL * a.abs().max(b.abs()) + abs_floor
}

/// Held by each test for its whole run: the two time Octave and us, and a test running beside
/// the other would take a core from what it times.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn our_fit_matches_octave_lsqcurvefit() {
    let _alone = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    if !octave_ready() {
        eprintln!("SKIPPED octave cross-check: octave-cli with the optim package is not installed");
        return;
    }
    let cases = cases();
    let mut noise = Noise::new(20_240_611);
    let data: Vec<(Vec<f64>, Vec<f64>)> = cases
        .iter()
        .map(|c| branch(&c.p, c.phi_deg.0, c.phi_deg.1, N, c.noise_nm, &mut noise))
        .collect();
    let OctaveRun {
        fits: octave,
        s_per_fit: octave_s_per_fit,
    } = fit_with_octave("crosscheck", &data, 0, OCTAVE_REPS);

    // Our default fit of every branch, and Octave's solver started from it: where a branch's
    // minimum is not unique, Octave's judgement of our own minimum is what can be compared.
    let ours_all: Vec<_> = data
        .iter()
        .map(|(phi, m)| fit_branch_with(phi, m, &FitOptions::default()).expect("our fit converges"))
        .collect();
    let starts: Vec<([f64; 5], bool)> = ours_all
        .iter()
        .map(|f| (f.params().to_array(), f.second_run))
        .collect();
    let from_ours = refit_with_octave_from("crosscheck-from-ours", &data, &starts);

    let mut failures = Vec::new();
    let (mut same, mut second_runs) = (0, 0);
    eprintln!(
        "{:<24} {:>12} {:>12} {:>9} {:>9}  parameters (ours / octave)",
        "branch", "S ours", "S octave", "oct conv", "2nd runs"
    );
    for ((((case, (phi, m)), oct), ours), from_ours) in cases
        .iter()
        .zip(&data)
        .zip(&octave)
        .zip(&ours_all)
        .zip(&from_ours)
    {
        let multi = fit_branch_with(
            phi,
            m,
            &FitOptions {
                starts: Starts::PaperAndGrid,
            },
        );
        let q = ours.params().to_array();
        second_runs += ours.second_run as usize;
        if ours.second_run != oct.second_run {
            failures.push(format!(
                "{}: second run ours {} octave {}",
                case.name, ours.second_run, oct.second_run
            ));
        }
        eprintln!(
            "{:<24} {:>12.6} {:>12.6} {:>9} {:>4}/{:<4}  {:.5?} / {:.5?}",
            case.name,
            ours.sum_sq_nm2,
            oct.sum_sq,
            oct.converged,
            ours.second_run,
            oct.second_run,
            q,
            oct.p
        );
        if ours.sum_sq_nm2 > oct.sum_sq * (1.0 + SSR_REL_EPS) {
            failures.push(format!(
                "{}: our S {} > octave's {}",
                case.name, ours.sum_sq_nm2, oct.sum_sq
            ));
        }
        if let Ok(p) = &multi {
            // The multi-start option is never worse than the paper's procedure it starts with.
            if p.sum_sq_nm2 > ours.sum_sq_nm2 * (1.0 + SSR_REL_EPS) {
                failures.push(format!(
                    "{}: multi-start S {} > the paper start's {}",
                    case.name, p.sum_sq_nm2, ours.sum_sq_nm2
                ));
            }
        }
        // Ours is a minimum to Octave's solver: started from it, Octave finds nothing lower.
        if from_ours.sum_sq < ours.sum_sq_nm2 * (1.0 - SSR_REL_EPS) {
            failures.push(format!(
                "{}: Octave started from our fit finds S {} below our {} ({:.5?})",
                case.name, from_ours.sum_sq, ours.sum_sq_nm2, from_ours.p
            ));
        }
        if !oct.converged {
            continue;
        }
        let step_fit = q[2] < DEGENERATE_NU || oct.p[2] < DEGENERATE_NU;
        // Both converged: the same minimum, and the same parameters.
        if (ours.sum_sq_nm2 - oct.sum_sq).abs() > SAME_MINIMUM_REL * oct.sum_sq.max(1e-12) {
            if step_fit && ours.sum_sq_nm2 < oct.sum_sq {
                // A step fit (nu at 0): S is piecewise constant in phi_TP, so a solver stops on
                // whichever plateau its path reaches; Octave's own path depends on its BLAS
                // (with OpenBLAS and with the reference BLAS it ends on different plateaus of
                // this branch). Ours is lower than Octave's and a minimum to Octave's solver
                // (checked above): that is the claim a non-unique minimum allows.
                eprintln!(
                    "{}: a step fit (nu {:.1e}); Octave's path ends on another plateau (S {}), ours is lower (S {}) and Octave started from it stays (S {})",
                    case.name, q[2], oct.sum_sq, ours.sum_sq_nm2, from_ours.sum_sq
                );
                continue;
            }
            failures.push(format!(
                "{}: different minima, S {} (ours) and {} (octave)",
                case.name, ours.sum_sq_nm2, oct.sum_sq
            ));
            continue;
        }
        same += 1;
        if step_fit {
            // nu = 0 makes eq. (2) a step at phi_TP: S is flat while phi_TP moves between two
            // samples, so phi_TP and M_TP are not determined; only S is compared.
            continue;
        }
        let b = bounds_of(phi, m);
        for (i, (ours_i, oct_i)) in q.iter().zip(&oct.p).enumerate() {
            let floor = PARAM_ABS_OF_BOUNDS * (b.upper[i] - b.lower[i]);
            if !close(*ours_i, *oct_i, floor) {
                failures.push(format!(
                    "{}: parameter {i}: ours {ours_i} octave {oct_i} (S {} and {})",
                    case.name, ours.sum_sq_nm2, oct.sum_sq
                ));
            }
        }
    }
    assert!(
        second_runs >= 1,
        "the C-bound cases exercise the second run"
    );

    // Speed: the paper's procedure (the default) and the multi-start option, on branch 0.
    let (phi, m) = &data[0];
    let t = Instant::now();
    for _ in 0..OUR_REPS {
        let _ = std::hint::black_box(fit_branch_with(
            phi,
            m,
            &FitOptions {
                starts: Starts::Paper,
            },
        ));
    }
    let paper_s = t.elapsed().as_secs_f64() / OUR_REPS as f64;
    let t = Instant::now();
    for _ in 0..OUR_REPS {
        let _ = std::hint::black_box(fit_branch_with(
            phi,
            m,
            &FitOptions {
                starts: Starts::PaperAndGrid,
            },
        ));
    }
    let multi_s = t.elapsed().as_secs_f64() / OUR_REPS as f64;
    eprintln!(
        "one {N}-sample branch: octave lsqcurvefit {:.3} ms, ours {:.1} us (the paper's procedure, the default: {:.0}x faster), {:.1} us (multi-start: {:.0}x faster); {same} of {} branches in the same minimum",
        octave_s_per_fit * 1e3,
        paper_s * 1e6,
        octave_s_per_fit / paper_s,
        multi_s * 1e6,
        octave_s_per_fit / multi_s,
        cases.len()
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Runs of our end-to-end analysis timed (the fastest counts, as Octave's single pass).
const TRIAL_REPS: usize = 10;

/// A 20-cycle trial end to end (the bench's trial): our per-branch smoothing equals `sgolayfilt`'s
/// on every row, every branch's fit ends in Octave's minimum or a lower one, and the times of both
/// whole passes are printed side by side (ours includes reading `samples.csv`; Octave's excludes
/// reading and start-up).
#[test]
fn a_trial_end_to_end_matches_octave() {
    let _alone = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    if !octave_ready() || !signal_ready() {
        eprintln!(
            "SKIPPED trial cross-check: octave-cli with the optim and signal packages is not installed"
        );
        return;
    }
    let text = bench_trial_csv();
    let samples = read_samples(text.as_bytes()).unwrap();
    let phase_code = |p: Phase| match p {
        Phase::Flexion => 1u8,
        Phase::Extension => 2,
        _ => 0,
    };
    let rows: Vec<(u32, u8, f64, f64)> = (0..samples.len())
        .map(|i| {
            (
                samples.cycle[i],
                phase_code(samples.phase[i]),
                samples.lumbar_deg[i],
                samples.torque_a_nm[i],
            )
        })
        .collect();
    let octave = trial_with_octave(&rows);

    // As `tbm analyze` runs it (the branches fitted on every core), and on one core.
    let cores = std::thread::available_parallelism().unwrap_or(std::num::NonZeroUsize::MIN);
    let time_ours = |threads| {
        let options = AnalysisOptions {
            threads,
            ..AnalysisOptions::default()
        };
        let mut best_s = f64::INFINITY;
        let mut analysis = None;
        for _ in 0..TRIAL_REPS {
            let t = Instant::now();
            let s = read_samples(std::hint::black_box(text.as_bytes())).unwrap();
            let a = analyze(&s, &options);
            let report = build(
                &[TrialInput {
                    name: "bench",
                    subject: "s01",
                    note: "",
                    samples: &s,
                    analysis: &a,
                }],
                &[],
            );
            std::hint::black_box(report);
            best_s = best_s.min(t.elapsed().as_secs_f64());
            analysis = Some(a);
        }
        (best_s, analysis.unwrap())
    };
    let (one_core_s, one_core) = time_ours(std::num::NonZeroUsize::MIN);
    let (ours_s, analysis) = time_ours(cores);
    assert_eq!(
        one_core, analysis,
        "the analysis depends on the number of threads"
    );

    let mut failures = Vec::new();
    // The smoothing, row by row.
    let branches: Vec<_> = analysis.branches.iter().map(|b| b.branch.clone()).collect();
    let phi = smooth_by_branch(&samples.lumbar_deg, &branches, ANGLE_WINDOW);
    let torque = smooth_by_branch(&samples.torque_a_nm, &branches, TORQUE_WINDOW);
    let mut worst: f64 = 0.0;
    for &(row, phi_o, m_o) in &octave.smoothed {
        worst = worst
            .max((phi[row] - phi_o).abs())
            .max((torque[row] - m_o).abs());
    }
    if octave.smoothed.len() != branches.iter().map(|b| b.rows.len()).sum::<usize>() || worst > 1e-9
    {
        failures.push(format!(
            "smoothing differs from sgolayfilt by up to {worst:e} on {} rows",
            octave.smoothed.len()
        ));
    }
    // The fits, branch by branch.
    assert_eq!(analysis.branches.len(), octave.branches.len());
    let mut same = 0;
    for (b, o) in analysis.branches.iter().zip(&octave.branches) {
        assert_eq!(b.branch.rows.start, o.first_row);
        let Ok(fit) = &b.outcome else {
            failures.push(format!("branch at row {}: {:?}", o.first_row, b.outcome));
            continue;
        };
        let s = fit.fit.sum_sq_nm2;
        if s > o.sum_sq * (1.0 + SSR_REL_EPS) {
            failures.push(format!(
                "branch at row {}: our S {s} > octave's {} (ours {:?}, octave {:?})",
                o.first_row,
                o.sum_sq,
                fit.fit.params().to_array(),
                o.p
            ));
        }
        same += ((s - o.sum_sq).abs() <= SAME_MINIMUM_REL * o.sum_sq) as usize;
        if fit.fit.second_run != o.second_run {
            failures.push(format!(
                "branch at row {}: second run ours {} octave {}",
                o.first_row, fit.fit.second_run, o.second_run
            ));
        }
    }
    eprintln!(
        "a 20-cycle trial end to end ({} branches, {same} in Octave's minimum; smoothing within {worst:.1e} of sgolayfilt): octave {:.3} s, ours {:.2} ms on {cores} cores as tbm analyze runs it: {:.0}x faster ({:.2} ms on one core: {:.0}x)",
        octave.branches.len(),
        octave.seconds,
        ours_s * 1e3,
        octave.seconds / ours_s,
        one_core_s * 1e3,
        octave.seconds / one_core_s
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
