//! The simulated subject is passive and shows the paper's hysteresis direction, measured as the
//! controller records it: `tbm` against `tbm-sim` as separate processes, lock-step over the bus
//! (issue 16, points 1 and 2). The validation table (`tbm-sim validate`, rows 7-8) holds the
//! same figures from the physics alone; these tests see them through the sensor node, the PDOs
//! and the recorder.

use analysis::trial::{Samples, read_trial_dir};
use protocols::Phase;
use system_tests::{Rig, write_file};

/// Cycles of each trial; the first, from rest, is not judged.
const REPETITIONS: u32 = 3;

/// A cyclic flexion of [`REPETITIONS`] at `velocity_deg_s`, recorded and read back.
fn cyclic_trial(rig: &Rig, velocity_deg_s: f64) -> Samples {
    let toml = format!(
        "protocol = \"cyclic_flexion\"\nvelocity_deg_s = {velocity_deg_s}\nrepetitions = {REPETITIONS}\n"
    );
    let file = write_file(&rig.out, &format!("cyclic-{velocity_deg_s}.toml"), &toml);
    let r = rig
        .run_tbm(&[
            file.as_str(),
            "--subject",
            "s01",
            "--rom-flexion-deg",
            "-25",
        ])
        .unwrap();
    assert!(r.success, "tbm run failed:\n{}", r.stderr);
    let (dir, outcome) = r.trials.last().expect("a trial").clone();
    assert_eq!(outcome, "completed", "{}", r.stderr);
    read_trial_dir(&dir).unwrap()
}

/// ∮ M_A dφ_A over the rows of repetition `cycle` (its flexion and extension, in time order),
/// J: trapezoidal on the recorded gauge torque and angle of A.
fn loop_work_j(s: &Samples, cycle: u32) -> f64 {
    let rows: Vec<usize> = (0..s.len())
        .filter(|&i| s.cycle[i] == cycle && matches!(s.phase[i], Phase::Flexion | Phase::Extension))
        .collect();
    assert!(
        rows.len() > 50,
        "repetition {cycle} has {} rows",
        rows.len()
    );
    rows.windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            0.5 * (s.torque_a_nm[a] + s.torque_a_nm[b])
                * (s.angle_a_deg[b] - s.angle_a_deg[a]).to_radians()
        })
        .sum()
}

/// Every judged cycle at 5, 10 and 20 deg/s, damping and friction on, takes work from the
/// machine: a passive subject never gives work back over a closed loop. Before the sensor node
/// integrated over its period, its instantaneous samples caught the position loop's ripple at
/// one phase and the loops came out at -0.12, -0.38 and -0.76 J.
#[test]
fn the_subject_takes_work_in_every_cycle() {
    let rig = Rig::start("passive", &[]).unwrap();
    for velocity in [5.0, 10.0, 20.0] {
        let s = cyclic_trial(&rig, velocity);
        for cycle in 2..=REPETITIONS {
            let w = loop_work_j(&s, cycle);
            assert!(
                w > 0.0,
                "{velocity} deg/s, cycle {cycle}: loop work {w:.3} J on the recorded gauge"
            );
        }
    }
}

/// The recorded M_A of one branch of repetition `cycle` at `lumbar_deg`, linear between the
/// two samples that bracket it in the branch's own order of lumbar angle (`None`: outside).
fn torque_at(s: &Samples, cycle: u32, phase: Phase, lumbar_deg: f64) -> Option<f64> {
    let mut pts: Vec<(f64, f64)> = (0..s.len())
        .filter(|&i| s.cycle[i] == cycle && s.phase[i] == phase)
        .map(|i| (s.lumbar_deg[i], s.torque_a_nm[i]))
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    pts.windows(2).find_map(|w| {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        (x0 <= lumbar_deg && lumbar_deg <= x1 && x1 > x0)
            .then(|| y0 + (y1 - y0) * (lumbar_deg - x0) / (x1 - x0))
    })
}

/// After flexion the extension branch lies below the flexion branch (sect. 3.1.3, table 9: it is
/// shifted toward flexion, to reduced lordosis): at every lumbar angle of the inner 80 % of the
/// range both branches cover, in every judged cycle, the recorded M_A of the extension is the
/// smaller. The size of the shift (phi_M0, table 9) is validation row 8's.
#[test]
fn the_extension_branch_lies_below_the_flexion_branch() {
    let rig = Rig::start("hysteresis", &[]).unwrap();
    let s = cyclic_trial(&rig, 10.0);
    assert!(
        s.has_lumbar(),
        "the simulated instrument records the lumbar angle"
    );
    for cycle in 2..=REPETITIONS {
        let range = |phase| {
            (0..s.len())
                .filter(|&i| s.cycle[i] == cycle && s.phase[i] == phase)
                .map(|i| s.lumbar_deg[i])
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                    (lo.min(x), hi.max(x))
                })
        };
        let (f_lo, f_hi) = range(Phase::Flexion);
        let (e_lo, e_hi) = range(Phase::Extension);
        let (lo, hi) = (f_lo.max(e_lo), f_hi.min(e_hi));
        assert!(
            hi - lo > 5.0,
            "cycle {cycle}: common lumbar range {lo:.1}..{hi:.1} deg"
        );
        let mut gaps = Vec::new();
        for k in 0..=20 {
            let phi = lo + (hi - lo) * (0.1 + 0.8 * f64::from(k) / 20.0);
            let flexion = torque_at(&s, cycle, Phase::Flexion, phi).unwrap();
            let extension = torque_at(&s, cycle, Phase::Extension, phi).unwrap();
            assert!(
                extension < flexion,
                "cycle {cycle}, lumbar {phi:.2} deg: M_A extension {extension:.2} N m, flexion {flexion:.2} N m"
            );
            gaps.push(flexion - extension);
        }
        eprintln!("cycle {cycle}: M_A flexion - extension {gaps:.2?} N m");
    }
}
