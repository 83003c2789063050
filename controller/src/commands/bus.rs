//! `tbm bus ...`: the socketcand gateway, a candump-format dump, and replay of a `bus.log`.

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
use firmware_bridge::{
    bus::{self, AttachOptions, BusEvent, BusUrl},
    gateway::{Gateway, GatewayConfig},
    log::{LogWriter, ReplayPace, read_log, replay},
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
}

/// Run a bus subcommand.
pub fn run(cmd: BusCommand) -> anyhow::Result<()> {
    match cmd {
        BusCommand::Gateway {
            bus,
            listen,
            allow_hardware,
            allow_hardware_send,
        } => {
            let gw = Gateway::bind(GatewayConfig {
                bus_url: bus.clone(),
                listen,
                allow_hardware,
                allow_hardware_send,
                max_clients: 8,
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
