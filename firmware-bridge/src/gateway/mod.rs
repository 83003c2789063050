//! A socketcand raw-mode gateway, so that existing tools (python-can's `socketcand` interface and
//! python-canopen on top of it) can join a bus. Loopback only, and only for its own user (and the
//! uids it is told to allow); no discovery beacon.

pub mod peer;
pub mod protocol;
pub mod server;

pub use server::{Gateway, GatewayConfig, GatewayError};
