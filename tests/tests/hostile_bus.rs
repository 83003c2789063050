//! A second client on the bus attacks a running protocol on the simulated plant ("Stop means
//! stopped"). The attacker watches the bus and strikes once drive A has been operation enabled
//! for a while; each test then shows, from the trial's `bus.log` alone, that the trip reached
//! the drives: drive A out of operation enabled, its torque and the gauge's under 5 N m, within a
//! stated number of SYNCs of the attack, and the cause in `events.jsonl` and a non-zero exit.
//! Lock-step: every count is in cycles (SYNCs), never wall time.
//!
//! The attacks on TPDOs run at the operator's pace (`--paced`: a SYNC every 20 ms of wall time,
//! as on the machine). Unpaced lock-step sends the next SYNC the moment a cycle is complete: a
//! replayed answer set that completes a cycle before the plant's own answers pushes those past
//! the next SYNC, where no count can tell them from that SYNC's answers.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use firmware_bridge::{
    bus::{self, AttachOptions, Bus, BusEvent},
    busmap::BusMap,
    canopen::master::PdoConfig,
    cia402::{PowerState, Statusword},
    frame::CanFrame,
    log::parse_line,
};
use system_tests::{Rig, RunResult, SmallDisk, is_root, patience, write_file};

/// The attacked protocol: cyclic flexion, long enough that the attack lands mid-motion.
const CYCLIC: &str = "protocol = \"cyclic_flexion\"\nrepetitions = 20\n";
/// SYNCs of motion before the attacker strikes.
const STRIKE_AFTER_SYNCS: usize = 200;
/// Torque the subject may still feel once the trip has reached the drives, N m.
const SAFE_TORQUE_NM: f64 = 5.0;

const SYNC: u16 = 0x080;
const DRIVE_A_TPDO1: u16 = 0x181;
const DRIVE_A_RPDO1: u16 = 0x201;
const DRIVE_A_BOOT_UP: u16 = 0x701;

/// The attacker: attached to the rig's bus as one more node.
fn attach(rig: &Rig) -> Box<dyn Bus> {
    bus::open(
        &rig.bus,
        &AttachOptions {
            node_name: "hostile".into(),
            queue_len: 1 << 16,
            ipc_root: Some(rig.root.path().to_path_buf()),
            ..Default::default()
        },
    )
    .expect("the attacker attaches to the bus")
}

fn is_operation_enabled(payload: &[u8]) -> bool {
    payload.len() >= 2
        && PowerState::from_statusword(Statusword::from_bits_retain(u16::from_le_bytes([
            payload[0], payload[1],
        ]))) == Some(PowerState::OperationEnabled)
}

/// What the attacker saw on the bus before it struck: the last frame of each COB-ID.
#[derive(Debug, Default)]
struct Seen {
    last: std::collections::BTreeMap<u16, CanFrame>,
}

impl Seen {
    /// The last frame seen on `cob_id`.
    fn last(&self, cob_id: u16) -> Option<&CanFrame> {
        self.last.get(&cob_id)
    }
}

/// The interface to attack through can-utils' `cansend` (`TBM_TEST_HOSTILE_CANSEND`, set by the
/// VM suite): every attack frame is then sent by a process of its own, as an intruder would.
fn cansend_iface() -> Option<String> {
    std::env::var("TBM_TEST_HOSTILE_CANSEND")
        .ok()
        .filter(|v| !v.is_empty())
}

/// `frame` in cansend's notation (`123#DEADBEEF`).
fn cansend_arg(frame: &CanFrame) -> String {
    let id = frame.std_id().expect("the attacks use standard ids");
    let data: String = frame.payload().iter().map(|b| format!("{b:02X}")).collect();
    format!("{id:03X}#{data}")
}

/// Send one attack frame: through `cansend` where the VM suite asks for it, else on the
/// attacker's own endpoint.
fn send_attack(hostile: &mut dyn Bus, frame: &CanFrame) {
    match cansend_iface() {
        Some(iface) => {
            let status = std::process::Command::new("cansend")
                .arg(&iface)
                .arg(cansend_arg(frame))
                .status()
                .expect("cansend runs");
            assert!(status.success(), "cansend {iface} {}", cansend_arg(frame));
        }
        None => hostile.send(frame).expect("the attack is sent"),
    }
}

/// Builds the attack from what the attacker saw.
type Attack<'a> = &'a dyn Fn(&Seen) -> Vec<CanFrame>;

/// When the attack is sent.
#[derive(Debug, Clone, Copy)]
enum Timing {
    /// Once drive A has reported operation enabled in this many consecutive SYNC periods.
    Once(usize),
    /// Then again on each of the following SYNCs, this many times in all.
    AfterEachSync(usize, usize),
}

/// Wait until drive A has reported operation enabled for a while, then send the attack as
/// `timing` says. Returns every frame sent, in order (empty when the run ended before).
fn strike(hostile: &mut dyn Bus, attack: Attack<'_>, timing: Timing) -> Vec<CanFrame> {
    let (syncs, repeats) = match timing {
        Timing::Once(n) => (n, 1),
        Timing::AfterEachSync(n, k) => (n, k),
    };
    let deadline = Instant::now() + patience(Duration::from_secs(120));
    let mut enabled_syncs = 0;
    let mut seen = Seen::default();
    let mut all: Vec<CanFrame> = Vec::new();
    let mut sent = 0;
    while Instant::now() < deadline {
        match hostile.recv(Duration::from_millis(100)) {
            Ok(Some(BusEvent::Frame(f))) => {
                let Some(id) = f.std_id() else { continue };
                seen.last.insert(id, f);
                if sent > 0 && id == SYNC {
                    // Strike again at once: the copies race this SYNC's own answers.
                    for a in attack(&seen) {
                        send_attack(hostile, &a);
                        all.push(a);
                    }
                    sent += 1;
                    if sent >= repeats {
                        return all;
                    }
                }
                if sent == 0 && id == DRIVE_A_TPDO1 {
                    if is_operation_enabled(f.payload()) {
                        enabled_syncs += 1;
                    } else {
                        enabled_syncs = 0;
                    }
                    if enabled_syncs >= syncs {
                        all = attack(&seen);
                        for a in &all {
                            send_attack(hostile, a);
                        }
                        sent = 1;
                        if sent >= repeats {
                            return all;
                        }
                    }
                }
            }
            Ok(_) => {}
            Err(e) => panic!("attacker's bus: {e}"),
        }
    }
    all
}

/// Run the cyclic protocol under `tbm` while the attacker strikes with `attack`; returns the
/// run, a copy of its trial folder and the attack's first frame.
fn attacked_run(test: &str, attack: Attack<'_>) -> (RunResult, PathBuf, CanFrame) {
    let (r, dir, sent) =
        attacked_run_with(test, CYCLIC, attack, Timing::Once(STRIKE_AFTER_SYNCS), &[]);
    (r, dir, sent[0])
}

/// [`attacked_run`] with any protocol, timing and further `tbm run` arguments; returns every
/// frame the attacker sent.
fn attacked_run_with(
    test: &str,
    protocol: &str,
    attack: Attack<'_>,
    timing: Timing,
    extra: &[&str],
) -> (RunResult, PathBuf, Vec<CanFrame>) {
    let rig = Rig::start(test, &[]).unwrap();
    let file = write_file(&rig.out, "cyclic.toml", protocol);
    let mut hostile = attach(&rig);
    let (result, first) = std::thread::scope(|s| {
        let run = s.spawn(|| {
            let mut args = vec![
                file.as_str(),
                "--subject",
                "hostile",
                "--rom-flexion-deg=-25",
            ];
            args.extend_from_slice(extra);
            rig.run_tbm(&args)
        });
        let struck = strike(hostile.as_mut(), attack, timing);
        let r = run.join().expect("tbm runs").unwrap();
        assert!(
            !struck.is_empty(),
            "the attack never found drive A enabled:\n{}",
            r.stderr
        );
        (r, struck)
    });
    assert_eq!(result.trials.len(), 1, "{}", result.stderr);
    let dir = result.trials[0].0.clone();
    let keep = std::env::temp_dir().join(format!("tbm-hostile-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&keep);
    std::fs::create_dir_all(&keep).unwrap();
    for e in std::fs::read_dir(&dir).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), keep.join(e.file_name())).unwrap();
    }
    (result, keep, first)
}

/// What the bus log shows after the attack.
#[derive(Debug)]
struct AfterAttack {
    /// SYNCs from the attack to drive A's last operation-enabled statusword (0: none after it).
    syncs_to_drive_off: usize,
    /// SYNCs from the attack to drive A's boot-up (the stop ladder's reset node), if any.
    syncs_to_reset: Option<usize>,
    /// The last gauge torque A and drive A torque actual in the log, N m.
    last_gauge_nm: Option<f64>,
    last_drive_nm: Option<f64>,
    /// Drive A's last statusword state.
    last_state: Option<PowerState>,
}

fn mapping(cob_id: u16) -> PdoConfig {
    BusMap::builtin()
        .master_config(true)
        .unwrap()
        .tpdos
        .into_iter()
        .find(|p| p.cob_id == cob_id)
        .expect("a TPDO of the bus map")
}

fn signal_value(frame: &CanFrame, name: &str) -> Option<f64> {
    let s = BusMap::builtin().signal(name)?;
    if frame.std_id() != Some(s.cob_id) {
        return None;
    }
    let values = mapping(s.cob_id).mapping.unpack(frame.payload()).ok()?;
    values.as_slice().get(s.position).copied()
}

/// Read `bus.log`: find the attack's first frame and what followed it.
fn after_attack(dir: &Path, attack: &CanFrame) -> AfterAttack {
    after_attack_skipping(dir, attack, &[])
}

/// [`after_attack`] with the attacker's own frames (`sent`) left out: a replayed statusword is
/// not the drive's.
fn after_attack_skipping(dir: &Path, attack: &CanFrame, sent: &[CanFrame]) -> AfterAttack {
    let text = std::fs::read_to_string(dir.join("bus.log")).unwrap();
    let frames: Vec<CanFrame> = text
        .lines()
        .enumerate()
        .filter_map(|(i, l)| parse_line(l, i + 1).ok())
        .map(|e| e.frame)
        .collect();
    let at = frames
        .iter()
        .position(|f| f == attack)
        .expect("the attack is in the controller's bus log");
    let mut syncs = 0;
    let mut out = AfterAttack {
        syncs_to_drive_off: 0,
        syncs_to_reset: None,
        last_gauge_nm: None,
        last_drive_nm: None,
        last_state: None,
    };
    for f in frames[at..].iter().filter(|f| !sent.contains(f)) {
        match f.std_id() {
            Some(SYNC) => syncs += 1,
            Some(DRIVE_A_TPDO1) => {
                if is_operation_enabled(f.payload()) {
                    out.syncs_to_drive_off = syncs;
                }
                let sw = u16::from_le_bytes([f.payload()[0], f.payload()[1]]);
                out.last_state = PowerState::from_statusword(Statusword::from_bits_retain(sw));
                out.last_drive_nm = signal_value(f, "drive_a_torque_nm");
            }
            Some(DRIVE_A_BOOT_UP) if f.payload() == [0x00] && out.syncs_to_reset.is_none() => {
                out.syncs_to_reset = Some(syncs);
            }
            _ => {
                if let Some(v) = signal_value(f, "torque_a_nm") {
                    out.last_gauge_nm = Some(v);
                }
            }
        }
    }
    out
}

/// The trip and cause events of `events.jsonl`.
fn cause_events(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("events.jsonl"))
        .unwrap()
        .lines()
        .filter(|l| l.contains("\"event\":\"trip\"") || l.contains("\"event\":\"cause\""))
        .map(String::from)
        .collect()
}

/// The run failed, tripped, `cause` is among the causes events.jsonl names, and drive A is off
/// with the torque gone, as the bus log shows.
fn assert_stopped(test: &str, r: &RunResult, dir: &Path, attack: &CanFrame, cause: &str) {
    assert_stopped_skipping(test, r, dir, attack, &[], cause);
}

/// [`assert_stopped`], the attacker's own frames (`sent`) left out of the bus log.
fn assert_stopped_skipping(
    test: &str,
    r: &RunResult,
    dir: &Path,
    attack: &CanFrame,
    sent: &[CanFrame],
    cause: &str,
) {
    assert!(
        !r.success,
        "{test}: an attacked run must fail:\n{}",
        r.stderr
    );
    assert!(
        r.trials[0].1.starts_with("tripped"),
        "{test}: outcome {:?}",
        r.trials[0].1
    );
    let causes = cause_events(dir);
    assert!(
        causes.iter().any(|t| t.contains(cause)),
        "{test}: {causes:?}"
    );
    let a = after_attack_skipping(dir, attack, sent);
    eprintln!("{test}: {a:?}");
    // Drive A never again operation enabled after this many SYNCs, and off at the end.
    assert!(a.syncs_to_drive_off <= 3, "{test}: {a:?}");
    assert!(
        a.last_state
            .is_some_and(|s| !s.may_produce_torque() || s == PowerState::QuickStopActive),
        "{test}: {a:?}"
    );
    for t in [a.last_gauge_nm, a.last_drive_nm] {
        assert!(
            t.is_some_and(|t| t.abs() < SAFE_TORQUE_NM),
            "{test}: torque still on the subject: {a:?}"
        );
    }
}

/// NMT stop-all (`000#0200`): every node stops, the drives ignore RPDOs. The controller trips
/// (drive not operational), resets the drives (NMT reset node) and silences its heartbeat; the
/// drives boot switch-on disabled and are brought up again, disabled.
#[test]
fn nmt_stop_all_reaches_the_drives_by_reset_node() {
    let (r, dir, attack) = attacked_run("nmtstopall", &|_| {
        vec![CanFrame::std(0x000, &[0x02, 0x00]).unwrap()]
    });
    assert_stopped("nmt stop-all", &r, &dir, &attack, "drive_not_operational");
    let a = after_attack(&dir, &attack);
    let reset = a.syncs_to_reset.expect("drive A was reset");
    assert!(reset <= 8, "{a:?}");
    let events = std::fs::read_to_string(dir.join("events.jsonl")).unwrap();
    assert!(events.contains("reset node"), "{events}");
}

/// NMT stop of drive A alone (`000#0201`).
#[test]
fn nmt_stop_of_one_drive_reaches_it_by_reset_node() {
    let (r, dir, attack) = attacked_run("nmtstopone", &|_| {
        vec![CanFrame::std(0x000, &[0x02, 0x01]).unwrap()]
    });
    assert_stopped(
        "nmt stop drive A",
        &r,
        &dir,
        &attack,
        "drive_not_operational",
    );
    let a = after_attack(&dir, &attack);
    assert!(a.syncs_to_reset.is_some_and(|s| s <= 8), "{a:?}");
}

/// A foreign RPDO on drive A's COB-ID: the controller's own last RPDO with the target moved by
/// 5 deg, as a second master would send it. The controller trips in the cycle it sees it
/// (`foreign_master`) and its quick stop overrides it.
#[test]
fn a_foreign_rpdo_trips_in_its_cycle() {
    let (r, dir, attack) = attacked_run("foreignrpdo", &|seen| {
        let last = seen
            .last(DRIVE_A_RPDO1)
            .expect("the controller's RPDO to drive A was seen");
        let mut p = [0u8; 8];
        p[..last.payload().len()].copy_from_slice(last.payload());
        // Target position (0x607A, 32 bits, 0.00087890625 deg) is the first entry.
        let target = i32::from_le_bytes([p[0], p[1], p[2], p[3]]) + (5.0 / 0.00087890625) as i32;
        p[..4].copy_from_slice(&target.to_le_bytes());
        vec![CanFrame::std(DRIVE_A_RPDO1, &p[..last.payload().len()]).unwrap()]
    });
    assert_stopped("foreign RPDO", &r, &dir, &attack, "foreign_master");
    assert!(trip_cycle_of(&dir, "foreign_master").is_some());
}

/// A foreign SYNC (`080#05`, with the counter byte that ours does not carry, so that the bus log
/// tells the two apart): someone else is clocking the drives.
#[test]
fn a_foreign_sync_trips_in_its_cycle() {
    let (r, dir, attack) = attacked_run("foreignsync", &|_| {
        vec![CanFrame::std(SYNC, &[0x05]).unwrap()]
    });
    assert_stopped("foreign SYNC", &r, &dir, &attack, "foreign_master");
}

/// The cycle of the trip event whose cause names `cause`.
fn trip_cycle_of(dir: &Path, cause: &str) -> Option<u64> {
    cause_events(dir)
        .iter()
        .find(|l| l.contains(cause))
        .and_then(|l| {
            let v: serde_json::Value = serde_json::from_str(l).ok()?;
            v["cycle"].as_u64()
        })
}

/// The frames of a candump-format log.
fn log_frames(path: &Path) -> Vec<CanFrame> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .enumerate()
        .filter_map(|(i, l)| parse_line(l, i + 1).ok())
        .map(|e| e.frame)
        .collect()
}

/// A full disk: the trial goes to a 256 KiB tmpfs, which fills within a few seconds of the
/// cyclic protocol. The recorder's write error trips (`recorder_fault`): the motion stops, the
/// exit status is 4 and the outcome says why. The trial's own files are on the full disk, so the
/// proof is the plant's bus log (on another disk): drive A off and the torque gone, long before
/// the protocol's end.
#[test]
fn a_full_disk_stops_the_motion() {
    if !is_root() {
        eprintln!("SKIPPED full-disk test: mounting a tmpfs needs root (CI runs it)");
        return;
    }
    let mut rig = Rig::start("diskfull", &[]).unwrap();
    let disk = SmallDisk::mount(rig.out.join("small-disk"), 256).unwrap();
    let file = write_file(&rig.out, "cyclic.toml", CYCLIC);
    let r = rig
        .run_tbm_into(
            &disk.path.join("trials"),
            &[file.as_str(), "--subject", "disk", "--rom-flexion-deg=-25"],
        )
        .unwrap();
    assert_eq!(r.code, Some(4), "{}", r.stderr);
    assert_eq!(r.trials.len(), 1, "{}", r.stderr);
    assert_eq!(r.trials[0].1, "recorder fault: the disk is full");
    assert!(
        r.stderr
            .contains("TRIP: the disk is full: recording stopped"),
        "{}",
        r.stderr
    );
    let frames = log_frames(&rig.out.join("plant.log"));
    drop(disk);
    let _ = rig.stop_plant();
    let syncs: Vec<usize> = frames
        .iter()
        .enumerate()
        .filter(|(_, f)| f.std_id() == Some(SYNC))
        .map(|(i, _)| i)
        .collect();
    let last_enabled = frames
        .iter()
        .rposition(|f| f.std_id() == Some(DRIVE_A_TPDO1) && is_operation_enabled(f.payload()))
        .expect("drive A was enabled during the protocol");
    let syncs_after = syncs.iter().filter(|i| **i > last_enabled).count();
    // 20 repetitions of about 6 s each would be 6000 SYNCs: the fault stopped it long before.
    assert!(
        syncs.len() < 3000,
        "{} SYNCs: the motion went on",
        syncs.len()
    );
    // After drive A's last enabled report the run went on long enough to show it stayed off.
    assert!(syncs_after >= 10, "{syncs_after}");
    let last = |name: &str| frames.iter().rev().find_map(|f| signal_value(f, name));
    for name in ["torque_a_nm", "drive_a_torque_nm"] {
        let t = last(name).expect("a torque after the stop");
        assert!(t.abs() < SAFE_TORQUE_NM, "{name} {t} N m at the end");
    }
    eprintln!(
        "disk full: {} SYNCs in all, drive A last enabled {syncs_after} SYNCs before the end",
        syncs.len()
    );
}

/// The TPDOs the controller expects every cycle (the bus map's, instrument included).
fn expected_tpdos() -> Vec<u16> {
    BusMap::builtin()
        .master_config(true)
        .unwrap()
        .tpdos
        .into_iter()
        .map(|p| p.cob_id)
        .collect()
}

/// Copies of the last frame of every expected TPDO the attacker saw.
fn copies_of_the_tpdos(seen: &Seen) -> Vec<CanFrame> {
    expected_tpdos()
        .into_iter()
        .filter_map(|c| seen.last(c).copied())
        .collect()
}

/// The rows of `samples.csv`: cycle, torque A (NaN when empty) and the safety word.
fn sample_rows(dir: &Path) -> Vec<(u64, f64, String)> {
    let text = std::fs::read_to_string(dir.join("samples.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let (c, t, s) = (col("loop_cycle"), col("torque_a_nm"), col("safety"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[c].parse().unwrap(),
                f[t].parse().unwrap_or(f64::NAN),
                f[s].to_string(),
            )
        })
        .collect()
}

/// The gauge torque A of the first sensor TPDO after each SYNC in `bus.log`, in SYNC order.
fn first_gauge_after_each_sync(dir: &Path) -> Vec<Option<f64>> {
    let mut out = Vec::new();
    for f in log_frames(&dir.join("bus.log")) {
        if f.std_id() == Some(SYNC) && f.payload().is_empty() {
            out.push(None);
        } else if let Some(v) = signal_value(&f, "torque_a_nm")
            && let Some(last) = out.last_mut()
            && last.is_none()
        {
            *last = Some(v);
        }
    }
    out
}

/// One burst of copies of every expected TPDO, sent mid-motion: the copies are counted
/// (`pdo_copies` in events.jsonl) and never used. Every row's gauge torque is empty or the first
/// gauge TPDO after its own SYNC in the bus log (before, 348 of 519 rows ran on the previous
/// cycle's data); the run completes, or trips on the conflict (`pdo_duplicate`).
#[test]
fn a_burst_of_tpdo_copies_never_passes_for_a_later_cycle() {
    let (r, dir, _) = attacked_run_with(
        "tpdoburst",
        "protocol = \"cyclic_flexion\"\nrepetitions = 2\n",
        &copies_of_the_tpdos,
        Timing::Once(STRIKE_AFTER_SYNCS),
        &["--paced"],
    );
    // Copies heard after their cycle closed are counted and the run goes on; copies that land
    // in a later cycle's window (a slow sender: cansend in the VM suite) conflict with that
    // cycle's own frames, whose fields are then left empty, and trip at once.
    let outcome = &r.trials[0].1;
    assert!(
        outcome == "completed" || outcome.starts_with("tripped: {\"cause\":\"pdo_duplicate\""),
        "{outcome}\n{}",
        r.stderr
    );
    let events = std::fs::read_to_string(dir.join("events.jsonl")).unwrap();
    assert!(events.contains("\"event\":\"pdo_copies\""), "{events}");
    let gauge = first_gauge_after_each_sync(&dir);
    let rows = sample_rows(&dir);
    // Which SYNC of the bus log is the first row's (the trial's log starts with the SYNC after
    // its first row): the shift that the first 100 rows (before the attack) agree with.
    let gauge_of_row = |k: usize, shift: i64| {
        usize::try_from(k as i64 + shift)
            .ok()
            .and_then(|i| gauge.get(i).copied().flatten())
    };
    let matches = |shift: i64| {
        rows[..100]
            .iter()
            .enumerate()
            .filter(|(k, (_, t, _))| gauge_of_row(*k, shift).is_some_and(|g| (t - g).abs() < 0.006))
            .count()
    };
    let shift = (-3..=3).max_by_key(|s| matches(*s)).unwrap();
    assert!(
        matches(shift) >= 99,
        "no SYNC shift fits the rows: {}",
        matches(shift)
    );
    let mut compared = 0;
    for (k, (cycle, torque, _)) in rows.iter().enumerate() {
        // An empty cell is allowed (a conflict, or missing); another SYNC's value never is.
        if torque.is_nan() {
            continue;
        }
        if let Some(g) = gauge_of_row(k, shift) {
            assert!(
                (torque - g).abs() < 0.006,
                "cycle {cycle}: recorded {torque} N m, its SYNC's gauge TPDO {g} N m"
            );
            compared += 1;
        }
    }
    // Every row up to the attack at least (a run tripped on the conflict ends soon after it).
    assert!(
        compared >= STRIKE_AFTER_SYNCS,
        "{compared} rows compared of {}",
        rows.len()
    );
}

/// A second sender answers every SYNC with its own gauge TPDO (torque A = -77.77 N m), racing
/// the sensor node's. Whichever comes first, the spoof never becomes data unnoticed: two values
/// for one SYNC trip at once (`pdo_duplicate`), before or after the cycle closed; a spoof taken
/// first is also a step no machine makes (`torque_step_a`); drive A is stopped as the bus log
/// shows.
#[test]
fn a_spoofed_gauge_tpdo_trips_and_is_never_recorded_as_armed_data() {
    const SPOOF_NM: f64 = -77.77;
    let gauge = BusMap::builtin().signal("torque_a_nm").unwrap();
    let spoof = move |seen: &Seen| {
        let Some(real) = seen.last(gauge.cob_id) else {
            return Vec::new();
        };
        let mut p = [0u8; 8];
        let n = real.payload().len();
        p[..n].copy_from_slice(real.payload());
        // torque_a_nm: the first 16 bits, 0.01 N m (busmap/default.toml).
        p[..2].copy_from_slice(&((SPOOF_NM / 0.01).round() as i16).to_le_bytes());
        vec![CanFrame::std(gauge.cob_id, &p[..n]).unwrap()]
    };
    let (r, dir, sent) = attacked_run_with(
        "spoofgauge",
        CYCLIC,
        &spoof,
        Timing::AfterEachSync(STRIKE_AFTER_SYNCS, 10),
        &["--paced"],
    );
    let causes = cause_events(&dir);
    assert!(
        causes
            .iter()
            .any(|c| c.contains("pdo_duplicate") || c.contains("torque_step")),
        "{causes:?}"
    );
    assert_stopped_skipping("spoofed gauge", &r, &dir, &sent[0], &sent, "");
    let armed_spoof: Vec<_> = sample_rows(&dir)
        .into_iter()
        .filter(|(_, t, s)| (t - SPOOF_NM).abs() < 0.006 && s != "tripped")
        .collect();
    assert!(armed_spoof.is_empty(), "{armed_spoof:?}");
    let trip = cause_events(&dir)
        .iter()
        .find(|l| l.contains("\"event\":\"trip\""))
        .cloned()
        .unwrap();
    eprintln!("spoofed gauge: {trip}");
}

/// The same copies of every expected TPDO on 10 SYNCs in a row (a node replaying the bus):
/// duplicates in 3 consecutive cycles trip (`pdo_duplicate`) and the drives stop.
#[test]
fn tpdo_copies_on_consecutive_syncs_trip_as_duplicates() {
    let (r, dir, sent) = attacked_run_with(
        "tpdoreplay",
        CYCLIC,
        &copies_of_the_tpdos,
        Timing::AfterEachSync(STRIKE_AFTER_SYNCS, 10),
        &["--paced"],
    );
    assert_stopped_skipping("replayed TPDOs", &r, &dir, &sent[0], &sent, "pdo_duplicate");
    let trip = trip_cycle_of(&dir, "pdo_duplicate").unwrap();
    eprintln!("replayed TPDOs: trip at cycle {trip}");
}
