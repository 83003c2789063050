//! The CiA 402 drive profile, master side: control and status words, the power state machine
//! as one transition table, modes of operation, the drive client that walks a drive to
//! Operation enabled and back, the start-up sequence of SDO writes with read-back, the
//! commissioning record a start-up checks the drives against, and
//! [`DriveLink`], which ties both to a [`crate::canopen::Master`].
//!
//! Sans-IO like [`crate::canopen`]: nothing here reads a clock or sends a frame.

pub mod commissioning;
pub mod drive;
pub mod link;
pub mod mode;
pub mod startup;
pub mod state;
pub mod words;

pub use drive::{DriveClient, DriveEvent, Goal};
pub use link::{DriveLink, NodeStartupLink, PdoSlot};
pub use mode::Mode;
pub use startup::{
    IDENTITY, LOAD_SIGNATURE, RESTORE_DEFAULT_PARAMETERS, SAVE_SIGNATURE, STORE_PARAMETERS,
    Startup, StartupConfig, StartupError, StartupStatus, StartupStep, StepKind, identity_steps,
    le_signed, producer_heartbeat_step, startup_steps,
};
pub use state::{Command, PowerState, TRANSITIONS, Transition, Trigger, transition};
pub use words::{Controlword, Statusword};

#[cfg(test)]
mod tests;
