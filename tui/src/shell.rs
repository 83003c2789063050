//! The thin shell: the crossterm terminal (restored on exit, on error and on panic), the 20 Hz
//! loop that feeds the [`App`] with keys and live states and executes its [`UiAction`]s, and a
//! command thread that owns the [`CommandClient`] and sends operator presence regularly (the
//! controller's watchdog stops a protocol when the UI goes away), and a rehearsal thread that
//! carries the hands' and the subject's requests to the simulated plant's control socket.
//!
//! Nothing here decides anything: a missing controller is shown by the app, not an error here.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::fs::FileTypeExt;
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::time::{Duration, Instant};

use ratatui::crossterm::event::{self, Event, KeyCode, KeyEvent, KeyEventKind, KeyModifiers};

use super::app::{App, Command, Key, Link, Reply, UiAction};
use super::rehearsal::{Channel, PlantError, PlantRequest, parse_answer};
use super::subject_form::SubjectsFileError;
use super::trials::{TrialEntry, load_trials};
use super::view;
use analysis::subjects::{SUBJECTS_FILE, Subject, read_subjects, upsert, write_subjects};
use ipc::{CommandClient, Instance, RequestKind, SessionToken, StateSubscriber};

/// Where the trial folders are unless `TBM_TRIALS_DIR` says otherwise.
pub const DEFAULT_TRIALS_DIR: &str = "trials";

/// Settings of the UI process.
#[derive(Debug, Clone)]
pub struct UiOptions {
    /// The controller instance (`tbm/<instance>/...` services, `<instance>.token`).
    pub instance: Instance,
    /// The directory of the trial folders.
    pub trials_dir: PathBuf,
    /// Loop period: keys, live states, redraw (50 ms: 20 Hz).
    pub tick: Duration,
    /// How often presence is sent; well under the controller's watchdog (default 1 s).
    pub presence_period: Duration,
    /// How long a command waits for its answer.
    pub reply_timeout: Duration,
    /// Pause between attempts to attach to a missing controller (and between looks for the
    /// simulated plant's control socket).
    pub retry_period: Duration,
    /// The simulated plant's control socket (`None`: the embedded plant's of this instance,
    /// [`Instance::plant_control_path`]).
    pub plant_control: Option<PathBuf>,
}

impl UiOptions {
    /// Defaults for `instance`; the trials directory from `TBM_TRIALS_DIR`, else `trials`.
    pub fn new(instance: &Instance) -> Self {
        Self {
            instance: instance.clone(),
            trials_dir: std::env::var_os("TBM_TRIALS_DIR")
                .map(PathBuf::from)
                .unwrap_or_else(|| PathBuf::from(DEFAULT_TRIALS_DIR)),
            tick: Duration::from_millis(50),
            presence_period: Duration::from_millis(200),
            reply_timeout: Duration::from_millis(500),
            retry_period: Duration::from_secs(1),
            plant_control: None,
        }
    }
}

/// Run the operator UI for controller `instance` until the operator quits.
pub fn run(instance: &Instance) -> std::io::Result<()> {
    run_with(UiOptions::new(instance))
}

/// Restores the terminal when dropped (normal exit and early error return; ratatui's panic
/// hook covers panics).
struct TerminalGuard;

impl Drop for TerminalGuard {
    fn drop(&mut self) {
        ratatui::restore();
    }
}

/// Run the operator UI with `options`. Errors are the terminal's (or a thread that cannot be
/// started).
pub fn run_with(options: UiOptions) -> std::io::Result<()> {
    tracing::info!(
        instance = options.instance.name(),
        root = %options.instance.root().display(),
        trials = %options.trials_dir.display(),
        "operator UI started"
    );
    let mut terminal = ratatui::try_init()?;
    let _guard = TerminalGuard;
    let mut app = App::new(options.instance.name(), options.trials_dir.clone());

    let (cmd_tx, cmd_rx) = mpsc::channel::<Command>();
    let (event_tx, event_rx) = mpsc::channel::<WorkerEvent>();
    let plant_events = event_tx.clone();
    let worker = {
        let options = options.clone();
        std::thread::Builder::new()
            .name("tbm-ui-commands".into())
            .spawn(move || command_worker(&options, &cmd_rx, &event_tx))?
    };
    let (trials_tx, trials_rx) = mpsc::channel::<TrialsRead>();
    let plant_path = match &options.plant_control {
        Some(p) => Some(p.clone()),
        None => options.instance.plant_control_path().ok(),
    };
    let (plant_tx, plant_rx) = mpsc::channel::<PlantRequest>();
    let plant_worker = {
        let path = plant_path.clone();
        let events = plant_events;
        let timeout = options.reply_timeout;
        std::thread::Builder::new()
            .name("tbm-ui-rehearsal".into())
            .spawn(move || plant_worker(path.as_deref(), timeout, &plant_rx, &events))?
    };
    let mut next_plant_look = Instant::now();

    let start = Instant::now();
    let mut subscriber: Option<StateSubscriber> = None;
    let mut next_attach = start;
    let mut attach_error: Option<String> = None;
    app.reload_trials();

    'outer: loop {
        let now = Instant::now();
        let now_s = now.duration_since(start).as_secs_f64();
        app.tick(now_s);

        if now >= next_plant_look {
            next_plant_look = now + options.retry_period;
            app.set_plant_channel(look_for_plant(plant_path.as_deref()));
        }
        if subscriber.is_none() && now >= next_attach {
            match StateSubscriber::attach(&options.instance) {
                Ok(s) => {
                    subscriber = Some(s);
                    attach_error = None;
                }
                Err(e) => {
                    let text = format!("live state: {e}");
                    if attach_error.as_deref() != Some(text.as_str()) {
                        app.report(&text);
                        attach_error = Some(text);
                    }
                    next_attach = now + options.retry_period;
                }
            }
        }
        if let Some(sub) = &subscriber
            && let Err(e) = sub.drain(|s| app.handle_state(s, now_s))
        {
            app.report(&format!("live state lost: {e}"));
            subscriber = None;
            next_attach = now + options.retry_period;
        }
        for ev in event_rx.try_iter() {
            match ev {
                WorkerEvent::Reply(kind, reply) => app.handle_reply(kind, reply),
                WorkerEvent::Link(link) => app.set_link(link),
                WorkerEvent::Plant(request, answer) => app.handle_plant_reply(request, answer),
            }
        }
        for (dir, trials) in trials_rx.try_iter() {
            app.set_trials_of(&dir, trials);
        }

        terminal.draw(|f| view::draw(f, &app))?;

        let deadline = now + options.tick;
        loop {
            let wait = deadline.saturating_duration_since(Instant::now());
            if !event::poll(wait)? {
                break;
            }
            if let Event::Key(k) = event::read()?
                && let Some(key) = map_key(&k)
            {
                app.handle_key(key);
            }
            while let Some(action) = app.poll_action() {
                if execute(action, &mut app, &cmd_tx, &plant_tx, &trials_tx) {
                    break 'outer;
                }
            }
        }
        while let Some(action) = app.poll_action() {
            if execute(action, &mut app, &cmd_tx, &plant_tx, &trials_tx) {
                break 'outer;
            }
        }
    }
    // Hand the last commands (a stop on quit) to the worker and let it send them.
    drop(cmd_tx);
    drop(plant_tx);
    let _ = worker.join();
    // Not joined: rehearsal requests still queued are not worth a wait at quit.
    drop(plant_worker);
    drop(terminal);
    Ok(())
}

/// A trials directory and what reading it gave.
type TrialsRead = (PathBuf, Result<Vec<TrialEntry>, String>);

/// Carry out one action; true to quit.
fn execute(
    action: UiAction,
    app: &mut App,
    commands: &Sender<Command>,
    plant: &Sender<PlantRequest>,
    trials: &Sender<TrialsRead>,
) -> bool {
    match action {
        UiAction::Send(c) => {
            if commands.send(c).is_err() {
                app.report("command thread ended: commands cannot be sent");
            }
        }
        UiAction::Plant(r) => {
            if plant.send(r).is_err() {
                app.handle_plant_reply(r, Err(PlantError::WorkerGone));
            }
        }
        UiAction::ReloadTrials => {
            let dir = app.trials_dir().to_path_buf();
            let tx = trials.clone();
            let spawned = std::thread::Builder::new()
                .name("tbm-ui-trials".into())
                .spawn(move || {
                    let read = load_trials(&dir);
                    let _ = tx.send((dir, read));
                });
            if let Err(e) = spawned {
                app.set_trials(Err(format!("cannot start the reader: {e}")));
            }
        }
        UiAction::LoadSubjects => {
            let path = app.trials_dir().join(SUBJECTS_FILE);
            app.set_subjects(read_subjects_file(&path));
        }
        UiAction::SaveSubject(subject) => {
            let path = app.trials_dir().join(SUBJECTS_FILE);
            app.subject_saved(save_subject(&path, subject).map(|()| path));
        }
        UiAction::Quit => return true,
    }
    false
}

/// The subjects file's rows; none when there is no file yet.
fn read_subjects_file(path: &Path) -> Result<Vec<Subject>, SubjectsFileError> {
    match std::fs::File::open(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(source) => Err(SubjectsFileError::Read {
            path: path.to_path_buf(),
            source,
        }),
        Ok(f) => {
            read_subjects(std::io::BufReader::new(f)).map_err(|source| SubjectsFileError::Invalid {
                path: path.to_path_buf(),
                source,
            })
        }
    }
}

/// `subject` into the subjects file at `path`: the file read and checked first (a file that does
/// not read is left as it is), the row replaced or added, the whole written beside it, synced and
/// renamed into place, the folder synced (a crash leaves the old file or the new one, never half).
fn save_subject(path: &Path, subject: Subject) -> Result<(), SubjectsFileError> {
    let mut subjects = read_subjects_file(path)?;
    upsert(&mut subjects, subject);
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
    if let Some(dir) = dir {
        std::fs::create_dir_all(dir).map_err(|source| SubjectsFileError::CreateDir {
            dir: dir.to_path_buf(),
            source,
        })?;
    }
    let tmp = path.with_extension(format!("csv.tmp-{}", std::process::id()));
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        write_subjects(&mut f, &subjects)?;
        f.flush()?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        // The rename itself reaches the disk with its folder.
        match dir {
            Some(dir) => std::fs::File::open(dir)?.sync_all(),
            None => Ok(()),
        }
    })();
    written.map_err(|source| {
        let _ = std::fs::remove_file(&tmp);
        SubjectsFileError::Write {
            path: path.to_path_buf(),
            source,
        }
    })
}

/// The terminal's key as the app's key (`None` for releases).
pub fn map_key(k: &KeyEvent) -> Option<Key> {
    if k.kind == KeyEventKind::Release {
        return None;
    }
    let ctrl = k.modifiers.contains(KeyModifiers::CONTROL);
    Some(match k.code {
        KeyCode::Char('c') if ctrl => Key::Interrupt,
        KeyCode::Char(_) if ctrl => Key::Other,
        KeyCode::Char(c) => Key::Char(c),
        KeyCode::Enter => Key::Enter,
        KeyCode::Esc => Key::Esc,
        KeyCode::Backspace => Key::Backspace,
        KeyCode::Tab => Key::Tab,
        KeyCode::BackTab => Key::BackTab,
        KeyCode::Up => Key::Up,
        KeyCode::Down => Key::Down,
        KeyCode::Left => Key::Left,
        KeyCode::Right => Key::Right,
        KeyCode::PageUp => Key::PageUp,
        KeyCode::PageDown => Key::PageDown,
        KeyCode::F(n) => Key::F(n),
        _ => Key::Other,
    })
}

/// What the command and rehearsal threads tell the loop.
enum WorkerEvent {
    /// The answer to a command.
    Reply(RequestKind, Reply),
    /// The channel's condition changed or was checked.
    Link(Link),
    /// The simulated plant's answer to a rehearsal request.
    Plant(PlantRequest, Result<String, PlantError>),
}

/// Whether the simulated plant's control socket is at `path`.
fn look_for_plant(path: Option<&Path>) -> Channel {
    let Some(path) = path else {
        return Channel::Absent("(the IPC root cannot be used)".into());
    };
    let shown = path.display().to_string();
    match std::fs::metadata(path) {
        Ok(m) if m.file_type().is_socket() => Channel::Present(shown),
        _ => Channel::Absent(shown),
    }
}

/// One request line to the plant's control socket and its answer, within `timeout`.
pub fn ask_plant(path: &Path, line: &str, timeout: Duration) -> Result<String, PlantError> {
    let fail = |e: std::io::Error| PlantError::Channel {
        path: path.display().to_string(),
        reason: e.to_string(),
    };
    let mut s = UnixStream::connect(path).map_err(fail)?;
    s.set_read_timeout(Some(timeout)).map_err(fail)?;
    s.set_write_timeout(Some(timeout)).map_err(fail)?;
    writeln!(s, "{line}").map_err(fail)?;
    let mut answer = String::new();
    BufReader::new(s).read_line(&mut answer).map_err(fail)?;
    parse_answer(&answer)
}

/// Carries rehearsal requests to the plant's socket, one at a time, in order; ends when the
/// loop drops its sender.
fn plant_worker(
    path: Option<&Path>,
    timeout: Duration,
    rx: &Receiver<PlantRequest>,
    tx: &Sender<WorkerEvent>,
) {
    for request in rx {
        let answer = match path {
            Some(p) => ask_plant(p, &request.line(), timeout),
            None => Err(PlantError::NoSocket),
        };
        if tx.send(WorkerEvent::Plant(request, answer)).is_err() {
            return;
        }
    }
}

/// Owns the command client: sends the loop's commands (stops first) and presence every
/// `presence_period`; re-reads the token and re-attaches when the controller is missing or
/// restarted. Ends when the loop drops its sender, after sending what is queued.
fn command_worker(options: &UiOptions, rx: &Receiver<Command>, tx: &Sender<WorkerEvent>) {
    let mut client: Option<CommandClient> = None;
    let mut next_attach = Instant::now();
    let mut next_presence = Instant::now();
    let mut last_link: Option<Link> = None;
    let mut report = |link: Link| {
        if last_link.as_ref() != Some(&link) {
            let _ = tx.send(WorkerEvent::Link(link.clone()));
            last_link = Some(link);
        }
    };
    let mut not_connected = String::from("not attached yet");
    loop {
        let now = Instant::now();
        if client.is_none() && now >= next_attach {
            let attached = SessionToken::read(&options.instance)
                .map_err(|e| e.to_string())
                .and_then(|t| {
                    CommandClient::attach(&options.instance, t).map_err(|e| e.to_string())
                });
            match attached {
                Ok(c) => client = Some(c),
                Err(e) => {
                    not_connected = e.clone();
                    report(Link::Connecting(e));
                    next_attach = now + options.retry_period;
                }
            }
        }
        let wait = next_presence.saturating_duration_since(Instant::now());
        let mut batch = Vec::new();
        let mut closed = false;
        match rx.recv_timeout(wait) {
            Ok(c) => batch.push(c),
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => closed = true,
        }
        batch.extend(rx.try_iter());
        // Stops jump the queue (stable: the rest keep their order).
        batch.sort_by_key(|c| c.kind != RequestKind::Stop);
        for c in batch {
            let reply = match &client {
                None => Reply::NoAnswer(format!("no controller: {not_connected}")),
                Some(cl) => match cl.call(c.kind, &c.text, &c.body, options.reply_timeout) {
                    Ok(r) if r.accepted == 1 => Reply::Accepted(r.reason.as_str().into()),
                    Ok(r) => Reply::Refused(r.reason.as_str().into()),
                    Err(e) => Reply::NoAnswer(e.to_string()),
                },
            };
            let _ = tx.send(WorkerEvent::Reply(c.kind, reply));
        }
        if closed {
            return;
        }
        if Instant::now() >= next_presence {
            next_presence = Instant::now() + options.presence_period;
            if let Some(cl) = &client {
                match cl.call(RequestKind::Presence, "", "", options.reply_timeout) {
                    Ok(r) if r.accepted == 1 => report(Link::Answering),
                    Ok(r) => {
                        let why = r.reason.as_str().to_string();
                        // A restarted controller has a new token: read it again.
                        if why.contains("session token") {
                            client = None;
                        }
                        report(Link::NotAnswering(format!("presence refused: {why}")));
                    }
                    Err(e) => report(Link::NotAnswering(e.to_string())),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc::{CommandServer, OperatorReply};
    use ratatui::crossterm::event::KeyEventState;

    /// `name` in this test binary's private IPC root: no test touches the environment.
    fn instance(name: &str) -> Instance {
        let root = std::env::temp_dir().join(format!("tbm-ipc-tui-{}", std::process::id()));
        Instance::new(name, root).unwrap()
    }

    fn options(instance: &Instance) -> UiOptions {
        UiOptions {
            presence_period: Duration::from_millis(20),
            reply_timeout: Duration::from_secs(2),
            retry_period: Duration::from_millis(20),
            ..UiOptions::new(instance)
        }
    }

    fn stop() -> Command {
        Command {
            kind: RequestKind::Stop,
            text: String::new(),
            body: String::new(),
        }
    }

    /// The row goes into the file in place of its id's row (others kept as they were, a new id
    /// appended); no temporary file is left; a file that does not read is never written over.
    #[test]
    fn a_saved_subject_replaces_its_row_and_an_unreadable_file_is_left_alone() {
        let dir = std::env::temp_dir().join(format!("tbm-tui-subjects-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = dir.join("trials").join(SUBJECTS_FILE);
        let s01 = Subject::from_fields(&["s01", "f", "30", "1.7", "60", "", ""]).unwrap();
        save_subject(&path, s01.clone()).unwrap();
        let s02 = Subject::from_fields(&["s02", "m", "41", "", "", "pilot", "a, b"]).unwrap();
        save_subject(&path, s02.clone()).unwrap();
        let s01b = Subject::from_fields(&["s01", "f", "31", "1.7", "61", "", "re-run"]).unwrap();
        save_subject(&path, s01b.clone()).unwrap();
        assert_eq!(read_subjects_file(&path).unwrap(), vec![s01b, s02]);
        let left: Vec<_> = std::fs::read_dir(path.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(left, vec![std::ffi::OsString::from(SUBJECTS_FILE)]);
        let broken = "id,sex\ns01,q\n";
        std::fs::write(&path, broken).unwrap();
        let err = save_subject(&path, s01).unwrap_err().to_string();
        assert!(err.contains("nothing is written until it reads"), "{err}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), broken);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_worker_sends_presence_and_the_stop() {
        let w1 = instance("tui-w1");
        let token = SessionToken::create(&w1).unwrap();
        let server = CommandServer::create(&w1, token).unwrap();
        let (cmd_tx, cmd_rx) = mpsc::channel();
        let (ev_tx, ev_rx) = mpsc::channel();
        let opts = options(&w1);
        let worker = std::thread::spawn(move || command_worker(&opts, &cmd_rx, &ev_tx));
        cmd_tx.send(stop()).unwrap();
        let (mut presence, mut stops) = (0, 0);
        let end = Instant::now() + Duration::from_secs(20);
        while (presence < 2 || stops < 1) && Instant::now() < end {
            server.poll(|c| match c.kind {
                RequestKind::Presence => {
                    presence += 1;
                    OperatorReply::ok("")
                }
                RequestKind::Stop => {
                    stops += 1;
                    OperatorReply::ok("stopped")
                }
                _ => OperatorReply::refused("unexpected"),
            });
            std::thread::sleep(Duration::from_millis(1));
        }
        assert!(
            presence >= 2 && stops == 1,
            "presence {presence}, stops {stops}"
        );
        drop(cmd_tx);
        // The worker may be waiting for a presence answer: keep answering until it ends.
        while !worker.is_finished() {
            server.poll(|_| OperatorReply::ok(""));
            std::thread::sleep(Duration::from_millis(1));
        }
        worker.join().unwrap();
        let events: Vec<_> = ev_rx.try_iter().collect();
        assert!(events.iter().any(|e| matches!(e,
            WorkerEvent::Reply(RequestKind::Stop, Reply::Accepted(n)) if n == "stopped")));
        assert!(
            events
                .iter()
                .any(|e| matches!(e, WorkerEvent::Link(Link::Answering)))
        );
    }

    #[test]
    fn without_a_controller_a_stop_is_answered_no_answer() {
        let (cmd_tx, cmd_rx) = mpsc::channel();
        let (ev_tx, ev_rx) = mpsc::channel();
        cmd_tx.send(stop()).unwrap();
        drop(cmd_tx);
        command_worker(&options(&instance("tui-nobody")), &cmd_rx, &ev_tx);
        let events: Vec<_> = ev_rx.try_iter().collect();
        assert!(events.iter().any(|e| matches!(e,
            WorkerEvent::Link(Link::Connecting(why)) if why.contains("token"))));
        assert!(events.iter().any(|e| matches!(e,
            WorkerEvent::Reply(RequestKind::Stop, Reply::NoAnswer(why)) if why.contains("no controller"))));
    }

    #[test]
    fn terminal_keys_map_to_app_keys() {
        let k = |code, modifiers, kind| KeyEvent {
            code,
            modifiers,
            kind,
            state: KeyEventState::NONE,
        };
        let press = KeyEventKind::Press;
        let none = KeyModifiers::NONE;
        assert_eq!(
            map_key(&k(KeyCode::Char(' '), none, press)),
            Some(Key::Char(' '))
        );
        assert_eq!(map_key(&k(KeyCode::Esc, none, press)), Some(Key::Esc));
        assert_eq!(
            map_key(&k(KeyCode::Esc, none, KeyEventKind::Repeat)),
            Some(Key::Esc)
        );
        assert_eq!(map_key(&k(KeyCode::Esc, none, KeyEventKind::Release)), None);
        assert_eq!(
            map_key(&k(KeyCode::Char('c'), KeyModifiers::CONTROL, press)),
            Some(Key::Interrupt)
        );
        assert_eq!(map_key(&k(KeyCode::F(1), none, press)), Some(Key::F(1)));
    }

    /// A stand-in controller for a smoke run of the real terminal loop: publishes a live state
    /// at 50 Hz, runs a fake cyclic protocol on Start, trips on Stop, clears on Acknowledge.
    fn fake_controller(instance: &Instance) {
        use ipc::{LiveState, StatePublisher, Text};
        use protocols::protocol::ProtocolSpec;
        let token = SessionToken::create(instance).unwrap();
        let server = CommandServer::create(instance, token).unwrap();
        let publisher = StatePublisher::create(instance).unwrap();
        let mut s = LiveState {
            simulated: 1,
            bus: Text::new("shm:fake"),
            connection: 2,
            drive_status: [1, 1],
            heartbeat_age_ms: [20, 20, 20, u32::MAX],
            nmt_state: [0x05; 4],
            limit_torque_a_nm: 80.0,
            limit_torque_b_nm: 40.0,
            warning_torque_a_nm: 72.0,
            torque_a_nm: 0.0,
            torque_b_nm: 0.0,
            angle_a_deg: -50.0,
            angle_b_deg: 0.0,
            angle_s_deg: 0.0,
            ..LiveState::default()
        };
        let mut started_s = 0.0;
        let mut next = Instant::now();
        loop {
            s.cycle += 1;
            s.t_s = s.cycle as f64 * 0.02;
            if s.protocol_running == 1 {
                let e = s.t_s - started_s;
                let rep = (e / 8.0) as u32 + 1;
                if rep > s.repetitions_total {
                    s.protocol_running = 0;
                    s.phase = 255;
                } else {
                    let x = (e % 8.0) / 4.0;
                    let flex = x < 1.0;
                    let f = if flex { x } else { 2.0 - x };
                    s.repetition = rep;
                    s.phase = if flex { 2 } else { 3 };
                    s.angle_a_deg = -50.0 + 30.0 * f;
                    s.torque_a_nm = 40.0 * f * f + if flex { 2.0 } else { -2.0 };
                    s.elapsed_s = e;
                    s.remaining_s = f64::from(s.repetitions_total) * 8.0 - e;
                }
            }
            server.poll(|c| match c.kind {
                RequestKind::Presence => OperatorReply::ok(""),
                RequestKind::Stop | RequestKind::EStop => {
                    s.safety = 2;
                    s.trip_cause = Text::new("operator stop key");
                    s.protocol_running = 0;
                    s.phase = 5;
                    s.torque_a_nm = 0.0;
                    OperatorReply::ok("stop: torque removed")
                }
                RequestKind::Acknowledge if s.is_tripped() => {
                    s.safety = 0;
                    s.trip_cause = Text::default();
                    OperatorReply::ok("acknowledged: armed")
                }
                RequestKind::Acknowledge => OperatorReply::refused("not tripped"),
                RequestKind::Start if s.is_tripped() => {
                    OperatorReply::refused("tripped: acknowledge first")
                }
                RequestKind::Start => match ProtocolSpec::from_toml(c.body) {
                    Ok(spec) => {
                        s.protocol = Text::new(spec.name());
                        s.repetitions_total = match &spec {
                            ProtocolSpec::CyclicFlexion(p) => p.repetitions,
                            _ => 1,
                        };
                        s.protocol_running = 1;
                        started_s = s.t_s;
                        OperatorReply::ok("started")
                    }
                    Err(e) => OperatorReply::refused(&e.to_string()),
                },
                RequestKind::MarkNeutral => {
                    OperatorReply::ok(&format!("neutral at {:.1} deg", s.angle_a_deg))
                }
                RequestKind::RomBegin | RequestKind::RomEnd => OperatorReply::ok(""),
                _ => OperatorReply::refused("not available in the fake controller"),
            });
            publisher.publish(&s);
            next += Duration::from_millis(20);
            std::thread::sleep(next.saturating_duration_since(Instant::now()));
        }
    }

    /// The real terminal loop against [`fake_controller`], for a manual or tmux smoke run:
    /// `<test binary> --ignored --exact tui::shell::tests::interactive_with_fake_controller`.
    #[test]
    #[ignore = "interactive: needs a terminal (run it in tmux)"]
    fn interactive_with_fake_controller() {
        let instance = instance(&format!("tui-smoke-{}", std::process::id()));
        // `TBM_TUI_SMOKE_NO_CONTROLLER=1`: see how the UI shows a missing controller.
        if std::env::var_os("TBM_TUI_SMOKE_NO_CONTROLLER").is_none() {
            let i = instance.clone();
            std::thread::spawn(move || fake_controller(&i));
            std::thread::sleep(Duration::from_millis(300));
        }
        run_with(UiOptions {
            trials_dir: std::env::temp_dir().join("tbm-tui-smoke-trials"),
            ..UiOptions::new(&instance)
        })
        .unwrap();
    }
}
