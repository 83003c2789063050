//! Tools the project did not write join a `virtual:` bus through `tbm bus gateway`: python-can
//! exchanges frames with a Rust node, python-canopen reads the emulated drive's objects with the
//! shipped EDS file. Each skips with one clear line where its module is missing; `.ci/run`
//! installs them and makes a missing one an error.

use std::{
    process::{Command, Stdio},
    time::Duration,
};

use firmware_bridge::{
    bus::{AttachOptions, Bus, BusEvent, shm::ShmBus},
    frame::CanFrame,
};
use system_tests::{IpcRoot, KillOnDrop, python_module, spawn_gateway};

#[test]
fn python_can_client_talks_to_a_virtual_bus_through_the_gateway() {
    if !python_module("can") {
        eprintln!(
            "SKIPPED gateway interop test: python3 with python-can is not installed (pip install python-can)"
        );
        return;
    }
    let root = IpcRoot::new("gw-py");
    let (_gw, port) = spawn_gateway(&root, "virtual:gwpy").unwrap();
    let mut node = ShmBus::attach(
        "gwpy",
        &AttachOptions {
            ipc_root: Some(root.path().to_path_buf()),
            ..Default::default()
        },
    )
    .unwrap();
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
}

/// python-canopen reads emulated drive A's device type (expedited) and name (segmented) through
/// the gateway, with the EDS file sim-plant ships for it.
#[test]
fn python_canopen_reads_the_emulated_drive_through_the_gateway() {
    if !python_module("canopen") {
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
    let (_gw, port) = spawn_gateway(&root, "virtual:gwco").unwrap();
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
