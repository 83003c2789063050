//! `tbm bench machine`: how much of the time this machine lets a thread run when it asks for it.
//!
//! One thread (SCHED_FIFO where granted, like the control loop) spins on the monotonic clock for a
//! while; every gap between two consecutive readings is time the thread did not run (an interrupt,
//! another task, or on a virtual machine the hypervisor holding the virtual CPU). No user-space
//! program on this machine can react faster than these gaps allow, so they bound what `tbm bench
//! bus` and `tbm bench loop` can show: with gaps of milliseconds, a p99 under 100 us needs the gaps
//! to cover less than 1 % of the time. A thread that spins at SCHED_FIFO is also throttled by the
//! kernel (`sched_rt_runtime_us`: 50 ms of every second by default), which the control loop, which
//! sleeps between cycles, never meets; `--normal` spins at normal priority to tell the two apart.

use std::time::{Duration, Instant};

use controller::rt::spawn_rt;

/// Gap thresholds reported (microseconds).
pub const THRESHOLDS_US: [u64; 4] = [10, 100, 1_000, 10_000];

/// What one spin measured.
pub struct Spin {
    /// What the spinning thread got from the system.
    pub setup: controller::rt::RtSetup,
    /// Clock readings taken.
    pub reads: u64,
    /// Gaps of at least each of [`THRESHOLDS_US`].
    pub counts: [u64; THRESHOLDS_US.len()],
    /// Time lost in those gaps.
    pub lost: [Duration; THRESHOLDS_US.len()],
    /// The longest gap.
    pub max_gap: Duration,
    /// How long it spun.
    pub elapsed: Duration,
}

impl Spin {
    /// Share of the time lost in gaps of at least 100 us.
    pub fn share_over_100us(&self) -> f64 {
        self.lost[1].as_secs_f64() / self.elapsed.as_secs_f64().max(1e-9)
    }
}

/// Spin on the monotonic clock for `span` on a thread of its own (SCHED_FIFO when `fifo` and
/// granted).
pub fn spin(span: Duration, fifo: bool) -> anyhow::Result<Spin> {
    let handle = spawn_rt(
        "bench-machine",
        fifo,
        controller::rt::LOOP_PRIORITY,
        move |setup| {
            let mut counts = [0u64; THRESHOLDS_US.len()];
            let mut lost = [Duration::ZERO; THRESHOLDS_US.len()];
            let mut max_gap = Duration::ZERO;
            let mut reads = 0u64;
            let start = Instant::now();
            let mut last = start;
            loop {
                let now = Instant::now();
                reads += 1;
                let gap = now - last;
                last = now;
                for (i, &t) in THRESHOLDS_US.iter().enumerate() {
                    if gap >= Duration::from_micros(t) {
                        counts[i] += 1;
                        lost[i] += gap;
                    }
                }
                max_gap = max_gap.max(gap);
                if now - start >= span {
                    break;
                }
            }
            Spin {
                setup,
                reads,
                counts,
                lost,
                max_gap,
                elapsed: last - start,
            }
        },
    )?;
    handle
        .join()
        .map_err(|_| anyhow::anyhow!("the spinning thread panicked"))
}

/// Spin for `seconds` (at SCHED_FIFO unless `normal`) and print the gaps.
pub fn run(seconds: f64, normal: bool) -> anyhow::Result<()> {
    anyhow::ensure!(
        seconds.is_finite() && seconds > 0.0 && seconds <= 600.0,
        "--seconds must be in (0, 600]"
    );
    let steal_before = steal_ticks();
    let Spin {
        setup,
        reads,
        counts,
        lost,
        max_gap,
        elapsed,
    } = spin(Duration::from_secs_f64(seconds), !normal)?;
    if normal {
        println!("tbm bench machine: normal scheduling, as asked (--normal)");
    } else {
        println!("tbm bench machine: {}", setup.describe());
    }
    println!(
        "spun {:.2} s, {reads} clock readings ({:.0} ns apart on average)",
        elapsed.as_secs_f64(),
        elapsed.as_nanos() as f64 / reads.max(1) as f64
    );
    println!("gaps (the thread did not run)   count    per s   time lost");
    for (i, &t) in THRESHOLDS_US.iter().enumerate() {
        println!(
            "  >= {:>6} us              {:>9} {:>8.1} {:>9.3} %",
            t,
            counts[i],
            counts[i] as f64 / elapsed.as_secs_f64(),
            100.0 * lost[i].as_secs_f64() / elapsed.as_secs_f64()
        );
    }
    println!("  longest gap: {:.3} ms", max_gap.as_secs_f64() * 1e3);
    if let (Some(a), Some(b)) = (steal_before, steal_ticks()) {
        // USER_HZ is 100 on every Linux ABI this runs on.
        println!(
            "steal time the kernel reports (all CPUs): {:.0} ms",
            (b.saturating_sub(a)) as f64 * 10.0
        );
    }
    if let Ok(rt) = std::fs::read_to_string("/proc/sys/kernel/sched_rt_runtime_us") {
        println!(
            "real-time throttling: sched_rt_runtime_us = {} (of each second; -1: off)",
            rt.trim()
        );
    }
    Ok(())
}

/// The `steal` column of the `cpu` line of /proc/stat (time the hypervisor ran something else).
fn steal_ticks() -> Option<u64> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let line = stat.lines().find(|l| l.starts_with("cpu "))?;
    line.split_whitespace().nth(8)?.parse().ok()
}
