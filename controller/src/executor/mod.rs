//! The *executor*: what happens in each cycle between the sample and the RPDOs. It steps the
//! running protocol, lets the safety supervisor judge the sample and filter the setpoint, turns
//! the supervisor's drive commands into CiA 402 commands, hands the row, the frames and the
//! events to the recorder, publishes the live state and answers operator commands.
//!
//! Rules it keeps:
//! - the supervisor has the last word: nothing reaches the drives except its filtered commands;
//! - a trip ends the running protocol and its trial (outcome `tripped: <cause>`);
//! - limits and the subject's ROM change only while no protocol runs;
//! - operator commands are refused with a reason when they do not fit the current state.

mod commands;
mod error;
mod live;
mod log_relay;
mod outcome;
mod shell;
mod trial;

use firmware_bridge::busmap::NodeRole;
use firmware_bridge::frame::CanFrame;
use protocols::{
    Phase, Sample, Setpoint,
    protocol::{Protocol, RomCapture, StepInput, SubjectSetup},
};

use crate::{
    control::{AxisCommand, Connection, ControlEvent},
    recorder::{Event, Record, Row},
    rt::{CycleHandler, CycleInfo, Decision},
};
use ipc::{CommandServer, LiveState, StatePublisher};
use safety::{Axis, CycleInput, DriveCommand, Limits, PerAxis, SafetyState, Supervisor};

pub use error::{ExecutorError, StartRefused};
pub use outcome::{EXIT_CODES_HELP, ExitCode, TrialOutcome};
pub use trial::{TrialPlan, TrialSettings};

/// Cycles a headless run goes on after a trip so the drives' quick stop completes (1 s at 50 Hz).
const TRIP_EXIT_CYCLES: u64 = 50;

/// Lock-step: how long a cycle waits for the trial shell to open a trial folder.
const LOCKSTEP_OPEN_WAIT: std::time::Duration = std::time::Duration::from_secs(10);

/// Cycles a trial keeps recording after a trip, while the drives stop (0.5 s at 50 Hz).
const TRIP_RECORD_CYCLES: u64 = 25;

/// Who the operator is for the presence watchdog.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Presence {
    /// A headless run: the command line is the operator; no watchdog.
    Headless,
    /// A UI sends presence messages; silence longer than the limits' watchdog trips.
    Ui,
}

/// The executor's state between cycles.
pub struct Executor {
    supervisor: Supervisor,
    subject: SubjectSetup,
    rom: Option<RomCapture>,
    protocol: Option<Box<dyn Protocol>>,
    /// The trial being recorded (its folder is open).
    trial: Option<shell::OpenTrial>,
    /// A protocol built and waiting for its trial folder to open (the shell's answer).
    opening: Option<Opening>,
    /// Opens and closes trial folders off the real-time thread.
    shell: shell::TrialShell,
    /// Writes the log lines of trips, causes and notes off the real-time thread.
    log: log_relay::LogRelay,
    /// Lock-step: the cycle waits for its trial folder (time is virtual), so that a run is the
    /// same cycle for cycle whatever the disk's speed.
    wait_for_open: Option<std::time::Duration>,
    /// The last open's id.
    open_id: u64,
    /// A close the shell's full queue did not take yet (asked again each cycle).
    pending_close: Option<TrialOutcome>,
    /// Protocols queued to start once the machine is ready (headless runs).
    plan: Vec<TrialPlan>,
    operator_stop: bool,
    /// The operator paused the running protocol (it holds until resumed).
    paused: bool,
    recorder_full: bool,
    warning: bool,
    presence: Presence,
    ui_last_seen_cycle: Option<u64>,
    last_sample: Sample,
    last_setpoint: Setpoint,
    last_phase: Option<Phase>,
    /// The last cycle's sample counted TPDO copies (events.jsonl names the first of a run).
    copies_last_cycle: bool,
    cycle: u64,
    commands: Option<CommandServer>,
    publisher: Option<StatePublisher>,
    live: LiveState,
    /// The last refused start-up acknowledge (said once per change).
    last_refusal: Option<safety::AckRefused>,
    /// The operator's note for the next trial started from the UI (SetNote).
    next_note: ipc::Text,
    stop_flag: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    close_at: Option<(u64, TrialOutcome)>,
    started_any: bool,
    finished: bool,
    /// The first node start-up that failed, and why (what a run that never started tells).
    startup_failure: Option<String>,
    finish_at_cycle: Option<u64>,
    exit_when_done: bool,
    completed: Vec<(std::path::PathBuf, TrialOutcome)>,
}

/// A protocol whose trial folder is being opened.
struct Opening {
    /// The open's id, as the shell's answer names it.
    id: u64,
    protocol: Box<dyn Protocol>,
    spec_name: &'static str,
    subject: String,
    /// A stop or trip came meanwhile: the protocol does not start.
    cancelled: Option<StartRefused>,
}

impl Executor {
    /// An executor with these limits (validated) and settings.
    pub fn new(
        limits: Limits,
        settings: TrialSettings,
        presence: Presence,
    ) -> Result<Self, ExecutorError> {
        let supervisor = Supervisor::new(limits)?;
        let mut live = LiveState {
            simulated: u8::from(settings.simulated),
            timing: settings.timing.kind().code(),
            bus: ipc::Text::new(&settings.bus_url),
            trials_dir: std::path::absolute(&settings.out_dir)
                .ok()
                .and_then(|d| d.to_str().and_then(ipc::Text::whole))
                .unwrap_or_default(),
            ..LiveState::default()
        };
        live::limits_into(&mut live, supervisor.limits());
        let wait_for_open = settings.timing.is_lockstep().then_some(LOCKSTEP_OPEN_WAIT);
        let shell = shell::TrialShell::spawn(settings)?;
        let log = log_relay::LogRelay::spawn()?;
        Ok(Self {
            supervisor,
            subject: SubjectSetup {
                neutral_angle_a_deg: None,
                rom_flexion_angle_a_deg: None,
                rom_extension_angle_a_deg: None,
                // Not known until given: a length set-up is refused rather than sent to 0 deg.
                length_b_deg: f64::NAN,
            },
            rom: None,
            protocol: None,
            trial: None,
            opening: None,
            shell,
            log,
            wait_for_open,
            open_id: 0,
            pending_close: None,
            plan: Vec::new(),
            operator_stop: false,
            paused: false,
            recorder_full: false,
            warning: false,
            presence,
            ui_last_seen_cycle: None,
            last_sample: Sample::default(),
            last_setpoint: Setpoint::default(),
            last_phase: None,
            copies_last_cycle: false,
            cycle: 0,
            commands: None,
            publisher: None,
            live,
            last_refusal: None,
            next_note: ipc::Text::default(),
            stop_flag: None,
            close_at: None,
            started_any: false,
            finished: false,
            startup_failure: None,
            finish_at_cycle: None,
            exit_when_done: false,
            completed: Vec::new(),
        })
    }

    /// Serve operator commands and publish the live state on iceoryx2.
    pub fn with_ipc(mut self, commands: CommandServer, publisher: StatePublisher) -> Self {
        self.commands = Some(commands);
        self.publisher = Some(publisher);
        self
    }

    /// Run these protocols one after another once the machine is ready, then finish.
    pub fn with_plan(mut self, plan: Vec<TrialPlan>) -> Self {
        self.plan = plan;
        self.plan.reverse();
        self.exit_when_done = true;
        self
    }

    /// Treat this flag (set by Ctrl-C) as the operator's stop.
    pub fn with_stop_flag(mut self, flag: std::sync::Arc<std::sync::atomic::AtomicBool>) -> Self {
        self.stop_flag = Some(flag);
        self
    }

    /// The subject's neutral angle and ROM, when known beforehand.
    pub fn with_subject(mut self, subject: SubjectSetup) -> Self {
        self.subject = subject;
        self
    }

    fn protocol_running(&self) -> bool {
        self.protocol.is_some()
    }

    fn ui_alive_cycles_ago(&self) -> Option<u32> {
        match self.presence {
            Presence::Headless => Some(0),
            Presence::Ui => self
                .ui_last_seen_cycle
                .map(|c| self.cycle.saturating_sub(c).min(u64::from(u32::MAX)) as u32),
        }
    }

    fn record(&mut self, record: Record) {
        if let Some(t) = &self.trial
            && !t.try_record(record)
        {
            self.recorder_full = true;
        }
    }

    fn note(&mut self, text: impl Into<std::borrow::Cow<'static, str>>) {
        let (cycle, t_s) = (self.last_sample.cycle, self.last_sample.t_s);
        self.logged(Event::Note {
            cycle,
            t_s,
            text: text.into(),
        });
    }

    /// Record `event` and have its log line written off the real-time thread.
    fn logged(&mut self, event: Event) {
        self.log.log(&event, self.trial.is_some());
        self.record(Record::Event(event));
    }

    /// What the protocol proposes this cycle (no protocol: drives off).
    fn propose(&mut self, sample: &Sample) -> Setpoint {
        let stop_requested = self.operator_stop;
        match &mut self.protocol {
            Some(p) => p.step(&StepInput {
                sample,
                warning: self.warning,
                stop_requested,
                paused: self.paused,
            }),
            None => Setpoint::default(),
        }
    }

    fn start_next_planned(&mut self, sample: &Sample) {
        if self.protocol.is_some() || self.opening.is_some() {
            return;
        }
        // A headless run is started by the operator on the command line: that is the
        // acknowledge of the start interlock and of what the bring-up latched (fields stale
        // before the nodes were operational). The supervisor accepts it only once every cause
        // is gone; until then it is retried each cycle. Only before the first trial: after
        // one, a trip ends the run.
        if self.presence == Presence::Headless && self.supervisor.is_tripped() && !self.started_any
        {
            if let Err(e) = self.supervisor.acknowledge(sample) {
                // Said once per change, not every cycle (nor formatted every cycle).
                if self.last_refusal != Some(e) {
                    let why = e.to_string();
                    tracing::info!("waiting to start: {why}");
                    self.live.start_blocked = ipc::Text::new(&why);
                    self.last_refusal = Some(e);
                }
                return;
            }
            self.note("start interlock acknowledged by the command line");
            self.live.start_blocked = ipc::Text::default();
        }
        if self.supervisor.is_tripped() {
            return;
        }
        let Some(plan) = self.plan.pop() else {
            if self.exit_when_done && self.trial.is_none() {
                self.finished = true;
            }
            return;
        };
        match self.start(plan, sample) {
            // Lock-step reports an open that failed in `start` itself.
            Err(_) if self.finished => {}
            Err(e) => self.not_started(e, false),
            Ok(()) => {}
        }
    }

    /// A protocol that could not start: reported (and, headless, the run ends). `in_folder`: the
    /// shell closes an opened folder with this outcome and reports it itself.
    fn not_started(&mut self, why: StartRefused, in_folder: bool) {
        tracing::error!("cannot start the protocol: {why}");
        self.live.start_blocked = ipc::Text::new(&why.to_string());
        if !in_folder {
            self.completed
                .push((Default::default(), TrialOutcome::NotStarted(why)));
        }
        if self.exit_when_done {
            self.finished = true;
        }
    }

    /// Build the protocol and ask the shell for its trial folder; the protocol starts in the
    /// cycle the folder is open ([`Executor::take_opened`]; in lock-step, in this cycle).
    fn start(&mut self, plan: TrialPlan, sample: &Sample) -> Result<(), StartRefused> {
        if self.protocol.is_some() || self.opening.is_some() {
            return Err(StartRefused::AlreadyRunning);
        }
        if self.supervisor.is_tripped() {
            return Err(StartRefused::Tripped);
        }
        if self.trial.is_some() || self.pending_close.is_some() {
            return Err(StartRefused::StillRecording);
        }
        if self.presence == Presence::Ui
            && self
                .ui_alive_cycles_ago()
                .is_none_or(|n| n > self.supervisor.limits().operator_watchdog_cycles)
        {
            return Err(StartRefused::NoOperator);
        }
        let mut subject = self.subject;
        if subject.neutral_angle_a_deg.is_none() {
            subject.neutral_angle_a_deg = sample.angle_a_deg;
        }
        let protocol = plan.spec.build(&subject)?;
        safety::check_demands(&plan.spec, &self.supervisor.limits().into())?;
        self.open_id += 1;
        let opening = Opening {
            id: self.open_id,
            protocol,
            spec_name: plan.spec_name(),
            subject: plan.subject.clone(),
            cancelled: None,
        };
        let limits = *self.supervisor.limits();
        let request = shell::Request::Open {
            id: opening.id,
            plan,
            limits,
        };
        if !self.shell.request(request) {
            return Err(StartRefused::ShellGone);
        }
        self.opening = Some(opening);
        if self.wait_for_open.is_some() {
            return match self.take_opened(sample) {
                Some(Err((why, in_folder))) if !in_folder => Err(why),
                Some(Err((why, _))) => {
                    self.not_started(why.clone(), true);
                    Err(why)
                }
                _ => Ok(()),
            };
        }
        Ok(())
    }

    /// The shell's answer to the pending open: `Some(Ok)` the protocol starts now, `Some(Err)`
    /// it does not (with whether the shell reports the folder's outcome itself), `None` no
    /// answer yet or nothing pending.
    fn take_opened(&mut self, sample: &Sample) -> Option<Result<(), (StartRefused, bool)>> {
        let id = self.opening.as_ref()?.id;
        let open = match self.shell.poll_opened(id, self.wait_for_open) {
            shell::OpenState::Waiting => return None,
            shell::OpenState::Failed(why) => {
                self.opening = None;
                return Some(Err((why, false)));
            }
            shell::OpenState::Open(open) => open,
        };
        let opening = self.opening.take()?;
        let cancelled = opening.cancelled.or_else(|| {
            self.supervisor
                .is_tripped()
                .then_some(StartRefused::TrippedWhileOpening)
        });
        if let Some(why) = cancelled {
            // Stopped or tripped while the folder was opened: nothing runs; the folder says
            // why.
            drop(open);
            self.close_trial(TrialOutcome::NotStarted(why.clone()));
            return Some(Err((why, true)));
        }
        tracing::info!(
            "protocol {} started for subject {}, trial folder {}",
            opening.spec_name,
            opening.subject,
            open.dir.display()
        );
        self.trial = Some(open);
        self.live.protocol = ipc::Text::new(opening.spec_name);
        self.live.start_blocked = ipc::Text::default();
        self.protocol = Some(opening.protocol);
        self.started_any = true;
        self.operator_stop = false;
        self.paused = false;
        self.recorder_full = false;
        self.last_phase = None;
        let (cycle, t_s) = (sample.cycle, sample.t_s);
        self.record(Record::Event(Event::Note {
            cycle,
            t_s,
            text: "start".into(),
        }));
        Some(Ok(()))
    }

    /// A stop or a trip while a trial folder is being opened: the protocol will not start.
    fn cancel_opening(&mut self, why: StartRefused) {
        if let Some(o) = &mut self.opening {
            o.cancelled.get_or_insert(why);
        }
    }

    /// Ask the shell to close the open trial with `outcome`; kept and asked again each cycle
    /// while its queue is full.
    fn close_trial(&mut self, outcome: TrialOutcome) {
        if let Err(shell::Request::Close { outcome }) =
            self.shell.try_request(shell::Request::Close { outcome })
        {
            self.pending_close = Some(outcome);
        }
    }

    /// End the protocol now; the trial shell closes its files, so the cycle that ends it (e.g.
    /// a trip) sends its commands without waiting for the disk.
    fn finish_trial(&mut self, outcome: TrialOutcome) {
        self.protocol = None;
        self.operator_stop = false;
        self.paused = false;
        // Dropped first: the writer ends once the cycle's handle to its queue is gone.
        if self.trial.take().is_some() {
            self.close_trial(outcome);
        }
    }

    /// The first node start-up that failed: "start-up of node drive_a failed: ...".
    pub fn startup_failure(&self) -> Option<&str> {
        self.startup_failure.as_deref()
    }

    /// Wait for every trial being closed (a trial still open is closed now, as interrupted or
    /// with its pending trip outcome); returns (folder, outcome) of every trial so far.
    pub fn wait_for_trials(&mut self) -> &[(std::path::PathBuf, TrialOutcome)] {
        if self.trial.is_some() {
            let outcome = match self.close_at.take() {
                Some((_, o)) => o,
                None => TrialOutcome::Interrupted,
            };
            self.finish_trial(outcome);
        }
        if let Some(outcome) = self.pending_close.take()
            && !self
                .shell
                .request_waiting(shell::Request::Close { outcome })
        {
            tracing::error!("the trial shell has ended: the last trial's outcome is not written");
        }
        // A folder still being opened is closed by the shell as it ends (interrupted).
        self.opening = None;
        let closed = self.shell.shut_down();
        self.completed.extend(closed);
        &self.completed
    }
}

/// A trip cause in words for logs and events (its JSON form: kind and values).
pub(crate) fn describe_cause(cause: &safety::TripCause) -> String {
    serde_json::to_string(cause).unwrap_or_else(|_| format!("{cause:?}"))
}

/// The CiA 402 command for one supervisor decision.
fn to_axis_command(c: &DriveCommand, position_deg: Option<f64>) -> AxisCommand {
    let here = position_deg.unwrap_or(0.0);
    match c {
        DriveCommand::Follow(sp) => AxisCommand::follow(sp, here),
        DriveCommand::QuickStop => AxisCommand::quick_stop(here),
        DriveCommand::Disable => AxisCommand::disabled(here),
    }
}

impl CycleHandler for Executor {
    fn on_cycle(&mut self, sample: &Sample, info: &CycleInfo) -> Decision {
        self.cycle = info.cycle;
        self.poll_commands(sample);
        if let Some(outcome) = self.pending_close.take() {
            self.close_trial(outcome);
        }
        if let Some(f) = &self.stop_flag
            && f.swap(false, std::sync::atomic::Ordering::Relaxed)
        {
            // Interrupted (Ctrl-C, SIGTERM): stop safely, run nothing more, and end once the
            // drives have stopped, headless or serving a UI alike.
            self.operator_stop = true;
            self.plan.clear();
            self.finish_at_cycle
                .get_or_insert(info.cycle + TRIP_EXIT_CYCLES);
        }
        if info.connection == Connection::Ready {
            if let Some(Err((why, in_folder))) = self.take_opened(sample) {
                self.not_started(why, in_folder);
            }
            self.start_next_planned(sample);
        }
        if let Some(rom) = &mut self.rom {
            rom.observe(sample);
        }
        let ready = info.connection == Connection::Ready;
        let proposed = if ready {
            self.propose(sample)
        } else {
            Setpoint::default()
        };
        let protocol_running = self.protocol_running();
        if self.operator_stop {
            self.cancel_opening(StartRefused::StoppedWhileOpening);
        }
        let out = self.supervisor.cycle(&CycleInput {
            sample,
            proposed: &proposed,
            missed_cycles: info.missed_cycles,
            operator_stop: std::mem::take(&mut self.operator_stop),
            ui_alive_cycles_ago: self.ui_alive_cycles_ago(),
            recorder_full: std::mem::take(&mut self.recorder_full),
            recorder_fault: self.trial.as_ref().and_then(shell::OpenTrial::fault),
            bus_fault: info.bus_fault,
            protocol_running,
        });
        if out.new_trip.is_some() {
            self.cancel_opening(StartRefused::TrippedWhileOpening);
        }
        self.warning = out.warning;
        // Before the nodes are operational nothing is followed, whatever was proposed.
        let position_deg = |axis| match axis {
            Axis::A => sample.drive_a.position_deg,
            Axis::B => sample.drive_b.position_deg,
        };
        let commands = if ready {
            out.commands
                .map(|axis, command| to_axis_command(&command, position_deg(axis)))
        } else {
            PerAxis::from_fn(|axis| AxisCommand::disabled(position_deg(axis).unwrap_or(0.0)))
        };
        // The row of this cycle, labelled as the protocol labelled it (stop when tripped).
        let phase = match out.state {
            SafetyState::Tripped { .. } if self.trial.is_some() => Phase::Stop,
            _ => proposed.phase,
        };
        if self.trial.is_some() {
            let mut row = Row::new(*sample, phase, proposed.cycle_index, out.state.as_str());
            row.extra = info.sim_values;
            self.record(Record::Row(row));
            if self.last_phase != Some(phase) {
                self.last_phase = Some(phase);
                self.record(Record::Event(Event::Phase {
                    cycle: sample.cycle,
                    t_s: sample.t_s,
                    phase: phase.as_str(),
                    repetition: proposed.cycle_index,
                }));
            }
            let copies = sample.pdo_copies;
            if !copies.is_empty() && !self.copies_last_cycle {
                self.record(Record::Event(Event::PdoCopies {
                    cycle: sample.cycle,
                    t_s: sample.t_s,
                    duplicates: copies.duplicates,
                    cob_id: copies.duplicate_cob_id,
                    conflicts: copies.conflicts,
                    most_of_one: copies.most_of_one,
                    late: copies.late,
                }));
            }
            self.copies_last_cycle = !copies.is_empty();
            if proposed.sync_pulse {
                let wall_s = std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map(|d| d.as_secs_f64())
                    .unwrap_or(0.0);
                if self.trial.is_some() && !self.shell.request(shell::Request::SyncPulse { wall_s })
                {
                    tracing::warn!(
                        "the trial shell's queue is full: trial.json lacks the sync pulse time"
                    );
                }
                self.record(Record::Event(Event::SyncPulse {
                    cycle: sample.cycle,
                    t_s: sample.t_s,
                    wall_s,
                }));
            }
        }
        let primary = out.new_trip.map(|t| t.cause.kind());
        for kind in out.new_causes.iter().filter(|k| Some(*k) != primary) {
            if let Some(trip) = self.supervisor.trip(kind) {
                let (cycle, t_s, cause) = (trip.cycle, trip.sample.t_s, trip.cause);
                self.logged(Event::Cause { cycle, t_s, cause });
            }
        }
        if let Some(trip) = out.new_trip {
            self.logged(Event::Trip {
                cycle: trip.cycle,
                t_s: trip.sample.t_s,
                cause: trip.cause,
            });
            self.paused = false;
            if self.protocol.take().is_some() {
                // Keep recording while the drives stop: the rows after a trip are the proof
                // that torque was removed.
                self.close_at = Some((
                    info.cycle + TRIP_RECORD_CYCLES,
                    TrialOutcome::of_trip(trip.cause),
                ));
            }
            if self.exit_when_done {
                // A headless run ends after a trip, once the drives had time to stop (1 s).
                self.plan.clear();
                self.finish_at_cycle = Some(info.cycle + TRIP_EXIT_CYCLES);
            }
        } else if let Some(p) = &self.protocol
            && let Some(outcome) = p.outcome()
        {
            self.finish_trial(TrialOutcome::of_protocol(outcome));
        }
        if let Some((at, _)) = &self.close_at
            && info.cycle >= *at
            && let Some((_, outcome)) = self.close_at.take()
        {
            self.finish_trial(outcome);
        }
        self.last_sample = *sample;
        self.last_setpoint = proposed;
        live::update(
            &mut self.live,
            sample,
            info,
            &out,
            self.protocol.as_deref(),
            self.paused,
        );
        live::subject_into(&mut self.live, &self.subject, self.rom.is_some());
        self.live.next_note = self.next_note;
        while let Some(ended) = self.shell.poll_ended() {
            self.live.trials_ended = self.live.trials_ended.wrapping_add(1);
            self.live.last_trial = ended.folder;
            self.live.last_outcome = ended.outcome;
            self.live.last_completed = u8::from(ended.completed);
        }
        if let Some(p) = &self.publisher {
            p.publish(&self.live);
        }
        Decision {
            commands,
            sync_pulse: proposed.sync_pulse && !self.supervisor.is_tripped(),
            ladder: out.ladder,
        }
    }

    fn on_frame(&mut self, wall: std::time::Duration, frame: &CanFrame) {
        if self.trial.is_some() {
            self.record(Record::Frame(wall, *frame));
        }
    }

    fn on_event(&mut self, event: &ControlEvent) {
        match event {
            ControlEvent::StartupFailed { node, reason } => {
                tracing::error!("start-up of node {node} failed: {reason}");
                if self.startup_failure.is_none() {
                    self.startup_failure =
                        Some(format!("start-up of node {node} failed: {reason}"));
                }
                if self.exit_when_done {
                    self.finished = true;
                }
            }
            ControlEvent::UnknownFrames { since_last, total } => {
                tracing::info!(
                    "{since_last} more frames not understood ({total} in all; bus.log has them)"
                );
            }
            ControlEvent::SyncSkipped { missed } => tracing::warn!(
                missed,
                "SYNC periods skipped: the loop fell behind and the drives saw a gap in the SYNCs"
            ),
            ControlEvent::RestartFailed { node, reason } => {
                tracing::warn!("node {node} rebooted and could not be started again: {reason}");
            }
            // Static words: the ladder's cycle allocates nothing.
            ControlEvent::ResetNodeSent(drive) => self.note(match drive {
                NodeRole::DriveA => {
                    "stop ladder: NMT reset node sent to drive_a (it did not confirm the stop)"
                }
                NodeRole::DriveB => {
                    "stop ladder: NMT reset node sent to drive_b (it did not confirm the stop)"
                }
                NodeRole::Sensor | NodeRole::Instrument => {
                    "stop ladder: NMT reset node sent to a node that is no drive"
                }
            }),
            ControlEvent::HeartbeatSilenced(silenced) => self.note(if *silenced {
                "stop ladder: master heartbeat silenced (the drives' 0x1016 reaction fires)"
            } else {
                "stop ladder: every drive confirmed; master heartbeat resumed"
            }),
            other => tracing::info!("{other:?}"),
        }
    }

    fn finished(&self) -> bool {
        self.finished || self.finish_at_cycle.is_some_and(|c| self.cycle >= c)
    }
}
