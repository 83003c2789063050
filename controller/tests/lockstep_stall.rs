//! Lock-step promises that a slow plant never turns into a stale trip: a cycle waits for its
//! answers however long they take, up to the guard. Here the controller's own thread is the slow
//! one: once, right after a SYNC, its wait for the answers returns empty only after the guard has
//! passed (as a thread descheduled on a loaded machine, or a wake-up that came late), while the
//! plant's answers wait in the queue. The cycle must still take them: the trial completes, with
//! no cycle incomplete.
//!
//! The plant is the simulation in this process on a private virtual bus.
#![cfg(feature = "embedded-plant")]

mod common;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use controller::control::Control;
use controller::executor::TrialOutcome;
use controller::rt::{CycleLoop, Timing};
use firmware_bridge::bus::{Bus, BusError, BusEvent, BusStats};
use firmware_bridge::busmap::BusMap;
use firmware_bridge::frame::CanFrame;
use sim_plant::runner::{Pacing, Runner};

const SYNC: u16 = 0x080;
/// The loop's wall-clock guard per cycle in this test.
const GUARD: Duration = Duration::from_secs(1);

/// The controller's end of the bus: after the SYNC numbered `at`, the first wait for frames
/// sleeps past the guard and returns empty; the frames stay queued.
struct StallingBus {
    inner: Box<dyn Bus>,
    syncs: u64,
    at: u64,
    stalled: bool,
}

impl Bus for StallingBus {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        if frame.std_id() == Some(SYNC) {
            self.syncs += 1;
        }
        self.inner.send(frame)
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<BusEvent>, BusError> {
        if !self.stalled && self.syncs == self.at && !timeout.is_zero() {
            self.stalled = true;
            std::thread::sleep(GUARD + Duration::from_millis(50));
            return Ok(None);
        }
        self.inner.recv(timeout)
    }

    fn stats(&self) -> BusStats {
        self.inner.stats()
    }

    fn url(&self) -> &str {
        self.inner.url()
    }
}

/// A static hold with the stall at SYNC `at`: the trial's outcome, the loop's incomplete
/// cycles and whether the stall happened.
fn run(at: u64) -> (Option<TrialOutcome>, u64, bool) {
    let url = format!("virtual:ls{}", std::process::id() % 1_000_000);
    let out: PathBuf = std::env::temp_dir().join(format!("tbm-lsstall-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let map = BusMap::builtin();
    let machine = common::default_machine();
    let mut plant_bus = common::attach(&url, "plant");
    let plant_stop = Arc::new(AtomicBool::new(false));
    let ps = plant_stop.clone();
    let plant = std::thread::spawn(move || {
        let mut runner = Runner::new(machine, plant_bus.as_mut(), Pacing::LockStep);
        let _ = runner.run(&ps);
    });
    let inner = common::attach(&url, "tbm");
    let mut stalling = StallingBus {
        inner,
        syncs: 0,
        at,
        stalled: false,
    };
    let timing = Timing::LockStep {
        guard: GUARD,
        paced: false,
    };
    let mut executor = common::static_hold_executor(&out, &url, timing, 4.0, "stall");
    let mut control = Control::new(&map, true).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let l = CycleLoop {
        period: Duration::from_millis(20),
        timing,
    };
    let report = l
        .run(&mut stalling, &mut control, &mut executor, &stop)
        .expect("the loop ran");
    let trials = executor.wait_for_trials().to_vec();
    plant_stop.store(true, Ordering::Relaxed);
    plant.join().unwrap();
    let _ = std::fs::remove_dir_all(&out);
    (
        trials.first().map(|t| t.1.clone()),
        report.incomplete_cycles,
        stalling.stalled,
    )
}

#[test]
fn answers_queued_when_the_guard_runs_out_are_still_taken() {
    // SYNC 150: the drives are up and the hold is running.
    let (outcome, incomplete, stalled) = run(150);
    assert!(stalled, "the stall was never injected");
    let outcome = outcome.expect("a trial");
    assert!(
        matches!(outcome, TrialOutcome::Completed),
        "outcome: {outcome}"
    );
    assert_eq!(incomplete, 0, "cycles closed without their answers");
}
