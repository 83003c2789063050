//! `tbm bus ...`: the socketcand gateway, a candump-format dump, replay of a `bus.log`, the
//! frame-for-frame comparison of a node's log with a log of the whole bus, and the scan of the
//! nodes that answer against the bus map.

use std::{
    fs::File,
    io::{BufReader, Write},
    net::SocketAddr,
    path::PathBuf,
    sync::{Arc, atomic::AtomicBool},
    time::{Duration, Instant, SystemTime, UNIX_EPOCH},
};

use anyhow::{Context, bail};
use clap::Subcommand;
use controller::scan::{OBJECTS, Scanner};
use firmware_bridge::{
    bus::{self, AttachOptions, BusEvent, BusUrl},
    busmap::BusMap,
    gateway::{Gateway, GatewayConfig},
    log::{LogEntry, LogWriter, ReplayPace, compare, read_log, replay},
};

/// A line for the operator on stderr; a closed stderr is not an error worth dying for.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

/// Bus tools.
#[derive(Debug, Subcommand)]
pub enum BusCommand {
    /// Serve a bus to socketcand clients (python-can `interface="socketcand"`), raw mode.
    ///
    /// Loopback only, and only to clients of this user: the owner of each connecting socket is
    /// looked up in the kernel's socket table (/proc/net/tcp, tcp6), and any other user is sent
    /// `< error connection refused ... >` and logged, unless named by --allow-uid. A client opens
    /// the channel named after the bus: NAME for `virtual:NAME`, IFACE for `socketcan:IFACE`
    /// (python-can: `channel="NAME"`).
    #[command(verbatim_doc_comment)]
    Gateway {
        /// The bus to bridge (`virtual:NAME`, `socketcan:IFACE`).
        #[arg(long)]
        bus: String,
        /// Loopback address to listen on.
        #[arg(long, default_value = "127.0.0.1:29536")]
        listen: SocketAddr,
        /// Allow bridging a hardware (socketcan) bus, listen-only.
        #[arg(long)]
        allow_hardware: bool,
        /// Also let clients send onto a hardware bus (bypasses the controller's safety layers).
        #[arg(long, requires = "allow_hardware")]
        allow_hardware_send: bool,
        /// Also serve the clients of this user (a uid; repeat for more).
        #[arg(long = "allow-uid", value_name = "UID")]
        allow_uids: Vec<u32>,
    },
    /// Print every frame of a bus as candump -l lines.
    Dump {
        /// The bus to read.
        #[arg(long)]
        bus: String,
        /// Stop after this many frames.
        #[arg(long)]
        count: Option<u64>,
        /// Stop after this many seconds.
        #[arg(long)]
        seconds: Option<f64>,
    },
    /// Send the frames of a bus.log onto a bus.
    Replay {
        /// The bus to send on.
        #[arg(long)]
        bus: String,
        /// The log (candump -l format).
        log: PathBuf,
        /// As fast as possible instead of at the recorded pace.
        #[arg(long)]
        fast: bool,
    },
    /// List the nodes that answer (NMT state from their heartbeats; device type, error register,
    /// heartbeat time, name, software version and identity 0x1018 over SDO) against what the bus
    /// map expects; exit 1 when the bus differs. Sends SDO reads (and the aborts of unanswered
    /// ones), never an NMT command; asks nothing when a master runs the bus and stops at once when
    /// one shows (a SYNC, an NMT command or an SDO request from elsewhere).
    Scan {
        /// The bus to scan (`socketcan:IFACE`, `virtual:NAME`).
        #[arg(long)]
        bus: String,
        /// The bus map to compare with (default: the built-in map).
        #[arg(long, value_name = "FILE")]
        busmap: Option<PathBuf>,
        /// How long to listen for heartbeats before asking, ms.
        #[arg(long, default_value_t = 350)]
        listen_ms: u64,
        /// JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Check that each LOG (a trial's bus.log) agrees frame for frame with REFERENCE, a log of the
    /// whole bus (e.g. `candump -L vcan0`); exit 1 when one does not.
    Compare {
        /// The log of the whole bus (candump -l / -L format).
        reference: PathBuf,
        /// Node logs to find in it.
        #[arg(required = true)]
        logs: Vec<PathBuf>,
        /// How far (in frames) two frames of different senders may be interleaved differently; a
        /// node logs a received frame when it reads it, which can be after frames it sent since.
        #[arg(long, default_value_t = 256)]
        window: usize,
    },
}

/// Run a bus subcommand.
pub fn run(cmd: BusCommand) -> anyhow::Result<()> {
    match cmd {
        BusCommand::Gateway {
            bus,
            listen,
            allow_hardware,
            allow_hardware_send,
            allow_uids,
        } => {
            let gw = Gateway::bind(GatewayConfig {
                bus_url: bus.clone(),
                listen,
                allow_hardware,
                allow_hardware_send,
                max_clients: 8,
                allowed_uids: allow_uids,
            })?;
            let mode = if gw.is_listen_only() {
                "listen-only"
            } else {
                "send and receive"
            };
            say!(
                "tbm bus gateway: {bus} on {} ({mode}); no discovery beacon",
                gw.local_addr()?
            );
            gw.serve(Arc::new(AtomicBool::new(false)))?;
            Ok(())
        }
        BusCommand::Dump {
            bus,
            count,
            seconds,
        } => dump(&bus, count, seconds),
        BusCommand::Compare {
            reference,
            logs,
            window,
        } => compare_logs(&reference, &logs, window),
        BusCommand::Scan {
            bus,
            busmap,
            listen_ms,
            json,
        } => scan(
            &bus,
            busmap.as_deref(),
            Duration::from_millis(listen_ms),
            json,
        ),
        BusCommand::Replay { bus, log, fast } => {
            let file =
                File::open(&log).with_context(|| format!("cannot open {}", log.display()))?;
            let (entries, torn) =
                read_log(BufReader::new(file)).with_context(|| format!("{}", log.display()))?;
            if let Some(t) = torn {
                say!("tbm bus replay: {}: {t}", log.display());
            }
            let mut b = bus::open(&bus, &AttachOptions::default())?;
            let start = Instant::now();
            let pace = if fast {
                ReplayPace::AsFastAsPossible
            } else {
                ReplayPace::Recorded
            };
            let sent = replay(&entries, b.as_mut(), pace, |offset| {
                let due = start + offset;
                let now = Instant::now();
                if due > now {
                    std::thread::sleep(due - now);
                }
            })?;
            say!(
                "tbm bus replay: {sent} frames sent in {:.3} s",
                start.elapsed().as_secs_f64()
            );
            Ok(())
        }
    }
}

fn dump(url: &str, count: Option<u64>, seconds: Option<f64>) -> anyhow::Result<()> {
    let parsed: BusUrl = url.parse()?;
    let mut b = bus::open(
        url,
        &AttachOptions {
            node_name: "dump".into(),
            ..Default::default()
        },
    )?;
    let stdout = std::io::stdout();
    let mut w = LogWriter::new(stdout.lock(), parsed.name());
    let end = seconds.map(|s| Instant::now() + Duration::from_secs_f64(s.max(0.0)));
    let mut n = 0u64;
    loop {
        if count.is_some_and(|c| n >= c) || end.is_some_and(|e| Instant::now() >= e) {
            break;
        }
        match b.recv(Duration::from_millis(100))? {
            Some(BusEvent::Frame(f)) | Some(BusEvent::Error(_, f)) => {
                let ts = SystemTime::now()
                    .duration_since(UNIX_EPOCH)
                    .unwrap_or_default();
                w.write(ts, &f)?;
                w.flush()?;
                n += 1;
            }
            Some(BusEvent::Overflow { dropped }) => {
                say!("tbm bus dump: {dropped} frames dropped (receive queue full)");
            }
            None => {}
        }
    }
    if n == 0 && count.is_some() {
        bail!("no frames seen on {url}");
    }
    std::io::stdout().flush()?;
    Ok(())
}

fn read_entries(path: &std::path::Path) -> anyhow::Result<Vec<LogEntry>> {
    let file = File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    let (entries, torn) =
        read_log(BufReader::new(file)).with_context(|| format!("{}", path.display()))?;
    if let Some(t) = torn {
        say!("tbm bus compare: {}: {t}", path.display());
    }
    Ok(entries)
}

fn compare_logs(
    reference: &std::path::Path,
    logs: &[PathBuf],
    window: usize,
) -> anyhow::Result<()> {
    let bus = read_entries(reference)?;
    let mut failed = 0;
    for path in logs {
        let log = read_entries(path)?;
        let c = compare(&bus, &log, window);
        let verdict = if c.agrees() { "agrees" } else { "DISAGREES" };
        say!(
            "tbm bus compare: {} {verdict} with {}: {}/{} frames matched in reference lines {}..{}, \
             {} not on the bus, {} missed, max displacement {}",
            path.display(),
            reference.display(),
            c.matched,
            c.log_frames,
            c.span.start + 1,
            c.span.end,
            c.not_on_bus.len(),
            c.missed_by_log.len(),
            c.max_displacement
        );
        for &i in c.not_on_bus.iter().take(5) {
            say!(
                "  not on the bus: log line {} {}",
                i + 1,
                frame_text(&log[i])
            );
        }
        for &j in c.missed_by_log.iter().take(5) {
            say!(
                "  missed by the log: reference line {} {}",
                j + 1,
                frame_text(&bus[j])
            );
        }
        if !c.agrees() {
            failed += 1;
        }
    }
    if failed > 0 {
        bail!(
            "{failed} of {} logs disagree with {}",
            logs.len(),
            reference.display()
        );
    }
    Ok(())
}

fn frame_text(e: &LogEntry) -> String {
    firmware_bridge::log::format_line(e.timestamp, &e.iface, &e.frame)
}

/// `tbm bus scan`: the [`Scanner`] core over a bus, bounded in time: the listening, then every
/// read's SDO timeout once more, then it reports whatever it has.
fn scan(
    url: &str,
    busmap: Option<&std::path::Path>,
    listen: Duration,
    json: bool,
) -> anyhow::Result<()> {
    let map = BusMap::load(busmap)?;
    let sdo_timeout = Duration::from_millis(u64::from(map.master.sdo_timeout_ms.max(1)));
    let mut b = bus::open(
        url,
        &AttachOptions {
            node_name: "tbm-scan".into(),
            queue_len: 4096,
            ..Default::default()
        },
    )?;
    let start = Instant::now();
    let mut scanner = Scanner::new(&map, Duration::ZERO, listen, sdo_timeout);
    let deadline = listen + sdo_timeout * (OBJECTS.len() as u32 + 2);
    // A frame the interface's queue had no room for (ENOBUFS: 127 requests go out at once),
    // sent again on the next turn.
    let mut held: Option<firmware_bridge::frame::CanFrame> = None;
    while !scanner.is_done() && start.elapsed() < deadline {
        while let Some(f) = held.take().or_else(|| scanner.poll_transmit()) {
            match b.send(&f) {
                Ok(()) => {}
                Err(e) if e.kind == firmware_bridge::bus::BusErrorKind::TxQueueFull => {
                    held = Some(f);
                    break;
                }
                Err(e) => return Err(e.into()),
            }
        }
        let now = start.elapsed();
        let wait = scanner
            .poll_timeout()
            .map_or(Duration::from_millis(10), |t| t.saturating_sub(now))
            .clamp(Duration::from_millis(1), Duration::from_millis(10));
        if let Some(BusEvent::Frame(f)) = b.recv(wait)? {
            scanner.handle_frame(&f, start.elapsed());
        }
        scanner.handle_timeout(start.elapsed());
    }
    let report = scanner.report();
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.render());
    }
    if report.master_running {
        bail!("a master runs this bus: stop it (tbm run) to scan");
    }
    if !report.is_ok() {
        bail!(
            "the bus differs from the bus map {}",
            busmap.map_or("(built in)".to_string(), |p| p.display().to_string())
        );
    }
    Ok(())
}
