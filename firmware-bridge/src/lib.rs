//! The bus and the machine's nodes, seen from the master side.
//!
//! - [`frame`]: the classic CAN frame type (11/29-bit ids, 0..8 bytes, remote and error frames).
//! - [`bus`]: the `Bus` interface and its transports (SocketCAN, shared-memory, in-process).
//! - [`gateway`]: the socketcand raw-mode TCP gateway (`tbm bus gateway`).
//! - [`log`]: the `bus.log` writer/reader in candump `-l` format, and replay.
//! - [`canopen`]: the sans-IO CANopen master side (NMT, SYNC, heartbeat, SDO client, PDO, EMCY).
//! - [`cia402`]: the CiA 402 drive profile: power state machine, drive client, start-up sequence.
//! - [`busmap`]: the machine's bus map (node ids, PDO mappings, scaling) as TOML, with a built-in default.
//!
//! This crate makes no control decisions.
#![deny(missing_docs)]

pub mod bus;
pub mod busmap;
pub mod canopen;
pub mod cia402;
pub mod frame;
pub mod gateway;
pub mod log;
