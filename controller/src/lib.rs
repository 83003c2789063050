//! The controller of the trunk-bending machine: what `tbm` is made of.
//!
//! - [`bridge`]: PDO values to one `Sample` per cycle, drive commands to RPDO values.
//! - [`control`]: the control core: CANopen master, drive links, bring-up, one sample per cycle.
//! - [`executor`]: each cycle: protocol step, supervisor, recorder, live state, operator commands.
//! - [`rt`]: clocks, absolute-deadline pacing, the real-time thread.
//! - [`plant`]: the simulated plant embedded on a private virtual bus when no machine is found
//!   (cargo feature `embedded-plant`, on by default).
//! - [`probe`]: hardware or simulation: listen for the machine's heartbeats on SocketCAN.
//! - [`recorder`]: the trial folder (`samples.csv`, `trial.json`, `events.jsonl`, `bus.log`),
//!   written off the real-time thread.
//!
//! The binary (`src/main.rs`) is a thin shell over these modules and the other crates: the
//! safety supervisor is `safety`, the wire to the operators `ipc`, the terminal UI `tui`, the
//! analysis behind `tbm analyze` `analysis`.
#![deny(missing_docs)]

pub mod bridge;
pub mod control;
pub mod executor;
#[cfg(feature = "embedded-plant")]
pub mod plant;
#[cfg(not(feature = "embedded-plant"))]
#[path = "plant_absent.rs"]
pub mod plant;
pub mod probe;
pub mod recorder;
pub mod rt;
