//! The writer thread and the loop's handle to it.

use std::{
    fs::{self, File, OpenOptions},
    io::{self, BufWriter, Write},
    path::{Path, PathBuf},
    sync::{
        Arc,
        mpsc::{self, Receiver, RecvTimeoutError, SyncSender, TryRecvError, TrySendError},
    },
    thread::{self, JoinHandle},
    time::{Duration, Instant},
};

use firmware_bridge::{frame::CanFrame, log::LogWriter};

use super::{
    event::Event,
    health::{RecorderFault, RecorderHealth},
    row::{self, MAX_EXTRA, Row},
    trial_meta::TrialMeta,
};

/// What the loop hands to the writer.
// Rows travel inline: boxing them would allocate in the 50 Hz loop.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Record {
    /// One cycle's row.
    Row(Row),
    /// A bus frame with its wall-clock time since the Unix epoch.
    Frame(Duration, CanFrame),
    /// An entry for `events.jsonl`.
    Event(Event),
    /// A new version of `trial.json`.
    Meta(Box<TrialMeta>),
}

/// Recorder settings.
#[derive(Debug, Clone)]
pub struct RecorderOptions {
    /// Queue capacity in records (rows + frames + events).
    pub queue_len: usize,
    /// How often data is handed to the kernel and synced.
    pub flush_every: Duration,
    /// Names of extra `samples.csv` columns (`sim_...`), at most [`MAX_EXTRA`].
    pub extra_columns: Vec<String>,
    /// Interface name written in `bus.log`.
    pub bus_iface: String,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        Self {
            queue_len: 8192,
            flush_every: Duration::from_secs(1),
            extra_columns: Vec::new(),
            bus_iface: "can0".into(),
        }
    }
}

/// Why a trial folder could not be created.
#[derive(Debug, thiserror::Error)]
pub enum TrialDirError {
    /// The folder exists and is not empty: a trial is never overwritten.
    #[error("{0} already holds a trial; choose another --out or remove it")]
    Exists(PathBuf),
    /// Too many extra columns.
    #[error("{0} extra columns requested; at most {MAX_EXTRA}")]
    TooManyColumns(usize),
    /// The writer thread ended as soon as it started.
    #[error("the recorder's writer stopped as it started")]
    WriterStopped,
    /// Creating a file failed.
    #[error("cannot create {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: io::Error,
    },
}

/// The loop's side: a bounded queue into the writer thread.
pub struct Recorder {
    tx: Option<SyncSender<Record>>,
    health: Arc<RecorderHealth>,
    thread: Option<JoinHandle<()>>,
    dir: PathBuf,
}

/// The queue is full: the record was not taken (the caller trips).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QueueFull;

struct Files {
    samples: BufWriter<File>,
    events: BufWriter<File>,
    bus: LogWriter<BufWriter<File>>,
    dir: PathBuf,
}

fn create(path: &Path) -> Result<File, TrialDirError> {
    OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
        .map_err(|source| TrialDirError::Io {
            path: path.to_path_buf(),
            source,
        })
}

/// Write `trial.json` atomically: a temp file, synced, renamed over the old one.
fn write_meta(dir: &Path, meta: &TrialMeta) -> io::Result<()> {
    let tmp = dir.join("trial.json.tmp");
    let mut f = File::create(&tmp)?;
    let text = serde_json::to_string_pretty(meta).map_err(io::Error::other)?;
    f.write_all(text.as_bytes())?;
    f.write_all(b"\n")?;
    f.sync_data()?;
    fs::rename(&tmp, dir.join("trial.json"))
}

fn classify(e: &io::Error) -> RecorderFault {
    match e.raw_os_error() {
        Some(libc::ENOSPC | libc::EDQUOT) => RecorderFault::DiskFull,
        _ => RecorderFault::WriteFailed,
    }
}

impl Recorder {
    /// Create the trial folder `dir` (new, or existing and empty), write `trial.json` and the CSV
    /// header, and start the writer thread.
    pub fn create(
        dir: &Path,
        meta: &TrialMeta,
        options: RecorderOptions,
    ) -> Result<Self, TrialDirError> {
        if options.extra_columns.len() > MAX_EXTRA {
            return Err(TrialDirError::TooManyColumns(options.extra_columns.len()));
        }
        let io_err = |source| TrialDirError::Io {
            path: dir.to_path_buf(),
            source,
        };
        if dir.exists() {
            if fs::read_dir(dir).map_err(io_err)?.next().is_some() {
                return Err(TrialDirError::Exists(dir.to_path_buf()));
            }
        } else {
            fs::create_dir_all(dir).map_err(io_err)?;
        }
        write_meta(dir, meta).map_err(io_err)?;
        let mut samples = BufWriter::new(create(&dir.join("samples.csv"))?);
        let events = BufWriter::new(create(&dir.join("events.jsonl"))?);
        let bus = LogWriter::new(
            BufWriter::new(create(&dir.join("bus.log"))?),
            options.bus_iface.clone(),
        );
        let header = row::header(&options.extra_columns);
        samples
            .write_all(header.as_bytes())
            .and_then(|_| samples.write_all(b"\n"))
            .and_then(|_| samples.flush())
            .map_err(io_err)?;
        let health = Arc::new(RecorderHealth::default());
        let (tx, rx) = mpsc::sync_channel(options.queue_len.max(16));
        let files = Files {
            samples,
            events,
            bus,
            dir: dir.to_path_buf(),
        };
        let h = health.clone();
        let n_extra = options.extra_columns.len();
        let flush_every = options.flush_every;
        let thread = thread::Builder::new()
            .name("tbm-recorder".into())
            .spawn(move || run(rx, files, h, n_extra, flush_every))
            .map_err(io_err)?;
        Ok(Self {
            tx: Some(tx),
            health,
            thread: Some(thread),
            dir: dir.to_path_buf(),
        })
    }

    /// Hand a record to the writer without blocking. `Err(QueueFull)` when the queue is full or
    /// the writer has stopped.
    pub fn try_record(&self, record: Record) -> Result<(), QueueFull> {
        match &self.tx {
            Some(tx) => match tx.try_send(record) {
                Ok(()) => Ok(()),
                Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => Err(QueueFull),
            },
            None => Err(QueueFull),
        }
    }

    /// Hand a record to the writer, waiting while the queue is full (off the real-time thread
    /// only). `Err(QueueFull)` when the writer has stopped.
    pub fn record(&self, record: Record) -> Result<(), QueueFull> {
        match &self.tx {
            Some(tx) => tx.send(record).map_err(|_| QueueFull),
            None => Err(QueueFull),
        }
    }

    /// A second handle to the writer's queue, for the real-time thread: records sent on it are
    /// written in order with this recorder's. [`Recorder::finish`] waits until every such
    /// handle is dropped.
    pub fn records(&self) -> Option<SyncSender<Record>> {
        self.tx.clone()
    }

    /// The writer's first fault, if any (read every cycle by the loop: a fault trips).
    pub fn fault(&self) -> Option<RecorderFault> {
        self.health.fault()
    }

    /// The health shared with the writer thread.
    pub fn health(&self) -> &Arc<RecorderHealth> {
        &self.health
    }

    /// The trial folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Drain the queue, flush and sync everything, and stop the writer.
    pub fn finish(mut self) -> Option<RecorderFault> {
        self.stop();
        self.health.fault()
    }

    fn stop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.stop();
    }
}

fn run(
    rx: Receiver<Record>,
    mut files: Files,
    health: Arc<RecorderHealth>,
    n_extra: usize,
    flush_every: Duration,
) {
    let mut line = String::with_capacity(256);
    let mut last_sync = Instant::now();
    let mut rows = 0u64;
    let mut frames = 0u64;
    let mut failed = false;
    let mut disconnected = false;
    while !disconnected {
        let first = match rx.recv_timeout(flush_every) {
            Ok(r) => Some(r),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        // The batch: what the loop queued since the last one (one cycle's row, frames and
        // events, or more when the writer fell behind).
        let batch = first
            .into_iter()
            .chain(std::iter::from_fn(|| match rx.try_recv() {
                Ok(r) => Some(r),
                Err(TryRecvError::Empty) => None,
                Err(TryRecvError::Disconnected) => {
                    disconnected = true;
                    None
                }
            }));
        if failed {
            // Drain so that the loop's queue never fills behind a dead disk.
            batch.for_each(drop);
            continue;
        }
        // Stop at the first error; what is left is drained by the next rounds (`failed`).
        // The queue is not asked again once it said empty: a record arriving now belongs to the
        // next batch (asking again here once dropped it).
        let mut res = Ok(());
        for rec in batch {
            res = write_record(&mut files, &mut line, rec, n_extra, &mut rows, &mut frames);
            if res.is_err() {
                break;
            }
        }
        // Every batch reaches the kernel at once (one write per file): a SIGKILL loses nothing
        // already recorded. The disk is synced at most once per `flush_every`, so a power loss
        // costs at most that much.
        let res = res.and_then(|_| hand_to_kernel(&mut files, &health, &mut rows, &mut frames));
        let res = res.and_then(|_| {
            if last_sync.elapsed() >= flush_every {
                last_sync = Instant::now();
                sync_all(&files)
            } else {
                Ok(())
            }
        });
        if let Err(e) = res {
            failed = true;
            health.set_fault(classify(&e));
            tracing::error!(error = %e, dir = %files.dir.display(), "recording stopped; what was written is kept");
        }
    }
    if !failed
        && let Err(e) = hand_to_kernel(&mut files, &health, &mut rows, &mut frames)
            .and_then(|_| sync_all(&files))
    {
        health.set_fault(classify(&e));
    }
}

/// Write one record into its file's buffer.
fn write_record(
    files: &mut Files,
    line: &mut String,
    rec: Record,
    n_extra: usize,
    rows: &mut u64,
    frames: &mut u64,
) -> io::Result<()> {
    match rec {
        Record::Row(r) => {
            line.clear();
            row::format(line, &r, n_extra);
            *rows += 1;
            files.samples.write_all(line.as_bytes())
        }
        Record::Frame(ts, f) => {
            *frames += 1;
            files.bus.write(ts, &f)
        }
        Record::Event(e) => serde_json::to_string(&e)
            .map_err(io::Error::other)
            .and_then(|s| {
                files.events.write_all(s.as_bytes())?;
                files.events.write_all(b"\n")
            }),
        Record::Meta(m) => write_meta(&files.dir, &m),
    }
}

/// Hand the buffered data to the kernel (no sync): from here a crash of the process loses none
/// of it.
fn hand_to_kernel(
    files: &mut Files,
    health: &RecorderHealth,
    rows: &mut u64,
    frames: &mut u64,
) -> io::Result<()> {
    files.samples.flush()?;
    files.events.flush()?;
    files.bus.flush()?;
    health.add_rows(std::mem::take(rows));
    health.add_frames(std::mem::take(frames));
    Ok(())
}

/// Sync the files to the disk (what a power loss would otherwise take).
fn sync_all(files: &Files) -> io::Result<()> {
    files.samples.get_ref().sync_data()?;
    files.events.get_ref().sync_data()?;
    files.bus.get_ref().get_ref().sync_data()
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocols::{Phase, Sample};

    fn tmpdir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("tbm-rec-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        d
    }

    fn sample(cycle: u64) -> Sample {
        Sample {
            cycle,
            t_s: cycle as f64 * 0.02,
            torque_a_nm: Some(cycle as f64 * 0.1),
            angle_a_deg: Some(-50.0),
            ..Default::default()
        }
    }

    #[test]
    fn writes_a_readable_trial_folder() {
        let dir = tmpdir("ok");
        let rec = Recorder::create(
            &dir,
            &TrialMeta {
                subject: "s01".into(),
                ..Default::default()
            },
            RecorderOptions::default(),
        )
        .unwrap();
        for c in 0..100 {
            rec.try_record(Record::Row(Row::new(sample(c), Phase::Flexion, 0, "armed")))
                .unwrap();
            rec.try_record(Record::Frame(
                Duration::from_secs(1),
                CanFrame::std(0x80, &[]).unwrap(),
            ))
            .unwrap();
        }
        rec.try_record(Record::Event(Event::Note {
            cycle: 99,
            t_s: 1.98,
            text: "done".into(),
        }))
        .unwrap();
        assert_eq!(rec.finish(), None);
        let s = analysis::trial::read_trial_dir(&dir).unwrap();
        assert_eq!(s.t_s.len(), 100);
        let log = fs::read_to_string(dir.join("bus.log")).unwrap();
        assert_eq!(log.lines().count(), 100);
        let ev = fs::read_to_string(dir.join("events.jsonl")).unwrap();
        assert!(ev.contains("\"event\":\"note\""), "{ev}");
        let meta: TrialMeta =
            serde_json::from_str(&fs::read_to_string(dir.join("trial.json")).unwrap()).unwrap();
        assert_eq!(meta.subject, "s01");
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn never_overwrites_a_trial() {
        let dir = tmpdir("exists");
        let r = Recorder::create(&dir, &TrialMeta::default(), RecorderOptions::default()).unwrap();
        drop(r);
        assert!(matches!(
            Recorder::create(&dir, &TrialMeta::default(), RecorderOptions::default()),
            Err(TrialDirError::Exists(_))
        ));
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_full_queue_is_reported_not_blocking() {
        let dir = tmpdir("full");
        let rec = Recorder::create(
            &dir,
            &TrialMeta::default(),
            RecorderOptions {
                queue_len: 16,
                ..Default::default()
            },
        )
        .unwrap();
        // Far more than the queue holds, faster than any disk: some must be refused, none block.
        let refused = (0..100_000)
            .filter(|&c| {
                rec.try_record(Record::Row(Row::new(sample(c), Phase::Idle, 0, "armed")))
                    .is_err()
            })
            .count();
        assert!(refused > 0);
        drop(rec);
        let _ = fs::remove_dir_all(&dir);
    }

    /// A full disk, made real with /dev/full (every write fails with ENOSPC): rows written
    /// before reach the disk intact, the fault is reported as DiskFull, and writing stops.
    #[test]
    fn a_full_disk_is_reported_and_keeps_what_was_written() {
        let Ok(full) = OpenOptions::new().write(true).open("/dev/full") else {
            eprintln!("SKIPPED full-disk test: /dev/full cannot be opened");
            return;
        };
        let dir = tmpdir("enospc");
        fs::create_dir_all(&dir).unwrap();
        let mut samples = BufWriter::new(create(&dir.join("samples.csv")).unwrap());
        samples.write_all(b"header\n").unwrap();
        let files = Files {
            samples,
            events: BufWriter::new(create(&dir.join("events.jsonl")).unwrap()),
            bus: LogWriter::new(BufWriter::new(full), "vcan0"),
            dir: dir.clone(),
        };
        let health = Arc::new(RecorderHealth::default());
        let (tx, rx) = mpsc::sync_channel(1024);
        let h = health.clone();
        let t = thread::spawn(move || run(rx, files, h, 0, Duration::from_millis(1)));
        for c in 0..10 {
            tx.send(Record::Row(Row::new(sample(c), Phase::Idle, 0, "armed")))
                .unwrap();
        }
        // Let the rows be flushed before the disk "fills up".
        while health.rows_written() < 10 {
            thread::sleep(Duration::from_millis(1));
        }
        for _ in 0..10 {
            tx.send(Record::Frame(
                Duration::ZERO,
                CanFrame::std(0x80, &[]).unwrap(),
            ))
            .unwrap();
        }
        while health.fault().is_none() {
            thread::sleep(Duration::from_millis(1));
        }
        for c in 10..20 {
            let _ = tx.send(Record::Row(Row::new(sample(c), Phase::Idle, 0, "armed")));
        }
        drop(tx);
        t.join().unwrap();
        assert_eq!(health.fault(), Some(RecorderFault::DiskFull));
        let text = fs::read_to_string(dir.join("samples.csv")).unwrap();
        assert_eq!(
            text.lines().count(),
            11,
            "header and the 10 rows before the fault, intact"
        );
        let _ = fs::remove_dir_all(&dir);
    }
}
