//! The bus fails under a running protocol ("Stop means stopped", point 5): sends fail as on a
//! bus-off controller or a downed interface. The loop never ends on the first error: it trips
//! (`bus_fault`) in the cycle, keeps trying to send the stop, and gives up only after a second
//! of failing cycles. Each test shows from the plant that the drive left operation enabled.
//!
//! The plant is the simulation in this process on a private virtual bus; the controller's end
//! of the bus is wrapped so that its sends fail from a chosen SYNC on.
#![cfg(feature = "embedded-plant")]

mod common;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use controller::control::Control;
use controller::executor::TrialOutcome;
use controller::rt::{CycleLoop, Timing};
use firmware_bridge::bus::{Bus, BusError, BusErrorKind, BusEvent, BusStats};
use firmware_bridge::busmap::BusMap;
use firmware_bridge::cia402::{PowerState, Statusword};
use firmware_bridge::frame::CanFrame;
use sim_plant::runner::{Pacing, Runner};

const SYNC: u16 = 0x080;
/// Drive A's TPDO1: its statusword first.
const DRIVE_A_TPDO1: u16 = 0x181;

/// The controller's end of the bus: from SYNC `from` on, `count` SYNCs' worth of sends fail
/// with `kind` (`u64::MAX`: for good). Receiving keeps working.
struct FailingBus {
    inner: Box<dyn Bus>,
    syncs: u64,
    from: u64,
    count: u64,
    kind: BusErrorKind,
    failed: u64,
    /// The last send was a SYNC that failed.
    retrying_sync: bool,
    /// Drive A's last statusword showed operation enabled.
    drive_a_enabled: bool,
    /// ... when the first send failed.
    enabled_at_failure: Option<bool>,
}

impl FailingBus {
    fn failing(&self) -> bool {
        self.syncs >= self.from && self.syncs - self.from < self.count
    }
}

impl Bus for FailingBus {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        let sync = frame.std_id() == Some(SYNC);
        // A SYNC tried again right after it failed is a retry (a full queue), not a new cycle.
        if sync && !self.retrying_sync {
            self.syncs += 1;
        }
        if self.failing() {
            self.failed += 1;
            self.retrying_sync = sync;
            self.enabled_at_failure.get_or_insert(self.drive_a_enabled);
            return Err(BusError::new(self.kind, "test", "injected failure"));
        }
        self.retrying_sync = false;
        self.inner.send(frame)
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<BusEvent>, BusError> {
        let event = self.inner.recv(timeout)?;
        if let Some(BusEvent::Frame(f)) = &event
            && f.std_id() == Some(DRIVE_A_TPDO1)
            && f.payload().len() >= 2
        {
            let sw = u16::from_le_bytes([f.payload()[0], f.payload()[1]]);
            self.drive_a_enabled = PowerState::from_statusword(Statusword::from_bits_retain(sw))
                == Some(PowerState::OperationEnabled);
        }
        Ok(event)
    }

    fn stats(&self) -> BusStats {
        self.inner.stats()
    }

    fn url(&self) -> &str {
        self.inner.url()
    }
}

/// What the plant's drive A did while the bus failed.
#[derive(Debug, Default)]
struct DriveA {
    /// Operation enabled when the failure began.
    enabled_at_failure: bool,
    /// Its power state when the run ended.
    end_state: Option<PowerState>,
    /// Its motor torque at the end, N m.
    end_torque_nm: f64,
}

/// Run a static hold under the controller while its sends fail from SYNC `from` for `count`
/// SYNCs; returns the loop's result, the trial's outcome and what drive A did.
fn run(
    test: &str,
    from: u64,
    count: u64,
    kind: BusErrorKind,
) -> (Result<(), BusError>, Option<TrialOutcome>, DriveA) {
    // A bus name of at most 15 characters, unique per test and process.
    let url = format!("virtual:bf{}{}", &test[..3], std::process::id() % 1_000_000);
    let out: PathBuf =
        std::env::temp_dir().join(format!("tbm-busfault-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let map = BusMap::builtin();
    let machine = common::default_machine();
    let mut plant_bus = common::attach(&url, "plant");
    let plant_stop = Arc::new(AtomicBool::new(false));
    let ps = plant_stop.clone();
    // Lock-step, and plant time on the wall clock when no SYNC comes: a drive that hears
    // nothing from the master for its consumer time (0x1016) reacts as a real one would.
    let plant = std::thread::spawn(move || {
        let mut runner = Runner::new(machine, plant_bus.as_mut(), Pacing::LockStep)
            .with_lockstep_idle(Some(Duration::from_millis(40)));
        let _ = runner.run(&ps);
        let m = runner.machine();
        (m.drive_a().app().state(), m.outputs().motor_torque_a_nm)
    });
    let inner = common::attach(&url, "tbm");
    let mut failing = FailingBus {
        inner,
        syncs: 0,
        from,
        count,
        kind,
        failed: 0,
        retrying_sync: false,
        drive_a_enabled: false,
        enabled_at_failure: None,
    };
    let timing = Timing::LockStep {
        guard: Duration::from_secs(2),
        paced: false,
    };
    let mut executor = common::static_hold_executor(&out, &url, timing, 20.0, "busfault");
    let mut control = Control::new(&map, true).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let l = CycleLoop {
        period: Duration::from_millis(20),
        timing,
    };
    let result = l
        .run(&mut failing, &mut control, &mut executor, &stop)
        .map(|_| ());
    let trials = executor.wait_for_trials().to_vec();
    // Give the plant a moment on its own (a drive's consumer time is 300 ms), then stop it.
    std::thread::sleep(Duration::from_millis(600));
    plant_stop.store(true, Ordering::Relaxed);
    let (state, torque_nm) = plant.join().unwrap();
    let drive = DriveA {
        enabled_at_failure: failing.enabled_at_failure == Some(true),
        end_state: Some(state),
        end_torque_nm: torque_nm,
    };
    let _ = std::fs::remove_dir_all(&out);
    (result, trials.first().map(|t| t.1.clone()), drive)
}

/// Sends fail for 10 SYNCs mid-hold, as a bus-off controller's would until it recovers: the loop
/// trips on the first failed send (`bus_fault`), goes on, and the quick stop reaches the drive
/// once the bus is back. The run ends tripped, not with an error.
#[test]
fn a_transient_bus_off_trips_and_the_stop_reaches_the_drive_afterwards() {
    let (result, outcome, drive) = run("transient", 150, 10, BusErrorKind::BusOff);
    assert!(result.is_ok(), "the loop ended: {result:?}");
    let outcome = outcome.expect("a trial");
    assert!(
        format!("{outcome}").contains("bus_fault"),
        "outcome: {outcome}"
    );
    assert!(drive.enabled_at_failure);
    assert!(
        drive.end_state.is_some_and(|s| !s.may_produce_torque()),
        "{drive:?}"
    );
    assert!(drive.end_torque_nm.abs() < 5.0, "{drive:?}");
}

/// Sends fail for good (the interface went down): the loop trips, tries to send the stop for a
/// second of cycles, then ends with the bus error. Nothing from the master reaches the drive any
/// more; its heartbeat consumer (0x1016) fires its abort-connection reaction and it stops by
/// itself. The trial is closed as tripped.
#[test]
fn a_bus_that_stays_down_ends_the_loop_after_a_second_and_the_drive_stops_itself() {
    let (result, outcome, drive) = run("permanent", 150, u64::MAX, BusErrorKind::BusOff);
    let e = result.expect_err("the loop gives up on a bus that stays down");
    assert_eq!(e.kind, BusErrorKind::BusOff);
    assert!(drive.enabled_at_failure);
    let outcome = outcome.expect("a trial");
    assert!(
        format!("{outcome}").contains("bus_fault"),
        "outcome: {outcome}"
    );
    assert!(
        drive.end_state.is_some_and(|s| !s.may_produce_torque()),
        "{drive:?}"
    );
    assert!(drive.end_torque_nm.abs() < 5.0, "{drive:?}");
}

/// A transmit queue that stays full through the cycle's retries (2 ms) is a fault like any
/// other.
#[test]
fn a_full_transmit_queue_trips() {
    let (result, outcome, drive) = run("txfull", 150, 5, BusErrorKind::TxQueueFull);
    assert!(result.is_ok(), "{result:?}");
    let outcome = outcome.expect("a trial");
    assert!(format!("{outcome}").contains("bus_fault"), "{outcome}");
    assert!(drive.enabled_at_failure);
    assert!(
        drive.end_state.is_some_and(|s| !s.may_produce_torque()),
        "{drive:?}"
    );
}
