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
            // Where the branch has data at phi_TP and phi_TP + 5 deg (else empty, with a
            // remark that says so).
            match b["k_lin"].as_f64() {
                Some(k) => assert!(k > 0.0, "a passive spine resists: {b}"),
                None => assert!(
                    b["remark"]
                        .as_str()
                        .unwrap()
                        .contains("beyond the branch's data"),
                    "{b}"
                ),
            }
        } else {
            assert!(b["reason"].is_string(), "{b}");
        }
    }
    let accepted = branches
        .iter()
        .filter(|b| b["status"] == "accepted")
        .count();
    assert_eq!(
        accepted,
        branches.len(),
        "the simulated spine fits eq. (2) on every branch: {branches:?}"
    );
    for b in branches {
        assert!(
            !b["remark"].as_str().unwrap_or("").contains("iteration cap"),
            "every simulated branch converges: {b}"
        );
        assert!(b["r_raw_nm"].as_f64().unwrap() < 0.6, "{b}");
    }
    assert_eq!(j["subjects"][0]["subject"], "s07");
    for q in j["subjects"][0]["quantities"].as_array().unwrap() {
        let paired = &q["paired"];
        assert!(
            paired["p"].is_number() || paired["reason"].is_string(),
            "a test or the reason there is none: {q}"
        );
    }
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
        b["status"], "rejected",
        "a 20-row file ends inside its branch: {b}"
    );
    assert!(
        b["reason"].as_str().unwrap().contains("end of the record"),
        "{b}"
    );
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
    let header = analysis::trial::COLUMNS.join(",");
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

/// A marker file on its own clock (starting at `clock0_s`), with the sync edge at the trial's
/// sync-pulse time, the L4/5 centre fixed at `l45`, covering the trial from `from_s` on.
fn marker_csv(trial: &Path, clock0_s: f64, from_s: f64, l45: [f64; 2]) -> String {
    let events = std::fs::read_to_string(trial.join("events.jsonl")).unwrap();
    let sync_t = events
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .find(|v| v["event"] == "sync_pulse")
        .and_then(|v| v["t_s"].as_f64())
        .expect("the trial records its sync pulse");
    // Marker clock = trial clock + offset; the pulse is high for 0.1 s.
    let offset = clock0_s + 1.0 - sync_t;
    let mut out = String::from("t_s,sync,l45_x_m,l45_y_m\n");
    let mut t = clock0_s;
    while t < clock0_s + 60.0 {
        let trial_t = t - offset;
        let sync = (trial_t >= sync_t && trial_t < sync_t + 0.1) as u8;
        // Before `from_s` only the pulse is recorded, no marker positions.
        let (x, y) = if trial_t >= from_s {
            (l45[0].to_string(), l45[1].to_string())
        } else {
            (String::new(), String::new())
        };
        out.push_str(&format!("{t:.3},{sync},{x},{y}\n"));
        t += 0.01;
    }
    out
}

#[test]
fn markers_aligned_by_the_sync_pulse_give_the_joint_torque_by_eq_1() {
    let rig = Rig::start("analyzemk", &[]).unwrap();
    let trial = record_cyclic(&rig);
    let geometry = write_file(
        &rig.out,
        "machine.toml",
        "ab_m = 0.30\nbs_m = 0.55\nk_in_table_m = [-0.17, -0.06]\n",
    );
    let run = |markers: &str| {
        let file = write_file(&rig.out, "markers.csv", markers);
        json_of(&analyze(
            &rig.root,
            &[
                trial.as_os_str(),
                "--json".as_ref(),
                "--markers".as_ref(),
                file.as_ref(),
                "--geometry".as_ref(),
                geometry.as_ref(),
            ],
        ))
    };
    let plain = json_of(&analyze(&rig.root, &[trial.as_os_str(), "--json".as_ref()]));
    let k_lin = |j: &serde_json::Value, i: usize| j["trials"][0]["branches"][i]["k_lin"].as_f64();

    // L4/5 on axis A: eq. (1) gives M_A back, so the fits agree with the plain analysis.
    let at_a = run(&marker_csv(&trial, 5000.0, f64::NEG_INFINITY, [0.0, 0.0]));
    assert!(
        at_a["trials"][0]["torque"]
            .as_str()
            .unwrap()
            .starts_with("M_L4/5")
    );
    for i in 0..4 {
        let (a, b) = (k_lin(&plain, i), k_lin(&at_a, i));
        if let (Some(a), Some(b)) = (a, b) {
            assert!((a - b).abs() <= 1e-6 * a.abs(), "branch {i}: {a} vs {b}");
        } else {
            assert_eq!(a, b, "branch {i}");
        }
    }

    // L4/5 elsewhere: another lever arm, another characteristic.
    let off = run(&marker_csv(&trial, 5000.0, f64::NEG_INFINITY, [0.05, 0.0]));
    let (a, b) = (k_lin(&plain, 0).unwrap(), k_lin(&off, 0).unwrap());
    assert!((b / a - 1.0).abs() > 0.1, "{a} vs {b}");

    // Marker positions only from t = 5 s: the first branch lacks them and says so.
    let late = run(&marker_csv(&trial, 5000.0, 5.0, [0.0, 0.0]));
    let b0 = &late["trials"][0]["branches"][0];
    assert_eq!(b0["status"], "failed", "{b0}");
    assert!(b0["reason"].as_str().unwrap().contains("missing"), "{b0}");

    // A marker file without a sync edge is an error, not a silent misalignment.
    let file = write_file(
        &rig.out,
        "nosync.csv",
        "t_s,sync,l45_x_m,l45_y_m\n0,0,0,0\n1,0,0,0\n",
    );
    let out = analyze(
        &rig.root,
        &[
            trial.as_os_str(),
            "--markers".as_ref(),
            file.as_ref(),
            "--geometry".as_ref(),
            geometry.as_ref(),
        ],
    );
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("no rising edge of the sync pulse"),
        "{stderr}"
    );
}

#[test]
fn a_torque_ramp_trial_yields_its_flexion_branch_and_its_return() {
    let rig = Rig::start("analyze-ramp", &[]).unwrap();
    // No protocol file: the paper's torque ramp (sect. 2.5.12).
    let r = rig.run_tbm(&["--subject", "s08"]).unwrap();
    assert!(r.success, "tbm run failed:\n{}", r.stderr);
    let trial = r.trials[0].0.clone();
    let j = json_of(&analyze(&rig.root, &[trial.as_os_str(), "--json".as_ref()]));
    let branches = j["trials"][0]["branches"].as_array().unwrap();
    let kinds: Vec<&str> = branches
        .iter()
        .map(|b| b["branch"].as_str().unwrap())
        .collect();
    assert_eq!(kinds, ["flexion", "extension"], "{branches:?}");
    assert_eq!(branches[0]["status"], "accepted", "{branches:?}");
    // The release is fitted; whether R meets 0.6 N m depends on the plant's ringing (the plant
    // issue), so only a fit is asserted for it.
    assert!(branches[1]["c"].is_number(), "{branches:?}");
    assert!(branches[0]["k_tp_plus5"].as_f64().unwrap() > 0.0);
}

#[test]
fn a_cohort_is_analysed_from_a_subjects_file() {
    let rig = Rig::start("analyze-cohort", &[]).unwrap();
    let file = write_file(
        &rig.out,
        "cyclic.toml",
        "protocol = \"cyclic_flexion\"\nrepetitions = 2\n",
    );
    let trials: Vec<PathBuf> = ["s01", "s02", "s03", "s04"]
        .iter()
        .map(|s| {
            let note = format!("--note=first trial of {s}");
            let r = rig
                .run_tbm(&[&file, "--subject", s, "--rom-flexion-deg", "-25", &note])
                .unwrap();
            assert!(r.success, "tbm run failed:\n{}", r.stderr);
            r.trials[0].0.clone()
        })
        .collect();
    let subjects = write_file(
        &rig.out,
        "subjects.csv",
        "id,sex,age_years,height_m,mass_kg,group,notes\n\
         s01,f,34,1.68,61.5,,\n\
         s02,f,29,1.71,58,,\"a note, with a comma\"\n\
         s03,m,41,1.82,80,,\n\
         s04,m,38,1.77,,pilot,\n",
    );
    let csv = rig.out.join("cohort.csv");
    let mut args: Vec<&std::ffi::OsStr> = trials.iter().map(|t| t.as_os_str()).collect();
    args.extend([
        "--subjects".as_ref(),
        subjects.as_ref(),
        "--csv".as_ref(),
        csv.as_os_str(),
        "--json".as_ref(),
    ]);
    let j = json_of(&analyze(&rig.root, &args));
    let c = &j["comparisons"][0];
    assert_eq!(
        (c["a"].as_str(), c["b"].as_str()),
        (Some("female"), Some("male")),
        "{c}"
    );
    assert_eq!(c["basis"], "per-subject medians");
    let within = j["within_groups"].as_array().unwrap();
    assert_eq!(within.len(), 2);
    for g in within {
        assert_eq!(g["subjects"], 2, "{g}");
        assert!(
            g["rows"]
                .as_array()
                .unwrap()
                .iter()
                .all(|r| r["test"].is_object()
                    || r["test"]["reason"].is_string()
                    || r["test"].is_string()),
            "{g}"
        );
    }
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        &header[..7],
        [
            "trial",
            "subject",
            "sex",
            "age_years",
            "height_m",
            "mass_kg",
            "group"
        ]
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 4 * 4, "a row per branch");
    assert!(
        rows.iter()
            .filter(|r| r.contains(",s04,male,38,1.77,,pilot,M_A,phi,"))
            .count()
            == 4,
        "{text}"
    );

    // The operator's note of each trial (tbm run --note) is in its report.
    assert_eq!(
        j["trials"][0]["operator_note"], "first trial of s01",
        "{}",
        j["trials"][0]
    );

    // Without --subjects, the subjects file beside the trials; grouped by its group column.
    let beside = trials[0].parent().unwrap();
    write_file(
        beside,
        "subjects.csv",
        "id,sex,age_years,height_m,mass_kg,group,notes\n\
         s01,f,,,,patients,\n\
         s02,m,,,,controls,\n\
         s03,m,,,,patients,\n\
         s04,f,,,,controls,\n",
    );
    let mut args: Vec<&std::ffi::OsStr> = trials.iter().map(|t| t.as_os_str()).collect();
    args.extend(["--group-by", "group", "--json"].map(std::ffi::OsStr::new));
    let out = analyze(&rig.root, &args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(err.contains("subjects from"), "{err}");
    let j = json_of(&out);
    let c = &j["comparisons"][0];
    assert_eq!(
        (c["a"].as_str(), c["b"].as_str()),
        (Some("patients"), Some("controls")),
        "{c}"
    );

    // A bad subjects file is refused with its line, and nothing is written.
    let bad = write_file(&rig.out, "bad.csv", "id,sex\ns01,x\n");
    let out = analyze(
        &rig.root,
        &[trials[0].as_os_str(), "--subjects".as_ref(), bad.as_ref()],
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("line 2, sex"), "{err}");
}
