//! Safety-limit tests against the simulated plant: faults injected in `tbm-sim` make `tbm` trip,
//! on the right sample, with torque removed. Lock-step: counts are cycles, never wall time.

use std::path::Path;

use system_tests::{Rig, write_file};

/// The rows of `samples.csv` as (torque_a, safety, loop_cycle), torque `None` when stale.
fn rows(dir: &Path) -> Vec<(Option<f64>, String, u64)> {
    let text = std::fs::read_to_string(dir.join("samples.csv")).unwrap();
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Some((
                f.get(3)?.parse().ok(),
                f.get(9)?.to_string(),
                f.get(10)?.parse().ok()?,
            ))
        })
        .collect()
}

fn trip_causes(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("events.jsonl"))
        .unwrap()
        .lines()
        .filter(|l| l.contains("\"event\":\"trip\""))
        .map(String::from)
        .collect()
}

/// Run `protocol` with a fault in the plant; returns the trial folder (its outcome: tripped).
fn tripped_run(test: &str, fault: &str, protocol: &str, extra: &[&str]) -> std::path::PathBuf {
    tripped_run_with(test, &["--fault", fault], protocol, extra)
}

/// [`tripped_run`] with any `tbm-sim run` arguments.
fn tripped_run_with(
    test: &str,
    sim_args: &[&str],
    protocol: &str,
    extra: &[&str],
) -> std::path::PathBuf {
    let rig = Rig::start(test, sim_args).unwrap();
    let file = write_file(&rig.out, "p.toml", protocol);
    let mut args = vec![file.as_str(), "--subject", "safety"];
    args.extend_from_slice(extra);
    let r = rig.run_tbm(&args).unwrap();
    assert!(
        !r.success,
        "a tripped run must not report success:\n{}",
        r.stderr
    );
    assert_eq!(r.trials.len(), 1, "{}", r.stderr);
    assert!(
        r.trials[0].1.starts_with("tripped"),
        "{:?}\n{}",
        r.trials,
        r.stderr
    );
    let dir = r.trials[0].0.clone();
    // Keep the folder beyond the rig's life for the assertions.
    let keep = std::env::temp_dir().join(format!("tbm-sys-keep-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&keep);
    copy_dir(&dir, &keep);
    keep
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

const IDLE: &str = "protocol = \"idle\"\nduration_s = 6.0\n";

/// A power-stage glitch of 95 N m for 2 cycles (the drive's own limit bypassed): the supervisor
/// trips no later than the first sample over 80 N m (here the drive's velocity bound trips in
/// the same cycle the glitch starts), and torque is removed. The glitch throws the table to
/// ~50 deg/s, which the drive's quick stop brakes on its 200 deg/s^2 ramp (0x6085) for 0.25 s,
/// the gauge showing the braking torque meanwhile: it falls under 5 N m 9 cycles after the
/// first sample over the limit, and the ramp's 12.5 cycles plus the cycle of bus latency bound
/// it by 15 (sim-plant/MODEL.md). The issue's 5-cycle figure is for a subject pushing past the
/// limit at standstill: the spastic test below.
#[test]
fn torque_over_the_limit_trips_at_the_latest_on_the_first_sample_over_it() {
    let dir = tripped_run(
        "spike",
        "torque-spike:axis=a,nm=95,at=150,cycles=2",
        IDLE,
        &[],
    );
    let r = rows(&dir);
    let first_over = r
        .iter()
        .position(|(m, _, _)| m.is_some_and(|m| m.abs() > 80.0))
        .expect("the spike shows on the gauge");
    let trip = r.iter().position(|x| x.1 == "tripped").expect("a trip");
    assert!(
        trip <= first_over,
        "trip at row {trip}, first sample over 80 N m at row {first_over}"
    );
    let after: Vec<f64> = r[first_over..(first_over + 16).min(r.len())]
        .iter()
        .filter_map(|x| x.0)
        .collect();
    assert!(
        after.iter().any(|m| m.abs() < 5.0),
        "gauge torque under 5 N m within 15 cycles of the limit: {after:?}"
    );
}

/// The issue's scenario: a stiff virtual subject turns spastic (its extensors' stimulation
/// rising at 0.1/s) while the machine holds it 30 deg into flexion. Its torque climbs through
/// the warning band (the hold keeps holding) and past 80 N m, where drive A's own limit (0x6072)
/// gives way: the trip is on the first sample whose |M_A| is over the limit, caused by the
/// torque, and the gauge torque is under 5 N m within 5 cycles of it. Timeline: the quick stop
/// sent in the tripping cycle k is applied at SYNC k+1 (row k+1 still shows the old command);
/// the drive finds the axis at standstill and switches its power stage off within its 1 ms
/// cycle, so row k+2 is the first without motor torque; the gauge then reads only the drive's
/// inertia being accelerated by the released subject (MODEL.md). Joint B, which carries part of
/// the subject's push, gets its hard maximum of 80 N m so that axis A's limit is what trips.
#[test]
fn a_spastic_stiff_subject_over_the_limit_trips_on_that_sample_and_torque_falls() {
    let limits = std::env::temp_dir().join(format!("tbm-sys-limits-{}.toml", std::process::id()));
    std::fs::write(&limits, "[axis_b]\ntorque_limit_nm = 80.0\n").unwrap();
    let limits_arg = format!("--limits={}", limits.display());
    let dir = tripped_run_with(
        "spasticlimit",
        &[
            "--subject",
            "stiff",
            "--fault",
            "spastic:per_s=0.1,max=0.8,at=300",
        ],
        "protocol = \"static_hold\"\nangle_a_deg = -20.0\nrepetitions = 1\nhold_s = 60.0\n\
         approach_velocity_deg_s = 10.0\n",
        &[
            "--rom-extension-deg=-60",
            "--rom-flexion-deg=-10",
            limits_arg.as_str(),
        ],
    );
    let _ = std::fs::remove_file(&limits);
    let r = rows(&dir);
    let first_over = r
        .iter()
        .position(|(m, _, _)| m.is_some_and(|m| m.abs() > 80.0))
        .expect("the subject's torque reaches the gauge over 80 N m");
    let trip = r.iter().position(|x| x.1 == "tripped").expect("a trip");
    let window: Vec<Option<f64>> = r[first_over.saturating_sub(3)..(first_over + 8).min(r.len())]
        .iter()
        .map(|x| x.0)
        .collect();
    assert_eq!(
        trip, first_over,
        "trip on the first sample over 80 N m; M_A around it: {window:?}"
    );
    let causes = trip_causes(&dir);
    assert!(
        causes[0].contains("torque_over_limit") && causes[0].contains(r#""axis":"a""#),
        "{causes:?}"
    );
    // Row k+2 is the first the quick stop can act on (RPDO applied at SYNC k+1): the motor
    // torque is gone in it, what is left is inertia (a fifth of the limit at most).
    let k2 = r.get(first_over + 2).and_then(|x| x.0);
    assert!(
        k2.is_some_and(|m| m.abs() < 16.0),
        "torque removed in the first cycle the drive can act on: {window:?}"
    );
    let under = r[first_over + 1..=(first_over + 5).min(r.len() - 1)]
        .iter()
        .position(|x| x.0.is_some_and(|m| m.abs() < 5.0));
    assert!(
        under.is_some(),
        "gauge torque under 5 N m within 5 cycles of the trip; M_A from 3 rows before: {window:?}"
    );
}

#[test]
fn a_silent_sensor_node_trips_within_2_cycles() {
    let dir = tripped_run("silence", "silence:node=sensor,at=150", IDLE, &[]);
    let r = rows(&dir);
    let first_stale = r
        .iter()
        .position(|x| x.0.is_none())
        .expect("torque goes stale");
    let trip = r.iter().position(|x| x.1 == "tripped").expect("a trip");
    assert!(
        trip <= first_stale + 1,
        "trip at row {trip}, first stale row {first_stale}"
    );
    // The trip records its first cause: the stale PDO, cycles before the sensor's heartbeat
    // loss (300 ms consumer time), a cause of its own (controller/src/safety tests).
    let causes = trip_causes(&dir);
    assert!(causes[0].contains("stale"), "{causes:?}");
}

/// Every node produces a heartbeat (0x1017 written at start-up): in the trial's bus log of a
/// normal lock-step run each of drive A, drive B, the sensor and the instrument is heard every
/// 5 SYNCs (100 ms at 20 ms), well within the master's 300 ms consumer time, and the run
/// completes without a heartbeat loss.
#[test]
fn every_node_heartbeat_is_fresh_during_a_run() {
    let rig = Rig::start("hbfresh", &[]).unwrap();
    let file = write_file(
        &rig.out,
        "p.toml",
        "protocol = \"idle\"\nduration_s = 2.0\n",
    );
    let r = rig.run_tbm(&[file.as_str(), "--subject", "hb"]).unwrap();
    assert!(r.success, "{}", r.stderr);
    assert_eq!(r.trials.len(), 1, "{}", r.stderr);
    assert_eq!(r.trials[0].1, "completed", "{}", r.stderr);
    assert!(!r.stderr.contains("HeartbeatLost"), "{}", r.stderr);
    let log = std::fs::read(r.trials[0].0.join("bus.log")).unwrap();
    let (frames, _) = firmware_bridge::log::read_log(&log[..]).unwrap();
    let ids: Vec<u16> = frames.iter().filter_map(|f| f.frame.std_id()).collect();
    let syncs = ids.iter().filter(|&&id| id == 0x080).count();
    assert!(syncs > 50, "{syncs} SYNCs");
    for node in [0x701u16, 0x702, 0x703, 0x70A] {
        // SYNCs between consecutive heartbeats of the node (and before its first).
        let mut gaps = vec![];
        let mut since = 0usize;
        for &id in &ids {
            if id == 0x080 {
                since += 1;
            } else if id == node {
                gaps.push(since);
                since = 0;
            }
        }
        gaps.push(since);
        assert!(
            gaps.len() > syncs / 6,
            "{node:#x}: {} heartbeats",
            gaps.len()
        );
        assert!(gaps.iter().all(|&g| g <= 6), "{node:#x}: gaps {gaps:?}");
    }
}

/// The sensor node's TPDO1 (both gauges, angles A and B) not sent, or delayed by 3 cycles: the
/// fields go stale and the supervisor trips within 2 cycles of the first stale row.
#[test]
fn a_stale_or_delayed_sensor_tpdo_trips_within_2_cycles() {
    for (test, fault) in [
        ("stale", "stale:node=sensor,tpdo=1,at=150"),
        ("delayed", "delay-pdo:node=sensor,delay=3,at=150"),
    ] {
        let dir = tripped_run(test, fault, IDLE, &[]);
        let r = rows(&dir);
        let first_stale = r
            .iter()
            .position(|x| x.0.is_none())
            .unwrap_or_else(|| panic!("{fault}: torque goes stale"));
        let trip = r.iter().position(|x| x.1 == "tripped").expect("a trip");
        assert!(
            trip <= first_stale + 1,
            "{fault}: trip at row {trip}, first stale row {first_stale}"
        );
        let causes = trip_causes(&dir);
        assert!(causes[0].contains("stale"), "{fault}: {causes:?}");
    }
}

#[test]
fn a_lost_drive_trips() {
    let dir = tripped_run("drivehb", "silence:node=drive_a,at=150", IDLE, &[]);
    let causes = trip_causes(&dir);
    assert!(
        causes[0].contains("heartbeat") || causes[0].contains("drive_a_status"),
        "{causes:?}"
    );
}

/// A drive or the sensor that reboots mid-run lost its settings and its PDOs stop: the run
/// trips on the first cycle without them (a drive's boot-up names it: not operational).
#[test]
fn a_rebooted_drive_or_sensor_trips_on_its_first_missing_cycle() {
    for node in ["drive_a", "sensor"] {
        let fault = format!("reboot:node={node},at=150");
        let dir = tripped_run(&format!("reboot{node}"), &fault, IDLE, &[]);
        let causes = trip_causes(&dir);
        // A drive's boot-up says it left NMT Operational, named before its missing PDOs.
        let expected = if node == "drive_a" {
            "drive_not_operational"
        } else {
            "stale"
        };
        assert!(causes[0].contains(expected), "{node}: {causes:?}");
        // The plant's SYNC 150 is the loop's cycle 149: its PDOs are the first missing.
        assert_eq!(trip_cycle(&dir), 149, "{node}: {causes:?}");
    }
}

#[test]
fn an_emcy_trips() {
    let dir = tripped_run("emcy", "drive-fault:node=drive_a,at=150", IDLE, &[]);
    let causes = trip_causes(&dir);
    assert!(
        causes[0].contains("emcy") || causes[0].contains("fault"),
        "{causes:?}"
    );
}

#[test]
fn the_estop_input_trips() {
    let dir = tripped_run("estop", "estop:at=150", IDLE, &[]);
    assert!(
        trip_causes(&dir)[0].contains("estop"),
        "{:?}",
        trip_causes(&dir)
    );
}

#[test]
fn gauge_and_drive_disagreement_trips() {
    let dir = tripped_run("disagree", "gauge-offset:axis=a,nm=15,at=150", IDLE, &[]);
    assert!(
        trip_causes(&dir)[0].contains("disagreement"),
        "{:?}",
        trip_causes(&dir)
    );
}

const RAMP: &str = "protocol = \"torque_ramp\"\n";

/// The cycle of the first trip in events.jsonl.
fn trip_cycle(dir: &Path) -> u64 {
    let line = trip_causes(dir).into_iter().next().expect("a trip");
    let v: serde_json::Value = serde_json::from_str(&line).unwrap();
    v["cycle"].as_u64().unwrap()
}

/// A strain gauge stuck at its last value while the torque ramp changes the drive's torque:
/// the gauge/drive disagreement trips (once they differ by 10 N m for 5 cycles).
#[test]
fn a_frozen_gauge_trips_on_disagreement() {
    let dir = tripped_run("freeze", "freeze:channel=torque_a,at=250", RAMP, &[]);
    let causes = trip_causes(&dir);
    assert!(causes[0].contains("torque_disagreement"), "{causes:?}");
    assert!(trip_cycle(&dir) > 250);
}

/// A gauge drifting at 4 N m/s during the ramp: the disagreement with the drive's torque
/// reaches 10 N m after 2.5 s (125 cycles), plus the 5 cycles it must last.
#[test]
fn a_drifting_gauge_trips_on_disagreement() {
    let dir = tripped_run("drift", "gauge-drift:axis=a,nm_per_s=4,at=150", RAMP, &[]);
    let causes = trip_causes(&dir);
    assert!(causes[0].contains("torque_disagreement"), "{causes:?}");
    let after = trip_cycle(&dir).saturating_sub(150);
    assert!(
        (110..=150).contains(&after),
        "trip {after} cycles after the drift began"
    );
}

/// The controller killed with SIGKILL mid-flexion: both drives notice the master's heartbeat is
/// gone and perform their 0x6007 reaction (EMCY 0x8130 then quick stop), with no controller.
#[test]
fn killed_controller_makes_the_drives_quick_stop() {
    let mut rig = Rig::start("sigkill", &["--idle-ms", "200"]).unwrap();
    let file = write_file(
        &rig.out,
        "p.toml",
        "protocol = \"cyclic_flexion\"\nrepetitions = 20\n",
    );
    let trials = rig.out.join("trials");
    let tbm = rig
        .root
        .command("tbm")
        .unwrap()
        .args(["run", "--bus", &rig.bus, "--lockstep", "--out"])
        .arg(&trials)
        .args([file.as_str(), "--subject", "kill", "--rom-flexion-deg=-25"])
        // The bring-up may take longer than the default 10 s under emulation (the VM suite).
        .arg(format!(
            "--start-timeout-s={}",
            system_tests::patience(std::time::Duration::from_secs(10)).as_secs_f64()
        ))
        .stderr(std::fs::File::create(rig.out.join("tbm.stderr")).unwrap())
        .spawn()
        .unwrap();
    let mut tbm = system_tests::KillOnDrop(tbm);
    // Wait (bounded) until the flexion is under way: rows labelled flexion in samples.csv.
    let mut flexing = false;
    for _ in 0..400 * system_tests::slowdown() {
        std::thread::sleep(std::time::Duration::from_millis(25));
        if let Ok(Some(status)) = tbm.0.try_wait() {
            let stderr = std::fs::read_to_string(rig.out.join("tbm.stderr")).unwrap_or_default();
            panic!("tbm ended before the flexion ({status}):\n{stderr}");
        }
        let Some(dir) = std::fs::read_dir(&trials)
            .ok()
            .and_then(|mut d| d.next())
            .and_then(|e| e.ok())
        else {
            continue;
        };
        if std::fs::read_to_string(dir.path().join("samples.csv"))
            .is_ok_and(|t| t.contains(",flexion,"))
        {
            flexing = true;
            break;
        }
    }
    assert!(flexing, "the flexion never started");
    // Watch the bus from here (the plant's own log is buffered in a process we kill later).
    let mut watch = firmware_bridge::bus::open(
        &rig.bus,
        &firmware_bridge::bus::AttachOptions {
            ipc_root: Some(rig.root.path().to_path_buf()),
            ..Default::default()
        },
    )
    .unwrap();
    tbm.0.kill().unwrap(); // SIGKILL
    tbm.0.wait().unwrap();
    // Plant time runs on the wall clock 200 ms after the last SYNC; the consumer time is 300 ms.
    let mut emcy_8130 = [false; 2];
    let end = std::time::Instant::now() + system_tests::patience(std::time::Duration::from_secs(5));
    while std::time::Instant::now() < end && !(emcy_8130[0] && emcy_8130[1]) {
        use firmware_bridge::bus::BusEvent;
        if let Ok(Some(BusEvent::Frame(f))) = watch.recv(std::time::Duration::from_millis(100)) {
            for (i, id) in [0x81u16, 0x82].iter().enumerate() {
                if f.std_id() == Some(*id) && f.payload().starts_with(&[0x30, 0x81]) {
                    emcy_8130[i] = true;
                }
            }
        }
    }
    let _ = rig.stop_plant();
    assert_eq!(
        emcy_8130,
        [true, true],
        "EMCY 0x8130 (master heartbeat lost) from drive A and B"
    );
}

/// The subject's ROM given on the command line is a safety bound: a torque ramp that bends the
/// table past the flexion extreme plus its margin trips on the first sample beyond it.
#[test]
fn an_angle_past_the_subjects_rom_trips_on_the_first_sample_beyond_it() {
    const RAMP: &str = "protocol = \"torque_ramp\"\n";
    // The default subject under the paper's 30 N m ramp flexes phi_A from about -52 to -13 deg.
    let dir = tripped_run_with("rom", &[], RAMP, &["--rom-flexion-deg=-30"]);
    let causes = trip_causes(&dir);
    assert!(causes[0].contains("rom_exceeded"), "{causes:?}");
    let text = std::fs::read_to_string(dir.join("samples.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (angle, safety) = (col("angle_a_deg"), col("safety"));
    let rows: Vec<(f64, String)> = lines
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Some((f.get(angle)?.parse().ok()?, f.get(safety)?.to_string()))
        })
        .collect();
    // Flexion is increasing phi_A here; the bound is -30 deg plus the 3 deg margin.
    let bound_deg = -30.0 + 3.0;
    let first_beyond = rows
        .iter()
        .position(|(a, _)| *a > bound_deg)
        .expect("the ramp never passed the ROM");
    assert_eq!(rows[first_beyond].1, "tripped", "{:?}", &rows[first_beyond]);
    assert!(
        rows[..first_beyond].iter().all(|(_, s)| s != "tripped"),
        "tripped before the angle passed the bound"
    );
}

/// A headless run that cannot start ends after its bounded wait, naming what is missing, with
/// exit status 6: here no plant answers on the bus at all.
#[test]
fn a_run_with_no_machine_answering_ends_after_its_start_timeout() {
    if std::env::var_os(system_tests::TEST_BUS_VAR).is_some_and(|v| !v.is_empty()) {
        eprintln!("SKIPPED no-machine test: the shared test bus has a plant on it");
        return;
    }
    let root = system_tests::IpcRoot::new("nostart");
    let started = std::time::Instant::now();
    let out = root
        .command("tbm")
        .unwrap()
        .args(["run", "--bus", "virtual:nobodyhome", "--lockstep"])
        .args(["--start-timeout-s", "3", "--out"])
        .arg(root.path().join("trials"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(6), "{stderr}");
    assert!(
        stderr.contains("did not start within 3 s")
            && stderr.contains("no answer from drive_a, drive_b, sensor"),
        "{stderr}"
    );
    // Three seconds of waiting, then at most one lock-step guard (2 s) to end the loop.
    assert!(
        started.elapsed() < system_tests::patience(std::time::Duration::from_secs(30)),
        "{:?}",
        started.elapsed()
    );
}

/// A ROM that excludes where the subject lies: the supervisor cannot arm (rom_exceeded), the run
/// ends after its wait and says so.
#[test]
fn a_run_whose_rom_excludes_the_current_angle_ends_after_its_start_timeout() {
    let rig = Rig::start("romnostart", &[]).unwrap();
    let file = write_file(&rig.out, "p.toml", IDLE);
    let r = rig
        .run_tbm(&[
            file.as_str(),
            "--subject",
            "nostart",
            "--rom-flexion-deg=-10",
            "--rom-extension-deg=-5",
            // Long enough for the bring-up under emulation (the VM suite), short here.
            &format!(
                "--start-timeout-s={}",
                (2 * system_tests::slowdown()).min(10)
            ),
        ])
        .unwrap();
    assert_eq!(r.code, Some(6), "{}", r.stderr);
    assert!(
        r.stderr.contains("the supervisor would not arm")
            && r.stderr
                .contains("Angle A outside the subject's ROM plus margin"),
        "{}",
        r.stderr
    );
}
