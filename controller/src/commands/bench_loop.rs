//! `tbm bench loop`: the real-time loop against the embedded plant, measured; `--paced`: the
//! paced lock-step's rate and the wall time between its cycles.

use std::{
    sync::{Arc, atomic::AtomicBool},
    time::{Duration, Instant},
};

use controller::{
    control::Control,
    executor::{Executor, Presence, TrialSettings},
    plant::EmbeddedPlant,
    rt::{CycleHandler, CycleInfo, CycleLoop, Decision, Timing, spawn_rt},
};
use firmware_bridge::{
    bus::{self, AttachOptions},
    busmap::BusMap,
    frame::CanFrame,
};
use protocols::Sample;
use safety::Limits;

/// The executor, with each cycle's timing kept.
struct Measured {
    inner: Executor,
    cycles_left: u64,
    lateness_us: Vec<f64>,
    pdo_to_rpdo_us: Vec<f64>,
    /// Wall time at each cycle's decision.
    decided_at: Vec<Instant>,
}

impl CycleHandler for Measured {
    fn on_cycle(&mut self, sample: &Sample, info: &CycleInfo) -> Decision {
        self.decided_at.push(Instant::now());
        self.inner.on_cycle(sample, info)
    }
    fn on_frame(&mut self, wall: Duration, frame: &CanFrame) {
        self.inner.on_frame(wall, frame);
    }
    fn on_rpdos_sent(&mut self, since_last_pdo: Option<Duration>, info: &CycleInfo) {
        self.cycles_left = self.cycles_left.saturating_sub(1);
        self.lateness_us.push(info.lateness.as_secs_f64() * 1e6);
        if let Some(d) = since_last_pdo
            && info.complete
        {
            self.pdo_to_rpdo_us.push(d.as_secs_f64() * 1e6);
        }
    }
    fn finished(&self) -> bool {
        self.cycles_left == 0
    }
}

fn quantiles(v: &mut [f64]) -> (f64, f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    (q(0.5), q(0.99), q(1.0))
}

/// Run the loop for `seconds` in real time on the embedded plant and print the numbers.
pub fn run(seconds: f64, paced: bool, busmap: Option<&std::path::Path>) -> anyhow::Result<()> {
    let timing = if paced {
        Timing::LockStep {
            guard: Duration::from_secs(2),
            paced: true,
        }
    } else {
        Timing::RealTime {
            collect: Duration::from_millis(15),
        }
    };
    let url = format!("virtual:lb{}", std::process::id() % 100_000);
    let map = BusMap::load(busmap)?;
    let plant = EmbeddedPlant::start(&url, paced, "default", None, None, &map)?;
    let mut control = Control::new(&map, true)?;
    let settings = TrialSettings {
        out_dir: std::env::temp_dir(),
        simulated: true,
        bus_url: url.clone(),
        bus_iface: "bench".into(),
        sim_columns: controller::bridge::sim_columns(&map),
        busmap: serde_json::to_value(&map).unwrap_or_default(),
        commissioning: serde_json::Value::Null,
        timing,
    };
    let executor = Executor::new(Limits::default(), settings, Presence::Headless)?;
    let mut bus = bus::open(
        &url,
        &AttachOptions {
            node_name: "tbm-bench".into(),
            queue_len: 4096,
            ..Default::default()
        },
    )?;
    let cycles = (seconds * 50.0).round().max(10.0) as u64;
    let stop = Arc::new(AtomicBool::new(false));
    let rt = spawn_rt(
        "tbm-rt-bench",
        !paced,
        controller::rt::LOOP_PRIORITY,
        move |setup| {
            let mut h = Measured {
                inner: executor,
                cycles_left: cycles,
                lateness_us: Vec::with_capacity(cycles as usize),
                pdo_to_rpdo_us: Vec::with_capacity(cycles as usize),
                decided_at: Vec::with_capacity(cycles as usize),
            };
            let l = CycleLoop {
                period: Duration::from_millis(20),
                timing,
            };
            let report = l.run(bus.as_mut(), &mut control, &mut h, &stop);
            (setup, report, h)
        },
    )?;
    let (setup, report, mut h) = rt
        .join()
        .map_err(|_| anyhow::anyhow!("the loop thread panicked"))?;
    let report = report?;
    drop(plant);
    let mut interval_ms: Vec<f64> = h
        .decided_at
        .windows(2)
        .map(|w| (w[1] - w[0]).as_secs_f64() * 1e3)
        .collect();
    let span_s = match (h.decided_at.first(), h.decided_at.last()) {
        (Some(a), Some(b)) => (*b - *a).as_secs_f64(),
        _ => f64::NAN,
    };
    let rate_hz = (h.decided_at.len().saturating_sub(1)) as f64 / span_s;
    let (i50, i99, imax) = quantiles(&mut interval_ms);
    if paced {
        println!(
            "tbm bench loop --paced: {} cycles of paced lock-step on the embedded plant ({})",
            report.cycles,
            setup.describe()
        );
        println!("  rate {rate_hz:6.2} cycles/s of wall time   (aim 50, never more)");
        println!(
            "  between decisions     p50 {i50:8.2} ms  p99 {i99:8.2} ms  max {imax:8.2} ms   (aim: 20 ms)"
        );
        println!(
            "  cycles started a period or more late {}, incomplete cycles {} (lock-step: no overruns)",
            report.pace_slips, report.incomplete_cycles
        );
        return Ok(());
    }
    let (l50, l99, lmax) = quantiles(&mut h.lateness_us);
    let (p50, p99, pmax) = quantiles(&mut h.pdo_to_rpdo_us);
    println!(
        "tbm bench loop: {} cycles at 50 Hz on the embedded plant ({})",
        report.cycles,
        setup.describe()
    );
    println!(
        "  wake-up lateness      p50 {l50:8.1} us  p99 {l99:8.1} us  max {lmax:8.1} us   (aim p99 < 1000 us)"
    );
    println!(
        "  last PDO -> RPDOs out p50 {p50:8.1} us  p99 {p99:8.1} us  max {pmax:8.1} us   ({} complete cycles; aim p99 < 50 us)",
        h.pdo_to_rpdo_us.len()
    );
    println!(
        "  between decisions     p50 {i50:8.2} ms  p99 {i99:8.2} ms  max {imax:8.2} ms   (rate {rate_hz:.2} Hz)"
    );
    println!(
        "  overruns {} ({} cycles missed), incomplete cycles {}",
        report.overruns, report.missed_cycles, report.incomplete_cycles
    );
    // The standard tool at the same period and priority, after the loop (not beside it).
    let priority = setup.fifo_priority.and_then(|p| u8::try_from(p).ok());
    match super::cyclictest::run(report.cycles, priority) {
        Ok(c) => {
            println!(
                "  cyclictest (rt-tests) p50 {:8.1} us  p99 {:8.1} us  max {:8.1} us   ({} wake-ups at 20 ms, {}, run after the loop)",
                c.p50_us,
                c.p99_us,
                c.max_us,
                c.samples,
                match priority {
                    Some(p) => format!("SCHED_FIFO {p}"),
                    None => "normal scheduling".into(),
                }
            );
            println!(
                "  wake-up lateness tbm / cyclictest: p50 {:.2}  p99 {:.2}   (aim p99 at most 1.5)",
                l50 / c.p50_us,
                l99 / c.p99_us
            );
        }
        Err(e) => println!("  no cyclictest reference: {e}"),
    }
    Ok(())
}
