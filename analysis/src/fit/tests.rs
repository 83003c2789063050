//! Synthetic branches from eq. (2) with known parameters and deterministic noise.

use super::*;

/// Deterministic, roughly normal noise (sum of four xorshift uniforms), standard deviation `sd`.
fn noise(n: usize, sd: f64, seed: u64) -> Vec<f64> {
    let mut s = seed.max(1);
    let mut uniform = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            let u: f64 = (0..4).map(|_| uniform()).sum::<f64>() - 2.0;
            u * sd * 3f64.sqrt() // var of the sum of 4 U(0,1) is 1/3
        })
        .collect()
}

/// A flexion branch: `n` samples, angle ramping over `[lo, hi]` deg.
fn branch(p: &Eq2Params, lo: f64, hi: f64, n: usize, sd: f64, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let phi: Vec<f64> = (0..n)
        .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
        .collect();
    let e = noise(n, sd, seed);
    let m = phi.iter().zip(&e).map(|(x, e)| p.eval(*x) + e).collect();
    (phi, m)
}

fn params(c: f64, phi_tp_deg: f64, nu: f64, k_tp: f64, m_tp_nm: f64) -> Eq2Params {
    Eq2Params {
        c,
        phi_tp_deg,
        nu,
        k_tp,
        m_tp_nm,
    }
}

fn max_curve_error(fit: &Eq2Fit, truth: &Eq2Params, phi: &[f64]) -> f64 {
    phi.iter()
        .map(|x| (fit.eval(*x) - truth.eval(*x)).abs())
        .fold(0.0, f64::max)
}

fn report(name: &str, fit: &Eq2Fit, truth: &Eq2Params) {
    eprintln!(
        "{name}: C {:.5} ({:.5}) phi_tp {:.3} ({:.3}) nu {:.4} ({:.4}) k {:.4} ({:.4}) M_tp {:.4} ({:.4}) R {:.4} 2nd {} touched {:?} it {}",
        fit.c,
        truth.c,
        fit.phi_tp_deg,
        truth.phi_tp_deg,
        fit.nu,
        truth.nu,
        fit.k_tp,
        truth.k_tp,
        fit.m_tp_nm,
        truth.m_tp_nm,
        fit.residual_median_nm,
        fit.second_run,
        fit.touched,
        fit.iterations
    );
}

#[test]
fn noise_free_convex_branch_is_recovered_exactly() {
    let truth = params(0.02, -18.0, 2.3, 0.12, 1.5);
    let (phi, m) = branch(&truth, -35.0, 5.0, 200, 0.0, 1);
    let fit = fit_branch(&phi, &m).unwrap();
    report("exact convex", &fit, &truth);
    assert!(fit.converged && fit.accepted);
    assert!((fit.c - truth.c).abs() < 1e-6 * truth.c.max(1.0), "{fit:?}");
    assert!((fit.nu - truth.nu).abs() < 1e-6);
    assert!((fit.phi_tp_deg - truth.phi_tp_deg).abs() < 1e-5);
    assert!((fit.k_tp - truth.k_tp).abs() < 1e-6);
    assert!((fit.m_tp_nm - truth.m_tp_nm).abs() < 1e-5);
    assert!(fit.residual_median_nm < 1e-6);
}

#[test]
fn noisy_convex_branch_is_recovered() {
    let truth = params(0.02, -18.0, 2.3, 0.12, 1.5);
    let (phi, m) = branch(&truth, -35.0, 5.0, 200, 0.1, 7);
    let fit = fit_branch(&phi, &m).unwrap();
    report("noisy convex", &fit, &truth);
    assert!(fit.accepted);
    assert!((fit.nu - truth.nu).abs() < 0.15, "{fit:?}");
    assert!((fit.phi_tp_deg - truth.phi_tp_deg).abs() < 1.5);
    assert!((fit.k_tp - truth.k_tp).abs() < 0.05);
    assert!((fit.m_tp_nm - truth.m_tp_nm).abs() < 0.3);
    assert!(max_curve_error(&fit, &truth, &phi) < 0.1);
    assert!((fit.residual_median_nm - 0.0674).abs() < 0.03); // median |N(0, 0.1)| = 0.0674
}

#[test]
fn concave_branch_nu_below_one_is_recovered() {
    let truth = params(1.5, -12.0, 0.6, 0.1, 0.5);
    let (phi, m) = branch(&truth, -30.0, 10.0, 200, 0.1, 11);
    let fit = fit_branch(&phi, &m).unwrap();
    report("concave", &fit, &truth);
    assert!(fit.accepted);
    assert!((fit.nu - truth.nu).abs() < 0.1, "{fit:?}");
    assert!((fit.c - truth.c).abs() < 0.3);
    assert!((fit.phi_tp_deg - truth.phi_tp_deg).abs() < 0.5);
    assert!((fit.k_tp - truth.k_tp).abs() < 0.05);
    assert!((fit.m_tp_nm - truth.m_tp_nm).abs() < 0.3);
    assert!(max_curve_error(&fit, &truth, &phi) < 0.15);
}

#[test]
fn lower_c_bound_touched_triggers_the_widened_second_run() {
    // C = 0.0005 lies below the first run's lower bound 0.001 but inside the second run's 0.0001.
    let truth = params(0.0005, -20.0, 3.0, 0.1, 1.0);
    let (phi, m) = branch(&truth, -32.0, 8.0, 200, 0.05, 3);
    let fit = fit_branch(&phi, &m).unwrap();
    report("lower C", &fit, &truth);
    assert!(fit.second_run, "{fit:?}");
    assert!(fit.touched_first_run.contains(&Touch {
        param: Param::C,
        side: Side::Lower
    }));
    assert_eq!(fit.bounds.lower[0], 0.0001);
    // Still "touched" by the paper's relative measure: 0.0006 is within 0.001 of the widened
    // interval [0.0001, 100 A0] from its lower end. The fit has nevertheless left the old bound.
    assert!(fit.c < 0.001 * 0.9, "{fit:?}");
    assert!(fit.accepted);
    assert!((fit.c - truth.c).abs() < 0.0002, "{fit:?}");
    assert!((fit.nu - truth.nu).abs() < 0.15);
    assert!((fit.phi_tp_deg - truth.phi_tp_deg).abs() < 1.5);
    assert!(max_curve_error(&fit, &truth, &phi) < 0.1);
}

#[test]
fn extension_branch_with_zero_k_is_recovered() {
    // Decreasing angle (extension), k_TP = 0 on its lower bound as in many rows of tables 7 and 8.
    let truth = params(0.05, -15.0, 1.8, 0.0, -0.5);
    let (mut phi, mut m) = branch(&truth, -35.0, 5.0, 250, 0.1, 5);
    phi.reverse();
    m.reverse();
    let fit = fit_branch(&phi, &m).unwrap();
    report("extension k=0", &fit, &truth);
    assert!(fit.accepted);
    assert!(fit.k_tp < 0.02);
    assert!((fit.nu - truth.nu).abs() < 0.1, "{fit:?}");
    assert!(max_curve_error(&fit, &truth, &phi) < 0.1);
}

#[test]
fn a_fit_is_never_worse_than_its_first_run() {
    // The second run starts from the first run's solution (module doc).
    let truth = params(0.0005, -20.0, 3.0, 0.1, 1.0);
    let (phi, m) = branch(&truth, -32.0, 8.0, 200, 0.05, 3);
    let fit = fit_branch(&phi, &m).unwrap();
    let line = Line::fit(&phi, &m).unwrap();
    let problem = Eq2Problem {
        phi_deg: &phi,
        torque_nm: &m,
    };
    let b1 = first_run_bounds(line.a0, &ranges_of(&phi, &m));
    let x0 = [line.a0, line.zero_torque_deg().unwrap(), 1.0, line.a0, 0.0];
    let run1 = lm::minimize(&problem, x0, &b1, &LmOptions::default());
    assert!(fit.sum_sq_nm2 <= run1.sum_sq);
}

fn ranges_of(phi: &[f64], m: &[f64]) -> BranchRanges {
    let (a, b) = min_max(phi);
    let (c, d) = min_max(m);
    BranchRanges {
        phi_min_deg: a,
        phi_range_deg: b - a,
        m_min_nm: c,
        m_range_nm: d - c,
    }
}

#[test]
fn figures_of_a_recovered_fit_match_the_truth() {
    let truth = params(0.02, -18.0, 2.3, 0.12, 1.5);
    let (phi, m) = branch(&truth, -35.0, 5.0, 200, 0.0, 1);
    let f = fit_branch(&phi, &m).unwrap().figures();
    let t = Figures::of(&truth, -35.0, 5.0);
    for (a, b) in [
        (f.k_lin.unwrap(), t.k_lin.unwrap()),
        (f.k_tp_plus5.unwrap(), t.k_tp_plus5.unwrap()),
        (f.k_tp_plus15.unwrap(), t.k_tp_plus15.unwrap()),
        (f.k_m0.unwrap(), t.k_m0.unwrap()),
        (f.phi_m0_deg.unwrap(), t.phi_m0_deg.unwrap()),
    ] {
        assert!((a - b).abs() < 1e-5, "{a} vs {b}");
    }
}

#[test]
fn bad_branches_give_reasons() {
    assert_eq!(
        fit_branch(&[1.0; 3], &[1.0; 3]),
        Err(FitError::TooFewSamples { n: 3, min: 6 })
    );
    assert_eq!(
        fit_branch(&[1.0; 3], &[1.0; 4]),
        Err(FitError::LengthMismatch { phi: 3, torque: 4 })
    );
    assert_eq!(
        fit_branch(&[2.0; 10], &[1.0; 10]),
        Err(FitError::ZeroAngleRange)
    );
    let phi: Vec<f64> = (0..10).map(f64::from).collect();
    let mut m = phi.clone();
    m[4] = f64::NAN;
    assert!(matches!(
        fit_branch(&phi, &m),
        Err(FitError::NonFinite { index: 4, .. })
    ));
    let falling: Vec<f64> = phi.iter().map(|x| -x).collect();
    assert!(matches!(
        fit_branch(&phi, &falling),
        Err(FitError::NonPositiveSlope { .. })
    ));
    let flat_ish: Vec<f64> = phi.iter().map(|x| 1e-5 * x).collect();
    assert!(matches!(
        fit_branch(&phi, &flat_ish),
        Err(FitError::EmptyBounds {
            param: Param::C,
            ..
        })
    ));
    assert!(matches!(
        fit_branch(&[0.0, 1e308, -1e308, 1.0, 2.0, 3.0], &[0.0; 6]),
        Err(FitError::RangeOverflow)
    ));
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        #[test]
        fn never_panics_on_arbitrary_input(
            phi in proptest::collection::vec(prop_oneof![
                -1e6f64..1e6, any::<f64>(), Just(0.0), Just(f64::NAN)
            ], 0..40),
            m in proptest::collection::vec(prop_oneof![
                -1e6f64..1e6, any::<f64>(), Just(0.0), Just(f64::INFINITY)
            ], 0..40),
        ) {
            let _ = fit_branch(&phi, &m);
            if let Ok(fit) = fit_branch(&phi, &m) {
                let _ = fit.figures();
                prop_assert!(fit.converged);
            }
        }

        #[test]
        fn never_panics_on_plausible_branches(
            c in 0.0f64..3.0, tp in -40.0f64..10.0, nu in 0.0f64..6.0, k in 0.0f64..1.0,
            mtp in -5.0f64..5.0, sd in 0.0f64..2.0, n in 6usize..120, seed in 1u64..1000,
        ) {
            let truth = params(c, tp, nu, k, mtp);
            let (phi, m) = branch(&truth, -35.0, 5.0, n, sd, seed);
            match fit_branch(&phi, &m) {
                Ok(fit) => {
                    let f = fit.figures();
                    prop_assert!(fit.residual_median_nm.is_finite());
                    // In the data wherever phi_TP + 5 is (phi_TP itself may lie outside).
                    prop_assert!(f.k_tp_plus5.is_none_or(f64::is_finite));
                    prop_assert!(f.k_lin.is_none_or(f64::is_finite));
                    for i in 0..N_PARAMS {
                        let v = fit.params().to_array()[i];
                        prop_assert!(v >= fit.bounds.lower[i] && v <= fit.bounds.upper[i]);
                    }
                }
                Err(e) => { let _ = e.to_string(); }
            }
        }
    }
}

#[test]
#[ignore = "diagnostic sweep; run with --ignored --nocapture"]
fn sweep_recovery() {
    let mut s = 12345u64;
    let mut u = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut ok, mut acc, mut noconv, mut other, mut second, mut poor) = (0, 0, 0, 0, 0, 0);
    let mut worst = 0.0f64;
    let mut worst_ssr_ratio = 0.0f64;
    let n_cases = 400;
    let t0 = std::time::Instant::now();
    for case in 0..n_cases {
        let truth = params(
            0.0005 + 1.5 * u() * u(),
            -35.0 + 40.0 * u(),
            0.3 + 4.5 * u(),
            0.4 * u() * (u() > 0.3) as u8 as f64,
            -5.0 + 10.0 * u(),
        );
        let sd = 0.05 + 0.4 * u();
        let (phi, m) = branch(
            &truth,
            -35.0,
            5.0,
            150 + (u() * 200.0) as usize,
            sd,
            case + 1,
        );
        if let Ok(only) = std::env::var("SWEEP_CASE")
            && only.parse::<u64>().ok() != Some(case)
        {
            continue;
        }
        let e_true: f64 = phi
            .iter()
            .zip(&m)
            .map(|(x, y)| (truth.eval(*x) - y).powi(2))
            .sum();
        let options = FitOptions {
            starts: if std::env::var("SWEEP_PAPER").is_ok() {
                Starts::Paper
            } else {
                Starts::PaperAndGrid
            },
        };
        match fit_branch_with(&phi, &m, &options) {
            Ok(fit) => {
                ok += 1;
                acc += fit.accepted as usize;
                second += fit.second_run as usize;
                let err = max_curve_error(&fit, &truth, &phi);
                worst = worst.max(err / sd);
                worst_ssr_ratio = worst_ssr_ratio.max(fit.sum_sq_nm2 / e_true);
                if fit.sum_sq_nm2 > 1.05 * e_true {
                    poor += 1;
                    eprintln!("poor: ssr {} vs truth {} {truth:?}", fit.sum_sq_nm2, e_true);
                    report("poor", &fit, &truth);
                }
            }
            Err(FitError::NoConvergence { stop, fit, .. }) => {
                noconv += 1;
                eprintln!(
                    "noconv case {case} {stop:?} {truth:?} ssr {} vs {e_true}",
                    fit.sum_sq_nm2
                );
            }
            Err(e) => {
                other += 1;
                eprintln!("error {e} {truth:?}");
            }
        }
    }
    eprintln!("{:?} per branch", t0.elapsed() / n_cases as u32);
    eprintln!(
        "ok {ok} accepted {acc} second {second} poor (ssr > 1.05 truth) {poor} noconv {noconv} other {other}; worst curve err / sd {worst:.2}; worst ssr/ssr_true {worst_ssr_ratio:.3}"
    );
}

/// Random plausible branches (ranges of tables 7 and 8): the multi-start option finds a minimum at
/// least as low as the truth's on every branch; the paper's single start (the default) ends in a
/// clearly worse minimum on a few (counted, and never better than the multi-start).
#[test]
fn random_plausible_branches_are_fitted_at_least_as_well_as_the_truth() {
    let mut s = 2024u64;
    let mut u = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let cases = 60;
    let mut converged = 0;
    let mut paper_worse = 0;
    for case in 0..cases {
        let truth = params(
            0.0005 + 1.5 * u() * u(),
            -35.0 + 40.0 * u(),
            0.3 + 4.5 * u(),
            0.4 * u(),
            -5.0 + 10.0 * u(),
        );
        let sd = 0.05 + 0.4 * u();
        let (phi, m) = branch(&truth, -35.0, 5.0, 200, sd, case + 1);
        let ssr_truth: f64 = phi
            .iter()
            .zip(&m)
            .map(|(x, y)| (truth.eval(*x) - y).powi(2))
            .sum();
        let multi = FitOptions {
            starts: Starts::PaperAndGrid,
        };
        if let (Ok(paper), Ok(fit)) = (fit_branch(&phi, &m), fit_branch_with(&phi, &m, &multi)) {
            assert!(
                fit.sum_sq_nm2 <= paper.sum_sq_nm2 * (1.0 + 1e-9),
                "case {case}"
            );
            paper_worse += (paper.sum_sq_nm2 > 1.001 * ssr_truth) as usize;
            converged += 1;
            // The global minimum is at or below the truth's sum of squares.
            assert!(
                fit.sum_sq_nm2 <= 1.001 * ssr_truth,
                "case {case}: {fit:?} {truth:?}"
            );
            assert!(
                max_curve_error(&fit, &truth, &phi) < 2.5 * sd,
                "case {case}"
            );
            assert!(fit.accepted);
        }
    }
    assert!(converged >= cases - 2, "{converged} of {cases} converged");
    eprintln!(
        "the paper's single start ended above the truth's sum of squares on {paper_worse} of {converged}"
    );
}
