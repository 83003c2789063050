//! "Nothing lost": `tbm` killed with SIGKILL mid-trial loses nothing it had recorded. A second
//! client on the bus counts the controller's SYNCs and kills it mid-flexion; afterwards every
//! cycle whose SYNC is in the trial's `bus.log` has its row in `samples.csv` (the last at most
//! excepted: it was being decided), with no row missing in between; `events.jsonl` holds every
//! event of the same trial run to its end on a fresh plant (lock-step is deterministic) up to the
//! last recorded cycle; `trial.json` still says `running`, and `tbm analyze` and `tbm status`
//! report the trial as ended without an outcome.

use std::time::{Duration, Instant};

use firmware_bridge::bus::{self, AttachOptions, BusEvent};
use system_tests::{KillOnDrop, Rig, patience, write_file};

const SYNC: u16 = 0x080;
/// SYNCs before the kill (the protocol starts within a few dozen).
const KILL_AFTER_SYNCS: u64 = 300;

#[test]
fn a_sigkill_loses_no_recorded_row_or_event() {
    let rig = Rig::start("crashsafe", &[]).unwrap();
    let file = write_file(
        &rig.out,
        "cyclic.toml",
        "protocol = \"cyclic_flexion\"\nrepetitions = 20\n",
    );
    let mut listener = bus::open(
        &rig.bus,
        &AttachOptions {
            node_name: "listener".into(),
            queue_len: 1 << 16,
            ipc_root: Some(rig.root.path().to_path_buf()),
            ..Default::default()
        },
    )
    .unwrap();
    let trials = rig.out.join("trials");
    let tbm = rig
        .root
        .command("tbm")
        .unwrap()
        .args(["run", "--bus", &rig.bus, "--lockstep", "--out"])
        .arg(&trials)
        .args([file.as_str(), "--subject", "crash", "--rom-flexion-deg=-25"])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut tbm = KillOnDrop(tbm);
    let deadline = Instant::now() + patience(Duration::from_secs(60));
    let mut syncs = 0u64;
    while syncs < KILL_AFTER_SYNCS {
        assert!(Instant::now() < deadline, "only {syncs} SYNCs seen");
        if let Ok(Some(BusEvent::Frame(f))) = listener.recv(Duration::from_millis(100))
            && f.std_id() == Some(SYNC)
        {
            syncs += 1;
        }
    }
    tbm.0.kill().unwrap();
    tbm.0.wait().unwrap();
    // What was still on its way when the process died.
    while let Ok(Some(e)) = listener.recv(Duration::from_millis(200)) {
        if let BusEvent::Frame(f) = e
            && f.std_id() == Some(SYNC)
        {
            syncs += 1;
        }
    }
    let dir = std::fs::read_dir(&trials)
        .unwrap()
        .filter_map(|e| e.ok())
        .find(|e| e.path().is_dir())
        .expect("a trial folder")
        .path();
    let samples = std::fs::read_to_string(dir.join("samples.csv")).unwrap();
    // The loop's cycle is column 11 (after the paper's ten).
    let cycles: Vec<u64> = samples
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(10)?.parse().ok())
        .collect();
    let (first, last) = (cycles[0], *cycles.last().expect("rows were recorded"));
    // The trial's bus.log begins after the SYNC of its first cycle: its n-th SYNC began cycle
    // first + n. The writer hands each batch to the kernel in order (rows before frames), so
    // every cycle whose SYNC reached bus.log has its row, but the one being decided at the kill.
    let log_syncs = std::fs::read_to_string(dir.join("bus.log"))
        .unwrap()
        .lines()
        .filter(|l| {
            l.split_whitespace()
                .nth(2)
                .is_some_and(|f| f.starts_with("080#"))
        })
        .count() as u64;
    eprintln!(
        "{syncs} SYNCs on the bus, {log_syncs} in bus.log, {} rows (cycles {first}..={last})",
        cycles.len()
    );
    assert!(
        last + 1 >= first + log_syncs,
        "bus.log has the SYNC of cycle {} but the last row is cycle {last}",
        first + log_syncs
    );
    // Against the bus itself the cycles in flight at the kill are missing: how many depends on
    // how far the writer thread was behind (a few on a quiet machine, more on a loaded one),
    // so it is printed, not asserted.
    eprintln!(
        "cycles the controller began but had not handed to the kernel: {}",
        syncs.saturating_sub(last + 1)
    );
    let gaps: Vec<&[u64]> = cycles.windows(2).filter(|w| w[1] != w[0] + 1).collect();
    assert!(gaps.is_empty(), "rows missing in between: {gaps:?}");
    let events = std::fs::read_to_string(dir.join("events.jsonl")).unwrap();
    let killed = events_by_cycle(&events);
    // The reference: the same trial (fewer repetitions: the kill comes in the second) run to its
    // end on a fresh plant.
    let reference_rig = Rig::start("crashref", &[]).unwrap();
    let reference_file = write_file(
        &reference_rig.out,
        "cyclic.toml",
        "protocol = \"cyclic_flexion\"\nrepetitions = 3\n",
    );
    let done = reference_rig
        .run_tbm(&[
            reference_file.as_str(),
            "--subject",
            "crash",
            "--rom-flexion-deg=-25",
        ])
        .unwrap();
    assert!(done.success, "{}", done.stderr);
    let (reference_dir, _) = &done.trials[0];
    let reference =
        events_by_cycle(&std::fs::read_to_string(reference_dir.join("events.jsonl")).unwrap());
    let before_kill: Vec<_> = reference
        .into_iter()
        .filter(|(c, _)| *c <= last - first)
        .collect();
    eprintln!(
        "events up to the last recorded cycle: {} in the reference, {} in the killed trial's events.jsonl ({} in all)",
        before_kill.len(),
        killed.iter().filter(|(c, _)| *c <= last - first).count(),
        killed.len()
    );
    assert!(
        before_kill.len() >= 5,
        "the kill comes after the second flexion began: {before_kill:?}"
    );
    for e in &before_kill {
        assert!(
            killed.contains(e),
            "event {e:?} is missing from the killed trial's events.jsonl:\n{events}"
        );
    }
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("trial.json")).unwrap()).unwrap();
    assert_eq!(meta["outcome"], "running");
    let analyzed = rig
        .root
        .command("tbm")
        .unwrap()
        .arg("analyze")
        .arg(&dir)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&analyzed.stdout);
    assert!(
        text.contains("ended without an outcome (the controller died)"),
        "{text}\n{}",
        String::from_utf8_lossy(&analyzed.stderr)
    );
    // `tbm status` names it too (no controller runs on this instance).
    let status = rig
        .root
        .command("tbm")
        .unwrap()
        .args(["status", "--instance", "crashcheck", "--trials"])
        .arg(&trials)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&status.stdout);
    assert!(
        said.contains(&format!("trial {}", dir.display()))
            && said.contains("ended without an outcome: its controller died"),
        "{said}\n{}",
        String::from_utf8_lossy(&status.stderr)
    );
}

/// The events of an `events.jsonl`, each as (cycle counted from the trial's first, the event
/// without its times): what two runs of one lock-step trial share.
fn events_by_cycle(text: &str) -> Vec<(u64, serde_json::Value)> {
    let mut events: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    let start = events
        .iter()
        .filter_map(|e| e["cycle"].as_u64())
        .min()
        .unwrap_or(0);
    events
        .iter_mut()
        .map(|e| {
            let cycle = e["cycle"].as_u64().unwrap_or(0) - start;
            if let Some(o) = e.as_object_mut() {
                for key in ["cycle", "t_s", "wall_s"] {
                    o.remove(key);
                }
            }
            (cycle, e.take())
        })
        .collect()
}
