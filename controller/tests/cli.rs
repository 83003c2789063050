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
