//! The runner on an in-process bus, lock-step, against a master in another thread: the plant
//! answers each SYNC with its TPDOs, and two runs give identical bus logs (frames and plant
//! time). The control channel over a Unix socket injects a fault at run time. The wall clock is
//! only a guard against a hang, never asserted on.

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use firmware_bridge::bus::inproc::InProcHub;
use firmware_bridge::bus::{AttachOptions, Bus, BusEvent};
use firmware_bridge::frame::CanFrame;
use firmware_bridge::log::LogWriter;
use sim_plant::faults::parse_spec;
use sim_plant::nodes::{MachineConfig, SimMachine};
use sim_plant::physics::PlantParams;
use sim_plant::runner::{Pacing, Runner, control};

const GUARD: Duration = Duration::from_secs(20);

#[derive(Clone, Default)]
struct SharedBuf(Arc<Mutex<Vec<u8>>>);

impl Write for SharedBuf {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0
            .lock()
            .map_err(|_| std::io::ErrorKind::Other)?
            .extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// Receive until `n` frames matching `want` arrived (or the guard expires); all frames seen.
fn collect(bus: &mut dyn Bus, n: usize, want: impl Fn(&CanFrame) -> bool) -> Vec<CanFrame> {
    let mut seen = vec![];
    let mut got = 0;
    while got < n {
        match bus.recv(GUARD).expect("recv") {
            Some(BusEvent::Frame(f)) => {
                if want(&f) {
                    got += 1;
                }
                seen.push(f);
            }
            Some(_) => {}
            None => panic!("the plant did not answer ({got} of {n})"),
        }
    }
    seen
}

/// One run: boot, NMT start, `syncs` SYNCs each answered by the 7 TPDOs; the plant's bus log.
fn run_once(name: &str, syncs: u64, socket: Option<&std::path::Path>) -> (String, Vec<CanFrame>) {
    let hub = InProcHub::named(name);
    let mut master = hub.attach(&AttachOptions::default());
    let mut plant_bus = hub.attach(&AttachOptions::default());
    let mut config = MachineConfig::new(PlantParams::default());
    config.faults = vec![
        parse_spec("garbage:count=5,at=3").unwrap(),
        parse_spec("gauge-drift:axis=a,nm_per_s=1,at=2").unwrap(),
    ];
    let machine = SimMachine::new(config).unwrap();
    let buf = SharedBuf::default();
    let out: Box<dyn Write + Send> = Box::new(buf.clone());
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let requests = socket.map(|p| control::serve(p).unwrap());
    let plant = std::thread::spawn(move || {
        let mut r = Runner::new(machine, &mut plant_bus, Pacing::LockStep)
            .with_log(LogWriter::new(out, "sim"));
        if let Some(rx) = requests {
            r = r.with_control(rx);
        }
        r.run(&stop2).unwrap()
    });
    // Boot-up of the four nodes.
    let mut seen = collect(&mut master, 4, |f| {
        f.std_id().is_some_and(|id| id & 0x780 == 0x700) && f.payload() == [0]
    });
    master
        .send(&CanFrame::std(0x000, &[0x01, 0x00]).unwrap())
        .unwrap();
    let sync = CanFrame::std(0x080, &[]).unwrap();
    for k in 0..syncs {
        if k == 5
            && let Some(p) = socket
        {
            let answer = control::request(p, "stale:node=sensor,tpdo=1,for=3").unwrap();
            assert!(answer.starts_with("ok"), "{answer}");
        }
        master.send(&sync).unwrap();
        // Drive A and B: 2 TPDOs each; sensor 2; instrument 1 (one fewer while stale).
        let expect = if socket.is_some() && (6..9).contains(&k) {
            6
        } else {
            7
        };
        seen.extend(collect(&mut master, expect, |f| {
            f.std_id().is_some_and(|id| (0x181..0x500).contains(&id))
        }));
    }
    stop.store(true, Ordering::Relaxed);
    let report = plant.join().unwrap();
    assert_eq!(report.syncs, syncs);
    let log = String::from_utf8(buf.0.lock().unwrap().clone()).unwrap();
    (log, seen)
}

#[test]
fn lockstep_runs_are_identical_and_answer_every_sync() {
    let (a, frames) = run_once("lockstep-a", 60, None);
    let (b, _) = run_once("lockstep-b", 60, None);
    assert_eq!(a, b, "two lock-step runs gave different bus logs");
    // Plant time: the 60th SYNC is logged at 59 periods = 1.18 s.
    assert!(a.contains("(1.180000) sim 080#"), "{}", &a[a.len() - 400..]);
    // Each SYNC was answered by drive A's TPDO1.
    assert_eq!(
        frames.iter().filter(|f| f.std_id() == Some(0x181)).count(),
        60
    );
    // The garbage burst is in the log.
    assert!(a.lines().count() > 60 * 8 + 5);
}

#[test]
fn control_channel_injects_at_run_time() {
    let dir = std::env::temp_dir().join(format!("tbm-sim-ctl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let sock = dir.join("control.sock");
    let (log, frames) = run_once("lockstep-ctl", 12, Some(&sock));
    // Three SYNCs without the sensor's TPDO1.
    let sensor = frames.iter().filter(|f| f.std_id() == Some(0x183)).count();
    assert_eq!(sensor, 12 - 3, "{log}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn realtime_runner_answers_syncs() {
    // Real-time pacing: exercised for function only (the wall clock is not asserted on).
    let hub = InProcHub::named("realtime-1");
    let mut master = hub.attach(&AttachOptions::default());
    let mut plant_bus = hub.attach(&AttachOptions::default());
    let machine = SimMachine::new(MachineConfig::new(PlantParams::default())).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let plant = std::thread::spawn(move || {
        Runner::new(
            machine,
            &mut plant_bus,
            Pacing::RealTime {
                tick: Duration::from_millis(5),
            },
        )
        .with_max_syncs(3)
        .run(&stop2)
        .unwrap()
    });
    collect(&mut master, 4, |f| f.payload() == [0]);
    master
        .send(&CanFrame::std(0x000, &[0x01, 0x00]).unwrap())
        .unwrap();
    for _ in 0..3 {
        master.send(&CanFrame::std(0x080, &[]).unwrap()).unwrap();
        collect(&mut master, 7, |f| {
            f.std_id().is_some_and(|id| (0x181..0x500).contains(&id))
        });
    }
    let report = plant.join().unwrap();
    stop.store(true, Ordering::Relaxed);
    assert_eq!(report.syncs, 3);
}

#[test]
fn lockstep_plant_notices_a_dead_master() {
    // The master configures the consumer (SDO 0x1016:1 = node 127, 100 ms), sends one heartbeat
    // and a SYNC, then falls silent: SYNC stops too. After the idle limit plant time runs on the
    // wall clock and drive A's consumer expires: EMCY 0x8130.
    let hub = InProcHub::named("lockstep-dead");
    let mut master = hub.attach(&AttachOptions::default());
    let mut plant_bus = hub.attach(&AttachOptions::default());
    let machine = SimMachine::new(MachineConfig::new(PlantParams::default())).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let plant = std::thread::spawn(move || {
        Runner::new(machine, &mut plant_bus, Pacing::LockStep)
            .with_lockstep_idle(Some(Duration::from_millis(100)))
            .run(&stop2)
            .unwrap()
    });
    collect(&mut master, 4, |f| f.payload() == [0]);
    let word = (127u32 << 16 | 100).to_le_bytes();
    let sdo = [0x23, 0x16, 0x10, 0x01, word[0], word[1], word[2], word[3]];
    master.send(&CanFrame::std(0x601, &sdo).unwrap()).unwrap();
    collect(&mut master, 1, |f| f.std_id() == Some(0x581));
    master
        .send(&CanFrame::std(0x77F, &[0x05]).unwrap())
        .unwrap();
    master.send(&CanFrame::std(0x080, &[]).unwrap()).unwrap();
    let seen = collect(&mut master, 1, |f| {
        f.std_id() == Some(0x081) && f.payload().starts_with(&[0x30, 0x81])
    });
    stop.store(true, Ordering::Relaxed);
    plant.join().unwrap();
    assert!(seen.iter().any(|f| f.std_id() == Some(0x081)));
}
