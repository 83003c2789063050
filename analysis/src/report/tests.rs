use super::*;
use crate::characteristic::{AnalysisOptions, analyze};
use crate::eq2::Eq2Params;
use crate::synthetic::cyclic_trial_csv;
use crate::trial::read_samples;

const FLEX: Eq2Params = crate::synthetic::EXAMPLE_FLEXION;

fn ext(shift_nm: f64) -> Eq2Params {
    Eq2Params {
        m_tp_nm: FLEX.m_tp_nm - shift_nm,
        ..FLEX
    }
}

fn analysed(text: &str) -> (Samples, TrialAnalysis) {
    let s = read_samples(text.as_bytes()).unwrap();
    let a = analyze(&s, &AnalysisOptions::default());
    (s, a)
}

#[test]
fn every_branch_has_a_row_and_the_subject_its_medians() {
    let (s, a) = analysed(&cyclic_trial_csv(
        3,
        &FLEX,
        &ext(1.0),
        (-35.0, 5.0),
        200,
        0.1,
        3,
    ));
    let input = TrialInput {
        name: "t1",
        subject: "s01",
        note: "",
        samples: &s,
        analysis: &a,
    };
    let r = build(&[input], &[]);
    assert_eq!(r.trials[0].branches.len(), 6);
    assert!(
        r.trials[0]
            .branches
            .iter()
            .all(|b| b.status == BranchStatus::Accepted)
    );
    assert_eq!(r.trials[0].angle, angle_label(AngleSource::Lumbar));
    assert!(r.trials[0].torque.starts_with("M_A"));
    let s01 = &r.subjects[0];
    assert_eq!((s01.flexion_accepted, s01.extension_accepted), (3, 3));
    let mtp = s01
        .quantities
        .iter()
        .find(|q| q.quantity == "M_TP")
        .unwrap();
    let (f, e) = (mtp.flexion.unwrap(), mtp.extension.unwrap());
    assert_eq!((f.n, e.n), (3, 3));
    // Smoothing the reversal ends moves M_TP a little; the 1 N m shift between branches stays.
    assert!((f.median - e.median - 1.0).abs() < 0.3, "{f:?} {e:?}");
    assert!(mtp.paired.is_ok());
    let text = render_text(&r);
    assert!(text.contains("subject s01"), "{text}");
    assert!(text.contains("k_TP+15"));
    assert!(r.comparisons.is_empty() && r.comparison_note.is_none());
}

#[test]
fn two_subjects_are_compared_and_two_groups_by_their_medians() {
    let (s1, a1) = analysed(&cyclic_trial_csv(
        4,
        &FLEX,
        &ext(1.0),
        (-35.0, 5.0),
        150,
        0.1,
        1,
    ));
    let stiff = Eq2Params { k_tp: 0.4, ..FLEX };
    let (s2, a2) = analysed(&cyclic_trial_csv(
        4,
        &stiff,
        &stiff,
        (-35.0, 5.0),
        150,
        0.1,
        2,
    ));
    let inputs = [
        TrialInput {
            name: "a",
            subject: "s01",
            note: "",
            samples: &s1,
            analysis: &a1,
        },
        TrialInput {
            name: "b",
            subject: "s02",
            note: "",
            samples: &s2,
            analysis: &a2,
        },
    ];
    let r = build(&inputs, &[]);
    let c = &r.comparisons[0];
    assert_eq!(
        (c.a.as_str(), c.b.as_str(), c.basis),
        ("s01", "s02", "accepted branches")
    );
    let k = c
        .rows
        .iter()
        .find(|r| r.quantity == "k_lin" && r.branch == "flexion")
        .unwrap();
    let t = k.test.as_ref().unwrap();
    // Four against four, completely separated: exact two-sided p = 2 / C(8, 4).
    assert!((t.p - 2.0 / 70.0).abs() < 1e-12, "{t:?}");
    assert_eq!(t.statistic, 0.0);

    let groups = [
        Group {
            name: "f".into(),
            subjects: vec!["s01".into()],
        },
        Group {
            name: "m".into(),
            subjects: vec!["s02".into()],
        },
    ];
    let r = build(&inputs, &groups);
    let c = &r.comparisons[0];
    assert_eq!(c.basis, "per-subject medians");
    let k = c.rows.iter().find(|r| r.quantity == "k_lin").unwrap();
    assert_eq!(k.test.as_ref().unwrap().n, 2);

    let three = [
        inputs[0],
        inputs[1],
        TrialInput {
            subject: "s03",
            ..inputs[0]
        },
    ];
    assert!(
        build(&three, &[])
            .comparison_note
            .unwrap()
            .contains("3 subjects")
    );
}

#[test]
fn unusable_trials_say_why_and_the_csv_keeps_every_branch() {
    let mut text = cyclic_trial_csv(1, &FLEX, &ext(1.0), (-35.0, 5.0), 200, 0.1, 4);
    // A NaN torque in the extension branch, and a torn last line.
    let lines: Vec<&str> = text.lines().collect();
    let bad = lines[50 + 200 + 60].replacen(",extension,", ",extension,NaN,", 1);
    let bad = {
        let mut f: Vec<&str> = bad.split(',').collect();
        f.remove(4);
        f.join(",")
    };
    text = lines[..311]
        .iter()
        .copied()
        .chain(std::iter::once(bad.as_str()))
        .chain(lines[312..].iter().copied())
        .map(|l| format!("{l}\n"))
        .collect();
    text.push_str("9.99,1,extension,1.0");
    let (s, a) = analysed(&text);
    let input = TrialInput {
        name: "torn",
        subject: "s01",
        note: "",
        samples: &s,
        analysis: &a,
    };
    let r = build(&[input], &[]);
    let t = &r.trials[0];
    assert!(t.notes.iter().any(|n| n.contains("torn")), "{:?}", t.notes);
    assert!(
        t.notes.iter().any(|n| n.contains("non-finite")),
        "{:?}",
        t.notes
    );
    let e = &t.branches[1];
    assert_eq!((e.branch, e.status), ("extension", BranchStatus::Failed));
    assert!(e.reason.as_ref().unwrap().contains("missing"), "{e:?}");
    assert!(e.c.is_none());
    let csv = branches_csv(&r, &[]);
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 3, "{csv}");
    assert!(rows[0].starts_with(
        "trial,subject,sex,age_years,height_m,mass_kg,group,torque,angle,cycle,branch"
    ));
    assert!(rows[2].contains(",failed,"), "{}", rows[2]);

    // Not a cyclic trial: no branches, and a note that says so.
    let idle = format!("{}\n0.00,0,idle,0,0,-60,0,0,,armed\n", COLUMNS_LINE);
    let (s, a) = analysed(&idle);
    let r = build(
        &[TrialInput {
            name: "idle",
            subject: "s01",
            note: "",
            samples: &s,
            analysis: &a,
        }],
        &[],
    );
    assert!(r.trials[0].notes[0].contains("no flexion or extension branches"));
    assert!(render_text(&r).contains("no flexion or extension branches"));
    assert!(summary_lines(&a)[1].contains("no flexion or extension"));
}

const COLUMNS_LINE: &str =
    "t_s,cycle,phase,torque_a_nm,torque_b_nm,angle_a_deg,angle_b_deg,angle_s_deg,lumbar_deg,safety";

#[test]
fn summary_lines_for_a_ui() {
    let (_, a) = analysed(&cyclic_trial_csv(
        2,
        &FLEX,
        &ext(1.0),
        (-35.0, 5.0),
        200,
        0.1,
        5,
    ));
    let lines = summary_lines(&a);
    assert!(
        lines[0].contains("M_A") && lines[0].contains("lumbar"),
        "{lines:?}"
    );
    assert!(lines[1].contains("flexion 2/2, extension 2/2"), "{lines:?}");
    assert!(
        lines.iter().any(|l| l.starts_with("k_TP (N m/deg)")),
        "{lines:?}"
    );
}

/// A zero-torque angle outside the fitted angles is kept (table 9 reports it) but named as eq. (2)
/// extrapolated, with how far; inside them it is not remarked on.
#[test]
fn an_extrapolated_phi_m0_says_so() {
    let phi_m0 = crate::figures::zero_torque_deg(&FLEX, -35.0, 5.0).unwrap();
    let remarks = |lo_deg: f64| {
        let (s, a) = analysed(&cyclic_trial_csv(
            1,
            &FLEX,
            &FLEX,
            (lo_deg, 5.0),
            200,
            0.05,
            9,
        ));
        let input = TrialInput {
            name: "t1",
            subject: "s01",
            note: "",
            samples: &s,
            analysis: &a,
        };
        build(&[input], &[]).trials[0]
            .branches
            .iter()
            .map(|b| b.remark.clone().unwrap_or_default())
            .collect::<Vec<_>>()
    };
    assert!(!remarks(-35.0).is_empty() && !remarks(phi_m0 + 4.0).is_empty());
    for r in remarks(-35.0) {
        assert!(!r.contains("phi_M0"), "{phi_m0} inside -35 .. 5 deg: {r}");
    }
    let cut = phi_m0 + 4.0;
    for r in remarks(cut) {
        assert!(
            r.contains("phi_M0")
                && r.contains("extrapolated")
                && r.contains("below the branch's data"),
            "{phi_m0} below {cut}: {r}"
        );
    }
}
