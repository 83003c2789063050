//! End to end: a synthetic cyclic trial as `samples.csv` text, read, smoothed, split, fitted and
//! summarised.

use super::*;
use crate::branches::BranchKind;
use crate::characteristic::CutShort;
use crate::eq2::Eq2Params;
use crate::summary::{Quantity, summarize};
use crate::synthetic::{EXAMPLE_EXTENSION, EXAMPLE_FLEXION};
use crate::trial::read_samples;

const FLEX: Eq2Params = EXAMPLE_FLEXION;
const EXT: Eq2Params = EXAMPLE_EXTENSION;

/// `cycles` flexion-extension cycles between -35 and 5 deg at 10 deg/s, 50 Hz, after 1 s idle.
fn trial_csv(cycles: u32, nan_at: Option<usize>) -> String {
    let mut out = String::from(
        "t_s,cycle,phase,torque_a_nm,torque_b_nm,angle_a_deg,angle_b_deg,angle_s_deg,lumbar_deg,safety\n",
    );
    let mut row = 0usize;
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut noise = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.3
    };
    let mut push = |cycle: u32, phase: &str, phi: f64, m: f64, out: &mut String| {
        let torque = if nan_at == Some(row) {
            "NaN".to_string()
        } else {
            format!("{m:.4}")
        };
        out.push_str(&format!(
            "{:.2},{cycle},{phase},{torque},0.0,{:.3},0,0,{phi:.4},armed\n",
            row as f64 * 0.02,
            phi - 40.0
        ));
        row += 1;
    };
    for _ in 0..50 {
        push(0, "idle", -35.0, FLEX.eval(-35.0), &mut out);
    }
    for c in 1..=cycles {
        for i in 0..200 {
            let phi = -35.0 + 0.2 * i as f64;
            push(c, "flexion", phi, FLEX.eval(phi) + noise(), &mut out);
        }
        for i in 0..200 {
            let phi = 5.0 - 0.2 * i as f64;
            push(c, "extension", phi, EXT.eval(phi) + noise(), &mut out);
        }
    }
    for _ in 0..25 {
        push(cycles, "stop", -35.0, EXT.eval(-35.0), &mut out);
    }
    out
}

#[test]
fn a_synthetic_trial_is_fitted_branch_by_branch() {
    let samples = read_samples(trial_csv(4, None).as_bytes()).unwrap();
    let a = analyze(&samples, &AnalysisOptions::default());
    assert_eq!(a.angle, AngleSource::Lumbar);
    assert_eq!(a.branches.len(), 8);
    for b in &a.branches {
        let fit = &b.outcome.as_ref().expect("fitted").fit;
        assert!(fit.accepted, "{b:?}");
        let truth = match b.branch.kind {
            BranchKind::Flexion => FLEX,
            BranchKind::Extension => EXT,
        };
        // Each branch is smoothed on its own, so the curve holds up to the reversals.
        for phi in [-35.0, -25.0, -15.0, -5.0, 5.0] {
            assert!(
                (fit.eval(phi) - truth.eval(phi)).abs() < 0.25,
                "{phi}: {b:?}"
            );
        }
    }
    let (counts, table) = summarize(&a.branches);
    assert_eq!((counts.flexion_accepted, counts.extension_accepted), (4, 4));
    let phi_m0 = table
        .iter()
        .find(|s| s.quantity == Quantity::PhiM0)
        .unwrap();
    let truth_flex = Figures::of(&FLEX, -35.0, 5.0).phi_m0_deg.unwrap();
    let truth_ext = Figures::of(&EXT, -35.0, 5.0).phi_m0_deg.unwrap();
    assert!(
        (phi_m0.flexion.unwrap().median - truth_flex).abs() < 0.5,
        "{phi_m0:?}"
    );
    assert!(
        (phi_m0.extension.unwrap().median - truth_ext).abs() < 0.5,
        "{phi_m0:?}"
    );
    let paired = phi_m0.paired.unwrap();
    assert_eq!(paired.n_used, 4);
    // Exact: all four differences have the same sign, the smallest possible two-sided p for n = 4.
    assert!((paired.p_two_sided - 0.125).abs() < 1e-12);
}

#[test]
fn a_nan_torque_spoils_only_its_branch_and_gives_a_reason() {
    // Row 50 + 200 + 100: the middle of cycle 1's extension.
    let samples = read_samples(trial_csv(2, Some(350)).as_bytes()).unwrap();
    assert_eq!(samples.issues.len(), 1);
    let a = analyze(&samples, &AnalysisOptions::default());
    assert_eq!(a.branches.len(), 4);
    let bad = &a.branches[1];
    assert_eq!(
        (bad.branch.cycle, bad.branch.kind),
        (1, BranchKind::Extension)
    );
    match &bad.outcome {
        Err(BranchFailure::MissingSamples { count, first_row }) => {
            assert_eq!((*count, *first_row), (1, 350));
        }
        other => panic!("{other:?}"),
    }
    assert!(a.branches[0].accepted().is_some());
    assert!(a.branches[3].accepted().is_some());
}

#[test]
fn a_torn_trial_and_short_or_empty_trials_never_panic() {
    let mut text = trial_csv(1, None);
    text.push_str("18.00,1,extension,1.2");
    let samples = read_samples(text.as_bytes()).unwrap();
    assert!(samples.torn_last_line.is_some());
    assert_eq!(
        analyze(&samples, &AnalysisOptions::default())
            .branches
            .len(),
        2
    );

    // 10 idle and 20 flexion rows: shorter than the 51-sample angle window.
    let full = trial_csv(1, None);
    let mut lines = full.lines();
    let header = lines.next().unwrap();
    let short: String = std::iter::once(header)
        .chain(lines.skip(40).take(30))
        .map(|l| format!("{l}\n"))
        .collect();
    let a = analyze(
        &read_samples(short.as_bytes()).unwrap(),
        &AnalysisOptions::default(),
    );
    assert_eq!(a.branches.len(), 1);
    assert_eq!(
        a.branches[0].outcome,
        Err(BranchFailure::CutShort(CutShort::EndOfRecord))
    );
    let (counts, table) = summarize(&a.branches);
    assert_eq!(counts.flexion_accepted, 0);
    assert!(table.iter().all(|s| s.flexion.is_none()));

    let a = analyze(&Samples::default(), &AnalysisOptions::default());
    assert!(a.branches.is_empty());
}

/// Rows of `trial_csv` text, header first, with `edit(row, fields)` applied to each data row.
fn edited(text: &str, mut edit: impl FnMut(usize, &mut Vec<String>)) -> String {
    let mut lines = text.lines();
    let mut out = format!("{}\n", lines.next().unwrap());
    for (row, line) in lines.enumerate() {
        let mut f: Vec<String> = line.split(',').map(String::from).collect();
        edit(row, &mut f);
        out.push_str(&f.join(","));
        out.push('\n');
    }
    out
}

#[test]
fn branches_cut_short_or_too_short_are_rejected_with_their_reason() {
    // Rows: 50 idle, then per cycle 200 flexion and 200 extension, then 25 stop.
    let flex = |c: usize| 50 + 400 * (c - 1);
    let ext = |c: usize| flex(c) + 200;
    let text = edited(&trial_csv(4, None), |row, f| {
        // Cycle 1's extension paused for 20 samples in its middle.
        if (ext(1) + 90..ext(1) + 110).contains(&row) {
            f[2] = "hold".into();
        }
        // A trip in cycle 3's flexion.
        if row == flex(3) + 120 {
            f[9] = "tripped".into();
        }
    });
    let a = analyze(
        &read_samples(text.as_bytes()).unwrap(),
        &AnalysisOptions::default(),
    );
    let outcome = |cycle: u32, kind: BranchKind, nth: usize| {
        a.branches
            .iter()
            .filter(|b| b.branch.cycle == cycle && b.branch.kind == kind)
            .nth(nth)
            .map(|b| b.outcome.clone())
            .unwrap()
    };
    assert_eq!(
        outcome(1, BranchKind::Extension, 0),
        Err(BranchFailure::CutShort(CutShort::Pause {
            row: ext(1) + 90
        }))
    );
    assert!(matches!(
        outcome(1, BranchKind::Extension, 1),
        Err(BranchFailure::TooShort { span_deg, reference_deg })
            if (span_deg - 17.8).abs() < 0.01 && (reference_deg - 39.8).abs() < 0.01
    ));
    assert_eq!(
        outcome(3, BranchKind::Flexion, 0),
        Err(BranchFailure::CutShort(CutShort::Trip {
            row: flex(3) + 120
        }))
    );
    for (cycle, kind) in [
        (1, BranchKind::Flexion),
        (2, BranchKind::Flexion),
        (2, BranchKind::Extension),
        (3, BranchKind::Extension),
        (4, BranchKind::Flexion),
        // The last extension, followed by the protocol's stop phase, is whole.
        (4, BranchKind::Extension),
    ] {
        assert!(outcome(cycle, kind, 0).is_ok(), "{cycle} {kind:?}");
    }

    // An operator stop in cycle 2's flexion: the record goes on in the stop phase.
    let text = edited(&trial_csv(2, None), |row, f| {
        if row >= flex(2) + 100 {
            f[2] = "stop".into();
        }
    });
    let a = analyze(
        &read_samples(text.as_bytes()).unwrap(),
        &AnalysisOptions::default(),
    );
    assert_eq!(a.branches.len(), 3);
    assert_eq!(
        a.branches[2].outcome,
        Err(BranchFailure::CutShort(CutShort::Stop {
            row: flex(2) + 100
        }))
    );
    let row = crate::report::BranchRow::of(&a.branches[2]);
    assert_eq!(
        row.reason.as_deref(),
        Some("cut short by a stop (phase stop from row 550)")
    );
}

#[test]
fn a_torque_ramp_yields_its_rise_and_release() {
    // 1 s settle at 0 N m, a rise to 20 N m at 2 N m/s, a release at 4 N m/s, then the stop phase.
    let mut text = String::from(
        "t_s,cycle,phase,torque_a_nm,torque_b_nm,angle_a_deg,angle_b_deg,angle_s_deg,lumbar_deg,safety\n",
    );
    let mut row = 0usize;
    let mut push = |phase: &str, m: f64, text: &mut String| {
        // The characteristic's inverse on the flexion branch, stepped by bisection.
        let (mut lo, mut hi) = (-60.0f64, 30.0f64);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if FLEX.eval(mid) < m {
                lo = mid
            } else {
                hi = mid
            }
        }
        text.push_str(&format!(
            "{:.2},0,{phase},{m:.4},0.0,{:.4},0,0,{lo:.4},armed\n",
            row as f64 * 0.02,
            lo - 40.0
        ));
        row += 1;
    };
    let rest = 0.0;
    for _ in 0..50 {
        push("ramp", rest, &mut text);
    }
    for i in 0..500 {
        push("ramp", rest + 0.04 * i as f64, &mut text);
    }
    for i in 0..250 {
        push("ramp", rest + 20.0 - 0.08 * i as f64, &mut text);
    }
    for _ in 0..25 {
        push("stop", rest, &mut text);
    }
    let a = analyze(
        &read_samples(text.as_bytes()).unwrap(),
        &AnalysisOptions::default(),
    );
    let kinds: Vec<(u32, BranchKind)> = a
        .branches
        .iter()
        .map(|b| (b.branch.cycle, b.branch.kind))
        .collect();
    assert_eq!(
        kinds,
        [(1, BranchKind::Flexion), (1, BranchKind::Extension)]
    );
    let rise = a.branches[0]
        .accepted()
        .expect("the rise is fitted and accepted");
    let (lo, hi) = (rise.fit.phi_min_deg, rise.fit.phi_max_deg);
    assert!(hi - lo > 10.0, "{lo} .. {hi}");
    for k in 0..=10 {
        let phi = lo + (hi - lo) * k as f64 / 10.0;
        // Under a torque ramp the angle moves fastest at low torque, so the 51-sample angle
        // window bends the start of the branch most: 0.16 N m there, under 0.07 N m elsewhere.
        let err = rise.fit.eval(phi) - FLEX.eval(phi);
        assert!(err.abs() < 0.2, "{phi}: {err}");
    }
}

/// A stroke whose constant velocity lasts 30 samples (a fast stroke between jerk-limited start
/// and stop) is rejected for that, not for "missing samples": the smoothing needs 51.
#[test]
fn a_branch_with_too_little_constant_velocity_says_so() {
    // Rows: 50 idle, then 200 flexion; its angle of A accelerates for 85 samples, runs at
    // constant velocity for 30 and decelerates for 85 (symmetric, 0.02 s apart).
    let (start, n, ramp) = (50usize, 200usize, 85usize);
    let angle = |k: usize| -> f64 {
        let (a, dt) = (1.0, 0.02);
        let t = k as f64 * dt;
        let t_ramp = ramp as f64 * dt;
        let v = a * t_ramp;
        let x_ramp = 0.5 * a * t_ramp * t_ramp;
        if k <= ramp {
            0.5 * a * t * t
        } else if k <= n - ramp {
            x_ramp + v * (t - t_ramp)
        } else {
            let u = t - (n - ramp) as f64 * dt;
            x_ramp + v * ((n - 2 * ramp) as f64 * dt) + v * u - 0.5 * a * u * u
        }
    };
    let text = edited(&trial_csv(1, None), |row, f| {
        if (start..start + n).contains(&row) {
            f[5] = format!("{:.4}", angle(row - start) - 75.0);
        }
    });
    let a = analyze(
        &read_samples(text.as_bytes()).unwrap(),
        &AnalysisOptions::default(),
    );
    let flexion = a
        .branches
        .iter()
        .find(|b| b.branch.kind == BranchKind::Flexion)
        .unwrap();
    match &flexion.outcome {
        Err(
            e @ BranchFailure::ShortSteady {
                samples,
                branch_samples: 200,
                needed: 51,
            },
        ) => {
            // The 30 samples plus those of the ends within 5 % of the velocity (1 deg/s^2 at
            // 1.7 deg/s: about 0.085 s either side) and the central difference's reach.
            assert!((30..=45).contains(samples), "{e}");
            assert!(e.is_rejection());
            assert!(e.to_string().contains("at constant velocity"), "{e}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(
        flexion.why_not().as_deref(),
        Some("too little constant velocity")
    );
}
