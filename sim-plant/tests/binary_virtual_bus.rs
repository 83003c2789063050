//! The real `tbm-sim` binary on the shared-memory virtual bus, driven from this test as a master
//! would: boot-up, NMT start, SYNCs answered by TPDOs, an SDO read, a fault through the control
//! socket (`tbm-sim fault`), a fault from the command line. Lock-step; the wall clock is only a
//! guard against a hang.

use std::process::{Child, Command, Stdio};
use std::time::Duration;

use firmware_bridge::bus::{self, AttachOptions, Bus, BusEvent};
use firmware_bridge::frame::CanFrame;

const GUARD: Duration = Duration::from_secs(20);

struct Kill(Child);

impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn wait_for(bus: &mut dyn Bus, want: impl Fn(&CanFrame) -> bool) -> CanFrame {
    wait_seeing(bus, want, &mut vec![])
}

fn wait_seeing(
    bus: &mut dyn Bus,
    want: impl Fn(&CanFrame) -> bool,
    seen: &mut Vec<CanFrame>,
) -> CanFrame {
    loop {
        match bus.recv(GUARD).expect("recv") {
            Some(BusEvent::Frame(f)) => {
                seen.push(f);
                if want(&f) {
                    return f;
                }
            }
            Some(_) => {}
            None => panic!("tbm-sim did not answer"),
        }
    }
}

#[test]
fn tbm_sim_on_a_virtual_bus() {
    let root = std::env::temp_dir().join(format!("tbm-sim-bin-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let sock = root.join("control.sock");
    let name = format!("sim{}", std::process::id() % 100_000);
    let url = format!("virtual:{name}");
    let mut master = bus::open(
        &url,
        &AttachOptions {
            ipc_root: Some(root.clone()),
            ..Default::default()
        },
    )
    .expect("attach");
    let exe = env!("CARGO_BIN_EXE_tbm-sim");
    let child = Command::new(exe)
        .args(["run", "--bus", &url, "--lockstep", "--cycles", "40"])
        .args(["--fault", "estop:at=10"])
        .arg("--control")
        .arg(&sock)
        .env("TBM_IPC_ROOT", &root)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn tbm-sim");
    let mut child = Kill(child);
    // Boot-up of drive A, then of the instrument (the last node).
    wait_for(master.as_mut(), |f| {
        f.std_id() == Some(0x701) && f.payload() == [0]
    });
    wait_for(master.as_mut(), |f| {
        f.std_id() == Some(0x70A) && f.payload() == [0]
    });
    // SDO: device type of drive B.
    master
        .send(&CanFrame::std(0x602, &[0x40, 0x00, 0x10, 0, 0, 0, 0, 0]).unwrap())
        .unwrap();
    let r = wait_for(master.as_mut(), |f| f.std_id() == Some(0x582));
    assert_eq!(
        r.payload(),
        [0x43, 0x00, 0x10, 0x00, 0x92, 0x01, 0x02, 0x00]
    );
    master
        .send(&CanFrame::std(0x000, &[0x01, 0x00]).unwrap())
        .unwrap();
    let sync = CanFrame::std(0x080, &[]).unwrap();
    let mut estop = vec![];
    let mut drive_b_tpdo1 = vec![];
    for k in 1..=40u32 {
        if k == 20 {
            let out = Command::new(exe)
                .args(["fault", "silence:node=drive_b"])
                .arg("--control")
                .arg(&sock)
                .output()
                .expect("tbm-sim fault");
            let answer = String::from_utf8_lossy(&out.stdout);
            assert!(out.status.success() && answer.starts_with("ok"), "{answer}");
        }
        master.send(&sync).unwrap();
        // The sensor's TPDO2 (angle S, e-stop, status) closes each cycle's answer.
        let mut seen = vec![];
        let f = wait_seeing(master.as_mut(), |f| f.std_id() == Some(0x283), &mut seen);
        estop.push(f.payload()[2] & 1);
        drive_b_tpdo1.push(seen.iter().any(|f| f.std_id() == Some(0x182)));
    }
    assert!(
        drive_b_tpdo1[..19].iter().all(|x| *x),
        "drive B talks until cycle 20"
    );
    assert!(!drive_b_tpdo1[19..].iter().any(|x| *x), "then it is silent");
    assert_eq!(estop[..9], [0; 9], "released before cycle 10");
    assert!(
        estop[9..].iter().all(|e| *e == 1),
        "pressed from cycle 10: {estop:?}"
    );
    let status = child.0.wait().expect("tbm-sim exits after 40 SYNCs");
    assert!(status.success());
    drop(master);
    let _ = std::fs::remove_dir_all(&root);
}
