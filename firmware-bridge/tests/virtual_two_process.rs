//! Two separate processes on one `virtual:` bus: 100,000 frames arrive complete and in order; at
//! full speed none is lost uncounted; a process killed with SIGKILL does not stop the next one
//! from attaching.
//!
//! The second process is this test binary run again with `TBM_TEST_ROLE` set.

use std::{
    io::{BufRead, BufReader},
    process::{Command, Stdio},
    time::Duration,
};

use firmware_bridge::bus::{
    AttachOptions, Bus, BusEvent,
    exchange::{END_ID, ExchangeReport, FLOOD_ID, run_receiver, run_sender},
    shm::{IPC_ROOT_ENV, ShmBus},
};
use firmware_bridge::frame::CanFrame;

const ROLE: &str = "TBM_TEST_ROLE";
const FLOOD: u32 = 100_000;

fn ipc_root() -> String {
    std::env::temp_dir()
        .join(format!("tbm-ipc-it-{}", std::process::id()))
        .to_string_lossy()
        .into_owned()
}

/// Attach options for this process's endpoints in `root` (the children get theirs through
/// their environment).
fn in_root(root: &str) -> AttachOptions {
    AttachOptions {
        ipc_root: Some(root.into()),
        ..Default::default()
    }
}

/// Entry point of the child process; does nothing in a normal test run.
#[test]
fn child_role() {
    let Ok(role) = std::env::var(ROLE) else {
        return;
    };
    let bus_name = std::env::var("TBM_TEST_BUS").expect("bus name");
    match role.as_str() {
        "receiver" => {
            let mut bus = ShmBus::attach(
                &bus_name,
                &AttachOptions {
                    queue_len: firmware_bridge::bus::shm::MAX_QUEUE_LEN,
                    node_name: "rx".into(),
                    ..Default::default()
                },
            )
            .expect("attach");
            println!("ready");
            let report = run_receiver(&mut bus, Duration::from_secs(20)).expect("receive");
            println!("report {}", serde_json::to_string(&report).expect("json"));
        }
        "sleeper" => {
            let _bus = ShmBus::attach(&bus_name, &AttachOptions::default()).expect("attach");
            println!("ready");
            std::thread::sleep(Duration::from_secs(60));
        }
        _ => panic!("unknown role"),
    }
}

fn spawn(
    role: &str,
    bus: &str,
    root: &str,
) -> (std::process::Child, BufReader<std::process::ChildStdout>) {
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "child_role", "--nocapture", "--test-threads=1"])
        .env(ROLE, role)
        .env("TBM_TEST_BUS", bus)
        .env(IPC_ROOT_ENV, root)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    loop {
        line.clear();
        assert!(
            out.read_line(&mut line).unwrap() > 0,
            "child exited before ready"
        );
        // libtest prints "test child_role ... " before the output, on the same line.
        if line.trim().ends_with("ready") {
            break;
        }
    }
    (child, out)
}

/// Run a receiver child on `bus`, `send` from this process, and return the child's report.
fn exchange(bus: &str, send: impl FnOnce(&mut ShmBus)) -> ExchangeReport {
    let root = ipc_root();
    let (mut child, mut out) = spawn("receiver", bus, &root);
    let mut tx = ShmBus::attach(bus, &in_root(&root)).unwrap();
    send(&mut tx);
    let mut report = None;
    let mut line = String::new();
    while out.read_line(&mut line).unwrap() > 0 {
        if let Some((_, json)) = line.trim().split_once("report ") {
            report = Some(serde_json::from_str::<ExchangeReport>(json).unwrap());
        }
        line.clear();
    }
    assert!(child.wait().unwrap().success());
    let r = report.expect("child report");
    eprintln!(
        "{bus}: {} of {} frames, {} reordered, {} dropped, {:.0} frames/s",
        r.flood_received,
        r.flood_expected,
        r.flood_reordered,
        r.dropped,
        r.flood_rate_hz()
    );
    r
}

/// 100,000 frames at 100,000 frames/s (batches of 1,000 every 10 ms): the receiver's queue of
/// 65,536 frames absorbs a stall of over half a second, longer than any descheduling of a shared
/// machine, so every frame must arrive, in order. (At full speed a 120 ms stall of the receiver
/// overflows any queue; that case is the next test's.)
#[test]
fn hundred_thousand_frames_between_processes_none_lost_none_reordered() {
    let r = exchange("it-flood", |tx| {
        let start = std::time::Instant::now();
        for seq in 0..FLOOD {
            if seq % 1000 == 0 {
                let deadline = start + Duration::from_millis(10) * (seq / 1000);
                if let Some(wait) = deadline.checked_duration_since(std::time::Instant::now()) {
                    std::thread::sleep(wait);
                }
            }
            tx.send(&CanFrame::std(FLOOD_ID, &seq.to_le_bytes()).unwrap())
                .unwrap();
        }
        let mut end = [2u8, 0, 0, 0, 0];
        end[1..].copy_from_slice(&FLOOD.to_le_bytes());
        tx.send(&CanFrame::std(END_ID, &end).unwrap()).unwrap();
    });
    assert_eq!(r.flood_expected, u64::from(FLOOD));
    assert_eq!(r.flood_received, u64::from(FLOOD), "frames lost");
    assert_eq!(r.flood_reordered, 0, "frames reordered");
    assert_eq!(r.dropped, 0);
}

/// At full speed (some 500,000 frames/s here) the receiver may fall behind in a stall of this
/// machine; then the oldest frames are dropped, never the sender blocked, and every one dropped
/// is counted: received + dropped = sent, in order.
#[test]
fn a_full_speed_flood_loses_no_frame_uncounted() {
    let r = exchange("it-fullspeed", |tx| {
        run_sender(tx, 0, 1000.0, FLOOD).unwrap();
    });
    assert_eq!(r.flood_expected, u64::from(FLOOD));
    assert_eq!(
        r.flood_received + r.dropped,
        u64::from(FLOOD),
        "a frame lost uncounted"
    );
    assert_eq!(r.flood_reordered, 0, "frames reordered");
}

#[test]
fn sigkilled_process_does_not_block_the_next() {
    let root = ipc_root();
    // Fill every endpoint slot but one with processes, kill them all with SIGKILL.
    let mut children = Vec::new();
    for _ in 0..3 {
        children.push(spawn("sleeper", "it-kill", &root).0);
    }
    for c in &mut children {
        c.kill().unwrap(); // SIGKILL
        c.wait().unwrap();
    }
    // Repeatedly attaching must keep working: stale slots are reclaimed.
    for _ in 0..(firmware_bridge::bus::shm::MAX_ENDPOINTS + 2) {
        let mut a = ShmBus::attach("it-kill", &in_root(&root)).unwrap();
        let mut b = ShmBus::attach("it-kill", &in_root(&root)).unwrap();
        let f = firmware_bridge::frame::CanFrame::std(0x123, &[1]).unwrap();
        a.send(&f).unwrap();
        assert_eq!(
            b.recv(Duration::from_secs(5)).unwrap(),
            Some(BusEvent::Frame(f))
        );
    }
    let config = firmware_bridge::bus::shm::ipc_config(Some(std::path::Path::new(&root))).unwrap();
    assert_eq!(
        firmware_bridge::bus::shm::cleanup_dead_nodes(&config),
        0,
        "dead nodes left behind"
    );
}
