//! The UI state machine, pure: fed with [`LiveState`]s, keys, command replies and the UI's own
//! time (`now_s`, seconds on any monotonic clock), it keeps what the screens show and queues the
//! [`UiAction`]s the shell executes ([`App::poll_action`]).
//!
//! The stop key: Space or Esc queues [`RequestKind::Stop`] at once, from every screen, overlay,
//! form and prompt, with no confirmation. Because of that, Esc never means "back" here: a typed
//! value is dropped with Tab, an overlay closed with its own key.

use std::collections::VecDeque;
use std::path::PathBuf;

use protocols::Sample;
use protocols::protocol::{ProtocolSpec, RomCapture, SubjectSetup};

use super::field_edit::CheckedForm;
use super::form::ProtocolForm;
use super::history::{History, phase};
use super::limits::LimitsForm;
use super::rehearsal::{Channel, PlantRequest, Rehearsal};
use super::subject_form::{RowState, SubjectForm, SubjectsFileError};
use super::trials::TrialEntry;
use ipc::{LiveState, RequestKind, SafetyLevel};
use safety::DemandBounds;

/// Without a live state for this long the values are shown as stale and a banner says so, s
/// (the controller publishes every 20 ms cycle).
pub const STATE_STALE_AFTER_S: f64 = 0.5;

/// Most event-log lines kept.
pub const LOG_CAPACITY: usize = 500;

/// A key as the app sees it (the shell maps the terminal's keys to these).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Key {
    /// A printable character (`' '` is the stop key).
    Char(char),
    /// Enter.
    Enter,
    /// Esc (the stop key).
    Esc,
    /// Backspace.
    Backspace,
    /// Tab.
    Tab,
    /// Shift-Tab.
    BackTab,
    /// Arrow up.
    Up,
    /// Arrow down.
    Down,
    /// Arrow left.
    Left,
    /// Arrow right.
    Right,
    /// Page up.
    PageUp,
    /// Page down.
    PageDown,
    /// A function key, F1..F12.
    F(u8),
    /// Ctrl-C: leave the UI (stopping a running protocol first).
    Interrupt,
    /// Anything else (ignored).
    Other,
}

/// The screens, in tab order ([`Screen::Confirm`] belongs to [`Screen::Protocol`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Screen {
    /// Status, live values and charts.
    Live,
    /// Subject id, neutral and ROM capture.
    Setup,
    /// Protocol choice and parameters.
    Protocol,
    /// Limits and protocol shown, confirmation to start.
    Confirm,
    /// The controller's limits, shown and set while no protocol runs (belongs to Setup).
    Limits,
    /// The subject's row of the subjects file beside the trials (belongs to Setup).
    Subject,
    /// Recorded trials with their analysis summary.
    Trials,
    /// The event log.
    Log,
}

impl Screen {
    /// The tabs, in order, with their function keys F2.. .
    pub const TABS: [Screen; 5] = [
        Screen::Live,
        Screen::Setup,
        Screen::Protocol,
        Screen::Trials,
        Screen::Log,
    ];

    /// The tab's title.
    pub fn title(self) -> &'static str {
        match self {
            Screen::Live => "Live",
            Screen::Setup | Screen::Limits | Screen::Subject => "Setup",
            Screen::Protocol | Screen::Confirm => "Protocol",
            Screen::Trials => "Trials",
            Screen::Log => "Log",
        }
    }

    fn tab_index(self) -> usize {
        match self {
            Screen::Live => 0,
            Screen::Setup | Screen::Limits | Screen::Subject => 1,
            Screen::Protocol | Screen::Confirm => 2,
            Screen::Trials => 3,
            Screen::Log => 4,
        }
    }
}

/// A command for the controller.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Command {
    /// What is asked.
    pub kind: RequestKind,
    /// The short argument (subject id).
    pub text: String,
    /// The TOML body (protocol).
    pub body: String,
}

/// Work for the shell.
#[derive(Debug, Clone, PartialEq)]
pub enum UiAction {
    /// Send a command to the controller; answer with [`App::handle_reply`].
    Send(Command),
    /// Send a request to the simulated plant's control channel; answer with
    /// [`App::handle_plant_reply`].
    Plant(PlantRequest),
    /// Read the trial folders again; answer with [`App::set_trials`].
    ReloadTrials,
    /// Read the subjects file beside the trials; answer with [`App::set_subjects`].
    LoadSubjects,
    /// Put this row into the subjects file beside the trials (in place of its id's row, else
    /// added); answer with [`App::subject_saved`].
    SaveSubject(analysis::subjects::Subject),
    /// Leave the UI.
    Quit,
}

/// What became of a command.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Reply {
    /// The controller accepted it (with its note).
    Accepted(String),
    /// The controller refused it (with its reason).
    Refused(String),
    /// No answer: no controller, or it did not answer in time.
    NoAnswer(String),
}

/// The command channel to the controller, as the shell last found it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Link {
    /// Not attached yet (why).
    Connecting(String),
    /// The controller answers presence.
    Answering,
    /// Attached but no answer (why).
    NotAnswering(String),
}

/// One event-log line.
#[derive(Debug, Clone, PartialEq)]
pub struct LogEntry {
    /// The controller's loop time when known, s.
    pub t_s: Option<f64>,
    /// What happened.
    pub text: String,
}

/// A trip as the UI saw it arrive.
#[derive(Debug, Clone, PartialEq)]
pub struct TripSeen {
    /// The cause the controller published.
    pub cause: String,
    /// The cycle (sample) of the first state that showed it.
    pub cycle: u64,
    /// Loop time of that state, s.
    pub t_s: f64,
    /// The controller was already tripped when the UI attached (`cycle` is then only when the
    /// UI first saw it).
    pub before_attach: bool,
}

/// A message under the screen: the last reply or a local refusal.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    /// The text.
    pub text: String,
    /// Shown as an error.
    pub error: bool,
}

/// Subject id and the idle-mode capture steps, as the UI saw them.
#[derive(Debug, Clone, Default)]
pub struct SubjectSteps {
    /// The subject id sent with a start.
    pub id: String,
    /// The id is being typed.
    pub editing_id: bool,
    /// Neutral angle A accepted by the controller (the value seen here at the mark), deg.
    pub neutral_deg: Option<f64>,
    /// phi_A when the mark was asked, deg.
    pending_neutral_deg: Option<f64>,
    /// The ROM test is running (begun, not ended).
    pub rom_running: bool,
    /// Extremes of phi_A seen during the ROM test.
    pub rom: RomCapture,
    /// Extremes of the finished ROM test (min, max), deg: the controller's.
    pub rom_done: Option<(f64, f64)>,
    /// The ROM's flexion and extension extremes the controller holds, deg.
    rom_flexion_deg: Option<f64>,
    rom_extension_deg: Option<f64>,
    /// B's target (the subject's length), deg, as it is being typed (G); the controller holds
    /// the value in force and shows it in the live state.
    pub typing_length_b: Option<String>,
    /// The note for the next trial as it is being typed (T); the controller holds the note in
    /// force and shows it in the live state.
    pub typing_note: Option<String>,
}

impl SubjectSteps {
    /// Take the neutral, the ROM and whether a ROM test runs from the controller's live state:
    /// what it holds is what it enforces, and what the screen shows (one truth). A ROM test the
    /// controller began restarts the extremes seen here.
    pub fn take_controllers(&mut self, s: &LiveState) {
        let finite = |v: f64| Some(v).filter(|v| v.is_finite());
        self.neutral_deg = finite(s.neutral_a_deg);
        let running = s.rom_test_running == 1;
        if running && !self.rom_running {
            self.rom = RomCapture::new();
        }
        self.rom_running = running;
        self.rom_flexion_deg = finite(s.rom_flexion_a_deg);
        self.rom_extension_deg = finite(s.rom_extension_a_deg);
        self.rom_done = match (self.rom_flexion_deg, self.rom_extension_deg) {
            (Some(f), Some(e)) => Some((f.min(e), f.max(e))),
            _ => None,
        };
    }

    /// The set-up the controller holds, as last published, for a check before start.
    pub fn setup(&self, length_b_deg: f64) -> SubjectSetup {
        let (flex, ext) = match self.rom_done {
            Some(_) => (self.rom_flexion_deg, self.rom_extension_deg),
            None => (None, None),
        };
        SubjectSetup {
            neutral_angle_a_deg: self.neutral_deg,
            rom_flexion_angle_a_deg: flex,
            rom_extension_angle_a_deg: ext,
            // NaN when not given: refused as the controller refuses it, never taken as 0 deg.
            length_b_deg,
        }
    }
}

/// The trial list.
#[derive(Debug, Clone, Default)]
pub struct TrialList {
    /// The directory the trial folders are in.
    pub dir: PathBuf,
    /// The folders found, newest first.
    pub entries: Vec<TrialEntry>,
    /// Why the directory could not be listed.
    pub error: Option<String>,
    /// The selected entry.
    pub selected: usize,
    /// A reload is running.
    pub loading: bool,
}

/// The UI's state.
#[derive(Debug)]
pub struct App {
    pub(super) instance: String,
    pub(super) screen: Screen,
    pub(super) help: bool,
    /// The Live screen shows the torque-angle chart over its whole area (M toggles).
    pub(super) chart_full: bool,
    pub(super) quit_asked: bool,
    pub(super) now_s: f64,
    pub(super) latest: Option<LiveState>,
    pub(super) latest_at_s: f64,
    pub(super) trip: Option<TripSeen>,
    pub(super) history: History,
    pub(super) log: VecDeque<LogEntry>,
    pub(super) log_scroll: usize,
    pub(super) subject: SubjectSteps,
    pub(super) form: ProtocolForm,
    pub(super) limits: LimitsForm,
    /// The subject's row of the subjects file, while the Subject screen is open.
    pub(super) subject_form: Option<SubjectForm>,
    pub(super) trials: TrialList,
    pub(super) link: Link,
    pub(super) message: Option<Message>,
    pub(super) paused: bool,
    pub(super) rehearsal: Rehearsal,
    actions: VecDeque<UiAction>,
}

impl App {
    /// A UI for controller `instance`, listing trials under `trials_dir`.
    pub fn new(instance: &str, trials_dir: PathBuf) -> Self {
        Self {
            instance: instance.to_string(),
            screen: Screen::Live,
            help: false,
            chart_full: false,
            quit_asked: false,
            now_s: 0.0,
            latest: None,
            latest_at_s: 0.0,
            trip: None,
            history: History::default(),
            log: VecDeque::new(),
            log_scroll: 0,
            subject: SubjectSteps::default(),
            form: ProtocolForm::new(),
            limits: LimitsForm::new(),
            subject_form: None,
            trials: TrialList {
                dir: trials_dir,
                ..TrialList::default()
            },
            link: Link::Connecting("starting".into()),
            message: None,
            paused: false,
            rehearsal: Rehearsal::default(),
            actions: VecDeque::new(),
        }
    }

    /// The next action for the shell, oldest first.
    #[must_use]
    pub fn poll_action(&mut self) -> Option<UiAction> {
        self.actions.pop_front()
    }

    /// The screen shown.
    pub fn screen(&self) -> Screen {
        self.screen
    }

    /// Show a screen.
    pub fn show(&mut self, screen: Screen) {
        self.screen = screen;
    }

    /// Whether the help overlay is open.
    pub fn help_open(&self) -> bool {
        self.help
    }

    /// The latest live state, if any arrived.
    pub fn latest(&self) -> Option<&LiveState> {
        self.latest.as_ref()
    }

    /// The live data is missing or too old to trust.
    pub fn state_stale(&self) -> bool {
        self.latest.is_none() || self.now_s - self.latest_at_s > STATE_STALE_AFTER_S
    }

    /// Seconds since the last live state (`None`: never).
    pub fn state_age_s(&self) -> Option<f64> {
        self.latest.map(|_| self.now_s - self.latest_at_s)
    }

    /// The controller is tripped (per the latest live state).
    pub fn tripped(&self) -> bool {
        self.latest.is_some_and(|s| s.is_tripped())
    }

    /// A protocol runs (per the latest live state).
    pub fn protocol_running(&self) -> bool {
        self.latest.is_some_and(|s| s.protocol_running == 1)
    }

    /// Acknowledge is offered: only while tripped.
    pub fn can_acknowledge(&self) -> bool {
        self.tripped()
    }

    /// The trip as seen arriving.
    pub fn trip(&self) -> Option<&TripSeen> {
        self.trip.as_ref()
    }

    /// The event log, oldest first.
    pub fn log(&self) -> impl Iterator<Item = &LogEntry> {
        self.log.iter()
    }

    /// The chart ring.
    pub fn history(&self) -> &History {
        &self.history
    }

    /// The protocol form.
    pub fn form(&self) -> &ProtocolForm {
        &self.form
    }

    /// The limits form.
    pub fn limits(&self) -> &LimitsForm {
        &self.limits
    }

    /// The subject steps.
    pub fn subject(&self) -> &SubjectSteps {
        &self.subject
    }

    /// The rehearsal's hands and subject.
    pub fn rehearsal(&self) -> &Rehearsal {
        &self.rehearsal
    }

    /// The keys act as hands: the plant's control channel is there and the controller says its
    /// plant is simulated (a socket left behind by a killed controller never makes the machine
    /// look like a rehearsal).
    pub fn hands_available(&self) -> bool {
        self.rehearsal.available() && self.latest.is_some_and(|s| s.simulated == 1)
    }

    /// The simulated plant's control channel as the shell found it (looked for again and again).
    pub fn set_plant_channel(&mut self, channel: Channel) {
        if channel != self.rehearsal.channel {
            match &channel {
                Channel::Present(path) => self.push_log(format!(
                    "rehearsal: the simulated plant's hands and subject answer on {path}"
                )),
                Channel::Absent(_) if self.rehearsal.available() => {
                    self.rehearsal = Rehearsal::default();
                    self.push_log("rehearsal: the simulated plant's channel is gone".into());
                }
                _ => {}
            }
        }
        self.rehearsal.channel = channel;
    }

    /// The simulated plant's answer to a request (`Err`: refused, or the channel failed).
    pub fn handle_plant_reply(
        &mut self,
        request: PlantRequest,
        answer: Result<String, crate::rehearsal::PlantError>,
    ) {
        let failed = answer.is_err();
        let text = self.rehearsal.answered(request, answer);
        self.push_log(text.clone());
        if failed {
            self.refuse(&text);
        } else {
            self.note(&text);
        }
    }

    /// The message under the screen.
    pub fn message(&self) -> Option<&Message> {
        self.message.as_ref()
    }

    /// A value or a form is being typed into.
    pub fn typing(&self) -> bool {
        self.subject.editing_id
            || self.subject.typing_length_b.is_some()
            || self.subject.typing_note.is_some()
            || self.form.is_editing()
            || self.limits.is_editing()
            || self.subject_form.as_ref().is_some_and(|f| f.is_editing())
    }

    /// The UI's clock moved on (call at every loop turn).
    pub fn tick(&mut self, now_s: f64) {
        if now_s.is_finite() {
            self.now_s = now_s;
        }
    }

    /// The command channel's condition.
    pub fn set_link(&mut self, link: Link) {
        if link != self.link {
            let text = match &link {
                Link::Answering => "controller answers".to_string(),
                Link::NotAnswering(why) => format!("controller does not answer: {why}"),
                Link::Connecting(why) => format!("no controller: {why}"),
            };
            self.push_log(text);
        }
        self.link = link;
    }

    /// The trial folders were read (`Err`: the directory could not be listed).
    pub fn set_trials(&mut self, entries: Result<Vec<TrialEntry>, String>) {
        self.trials.loading = false;
        match entries {
            Ok(e) => {
                self.trials.entries = e;
                self.trials.error = None;
            }
            Err(why) => {
                self.trials.entries.clear();
                self.trials.error = Some(why);
            }
        }
        self.trials.selected = self
            .trials
            .selected
            .min(self.trials.entries.len().saturating_sub(1));
    }

    /// The trial folders of `dir` were read: taken when `dir` is still the list's directory
    /// (a reading of the directory the list left is dropped).
    pub fn set_trials_of(
        &mut self,
        dir: &std::path::Path,
        entries: Result<Vec<TrialEntry>, String>,
    ) {
        if dir == self.trials.dir {
            self.set_trials(entries);
        }
    }

    /// The directory of the trial folders.
    pub fn trials_dir(&self) -> &std::path::Path {
        &self.trials.dir
    }

    /// A local failure of the shell, for the log and the message line.
    pub fn report(&mut self, text: &str) {
        self.push_log(text.to_string());
        self.refuse(text);
    }

    /// Ask the shell to read the trial folders again.
    pub fn reload_trials(&mut self) {
        if !self.trials.loading {
            self.trials.loading = true;
            self.actions.push_back(UiAction::ReloadTrials);
        }
    }

    /// One live state from the controller, received at `now_s`.
    pub fn handle_state(&mut self, s: &LiveState, now_s: f64) {
        self.tick(now_s);
        let bounds = DemandBounds {
            max_velocity_a_deg_s: s.max_velocity_a_deg_s,
            max_velocity_b_deg_s: s.max_velocity_b_deg_s,
            torque_limit_a_nm: s.limit_torque_a_nm,
        };
        // Published limits only (NaN before the controller's first state with them).
        let known = [
            bounds.max_velocity_a_deg_s,
            bounds.max_velocity_b_deg_s,
            bounds.torque_limit_a_nm,
        ]
        .iter()
        .all(|v| v.is_finite());
        self.form.set_bounds(known.then_some(bounds));
        // The trial list follows the controller's trials directory.
        let dir = s.trials_dir.as_str();
        if !dir.is_empty() && std::path::Path::new(dir) != self.trials.dir {
            self.trials.dir = PathBuf::from(dir);
            self.push_log_at(
                s.t_s,
                format!("trial list: the controller's trials in {dir}"),
            );
            // A reading of the old directory may be on its way: it is dropped when it lands.
            self.trials.loading = false;
            self.reload_trials();
        }
        let prev = self.latest;
        match &prev {
            None => self.push_log_at(
                s.t_s,
                format!("live data from controller at cycle {}", s.cycle),
            ),
            Some(p) if s.cycle < p.cycle => self.push_log_at(
                s.t_s,
                format!("controller restarted (cycle {} after {})", s.cycle, p.cycle),
            ),
            _ => {}
        }
        // The end-of-trial banner: the outcome and the folder of a trial that ended while
        // this UI watched (not one that ended before it attached).
        if let Some(p) = &prev
            && s.trials_ended != p.trials_ended
        {
            let text = format!(
                "trial ended: {} (folder {})",
                s.last_outcome.as_str(),
                s.last_trial.as_str()
            );
            self.push_log_at(s.t_s, text.clone());
            if s.last_completed == 1 {
                self.note(&text);
            } else {
                self.refuse(&text);
            }
            // The closed trial appears in the list with its outcome and analysis (read once
            // it is closed: before, its folder holds a trial still being recorded).
            self.reload_trials();
        }
        let prev_phase = prev.map_or(phase::NONE, |p| p.phase);
        if s.phase != prev_phase {
            let text = format!(
                "phase {} -> {} (cycle {}/{})",
                phase::name(prev_phase),
                phase::name(s.phase),
                s.repetition,
                s.repetitions_total
            );
            self.push_log_at(s.t_s, text);
        }
        let prev_safety = prev.map(|p| p.safety_level());
        let safety = s.safety_level();
        if safety != prev_safety.unwrap_or(Some(SafetyLevel::Armed)) || prev.is_none() {
            match safety {
                Some(SafetyLevel::Tripped) => {
                    let cause = s.trip_cause.as_str().to_string();
                    self.trip = Some(TripSeen {
                        cause: cause.clone(),
                        cycle: s.cycle,
                        t_s: s.t_s,
                        before_attach: prev.is_none(),
                    });
                    self.push_log_at(
                        s.t_s,
                        format!("TRIPPED at cycle {}: {}", s.cycle, or_unknown(&cause)),
                    );
                }
                Some(SafetyLevel::Warning) => {
                    self.push_log_at(s.t_s, "WARNING band reached".into())
                }
                Some(SafetyLevel::Armed) if prev_safety == Some(Some(SafetyLevel::Tripped)) => {
                    self.push_log_at(s.t_s, "trip cleared: ARMED".into())
                }
                Some(SafetyLevel::Armed) if prev_safety.is_some() => {
                    self.push_log_at(s.t_s, "warning cleared".into())
                }
                Some(SafetyLevel::Armed) => {}
                None => self.push_log_at(s.t_s, format!("safety state unknown ({})", s.safety)),
            }
        }
        if !s.is_tripped() {
            self.trip = None;
        } else if let Some(t) = &mut self.trip
            && t.cause.is_empty()
        {
            t.cause = s.trip_cause.as_str().to_string();
        }
        let was_running = prev.is_some_and(|p| p.protocol_running == 1);
        if was_running && s.protocol_running != 1 {
            self.paused = false;
            self.push_log_at(s.t_s, format!("protocol {} ended", s.protocol.as_str()));
        } else if !was_running && s.protocol_running == 1 {
            self.push_log_at(s.t_s, format!("protocol {} running", s.protocol.as_str()));
        }
        let paused = s.paused == 1 && s.protocol_running == 1;
        if paused != self.paused && s.protocol_running == 1 {
            self.push_log_at(
                s.t_s,
                if paused {
                    "protocol PAUSED: holding".to_string()
                } else {
                    "protocol resumed".to_string()
                },
            );
        }
        self.paused = paused;
        self.subject.take_controllers(s);
        if self.subject.rom_running {
            self.subject.rom.observe(&Sample {
                cycle: s.cycle,
                t_s: s.t_s,
                angle_a_deg: Some(s.angle_a_deg).filter(|a| a.is_finite()),
                ..Sample::default()
            });
        }
        self.history.push(s);
        self.latest = Some(*s);
        self.latest_at_s = self.now_s;
    }

    /// The answer to a command the shell sent.
    pub fn handle_reply(&mut self, kind: RequestKind, reply: Reply) {
        let what = kind_name(kind);
        let (text, error) = match &reply {
            Reply::Accepted(note) if note.is_empty() => (format!("{what}: accepted"), false),
            Reply::Accepted(note) => (format!("{what}: accepted: {note}"), false),
            Reply::Refused(why) => (format!("{what}: REFUSED: {why}"), true),
            Reply::NoAnswer(why) => (format!("{what}: NO ANSWER: {why}"), true),
        };
        self.push_log(text.clone());
        self.message = Some(Message { text, error });
        if !matches!(reply, Reply::Accepted(_)) {
            if kind == RequestKind::MarkNeutral {
                self.subject.pending_neutral_deg = None;
            }
            return;
        }
        match kind {
            RequestKind::Start => {
                self.paused = false;
                self.screen = Screen::Live;
            }
            RequestKind::MarkNeutral => {
                self.subject.neutral_deg = self.subject.pending_neutral_deg.take();
            }
            RequestKind::RomBegin => {
                self.subject.rom = RomCapture::new();
                self.subject.rom_running = true;
                self.subject.rom_done = None;
            }
            RequestKind::RomEnd => {
                self.subject.rom_running = false;
                self.subject.rom_done = self.subject.rom.extremes_deg();
            }
            _ => {}
        }
    }

    /// One key.
    pub fn handle_key(&mut self, key: Key) {
        // The stop key, before anything else: every screen, overlay, form and prompt (a note
        // included: Tab types its spaces).
        if matches!(key, Key::Char(' ') | Key::Esc) {
            self.quit_asked = false;
            self.push_log("operator: STOP".into());
            self.message = Some(Message {
                text: "STOP sent: the controller trips and removes torque".into(),
                error: true,
            });
            self.send(RequestKind::Stop, "", "");
            return;
        }
        if key == Key::Interrupt {
            self.quit();
            return;
        }
        if self.quit_asked {
            self.quit_asked = false;
            if matches!(key, Key::Char('y') | Key::Char('Y')) {
                self.quit();
            } else {
                self.note("still here");
            }
            return;
        }
        if self.help {
            if matches!(
                key,
                Key::F(1) | Key::Char('?' | 'h' | 'q') | Key::Enter | Key::Backspace
            ) {
                self.help = false;
            }
            return;
        }
        if key == Key::F(1) {
            // Help opens from anywhere, a value being typed stays as it is.
            self.help = true;
            return;
        }
        if self.subject.editing_id {
            self.key_subject_id(key);
            return;
        }
        if self.subject.typing_length_b.is_some() {
            self.key_length_b(key);
            return;
        }
        if self.subject.typing_note.is_some() {
            self.key_note(key);
            return;
        }
        if self.form.is_editing() {
            self.key_form_edit(key);
            return;
        }
        if self.limits.is_editing() {
            self.key_limits_edit(key);
            return;
        }
        if self.subject_form.as_ref().is_some_and(|f| f.is_editing()) {
            self.key_subject_form_edit(key);
            return;
        }
        if self.key_global(key) {
            return;
        }
        if matches!(self.screen, Screen::Live | Screen::Setup) && self.key_hands(key) {
            return;
        }
        match self.screen {
            Screen::Live => {
                if key == Key::Char('m') {
                    self.chart_full = !self.chart_full;
                }
            }
            Screen::Setup => self.key_setup(key),
            Screen::Protocol => self.key_protocol(key),
            Screen::Confirm => self.key_confirm(key),
            Screen::Limits => self.key_limits(key),
            Screen::Subject => self.key_subject_form(key),
            Screen::Trials => self.key_trials(key),
            Screen::Log => self.key_log(key),
        }
    }

    fn key_global(&mut self, key: Key) -> bool {
        match key {
            Key::F(1) | Key::Char('?') | Key::Char('h') => self.help = true,
            Key::F(n @ 2..=6) => self.screen = Screen::TABS[usize::from(n - 2)],
            Key::Tab => self.screen = Screen::TABS[(self.screen.tab_index() + 1) % 5],
            Key::BackTab => self.screen = Screen::TABS[(self.screen.tab_index() + 4) % 5],
            Key::Char('q') => {
                self.quit_asked = true;
                self.note(if self.protocol_running() {
                    "quit? a protocol runs: it will be STOPPED. y = quit, any other key = stay"
                } else {
                    "quit? y = quit, any other key = stay"
                });
            }
            Key::Char('a') => {
                if self.can_acknowledge() {
                    self.push_log("operator: acknowledge".into());
                    self.send(RequestKind::Acknowledge, "", "");
                } else {
                    self.refuse("nothing to acknowledge: not tripped");
                }
            }
            Key::Char('p') => {
                if self.protocol_running() {
                    self.push_log("operator: pause".into());
                    self.send(RequestKind::Pause, "", "");
                } else {
                    self.refuse("nothing to pause: no protocol runs");
                }
            }
            Key::Char('r') => {
                if self.protocol_running() {
                    self.push_log("operator: resume".into());
                    self.send(RequestKind::Resume, "", "");
                } else {
                    self.refuse("nothing to resume: no protocol runs");
                }
            }
            Key::Char('s') => self.ask_start(),
            _ => return false,
        }
        true
    }

    /// The rehearsal's keys (Live and Setup): Left/Right the hands extend/flex the table, O hands
    /// off, C the subject contracts or relaxes. True when the key was one of them.
    fn key_hands(&mut self, key: Key) -> bool {
        let request = match key {
            Key::Left | Key::Right => {
                let direction = if key == Key::Right { 1.0 } else { -1.0 };
                let angle = match self.latest {
                    Some(s) if !self.state_stale() => s.angle_a_deg,
                    _ => f64::NAN,
                };
                match self.rehearsal.step(direction, angle) {
                    Some(r) => r,
                    None => {
                        self.refuse(
                            "hands: phi_A is stale, the hands need to know where the table is",
                        );
                        return true;
                    }
                }
            }
            Key::Char('o') => PlantRequest::HandsOff,
            Key::Char('c') => self.rehearsal.toggle_effort(),
            _ => return false,
        };
        self.plant(request);
        true
    }

    /// Queue a request for the simulated plant, or say why there is none.
    fn plant(&mut self, request: PlantRequest) {
        if self.latest.is_some_and(|s| s.simulated == 0) {
            self.refuse("no simulated plant here: on the machine, move the table by hand");
            return;
        }
        match &self.rehearsal.channel {
            Channel::Present(_) => {
                self.rehearsal.requested(request);
                self.push_log(format!("operator (rehearsal): {}", request.words()));
                self.actions.push_back(UiAction::Plant(request));
            }
            Channel::Absent(path) => {
                let why = if self.latest.is_some_and(|s| s.simulated == 1) {
                    format!(
                        "no hands for this simulated plant: no control socket at {path} \
                         (start tbm-sim with --control and tbm ui with --plant-control)"
                    )
                } else {
                    "no simulated plant here: on the machine, move the table by hand".to_string()
                };
                self.refuse(&why);
            }
            Channel::Unknown => self.refuse("the simulated plant's channel is not known yet"),
        }
    }

    fn key_subject_id(&mut self, key: Key) {
        match key {
            Key::Enter | Key::Tab => {
                self.subject.editing_id = false;
                let id = self.subject.id.clone();
                self.push_log(if id.is_empty() {
                    "subject id cleared".to_string()
                } else {
                    format!("subject id: {id}")
                });
            }
            Key::Backspace => {
                self.subject.id.pop();
            }
            Key::Char(c) if is_id_char(c) && self.subject.id.len() < 64 => self.subject.id.push(c),
            Key::Char(c) => self.refuse(&format!(
                "`{}` is not allowed in a subject id (letters, digits, - _ .)",
                c.escape_debug()
            )),
            Key::F(n @ 2..=6) => {
                self.subject.editing_id = false;
                self.screen = Screen::TABS[usize::from(n - 2)];
            }
            _ => {}
        }
    }

    /// Typing B's target: digits, a sign and a point; Enter sends it, Tab drops it.
    fn key_length_b(&mut self, key: Key) {
        let Some(text) = self.subject.typing_length_b.as_mut() else {
            return;
        };
        match key {
            Key::Enter => {
                let text = self.subject.typing_length_b.take().unwrap_or_default();
                if text.is_empty() {
                    self.note("B's target: nothing typed, nothing sent");
                } else {
                    self.push_log(format!("operator: B's target {text} deg"));
                    self.send(RequestKind::SetLengthB, &text, "");
                }
            }
            Key::Tab => {
                self.subject.typing_length_b = None;
                self.note("typed value dropped");
            }
            Key::Backspace => {
                text.pop();
            }
            Key::Char(c)
                if (c.is_ascii_digit() || matches!(c, '-' | '+' | '.')) && text.len() < 16 =>
            {
                text.push(c)
            }
            Key::Char(c) => {
                let c = c.escape_debug().to_string();
                self.refuse(&format!("`{c}` is not part of an angle: digits, - and ."));
            }
            _ => {}
        }
    }

    /// Typing the note for the next trial: one line of text. Space stays the stop, so Tab types
    /// a space; Enter sends the note (empty clears the controller's), F2..F6 leave it unsent.
    fn key_note(&mut self, key: Key) {
        let Some(text) = self.subject.typing_note.as_mut() else {
            return;
        };
        match key {
            Key::Enter => {
                let text = self.subject.typing_note.take().unwrap_or_default();
                self.push_log(format!("operator: note {text:?}"));
                self.send(RequestKind::SetNote, text.trim(), "");
            }
            Key::F(n @ 2..=6) => {
                self.subject.typing_note = None;
                self.note("typed note dropped");
                self.screen = Screen::TABS[usize::from(n - 2)];
            }
            Key::Backspace => {
                text.pop();
            }
            Key::Tab if text.len() < ipc::Text::CAPACITY => text.push(' '),
            Key::Char(c) if !c.is_control() && text.len() + c.len_utf8() <= ipc::Text::CAPACITY => {
                text.push(c)
            }
            Key::Char(c) if !c.is_control() => self.refuse(&format!(
                "a note holds at most {} bytes",
                ipc::Text::CAPACITY
            )),
            _ => {}
        }
    }

    fn key_form_edit(&mut self, key: Key) {
        let outcome = edit_key(&mut self.form, key);
        self.edit_outcome(outcome, "value taken");
    }

    /// Tell the operator what a key did to the value being typed.
    fn edit_outcome(&mut self, outcome: EditOutcome, taken: &str) {
        match outcome {
            EditOutcome::Taken => self.note(taken),
            EditOutcome::Refused(why) => self.refuse(&format!("refused: {why}")),
            EditOutcome::Dropped => self.note("typed value dropped"),
            EditOutcome::Left(screen) => self.screen = screen,
            EditOutcome::Typing => {}
        }
    }

    fn key_setup(&mut self, key: Key) {
        match key {
            Key::Enter => self.subject.editing_id = true,
            Key::Char('i') => {
                self.form.choose("idle");
                self.ask_start();
            }
            Key::Char('n') => {
                let angle = self.latest.map(|s| s.angle_a_deg).filter(|a| a.is_finite());
                if self.state_stale() || angle.is_none() {
                    self.refuse("cannot mark neutral: phi_A is stale");
                } else {
                    self.subject.pending_neutral_deg = angle;
                    self.push_log("operator: mark neutral".into());
                    self.send(RequestKind::MarkNeutral, "", "");
                }
            }
            Key::Char('b') => {
                self.push_log("operator: ROM test begins".into());
                self.send(RequestKind::RomBegin, "", "");
            }
            Key::Char('l') => self.open_limits(),
            Key::Char('u') if self.subject.id.is_empty() => {
                self.refuse("type the subject id first (Enter), then U shows the subject's row")
            }
            Key::Char('u') => {
                self.subject_form = Some(SubjectForm::new(&self.subject.id));
                self.actions.push_back(UiAction::LoadSubjects);
                self.screen = Screen::Subject;
            }
            Key::Char('g') => self.subject.typing_length_b = Some(String::new()),
            Key::Char('t') => {
                // Start from the controller's note, to correct it rather than type it again.
                let held = self.latest.map(|s| s.next_note.as_str().to_string());
                self.subject.typing_note = Some(held.unwrap_or_default());
            }
            Key::Char('e') => {
                if self.subject.rom_running {
                    self.push_log("operator: ROM test ends".into());
                    self.send(RequestKind::RomEnd, "", "");
                } else {
                    self.refuse("no ROM test running: B begins it");
                }
            }
            _ => {}
        }
    }

    fn key_protocol(&mut self, key: Key) {
        match key {
            Key::Up => self.form.move_selection(-1),
            Key::Down => self.form.move_selection(1),
            Key::Left => self.form.cycle_protocol(-1),
            Key::Right => self.form.cycle_protocol(1),
            Key::Enter => self.form.begin_edit(),
            // Typing a value starts editing the selected field.
            Key::Char(c)
                if c.is_ascii_digit() || matches!(c, '-' | '+' | '.' | '{' | '[' | '"') =>
            {
                self.form.begin_edit_with(c)
            }
            Key::Char('d') => {
                self.form.reset();
                self.note("defaults of the paper restored");
            }
            _ => {}
        }
    }

    fn open_limits(&mut self) {
        match self.latest {
            Some(s) if !self.state_stale() => {
                self.limits.load(&s);
                self.screen = Screen::Limits;
            }
            _ => self.refuse("limits unknown: no live data from the controller"),
        }
    }

    fn key_limits(&mut self, key: Key) {
        match key {
            Key::Up => self.limits.move_selection(-1),
            Key::Down => self.limits.move_selection(1),
            Key::Enter => self.limits.begin_edit(),
            Key::Char(c) if c.is_ascii_digit() || matches!(c, '-' | '+' | '.') => {
                self.limits.begin_edit_with(c)
            }
            Key::Char('d') => self.open_limits(),
            Key::Char('y') | Key::Char('Y') => {
                if self.protocol_running() {
                    self.refuse("limits cannot change while a protocol runs: Space stops it");
                } else if let Err(why) = self.limits.check_all() {
                    self.refuse(&format!("limits not sent: {why}"));
                } else {
                    let body = self.limits.body_toml();
                    self.push_log("operator: set limits".into());
                    self.send(RequestKind::SetLimits, "", &body);
                }
            }
            Key::Char('n') | Key::Backspace => {
                self.screen = Screen::Setup;
                self.note("limits unchanged");
            }
            _ => {}
        }
    }

    fn key_subject_form(&mut self, key: Key) {
        let Some(form) = self.subject_form.as_mut() else {
            self.screen = Screen::Setup;
            return;
        };
        match key {
            Key::Up => form.move_selection(-1),
            Key::Down => form.move_selection(1),
            Key::Enter => form.begin_edit(),
            Key::Char('y') | Key::Char('Y') => match (form.state(), form.subject()) {
                (RowState::Reading, _) => self.refuse("the subjects file is still being read"),
                (RowState::Unreadable(why), _) => {
                    let why = why.clone();
                    self.refuse(&format!("not saved: {why}"))
                }
                (_, Err(why)) => self.refuse(&format!("not saved: {why}")),
                (_, Ok(s)) => {
                    self.push_log(format!("operator: subject {} saved", s.id));
                    self.actions.push_back(UiAction::SaveSubject(s));
                }
            },
            Key::Char('n') | Key::Backspace => {
                self.subject_form = None;
                self.screen = Screen::Setup;
                self.note("subject's row unchanged");
            }
            Key::Char(c) if !c.is_control() => form.begin_edit_with(c),
            _ => {}
        }
    }

    /// Typing into the subject's row: as every form, except that Tab types a space (Space stays
    /// the stop; notes have words).
    fn key_subject_form_edit(&mut self, key: Key) {
        let Some(form) = self.subject_form.as_mut() else {
            return;
        };
        if key == Key::Tab {
            form.type_char(' ');
            return;
        }
        let outcome = edit_key(form, key);
        self.edit_outcome(outcome, "value taken: Y saves the row");
    }

    /// What reading the subjects file gave (for the Subject screen).
    pub fn set_subjects(
        &mut self,
        read: Result<Vec<analysis::subjects::Subject>, SubjectsFileError>,
    ) {
        if let Some(form) = self.subject_form.as_mut() {
            form.load(read.as_deref());
        }
    }

    /// What saving the subject's row gave: the file written, or why not.
    pub fn subject_saved(&mut self, saved: Result<std::path::PathBuf, SubjectsFileError>) {
        match saved {
            Ok(path) => {
                if let Some(f) = self.subject_form.take() {
                    self.note(&format!("subject {} saved in {}", f.id(), path.display()));
                }
                self.screen = Screen::Setup;
            }
            Err(why) => self.refuse(&format!("subject not saved: {why}")),
        }
    }

    /// The subject's row being shown, if the Subject screen is open.
    pub fn subject_form(&self) -> Option<&SubjectForm> {
        self.subject_form.as_ref()
    }

    fn key_limits_edit(&mut self, key: Key) {
        let outcome = edit_key(&mut self.limits, key);
        self.edit_outcome(outcome, "value taken: Y sends the limits");
    }

    fn key_confirm(&mut self, key: Key) {
        match key {
            Key::Char('y') | Key::Char('Y') => {
                let id = self.subject.id.clone();
                let body = self.form.body_toml();
                // Rehearsal: the investigator lets go of a table the motor is to move, and the
                // subject relaxes for every test but the contraction's hold (sect. 2.2).
                let spec = self.form.spec();
                let moves_a = !matches!(spec, ProtocolSpec::Idle(_) | ProtocolSpec::LengthSetup(_));
                let hold = matches!(spec, ProtocolSpec::StaticHold(_));
                if moves_a && self.rehearsal.hands_on() {
                    self.plant(PlantRequest::HandsOff);
                }
                if !hold && self.rehearsal.effort_on() {
                    self.plant(PlantRequest::Relax);
                }
                self.push_log(format!(
                    "operator: start {} for subject {id}",
                    self.form.spec().name()
                ));
                self.send(RequestKind::Start, &id, &body);
                self.screen = Screen::Live;
            }
            Key::Char('n') | Key::Backspace => {
                self.screen = Screen::Protocol;
                self.note("start cancelled");
            }
            _ => {}
        }
    }

    fn key_trials(&mut self, key: Key) {
        let n = self.trials.entries.len();
        match key {
            Key::Up => self.trials.selected = self.trials.selected.saturating_sub(1),
            Key::Down if n > 0 => self.trials.selected = (self.trials.selected + 1).min(n - 1),
            Key::Char('l') => self.reload_trials(),
            _ => {}
        }
    }

    fn key_log(&mut self, key: Key) {
        let max = self.log.len().saturating_sub(1);
        self.log_scroll = match key {
            Key::Up => self.log_scroll.saturating_add(1),
            Key::Down => self.log_scroll.saturating_sub(1),
            Key::PageUp => self.log_scroll.saturating_add(10),
            Key::PageDown => self.log_scroll.saturating_sub(10),
            _ => self.log_scroll,
        }
        .min(max);
    }

    fn ask_start(&mut self) {
        if self.protocol_running() {
            self.refuse("a protocol runs: stop it (Space) before starting another");
        } else if self.subject.id.is_empty() {
            self.screen = Screen::Setup;
            self.refuse("no subject id: press Enter here and type it");
        } else {
            self.screen = Screen::Confirm;
        }
    }

    fn quit(&mut self) {
        if self.protocol_running() {
            self.push_log("operator: quit, protocol stopped".into());
            self.send(RequestKind::Stop, "", "");
        }
        self.actions.push_back(UiAction::Quit);
    }

    fn send(&mut self, kind: RequestKind, text: &str, body: &str) {
        self.actions.push_back(UiAction::Send(Command {
            kind,
            text: text.to_string(),
            body: body.to_string(),
        }));
    }

    fn note(&mut self, text: &str) {
        self.message = Some(Message {
            text: text.to_string(),
            error: false,
        });
    }

    fn refuse(&mut self, text: &str) {
        self.message = Some(Message {
            text: text.to_string(),
            error: true,
        });
    }

    fn push_log(&mut self, text: String) {
        let t = self.latest.map(|s| s.t_s);
        self.push_entry(LogEntry { t_s: t, text });
    }

    fn push_log_at(&mut self, t_s: f64, text: String) {
        self.push_entry(LogEntry {
            t_s: Some(t_s),
            text,
        });
    }

    fn push_entry(&mut self, e: LogEntry) {
        if self.log.len() == LOG_CAPACITY {
            self.log.pop_front();
        }
        self.log.push_back(e);
    }
}

/// What a key did to the value being typed into a form.
#[derive(Debug, Clone, PartialEq)]
enum EditOutcome {
    /// Still typing (a character typed or deleted, or a key without meaning here).
    Typing,
    /// Enter: the value was taken.
    Taken,
    /// Enter: the value was refused, for this reason; typing goes on.
    Refused(String),
    /// Tab: the typed value was dropped.
    Dropped,
    /// A screen key: the typed value was dropped and that screen opened.
    Left(Screen),
}

/// A key while a value is typed into `form` (the protocol form or the limits form).
fn edit_key(form: &mut impl CheckedForm, key: Key) -> EditOutcome {
    match key {
        Key::Enter => {
            if form.commit() {
                EditOutcome::Taken
            } else {
                let why = form.last_refusal().map(|(_, why)| why.to_string());
                why.map_or(EditOutcome::Typing, EditOutcome::Refused)
            }
        }
        Key::Tab => {
            form.cancel_edit();
            EditOutcome::Dropped
        }
        Key::Backspace => {
            form.backspace();
            EditOutcome::Typing
        }
        Key::Char(c) => {
            form.type_char(c);
            EditOutcome::Typing
        }
        Key::F(n @ 2..=6) => {
            form.cancel_edit();
            EditOutcome::Left(Screen::TABS[usize::from(n - 2)])
        }
        _ => EditOutcome::Typing,
    }
}

/// Characters a subject id may hold (it names a folder).
fn is_id_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.')
}

fn or_unknown(s: &str) -> &str {
    if s.is_empty() { "(cause not given)" } else { s }
}

/// The command's name in the log.
pub fn kind_name(kind: RequestKind) -> &'static str {
    match kind {
        RequestKind::Presence => "presence",
        RequestKind::Start => "start",
        RequestKind::Pause => "pause",
        RequestKind::Resume => "resume",
        RequestKind::Stop => "STOP",
        RequestKind::EStop => "E-STOP",
        RequestKind::Acknowledge => "acknowledge",
        RequestKind::SetLimits => "set limits",
        RequestKind::MarkNeutral => "mark neutral",
        RequestKind::RomBegin => "ROM begin",
        RequestKind::RomEnd => "ROM end",
        RequestKind::SetLengthB => "B's target",
        RequestKind::SetNote => "note",
    }
}
