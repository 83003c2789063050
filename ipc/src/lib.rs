//! The wire between the controller and its operators: live state out, commands in.
//!
//! The controller's inter-process interface on iceoryx2 (shared memory, owner-only files under
//! `$TBM_IPC_ROOT`): every cycle's [`LiveState`] published for the TUI and other monitors, and
//! operator commands taken by request-response, each checked and answered with a reason.
//!
//! Who may move the machine: a command is accepted only with the session token that `tbm`
//! writes (mode 0600) at start to `$TBM_IPC_ROOT/<instance>.token`; a process of another user
//! cannot read it, and one of this user must read it deliberately.

#![deny(missing_docs)]

mod codes;
mod commands;
mod state;
mod text;
mod token;

pub use codes::LoopTiming;
pub use commands::{
    CommandClient, CommandServer, OperatorCommand, OperatorReply, OperatorRequest, RequestKind,
};
pub use state::{LiveState, NMT_UNKNOWN, StatePublisher, StateSubscriber};
pub use text::Text;
pub use token::{SessionToken, TokenError};

/// What an IPC endpoint failed at.
#[derive(Debug, thiserror::Error)]
#[error("IPC {what}: {detail}")]
pub struct IpcError {
    /// The operation.
    pub what: &'static str,
    /// The cause as iceoryx2 reports it.
    pub detail: String,
}

pub(crate) fn ipc_err(what: &'static str, e: impl std::fmt::Debug) -> IpcError {
    IpcError {
        what,
        detail: format!("{e:?}"),
    }
}

/// Service names of one controller instance.
pub(crate) fn service_name(
    instance: &str,
    leaf: &str,
) -> Result<iceoryx2::prelude::ServiceName, IpcError> {
    format!("tbm/{instance}/{leaf}")
        .as_str()
        .try_into()
        .map_err(|e| ipc_err("service name", e))
}

/// A node in this project's iceoryx2 root, signals left to the caller.
pub(crate) fn node(
    name: &str,
) -> Result<iceoryx2::prelude::Node<iceoryx2::prelude::ipc_threadsafe::Service>, IpcError> {
    use iceoryx2::prelude::*;
    let config = firmware_bridge::bus::shm::ipc_config().map_err(|e| ipc_err("config", e))?;
    firmware_bridge::bus::shm::cleanup_dead_nodes(&config);
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(|e| ipc_err("node name", e))?)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc_threadsafe::Service>()
        .map_err(|e| ipc_err("node", e))
}
