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

mod cause;
mod filter;
mod limits;
mod supervisor;

#[cfg(test)]
mod tests;

// Until the real-time loop uses them, only the tests do.
#[allow(unused_imports)]
pub(crate) use cause::{Axis, CauseKind, CauseSet, Field, SetpointFault, Trip, TripCause};
#[allow(unused_imports)]
pub(crate) use filter::DriveCommand;
#[allow(unused_imports)]
pub(crate) use limits::{Limits, LimitsError, RomBounds, TORQUE_A_HARD_MAX_NM};
#[allow(unused_imports)]
pub(crate) use supervisor::{
    AckRefused, CycleInput, CycleOutput, SafetyState, SetLimitsRefused, Supervisor,
};
