//! A machine whose node ids differ from the built-in map is driven by giving both sides the same
//! `--busmap` (issue 18, point 1): `tbm-sim` as its own process and `tbm run`, lock-step over the
//! bus. The trial records the map it ran with; a map that breaks a rule is refused by both
//! programs in the same words.

use firmware_bridge::busmap::DEFAULT_TOML;
use firmware_bridge::log::read_log;
use system_tests::{IpcRoot, Rig, write_file};

/// The built-in map with the nodes renumbered: drive A 11, drive B 12, sensor 13, instrument 14.
fn renumbered() -> String {
    let mut text = DEFAULT_TOML.to_string();
    for (from, to) in [
        (
            "name = \"drive_a\"\nid = 1\n",
            "name = \"drive_a\"\nid = 11\n",
        ),
        (
            "name = \"drive_b\"\nid = 2\n",
            "name = \"drive_b\"\nid = 12\n",
        ),
        (
            "name = \"sensor\"\nid = 3\n",
            "name = \"sensor\"\nid = 13\n",
        ),
        (
            "name = \"instrument\"\nid = 10\n",
            "name = \"instrument\"\nid = 14\n",
        ),
    ] {
        assert!(text.contains(from), "the built-in map has {from:?}");
        text = text.replacen(from, to, 1);
    }
    text
}

#[test]
fn a_trial_runs_on_node_ids_other_than_the_defaults() {
    let dir = std::env::temp_dir().join(format!("tbm-busmap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let map = dir.join("renumbered.toml");
    std::fs::write(&map, renumbered()).unwrap();
    let map_arg = map.to_str().unwrap();
    let rig = Rig::start("busmap", &["--busmap", map_arg]).unwrap();
    let protocol = write_file(
        &rig.out,
        "hold.toml",
        "protocol = \"static_hold\"\nrepetitions = 1\nhold_s = 1.0\nrest_s = 0.5\n",
    );
    let r = rig
        .run_tbm(&[protocol.as_str(), "--subject", "s01", "--busmap", map_arg])
        .unwrap();
    assert!(r.success, "tbm run failed:\n{}", r.stderr);
    let (trial, outcome) = r.trials.last().expect("a trial").clone();
    assert_eq!(outcome, "completed", "{}", r.stderr);

    // trial.json says which map: the renumbered nodes.
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(trial.join("trial.json")).unwrap()).unwrap();
    let ids: Vec<(String, u64)> = meta["busmap"]["node"]
        .as_array()
        .unwrap_or_else(|| panic!("trial.json records the bus map: {meta}"))
        .iter()
        .map(|n| {
            (
                n["name"].as_str().unwrap().to_string(),
                n["id"].as_u64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        ids,
        [
            ("drive_a".to_string(), 11),
            ("drive_b".to_string(), 12),
            ("sensor".to_string(), 13),
            ("instrument".to_string(), 14)
        ]
    );

    // The bus carried the renumbered nodes' PDOs (TPDO1 0x180 + id, RPDO1 0x200 + id) and
    // nothing of the default ids'.
    let log = std::fs::read(trial.join("bus.log")).unwrap();
    let (frames, _) = read_log(&log[..]).unwrap();
    let ids: Vec<u16> = frames.iter().filter_map(|f| f.frame.std_id()).collect();
    for id in [0x18B, 0x18C, 0x18D, 0x20B, 0x20C] {
        assert!(ids.contains(&id), "no frame with COB-ID {id:#x} in bus.log");
    }
    for id in [0x181, 0x182, 0x183, 0x201, 0x202] {
        assert!(!ids.contains(&id), "a default-map frame {id:#x} in bus.log");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_map_that_breaks_a_rule_is_refused_by_both_in_the_same_words() {
    let root = IpcRoot::new("busmap-bad");
    let bad = root.path().join("bad.toml");
    std::fs::write(
        &bad,
        DEFAULT_TOML.replacen(
            "name = \"drive_b\"\nid = 2\n",
            "name = \"drive_b\"\nid = 1\n",
            1,
        ),
    )
    .unwrap();
    let bad_arg = bad.to_str().unwrap();
    let refusal = |out: std::process::Output| {
        assert!(!out.status.success());
        let text = String::from_utf8_lossy(&out.stderr).to_string();
        text.lines()
            .find(|l| l.contains("bad.toml"))
            .unwrap_or_else(|| panic!("no line names the file: {text}"))
            .split_once("bad.toml")
            .map(|(_, rest)| rest.trim().to_string())
            .unwrap()
    };
    let tbm = refusal(
        root.command("tbm")
            .unwrap()
            .args(["run", "--lockstep", "--busmap", bad_arg])
            .output()
            .unwrap(),
    );
    let sim = refusal(
        root.command("tbm-sim")
            .unwrap()
            .args(["run", "--bus", "virtual:busmapbad", "--busmap", bad_arg])
            .output()
            .unwrap(),
    );
    assert_eq!(tbm, sim);
    assert!(tbm.contains("bus map"), "{tbm}");
    let missing = refusal(
        root.command("tbm")
            .unwrap()
            .args(["run", "--lockstep", "--busmap"])
            .arg(root.path().join("missing").join("bad.toml"))
            .output()
            .unwrap(),
    );
    assert!(missing.contains("No such file"), "{missing}");
}

/// `tbm bus scan --json` against `rig`'s plant with `busmap` (built in: `None`): exit status and
/// the report.
fn scan(rig: &Rig, busmap: Option<&str>) -> (bool, serde_json::Value) {
    let mut c = rig.root.command("tbm").unwrap();
    c.args(["bus", "scan", "--bus", &rig.bus, "--json"]);
    if let Some(m) = busmap {
        c.args(["--busmap", m]);
    }
    let out = c.output().unwrap();
    let report = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "{e}: {}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (out.status.success(), report)
}

/// The scan finds the plant's four nodes with their CiA profiles and names before any master
/// has started them (their heartbeats still off), and against a map that moved drive A to 11
/// it names both differences: node 1 unknown to the map, node 11 silent.
#[test]
fn a_scan_lists_the_nodes_against_the_bus_map() {
    let rig = Rig::start("busscan", &[]).unwrap();
    let (ok, r) = scan(&rig, None);
    assert!(ok, "{r:#}");
    let nodes = r["nodes"].as_array().unwrap();
    let ids: Vec<u64> = nodes.iter().map(|n| n["id"].as_u64().unwrap()).collect();
    assert_eq!(ids, [1, 2, 3, 10]);
    for (n, role, profile) in [
        (&nodes[0], "drive_a", 402),
        (&nodes[1], "drive_b", 402),
        (&nodes[2], "sensor", 404),
    ] {
        assert_eq!(n["role"], role, "{n}");
        assert_eq!(n["device_type"].as_u64().unwrap() & 0xFFFF, profile, "{n}");
        assert!(
            n["device_name"].as_str().unwrap().starts_with("tbm-sim"),
            "{n}"
        );
        assert_eq!(n["error_register"], 0, "{n}");
        assert!(n["problems"].as_array().unwrap().is_empty(), "{n}");
    }

    let dir = std::env::temp_dir().join(format!("tbm-busscan-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let moved = dir.join("moved.toml");
    std::fs::write(
        &moved,
        DEFAULT_TOML.replacen(
            "name = \"drive_a\"\nid = 1\n",
            "name = \"drive_a\"\nid = 11\n",
            1,
        ),
    )
    .unwrap();
    let (ok, r) = scan(&rig, moved.to_str());
    assert!(!ok, "a bus other than the map is an error: {r:#}");
    let node = |id: u64| {
        r["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|n| n["id"] == id)
            .unwrap_or_else(|| panic!("node {id} in {r:#}"))
            .clone()
    };
    assert!(node(1)["role"].is_null());
    assert!(
        node(1)["problems"][0]
            .as_str()
            .unwrap()
            .contains("names no node 1")
    );
    assert!(
        node(11)["problems"][0]
            .as_str()
            .unwrap()
            .contains("does not answer")
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The built-in map with drive A's identity required to be `product_code` (vendor 0, as the
/// emulated drives report).
fn with_identity(product_code: u32) -> String {
    let at = "[node.drive]\nmode = \"csp\"";
    assert!(DEFAULT_TOML.contains(at));
    DEFAULT_TOML.replacen(
        at,
        &format!("[node.identity]\nvendor_id = 0\nproduct_code = {product_code:#x}\n\n{at}"),
        1,
    )
}

/// A drive other than the one the map names is refused at start-up, before anything is written
/// to it, with the difference in the operator's view; the right one starts.
#[test]
fn a_drive_of_another_identity_is_refused() {
    let dir = std::env::temp_dir().join(format!("tbm-identity-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rig = Rig::start("identity", &[]).unwrap();
    let protocol = write_file(
        &rig.out,
        "hold.toml",
        "protocol = \"static_hold\"\nrepetitions = 1\nhold_s = 0.5\nrest_s = 0.5\n",
    );
    let run = |product: u32| {
        let map = dir.join(format!("identity-{product:x}.toml"));
        std::fs::write(&map, with_identity(product)).unwrap();
        rig.run_tbm(&[
            protocol.as_str(),
            "--subject",
            "s01",
            "--busmap",
            map.to_str().unwrap(),
            "--start-timeout-s",
            "10",
        ])
        .unwrap()
    };
    let r = run(0x999);
    assert!(!r.success, "{}", r.stderr);
    assert!(
        r.stderr.contains(
            "product code (0x1018:2): the bus map expects 0x00000999, the node reports 0x00000402"
        ),
        "{}",
        r.stderr
    );
    assert!(
        r.trials.is_empty(),
        "no trial on another drive: {:?}",
        r.trials
    );
    let r = run(0x402);
    assert!(r.success, "{}", r.stderr);
    assert_eq!(r.trials.last().map(|t| t.1.as_str()), Some("completed"));
    let _ = std::fs::remove_dir_all(&dir);
}
