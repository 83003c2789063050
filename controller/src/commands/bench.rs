//! `tbm bench ...`: measurements that print their numbers (timing claims live here, not in tests).

use std::{
    io::{BufRead, BufReader},
    process::{Command, Stdio},
    time::Duration,
};

use anyhow::{Context, bail};
use clap::Subcommand;
use firmware_bridge::bus::{
    self, AttachOptions,
    exchange::{ExchangeReport, run_receiver, run_sender},
    shm::MAX_QUEUE_LEN,
};

/// Benchmarks.
#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// One-way latency between two processes over `virtual:` at a fixed rate, then the peak rate.
    Bus {
        /// Seconds of latency probes.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
        /// Probe rate.
        #[arg(long, default_value_t = 1000.0)]
        rate_hz: f64,
        /// Frames in the full-speed flood.
        #[arg(long, default_value_t = 100_000)]
        flood: u32,
        /// Bus to measure (default: a private virtual bus).
        #[arg(long)]
        bus: Option<String>,
        /// Receiver polls this many microseconds before sleeping (0: sleeps at once).
        #[arg(long, default_value_t = 0)]
        spin_us: u64,
    },
    /// The real-time loop on the embedded plant: wake-up lateness and last PDO to RPDOs; with
    /// `--paced`, the paced lock-step's rate and cycle intervals instead.
    Loop {
        /// Seconds to run.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Paced lock-step (as `tbm` in a terminal runs the simulated plant).
        #[arg(long)]
        paced: bool,
        /// The bus map (TOML) of the controller and the embedded plant (default: built in).
        #[arg(long, value_name = "FILE")]
        busmap: Option<std::path::PathBuf>,
    },
    /// This machine's own scheduling gaps: a thread spinning on the clock, at real-time priority
    /// where granted; the floor under every latency the other benches measure.
    Machine {
        /// Seconds to spin.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
        /// Spin at normal priority (no SCHED_FIFO, so no real-time throttling).
        #[arg(long)]
        normal: bool,
    },
    /// The receiving side of `tbm bench bus` (started by it).
    #[command(hide = true)]
    BusPeer {
        /// Bus to attach to.
        #[arg(long)]
        bus: String,
        /// As for `bench bus`.
        #[arg(long, default_value_t = 0)]
        spin_us: u64,
    },
}

/// Run a benchmark.
pub fn run(cmd: BenchCommand) -> anyhow::Result<()> {
    match cmd {
        BenchCommand::Loop {
            seconds,
            paced,
            busmap,
        } => super::bench_loop::run(seconds, paced, busmap.as_deref()),
        BenchCommand::Machine { seconds, normal } => super::bench_machine::run(seconds, normal),
        BenchCommand::BusPeer { bus, spin_us } => {
            let mut b = bus::open(
                &bus,
                &AttachOptions {
                    queue_len: MAX_QUEUE_LEN,
                    node_name: "bench-rx".into(),
                    spin: Duration::from_micros(spin_us),
                    ..Default::default()
                },
            )?;
            println!("ready");
            let report = run_receiver(b.as_mut(), Duration::from_secs(30))?;
            println!("report {}", serde_json::to_string(&report)?);
            Ok(())
        }
        BenchCommand::Bus {
            seconds,
            rate_hz,
            flood,
            bus,
            spin_us,
        } => {
            let url =
                bus.unwrap_or_else(|| format!("virtual:bench{}", std::process::id() % 100_000));
            let mut child = Command::new(std::env::current_exe()?)
                .args([
                    "bench",
                    "bus-peer",
                    "--bus",
                    &url,
                    "--spin-us",
                    &spin_us.to_string(),
                ])
                .stdout(Stdio::piped())
                .spawn()
                .context("cannot start the receiving process")?;
            let mut out = BufReader::new(child.stdout.take().context("no child stdout")?);
            let mut line = String::new();
            out.read_line(&mut line)?;
            if line.trim() != "ready" {
                bail!("receiver did not start: {line:?}");
            }
            let mut tx = bus::open(
                &url,
                &AttachOptions {
                    node_name: "bench-tx".into(),
                    ..Default::default()
                },
            )?;
            let probes = (seconds * rate_hz).round().max(1.0) as u32;
            eprintln!(
                "tbm bench bus: {url}, {probes} probes at {rate_hz} Hz, then {flood} frames at full speed"
            );
            run_sender(tx.as_mut(), probes, rate_hz, flood)?;
            let mut report = None;
            line.clear();
            while out.read_line(&mut line)? > 0 {
                if let Some(json) = line.trim().strip_prefix("report ") {
                    report = Some(serde_json::from_str::<ExchangeReport>(json)?);
                }
                line.clear();
            }
            child.wait()?;
            let r = report.context("receiver gave no report")?;
            print_report(&url, rate_hz, spin_us, &r);
            Ok(())
        }
    }
}

fn print_report(url: &str, rate_hz: f64, spin_us: u64, r: &ExchangeReport) {
    let q = |p| r.latency_quantile_us(p).unwrap_or(f64::NAN);
    println!(
        "bus {url}: one-way latency between two processes at {rate_hz:.0} Hz ({} probes, receiver polls {spin_us} us before sleeping)",
        r.latencies_us.len()
    );
    println!("  p50 {:8.1} us", q(0.5));
    println!("  p99 {:8.1} us   (aim: < 100 us)", q(0.99));
    println!("  max {:8.1} us", q(1.0));
    println!(
        "peak rate: {:.0} frames/s; {} of {} received, {} reordered, {} dropped",
        r.flood_rate_hz(),
        r.flood_received,
        r.flood_expected,
        r.flood_reordered,
        r.dropped
    );
}
