//! Every protocol file that ships (`protocols/examples/`) runs headless in lock-step on the
//! simulated plant as it is, with only the subject's values a protocol needs given on the command
//! line as README shows them (the ROM for cyclic flexion, B's target for the length set-up), and
//! completes ("The operator's whole procedure", point 10).

use protocols::examples::EXAMPLES;
use system_tests::Rig;

/// The command-line values each protocol needs from the subject.
fn subject_args(name: &str) -> &'static [&'static str] {
    match name {
        "cyclic_flexion" => &["--rom-flexion-deg=-20"],
        "length_setup" => &["--length-b-deg=108"],
        _ => &[],
    }
}

#[test]
fn every_shipped_protocol_runs_headless_and_completes() {
    let rig = Rig::start("examples", &[]).unwrap();
    for (name, _) in EXAMPLES {
        let file = format!(
            "{}/../protocols/examples/{name}.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let mut args = vec![file.as_str(), "--subject", "examples"];
        args.extend_from_slice(subject_args(name));
        let r = rig.run_tbm(&args).unwrap();
        assert!(r.success, "{name}: {}", r.stderr);
        assert_eq!(r.trials.len(), 1, "{name}: {}", r.stderr);
        assert_eq!(r.trials[0].1, "completed", "{name}: {}", r.stderr);
    }
}
