//! `tbm commission` and the start-up check of its record ("Ready for the real machine",
//! point 3), against `tbm-sim`'s drives with a store folder (their non-volatile memory):
//! - the commissioning writes the limits, has each drive store them, resets it and reads them
//!   back, and writes the record beside the bus map;
//! - the machine powered off and on (a new plant process on the same store): the start-up finds
//!   the machine's 80 N m (800 per mille) in the drives before it writes anything, a trial runs,
//!   and its trial.json holds the record;
//! - drives that never stored anything (a plant without the store) are refused at start-up by
//!   its read-only checks, in words that name the object and both values;
//! - a bus map changed since the commissioning is refused before the bus is touched.
//!
//! Runs also over `socketcan:vcan0` in the VM suite.

use firmware_bridge::busmap::DEFAULT_TOML;
use firmware_bridge::cia402::commissioning::CommissioningRecord;
use system_tests::{Rig, write_file};

fn idle(rig: &Rig, map: &str) -> system_tests::RunResult {
    let file = write_file(
        &rig.out,
        "idle.toml",
        "protocol = \"idle\"\nduration_s = 1.0\n",
    );
    rig.run_tbm(&[file.as_str(), "--subject", "commissioned", "--busmap", map])
        .unwrap()
}

fn commission(rig: &Rig, map: &str) -> std::process::Output {
    rig.root
        .command("tbm")
        .unwrap()
        .args(["commission", "--bus", &rig.bus, "--busmap", map])
        .output()
        .unwrap()
}

#[test]
fn commissioned_drives_keep_their_limits_and_others_are_refused() {
    let store = std::env::temp_dir().join(format!("tbm-commission-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&store);
    let store_s = store.to_string_lossy().into_owned();
    let mut rig = Rig::start("commission", &["--store", &store_s]).unwrap();
    let map = write_file(&rig.out, "machine.toml", DEFAULT_TOML);

    let out = commission(&rig, &map);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert_eq!(
        stderr.matches("values kept across a reset node").count(),
        2,
        "{stderr}"
    );
    let record_path = CommissioningRecord::path_beside(std::path::Path::new(&map));
    let record = CommissioningRecord::load(&record_path).unwrap();
    let names: Vec<_> = record
        .node
        .iter()
        .map(|n| (n.name.as_str(), n.id))
        .collect();
    assert_eq!(names, [("drive_a", 1), ("drive_b", 2)]);
    let a = record.node("drive_a").unwrap();
    let value = |index: u16, sub: u8| {
        a.value
            .iter()
            .find(|v| (v.index, v.sub) == (index, sub))
            .map(|v| v.value)
    };
    assert_eq!(value(0x6072, 0), Some(800), "80 N m of 100 N m rated");
    // The machine's angle range of axis A, -120..0 deg, in the drive's increments.
    assert_eq!(
        value(0x607D, 1),
        Some((-120.0f64 / 0.000_878_906_25).round() as i64)
    );
    assert_eq!(value(0x607D, 2), Some(0));
    assert_eq!(
        value(0x6065, 0),
        Some((5.0f64 / 0.000_878_906_25).round() as i64)
    );
    assert_eq!(a.identity.serial_number, 1);

    // Power off and on: the drives give back what they stored, and the start-up's checks pass.
    rig.restart_plant(&["--store", &store_s]).unwrap();
    let r = idle(&rig, &map);
    assert!(r.success, "{}", r.stderr);
    assert!(r.stderr.contains("drives commissioned"), "{}", r.stderr);
    assert_eq!(r.trials.len(), 1, "{}", r.stderr);
    assert_eq!(r.trials[0].1, "completed", "{}", r.stderr);
    // The trial says which drives it ran on and what they held.
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(r.trials[0].0.join("trial.json")).unwrap())
            .unwrap();
    assert_eq!(
        meta["commissioning"]["node"][0]["identity"]["serial_number"], 1,
        "{meta:#}"
    );
    assert_eq!(
        meta["commissioning"]["commissioned_at"],
        record.commissioned_at.as_str()
    );

    // Drives that kept nothing: refused by the first stored value read (the start-up's checks
    // write nothing: firmware-bridge's unit test); the summary line says why.
    rig.restart_plant(&[]).unwrap();
    let r = idle(&rig, &map);
    assert!(r.trials.is_empty(), "{}", r.stderr);
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    assert!(
        r.stderr
            .contains("tbm: no trial was run: start-up of node drive_a failed: max torque"),
        "{}",
        r.stderr
    );
    assert!(
        r.stderr.contains(
            "max torque (0x6072:0): the commissioning record says 800, the drive holds 1000"
        ),
        "{}",
        r.stderr
    );

    // A map whose limit differs from what was commissioned: refused before the bus is touched.
    let changed =
        DEFAULT_TOML.replacen("max_torque_permille = 800", "max_torque_permille = 700", 1);
    let changed_map = write_file(&rig.out, "machine.toml", &changed);
    let r = idle(&rig, &changed_map);
    assert!(!r.success, "{}", r.stderr);
    assert!(
        r.stderr
            .contains("the commissioning record says 800, the bus map and limits now give 700"),
        "{}",
        r.stderr
    );
    let _ = std::fs::remove_dir_all(&store);
}
