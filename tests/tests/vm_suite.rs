//! The VM suite (`tests/vm/run`) runs these system tests over a real kernel's `socketcan:vcan0`
//! inside a QEMU guest and checks candump's log against every trial's `bus.log`. It is a CI stage
//! of its own (`.ci/run`); here it runs only when asked (`TBM_VM_SUITE=1`), and otherwise says
//! that it was skipped and how to run it.

use std::{io::Write as _, path::Path, process::Command};

#[test]
fn the_vm_suite_over_a_real_kernels_vcan() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("vm/run");
    if std::env::var_os("TBM_VM_SUITE").is_none() {
        let qemu = Command::new("qemu-system-x86_64")
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success());
        let why = if qemu {
            "not asked for (TBM_VM_SUITE unset)"
        } else {
            "qemu-system-x86_64 is not installed"
        };
        // To the stderr handle: the harness shows it even for a passing test.
        let _ = writeln!(
            std::io::stderr().lock(),
            "SKIPPED VM suite (SocketCAN system tests on a real kernel's vcan0): {why}; run it with \
             `bash {}` (needs qemu-system-x86 busybox-static can-utils; CI runs it)",
            script.display()
        );
        return;
    }
    let status = Command::new("bash").arg(&script).status().unwrap();
    assert!(status.success(), "{} failed", script.display());
}
