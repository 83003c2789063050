//! What the bus did to the loop in a cycle: failed sends and receives and the CAN controller's
//! error frames, turned into one [`BusFault`] per cycle for the supervisor, and the point at
//! which a bus that stays broken ends the loop. Fed with errors and events; reads no clock.

use firmware_bridge::bus::{BusError, BusErrorKind, ControllerError};
use safety::BusFault;

/// Consecutive cycles with a failed send or receive before the loop gives up (1 s at 50 Hz):
/// until then every cycle tries again to send the stop.
pub const GIVE_UP_AFTER_CYCLES: u32 = 50;

/// The fault a failed send or receive means.
pub fn fault_of(error: &BusError) -> BusFault {
    match error.kind {
        BusErrorKind::BusOff => BusFault::BusOff,
        BusErrorKind::TxQueueFull => BusFault::TxQueueFull,
        BusErrorKind::PeerGone => BusFault::PeerGone,
        _ => BusFault::Io,
    }
}

/// The fault an error frame means, if it is one that trips (bus-off, error-passive); the others
/// (warnings, a lost arbitration, a missing ACK) are only logged.
pub fn fault_of_error_frame(error: ControllerError) -> Option<BusFault> {
    match error {
        ControllerError::BusOff => Some(BusFault::BusOff),
        ControllerError::ErrorPassive => Some(BusFault::ErrorPassive),
        _ => None,
    }
}

/// How bad a fault is, for keeping the worst of a cycle.
fn rank(fault: BusFault) -> u8 {
    match fault {
        BusFault::TxQueueFull => 0,
        BusFault::ErrorPassive => 1,
        BusFault::Io => 2,
        BusFault::PeerGone => 3,
        BusFault::BusOff => 4,
    }
}

/// The bus's health over the cycles.
#[derive(Debug, Default)]
pub struct BusWatch {
    /// The worst fault of the current cycle.
    cycle_fault: Option<BusFault>,
    /// A send or receive failed in the current cycle.
    cycle_failed: bool,
    /// Consecutive cycles in which a send or receive failed.
    failed_cycles: u32,
    /// The last failure (what the loop returns when it gives up).
    last_error: Option<BusError>,
    /// Failures not yet logged (the log names the first of a run of failing cycles).
    unlogged: bool,
    /// Sends and receives that failed, in all.
    failures: u64,
}

impl BusWatch {
    /// A send or receive failed.
    pub fn failed(&mut self, error: BusError) {
        self.note(fault_of(&error));
        self.cycle_failed = true;
        self.failures += 1;
        if self.last_error.as_ref() != Some(&error) {
            self.unlogged = true;
        }
        self.last_error = Some(error);
    }

    /// An error frame from the CAN controller.
    pub fn error_frame(&mut self, error: ControllerError) {
        if let Some(f) = fault_of_error_frame(error) {
            self.note(f);
        }
    }

    fn note(&mut self, fault: BusFault) {
        if self.cycle_fault.is_none_or(|f| rank(fault) > rank(f)) {
            self.cycle_fault = Some(fault);
        }
    }

    /// A failure the log has not named yet (named once per kind of failure).
    pub fn take_unlogged(&mut self) -> Option<&BusError> {
        if std::mem::take(&mut self.unlogged) {
            self.last_error.as_ref()
        } else {
            None
        }
    }

    /// Sends and receives that failed so far (to tell whether one call failed).
    pub fn failures(&self) -> u64 {
        self.failures
    }

    /// The worst fault of the cycle so far.
    pub fn cycle_fault(&self) -> Option<BusFault> {
        self.cycle_fault
    }

    /// End the cycle: its fault, for the supervisor.
    pub fn end_cycle(&mut self) -> Option<BusFault> {
        if std::mem::take(&mut self.cycle_failed) {
            self.failed_cycles = self.failed_cycles.saturating_add(1);
        } else {
            self.failed_cycles = 0;
        }
        self.cycle_fault.take()
    }

    /// The bus has failed in every one of the last [`GIVE_UP_AFTER_CYCLES`] cycles: the error
    /// to end the loop with.
    pub fn gave_up(&self) -> Option<&BusError> {
        if self.failed_cycles >= GIVE_UP_AFTER_CYCLES {
            self.last_error.as_ref()
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(kind: BusErrorKind) -> BusError {
        BusError::new(kind, "vcan0", "test")
    }

    #[test]
    fn the_worst_fault_of_a_cycle_is_reported_once() {
        let mut w = BusWatch::default();
        w.failed(err(BusErrorKind::TxQueueFull));
        w.error_frame(ControllerError::BusOff);
        w.failed(err(BusErrorKind::Io));
        assert_eq!(w.end_cycle(), Some(BusFault::BusOff));
        assert_eq!(w.end_cycle(), None, "a clean cycle");
    }

    #[test]
    fn warnings_do_not_count_error_passive_does() {
        let mut w = BusWatch::default();
        w.error_frame(ControllerError::ErrorWarning);
        w.error_frame(ControllerError::LostArbitration);
        assert_eq!(w.end_cycle(), None);
        w.error_frame(ControllerError::ErrorPassive);
        assert_eq!(w.end_cycle(), Some(BusFault::ErrorPassive));
        assert!(
            w.gave_up().is_none(),
            "error frames alone never end the loop"
        );
    }

    #[test]
    fn the_loop_gives_up_only_after_a_second_of_failing_cycles() {
        let mut w = BusWatch::default();
        for k in 1..=GIVE_UP_AFTER_CYCLES {
            assert!(w.gave_up().is_none(), "cycle {k}");
            w.failed(err(BusErrorKind::BusOff));
            w.end_cycle();
        }
        assert_eq!(w.gave_up().map(|e| e.kind), Some(BusErrorKind::BusOff));
        w.end_cycle(); // one clean cycle: the count restarts
        assert!(w.gave_up().is_none());
    }

    #[test]
    fn each_new_failure_is_logged_once() {
        let mut w = BusWatch::default();
        w.failed(err(BusErrorKind::BusOff));
        assert!(w.take_unlogged().is_some());
        w.failed(err(BusErrorKind::BusOff));
        assert!(w.take_unlogged().is_none());
        w.failed(err(BusErrorKind::PeerGone));
        assert!(w.take_unlogged().is_some());
    }
}
