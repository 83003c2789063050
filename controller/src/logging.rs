//! Log setup for the `tbm` binaries: `tracing` to stderr, `RUST_LOG` overrides the default, and
//! iceoryx2's own log (target `iceoryx2_bb_loggers`) kept off the operator's terminal unless asked.

use std::io::IsTerminal as _;

use tracing_subscriber::EnvFilter;

/// The default filter: our info, iceoryx2 silent.
pub const DEFAULT_FILTER: &str = "info,iceoryx2_bb_loggers=off";

/// Install the global subscriber. Safe to call once per process.
pub fn init() {
    let filter =
        EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(DEFAULT_FILTER));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        // Colours only on a terminal: a log file (the operator set-up's controller log) stays text.
        .with_ansi(std::io::stderr().is_terminal())
        // A closed stderr (`tbm ... 2>&1 | head`) must not turn every log line into a panic.
        .log_internal_errors(false)
        .try_init();
}
