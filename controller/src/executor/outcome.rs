//! How a trial ended, as `trial.json`, `tbm run` and its exit status say it.

use std::fmt;

use analysis::trial::OutcomeKind;
use protocols::protocol::Outcome;
use safety::{RecorderFault, TripCause};

/// How a trial ended.
#[derive(Debug, Clone, PartialEq)]
pub enum TrialOutcome {
    /// The protocol ran to its end.
    Completed,
    /// The operator stopped it; it went to its safe end.
    StoppedByOperator,
    /// It did not reach its goal in time (the B set-up move).
    TimedOut,
    /// The safety supervisor tripped; torque was removed.
    Tripped {
        /// The primary cause.
        cause: TripCause,
    },
    /// The recorder could not write the trial (a full disk, a write error): the run was stopped,
    /// or its last records may be missing.
    RecorderFault(RecorderFault),
    /// The loop ended before the protocol did (Ctrl-C, SIGTERM, the controller shutting down).
    Interrupted,
    /// The protocol could not start (its set-up, the trial folder).
    NotStarted(crate::executor::StartRefused),
}

impl TrialOutcome {
    /// The outcome of a protocol that ended by itself.
    pub fn of_protocol(o: Outcome) -> Self {
        match o {
            Outcome::Completed => Self::Completed,
            Outcome::Stopped => Self::StoppedByOperator,
            Outcome::TimedOut => Self::TimedOut,
        }
    }

    /// The outcome of a trip: a recorder fault is named as such.
    pub fn of_trip(cause: TripCause) -> Self {
        match cause {
            TripCause::RecorderFault { fault } => Self::RecorderFault(fault),
            cause => Self::Tripped { cause },
        }
    }

    /// The same outcome once the recorder's own report at closing is known: a fault turns an
    /// outcome that claims everything was recorded into a recorder fault.
    pub fn with_recorder_fault(self, fault: Option<RecorderFault>) -> Self {
        match (self, fault) {
            (Self::Completed | Self::StoppedByOperator | Self::TimedOut, Some(f)) => {
                Self::RecorderFault(f)
            }
            (o, _) => o,
        }
    }

    /// The outcome in the operator's words (a trip by its cause's words, not its JSON): the
    /// UI's end-of-trial banner.
    pub fn words(&self) -> String {
        match self {
            Self::Tripped { cause } => format!("tripped: {cause}"),
            other => other.to_string(),
        }
    }

    /// Its kind, as `trial.json` records it for readers.
    pub fn kind(&self) -> OutcomeKind {
        match self {
            Self::Completed => OutcomeKind::Completed,
            Self::StoppedByOperator => OutcomeKind::Stopped,
            Self::TimedOut => OutcomeKind::TimedOut,
            Self::Tripped { .. } => OutcomeKind::Tripped,
            Self::RecorderFault(_) => OutcomeKind::RecorderFault,
            Self::Interrupted => OutcomeKind::Interrupted,
            Self::NotStarted(_) => OutcomeKind::NotStarted,
        }
    }

    /// Whether the trial completed.
    pub fn is_completed(&self) -> bool {
        *self == Self::Completed
    }

    /// The exit status `tbm run` gives for this outcome (see [`ExitCode`]).
    pub fn exit_code(&self) -> ExitCode {
        match self {
            Self::Completed => ExitCode::Completed,
            Self::Tripped { .. } => ExitCode::Tripped,
            Self::RecorderFault(_) => ExitCode::RecorderFault,
            Self::StoppedByOperator | Self::TimedOut | Self::Interrupted => ExitCode::NotCompleted,
            Self::NotStarted(_) => ExitCode::NotStarted,
        }
    }
}

impl fmt::Display for TrialOutcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Completed => f.write_str("completed"),
            Self::StoppedByOperator => f.write_str("stopped by the operator"),
            Self::TimedOut => f.write_str("timed out"),
            Self::Tripped { cause } => write!(f, "tripped: {}", super::describe_cause(cause)),
            Self::RecorderFault(RecorderFault::DiskFull) => {
                f.write_str("recorder fault: the disk is full")
            }
            Self::RecorderFault(RecorderFault::WriteFailed) => {
                f.write_str("recorder fault: a write failed")
            }
            Self::Interrupted => f.write_str("interrupted: the loop ended"),
            Self::NotStarted(why) => write!(f, "not started: {why}"),
        }
    }
}

/// The exit statuses of `tbm run`, worst first when several trials ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum ExitCode {
    /// Every trial completed.
    Completed = 0,
    /// A trial was stopped by the operator, timed out or interrupted.
    NotCompleted = 5,
    /// A protocol could not start (its set-up, or the machine did not come up in time).
    NotStarted = 6,
    /// The safety supervisor tripped.
    Tripped = 3,
    /// The recorder could not write the trial.
    RecorderFault = 4,
}

impl ExitCode {
    /// How bad it is, for choosing the status of a run of several trials.
    fn severity(self) -> u8 {
        match self {
            Self::Completed => 0,
            Self::NotCompleted => 1,
            Self::NotStarted => 2,
            Self::Tripped => 3,
            Self::RecorderFault => 4,
        }
    }

    /// The worse of two.
    pub fn worst(self, other: Self) -> Self {
        if other.severity() > self.severity() {
            other
        } else {
            self
        }
    }

    /// The process exit status.
    pub fn code(self) -> u8 {
        self as u8
    }
}

/// The exit statuses as `tbm run --help` lists them.
pub const EXIT_CODES_HELP: &str = "\
Exit status:
  0  every trial completed
  1  an error before or outside a trial (bad input, no bus, ...), with a message
  2  the command line was not understood
  3  the safety supervisor tripped (the cause is in the message and in events.jsonl)
  4  the recorder could not write the trial (a full disk, a write error)
  5  a trial was stopped by the operator, timed out, or was interrupted
  6  a protocol could not start (its set-up, or the machine did not come up in time)";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recorder_fault_trip_is_named_a_recorder_fault() {
        let o = TrialOutcome::of_trip(TripCause::RecorderFault {
            fault: RecorderFault::DiskFull,
        });
        assert_eq!(o, TrialOutcome::RecorderFault(RecorderFault::DiskFull));
        assert_eq!(o.exit_code().code(), 4);
        assert_eq!(o.to_string(), "recorder fault: the disk is full");
    }

    #[test]
    fn a_late_recorder_fault_spoils_a_completed_trial_only() {
        let f = Some(RecorderFault::WriteFailed);
        assert_eq!(
            TrialOutcome::Completed.with_recorder_fault(f),
            TrialOutcome::RecorderFault(RecorderFault::WriteFailed)
        );
        let tripped = TrialOutcome::Tripped {
            cause: TripCause::OperatorStop,
        };
        assert_eq!(tripped.clone().with_recorder_fault(f), tripped);
    }

    #[test]
    fn the_worst_exit_status_wins_and_every_code_is_in_the_help() {
        use ExitCode::*;
        assert_eq!(Completed.worst(Tripped).worst(NotCompleted), Tripped);
        assert_eq!(Tripped.worst(RecorderFault), RecorderFault);
        for c in [Completed, NotCompleted, NotStarted, Tripped, RecorderFault] {
            assert!(
                EXIT_CODES_HELP.contains(&format!("  {}  ", c.code())),
                "{c:?}"
            );
        }
    }
}
