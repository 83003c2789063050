//! python-can (a tool the project did not write) joins a `virtual:` bus through `tbm bus gateway`
//! and exchanges frames with a Rust node on it. Skips with one clear line where python-can is
//! missing; `.ci/run` installs it.

use std::{
    io::{BufRead, BufReader},
    process::{Command, Stdio},
    time::Duration,
};

use firmware_bridge::{
    bus::{AttachOptions, Bus, BusEvent, shm::ShmBus},
    frame::CanFrame,
};
use system_tests::{IpcRoot, KillOnDrop};

fn python_can_available() -> bool {
    Command::new("python3")
        .args(["-c", "import can"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

#[test]
fn python_can_client_talks_to_a_virtual_bus_through_the_gateway() {
    if !python_can_available() {
        assert!(
            std::env::var_os("TBM_REQUIRE_INTEROP").is_none(),
            "python-can is required here (TBM_REQUIRE_INTEROP is set) but not importable"
        );
        eprintln!(
            "SKIPPED gateway interop test: python3 with python-can is not installed (pip install python-can)"
        );
        return;
    }
    let root = IpcRoot::new("gw-py");
    let mut gw = root
        .command("tbm")
        .unwrap()
        .args([
            "bus",
            "gateway",
            "--bus",
            "virtual:gwpy",
            "--listen",
            "127.0.0.1:0",
        ])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = gw.stderr.take().unwrap();
    let gw = KillOnDrop(gw);
    // "tbm bus gateway: virtual:gwpy on 127.0.0.1:PORT (...)"
    let mut line = String::new();
    let mut stderr = BufReader::new(stderr);
    stderr.read_line(&mut line).unwrap();
    // The gateway's log pipe is closed from here on: it must keep serving regardless.
    drop(stderr);
    let port: u16 = line
        .split(" on 127.0.0.1:")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("no port in {line:?}"));

    // SAFETY: set before this process attaches to the bus; no other thread reads it yet.
    unsafe { std::env::set_var("TBM_IPC_ROOT", root.path()) };
    let mut node = ShmBus::attach("gwpy", &AttachOptions::default()).unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/interop/python_can_gateway.py");
    let py = Command::new("python3")
        .args([script, "127.0.0.1", &port.to_string(), "gwpy"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut py = KillOnDrop(py);

    let request = CanFrame::std(0x601, &[0x40, 0x00, 0x10, 0, 0, 0, 0, 0]).unwrap();
    let answer = CanFrame::std(0x581, &[0x43, 0x00, 0x10, 0x00, 0x92, 0x01, 0x02, 0x00]).unwrap();
    let mut seen = false;
    for _ in 0..100 {
        if let Some(BusEvent::Frame(f)) = node.recv(Duration::from_millis(100)).unwrap() {
            assert_eq!(f, request, "python-can's frame arrives unchanged");
            seen = true;
            node.send(&answer).unwrap();
            break;
        }
    }
    assert!(seen, "no frame from python-can");
    let status = py.0.wait().unwrap();
    let mut out = String::new();
    std::io::Read::read_to_string(py.0.stdout.as_mut().unwrap(), &mut out).unwrap();
    assert!(
        status.success() && out.contains("interop ok"),
        "python side failed: {out}"
    );
    drop(gw);
}

fn python_canopen_available() -> bool {
    Command::new("python3")
        .args(["-c", "import canopen"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// python-canopen reads emulated drive A's device type (expedited) and name (segmented) through
/// the gateway, with the EDS file sim-plant ships for it.
#[test]
fn python_canopen_reads_the_emulated_drive_through_the_gateway() {
    if !python_canopen_available() {
        assert!(
            std::env::var_os("TBM_REQUIRE_INTEROP").is_none(),
            "python-canopen is required here (TBM_REQUIRE_INTEROP is set) but not importable"
        );
        eprintln!(
            "SKIPPED python-canopen interop test: python3 with canopen is not installed (pip install canopen)"
        );
        return;
    }
    let root = IpcRoot::new("gw-canopen");
    let _sim = KillOnDrop(
        root.command("tbm-sim")
            .unwrap()
            .args([
                "run",
                "--bus",
                "virtual:gwco",
                "--lockstep",
                "--idle-ms",
                "0",
            ])
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let mut gw = root
        .command("tbm")
        .unwrap()
        .args([
            "bus",
            "gateway",
            "--bus",
            "virtual:gwco",
            "--listen",
            "127.0.0.1:0",
        ])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = gw.stderr.take().unwrap();
    let _gw = KillOnDrop(gw);
    let mut line = String::new();
    BufReader::new(stderr).read_line(&mut line).unwrap();
    let port: u16 = line
        .split(" on 127.0.0.1:")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("no port in {line:?}"));
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/interop/python_canopen_sdo.py");
    let eds = concat!(env!("CARGO_MANIFEST_DIR"), "/../sim-plant/eds/drive_a.eds");
    let out = Command::new("python3")
        .args([script, "127.0.0.1", &port.to_string(), "gwco", eds])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.contains("canopen ok"),
        "python-canopen failed: {text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
