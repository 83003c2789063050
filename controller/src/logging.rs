//! Log setup for the `tbm` binaries: `tracing` to stderr (to a file while the terminal UI runs),
//! `RUST_LOG` overrides the default, and
//! iceoryx2's own log (target `iceoryx2_bb_loggers`) kept off the operator's terminal unless asked.
//!
//! Lines reach stderr through `tracing-appender`'s worker thread: the real-time thread that logs a
//! trip only queues the line, so a stalled terminal or a full pipe (`tbm run | less`) never holds
//! up a cycle. A line the full queue cannot take is dropped and counted, never waited for.

use std::io::IsTerminal as _;

use tracing_subscriber::EnvFilter;

/// The default filter: our info, iceoryx2 silent.
pub const DEFAULT_FILTER: &str = "info,iceoryx2_bb_loggers=off";

/// Install the global subscriber. Safe to call once per process. Keep the guard until the end
/// of `main`: dropping it writes out what is still queued.
#[must_use = "dropping the guard at once would lose queued log lines"]
pub fn init() -> tracing_appender::non_blocking::WorkerGuard {
    install(std::io::stderr(), std::io::stderr().is_terminal())
}

/// Install the global subscriber writing to the file at `path` (appended, created 0600): the
/// terminal UI's own process, whose lines would otherwise draw over its screen.
#[must_use = "dropping the guard at once would lose queued log lines"]
pub fn init_file(
    path: &std::path::Path,
) -> std::io::Result<tracing_appender::non_blocking::WorkerGuard> {
    use std::os::unix::fs::OpenOptionsExt as _;
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .mode(0o600)
        .open(path)?;
    Ok(install(file, false))
}

fn install<W: std::io::Write + Send + 'static>(
    out: W,
    ansi: bool,
) -> tracing_appender::non_blocking::WorkerGuard {
    let filter =
        EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(DEFAULT_FILTER));
    let (writer, guard) = tracing_appender::non_blocking(out);
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(writer)
        .with_target(false)
        // Colours only on a terminal: a log file (the operator set-up's controller log) stays text.
        .with_ansi(ansi)
        // A closed stderr (`tbm ... 2>&1 | head`) must not turn every log line into a panic.
        .log_internal_errors(false)
        .try_init();
    guard
}
