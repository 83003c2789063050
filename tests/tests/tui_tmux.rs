//! End to end through the operator's terminal: `tbm ui` in a tmux pane (keys by `send-keys`,
//! the screen by `capture-pane`) against `tbm run --serve --paced` and `tbm-sim --lockstep` on a
//! private virtual bus: lock-step at the operator's pace (50 cycles per second of wall time), as
//! `tbm` in a terminal runs the simulated plant. Set up a subject, run a cyclic flexion, see its
//! progress move, press Space, see the trip banner, acknowledge, quit; and the paper's whole
//! sequence (sect. 2.2) rehearsed by hand on the embedded plant, the keys as the investigator's
//! hands.
//!
//! Lock-step, because in real time this machine's scheduling gaps (up to ~110 ms, `tbm bench
//! machine`) trip the loop on overruns, rightly, before the operator's Space: one run in five
//! did. Paced, because the operator works in wall time.
//!
//! Skips with one `SKIPPED` line where tmux is missing; fails instead when `TBM_REQUIRE_TMUX` is
//! set (CI installs tmux). A private tmux server (`tmux -L`) is killed at the end, also on
//! failure. The screen is polled for text under a generous overall timeout; nothing asserts on
//! wall time.

use std::{
    path::{Path, PathBuf},
    process::{Command, Stdio},
    time::{Duration, Instant},
};

use system_tests::{IpcRoot, KillOnDrop, bin_path, start_plant, write_file};

/// The longest wait for one screen.
const WAIT: Duration = Duration::from_secs(60);

/// A private tmux server, killed when dropped.
struct Tmux {
    socket: String,
}

impl Tmux {
    fn cmd(&self) -> Command {
        let mut c = Command::new("tmux");
        c.args(["-L", &self.socket, "-f", "/dev/null"]);
        c
    }

    fn start(socket: String, width: u16, height: u16, shell_command: &str) -> Self {
        let t = Self { socket };
        let ok = t
            .cmd()
            .args(["new-session", "-d", "-s", "e2e", "-x", &width.to_string()])
            .args(["-y", &height.to_string(), shell_command])
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        assert!(ok, "tmux new-session failed");
        t
    }

    fn keys(&self, keys: &[&str]) {
        let ok = self
            .cmd()
            .args(["send-keys", "-t", "e2e"])
            .args(keys)
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        assert!(ok, "tmux send-keys {keys:?} failed");
    }

    /// Typed literally (no key names).
    fn type_text(&self, text: &str) {
        let ok = self
            .cmd()
            .args(["send-keys", "-t", "e2e", "-l", text])
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        assert!(ok, "tmux send-keys -l {text:?} failed");
    }

    fn capture(&self) -> String {
        self.cmd()
            .args(["capture-pane", "-p", "-t", "e2e"])
            .output()
            .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())
            .unwrap_or_default()
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = self.cmd().arg("kill-server").stderr(Stdio::null()).status();
    }
}

/// Whether tmux runs here; in CI (`TBM_REQUIRE_TMUX`) a missing tmux is a failure.
fn tmux_available() -> bool {
    let ok = Command::new("tmux")
        .arg("-V")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    assert!(
        ok || std::env::var_os("TBM_REQUIRE_TMUX").is_none(),
        "tmux is required here (TBM_REQUIRE_TMUX is set) but does not run"
    );
    ok
}

/// The session under test, with what is needed to explain a failure.
struct Session {
    tmux: Tmux,
    log: std::path::PathBuf,
}

impl Session {
    /// Poll the screen until `pred` holds (then return the screen); `every` is sent meanwhile,
    /// once a second, for states that need a retry (an acknowledge refused while a cause lasts).
    fn wait(&self, what: &str, every: Option<&str>, pred: impl Fn(&str) -> bool) -> String {
        let end = Instant::now() + WAIT;
        let mut next_key = Instant::now();
        let mut screen = String::new();
        while Instant::now() < end {
            screen = self.tmux.capture();
            if pred(&screen) {
                return screen;
            }
            if let Some(k) = every
                && Instant::now() >= next_key
            {
                self.tmux.keys(&[k]);
                next_key = Instant::now() + Duration::from_secs(1);
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        let log = std::fs::read_to_string(&self.log).unwrap_or_default();
        let tail: Vec<&str> = log.lines().rev().take(15).collect();
        panic!(
            "waited for {what}; the screen:\n{screen}\ncontroller log (last lines, newest first):\n{}",
            tail.join("\n")
        );
    }

    fn wait_text(&self, text: &str) -> String {
        self.wait(&format!("{text:?}"), None, |s| s.contains(text))
    }
}

/// `tbm run --serve --paced` (with `run_args`) as instance `name<pid>` in `root`, its trials in
/// `<root>/out/recorded`, and `tbm ui` attached to it in a tmux pane of 80x24 (in `<root>/out`,
/// where the UI's own default `trials` is not the controller's directory). The presence
/// watchdog at 250 cycles (5 s paced): a UI slowed by the test's tmux polling is not taken for
/// absent.
fn operator_set_up(
    root: &IpcRoot,
    name: &str,
    run_args: &[&str],
) -> (KillOnDrop, Session, PathBuf) {
    let out = root.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    let trials = out.join("recorded");
    let instance = format!("{name}{}", std::process::id());
    let limits = write_file(&out, "limits.toml", "operator_watchdog_cycles = 250\n");
    let log = out.join("controller.log");
    let controller = KillOnDrop(
        root.command("tbm")
            .unwrap()
            .args(["run", "--serve", "--paced", "--instance", &instance])
            .args(run_args)
            .args(["--limits", &limits, "--out"])
            .arg(&trials)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap(),
    );
    let tbm = bin_path("tbm").unwrap();
    // No TBM_TRIALS_DIR: the UI's trial list follows the controller's --out.
    let shell = format!(
        "cd '{}' && env -u TBM_TRIALS_DIR TBM_IPC_ROOT='{}' '{}' ui --instance {instance}; echo UI-EXITED $?; sleep 60",
        out.display(),
        root.path().display(),
        tbm.display()
    );
    let socket = format!("tbm-{name}-{}", std::process::id());
    let session = Session {
        tmux: Tmux::start(socket, 80, 24, &shell),
        log,
    };
    (controller, session, trials)
}

/// Quit the UI (Q, Y: it exits with 0), then stop the controller with SIGTERM (it exits with
/// 0: stopped safely, the trial's files closed).
fn quit_and_stop(s: &Session, controller: &mut KillOnDrop) {
    s.tmux.keys(&["q"]);
    s.wait_text("quit?");
    s.tmux.keys(&["y"]);
    s.wait_text("UI-EXITED 0");
    let term = Command::new("kill")
        .args(["-TERM", &controller.0.id().to_string()])
        .status()
        .unwrap();
    assert!(term.success());
    let exit = controller.0.wait().unwrap();
    assert!(exit.success(), "controller: {exit}");
}

/// `elapsed 12.3 s` on the live screen.
fn elapsed_s(screen: &str) -> Option<f64> {
    let rest = screen.split("elapsed ").nth(1)?;
    rest.split_whitespace().next()?.parse().ok()
}

/// The status bar's safety word is ARMED (not tripped, not warning).
fn armed(screen: &str) -> bool {
    screen.contains("SAFETY  ARMED")
}

#[test]
fn operator_runs_a_cyclic_flexion_stops_it_with_space_and_acknowledges() {
    if !tmux_available() {
        println!("SKIPPED tmux end-to-end test of the UI: tmux is not installed");
        return;
    }
    let root = IpcRoot::new("tuitmux");
    let bus = format!("virtual:e2e{}", std::process::id() % 100_000);
    let _sim = start_plant(&root, &bus, &["--lockstep"]).unwrap();
    let (mut controller, s, trials) =
        operator_set_up(&root, "e2e", &["--bus", &bus, "--rom-flexion-deg=-30"]);

    // Attached; the start interlock acknowledged once the nodes are up.
    s.wait_text("SIMULATED PLANT");
    // Each node's heartbeat age in the status bar (none is `never[!]`).
    s.wait("the nodes ready, heartbeats shown", None, |x| {
        x.contains(" ready ") && x.contains("drive A ") && !x.contains("never")
    });
    s.wait("ARMED after acknowledge", Some("a"), armed);

    // Subject set-up (idle): id, neutral.
    s.tmux.keys(&["F3"]);
    s.wait_text("Subject set-up");
    s.tmux.keys(&["Enter"]);
    s.tmux.type_text("e2e01");
    s.tmux.keys(&["Enter"]);
    s.wait_text("Subject id: e2e01");
    s.tmux.keys(&["n"]);
    s.wait_text("neutral at");

    // The protocol: cyclic flexion with the paper's defaults, confirmed with its limits.
    s.tmux.keys(&["F4"]);
    let form = s.wait_text("Protocol and parameters");
    assert!(form.contains("<cyclic_flexion>"), "{form}");
    s.tmux.keys(&["s"]);
    let confirm = s.wait_text("Confirm start");
    assert!(confirm.contains("torque A limit 80.0 N m"), "{confirm}");
    s.tmux.keys(&["y"]);
    let running = s.wait("the protocol running in cycle 1", None, |x| {
        x.contains("RUNNING") && x.contains("cycle 1 of 20")
    });
    assert!(running.contains("cyclic_flexion"), "{running}");

    // The progress moves.
    let first = s.wait("elapsed past 0.5 s", None, |x| {
        elapsed_s(x).is_some_and(|e| e > 0.5)
    });
    let e1 = elapsed_s(&first).unwrap();
    s.wait("elapsed 1 s further", None, |x| {
        elapsed_s(x).is_some_and(|e| e >= e1 + 1.0)
    });

    // Space: the trip banner with the operator's stop as the cause.
    s.tmux.keys(&["Space"]);
    let banner = s.wait_text("[!] TRIPPED");
    assert!(banner.contains("operator stop"), "{banner}");
    assert!(!banner.contains("RUNNING"), "{banner}");

    // Acknowledge: armed again, the banner gone.
    let cleared = s.wait("ARMED after the trip", Some("a"), armed);
    assert!(!cleared.contains("[!] TRIPPED"), "{cleared}");

    // Quit: the UI ends cleanly; the controller stops safely on SIGTERM (the trial's files
    // closed); the trial folder tells the same story.
    quit_and_stop(&s, &mut controller);
    let dirs: Vec<_> = std::fs::read_dir(&trials)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    assert_eq!(dirs.len(), 1, "{dirs:?}");
    let events = read(&dirs[0].join("events.jsonl"));
    assert!(events.contains("operator_stop"), "{events}");
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_default()
}

/// `tbm` alone with a terminal: the UI in front, the controller as its own process (embedded
/// simulated plant here) with its log in the trials folder; quitting the UI stops it.
#[test]
fn tbm_alone_in_a_terminal_opens_the_ui_and_stops_its_controller_on_quit() {
    if !tmux_available() {
        println!("SKIPPED tmux test of `tbm` in a terminal: tmux is not installed");
        return;
    }
    let root = IpcRoot::new("tbmalone");
    let cwd = root.path().join("cwd");
    std::fs::create_dir_all(&cwd).unwrap();
    let tbm = bin_path("tbm").unwrap();
    // Its own instance (`tbm --instance`), and every log line asked for: none may reach the
    // screen (they go to the UI's log file).
    let instance = format!("alone{}", std::process::id());
    let shell = format!(
        "cd '{}' && env TBM_IPC_ROOT='{}' RUST_LOG=debug '{}' --instance {instance}; \
         echo TBM-EXITED $?; sleep 60",
        cwd.display(),
        root.path().display(),
        tbm.display()
    );
    let socket = format!("tbm-alone-{}", std::process::id());
    let trials = cwd.join("trials");
    let s = Session {
        tmux: Tmux::start(socket, 80, 24, &shell),
        log: trials.join("controller.log"),
    };
    let screen = s.wait("the UI attached to its controller", None, |x| {
        x.contains("SIMULATED PLANT") && x.contains("controller: answering")
    });
    assert!(screen.contains("F2 Live"), "{screen}");
    assert!(
        screen.contains(&format!("tbm {instance} ")),
        "the controller runs as instance {instance}:\n{screen}"
    );
    for level in ["DEBUG", "INFO", "WARN", "ERROR"] {
        assert!(
            !screen.contains(level),
            "a log line on the screen:\n{screen}"
        );
    }
    let ui_log = root.path().join(format!("{instance}.ui.log"));
    assert!(
        std::fs::metadata(&ui_log).is_ok_and(|m| m.len() > 0),
        "the UI's log lines go to {}",
        ui_log.display()
    );
    let logs: Vec<_> = std::fs::read_dir(&trials)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("controller-"))
        })
        .collect();
    assert_eq!(logs.len(), 1, "one controller log in {}", trials.display());
    s.tmux.keys(&["q"]);
    s.wait_text("quit?");
    s.tmux.keys(&["y"]);
    let end = s.wait_text("TBM-EXITED 0");
    assert!(end.contains("controller stopped"), "{end}");
    // The controller's log ends with its summary: it ran and ended by itself (SIGTERM).
    let log = read(&logs[0]);
    assert!(log.contains("SIMULATED PLANT"), "{log}");
    assert!(log.lines().any(|l| l.contains(" cycles, ")), "{log}");
}

/// `tbm` alone without a terminal (as in CI): the headless default job, no UI.
#[test]
fn tbm_alone_without_a_terminal_runs_the_default_job_headless() {
    let root = IpcRoot::new("tbmheadless");
    let cwd = root.path().join("cwd");
    std::fs::create_dir_all(&cwd).unwrap();
    let out = root
        .command("tbm")
        .unwrap()
        .current_dir(&cwd)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("SIMULATED PLANT"), "{stderr}");
    assert!(
        stderr
            .lines()
            .any(|l| l.starts_with("tbm: trial ") && l.contains("completed")),
        "{stderr}"
    );
}

/// The number after `label` on the screen (`phi_A now -29.0 deg`, `M_A       19.4 N m`).
fn number_after(screen: &str, label: &str) -> Option<f64> {
    let rest = screen.split(label).nth(1)?;
    rest.split_whitespace().next()?.parse().ok()
}

/// `ROM -64.9 .. -28.1 deg` of the Setup screen, once captured.
fn rom_of(screen: &str) -> Option<(f64, f64)> {
    let line = screen.lines().find(|l| l.contains("│       ROM "))?;
    let rest = line.split("ROM ").nth(1)?;
    let (lo, hi) = rest.split_once(" .. ")?;
    Some((
        lo.trim().parse().ok()?,
        hi.split_whitespace().next()?.parse().ok()?,
    ))
}

/// The paper's sequence (sect. 2.2) rehearsed from the UI alone at 80x24, the keys acting as the
/// investigator's hands on the embedded simulated plant: the idle mode with the neutral posture
/// marked and the ROM moved by hand, the submaximal contraction against a static hold, a cyclic
/// flexion at 80 % of that ROM stopped with Space, acknowledged, and the three trials reviewed.
/// With `TBM_E2E_SCREENS=<dir>` set, each step's screen is written there.
#[test]
fn operator_rehearses_the_papers_sequence_by_hand_at_80x24() {
    if !tmux_available() {
        println!("SKIPPED tmux rehearsal of the paper's sequence: tmux is not installed");
        return;
    }
    let root = IpcRoot::new("rehearse");
    // The embedded plant (no --bus): its control socket is the instance's, found by the UI.
    let (mut controller, s, trials) = operator_set_up(&root, "rh", &[]);
    let shots = std::env::var_os("TBM_E2E_SCREENS").map(std::path::PathBuf::from);
    let mut step = 0;
    let mut shot = |name: &str, screen: &str| {
        step += 1;
        if let Some(dir) = &shots {
            std::fs::create_dir_all(dir).unwrap();
            std::fs::write(dir.join(format!("{step:02}-{name}.txt")), screen).unwrap();
        }
    };
    let setup_angle = |x: &str| number_after(x, "phi_A now ");

    s.wait("the nodes ready", None, |x| {
        x.contains("SIMULATED PLANT") && x.contains(" ready ")
    });
    s.wait("ARMED after acknowledge", Some("a"), armed);

    // 1. The subject, and the idle mode: the table is the investigator's.
    s.tmux.keys(&["F3"]);
    let setup = s.wait_text("Subject set-up");
    assert!(setup.contains("REHEARSAL: Lt/Rt your hands"), "{setup}");
    s.tmux.keys(&["Enter"]);
    s.tmux.type_text("rh01");
    s.tmux.keys(&["Enter"]);
    s.wait_text("Subject id: rh01");
    // The subject's row of subjects.csv beside the trials: sex and age typed, saved.
    s.tmux.keys(&["u"]);
    s.wait_text("a new row in ");
    s.tmux.keys(&["Enter"]);
    s.tmux.type_text("f");
    s.tmux.keys(&["Enter", "Down", "Enter"]);
    s.tmux.type_text("34");
    s.tmux.keys(&["Enter"]);
    shot("subject-row", &s.wait_text("34  "));
    s.tmux.keys(&["y"]);
    s.wait_text("subject rh01 saved in ");
    let subjects = std::fs::read_to_string(trials.join("subjects.csv")).unwrap();
    assert_eq!(
        subjects,
        "id,sex,age_years,height_m,mass_kg,group,notes\nrh01,f,34,,,,\n"
    );
    s.tmux.keys(&["i"]);
    shot("idle-confirm", &s.wait_text("Start idle for subject rh01"));
    s.tmux.keys(&["y"]);
    s.wait_text("protocol idle RUNNING");
    s.tmux.keys(&["F3"]);
    s.wait_text("protocol idle running");

    // 2. The neutral posture: where the relaxed subject rests.
    s.tmux.keys(&["n"]);
    let marked = s.wait("neutral marked", None, |x| {
        !x.contains("neutral not marked") && x.contains("neutral -")
    });
    let neutral = number_after(&marked, ", neutral ").unwrap();

    // 3. The ROM, by hand: flex, extend, hands off, end.
    s.tmux.keys(&["b"]);
    s.wait_text("RECORDING");
    s.tmux.keys(&["Right"; 14]);
    shot(
        "rom-flexed-by-hand",
        &s.wait("the table flexed by hand", None, |x| {
            setup_angle(x).is_some_and(|a| a > neutral + 15.0)
        }),
    );
    s.tmux.keys(&["Left"; 22]);
    s.wait("the table extended by hand", None, |x| {
        setup_angle(x).is_some_and(|a| a < neutral - 8.0)
    });
    s.tmux.keys(&["o"]);
    s.wait_text("Now: hands off");
    s.tmux.keys(&["e"]);
    let captured = s.wait("the ROM captured", None, |x| rom_of(x).is_some());
    shot("rom-captured", &captured);
    let (lo, hi) = rom_of(&captured).unwrap();
    assert!(
        lo < neutral - 8.0 && hi > neutral + 15.0,
        "ROM {lo} .. {hi}, neutral {neutral}\n{captured}"
    );
    // Idle ends with a Stop, acknowledged as every stop is.
    s.tmux.keys(&["Space"]);
    s.wait_text("[!] TRIPPED");
    s.wait("ARMED after stopping idle", Some("a"), armed);
    // The next start once the trial is closed (the end-of-trial banner says so).
    s.tmux.keys(&["F2"]);
    s.wait_text("  rh01-idle-");

    // 4. The submaximal contraction against a static hold at the neutral posture.
    s.tmux.keys(&["F4"]);
    for _ in 0..5 {
        if s.tmux.capture().contains("<static_hold>") {
            break;
        }
        s.tmux.keys(&["Right"]);
        std::thread::sleep(Duration::from_millis(200));
    }
    s.wait_text("<static_hold>");
    s.tmux.keys(&["s"]);
    s.wait_text("Start static_hold for subject rh01");
    s.tmux.keys(&["y"]);
    s.wait_text("static_hold RUNNING");
    s.tmux.keys(&["c"]);
    let contracting = s.wait("M_A from the contraction", None, |x| {
        x.contains("C relax") && number_after(x, "│M_A ").is_some_and(|m| m > 10.0)
    });
    shot("submaximal-contraction", &contracting);
    s.tmux.keys(&["c"]);
    s.wait_text("C contract");
    s.tmux.keys(&["Space"]);
    s.wait_text("[!] TRIPPED");
    s.wait("ARMED after the hold", Some("a"), armed);
    s.tmux.keys(&["F2"]);
    s.wait_text("  rh01-static_hold-");

    // 5. The cyclic flexion at 80 % of that ROM, stopped with Space and acknowledged.
    s.tmux.keys(&["F4"]);
    s.tmux.keys(&["Right"]);
    s.wait_text("<cyclic_flexion>");
    s.tmux.keys(&["s"]);
    let confirm = s.wait_text("Start cyclic_flexion for subject rh01");
    shot("cyclic-confirm", &confirm);
    assert!(
        confirm.contains("(80 % of the ROM from neutral)")
            && confirm.contains("check against that set-up and the limits: ok"),
        "{confirm}"
    );
    s.tmux.keys(&["y"]);
    shot(
        "cyclic-running",
        &s.wait("the second cycle", None, |x| {
            x.contains("cyclic_flexion RUNNING") && x.contains("cycle 2 of 20")
        }),
    );
    s.tmux.keys(&["Space"]);
    let banner = s.wait_text("[!] TRIPPED");
    shot("stopped", &banner);
    assert!(banner.contains("operator stop"), "{banner}");
    s.wait("ARMED after the stop", Some("a"), armed);
    s.tmux.keys(&["F2"]);
    s.wait_text("  rh01-cyclic_flexion-");

    // 6. Review: the three trials, newest first.
    // The list was read again when the trial closed: no trial in it is still being recorded.
    s.tmux.keys(&["F5"]);
    let row = |x: &str, protocol: &str| {
        x.lines()
            .position(|l| l.contains(" rh01 ") && l.contains(&format!(" {protocol} ")))
    };
    let list = s.wait("the three trials listed", None, |x| {
        ["cyclic", "hold", "idle"]
            .iter()
            .all(|p| row(x, p).is_some())
    });
    shot("trials", &list);
    assert!(!list.contains("died"), "{list}");
    // Newest first; the selected (newest) trial's outcome in words, its branches' fate.
    assert!(
        row(&list, "cyclic") < row(&list, "hold") && row(&list, "hold") < row(&list, "idle"),
        "{list}"
    );
    assert!(list.contains("outcome: tripped: operator stop"), "{list}");
    assert!(list.contains("not accepted: "), "{list}");

    quit_and_stop(&s, &mut controller);
    // The embedded plant's control socket went with it.
    let sockets: Vec<_> = std::fs::read_dir(root.path())
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "plant"))
        .collect();
    assert!(sockets.is_empty(), "left behind: {sockets:?}");
}
