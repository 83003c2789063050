//! The controller of the trunk-bending machine: what `tbm` is made of.
//!
//! - [`bridge`]: PDO values to one `Sample` per cycle, drive commands to RPDO values.
//! - [`control`]: the control core: CANopen master, drive links, bring-up, one sample per cycle.
//! - [`ipc`]: live state out and operator commands in, over iceoryx2, with the session token.
//! - [`safety`]: the safety supervisor (limits, trips, latching, the command filter).
//! - [`executor`]: each cycle: protocol step, supervisor, recorder, live state, operator commands.
//! - [`rt`]: clocks, absolute-deadline pacing, the real-time thread.
//! - [`plant`]: the simulated plant embedded on a private virtual bus when no machine is found.
//! - [`probe`]: hardware or simulation: listen for the machine's heartbeats on SocketCAN.
//! - [`recorder`]: the trial folder (`samples.csv`, `trial.json`, `events.jsonl`, `bus.log`),
//!   written off the real-time thread.
//! - [`tui`]: the operator's terminal UI (pure app state and rendering, a thin crossterm shell).
//!
//! The binary (`src/main.rs`) is a thin shell over these modules and the other crates.
#![deny(missing_docs)]

pub mod bridge;
pub mod control;
pub mod executor;
pub mod ipc;
pub mod plant;
pub mod probe;
pub mod recorder;
pub mod rt;
pub mod safety;
pub mod tui;
