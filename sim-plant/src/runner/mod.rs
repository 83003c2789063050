//! The thin shell around [`SimMachine`]: it owns the bus endpoint and the clock, and nothing else.
//!
//! - Lock-step ([`Pacing::LockStep`]): plant time is `SYNCs x period`. Each SYNC is handled at
//!   the current plant time (TPDOs go out at once), then the physics advances exactly one SYNC
//!   period and the heartbeat deadlines up to the new time run. No SYNC, no time: the plant waits
//!   for the master, however fast or slow it goes, and a run is exactly repeatable. Only when no
//!   SYNC has come for the idle limit ([`DEFAULT_LOCKSTEP_IDLE`], longer than the controller's
//!   per-cycle guard) does plant time run on with the wall clock, so that a dead master is still
//!   noticed by the drives' heartbeat consumers (and their 0x6007 reaction runs); the next SYNC
//!   returns to lock-step.
//! - Real time ([`Pacing::RealTime`]): the physics advances one tick at absolute wall-clock
//!   deadlines (`next += tick`); frames are handled at the wall time they arrive. A late wake-up
//!   catches up by at most [`MAX_CATCH_UP_TICKS`] ticks; beyond that ticks are skipped and
//!   counted, and every fall-behind is reported in the log.
//!
//! Fault injection at run time arrives over the [`control`] channel (a local Unix socket).

pub mod control;
pub mod store;

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

use firmware_bridge::bus::{Bus, BusError, BusEvent};
use firmware_bridge::frame::CanFrame;
use firmware_bridge::log::LogWriter;

use crate::nodes::SimMachine;
use control::{ControlRequest, answer};

/// Most ticks a late runner (real time, or lock-step without SYNC) steps at once to catch up;
/// the rest are skipped.
pub const MAX_CATCH_UP_TICKS: u32 = 5;
/// Lock-step: without a SYNC for this long (wall time), plant time runs on with the wall clock.
pub const DEFAULT_LOCKSTEP_IDLE: Duration = Duration::from_secs(5);
/// How long one receive waits before the runner looks at its stop flag and control channel.
const POLL: Duration = Duration::from_millis(50);

/// How the runner keeps time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pacing {
    /// One SYNC period of physics per SYNC received.
    LockStep,
    /// Physics paced by the wall clock, one `tick` per deadline.
    RealTime {
        /// Physics step and deadline period.
        tick: Duration,
    },
}

/// What a run did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RunReport {
    /// SYNCs handled.
    pub syncs: u64,
    /// Frames received.
    pub frames_in: u64,
    /// Frames sent.
    pub frames_out: u64,
    /// Frames that could not be sent while the bus was down (bus-off, the interface down).
    pub frames_lost: u64,
    /// Real time: deadlines missed (late wake-ups, in ticks).
    pub missed_ticks: u64,
    /// Real time: ticks skipped beyond the catch-up limit (physics time lags wall time by these).
    pub skipped_ticks: u64,
    /// Real time: the worst wake-up lateness.
    pub max_lateness: Duration,
}

/// The runner: a machine on a bus.
pub struct Runner<'a> {
    machine: SimMachine,
    bus: &'a mut dyn Bus,
    pacing: Pacing,
    control: Option<Receiver<ControlRequest>>,
    log: Option<LogWriter<Box<dyn Write + Send>>>,
    max_syncs: Option<u64>,
    idle: Option<Duration>,
    report: RunReport,
    /// The bus failed and has not carried a frame since (logged once per outage).
    bus_down: bool,
    /// Where the nodes' stored parameters are kept.
    store: Option<store::ParameterFiles>,
}

impl<'a> Runner<'a> {
    /// A runner for `machine` on `bus`.
    pub fn new(machine: SimMachine, bus: &'a mut dyn Bus, pacing: Pacing) -> Self {
        Self {
            machine,
            bus,
            pacing,
            control: None,
            log: None,
            max_syncs: None,
            idle: Some(DEFAULT_LOCKSTEP_IDLE),
            report: RunReport::default(),
            bus_down: false,
            store: None,
        }
    }

    /// Keep what the nodes store (0x1010) in these files (load them into the machine first).
    pub fn with_store(mut self, files: store::ParameterFiles) -> Self {
        self.store = Some(files);
        self
    }

    /// Take run-time requests from this channel (see [`control::serve`]).
    pub fn with_control(mut self, requests: Receiver<ControlRequest>) -> Self {
        self.control = Some(requests);
        self
    }

    /// Write every frame seen and sent to a candump log, stamped with plant time (so that two
    /// lock-step runs give identical logs).
    pub fn with_log(mut self, log: LogWriter<Box<dyn Write + Send>>) -> Self {
        self.log = Some(log);
        self
    }

    /// Stop after this many SYNCs.
    pub fn with_max_syncs(mut self, syncs: u64) -> Self {
        self.max_syncs = Some(syncs);
        self
    }

    /// Lock-step: the idle limit after which plant time runs on the wall clock (`None`: never).
    pub fn with_lockstep_idle(mut self, idle: Option<Duration>) -> Self {
        self.idle = idle;
        self
    }

    /// The machine (after a run: its final state).
    pub fn machine(&self) -> &SimMachine {
        &self.machine
    }

    fn log(&mut self, now: Duration, frame: &CanFrame) {
        if let Some(l) = &mut self.log
            && let Err(e) = l.write(now, frame)
        {
            tracing::warn!(error = %e, "bus log write failed; logging stops");
            self.log = None;
        }
    }

    /// Send what the machine has to send. While the bus is down (bus-off, the interface down)
    /// frames are lost, as a CAN controller loses them, and the plant goes on: its nodes keep
    /// their state and their deadlines, and answer again once the bus is back.
    fn flush(&mut self, now: Duration) -> Result<(), BusError> {
        if let Some(files) = &self.store {
            for (node, stored) in self.machine.take_store_changes() {
                match files.save(&node, &stored) {
                    Ok(()) => tracing::info!(node, parameters = stored.len(), "stored"),
                    Err(e) => tracing::error!(node, "cannot keep what it stored: {e}"),
                }
            }
        }
        while let Some(f) = self.machine.poll_transmit() {
            match self.bus.send(&f) {
                Ok(()) => {
                    self.bus_up();
                    self.report.frames_out += 1;
                    self.log(now, &f);
                }
                Err(e) if e.is_transient() => {
                    self.report.frames_lost += 1;
                    self.bus_failed(&e);
                }
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// Receive, riding out a bus that is down (waits out `timeout` instead of spinning).
    fn recv(&mut self, timeout: Duration) -> Result<Option<BusEvent>, BusError> {
        match self.bus.recv(timeout) {
            Ok(event) => {
                if event.is_some() {
                    self.bus_up();
                }
                Ok(event)
            }
            Err(e) if e.is_transient() => {
                self.bus_failed(&e);
                std::thread::sleep(timeout.min(POLL));
                Ok(None)
            }
            Err(e) => Err(e),
        }
    }

    fn bus_failed(&mut self, e: &BusError) {
        if !self.bus_down {
            self.bus_down = true;
            tracing::warn!(error = %e, "the bus is down: frames are lost until it is back");
        }
    }

    fn bus_up(&mut self) {
        if self.bus_down {
            self.bus_down = false;
            tracing::info!(
                lost = self.report.frames_lost,
                "the bus is back (frames lost so far: {})",
                self.report.frames_lost
            );
        }
    }

    fn serve_control(&mut self, now: Duration) {
        let Some(rx) = &self.control else { return };
        let requests: Vec<ControlRequest> = rx.try_iter().collect();
        for r in requests {
            let text = answer(&mut self.machine, &r.line, now);
            let _ = r.reply.send(text);
        }
    }

    fn done(&self, stop: &AtomicBool) -> bool {
        stop.load(Ordering::Relaxed) || self.max_syncs.is_some_and(|m| self.report.syncs >= m)
    }

    /// Run until `stop` is set (or the SYNC limit is reached).
    pub fn run(&mut self, stop: &AtomicBool) -> Result<RunReport, BusError> {
        match self.pacing {
            Pacing::LockStep => self.run_lockstep(stop)?,
            Pacing::RealTime { tick } => self.run_realtime(tick, stop)?,
        }
        if let Some(l) = &mut self.log {
            let _ = l.flush();
        }
        Ok(self.report)
    }

    fn run_lockstep(&mut self, stop: &AtomicBool) -> Result<(), BusError> {
        let period = self.machine.sync_period();
        let mut now = Duration::ZERO;
        self.machine.boot(now);
        self.flush(now)?;
        let mut last_sync = Instant::now();
        let mut free_since: Option<Instant> = None;
        let mut warned_behind = false;
        while !self.done(stop) {
            self.serve_control(now);
            self.flush(now)?;
            match self.recv(POLL)? {
                Some(BusEvent::Frame(f)) => {
                    self.report.frames_in += 1;
                    self.log(now, &f);
                    if self.machine.handle_frame(&f, now) {
                        self.report.syncs += 1;
                        last_sync = Instant::now();
                        if free_since.take().is_some() {
                            tracing::info!("SYNC again: lock-step resumes");
                        }
                        let lag = self.machine.answer_lag();
                        if !lag.is_zero() {
                            std::thread::sleep(lag);
                        }
                        self.flush(now)?;
                        now += period;
                        self.machine.advance(period, now);
                        self.machine.handle_timeout(now);
                    }
                    self.flush(now)?;
                }
                Some(BusEvent::Error(kind, f)) => {
                    tracing::debug!(?kind, frame = %f, "error frame on the bus");
                }
                Some(BusEvent::Overflow { dropped }) => {
                    tracing::warn!(dropped, "plant receive queue overflowed");
                }
                None => {}
            }
            // No SYNC for the idle limit: plant time follows the wall clock, period by period.
            if let Some(idle) = self.idle
                && last_sync.elapsed() >= idle
            {
                let mark = free_since.get_or_insert_with(|| {
                    tracing::warn!(
                        idle_s = idle.as_secs_f64(),
                        "no SYNC: plant time runs on the wall clock until SYNC returns"
                    );
                    Instant::now()
                });
                // Within the catch-up limit: where a period of physics costs more than a period
                // of wall time (a slow or emulated machine), plant time falls behind rather than
                // the plant stop serving the bus.
                let mut steps = 0;
                while mark.elapsed() >= period && steps < MAX_CATCH_UP_TICKS {
                    *mark += period;
                    now += period;
                    self.machine.advance(period, now);
                    self.machine.handle_timeout(now);
                    steps += 1;
                }
                if mark.elapsed() >= period {
                    let behind = mark.elapsed();
                    *mark = Instant::now();
                    if !warned_behind {
                        warned_behind = true;
                        tracing::warn!(
                            behind_s = behind.as_secs_f64(),
                            "plant time falls behind the wall clock (physics slower than real time)"
                        );
                    }
                }
                self.flush(now)?;
            }
        }
        Ok(())
    }

    fn run_realtime(&mut self, tick: Duration, stop: &AtomicBool) -> Result<(), BusError> {
        let tick = tick.max(Duration::from_micros(100));
        let start = Instant::now();
        let clock = || start.elapsed();
        self.machine.boot(Duration::ZERO);
        self.flush(Duration::ZERO)?;
        let mut next = tick;
        let mut physics_now = Duration::ZERO;
        while !self.done(stop) {
            let t = clock();
            if t < next {
                self.serve_control(t);
                match self.recv((next - t).min(POLL))? {
                    Some(BusEvent::Frame(f)) => {
                        let now = clock();
                        self.report.frames_in += 1;
                        self.log(now, &f);
                        if self.machine.handle_frame(&f, now) {
                            self.report.syncs += 1;
                        }
                    }
                    Some(BusEvent::Error(kind, f)) => {
                        tracing::debug!(?kind, frame = %f, "error frame on the bus");
                    }
                    Some(BusEvent::Overflow { dropped }) => {
                        tracing::warn!(dropped, "plant receive queue overflowed");
                    }
                    None => {}
                }
                self.flush(clock())?;
                continue;
            }
            // A deadline: step the physics, catching up on missed ticks within the limit.
            let late = t - next;
            let missed = u32::try_from(late.as_nanos() / tick.as_nanos()).unwrap_or(u32::MAX);
            if missed > 0 {
                self.report.missed_ticks += u64::from(missed);
                self.report.max_lateness = self.report.max_lateness.max(late);
                tracing::warn!(
                    late_ms = late.as_secs_f64() * 1e3,
                    missed_ticks = missed,
                    "real time: the plant fell behind the wall clock"
                );
            }
            let steps = missed.saturating_add(1);
            let run = steps.min(MAX_CATCH_UP_TICKS);
            self.report.skipped_ticks += u64::from(steps - run);
            for _ in 0..run {
                physics_now += tick;
                self.machine.advance(tick, physics_now);
            }
            physics_now = physics_now.max(t);
            next += tick * steps;
            self.machine.handle_timeout(clock());
            self.flush(clock())?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use firmware_bridge::bus::{BusErrorKind, BusStats};

    use super::*;
    use crate::nodes::MachineConfig;
    use crate::physics::PlantParams;

    /// A bus that delivers an NMT start, then `syncs` SYNCs, and is down (bus-off) for the sends
    /// numbered `down`.
    struct DownBus {
        started: bool,
        syncs: u32,
        sends: u32,
        down: std::ops::Range<u32>,
    }

    impl Bus for DownBus {
        fn send(&mut self, _frame: &CanFrame) -> Result<(), BusError> {
            self.sends += 1;
            if self.down.contains(&self.sends) {
                return Err(BusError::new(
                    BusErrorKind::BusOff,
                    "test",
                    "network is down",
                ));
            }
            Ok(())
        }
        fn recv(&mut self, _timeout: Duration) -> Result<Option<BusEvent>, BusError> {
            if !self.started {
                self.started = true;
                return Ok(Some(BusEvent::Frame(
                    CanFrame::std(0x000, &[0x01, 0x00]).unwrap(),
                )));
            }
            if self.syncs == 0 {
                return Ok(None);
            }
            self.syncs -= 1;
            Ok(Some(BusEvent::Frame(CanFrame::std(0x080, &[]).unwrap())))
        }
        fn stats(&self) -> BusStats {
            BusStats::default()
        }
        fn url(&self) -> &str {
            "test"
        }
    }

    /// A bus that goes down loses the plant's frames, not the plant: the run goes on, and the
    /// nodes' frames flow again once it is back.
    #[test]
    fn the_plant_rides_out_a_bus_that_is_down() {
        let machine =
            SimMachine::new(MachineConfig::new(PlantParams::subject("default").unwrap())).unwrap();
        let mut bus = DownBus {
            started: false,
            syncs: 50,
            sends: 0,
            down: 1..6,
        };
        let report = Runner::new(machine, &mut bus, Pacing::LockStep)
            .with_max_syncs(50)
            .run(&AtomicBool::new(false))
            .expect("a bus that is down does not end the plant");
        assert_eq!(report.syncs, 50);
        assert_eq!(report.frames_lost, 5, "{report:?}");
        // The boot-ups and the first TPDOs were lost; every SYNC after that was answered.
        assert!(report.frames_out > 100, "frames flow again: {report:?}");
        assert_eq!(u64::from(bus.sends), report.frames_out + 5);
    }
}
