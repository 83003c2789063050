//! The virtual plant: the trunk-bending machine with a subject in it, as the controller sees it.
//!
//! - `physics`: the pure model (machine mechanics and a reduced musculoskeletal lumbar spine after
//!   the paper's sect. 2.5); it does no I/O and reads no clock.
//! - [`nodes`]: sans-IO CANopen slave emulations of the machine's nodes (drive A and B as CiA 402
//!   servo drives, the sensor node, the simulation-only instrument node) and [`nodes::SimMachine`],
//!   which couples them to the physics: frames and `now` in, frames out.
//! - [`faults`]: fault injection (command line, TOML scenario, run-time control channel).
//! - [`runner`]: the thin shell that attaches to a `--bus`, keeps the clock (lock-step or real
//!   time) and serves the control channel; the `tbm-sim` binary is its command line.
//!
//! The plant speaks only CAN: nothing here is known to the controller except through the bus.
#![deny(missing_docs)]
pub mod faults;
pub mod nodes;
pub mod physics;
pub mod runner;
