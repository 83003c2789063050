//! `tbm bench loop`: the real-time loop against the embedded plant, measured.

use std::{
    sync::{Arc, atomic::AtomicBool},
    time::Duration,
};

use controller::{
    control::Control,
    executor::{Executor, Presence, TrialSettings},
    plant::EmbeddedPlant,
    rt::{CycleHandler, CycleInfo, CycleLoop, Decision, Timing, spawn_rt},
    safety::Limits,
};
use firmware_bridge::{
    bus::{self, AttachOptions},
    busmap::BusMap,
    frame::CanFrame,
};
use protocols::Sample;

/// The executor, with each cycle's timing kept.
struct Measured {
    inner: Executor,
    cycles_left: u64,
    lateness_us: Vec<f64>,
    pdo_to_rpdo_us: Vec<f64>,
}

impl CycleHandler for Measured {
    fn on_cycle(&mut self, sample: &Sample, info: &CycleInfo) -> Decision {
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

/// The bench measures the real-time loop.
const TIMING: Timing = Timing::RealTime {
    collect: Duration::from_millis(15),
};

/// Run the loop for `seconds` in real time on the embedded plant and print the numbers.
pub fn run(seconds: f64) -> anyhow::Result<()> {
    let url = format!("virtual:lb{}", std::process::id() % 100_000);
    let plant = EmbeddedPlant::start(&url, false, "default").map_err(anyhow::Error::msg)?;
    let map = BusMap::builtin();
    let mut control = Control::new(&map, true)?;
    let settings = TrialSettings {
        out_dir: std::env::temp_dir(),
        simulated: true,
        bus_url: url.clone(),
        bus_iface: "bench".into(),
        sim_columns: controller::bridge::sim_columns(&map),
        timing: TIMING,
    };
    let executor = Executor::new(Limits::default(), settings, Presence::Headless)
        .map_err(anyhow::Error::msg)?;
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
    let rt = spawn_rt("tbm-rt-bench", true, 80, move |setup| {
        let mut h = Measured {
            inner: executor,
            cycles_left: cycles,
            lateness_us: Vec::with_capacity(cycles as usize),
            pdo_to_rpdo_us: Vec::with_capacity(cycles as usize),
        };
        let l = CycleLoop {
            period: Duration::from_millis(20),
            timing: TIMING,
        };
        let report = l.run(bus.as_mut(), &mut control, &mut h, &stop);
        (setup, report, h)
    })?;
    let (setup, report, mut h) = rt
        .join()
        .map_err(|_| anyhow::anyhow!("the loop thread panicked"))?;
    let report = report?;
    drop(plant);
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
        "  last PDO -> RPDOs out p50 {p50:8.1} us  p99 {p99:8.1} us  max {pmax:8.1} us   ({} complete cycles; aim p99 < 100 us)",
        h.pdo_to_rpdo_us.len()
    );
    println!(
        "  overruns {} ({} cycles missed), incomplete cycles {}",
        report.overruns, report.missed_cycles, report.incomplete_cycles
    );
    Ok(())
}
