//! The smallest code that has to be trusted: the safety supervisor, its limits and its causes.
//!
//! The *safety supervisor* (DESIGN.md "Safety: defence in depth", layers 2 to 4): a pure state
//! machine fed once per cycle with the sample, the protocol's proposed setpoint and the loop's
//! flags, returning the safety state and the only commands that may reach the drives.
//!
//! Words: a *trip* removes torque (quick stop, then disable) and is *latched* with its *cause*
//! and the sample that showed it, until an operator *acknowledge* once every cause is gone.
//! The *warning band* (default 90 % of a torque limit) makes the protocol hold or reverse.
//! *Limits* are validated at load and frozen while a protocol runs.
//!
//! Must not: read a clock, do I/O, allocate in a cycle, or panic on any input.
//!
//! The real-time loop, once per cycle, after the bridge assembled the sample and the protocol
//! proposed a setpoint:
//!
//! ```text
//! let out = supervisor.cycle(&CycleInput { sample: &sample, proposed: &setpoint,
//!     missed_cycles, operator_stop, ui_alive_cycles_ago, recorder_full, recorder_fault, bus_fault,
//!     protocol_running });
//! drive_a <- out.commands[0]; drive_b <- out.commands[1]   // Follow / QuickStop / Disable
//! bus <- out.ladder              // NMT reset node of an unconfirmed drive, heartbeat silence
//! protocol <- out.warning (hold or reverse); publish out.state (SafetyState::as_str)
//! events.jsonl <- out.new_trip, and supervisor.trip(kind) for each kind in out.new_causes
//! ```
//!
//! Between cycles, on an operator command: `supervisor.acknowledge(&latest_sample)` and
//! `supervisor.set_limits(limits)`, each refused with a reason. A new supervisor starts
//! tripped by the restart interlock ([`TripCause::StartInterlock`]).

#![deny(missing_docs)]
#![deny(clippy::missing_docs_in_private_items)]
// No unsafe code in the supervisor. Its unit tests alone allow one module: the counting
// allocator that shows a cycle does not allocate.
#![cfg_attr(not(test), forbid(unsafe_code))]
#![cfg_attr(test, deny(unsafe_code))]

mod cause;
mod demand;
mod filter;
mod ladder;
mod limits;
mod supervisor;

#[cfg(test)]
mod tests;

pub use cause::{
    Axis, BusFault, CauseKind, CauseSet, Field, PerAxis, RecorderFault, SetpointFault, Trip,
    TripCause,
};
pub use demand::{BeyondLimits, DemandBounds, DemandKind, check_demands};
pub use filter::DriveCommand;
pub use ladder::{CONFIRM_CYCLES, LadderActions, RESET_REPEAT_CYCLES, Rung, StopLadder};
pub use limits::{Limits, LimitsError, ROM_MARGIN_DEG_DEFAULT, RomBounds, TORQUE_A_HARD_MAX_NM};
pub use supervisor::{
    AckRefused, CycleInput, CycleOutput, DRIVE_MISMATCH_TOLERANCE_CYCLES, SafetyLevel, SafetyState,
    SetLimitsRefused, Supervisor,
};
