//! The trial shell: what a trial needs from the file system and from threads, on a thread of its
//! own. The real-time cycle hands it requests over a bounded queue and reads its replies without
//! waiting; creating a trial folder, writing `trial.json`, starting and joining the recorder's
//! writer all happen here. Rows, frames and events go straight from the cycle into the writer's
//! own bounded queue ([`OpenTrial::records`]).

use std::{
    path::PathBuf,
    sync::{
        Arc,
        mpsc::{self, Receiver, RecvTimeoutError, SyncSender, TryRecvError, TrySendError},
    },
    thread::JoinHandle,
    time::Duration,
};

use safety::Limits;

use super::{
    StartRefused, TrialOutcome,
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
        /// Which open this is (the answer names it).
        id: u64,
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

/// The shell's answer to the [`Request::Open`] with this id.
pub(super) type Opened = (u64, Result<OpenTrial, TrialDirError>);

/// What became of an open the cycle asked for.
pub(super) enum OpenState {
    /// No answer yet.
    Waiting,
    /// The folder is open.
    Open(OpenTrial),
    /// It could not be opened, or the shell is gone.
    Failed(StartRefused),
}

/// A closed trial: its folder and its outcome.
pub(super) type Closed = (PathBuf, TrialOutcome);

/// A closed trial as the live state says it, formatted by the shell (not on the real-time
/// thread): the folder's name and the outcome in words.
#[derive(Debug, Clone, Copy)]
pub(super) struct Ended {
    pub(super) folder: ipc::Text,
    pub(super) outcome: ipc::Text,
    pub(super) completed: bool,
}

/// The cycle's handle to the shell thread.
pub(super) struct TrialShell {
    requests: Option<SyncSender<Request>>,
    /// Dropped before the shell is joined: an answer nobody will read must not keep a recorder's
    /// queue open (its writer, and so the shell, would wait for it for ever).
    opened: Option<Receiver<Opened>>,
    /// Every closed trial, as the shell closes it (kept even if the shell's thread panics).
    closed: Receiver<Closed>,
    /// The same, for the live state.
    ended: Receiver<Ended>,
    thread: Option<JoinHandle<()>>,
}

impl TrialShell {
    /// Start the shell's thread (before the real-time loop starts).
    pub(super) fn spawn(settings: TrialSettings) -> std::io::Result<Self> {
        let (requests, rx) = mpsc::sync_channel(QUEUE_LEN);
        let (opened_tx, opened) = mpsc::sync_channel(QUEUE_LEN);
        let (closed_tx, closed) = mpsc::channel();
        let (ended_tx, ended) = mpsc::sync_channel(QUEUE_LEN);
        let thread = std::thread::Builder::new()
            .name("tbm-trials".into())
            .spawn(move || serve(&settings, &rx, &opened_tx, &closed_tx, &ended_tx))?;
        Ok(Self {
            requests: Some(requests),
            opened: Some(opened),
            closed,
            ended,
            thread: Some(thread),
        })
    }

    /// The next trial ended since the last call, if any (never waits).
    pub(super) fn poll_ended(&self) -> Option<Ended> {
        self.ended.try_recv().ok()
    }

    /// Queue a request without waiting; `false` when the shell's queue is full or it has ended.
    pub(super) fn request(&self, request: Request) -> bool {
        self.try_request(request).is_ok()
    }

    /// [`TrialShell::request`], the request handed back when it was not taken (moved back, not
    /// boxed: boxing would allocate on the real-time thread).
    #[allow(clippy::result_large_err)]
    pub(super) fn try_request(&self, request: Request) -> Result<(), Request> {
        match &self.requests {
            Some(tx) => tx.try_send(request).map_err(|e| match e {
                TrySendError::Full(r) | TrySendError::Disconnected(r) => r,
            }),
            None => Err(request),
        }
    }

    /// The answer to the open `id`; `wait`: how long to wait for it (lock-step only, where the
    /// cycle's time is virtual and waiting keeps runs deterministic; past it the open fails).
    /// Answers to earlier opens are dropped (their trials are closed by the shell).
    pub(super) fn poll_opened(&self, id: u64, wait: Option<Duration>) -> OpenState {
        let Some(opened) = &self.opened else {
            return OpenState::Failed(StartRefused::ShellGone);
        };
        loop {
            let answer = match wait {
                None => opened.try_recv().map_err(|e| match e {
                    TryRecvError::Empty => None,
                    TryRecvError::Disconnected => Some(StartRefused::ShellGone),
                }),
                Some(d) => opened.recv_timeout(d).map_err(|e| {
                    Some(match e {
                        RecvTimeoutError::Timeout => StartRefused::ShellTimeout(d),
                        RecvTimeoutError::Disconnected => StartRefused::ShellGone,
                    })
                }),
            };
            return match answer {
                Ok((got, _)) if got != id => continue,
                Ok((_, Ok(open))) => OpenState::Open(open),
                Ok((_, Err(e))) => OpenState::Failed(StartRefused::TrialFolder(e.to_string())),
                Err(None) => OpenState::Waiting,
                Err(Some(why)) => OpenState::Failed(why),
            };
        }
    }

    /// Queue `request`, waiting while the queue is full (at shut-down, off the cycle).
    pub(super) fn request_waiting(&self, request: Request) -> bool {
        self.requests
            .as_ref()
            .is_some_and(|tx| tx.send(request).is_ok())
    }

    /// Let the shell close what it holds and end; every trial it closed, in order, with its
    /// outcome as the recorder's report at closing left it (waits for the disk: not for the
    /// real-time loop while it runs).
    pub(super) fn shut_down(&mut self) -> Vec<Closed> {
        self.requests = None;
        self.opened = None;
        if let Some(t) = self.thread.take()
            && t.join().is_err()
        {
            tracing::error!(
                "the trial shell's thread panicked; the trials it had open are not closed"
            );
        }
        self.closed.try_iter().collect()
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
    closed: &mpsc::Sender<Closed>,
    ended: &SyncSender<Ended>,
) {
    let mut open: Option<RunningTrial> = None;
    let close = |trial: RunningTrial, outcome: TrialOutcome| {
        let dir = trial.recorder.dir().to_path_buf();
        let fault = trial.finish(&outcome);
        let outcome = outcome.with_recorder_fault(fault);
        tracing::info!(dir = %dir.display(), "trial ended: {outcome}");
        let folder = dir
            .file_name()
            .map_or_else(|| dir.to_string_lossy(), |n| n.to_string_lossy());
        // A full queue (nobody polls it) loses only the banner, never the trial.
        let _ = ended.try_send(Ended {
            folder: ipc::Text::new(&folder),
            outcome: ipc::Text::new(&outcome.words()),
            completed: outcome.is_completed(),
        });
        let _ = closed.send((dir, outcome));
    };
    for request in requests {
        match request {
            Request::Open { id, plan, limits } => {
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
                if opened.send((id, reply)).is_err() {
                    // Nobody reads answers any more: shutting down.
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rt::Timing;
    use protocols::protocol::ProtocolSpec;

    fn shell(test: &str) -> (TrialShell, PathBuf) {
        let out = std::env::temp_dir().join(format!("tbm-shell-{test}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let settings = TrialSettings {
            out_dir: out.clone(),
            simulated: true,
            bus_url: "virtual:test".into(),
            bus_iface: "test".into(),
            busmap: serde_json::Value::Null,
            commissioning: serde_json::Value::Null,
            sim_columns: Vec::new(),
            timing: Timing::RealTime {
                collect: Duration::from_millis(15),
            },
        };
        (TrialShell::spawn(settings).unwrap(), out)
    }

    fn open(id: u64) -> Request {
        Request::Open {
            id,
            plan: TrialPlan {
                spec: ProtocolSpec::from_toml("protocol = \"idle\"\n").unwrap(),
                subject: format!("s{id}"),
                note: String::new(),
            },
            limits: Limits::default(),
        }
    }

    /// The loop ends while an open's answer is still unread: the shell must still end (the
    /// answer holds a handle to the recorder's queue, whose writer would wait for it).
    #[test]
    fn an_unread_open_does_not_hold_up_the_end() {
        let (mut shell, out) = shell("unread");
        assert!(shell.request(open(1)));
        std::thread::sleep(Duration::from_millis(200));
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let _ = tx.send(shell.shut_down());
        });
        let closed = rx
            .recv_timeout(Duration::from_secs(10))
            .expect("the shell ended");
        assert_eq!(closed.len(), 1, "{closed:?}");
        assert_eq!(closed[0].1, TrialOutcome::Interrupted);
        let _ = std::fs::remove_dir_all(&out);
    }

    /// An answer to an earlier open is never taken for the current one's.
    #[test]
    fn answers_are_matched_to_their_open() {
        let (mut shell, out) = shell("ids");
        assert!(shell.request(open(1)));
        assert!(shell.request(open(2)));
        let state = shell.poll_opened(2, Some(Duration::from_secs(10)));
        let OpenState::Open(second) = state else {
            panic!("the second open did not come");
        };
        assert!(
            second.dir.to_string_lossy().contains("s2-idle"),
            "{:?}",
            second.dir
        );
        drop(second);
        assert!(shell.request(Request::Close {
            outcome: TrialOutcome::Completed
        }));
        let closed = shell.shut_down();
        // The first was closed when the second was asked for; the second as the cycle said.
        assert_eq!(closed.len(), 2, "{closed:?}");
        assert_eq!(closed[0].1, TrialOutcome::Interrupted);
        assert_eq!(closed[1].1, TrialOutcome::Completed);
        let _ = std::fs::remove_dir_all(&out);
    }
}
