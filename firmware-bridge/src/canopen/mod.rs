//! The CANopen master side (CiA 301), sans-IO: state machines fed with frames and `now` (a
//! `Duration` since an arbitrary epoch), returning frames to send, events and the next deadline.
//! Nothing here reads a clock or touches a bus.
//!
//! - [`node_id`]: [`NodeId`] (1..=127) and the COB-IDs of the predefined connection set.
//! - [`object`]: [`ObjectAddress`], an object dictionary entry's index and sub-index.
//! - [`nmt`]: NMT commands and the NMT states of heartbeats.
//! - [`sync`]: the SYNC producer. [`heartbeat`]: heartbeat producer and per-node consumers.
//! - [`sdo`]: SDO frame codec (both ways), abort codes, the queued SDO client.
//! - [`pdo`]: PDO packing and unpacking from a mapping, with scaling. [`emcy`]: emergencies.
//! - [`master`]: [`Master`], all of the above behind one `handle_frame` / `poll_*` interface.

pub mod emcy;
pub mod heartbeat;
pub mod interval;
pub mod master;
pub mod nmt;
pub mod node_id;
pub mod object;
pub mod pdo;
pub mod sdo;
pub mod sync;

/// Room every event and transmit queue of the state machines is made with: a real-time cycle
/// drains them each cycle, so the first event of a kind (a trip's quick stop, a reset) never
/// allocates in it.
pub const QUEUE_CAPACITY: usize = 32;

pub use master::{Master, MasterConfig, MasterEvent, NodeConfig, PdoConfig, RxError, TxError};
pub use node_id::{NodeId, NodeIdError};
pub use object::ObjectAddress;
