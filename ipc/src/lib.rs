//! The wire between the controller and its operators: live state out, commands in.
//!
//! The controller's inter-process interface on iceoryx2 (shared memory, owner-only files under
//! the instance's IPC root, [`Instance`]): every cycle's [`LiveState`] published for the TUI and
//! other monitors, and operator commands taken by request-response, each checked and answered
//! with a reason.
//!
//! Who may move the machine: a command is accepted only with the session token that `tbm`
//! writes (mode 0600) at start to `<root>/<instance>.token`; a process of another user
//! cannot read it, and one of this user must read it deliberately.

#![deny(missing_docs)]

use std::path::{Path, PathBuf};

mod codes;
mod commands;
mod lock;
mod state;
mod text;
mod token;

pub use codes::{
    ConnectionState, DRIVE_UNKNOWN, DrivePower, LivePhase, LoopTiming, PHASE_NONE, SafetyLevel,
};
pub use commands::{
    BODY_MAX, CommandClient, CommandServer, OperatorCommand, OperatorReply, OperatorRequest,
    RequestKind, RequestTooLong,
};
pub use lock::{InstanceLock, LockError};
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

/// Longest instance name.
pub const INSTANCE_NAME_MAX: usize = 32;

/// Why a name cannot name a controller instance.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum InstanceError {
    /// Empty.
    #[error("the instance name is empty: give a plain name such as `machine`")]
    Empty,
    /// Longer than [`INSTANCE_NAME_MAX`].
    #[error("the instance name has {0} characters; at most {INSTANCE_NAME_MAX}")]
    TooLong(usize),
    /// A character other than letters, digits, `-` and `_` (a `/` or `..` would leave the IPC
    /// root).
    #[error("the instance name {name:?} has {bad:?}: use only letters, digits, `-` and `_`")]
    Forbidden {
        /// The name given.
        name: String,
        /// The first character refused.
        bad: char,
    },
}

/// A controller instance's name: a plain name (ASCII letters, digits, `-`, `_`), so that the
/// files named after it stay inside the IPC root.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InstanceName(String);

impl InstanceName {
    /// Check `name`.
    pub fn new(name: &str) -> Result<Self, InstanceError> {
        if name.is_empty() {
            return Err(InstanceError::Empty);
        }
        if name.len() > INSTANCE_NAME_MAX {
            return Err(InstanceError::TooLong(name.len()));
        }
        if let Some(bad) = name
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || *c == '-' || *c == '_'))
        {
            return Err(InstanceError::Forbidden {
                name: name.to_string(),
                bad,
            });
        }
        Ok(Self(name.to_string()))
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

/// One controller instance as its IPC endpoints find it: a checked name and the IPC root its
/// files and shared memory live in. Every endpoint takes it, so the root travels through the code
/// explicitly; only [`Instance::in_default_root`] (the command line's parser) reads the
/// environment.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Instance {
    name: InstanceName,
    root: PathBuf,
}

impl Instance {
    /// `name` with its files under `root` (created or checked when an endpoint opens).
    pub fn new(name: &str, root: impl Into<PathBuf>) -> Result<Self, InstanceError> {
        Ok(Self {
            name: InstanceName::new(name)?,
            root: root.into(),
        })
    }

    /// `name` in the root in force for this process: `$TBM_IPC_ROOT`, else the per-user
    /// default (`$XDG_RUNTIME_DIR/tbm` or `/tmp/tbm-ipc-<uid>`).
    pub fn in_default_root(name: &str) -> Result<Self, InstanceError> {
        Self::new(name, firmware_bridge::bus::ipc_root::resolve(None))
    }

    /// The instance's name.
    pub fn name(&self) -> &str {
        self.name.as_str()
    }

    /// The IPC root.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The control socket of the simulated plant embedded in this instance's controller
    /// (`<root>/<name>.plant`; the investigator's hands and the subject's effort in rehearsal,
    /// `tbm-sim hand --control`), the root created or checked first. It exists only while an
    /// embedded plant runs.
    pub fn plant_control_path(
        &self,
    ) -> Result<PathBuf, firmware_bridge::bus::ipc_root::IpcRootError> {
        self.file("plant")
    }

    /// The file `<root>/<name>.<extension>`, the root created or checked first.
    pub(crate) fn file(
        &self,
        extension: &str,
    ) -> Result<PathBuf, firmware_bridge::bus::ipc_root::IpcRootError> {
        firmware_bridge::bus::ipc_root::ensure(&self.root)?;
        Ok(self.root.join(format!("{}.{extension}", self.name())))
    }
}

impl std::fmt::Display for Instance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// `--instance`'s parser: the name, checked, in the root in force.
pub fn parse_instance(name: &str) -> Result<Instance, InstanceError> {
    Instance::in_default_root(name)
}

/// Service names of one controller instance.
pub(crate) fn service_name(
    instance: &Instance,
    leaf: &str,
) -> Result<iceoryx2::prelude::ServiceName, IpcError> {
    format!("tbm/{}/{leaf}", instance.name())
        .as_str()
        .try_into()
        .map_err(|e| ipc_err("service name", e))
}

/// A node in `instance`'s IPC root, signals left to the caller.
pub(crate) fn node(
    name: &str,
    instance: &Instance,
) -> Result<iceoryx2::prelude::Node<iceoryx2::prelude::ipc_threadsafe::Service>, IpcError> {
    use iceoryx2::prelude::*;
    // The root's refusal is already in the operator's words: kept as written.
    let config =
        firmware_bridge::bus::shm::ipc_config(Some(instance.root())).map_err(|e| IpcError {
            what: "root",
            detail: e.to_string(),
        })?;
    firmware_bridge::bus::shm::cleanup_dead_nodes(&config);
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(|e| ipc_err("node name", e))?)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc_threadsafe::Service>()
        .map_err(|e| ipc_err("node", e))
}

/// `name` in this test binary's private IPC root (named after the process under the temporary
/// folder), so that tests neither share a root nor touch the environment.
#[cfg(test)]
pub(crate) fn test_instance(name: &str) -> Instance {
    let root = std::env::temp_dir().join(format!("tbm-ipc-ipc-{}", std::process::id()));
    Instance::new(name, root).unwrap()
}

#[cfg(test)]
mod instance_tests {
    use super::*;

    #[test]
    fn only_plain_names_name_an_instance() {
        for ok in ["machine", "rig-2", "a_b", "X9"] {
            assert!(InstanceName::new(ok).is_ok(), "{ok}");
        }
        for bad in ["../../evil", "a/b", "..", "a b", "é", ""] {
            assert!(InstanceName::new(bad).is_err(), "{bad}");
        }
        assert!(InstanceName::new(&"x".repeat(33)).is_err());
    }
}
