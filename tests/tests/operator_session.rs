//! The operator's session against the simulated plant: `tbm run --serve` and `tbm-sim` as their
//! own processes, a UI-like client over the controller's IPC (the controller library's
//! `CommandClient` and `StateSubscriber`), and a separate *presence process* standing for the UI.
//!
//! The loop runs in paced lock-step (`tbm run --paced`, `tbm-sim --lockstep`): deterministic
//! cycles, 50 of them per second of wall time. Unpaced, the loop runs some 3000 cycles a second,
//! so a presence process descheduled for 50 ms would trip the watchdog before the kill; in real
//! time, this machine's scheduling gaps trip the loop on overruns. Paced, the watchdog's 150
//! cycles are 3 s of slack and a late controller only delays the simulated time.
//!
//! One cyclic flexion: pause (the table brakes and holds, phase `hold` of the same cycle),
//! resume (the same cycle goes on), then the presence process is SIGKILLed: the operator-presence
//! watchdog trips once the UI has been silent for more than `operator_watchdog_cycles`, and
//! torque is removed. Counts are cycles (the live state's and the trial's), never wall time; the
//! wall-clock timeouts below only bound how long the test waits for them.

use std::{
    path::{Path, PathBuf},
    process::{Command, Stdio},
    time::{Duration, Instant},
};

use ipc::{
    CommandClient, ConnectionState, Instance, LivePhase, LiveState, RequestKind, SessionToken,
    StateSubscriber,
};
use system_tests::{IpcRoot, KillOnDrop, start_plant, write_file};

/// Set for the presence process: the controller instance it keeps present.
const PRESENCE_ENV: &str = "TBM_TEST_PRESENCE_INSTANCE";

/// The watchdog of this test, cycles (3 s at 50 Hz).
const WATCHDOG_CYCLES: u64 = 150;

/// How long any one wait may take (wall time bounds the waiting only).
const WAIT: Duration = Duration::from_secs(120);

/// The presence process (this test binary started again by the session test): presence as
/// often as the controller answers, until it is killed.
#[test]
#[ignore = "the presence process of operator_session_pause_resume_and_the_presence_watchdog"]
fn presence_process() {
    let Ok(name) = std::env::var(PRESENCE_ENV) else {
        return;
    };
    // The session test starts this process with `TBM_IPC_ROOT` set to its root.
    let instance = Instance::in_default_root(&name).expect("instance");
    let token = SessionToken::read(&instance).expect("token");
    let client = CommandClient::attach(&instance, token).expect("command client");
    loop {
        let _ = client.call(RequestKind::Presence, "", "", Duration::from_secs(2));
        std::thread::sleep(Duration::from_micros(500));
    }
}

/// The UI-like side of the test: commands and the live state.
struct Operator {
    client: CommandClient,
    state: StateSubscriber,
    latest: LiveState,
}

impl Operator {
    fn attach(instance: &Instance) -> Self {
        let end = Instant::now() + WAIT;
        loop {
            let attached = SessionToken::read(instance)
                .map_err(|e| e.to_string())
                .and_then(|t| CommandClient::attach(instance, t).map_err(|e| e.to_string()))
                .and_then(|c| {
                    StateSubscriber::attach(instance)
                        .map(|s| (c, s))
                        .map_err(|e| e.to_string())
                });
            match attached {
                Ok((client, state)) => {
                    return Self {
                        client,
                        state,
                        latest: LiveState::default(),
                    };
                }
                Err(e) if Instant::now() > end => panic!("cannot attach: {e}"),
                Err(_) => std::thread::sleep(Duration::from_millis(50)),
            }
        }
    }

    /// Drain the live states; true when `pred` held for one of them (the latest is kept).
    fn poll(&mut self, mut pred: impl FnMut(&LiveState) -> bool) -> bool {
        let mut hit = false;
        let _ = self.state.drain(|s| {
            hit |= pred(s);
            self.latest = *s;
        });
        hit
    }

    /// Wait for a live state where `pred` holds; returns it.
    fn wait_for(&mut self, what: &str, mut pred: impl FnMut(&LiveState) -> bool) -> LiveState {
        let end = Instant::now() + WAIT;
        let mut found = None;
        while Instant::now() < end {
            let _ = self.state.drain(|s| {
                if found.is_none() && pred(s) {
                    found = Some(*s);
                }
                self.latest = *s;
            });
            if let Some(s) = found {
                return s;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        panic!("no live state with {what}; the latest: {:?}", self.latest);
    }

    /// Send a command; `Ok(note)` when accepted, `Err(reason)` when refused.
    fn call(&self, kind: RequestKind, text: &str, body: &str) -> Result<String, String> {
        let r = self
            .client
            .call(kind, text, body, Duration::from_secs(10))
            .map_err(|e| e.to_string())?;
        let reason = r.reason.as_str().to_string();
        if r.accepted == 1 {
            Ok(reason)
        } else {
            Err(reason)
        }
    }
}

fn events(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("events.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// `samples.csv` as (loop cycle, phase, torque_a, angle_a).
fn rows(dir: &Path) -> Vec<(u64, String, Option<f64>, Option<f64>)> {
    std::fs::read_to_string(dir.join("samples.csv"))
        .unwrap_or_default()
        .lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Some((
                f.get(10)?.parse().ok()?,
                f.get(2)?.to_string(),
                f.get(3)?.parse().ok(),
                f.get(5)?.parse().ok(),
            ))
        })
        .collect()
}

/// The session's cyclic flexion trial (beside the idle trial of the set-up).
fn the_trial(trials: &Path) -> PathBuf {
    let dirs: Vec<PathBuf> = std::fs::read_dir(trials)
        .map(|d| d.filter_map(Result::ok).map(|e| e.path()).collect())
        .unwrap_or_default();
    let dirs: Vec<PathBuf> = dirs.into_iter().filter(|p| p.is_dir()).collect();
    let named = |what: &str| -> Vec<PathBuf> {
        dirs.iter()
            .filter(|p| p.to_string_lossy().contains(what))
            .cloned()
            .collect()
    };
    assert_eq!(named("-idle-").len(), 1, "one idle trial folder: {dirs:?}");
    let cyclic = named("-cyclic_flexion-");
    assert_eq!(cyclic.len(), 1, "one cyclic flexion trial folder: {dirs:?}");
    assert_eq!(
        named("-length_setup-").len(),
        1,
        "one length set-up folder: {dirs:?}"
    );
    assert_eq!(dirs.len(), 3, "only those three: {dirs:?}");
    cyclic[0].clone()
}

#[test]
fn operator_session_pause_resume_and_the_presence_watchdog() {
    let root = IpcRoot::new("opsession");
    let out = root.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    let bus = format!("virtual:ops{}", std::process::id() % 100_000);
    let instance_name = format!("opsession{}", std::process::id());
    let instance = Instance::new(&instance_name, root.path()).unwrap();
    let trials = out.join("trials");
    let limits = write_file(
        &out,
        "limits.toml",
        &format!("operator_watchdog_cycles = {WATCHDOG_CYCLES}\n"),
    );
    let control = root.path().join("sim.sock");
    let control_arg = control.to_string_lossy().into_owned();
    let _sim = start_plant(&root, &bus, &["--lockstep", "--control", &control_arg]).unwrap();
    let log = std::fs::File::create(out.join("controller.log")).unwrap();
    let controller = root
        .command("tbm")
        .unwrap()
        .args(["run", "--serve", "--paced", "--bus", &bus])
        .args(["--instance", &instance_name, "--limits", &limits])
        .args(["--out"])
        .arg(&trials)
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .unwrap();
    let controller = KillOnDrop(controller);
    let mut op = Operator::attach(&instance);
    let presence = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "presence_process", "--ignored", "--nocapture"])
        .env(PRESENCE_ENV, &instance_name)
        .env("TBM_IPC_ROOT", root.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut presence = KillOnDrop(presence);

    // Bring-up, then the start interlock is acknowledged (as an operator would).
    op.wait_for("the nodes ready", |s| {
        s.connection_state() == Some(ConnectionState::Ready)
    });
    let end = Instant::now() + WAIT;
    while let Err(why) = op.call(RequestKind::Acknowledge, "", "") {
        assert!(Instant::now() < end, "acknowledge refused: {why}");
        std::thread::sleep(Duration::from_millis(20));
    }
    // The status bar's node liveness: every node heard recently (their heartbeat period is
    // 100 ms, written to 0x1017 at start-up; the master's consumer time is 300 ms).
    let live = op.wait_for("a state after the acknowledge", |_| true);
    let ages = live.heartbeat_age_ms;
    assert!(ages.iter().all(|&ms| ms <= 500), "heartbeat ages {ages:?}");
    // Limits set while idle: the keys given over the current ones (the watchdog stays).
    op.call(
        RequestKind::SetLimits,
        "",
        "[axis_b]\ntorque_limit_nm = 30.0\n",
    )
    .expect("set limits while idle");
    let set = op.wait_for("the new limits published", |s| s.limit_torque_b_nm == 30.0);
    assert_eq!(u64::from(set.operator_watchdog_cycles), WATCHDOG_CYCLES);
    assert_eq!(set.limit_torque_a_nm, 80.0);
    let why = op
        .call(
            RequestKind::SetLimits,
            "",
            "[axis_a]\ntorque_limit_nm = 95.0\n",
        )
        .unwrap_err();
    assert!(why.contains("axis_a.torque_limit_nm"), "{why}");
    // Nothing to pause yet.
    let why = op.call(RequestKind::Pause, "", "").unwrap_err();
    assert!(why.contains("no protocol"), "{why}");

    // Neutral and ROM by hand, as in sect. 2.2: the investigator's hands are the simulated
    // plant's (`tbm-sim hand` over its control socket), the operator marks and ends as in the UI.
    let hand = |how: &str| {
        let out = root
            .command("tbm-sim")
            .unwrap()
            .args(["hand", how, "--control", &control_arg])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "tbm-sim hand {how}: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    };
    // Idle mode (sect. 2.2): the idle protocol leaves the table to the investigator, and neutral
    // and ROM are captured while it runs (idle is one mode, not "no protocol").
    let end = Instant::now() + WAIT;
    while let Err(why) = op.call(RequestKind::Start, "s01", "protocol = \"idle\"\n") {
        assert!(
            why.contains("no operator present") && Instant::now() < end,
            "idle refused: {why}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    op.wait_for("the idle protocol running", |s| {
        s.protocol_running == 1 && s.protocol.as_str() == "idle"
    });
    let rest_deg = op.wait_for("a state in idle", |_| true).angle_a_deg;
    op.call(RequestKind::MarkNeutral, "", "")
        .expect("mark neutral");
    // What the controller holds is published for the UI (one truth).
    op.wait_for("the neutral published", |s| {
        (s.neutral_a_deg - rest_deg).abs() < 0.5
    });
    op.call(RequestKind::RomBegin, "", "")
        .expect("begin the ROM test");
    op.wait_for("the ROM test published", |s| s.rom_test_running == 1);
    // Ended before the table moved: refused (no 0.1 deg ROM ticked done), the test goes on.
    let why = op.call(RequestKind::RomEnd, "", "").unwrap_err();
    assert!(why.contains("the table moved only"), "{why}");
    hand(&format!("angle_a_deg={}", rest_deg + 45.0));
    op.wait_for("the table flexed 25 deg by hand", |s| {
        s.angle_a_deg > rest_deg + 25.0
    });
    hand(&format!("angle_a_deg={}", rest_deg - 20.0));
    op.wait_for("the table extended 8 deg by hand", |s| {
        s.angle_a_deg < rest_deg - 8.0
    });
    hand("off");
    let rom = op
        .call(RequestKind::RomEnd, "", "")
        .expect("end the ROM test");
    let (lo, hi) = rom
        .strip_prefix("ROM ")
        .and_then(|r| r.strip_suffix(" deg"))
        .and_then(|r| r.split_once(" .. "))
        .map(|(a, b)| (a.parse::<f64>().unwrap(), b.parse::<f64>().unwrap()))
        .unwrap_or_else(|| panic!("ROM reply {rom:?}"));
    assert!(
        hi - lo > 33.0 && lo < rest_deg - 8.0 && hi > rest_deg + 25.0,
        "ROM {lo} .. {hi} deg by hand, resting at {rest_deg}"
    );
    let held = op.wait_for("the ROM published", |s| {
        s.rom_test_running == 0 && s.rom_flexion_a_deg.is_finite()
    });
    let (f, e) = (held.rom_flexion_a_deg, held.rom_extension_a_deg);
    assert!(
        (f.min(e) - lo).abs() < 0.05 && (f.max(e) - hi).abs() < 0.05,
        "published ROM {f} / {e}, answered {lo} .. {hi}"
    );
    // B's target for the subject's length, as the UI sends it (Setup: G): a value that is not a
    // number or lies beyond B's range is refused by name, a good one is held by the controller
    // and published (the UI shows that, not what was typed).
    let why = op.call(RequestKind::SetLengthB, "long", "").unwrap_err();
    assert!(why.contains("not a number of degrees"), "{why}");
    let why = op.call(RequestKind::SetLengthB, "500", "").unwrap_err();
    assert!(why.contains("outside B's range"), "{why}");
    let b_now = op.wait_for("a state with B", |_| true).angle_b_deg;
    let b_target = (b_now + 2.0).round();
    op.call(RequestKind::SetLengthB, &format!("{b_target}"), "")
        .expect("B's target in idle");
    op.wait_for("B's target published", |s| {
        s.subject_length_b_deg == b_target
    });
    // Hands off, the subject takes the table back near where it rested.
    op.wait_for("the table back within 5 deg of rest", |s| {
        (s.angle_a_deg - rest_deg).abs() < 5.0
    });
    // Idle ends with a Stop, acknowledged as every stop is.
    op.call(RequestKind::Stop, "", "").expect("stop idle");
    op.wait_for("idle ended", |s| s.protocol_running == 0);
    // Its end is published for the UI's banner: the folder and the outcome in words.
    let ended = op.wait_for("the idle trial's end published", |s| s.trials_ended == 1);
    assert!(
        ended.last_trial.as_str().starts_with("s01-idle-") && ended.last_completed == 0,
        "{:?} {:?}",
        ended.last_trial.as_str(),
        ended.last_outcome.as_str()
    );
    let end = Instant::now() + WAIT;
    while let Err(why) = op.call(RequestKind::Acknowledge, "", "") {
        assert!(
            Instant::now() < end,
            "acknowledge after idle refused: {why}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // The length set-up moves B to the target set above, and ends there.
    let end = Instant::now() + WAIT;
    while let Err(why) = op.call(RequestKind::Start, "s01", "protocol = \"length_setup\"\n") {
        assert!(
            (why.contains("no operator present") || why.contains("still being recorded"))
                && Instant::now() < end,
            "length set-up refused: {why}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    op.wait_for("the length set-up running", |s| {
        s.protocol_running == 1 && s.protocol.as_str() == "length_setup"
    });
    let set_up = op.wait_for("the length set-up ended", |s| s.protocol_running == 0);
    assert!(
        (set_up.angle_b_deg - b_target).abs() < 0.3,
        "B at {} deg, its target {b_target} deg",
        set_up.angle_b_deg
    );
    // A note for the next trial: one line, at most a Text's capacity; held and published, taken
    // by the next trial (its trial.json), then gone.
    let why = op.call(RequestKind::SetNote, "two\nlines", "").unwrap_err();
    assert!(why.contains("one line of text"), "{why}");
    // Longer than a message holds: refused by the client, never cut.
    let long = "x".repeat(ipc::Text::CAPACITY + 1);
    let why = op.call(RequestKind::SetNote, &long, "").unwrap_err();
    assert!(why.contains("192 bytes of text; at most 191"), "{why}");
    let note = "pilot run; subject reports no pain";
    op.call(RequestKind::SetNote, note, "").expect("note");
    op.wait_for("the note published", |s| s.next_note.as_str() == note);
    // The measuring protocol starts once the set-up's trial is closed.
    let end = Instant::now() + WAIT;
    let body = "protocol = \"cyclic_flexion\"\nrepetitions = 2\n";
    while let Err(why) = op.call(RequestKind::Start, "s01", body) {
        // The idle trial's recording ends a moment after its stop.
        assert!(
            (why.contains("no operator present") || why.contains("still being recorded"))
                && Instant::now() < end,
            "start refused: {why}; the controller's log:\n{}",
            std::fs::read_to_string(out.join("controller.log")).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(5));
    }

    op.wait_for("the note taken by the trial", |s| {
        s.next_note.as_str().is_empty()
    });
    // Pause a second into the first flexion.
    let flexing = op.wait_for("flexion of cycle 1, 1 s in", |s| {
        s.live_phase() == Some(LivePhase::Flexion)
            && s.repetition == 1
            && s.protocol_running == 1
            && s.elapsed_s > 1.0
    });
    let why = op
        .call(RequestKind::SetLimits, "", "warning_fraction = 0.8\n")
        .unwrap_err();
    assert!(why.contains("while a protocol runs"), "{why}");
    op.call(RequestKind::Pause, "", "").expect("pause");
    assert!(
        op.call(RequestKind::Pause, "", "")
            .unwrap_err()
            .contains("already")
    );
    let paused = op.wait_for("paused", |s| s.paused == 1);
    assert!(paused.cycle >= flexing.cycle);
    // Hold for 150 cycles: phase hold of cycle 1 throughout, the table at rest once braked.
    let held_from = op.wait_for("braked (50 cycles into the pause)", |s| {
        s.cycle >= paused.cycle + 50
    });
    let mut moved = 0.0f64;
    let mut not_hold = None;
    op.wait_for("150 cycles into the pause", |s| {
        moved = moved.max((s.angle_a_deg - held_from.angle_a_deg).abs());
        if s.live_phase() != Some(LivePhase::Hold) || s.repetition != 1 || s.paused != 1 {
            not_hold.get_or_insert(*s);
        }
        s.cycle >= paused.cycle + 150
    });
    assert!(
        not_hold.is_none(),
        "paused: phase hold of cycle 1 throughout: {not_hold:?}"
    );
    assert!(
        moved < 0.3,
        "the table holds while paused: moved {moved} deg"
    );

    // Resume: the same cycle's flexion goes on.
    op.call(RequestKind::Resume, "", "").expect("resume");
    let resumed = op.wait_for("flexion again", |s| {
        s.live_phase() == Some(LivePhase::Flexion) && s.paused == 0
    });
    assert_eq!(resumed.repetition, 1, "resumed where it stopped");
    op.wait_for("well into the flexion", |s| s.cycle >= resumed.cycle + 25);

    // The UI vanishes.
    presence.0.kill().unwrap();
    let _ = presence.0.wait();
    let killed_at = op.latest.cycle;
    let tripped = op.wait_for("the watchdog's trip", |s| s.is_tripped());
    assert!(
        tripped
            .trip_cause
            .as_str()
            .starts_with("no operator: the UI was last seen"),
        "{}",
        tripped.trip_cause.as_str()
    );
    op.wait_for("the protocol ended", |s| s.protocol_running == 0);
    // The trial closes 25 cycles after the trip; then the controller is stopped (SIGTERM).
    op.wait_for("the trial closed", |s| s.cycle >= tripped.cycle + 60);
    let _ = op.poll(|_| false);
    let status = Command::new("kill")
        .args(["-TERM", &controller.0.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let mut controller = controller;
    let exit = controller.0.wait().unwrap();
    let log = std::fs::read_to_string(out.join("controller.log")).unwrap_or_default();
    assert!(exit.success(), "controller: {exit}\n{log}");

    let dir = the_trial(&trials);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("trial.json")).unwrap()).unwrap();
    assert_eq!(meta["note"], note, "{meta:#}");
    let ev = events(&dir);
    let operator = |action: &str| {
        ev.iter().any(|e| {
            e["event"] == "operator"
                && e["action"] == action
                && e["outcome"]
                    .as_str()
                    .is_some_and(|o| o.starts_with("accepted"))
        })
    };
    assert!(operator("Pause") && operator("Resume"), "{ev:#?}");
    let phases: Vec<(String, u64)> = ev
        .iter()
        .filter(|e| e["event"] == "phase")
        .map(|e| {
            (
                e["phase"].as_str().unwrap_or("").to_string(),
                e["repetition"].as_u64().unwrap_or(0),
            )
        })
        .collect();
    let i = phases
        .iter()
        .position(|p| p == &("flexion".to_string(), 1))
        .expect("flexion 1");
    assert_eq!(
        phases[i..i + 3],
        [
            ("flexion".to_string(), 1),
            ("hold".to_string(), 1),
            ("flexion".to_string(), 1)
        ],
        "pause = hold of the same cycle, then the flexion goes on: {phases:?}"
    );
    // The trip: the watchdog's cause, exactly one cycle past the watchdog since the last presence.
    let trip = ev
        .iter()
        .find(|e| e["event"] == "trip")
        .expect("a trip event");
    let cause = &trip["cause"];
    assert_eq!(cause["cause"], "operator_absent", "{trip}");
    assert_eq!(cause["cycles_ago"], WATCHDOG_CYCLES + 1, "{trip}");
    let trip_cycle = trip["cycle"].as_u64().unwrap();
    assert!(
        trip_cycle >= killed_at,
        "tripped at {trip_cycle}, after the kill (seen at {killed_at})"
    );
    assert!(
        trip_cycle <= killed_at + WATCHDOG_CYCLES + 10,
        "tripped at {trip_cycle}, within the watchdog of the kill (seen at {killed_at})"
    );
    // Torque is removed: the rows after the trip are phase stop, and the gauge falls under
    // 1 N m.
    let r = rows(&dir);
    let at = r
        .iter()
        .position(|x| x.0 >= trip_cycle)
        .unwrap_or_else(|| panic!("no row at the trip cycle {trip_cycle}: {:?}", r.last()));
    assert!(r[at..].iter().all(|x| x.1 == "stop"), "stop after the trip");
    let torque: Vec<f64> = r[at..].iter().filter_map(|x| x.2).collect();
    // The quick stop brakes the table against the subject (a few N m for some cycles); by the
    // end of the 25 cycles recorded after the trip the drives hold no torque.
    assert!(torque.len() >= 20, "rows after the trip: {torque:?}");
    assert!(
        torque[torque.len() - 5..].iter().all(|m| m.abs() < 1.0),
        "torque falls after the trip: {torque:?}"
    );
    // The recorded rows while paused (after braking): the angle held.
    let pause_rows: Vec<f64> = r
        .iter()
        .filter(|x| x.0 >= held_from.cycle && x.0 < held_from.cycle + 100)
        .filter_map(|x| x.3)
        .collect();
    let (lo, hi) = pause_rows
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(*x), b.max(*x)));
    assert!(!pause_rows.is_empty() && hi - lo < 0.3, "{lo} .. {hi}");
}
