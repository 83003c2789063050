//! Our master against a slave we did not write ("Ready for the real machine", point 6): the sensor
//! node is python-canopen's `LocalNode` serving the sensor's EDS through `tbm bus gateway`
//! (`tests/interop/python_canopen_sensor.py`); the drives and the instrument are `tbm-sim`'s,
//! whose own sensor is moved out of the way (node 33, unknown to the controller's map). Shown:
//! - `tbm bus scan` reads node 3 over SDO, expedited (device type, error register) and segmented
//!   (its name from the EDS);
//! - `tbm run` brings it up (0x1017 written and read back, NMT start), consumes its heartbeat and
//!   takes its TPDOs as the sample's gauges and angles: an idle trial completes untripped;
//! - when that node stops, the controller trips on its heartbeat.
//!
//! Skips with one line where python-canopen is missing; `.ci/run` installs it and makes a missing
//! module an error (`TBM_REQUIRE_INTEROP`).

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use firmware_bridge::busmap::{BusMap, DEFAULT_TOML};
use system_tests::{KillOnDrop, Rig, patience, python_module, spawn_gateway, write_file};

const SENSOR_ID: u8 = 3;
/// Where the plant's own sensor goes: a node id the controller's map does not know.
const PLANT_SENSOR_ID: u8 = 33;
const ANGLE_S_DEG: f64 = -53.5;

/// The plant, with its sensor moved to node 33, and a gateway to its bus.
fn rig(test: &str) -> (Rig, KillOnDrop, u16) {
    let map = DEFAULT_TOML.replacen(
        "name = \"sensor\"\nid = 3\n",
        &format!("name = \"sensor\"\nid = {PLANT_SENSOR_ID}\n"),
        1,
    );
    assert_ne!(map, DEFAULT_TOML, "the sensor section moved");
    let dir = std::env::temp_dir().join(format!("tbm-foreign-{}-{test}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = write_file(&dir, "plant.toml", &map);
    // The gateway serves virtual buses: this test runs on one of its own even in the VM suite.
    let rig = Rig::start_private_bus(test, &["--busmap", &path]).unwrap();
    let (gw, port) = spawn_gateway(&rig.root, &rig.bus).unwrap();
    (rig, gw, port)
}

/// The python sensor node on the gateway for `seconds`; returns once it is on the bus.
fn python_sensor(rig: &Rig, port: u16, seconds: f64) -> KillOnDrop {
    let map = BusMap::builtin();
    let position = map
        .signal("drive_a_position_deg")
        .expect("the built-in map has drive A's position");
    let tpdo = map
        .master_config(true)
        .unwrap()
        .tpdos
        .into_iter()
        .find(|p| p.cob_id == position.cob_id)
        .unwrap();
    let entries = tpdo.mapping.entries();
    // The script reads the position as the i32 after the 16-bit statusword.
    assert_eq!(
        (position.position, entries[0].bits, entries[1].bits),
        (1, 16, 32)
    );
    let scale = entries[1].scale;
    let cob = |role: &str| {
        map.signal(&format!("{role}_position_deg"))
            .map(|s| format!("{:#x}", s.cob_id))
            .unwrap()
    };
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/interop/python_canopen_sensor.py"
    );
    let eds = concat!(env!("CARGO_MANIFEST_DIR"), "/../sim-plant/eds/sensor.eds");
    let channel = rig.bus.strip_prefix("virtual:").unwrap();
    let mut py = Command::new("python3")
        .args([
            script,
            "127.0.0.1",
            &port.to_string(),
            channel,
            eds,
            &SENSOR_ID.to_string(),
            &cob("drive_a"),
            &cob("drive_b"),
            &scale.to_string(),
            &ANGLE_S_DEG.to_string(),
            &seconds.to_string(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = py.stdout.take().unwrap();
    let py = KillOnDrop(py);
    let mut line = String::new();
    BufReader::new(stdout).read_line(&mut line).unwrap();
    assert_eq!(
        line.trim(),
        "sensor up",
        "the python sensor did not come up"
    );
    py
}

fn skip() -> bool {
    if python_module("canopen") {
        return false;
    }
    eprintln!(
        "SKIPPED our master against python-canopen's LocalNode: python3 with canopen is not installed (pip install canopen)"
    );
    true
}

fn idle(rig: &Rig, seconds: f64) -> system_tests::RunResult {
    let file = write_file(
        &rig.out,
        "idle.toml",
        &format!("protocol = \"idle\"\nduration_s = {seconds}\n"),
    );
    rig.run_tbm(&[file.as_str(), "--subject", "foreign", "--paced"])
        .unwrap()
}

fn events(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("events.jsonl")).unwrap_or_default()
}

#[test]
fn our_master_runs_a_python_canopen_sensor_node() {
    if skip() {
        return;
    }
    let (rig, _gw, port) = rig("foreign");
    let _py = python_sensor(&rig, port, 60.0);

    // SDO against the foreign slave, before any master runs: expedited and segmented uploads.
    let out = rig
        .root
        .command("tbm")
        .unwrap()
        .args(["bus", "scan", "--bus", &rig.bus, "--json"])
        .output()
        .unwrap();
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!("{e}: {}", String::from_utf8_lossy(&out.stderr));
    });
    let node = report["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["id"] == SENSOR_ID)
        .unwrap_or_else(|| panic!("node 3 did not answer: {report:#}"))
        .clone();
    assert_eq!(node["role"], "sensor", "{node}");
    assert_eq!(
        node["device_type"].as_u64().unwrap() & 0xFFFF,
        404,
        "{node}"
    );
    assert_eq!(
        node["device_name"], "tbm-sim sensor node",
        "segmented upload: {node}"
    );
    assert_eq!(node["error_register"], 0, "{node}");
    assert!(node["problems"].as_array().unwrap().is_empty(), "{node}");

    // Start-up, heartbeat and PDOs: an idle trial on the foreign sensor's values.
    let r = idle(&rig, 3.0);
    assert!(r.success, "{}", r.stderr);
    assert_eq!(r.trials.len(), 1, "{}", r.stderr);
    let (dir, outcome) = &r.trials[0];
    assert_eq!(outcome, "completed", "{}", r.stderr);
    let s = analysis::trial::read_trial_dir(dir).unwrap();
    assert!(s.t_s.len() > 100, "{} rows", s.t_s.len());
    assert!(
        s.angle_s_deg.iter().all(|a| (a - ANGLE_S_DEG).abs() < 0.01),
        "phi_S is the python node's"
    );
    assert!(
        s.torque_a_nm.iter().all(|m| m.abs() < 0.01),
        "its gauges read 0"
    );
    assert!(!events(dir).contains("\"trip\""), "{}", events(dir));
}

#[test]
fn the_controller_trips_when_the_python_sensor_stops() {
    if skip() {
        return;
    }
    let (rig, _gw, port) = rig("foreignstop");
    // The node leaves the bus 10 s after it came up (the start-up takes some 4 s); the idle trial
    // would last 60 s.
    let py = python_sensor(&rig, port, 10.0);
    let started = Instant::now();
    let r = idle(&rig, 60.0);
    drop(py);
    assert!(!r.success, "{}", r.stderr);
    assert!(
        started.elapsed() < patience(Duration::from_secs(40)),
        "the run ended on the trip, not at its end"
    );
    assert_eq!(r.trials.len(), 1, "{}", r.stderr);
    let (dir, outcome) = &r.trials[0];
    assert!(outcome.starts_with("tripped"), "{outcome}\n{}", r.stderr);
    let ev = events(dir);
    // Its TPDOs stop with it (stale in the first cycle without them), its heartbeat with it.
    assert!(
        ev.contains("\"cause\":\"sensor_heartbeat_lost\"") || ev.contains("\"cause\":\"stale\""),
        "{ev}"
    );
}
