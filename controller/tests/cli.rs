//! The `tbm` binary's command line: it starts, names its subcommands, and refuses bad input with
//! a reason and a non-zero exit.

use std::process::Command;

fn tbm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tbm"))
}

#[test]
fn help_lists_the_subcommands() {
    let out = tbm().arg("--help").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for word in ["bus", "bench"] {
        assert!(text.contains(word), "--help lacks {word}: {text}");
    }
}

#[test]
fn a_bad_bus_url_is_refused_with_a_reason() {
    let out = tbm()
        .args(["bus", "dump", "--bus", "tcp:nowhere", "--count", "1"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("unknown bus scheme"), "{err}");
}

#[test]
fn the_gateway_refuses_a_non_loopback_address() {
    let out = tbm()
        .args([
            "bus",
            "gateway",
            "--bus",
            "virtual:x",
            "--listen",
            "0.0.0.0:29536",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("loopback only"));
}

#[test]
fn lockstep_and_paced_are_refused_on_an_interface_that_is_not_virtual() {
    // No such interface: it cannot be shown to be a vcan, so it counts as the machine, which
    // runs in real time only (its overrun and staleness bounds cannot be switched off).
    for flag in ["--lockstep", "--paced"] {
        let out = tbm()
            .args([
                "run",
                "--bus",
                "socketcan:nosuchcan9",
                flag,
                "--subject",
                "x",
            ])
            .output()
            .unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(&format!("{flag} is for the simulated plant")),
            "{err}"
        );
    }
}

#[test]
fn a_bus_log_that_is_not_on_the_reference_bus_disagrees() {
    let dir = std::env::temp_dir().join(format!("tbm-cli-compare-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let reference = dir.join("candump.log");
    let good = dir.join("good.log");
    let bad = dir.join("bad.log");
    std::fs::write(
        &reference,
        "(1.000000) vcan0 080#\n(1.000100) vcan0 181#0102\n(1.000200) vcan0 201#03\n",
    )
    .unwrap();
    std::fs::write(
        &good,
        "(1.000100) vcan0 181#0102\n(1.000200) vcan0 201#03\n",
    )
    .unwrap();
    std::fs::write(&bad, "(1.000100) vcan0 181#0102\n(1.000200) vcan0 201#04\n").unwrap();
    let run = |log: &std::path::Path| {
        tbm()
            .args(["bus", "compare"])
            .arg(&reference)
            .arg(log)
            .output()
            .unwrap()
    };
    let ok = run(&good);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let out = run(&bad);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("DISAGREES") && err.contains("201#04"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `tbm bench loop --paced` runs and prints its numbers; the paced loop is never faster than 50
/// cycles per second of wall time (it sleeps to each deadline: an upper bound, not a latency).
#[test]
fn the_paced_loop_bench_prints_a_rate_of_at_most_50_per_second() {
    let root = std::env::temp_dir().join(format!("tbm-cli-pace-{}", std::process::id()));
    let out = tbm()
        .args(["bench", "loop", "--paced", "--seconds", "1"])
        .env("TBM_IPC_ROOT", &root)
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&root);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    let rate: f64 = text
        .lines()
        .find_map(|l| l.trim().strip_prefix("rate "))
        .and_then(|r| r.split_whitespace().next())
        .and_then(|r| r.parse().ok())
        .unwrap_or_else(|| panic!("no rate in:\n{text}"));
    assert!(rate > 0.0 && rate <= 50.5, "rate {rate}\n{text}");
    assert!(text.contains("between decisions"), "{text}");
}

/// `tbm doctor` on whatever host this is: one line per check, each problem with its fix, and
/// exit status 1 exactly when something is MISSING (this development VM lacks PREEMPT_RT and
/// SocketCAN; a machine set up as the README says passes).
#[test]
fn the_doctor_reports_every_check_and_fails_on_what_is_missing() {
    let out = tbm()
        .args(["doctor", "--gap-seconds", "0.2"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    let checks: Vec<&str> = text.lines().filter(|l| l.starts_with("  [")).collect();
    assert_eq!(checks.len(), controller::doctor::Check::ALL.len(), "{text}");
    for c in controller::doctor::Check::ALL {
        assert!(
            checks.iter().any(|l| l.contains(c.name())),
            "{} not reported:\n{text}",
            c.name()
        );
    }
    let missing = checks.iter().filter(|l| l.contains("[MISSING]")).count();
    let fixes = text.lines().filter(|l| l.contains(" fix: ")).count();
    let problems = checks.iter().filter(|l| !l.contains("[     ok]")).count();
    assert_eq!(fixes, problems, "every problem says what to do:\n{text}");
    assert_eq!(out.status.success(), missing == 0, "{text}\n{err}");
    if missing > 0 {
        assert!(
            err.contains(&format!("{missing} of 8 checks MISSING")),
            "{err}"
        );
    }
    // A bus that is not SocketCAN is refused with a reason.
    let out = tbm()
        .args(["doctor", "--bus", "virtual:x", "--gap-seconds", "0"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("checks a SocketCAN interface"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
