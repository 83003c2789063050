//! The thin shell around [`Control`]: one cycle per SYNC period, frames between the bus and the
//! core, the cycle's decision taken by a [`CycleHandler`].
//!
//! - Real time: wake at absolute deadlines ([`Pacer`]), send SYNC, collect the cycle's PDOs until
//!   all have arrived or the collect window closes, decide, send RPDOs.
//! - Lock-step: time is `cycle × period` (the plant advances one period per SYNC); the cycle is
//!   closed when all its PDOs have arrived (and no SDO is in flight), with a wall-clock guard so
//!   that a silent node cannot hang the loop. Same code, deterministic.
//! - Paced lock-step: lock-step whose SYNCs go out no faster than one per period of wall time,
//!   for an operator rehearsing on the simulated plant. A late wake-up delays the simulated time
//!   instead of skipping cycles, so what happens is the same as unpaced, cycle for cycle.

use std::{
    sync::{
        Arc,
        atomic::{AtomicBool, Ordering},
    },
    time::{Duration, Instant, SystemTime, UNIX_EPOCH},
};

use firmware_bridge::{
    bus::{Bus, BusError, BusErrorKind, BusEvent},
    busmap::PerRole,
    canopen::nmt::NmtState,
    frame::CanFrame,
};
use protocols::Sample;

use super::bus_watch::{BusWatch, GIVE_UP_AFTER_CYCLES};
use super::{MonotonicClock, Pacer, Wake};
use crate::bridge::SimValues;
use crate::control::{AxisCommand, Connection, Control, ControlEvent};
use ipc::LoopTiming;
use safety::{BusFault, LadderActions, PerAxis};

/// Lock-step: how long a TPDO that was missing in the previous cycle is still waited for once
/// everything else has arrived (a silent node must not cost the full guard every cycle; the
/// nodes that do answer are always waited for in full).
const DEGRADED_GUARD: Duration = Duration::from_millis(50);

/// Frames taken from the receive queue before a SYNC at most (a full queue; a babbling node
/// sends some 170 frames in a 20 ms cycle at 1 Mbit/s).
const DRAIN_MAX_FRAMES: usize = 4096;

/// How the loop keeps time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Timing {
    /// Absolute deadlines on the monotonic clock; PDOs are awaited at most `collect` after SYNC.
    RealTime {
        /// Collect window after SYNC.
        collect: Duration,
    },
    /// Virtual time advanced by one period per cycle; a cycle waits at most `guard` of wall time.
    LockStep {
        /// Wall-clock guard per cycle.
        guard: Duration,
        /// Start each cycle no earlier than its wall-clock deadline (the operator's pace); the
        /// cycle's time stays virtual.
        paced: bool,
    },
}

impl Timing {
    /// Lock-step (paced or not): the cycle's time is virtual, wall-clock overruns do not exist.
    pub fn is_lockstep(&self) -> bool {
        matches!(self, Self::LockStep { .. })
    }

    /// The kind of timing, as `trial.json` and the operator's status bar name it.
    pub fn kind(&self) -> LoopTiming {
        match self {
            Self::RealTime { .. } => LoopTiming::RealTime,
            Self::LockStep { paced: false, .. } => LoopTiming::LockStep,
            Self::LockStep { paced: true, .. } => LoopTiming::PacedLockStep,
        }
    }
}

/// What the handler learns about a cycle besides the sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleInfo {
    /// Cycle number.
    pub cycle: u64,
    /// The core's connection state.
    pub connection: Connection,
    /// All expected PDOs arrived in time.
    pub complete: bool,
    /// Cycles skipped before this one (real time: late wake-up).
    pub missed_cycles: u32,
    /// Wake-up lateness (real time), zero in lock-step.
    pub lateness: Duration,
    /// From the last PDO of the cycle to the decision (for `tbm bench loop`).
    pub last_pdo_to_decision: Option<Duration>,
    /// The simulation-only values of the cycle, for `samples.csv`'s `sim_` columns only.
    pub sim_values: SimValues,
    /// How long ago each node was last heard, at the cycle's deadline; `None`: never, or not on
    /// this bus.
    pub heartbeat_age: PerRole<Option<Duration>>,
    /// The NMT state each node last announced in its heartbeat; `None`: unknown.
    pub nmt_state: PerRole<Option<NmtState>>,
    /// The worst bus fault since the last decision (a failed send of the last cycle's commands,
    /// this cycle's failed receives and error frames); `None`: the bus is healthy.
    pub bus_fault: Option<BusFault>,
}

/// The cycle's decision: the safety supervisor and the protocol live behind this.
pub trait CycleHandler {
    /// Decide the drive commands for this cycle's sample.
    fn on_cycle(&mut self, sample: &Sample, info: &CycleInfo) -> Decision;
    /// Every frame sent or received, with the wall-clock time (for `bus.log`).
    fn on_frame(&mut self, _wall: Duration, _frame: &CanFrame) {}
    /// Events of the control core (connection, heartbeat loss, ...).
    fn on_event(&mut self, _event: &ControlEvent) {}
    /// The cycle's RPDOs are on the bus: how long after the cycle's last received frame.
    fn on_rpdos_sent(&mut self, _since_last_pdo: Option<Duration>, _info: &CycleInfo) {}
    /// Whether the loop should end after this cycle.
    fn finished(&self) -> bool {
        false
    }
}

/// The handler's output for one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// The command of each drive.
    pub commands: PerAxis<AxisCommand>,
    /// Raise the sync pulse output.
    pub sync_pulse: bool,
    /// The safety stop ladder's NMT reset nodes and heartbeat silence.
    pub ladder: LadderActions,
}

/// Counters of a finished loop.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LoopReport {
    /// Cycles run.
    pub cycles: u64,
    /// Cycles closed without all their PDOs.
    pub incomplete_cycles: u64,
    /// Wake-ups later than one period.
    pub overruns: u64,
    /// Cycles skipped.
    pub missed_cycles: u64,
    /// Paced lock-step: cycles that started a period or more after their wall-clock deadline
    /// (the simulated time fell behind the wall clock; nothing was skipped).
    pub pace_slips: u64,
}

/// Sleep until the pacer's next deadline (absolute, `TIMER_ABSTIME`) and account for the
/// wake-up.
fn wait_for_deadline(pacer: &mut Pacer, clock: &MonotonicClock) -> Wake {
    clock.sleep_until(pacer.next_deadline());
    pacer.woke(clock.now())
}

fn wall_now() -> Duration {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default()
}

/// The loop over a bus.
pub struct CycleLoop {
    /// The SYNC period.
    pub period: Duration,
    /// Real time or lock-step.
    pub timing: Timing,
}

/// How long a frame is retried within the cycle while the transmit queue is full.
const TX_RETRY: Duration = Duration::from_millis(2);

/// Send `frame`, retrying a full transmit queue for up to [`TX_RETRY`].
fn send_retrying(bus: &mut dyn Bus, frame: &CanFrame) -> Result<(), BusError> {
    let until = Instant::now() + TX_RETRY;
    loop {
        match bus.send(frame) {
            Err(e) if e.kind == BusErrorKind::TxQueueFull && Instant::now() < until => {
                std::thread::yield_now();
            }
            other => return other,
        }
    }
}

/// Receive, a failure noted in `watch` (and seen as nothing received).
fn recv_watched(bus: &mut dyn Bus, timeout: Duration, watch: &mut BusWatch) -> Option<BusEvent> {
    match bus.recv(timeout) {
        Ok(event) => event,
        Err(e) => {
            watch.failed(e);
            None
        }
    }
}

impl CycleLoop {
    /// Send what the core has to send and pass on its events. A frame that cannot be sent is
    /// noted in `watch` (the supervisor trips on it) and the rest are still tried.
    fn flush(
        control: &mut Control,
        bus: &mut dyn Bus,
        handler: &mut dyn CycleHandler,
        watch: &mut BusWatch,
    ) {
        while let Some(f) = control.poll_transmit() {
            match send_retrying(bus, &f) {
                Ok(()) => handler.on_frame(wall_now(), &f),
                Err(e) => watch.failed(e),
            }
        }
        while let Some(e) = control.poll_event() {
            handler.on_event(&e);
        }
        if let Some(e) = watch.take_unlogged() {
            tracing::error!("bus failure: {e}");
        }
    }

    /// One frame or event from the bus, handed to the handler and the core.
    fn take(
        event: BusEvent,
        t: Duration,
        control: &mut Control,
        handler: &mut dyn CycleHandler,
        watch: &mut BusWatch,
    ) -> bool {
        match event {
            BusEvent::Frame(f) => {
                handler.on_frame(wall_now(), &f);
                control.handle_frame(&f, t);
                true
            }
            BusEvent::Error(kind, f) => {
                handler.on_frame(wall_now(), &f);
                watch.error_frame(kind);
                control.handle_frame(&f, t);
                true
            }
            BusEvent::Overflow { dropped } => {
                tracing::warn!(dropped, "receive queue overflowed");
                false
            }
        }
    }

    /// Run until `stop` is set or the handler is finished.
    pub fn run(
        &self,
        bus: &mut dyn Bus,
        control: &mut Control,
        handler: &mut dyn CycleHandler,
        stop: &Arc<AtomicBool>,
    ) -> Result<LoopReport, BusError> {
        let clock = MonotonicClock::new();
        let mut pacer = Pacer::new(self.period, clock.now());
        let mut report = LoopReport::default();
        let mut watch = BusWatch::default();
        let mut pending_fault: Option<BusFault> = None;
        let mut cycle: u64 = 0;
        let lockstep = self.timing.is_lockstep();
        let virtual_now = |k: u64| self.period * (k as u32);
        control.start(if lockstep {
            Duration::ZERO
        } else {
            clock.now()
        });
        Self::flush(control, bus, handler, &mut watch);
        while !stop.load(Ordering::Relaxed) && !handler.finished() {
            // 1. Wake at the deadline.
            let (now, missed, lateness) = match self.timing {
                Timing::RealTime { .. } => {
                    let w = wait_for_deadline(&mut pacer, &clock);
                    (clock.now(), w.missed, w.lateness)
                }
                Timing::LockStep { paced, .. } => {
                    if paced {
                        // Wall time only sets when the cycle starts; a late wake-up is not an
                        // overrun of the simulation (its time is virtual), so none is reported.
                        wait_for_deadline(&mut pacer, &clock);
                    }
                    (virtual_now(cycle), 0, Duration::ZERO)
                }
            };
            // 2. What came in since the last cycle closed predates this SYNC: taken now, so
            // that it can never pass for this cycle's answer (a late or copied TPDO is counted,
            // not used). Bounded: a babbling bus cannot hold the SYNC back.
            for _ in 0..DRAIN_MAX_FRAMES {
                let Some(event) = recv_watched(bus, Duration::ZERO, &mut watch) else {
                    break;
                };
                let t = if lockstep { now } else { clock.now() };
                Self::take(event, t, control, handler, &mut watch);
            }
            // 3. SYNC out.
            control.begin_cycle(cycle, now);
            let failures_before_sync = watch.failures();
            Self::flush(control, bus, handler, &mut watch);
            // A SYNC that could not be sent has no answers to wait for (lock-step would wait out
            // its guard for nothing while the trip's stop waits to go out).
            let sync_failed = watch.failures() != failures_before_sync;
            // 4. Collect the cycle's PDOs.
            // Lock-step: a node that stopped answering is not waited for in full every cycle
            // (the supervisor has tripped on its first missing cycle already), but the nodes
            // that still answer are: a slow plant never turns into a stale trip.
            let cycle_wall_start = Instant::now();
            let window_end = cycle_wall_start
                + match self.timing {
                    Timing::RealTime { collect } => collect,
                    Timing::LockStep { guard, .. } => guard,
                };
            // Lock-step: once everything else is in, how long a late node is still waited for.
            let grace = match self.timing {
                Timing::RealTime { .. } => None,
                Timing::LockStep { guard, .. } => Some(guard.min(DEGRADED_GUARD)),
            };
            let mut settled_at: Option<Instant> = None;
            let mut last_pdo: Option<Instant> = None;
            // Lock-step: once the guard has run out, what is already queued is still taken (at
            // most DRAIN_MAX_FRAMES): a thread descheduled past the guard must not close a
            // cycle whose answers wait in its own queue. Real time keeps its deadline.
            let mut window_closed = false;
            let mut taken_after_close = 0usize;
            while !sync_failed && !control.cycle_complete() {
                let now_wall = Instant::now();
                if now_wall >= window_end {
                    if !lockstep || taken_after_close >= DRAIN_MAX_FRAMES {
                        break;
                    }
                    window_closed = true;
                }
                if window_closed {
                    taken_after_close += 1;
                }
                if settled_at.is_none() && control.cycle_settled() {
                    settled_at = Some(now_wall);
                }
                let end = match (grace, settled_at) {
                    (Some(g), Some(at)) => (at + g).min(window_end),
                    _ => window_end,
                };
                // Past the short wait, what is already queued is still taken (the late node's
                // frame may be right behind the others'), but nothing more is waited for.
                let left = if window_closed {
                    Duration::ZERO
                } else {
                    end.saturating_duration_since(now_wall)
                };
                let failures_before = watch.failures();
                let event = recv_watched(bus, left, &mut watch);
                if watch.failures() != failures_before {
                    // The bus cannot be read: nothing more will arrive in this cycle.
                    break;
                }
                let Some(event) = event else {
                    if left.is_zero() {
                        break;
                    }
                    continue;
                };
                let t = if lockstep { now } else { clock.now() };
                if Self::take(event, t, control, handler, &mut watch) {
                    last_pdo = Some(Instant::now());
                    // Answers (SDO segments, the next start-up step) go out at once.
                    Self::flush(control, bus, handler, &mut watch);
                }
            }
            let complete = control.cycle_complete();
            if !complete {
                if window_closed && control.connection() == Connection::Ready {
                    // The full guard passed without the answers (a plant that stalled, or lost
                    // frames): rare enough to say at once, with what was missing.
                    tracing::warn!(
                        cycle,
                        "lock-step: no complete answer after {:?} (guard {:?}): {}",
                        cycle_wall_start.elapsed(),
                        window_end.saturating_duration_since(cycle_wall_start),
                        control.pending()
                    );
                } else {
                    tracing::debug!(cycle, "collect window closed: {}", control.pending());
                }
            }
            if !complete && control.connection() == Connection::Ready {
                report.incomplete_cycles += 1;
            }
            // 5. Decide.
            let info = CycleInfo {
                cycle,
                connection: control.connection(),
                complete,
                missed_cycles: missed,
                lateness,
                last_pdo_to_decision: last_pdo.map(|t| t.elapsed()),
                sim_values: control.sim_values(),
                heartbeat_age: control.heartbeat_ages(now),
                nmt_state: control.nmt_states(),
                bus_fault: pending_fault.or(watch.cycle_fault()),
            };
            let sample = control.close_cycle();
            let decision = handler.on_cycle(&sample, &info);
            // 6. RPDOs out, and the stop ladder's NMT commands.
            control.apply_ladder(&decision.ladder, now);
            control.send_commands(now, &decision.commands, decision.sync_pulse);
            Self::flush(control, bus, handler, &mut watch);
            handler.on_rpdos_sent(last_pdo.map(|t| t.elapsed()), &info);
            // A failed send of this cycle's commands counts for the next cycle's decision.
            pending_fault = watch.end_cycle();
            cycle += 1;
            // A bus that stays broken ends the loop, after a second of trying to send the stop.
            if let Some(e) = watch.gave_up() {
                tracing::error!("the bus failed for {GIVE_UP_AFTER_CYCLES} cycles in a row: {e}");
                return Err(e.clone());
            }
        }
        report.cycles = cycle;
        if !lockstep {
            report.overruns = pacer.overruns;
            report.missed_cycles = pacer.missed_total;
        } else {
            report.pace_slips = pacer.overruns;
        }
        Ok(report)
    }
}
