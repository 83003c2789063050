//! The trial shell: what a trial needs from the file system and from threads, on a thread of its
//! own. The real-time cycle hands it requests over a bounded queue and reads its replies without
//! waiting; creating a trial folder, writing `trial.json`, starting and joining the recorder's
//! writer all happen here. Rows, frames and events go straight from the cycle into the writer's
//! own bounded queue ([`OpenTrial::records`]).

use std::{
    path::PathBuf,
    sync::{
        Arc,
        mpsc::{self, Receiver, SyncSender, TrySendError},
    },
    thread::JoinHandle,
    time::Duration,
};

use safety::Limits;

use super::{
    TrialOutcome,
    trial::{RunningTrial, TrialPlan, TrialSettings},
};
use crate::recorder::{Record, RecorderFault, RecorderHealth, TrialDirError};

/// Requests waiting for the shell at most (a trial's open, its sync pulse and its close fit many
/// times over).
const QUEUE_LEN: usize = 16;

/// What the cycle asks of the shell.
// Moved, not boxed: boxing would allocate on the real-time thread.
#[allow(clippy::large_enum_variant)]
pub(super) enum Request {
    /// Open the folder and recorder of a trial.
    Open {
        /// What is run.
        plan: TrialPlan,
        /// The limits in force, for `trial.json`.
        limits: Limits,
    },
    /// The first sync pulse went out at this wall-clock time (Unix seconds): into `trial.json`.
    SyncPulse {
        /// When.
        wall_s: f64,
    },
    /// Close the open trial with this outcome (after every record the cycle sent).
    Close {
        /// How it ended.
        outcome: TrialOutcome,
    },
}

/// The cycle's side of an open trial.
pub(super) struct OpenTrial {
    /// The trial folder.
    pub(super) dir: PathBuf,
    /// The recorder's queue: never blocks the cycle (full: the record is refused).
    pub(super) records: SyncSender<Record>,
    health: Arc<RecorderHealth>,
}

impl OpenTrial {
    /// Hand a record to the writer without waiting; `false` when its queue is full.
    pub(super) fn try_record(&self, record: Record) -> bool {
        self.records.try_send(record).is_ok()
    }

    /// The writer's first fault, if any.
    pub(super) fn fault(&self) -> Option<RecorderFault> {
        self.health.fault()
    }
}

/// The shell's answer to an [`Request::Open`].
pub(super) type Opened = Result<OpenTrial, TrialDirError>;

/// The cycle's handle to the shell thread.
pub(super) struct TrialShell {
    requests: Option<SyncSender<Request>>,
    opened: Receiver<Opened>,
    thread: Option<JoinHandle<Vec<(PathBuf, TrialOutcome)>>>,
}

impl TrialShell {
    /// Start the shell's thread (before the real-time loop starts).
    pub(super) fn spawn(settings: TrialSettings) -> std::io::Result<Self> {
        let (requests, rx) = mpsc::sync_channel(QUEUE_LEN);
        let (opened_tx, opened) = mpsc::sync_channel(QUEUE_LEN);
        let thread = std::thread::Builder::new()
            .name("tbm-trials".into())
            .spawn(move || serve(&settings, &rx, &opened_tx))?;
        Ok(Self {
            requests: Some(requests),
            opened,
            thread: Some(thread),
        })
    }

    /// Queue a request without waiting; `false` when the shell's queue is full or it has ended.
    pub(super) fn request(&self, request: Request) -> bool {
        match &self.requests {
            Some(tx) => match tx.try_send(request) {
                Ok(()) => true,
                Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => false,
            },
            None => false,
        }
    }

    /// The answer to an open, once it is there; `wait`: how long to wait for it (lock-step
    /// only, where the cycle's time is virtual and waiting keeps runs deterministic).
    pub(super) fn poll_opened(&self, wait: Option<Duration>) -> Option<Opened> {
        match wait {
            None => self.opened.try_recv().ok(),
            Some(d) => self.opened.recv_timeout(d).ok(),
        }
    }

    /// Let the shell close what it holds and end; every trial it closed, in order, with its
    /// outcome as the recorder's report at closing left it (waits for the disk: not for the
    /// real-time loop while it runs).
    pub(super) fn shut_down(&mut self) -> Vec<(PathBuf, TrialOutcome)> {
        self.requests = None;
        self.thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default()
    }
}

impl Drop for TrialShell {
    fn drop(&mut self) {
        self.shut_down();
    }
}

/// The shell's thread: one request after another until the cycle's handle is gone.
fn serve(
    settings: &TrialSettings,
    requests: &Receiver<Request>,
    opened: &SyncSender<Opened>,
) -> Vec<(PathBuf, TrialOutcome)> {
    let mut open: Option<RunningTrial> = None;
    let mut closed = Vec::new();
    let mut close = |trial: RunningTrial, outcome: TrialOutcome| {
        let dir = trial.recorder.dir().to_path_buf();
        let fault = trial.finish(&outcome.to_string());
        let outcome = outcome.with_recorder_fault(fault);
        tracing::info!(dir = %dir.display(), "trial ended: {outcome}");
        closed.push((dir, outcome));
    };
    for request in requests {
        match request {
            Request::Open { plan, limits } => {
                if let Some(t) = open.take() {
                    // The cycle closes a trial before it opens the next: not reached.
                    close(t, TrialOutcome::Interrupted);
                }
                let reply = RunningTrial::open(&plan, settings, &limits).and_then(|t| {
                    let records = t.recorder.records().ok_or(TrialDirError::WriterStopped)?;
                    let reply = OpenTrial {
                        dir: t.recorder.dir().to_path_buf(),
                        records,
                        health: t.recorder.health().clone(),
                    };
                    open = Some(t);
                    Ok(reply)
                });
                if opened.send(reply).is_err() {
                    break;
                }
            }
            Request::SyncPulse { wall_s } => {
                if let Some(t) = &mut open {
                    t.sync_pulse(wall_s);
                }
            }
            Request::Close { outcome } => {
                if let Some(t) = open.take() {
                    close(t, outcome);
                }
            }
        }
    }
    if let Some(t) = open.take() {
        close(t, TrialOutcome::Interrupted);
    }
    closed
}
