//! What every protocol keeps of its run, and the progress it reports from it: its clock, the
//! phase of its latest setpoint, its outcome and how often it reacted to the supervisor's warning.

use super::clock::StepClock;
use super::{Outcome, Progress};
use crate::Phase;

/// A protocol's run so far.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Run {
    /// Protocol time from the samples.
    pub(crate) clock: StepClock,
    /// The phase of the latest setpoint.
    pub(crate) phase: Phase,
    /// How it ended (`None` while it runs).
    pub(crate) outcome: Option<Outcome>,
    /// Reactions to the supervisor's warning (see [`Progress::warning_events`]).
    pub(crate) warning_events: u32,
}

impl Run {
    /// A run not yet started, in `phase`.
    pub(crate) fn new(phase: Phase) -> Self {
        Self {
            clock: StepClock::default(),
            phase,
            outcome: None,
            warning_events: 0,
        }
    }

    /// The progress: this run's phase, time and warnings with the protocol's repetition
    /// (`cycle` of `cycles_total`, 0 of 0 for one that has none) and the time it has left.
    pub(crate) fn progress(
        &self,
        cycle: u32,
        cycles_total: u32,
        remaining_s: Option<f64>,
    ) -> Progress {
        Progress {
            phase: self.phase,
            cycle,
            cycles_total,
            elapsed_s: self.clock.elapsed_s(),
            remaining_s,
            warning_events: self.warning_events,
        }
    }
}
