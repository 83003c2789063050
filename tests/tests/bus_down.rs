//! The CAN interface goes down under a running protocol ("Stop means stopped", point 5), on a
//! real kernel's vcan (the VM suite: `TBM_TEST_BUS_DOWN_IFACE`, an interface of its own, so that
//! the suite's candump on vcan0 goes on recording). Elsewhere each test prints one SKIPPED line;
//! the same faults are injected in-process by `controller/tests/bus_faults.rs`.
//!
//! - Down for a moment: the controller trips (`bus_fault`) in the cycle its SYNC cannot go out,
//!   keeps sending the stop, and once the interface is up the stop reaches drive A: the trial's
//!   `bus.log` shows drive A out of operation enabled within a few SYNCs and no torque left.
//! - Down for good (longer than the controller tries): `tbm` gives up after a second of failing
//!   cycles and exits 3; the drive has stopped by itself (its heartbeat consumer of the master,
//!   0x1016, and its 0x6007 reaction), as drive A's own statusword, read over SDO once the
//!   interface is back, shows.
//!
//! Paced lock-step (`--paced`): a cycle takes at least 20 ms of wall time, so an outage in wall
//! time is a bounded number of cycles, as on the machine.

use std::path::Path;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use firmware_bridge::{
    bus::{self, AttachOptions, Bus, BusEvent},
    busmap::BusMap,
    cia402::{PowerState, Statusword},
    frame::CanFrame,
    log::parse_line,
};
use system_tests::{Rig, RunResult, is_root, patience, write_file};

const CYCLIC: &str = "protocol = \"cyclic_flexion\"\nrepetitions = 20\n";
/// SYNCs with drive A enabled before the interface goes down.
const DOWN_AFTER_SYNCS: usize = 150;
/// Torque the subject may still feel once the stop has reached the drives, N m.
const SAFE_TORQUE_NM: f64 = 5.0;
/// SYNCs after the interface is back by which drive A must be out of operation enabled.
const SYNCS_TO_DRIVE_OFF: usize = 3;

const SYNC: u16 = 0x080;
const DRIVE_A_TPDO1: u16 = 0x181;
const DRIVE_A_SDO_REQUEST: u16 = 0x601;
const DRIVE_A_SDO_RESPONSE: u16 = 0x581;

/// The interface to take down, when this machine may (root, a real kernel's CAN).
fn iface(test: &str) -> Option<String> {
    let iface = std::env::var("TBM_TEST_BUS_DOWN_IFACE").ok()?;
    if iface.is_empty() {
        return None;
    }
    if !is_root() {
        eprintln!("SKIPPED {test}: taking {iface} down needs root");
        return None;
    }
    Some(iface)
}

fn skipped(test: &str) {
    eprintln!(
        "SKIPPED {test}: no CAN interface to take down (TBM_TEST_BUS_DOWN_IFACE; the VM suite sets it)"
    );
}

fn ip_link(iface: &str, state: &str) {
    let status = std::process::Command::new("ip")
        .args(["link", "set", state, "dev", iface])
        .status()
        .expect("run ip");
    assert!(status.success(), "ip link set {state} dev {iface}");
}

fn statusword(payload: &[u8]) -> Option<PowerState> {
    let sw = u16::from_le_bytes([*payload.first()?, *payload.get(1)?]);
    PowerState::from_statusword(Statusword::from_bits_retain(sw))
}

fn signal_value(frame: &CanFrame, name: &str) -> Option<f64> {
    let map = BusMap::builtin();
    let s = map.signal(name)?;
    if frame.std_id() != Some(s.cob_id) {
        return None;
    }
    let tpdo = map
        .master_config(true)
        .ok()?
        .tpdos
        .into_iter()
        .find(|p| p.cob_id == s.cob_id)?;
    let values = tpdo.mapping.unpack(frame.payload()).ok()?;
    values.as_slice().get(s.position).copied()
}

/// Watch the bus until drive A has been operation enabled for `syncs` SYNCs.
fn wait_for_motion(watch: &mut dyn Bus, syncs: usize) -> bool {
    let deadline = Instant::now() + patience(Duration::from_secs(60));
    let mut enabled_syncs = None::<usize>;
    while Instant::now() < deadline {
        let Ok(Some(BusEvent::Frame(f))) = watch.recv(Duration::from_millis(100)) else {
            continue;
        };
        match f.std_id() {
            Some(DRIVE_A_TPDO1)
                if statusword(f.payload()) == Some(PowerState::OperationEnabled) =>
            {
                enabled_syncs.get_or_insert(0);
            }
            Some(SYNC) => {
                if let Some(n) = &mut enabled_syncs {
                    *n += 1;
                    if *n >= syncs {
                        return true;
                    }
                }
            }
            _ => {}
        }
    }
    false
}

/// A cyclic flexion on the rig, the interface down for `outage` once drive A has moved a while;
/// returns the run and when (Unix time) the interface was up again.
fn run_with_outage(rig: &Rig, iface: &str, outage: Duration) -> (RunResult, Duration) {
    let file = write_file(&rig.out, "cyclic.toml", CYCLIC);
    let mut watch = bus::open(
        &rig.bus,
        &AttachOptions {
            node_name: "watch".into(),
            queue_len: 1 << 16,
            ..Default::default()
        },
    )
    .expect("the watcher opens the interface");
    std::thread::scope(|s| {
        let run = s.spawn(|| {
            rig.run_tbm(&[
                file.as_str(),
                "--subject",
                "busdown",
                "--rom-flexion-deg=-25",
                "--paced",
            ])
        });
        let moving = wait_for_motion(watch.as_mut(), DOWN_AFTER_SYNCS);
        let mut up_at = Duration::ZERO;
        if moving {
            ip_link(iface, "down");
            std::thread::sleep(outage);
            ip_link(iface, "up");
            up_at = SystemTime::now().duration_since(UNIX_EPOCH).unwrap();
        }
        let r = run.join().expect("tbm runs").unwrap();
        assert!(moving, "drive A never moved:\n{}", r.stderr);
        (r, up_at)
    })
}

/// What `bus.log` shows from the first frame after `up_at` on.
#[derive(Debug)]
struct AfterOutage {
    /// Frames logged after the interface was back.
    frames: usize,
    /// SYNCs from the interface's return to drive A's last operation-enabled statusword.
    syncs_to_drive_off: usize,
    last_state: Option<PowerState>,
    last_gauge_nm: Option<f64>,
    last_drive_nm: Option<f64>,
}

fn after_outage(dir: &Path, up_at: Duration) -> AfterOutage {
    let text = std::fs::read_to_string(dir.join("bus.log")).unwrap();
    let mut out = AfterOutage {
        frames: 0,
        syncs_to_drive_off: 0,
        last_state: None,
        last_gauge_nm: None,
        last_drive_nm: None,
    };
    let mut syncs = 0;
    for e in text
        .lines()
        .enumerate()
        .filter_map(|(i, l)| parse_line(l, i + 1).ok())
        .filter(|e| e.timestamp >= up_at)
    {
        out.frames += 1;
        let f = e.frame;
        match f.std_id() {
            Some(SYNC) => syncs += 1,
            Some(DRIVE_A_TPDO1) => {
                out.last_state = statusword(f.payload());
                if out.last_state == Some(PowerState::OperationEnabled) {
                    out.syncs_to_drive_off = syncs;
                }
                out.last_drive_nm = signal_value(&f, "drive_a_torque_nm");
            }
            _ => {
                if let Some(v) = signal_value(&f, "torque_a_nm") {
                    out.last_gauge_nm = Some(v);
                }
            }
        }
    }
    out
}

fn causes(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("events.jsonl")).unwrap_or_default()
}

#[test]
fn an_interface_down_for_a_moment_trips_and_the_stop_arrives_once_it_is_up() {
    const TEST: &str = "an_interface_down_for_a_moment";
    let Some(iface) = iface(TEST) else {
        return skipped(TEST);
    };
    let rig = Rig::start_on("busdownshort", &format!("socketcan:{iface}"), &[]).unwrap();
    // Well inside the 25 cycles a tripped trial goes on recording (and the 50 the loop tries).
    let (r, up_at) = run_with_outage(&rig, &iface, Duration::from_millis(100));
    assert!(
        !r.success,
        "a run whose bus went down must fail:\n{}",
        r.stderr
    );
    assert_eq!(r.trials.len(), 1, "{}", r.stderr);
    let (dir, outcome) = &r.trials[0];
    assert!(
        outcome.starts_with("tripped"),
        "outcome {outcome:?}\n{}",
        r.stderr
    );
    let events = causes(dir);
    assert!(events.contains("bus_fault"), "{events}");
    let a = after_outage(dir, up_at);
    eprintln!("{TEST}: {a:?}");
    assert!(
        a.frames > 0,
        "the trial's record ended before the interface was back: {a:?}\n{}",
        r.stderr
    );
    assert!(a.syncs_to_drive_off <= SYNCS_TO_DRIVE_OFF, "{a:?}");
    assert!(
        a.last_state
            .is_some_and(|s| !s.may_produce_torque() || s == PowerState::QuickStopActive),
        "{a:?}"
    );
    for t in [a.last_gauge_nm, a.last_drive_nm] {
        assert!(
            t.is_some_and(|t| t.abs() < SAFE_TORQUE_NM),
            "torque still on the subject: {a:?}"
        );
    }
}

/// Drive A's statusword, read over SDO (0x6041) on `bus`.
fn read_statusword(bus: &mut dyn Bus) -> Option<PowerState> {
    let request = CanFrame::std(DRIVE_A_SDO_REQUEST, &[0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0]).ok()?;
    for _ in 0..5 {
        bus.send(&request).ok()?;
        let deadline = Instant::now() + patience(Duration::from_secs(1));
        while Instant::now() < deadline {
            let Ok(Some(BusEvent::Frame(f))) = bus.recv(Duration::from_millis(50)) else {
                continue;
            };
            let p = f.payload();
            if f.std_id() == Some(DRIVE_A_SDO_RESPONSE) && p.len() == 8 && p[1..3] == [0x41, 0x60] {
                assert_eq!(p[0] & 0xE0, 0x40, "0x6041 upload refused: {f}");
                return statusword(&p[4..6]);
            }
        }
    }
    None
}

#[test]
fn an_interface_down_for_good_ends_the_run_and_the_drive_stops_by_itself() {
    const TEST: &str = "an_interface_down_for_good";
    let Some(iface) = iface(TEST) else {
        return skipped(TEST);
    };
    // The plant's time runs on the wall clock 300 ms after the last SYNC: the drives' heartbeat
    // consumers see the master gone, as on the machine.
    let rig = Rig::start_on(
        "busdownlong",
        &format!("socketcan:{iface}"),
        &["--idle-ms", "300"],
    )
    .unwrap();
    let outage = patience(Duration::from_secs(3));
    let (r, _) = run_with_outage(&rig, &iface, outage);
    assert_eq!(
        r.code,
        Some(3),
        "tbm gives up on the bus with exit 3:\n{}",
        r.stderr
    );
    assert!(r.stderr.contains("the bus failed"), "{}", r.stderr);
    assert_eq!(r.trials.len(), 1, "{}", r.stderr);
    let (dir, outcome) = &r.trials[0];
    assert!(outcome.starts_with("tripped"), "outcome {outcome:?}");
    assert!(causes(dir).contains("bus_fault"), "{}", causes(dir));
    let mut probe = bus::open(
        &rig.bus,
        &AttachOptions {
            node_name: "probe".into(),
            ..Default::default()
        },
    )
    .expect("the probe opens the interface");
    let state = read_statusword(probe.as_mut());
    eprintln!("{TEST}: drive A after the outage: {state:?}");
    assert!(
        state.is_some_and(|s| !s.may_produce_torque()),
        "drive A after the bus was gone for {outage:?}: {state:?}"
    );
}
