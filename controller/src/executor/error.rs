//! Why the executor could not be built, and why a protocol was not started.

use protocols::protocol::ProtocolError;
use safety::LimitsError;

/// The executor could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ExecutorError {
    /// The limits do not validate.
    #[error("limits: {0}")]
    Limits(#[from] LimitsError),
    /// The trial shell's thread could not be started.
    #[error("cannot start the trial shell's threads: {0}")]
    Shell(#[from] std::io::Error),
}

/// Why a protocol was not started (the operator's reply, and a trial's outcome
/// `not started: ...`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StartRefused {
    /// One runs, or is waiting for its trial folder.
    #[error("a protocol is already running")]
    AlreadyRunning,
    /// The supervisor is tripped.
    #[error("the supervisor is tripped: acknowledge first")]
    Tripped,
    /// The last trial's recording continues while the drives stop after a trip.
    #[error("the last trial is still being recorded: try again in a second")]
    StillRecording,
    /// No UI presence within the watchdog.
    #[error("no operator present: the UI's presence is not seen")]
    NoOperator,
    /// The protocol does not fit the subject's set-up.
    #[error(transparent)]
    Protocol(#[from] ProtocolError),
    /// The protocol asks for more than the limits in force allow.
    #[error(transparent)]
    BeyondLimits(#[from] safety::BeyondLimits),
    /// The trial shell's queue is full or it has ended.
    #[error("the trial shell does not answer: the trial folder cannot be opened")]
    ShellGone,
    /// Lock-step: the trial shell did not open the folder in time.
    #[error("the trial folder was not opened within {0:?} (is the disk hanging?)")]
    ShellTimeout(std::time::Duration),
    /// The operator stopped while the folder was opened.
    #[error("stopped while the trial folder was opened")]
    StoppedWhileOpening,
    /// The trial folder could not be created (the recorder's words).
    #[error("the trial folder could not be opened: {0}")]
    TrialFolder(String),
    /// A trip came while the folder was opened.
    #[error("the supervisor tripped while the trial folder was opened")]
    TrippedWhileOpening,
}
