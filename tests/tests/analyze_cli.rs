//! `tbm analyze` on a cyclic trial recorded against the simulated plant (`tbm-sim`, lock-step),
//! and on damaged copies of it: every branch gets a fit or a reason, and only unreadable input
//! makes the exit code non-zero.

use std::path::{Path, PathBuf};
use std::process::Output;

use system_tests::{IpcRoot, Rig, write_file};

fn record_cyclic(rig: &Rig) -> PathBuf {
    let file = write_file(
        &rig.out,
        "cyclic.toml",
        "protocol = \"cyclic_flexion\"\nrepetitions = 2\n",
    );
    let r = rig
        .run_tbm(&[&file, "--subject", "s07", "--rom-flexion-deg", "-25"])
        .unwrap();
    assert!(r.success, "tbm run failed:\n{}", r.stderr);
    assert_eq!(r.trials.len(), 1, "{}", r.stderr);
    r.trials[0].0.clone()
}

fn analyze(root: &IpcRoot, args: &[&std::ffi::OsStr]) -> Output {
    root.command("tbm")
        .unwrap()
        .arg("analyze")
        .args(args)
        .output()
        .unwrap()
}

fn json_of(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "tbm analyze failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("--json prints JSON")
}

/// A copy of the trial folder with `samples.csv` rewritten by `edit`.
fn damaged_copy(src: &Path, dst: &Path, edit: impl FnOnce(String) -> String) -> PathBuf {
    std::fs::create_dir_all(dst).unwrap();
    for f in ["trial.json", "events.jsonl"] {
        std::fs::copy(src.join(f), dst.join(f)).unwrap();
    }
    let text = std::fs::read_to_string(src.join("samples.csv")).unwrap();
    std::fs::write(dst.join("samples.csv"), edit(text)).unwrap();
    dst.to_path_buf()
}

#[test]
fn a_recorded_cyclic_trial_is_analysed_through_the_cli() {
    let rig = Rig::start("analyze", &[]).unwrap();
    let trial = record_cyclic(&rig);
    let csv = rig.out.join("branches.csv");
    let plots = rig.out.join("plots");

    // The table.
    let out = analyze(&rig.root, &[trial.as_os_str()]);
    assert!(out.status.success());
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("subject s07"), "{table}");
    assert!(
        table.contains("M_A: machine torque"),
        "labelled as M_A: {table}"
    );
    assert!(
        table.contains("k_TP+15") && table.contains("phi_M0"),
        "{table}"
    );

    // JSON, CSV and plots.
    let out = analyze(
        &rig.root,
        &[
            trial.as_os_str(),
            "--json".as_ref(),
            "--csv".as_ref(),
            csv.as_os_str(),
            "--plots".as_ref(),
            plots.as_os_str(),
        ],
    );
    let j = json_of(&out);
    let branches = j["trials"][0]["branches"].as_array().unwrap();
    assert_eq!(branches.len(), 4, "two cycles, flexion and extension");
    for b in branches {
        let status = b["status"].as_str().unwrap();
        assert!(["accepted", "rejected", "failed"].contains(&status), "{b}");
        if status == "accepted" {
            assert!(b["r_nm"].as_f64().unwrap() < 0.6, "{b}");
            assert!(
                b["k_lin"].as_f64().unwrap() > 0.0,
                "a passive spine resists: {b}"
            );
        } else {
            assert!(b["reason"].is_string(), "{b}");
        }
    }
    let accepted = branches
        .iter()
        .filter(|b| b["status"] == "accepted")
        .count();
    assert!(
        accepted >= 3,
        "the simulated spine fits eq. (2): {branches:?}"
    );
    assert_eq!(j["subjects"][0]["subject"], "s07");
    assert!(
        j["trials"][0]["torque"]
            .as_str()
            .unwrap()
            .starts_with("M_A")
    );
    let csv_text = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(csv_text.lines().count(), 1 + 4, "{csv_text}");
    let name = trial.file_name().unwrap().to_string_lossy().into_owned();
    for suffix in ["characteristic", "time"] {
        let png = std::fs::read(plots.join(format!("{name}-{suffix}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        assert!(png.len() > 10_000, "a drawn plot, not an empty canvas");
        let svg = std::fs::read_to_string(plots.join(format!("{name}-{suffix}.svg"))).unwrap();
        assert!(svg.contains("<svg") && svg.contains("M_A"), "{suffix}.svg");
    }

    // Damaged copies: each trial says what is wrong, the exit code stays 0.
    let torn = damaged_copy(&trial, &rig.out.join("torn"), |mut t| {
        t.push_str("99.0,2,extension,1.");
        t
    });
    let nan = damaged_copy(&trial, &rig.out.join("nan"), |t| {
        let mut lines: Vec<String> = t.lines().map(String::from).collect();
        // The middle of the first flexion branch: its torque becomes NaN.
        let row = (1..lines.len())
            .filter(|&i| lines[i].split(',').nth(2) == Some("flexion"))
            .nth(60)
            .unwrap();
        let mut f: Vec<String> = lines[row].split(',').map(String::from).collect();
        f[3] = "NaN".into();
        lines[row] = f.join(",");
        lines.iter().map(|l| format!("{l}\n")).collect()
    });
    let short = damaged_copy(&trial, &rig.out.join("short"), |t| {
        t.lines().take(21).map(|l| format!("{l}\n")).collect()
    });
    let idle = damaged_copy(&trial, &rig.out.join("idle"), |t| {
        let mut lines = t.lines();
        let header = lines.next().unwrap().to_string();
        std::iter::once(header)
            .chain(lines.take(30).map(|l| {
                let mut f: Vec<&str> = l.split(',').collect();
                f[2] = "idle";
                f.join(",")
            }))
            .map(|l| format!("{l}\n"))
            .collect()
    });
    let out = analyze(
        &rig.root,
        &[
            torn.as_os_str(),
            nan.as_os_str(),
            short.as_os_str(),
            idle.as_os_str(),
            "--json".as_ref(),
        ],
    );
    let j = json_of(&out);
    let t = &j["trials"];
    let notes = |k: usize| t[k]["notes"].to_string();
    assert!(notes(0).contains("torn"), "{}", notes(0));
    assert_eq!(t[0]["branches"].as_array().unwrap().len(), 4);
    assert!(notes(1).contains("non-finite"), "{}", notes(1));
    let b = &t[1]["branches"][0];
    assert_eq!(b["status"], "failed", "{b}");
    assert!(b["reason"].as_str().unwrap().contains("missing"), "{b}");
    assert!(b["c"].is_null(), "no silent zero: {b}");
    let b = &t[2]["branches"][0];
    assert_eq!(
        b["status"], "failed",
        "a 20-row branch is shorter than the filter: {b}"
    );
    assert!(b["reason"].is_string());
    assert!(t[3]["branches"].as_array().unwrap().is_empty());
    assert!(
        notes(3).contains("no flexion or extension branches"),
        "{}",
        notes(3)
    );
}

#[test]
fn unreadable_input_is_a_clear_error_and_the_rest_is_still_reported() {
    let root = IpcRoot::new("analyze-bad");
    let good = root.path().join("good");
    std::fs::create_dir_all(&good).unwrap();
    let header = protocols::analysis::trial::COLUMNS.join(",");
    std::fs::write(
        good.join("samples.csv"),
        format!("{header}\n0.00,0,idle,0.1,0,-60,0,0,,armed\n"),
    )
    .unwrap();
    let garbled = root.path().join("garbled");
    std::fs::create_dir_all(&garbled).unwrap();
    std::fs::write(
        garbled.join("samples.csv"),
        format!("{header}\n0.00,1,flexion,abc,0,-60,0,0,,armed\n"),
    )
    .unwrap();
    let missing = root.path().join("missing");

    let out = analyze(
        &root,
        &[good.as_os_str(), garbled.as_os_str(), missing.as_os_str()],
    );
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("garbled") && stderr.contains("line 2"),
        "{stderr}"
    );
    assert!(
        stderr.contains("missing") && stderr.contains("samples.csv"),
        "{stderr}"
    );
    assert!(
        stderr.contains("2 of 3 trial folder(s) could not be read"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("trial good"),
        "the readable trial is reported: {stdout}"
    );
    assert!(
        stdout.contains("subject unknown"),
        "no trial.json: {stdout}"
    );
}
