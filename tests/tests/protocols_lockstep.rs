//! Every protocol runs to completion against the simulated plant (`tbm-sim` as its own process,
//! lock-step over `virtual:`) and leaves a valid trial folder.

use std::path::Path;

use analysis::trial::read_trial_dir;
use ipc::SafetyLevel;
use protocols::Phase;
use system_tests::{Rig, write_file};

fn check_folder(dir: &Path, protocol: &str) -> analysis::trial::Samples {
    for f in ["samples.csv", "trial.json", "events.jsonl", "bus.log"] {
        assert!(dir.join(f).is_file(), "{} lacks {f}", dir.display());
    }
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("trial.json")).unwrap()).unwrap();
    assert_eq!(meta["plant"], "simulated");
    assert_eq!(meta["protocol"], protocol);
    assert_eq!(meta["outcome"], "completed");
    assert_eq!(meta["outcome_kind"], "completed");
    assert_eq!(meta["timing"], "lock-step", "{meta}");
    assert!(
        meta["sync_pulse_wall_s"].is_number() || ["idle", "length_setup"].contains(&protocol),
        "{meta}"
    );
    let log = std::fs::read(dir.join("bus.log")).unwrap();
    let (frames, torn) = firmware_bridge::log::read_log(&log[..]).unwrap();
    assert!(torn.is_none());
    assert!(frames.len() > 100, "bus.log has {} frames", frames.len());
    let s = read_trial_dir(dir).unwrap();
    assert!(s.torn_last_line.is_none());
    assert!(s.t_s.len() > 10);
    // Torque never beyond the limit on a normal run.
    assert!(s.torque_a_nm.iter().all(|m| m.abs() <= 80.0));
    s
}

fn run(rig: &Rig, protocol_toml: &str, extra: &[&str]) -> std::path::PathBuf {
    let file = write_file(&rig.out, "protocol.toml", protocol_toml);
    let mut args = vec![file.as_str(), "--subject", "s01"];
    args.extend_from_slice(extra);
    let r = rig.run_tbm(&args).unwrap();
    assert!(r.success, "tbm run failed:\n{}", r.stderr);
    assert_eq!(r.trials.len(), 1, "{}", r.stderr);
    assert_eq!(r.trials[0].1, "completed", "{}", r.stderr);
    r.trials[0].0.clone()
}

#[test]
fn torque_ramp_completes() {
    let rig = Rig::start("ramp", &[]).unwrap();
    let dir = run(&rig, "protocol = \"torque_ramp\"\n", &[]);
    let s = check_folder(&dir, "torque_ramp");
    assert!(s.phase.contains(&Phase::Ramp));
    let peak = s.torque_a_nm.iter().cloned().fold(f64::MIN, f64::max);
    assert!(peak > 15.0, "the ramp pushed: peak gauge torque {peak}");
    // The simulated instrument's L4/5 loads are recorded in sim_ columns, filled on every row.
    let sim = sim_columns(&dir);
    let names: Vec<&str> = sim.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "sim_l45_compression_n",
            "sim_l45_shear_n",
            "sim_l45_moment_nm"
        ]
    );
    for (name, values) in &sim {
        assert_eq!(values.len(), s.t_s.len(), "{name}: a cell per row");
        assert!(
            values.iter().all(Option::is_some),
            "{name} filled: {values:?}"
        );
    }
    let max = |k: usize| sim[k].1.iter().flatten().cloned().fold(f64::MIN, f64::max);
    assert!(
        max(0) > 200.0,
        "disc compression during the ramp: {}",
        max(0)
    );
    assert!(max(2) > 10.0, "L4/5 moment during the ramp: {}", max(2));
}

/// The `sim_` columns of `samples.csv`: name and the value of each row (`None`: empty cell).
fn sim_columns(dir: &Path) -> Vec<(String, Vec<Option<f64>>)> {
    let text = std::fs::read_to_string(dir.join("samples.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    header
        .iter()
        .enumerate()
        .filter(|(_, h)| h.starts_with("sim_"))
        .map(|(k, h)| {
            let values = rows
                .iter()
                .map(|r| r.get(k).and_then(|v| v.parse().ok()))
                .collect();
            (h.to_string(), values)
        })
        .collect()
}

#[test]
fn cyclic_flexion_completes_with_labelled_branches() {
    let rig = Rig::start("cyclic", &[]).unwrap();
    let dir = run(
        &rig,
        "protocol = \"cyclic_flexion\"\nrepetitions = 2\n",
        &["--rom-flexion-deg", "-25"],
    );
    let s = check_folder(&dir, "cyclic_flexion");
    for rep in [1u32, 2] {
        for phase in [Phase::Flexion, Phase::Extension] {
            assert!(
                s.cycle
                    .iter()
                    .zip(&s.phase)
                    .any(|(c, p)| *c == rep && *p == phase),
                "no {phase:?} rows in repetition {rep}"
            );
        }
    }
    let a = analysis::characteristic::analyze(&s, &Default::default());
    assert_eq!(
        a.branches.len(),
        4,
        "two flexion and two extension branches"
    );
}

/// The length set-up moves motor B in profile position: each target goes out with a rising
/// edge of controlword bit 4 (a PP drive takes no target without one), and B reaches it.
/// Without `--length-b-deg` the set-up is refused in the operator's words (no 0 deg default).
#[test]
fn length_setup_moves_b_to_the_subjects_length() {
    let rig = Rig::start("length", &[]).unwrap();
    let toml = "protocol = \"length_setup\"\ntolerance_deg = 0.2\ntimeout_s = 20\n";
    let file = write_file(&rig.out, "length.toml", toml);
    let r = rig.run_tbm(&[&file, "--subject", "s01"]).unwrap();
    assert!(
        r.stderr.contains("--length-b-deg") && r.trials.iter().all(|t| t.1 != "completed"),
        "refused without a length: {}",
        r.stderr
    );
    let dir = run(&rig, toml, &["--length-b-deg", "109"]);
    let s = check_folder(&dir, "length_setup");
    let first = s.angle_b_deg[0];
    let last = *s.angle_b_deg.last().unwrap();
    assert!(first < 105.0, "B starts near its rest angle: {first}");
    assert!(
        (last - 109.0).abs() < 0.3,
        "B went from {first} to {last}, target 109"
    );
}

/// A protocol that asks for more than the limits allow is refused at the start, not run clamped
/// (the filter would hold a 25 deg/s cycle to the 20 deg/s limit and record another velocity
/// than the file says): the refusal names the key, the value and the limit.
#[test]
fn a_velocity_beyond_the_limits_is_refused_before_the_start() {
    let rig = Rig::start("beyond", &[]).unwrap();
    let file = write_file(
        &rig.out,
        "fast.toml",
        "protocol = \"cyclic_flexion\"\nvelocity_deg_s = 25.0\nrepetitions = 1\n",
    );
    let r = rig
        .run_tbm(&[&file, "--subject", "s01", "--rom-flexion-deg", "-25"])
        .unwrap();
    assert!(!r.success, "{}", r.stderr);
    assert!(
        r.stderr.contains(
            "`cyclic_flexion.velocity_deg_s` = 25: beyond the max velocity A of 20 deg/s"
        ),
        "{}",
        r.stderr
    );
    assert!(
        r.trials.iter().all(|t| t.1 != "completed"),
        "{:?}",
        r.trials
    );
}

#[test]
fn static_hold_completes() {
    let rig = Rig::start("hold", &[]).unwrap();
    let dir = run(
        &rig,
        "protocol = \"static_hold\"\nrepetitions = 1\nhold_s = 1.0\nrest_s = 0.5\n",
        &[],
    );
    let s = check_folder(&dir, "static_hold");
    assert!(s.phase.contains(&Phase::Hold));
}

#[test]
fn idle_completes() {
    let rig = Rig::start("idle", &[]).unwrap();
    let dir = run(&rig, "protocol = \"idle\"\nduration_s = 1.0\n", &[]);
    let s = check_folder(&dir, "idle");
    assert!(
        s.phase
            .iter()
            .all(|p| matches!(p, Phase::Idle | Phase::Stop))
    );
}

/// Faults that must not stop a run: a babbling node (50 frames per cycle at COB-ID 0x001 for
/// 1 s), a burst of well-formed unknown frames, and the simulation-only instrument's TPDO
/// missing for 5 cycles. The idle trial completes untripped; the instrument's missing cycles are
/// empty cells (lumbar and sim_), never the last value reused, and the others are filled.
#[test]
fn bus_noise_and_a_silent_instrument_do_not_stop_a_run() {
    let rig = Rig::start(
        "noise",
        &[
            "--fault",
            "babble:per_cycle=50,at=60,for=50",
            "--fault",
            "unknown:count=50,at=70",
            "--fault",
            "stale:node=instrument,at=80,for=5",
        ],
    )
    .unwrap();
    let file = write_file(
        &rig.out,
        "protocol.toml",
        "protocol = \"idle\"\nduration_s = 3.0\n",
    );
    let r = rig.run_tbm(&[file.as_str(), "--subject", "s01"]).unwrap();
    assert!(r.success, "tbm run failed:\n{}", r.stderr);
    let dir = r.trials[0].0.clone();
    let s = check_folder(&dir, "idle");
    assert!(
        s.safety.iter().all(|x| *x != SafetyLevel::Tripped),
        "{:?}",
        s.safety
    );
    // 2,500 babbled frames and 50 unknown ones: the first 10 are named in the log, the rest
    // counted once a second (a babbling node cannot flood the log or slow the loop with it).
    let named = r.stderr.matches("unknown COB-ID").count();
    assert!(named <= 10, "{named} frames named one by one");
    assert!(
        r.stderr.contains("more frames not understood"),
        "{}",
        r.stderr
    );
    let sim = sim_columns(&dir);
    assert_eq!(sim.len(), 3);
    let empty: Vec<usize> = (0..s.t_s.len())
        .filter(|&k| s.lumbar_deg[k].is_nan())
        .collect();
    assert_eq!(empty.len(), 5, "5 cycles without the instrument: {empty:?}");
    assert!(empty.windows(2).all(|w| w[1] == w[0] + 1), "{empty:?}");
    for (name, values) in &sim {
        for (k, v) in values.iter().enumerate() {
            assert_eq!(v.is_none(), empty.contains(&k), "{name} row {k}: {v:?}");
        }
    }
}

/// A slow plant right after a silent instrument (what a loaded CI machine does to the bus-noise
/// run above): the instrument misses cycle 40, then the plant answers 150 ms late for 3 cycles
/// (three times the short wait for a node that was missing). Lock-step waits for every node that
/// still answers: the run completes untripped and only the instrument's one cycle is empty.
#[test]
fn a_slow_plant_after_a_silent_instrument_is_waited_for() {
    let rig = Rig::start(
        "lag",
        &[
            "--fault",
            "stale:node=instrument,at=40,for=1",
            "--fault",
            "lag:ms=150,at=41,for=3",
        ],
    )
    .unwrap();
    let file = write_file(
        &rig.out,
        "protocol.toml",
        "protocol = \"idle\"\nduration_s = 1.5\n",
    );
    let r = rig.run_tbm(&[file.as_str(), "--subject", "s01"]).unwrap();
    assert!(r.success, "tbm run failed:\n{}", r.stderr);
    assert_eq!(r.trials[0].1, "completed", "{}", r.stderr);
    let s = check_folder(&r.trials[0].0, "idle");
    assert!(
        s.safety.iter().all(|x| *x != SafetyLevel::Tripped),
        "{:?}",
        s.safety
    );
    let empty = s.lumbar_deg.iter().filter(|v| v.is_nan()).count();
    assert_eq!(empty, 1, "one cycle without the instrument");
}

/// A cycle in which no node answers (a plant held up: here every node silent for one SYNC), then
/// a slow plant for 3 cycles: the nodes that answered before the empty cycle are still waited for
/// in full (`EMPTY_CYCLES_WAITED_IN_FULL`), so the slow answers are taken, not cut off after the
/// short wait meant for one silent node. The empty cycle trips (no field may be missing on the
/// machine); the 25 cycles recorded after the trip are complete, slow ones included.
#[test]
fn a_slow_plant_after_an_empty_cycle_is_waited_for() {
    let rig = Rig::start(
        "empty",
        &[
            "--fault",
            "silence:node=drive_a,at=40,for=1",
            "--fault",
            "silence:node=drive_b,at=40,for=1",
            "--fault",
            "silence:node=sensor,at=40,for=1",
            "--fault",
            "silence:node=instrument,at=40,for=1",
            "--fault",
            "lag:ms=150,at=41,for=3",
        ],
    )
    .unwrap();
    let file = write_file(
        &rig.out,
        "protocol.toml",
        "protocol = \"idle\"\nduration_s = 1.5\n",
    );
    let r = rig.run_tbm(&[file.as_str(), "--subject", "s01"]).unwrap();
    assert_eq!(r.trials.len(), 1, "{}", r.stderr);
    assert!(
        r.trials[0].1.starts_with("tripped") && r.trials[0].1.contains("stale"),
        "the empty cycle trips: {}",
        r.stderr
    );
    assert!(r.stderr.contains(" cycles, 1 incomplete,"), "{}", r.stderr);
    let s = read_trial_dir(&r.trials[0].0).unwrap();
    let empty: Vec<usize> = (0..s.t_s.len())
        .filter(|&k| s.lumbar_deg[k].is_nan())
        .collect();
    assert_eq!(
        empty.len(),
        1,
        "one cycle without any answer: rows {empty:?}"
    );
    assert!(
        s.t_s.len() > empty[0] + 20,
        "recorded on after the trip: {} rows",
        s.t_s.len()
    );
}

/// `--paced` (how `tbm` in a terminal runs the simulated plant) is the lock-step run at the
/// operator's pace: the same trial, row for row, and no faster than one SYNC period of wall time
/// per cycle (a lower bound, which a busy machine cannot break).
#[test]
fn a_paced_run_is_the_lockstep_run_at_50_cycles_per_second() {
    let hold = "protocol = \"static_hold\"\nrepetitions = 1\nhold_s = 1.0\nrest_s = 0.5\n";
    let samples = |paced: bool| {
        let rig = Rig::start(if paced { "paced" } else { "unpaced" }, &[]).unwrap();
        let file = write_file(&rig.out, "protocol.toml", hold);
        let mut args = vec![file.as_str(), "--subject", "s01"];
        if paced {
            args.push("--paced");
        }
        let started = std::time::Instant::now();
        let r = rig.run_tbm(&args).unwrap();
        let wall = started.elapsed();
        assert!(r.success, "{}", r.stderr);
        assert_eq!(r.trials.len(), 1, "{}", r.stderr);
        assert_eq!(r.trials[0].1, "completed", "{}", r.stderr);
        let cycles: u64 = r
            .stderr
            .lines()
            .find_map(|l| l.strip_prefix("tbm: ")?.split_once(" cycles, "))
            .and_then(|(n, _)| n.parse().ok())
            .unwrap_or_else(|| panic!("no cycle count in:\n{}", r.stderr));
        let meta = std::fs::read_to_string(r.trials[0].0.join("trial.json")).unwrap();
        let timing = if paced {
            "paced lock-step"
        } else {
            "lock-step"
        };
        assert!(
            meta.contains(&format!("\"timing\": \"{timing}\"")),
            "{meta}"
        );
        let text = std::fs::read_to_string(r.trials[0].0.join("samples.csv")).unwrap();
        (text, cycles, wall, r.stderr)
    };
    let (unpaced, unpaced_cycles, _, _) = samples(false);
    let (paced, cycles, wall, stderr) = samples(true);
    assert!(stderr.contains("paced lock-step"), "{stderr}");
    assert_eq!(cycles, unpaced_cycles, "the same number of cycles");
    assert_eq!(
        paced.lines().count(),
        unpaced.lines().count(),
        "the same rows"
    );
    for (k, (p, u)) in paced.lines().zip(unpaced.lines()).enumerate() {
        assert_eq!(p, u, "row {k} differs");
    }
    let period = std::time::Duration::from_millis(20);
    assert!(
        wall >= period * (cycles as u32 - 1),
        "{cycles} paced cycles took only {wall:?}"
    );
}

/// The simulation-only instrument reboots mid-run (boot-up, pre-operational, its 0x1017 lost):
/// the controller configures and starts that node alone again and the run goes on untripped.
/// Its values are missing only while it was down (empty cells), never for the rest of the trial.
#[test]
fn a_rebooted_instrument_is_started_again_and_the_run_goes_on() {
    let rig = Rig::start("reboot", &["--fault", "reboot:node=instrument,at=80"]).unwrap();
    let dir = run(&rig, "protocol = \"idle\"\nduration_s = 3.0\n", &[]);
    let s = check_folder(&dir, "idle");
    assert!(
        s.safety.iter().all(|x| *x != SafetyLevel::Tripped),
        "{:?}",
        s.safety
    );
    let empty: Vec<usize> = (0..s.t_s.len())
        .filter(|&k| s.lumbar_deg[k].is_nan())
        .collect();
    assert!(!empty.is_empty(), "the reboot is seen as missing values");
    assert!(
        empty.windows(2).all(|w| w[1] == w[0] + 1),
        "one gap: {empty:?}"
    );
    assert!(
        empty.len() <= 5,
        "started again within 5 cycles: {} empty rows",
        empty.len()
    );
    let last = *empty.last().unwrap();
    assert!(
        last + 1 < s.t_s.len() && (last + 1..s.t_s.len()).all(|k| !s.lumbar_deg[k].is_nan()),
        "the instrument's values come back for good after row {last}"
    );
    let events = std::fs::read_to_string(dir.join("events.jsonl")).unwrap();
    assert!(!events.contains("\"event\":\"trip\""), "{events}");
}
