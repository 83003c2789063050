//! A socketcand raw-mode gateway, so that existing tools (python-can's `socketcand` interface and
//! python-canopen on top of it) can join a bus. Loopback only; no discovery beacon.

pub mod protocol;
pub mod server;

pub use server::{Gateway, GatewayConfig, GatewayError};
