//! Helpers shared by the system tests in `tests/tests/`: they start the real binaries (`tbm`,
//! `tbm-sim`) as separate processes over a bus, each test on its own iceoryx2 root folder.
#![deny(missing_docs)]

use std::{
    io::{BufRead, BufReader},
    path::PathBuf,
    process::{Child, Command, Stdio},
    sync::{Mutex, MutexGuard},
    time::Duration,
};

/// The bus every rig uses instead of a private `virtual:` bus, e.g. `socketcan:vcan0` in the VM
/// suite (`tests/vm/run`). A shared bus carries one rig at a time (see [`Rig`]).
pub const TEST_BUS_VAR: &str = "TBM_TEST_BUS";

/// How much slower than this machine the tests may run (`TBM_TEST_SLOWDOWN`, default 1; the VM
/// suite under software emulation sets more). Scales the bounded waits, never an assertion.
pub fn slowdown() -> u32 {
    std::env::var("TBM_TEST_SLOWDOWN")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|&n| n >= 1)
        .unwrap_or(1)
}

/// `base` scaled by [`slowdown`].
pub fn patience(base: Duration) -> Duration {
    base * slowdown()
}

/// Held by a rig on a shared bus ([`TEST_BUS_VAR`]), so the tests of one binary take turns.
static SHARED_BUS: Mutex<()> = Mutex::new(());

/// The path of a workspace binary built next to this test (e.g. `tbm`), or a clear error.
///
/// `cargo test --workspace` builds the binaries before any test runs (their packages have
/// integration tests); a lone `cargo test -p system-tests` may not, hence the message.
pub fn bin_path(name: &str) -> Result<PathBuf, String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    // target/<profile>/deps/<test> -> target/<profile>/<name>
    let dir = exe
        .parent()
        .and_then(|d| d.parent())
        .ok_or("cannot locate the target folder")?;
    let path = dir.join(name);
    if path.is_file() {
        Ok(path)
    } else {
        Err(format!(
            "{} not built; run the whole suite (`cargo test --workspace --release`) or build it first",
            path.display()
        ))
    }
}

/// A private iceoryx2 root for one test, removed when dropped.
pub struct IpcRoot {
    dir: PathBuf,
}

impl IpcRoot {
    /// A fresh root folder named after the test.
    pub fn new(test: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("tbm-sys-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::create_dir_all(&dir);
        Self { dir }
    }

    /// The folder, for `TBM_IPC_ROOT`.
    pub fn path(&self) -> &std::path::Path {
        &self.dir
    }

    /// A command for a workspace binary with `TBM_IPC_ROOT` pointing here.
    pub fn command(&self, bin: &str) -> Result<Command, String> {
        let mut c = Command::new(bin_path(bin)?);
        c.env("TBM_IPC_ROOT", &self.dir);
        Ok(c)
    }
}

/// Set (to anything) to keep every test's folder, trials and logs included: the VM suite
/// compares their `bus.log`s with candump's log of the interface.
pub const KEEP_VAR: &str = "TBM_TEST_KEEP";

impl Drop for IpcRoot {
    fn drop(&mut self) {
        if std::env::var_os(KEEP_VAR).is_none() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// A child process killed (SIGKILL) and reaped when dropped, so no test leaves one running.
pub struct KillOnDrop(pub Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Start `tbm-sim run --bus BUS` with `args` under `root`; returns once the plant says it is on
/// the bus (so the controller's first frames reach it). Its log is drained meanwhile, so it never
/// blocks on a full pipe; it is killed when the returned guard is dropped.
pub fn start_plant(root: &IpcRoot, bus: &str, args: &[&str]) -> Result<KillOnDrop, String> {
    let mut sim = root
        .command("tbm-sim")?
        .args(["run", "--bus", bus])
        .args(args)
        .env("RUST_LOG", "info")
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .map_err(|e| e.to_string())?;
    let stderr = sim.stderr.take().ok_or("tbm-sim stderr not piped")?;
    let sim = KillOnDrop(sim);
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    // The plant's log is kept beside the test's folders (`plant.stderr`), for the VM suite's
    // post-mortems.
    let mut keep = std::fs::File::create(root.path().join("plant.stderr")).ok();
    std::thread::spawn(move || {
        use std::io::Write;
        let mut ready = Some(ready_tx);
        for line in BufReader::new(stderr).lines() {
            let Ok(line) = line else { break };
            if let Some(f) = &mut keep {
                let _ = writeln!(f, "{line}");
            }
            if line.contains("plant on the bus")
                && let Some(tx) = ready.take()
            {
                let _ = tx.send(());
            }
        }
    });
    ready_rx
        .recv_timeout(patience(Duration::from_secs(30)))
        .map_err(|_| format!("tbm-sim did not come up on {bus}"))?;
    Ok(sim)
}

/// Lines of a failing run's `bus.log` appended to its [`RunResult::stderr`].
const BUS_LOG_TAIL_LINES: usize = 60;

/// A simulated plant (`tbm-sim`, lock-step) on a private virtual bus, and runs of `tbm` on it.
pub struct Rig {
    // Dropped first: the plant is killed before its folder goes.
    sim: Option<KillOnDrop>,
    /// The iceoryx2 root of this test.
    pub root: IpcRoot,
    /// The bus URL (`virtual:NAME`, or [`TEST_BUS_VAR`]'s).
    pub bus: String,
    /// Where trials and logs go.
    pub out: PathBuf,
    _shared: Option<MutexGuard<'static, ()>>,
}

/// What a `tbm run` left.
#[derive(Debug)]
pub struct RunResult {
    /// Exit status success.
    pub success: bool,
    /// The exit status (`None`: killed by a signal).
    pub code: Option<i32>,
    /// Everything it wrote to stderr.
    pub stderr: String,
    /// `(trial folder, outcome)` as reported.
    pub trials: Vec<(PathBuf, String)>,
}

impl Rig {
    /// Start `tbm-sim run --lockstep` with `sim_args` on a bus named after the test (or on
    /// [`TEST_BUS_VAR`]'s bus, taking turns); the plant's own bus log goes to `out/plant.log`
    /// (stamped with plant time). Returns once the plant is on the bus.
    pub fn start(test: &str, sim_args: &[&str]) -> Result<Self, String> {
        match std::env::var(TEST_BUS_VAR) {
            Ok(bus) if !bus.is_empty() => Self::start_on(test, &bus, sim_args),
            _ => Self::start_private_bus(test, sim_args),
        }
    }

    /// [`Rig::start`] on a private `virtual:` bus whatever [`TEST_BUS_VAR`] says (a test that
    /// needs the gateway, which serves virtual buses).
    pub fn start_private_bus(test: &str, sim_args: &[&str]) -> Result<Self, String> {
        let name: String = test
            .chars()
            .filter(|c| c.is_ascii_alphanumeric())
            .take(12)
            .collect();
        Self::start_private(test, format!("virtual:{name}"), None, sim_args)
    }

    /// [`Rig::start`] on the bus `bus` (a shared one: the rigs on it take turns).
    pub fn start_on(test: &str, bus: &str, sim_args: &[&str]) -> Result<Self, String> {
        let guard = SHARED_BUS.lock().unwrap_or_else(|p| p.into_inner());
        Self::start_private(test, bus.to_string(), Some(guard), sim_args)
    }

    fn start_private(
        test: &str,
        bus: String,
        shared: Option<MutexGuard<'static, ()>>,
        sim_args: &[&str],
    ) -> Result<Self, String> {
        let root = IpcRoot::new(test);
        let out = root.path().join("out");
        std::fs::create_dir_all(&out).map_err(|e| e.to_string())?;
        let log = out.join("plant.log");
        let log = log.to_string_lossy();
        let mut args = vec!["--lockstep", "--bus-log", log.as_ref()];
        args.extend_from_slice(sim_args);
        let sim = start_plant(&root, &bus, &args)?;
        Ok(Self {
            root,
            bus,
            out,
            sim: Some(sim),
            _shared: shared,
        })
    }

    /// `tbm run --bus <rig> --lockstep --out <rig>/trials` with `args`; waits for it.
    pub fn run_tbm(&self, args: &[&str]) -> Result<RunResult, String> {
        self.run_tbm_into(&self.out.join("trials"), args)
    }

    /// [`Rig::run_tbm`] with the trials written to `trials`.
    pub fn run_tbm_into(
        &self,
        trials: &std::path::Path,
        args: &[&str],
    ) -> Result<RunResult, String> {
        let output = self
            .root
            .command("tbm")?
            .args(["run", "--bus", &self.bus, "--lockstep", "--out"])
            .arg(trials)
            .args(
                (!args.iter().any(|a| a.starts_with("--start-timeout-s"))).then(|| {
                    format!(
                        "--start-timeout-s={}",
                        patience(Duration::from_secs(10)).as_secs_f64()
                    )
                }),
            )
            .args(args)
            .output()
            .map_err(|e| e.to_string())?;
        let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
        let trials = stderr
            .lines()
            .filter_map(|l| l.strip_prefix("tbm: trial "))
            .filter_map(|l| l.split_once(" — "))
            .map(|(d, o)| (PathBuf::from(d), o.to_string()))
            .collect::<Vec<(PathBuf, String)>>();
        let mut stderr = stderr;
        if !output.status.success() {
            // What a failing run's bus did last (wall-clock stamped): where a test fails on a
            // loaded machine, this says whether a node was late or silent.
            if let Some((dir, _)) = trials.last() {
                let log = std::fs::read_to_string(dir.join("bus.log")).unwrap_or_default();
                let lines: Vec<&str> = log.lines().collect();
                let tail = &lines[lines.len().saturating_sub(BUS_LOG_TAIL_LINES)..];
                stderr.push_str(&format!(
                    "--- the trial's bus.log, last {} lines ---\n{}\n",
                    tail.len(),
                    tail.join("\n")
                ));
            }
        }
        Ok(RunResult {
            success: output.status.success(),
            code: output.status.code(),
            stderr,
            trials,
        })
    }

    /// Stop the plant and start a new one on the same bus with `sim_args` (a power-off of the
    /// whole machine: what the nodes kept is only what their store folder holds).
    pub fn restart_plant(&mut self, sim_args: &[&str]) -> Result<(), String> {
        self.sim = None;
        let mut args = vec!["--lockstep"];
        args.extend_from_slice(sim_args);
        self.sim = Some(start_plant(&self.root, &self.bus, &args)?);
        Ok(())
    }

    /// Stop the plant and return its bus log (plant time).
    pub fn stop_plant(&mut self) -> String {
        self.sim = None;
        std::fs::read_to_string(self.out.join("plant.log")).unwrap_or_default()
    }
}

/// Write `text` to `name` in `dir`, returning the path as a string.
pub fn write_file(dir: &std::path::Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write test file");
    p.to_string_lossy().into_owned()
}

/// Start `tbm bus gateway` for `bus` on a free loopback port; returns the process and the port.
/// The gateway's log pipe is closed after its first line: it must go on serving regardless.
pub fn spawn_gateway(root: &IpcRoot, bus: &str) -> Result<(KillOnDrop, u16), String> {
    spawn_gateway_with(root, bus, &[])
}

/// [`spawn_gateway`] with further `tbm bus gateway` arguments.
pub fn spawn_gateway_with(
    root: &IpcRoot,
    bus: &str,
    args: &[&str],
) -> Result<(KillOnDrop, u16), String> {
    use std::io::{BufRead, BufReader};
    let mut gw = root
        .command("tbm")?
        .args(["bus", "gateway", "--bus", bus, "--listen", "127.0.0.1:0"])
        .args(args)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .map_err(|e| e.to_string())?;
    let stderr = gw.stderr.take().ok_or("no stderr")?;
    let gw = KillOnDrop(gw);
    // "tbm bus gateway: virtual:NAME on 127.0.0.1:PORT (...)"
    let mut line = String::new();
    BufReader::new(stderr)
        .read_line(&mut line)
        .map_err(|e| e.to_string())?;
    let port = line
        .split(" on 127.0.0.1:")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|p| p.parse().ok())
        .ok_or_else(|| format!("no port in {line:?}"))?;
    Ok((gw, port))
}

/// Whether `python3` can import `module`; in CI (`TBM_REQUIRE_INTEROP`) a missing module is an
/// error, elsewhere the caller skips with one line.
pub fn python_module(module: &str) -> bool {
    let ok = std::process::Command::new("python3")
        .args(["-c", &format!("import {module}")])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    assert!(
        ok || std::env::var_os("TBM_REQUIRE_INTEROP").is_none(),
        "python3 module {module} is required here (TBM_REQUIRE_INTEROP is set) but not importable"
    );
    ok
}

/// Whether this test runs as root (CI does): tests that mount a file system or add a user need
/// it, and print a `SKIPPED` line elsewhere.
pub fn is_root() -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("Uid:"))
                .and_then(|l| l.split_whitespace().nth(1).map(|u| u == "0"))
        })
        .unwrap_or(false)
}

/// A tmpfs of `size_kib` mounted at a folder of its own; unmounted when dropped.
pub struct SmallDisk {
    /// Where it is mounted.
    pub path: PathBuf,
}

impl SmallDisk {
    /// Mount it at `path` (created). Needs root.
    pub fn mount(path: PathBuf, size_kib: u32) -> Result<Self, String> {
        std::fs::create_dir_all(&path).map_err(|e| e.to_string())?;
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size_kib}k"), "tmpfs"])
            .arg(&path)
            .output()
            .map_err(|e| format!("mount: {e}"))?;
        if !out.status.success() {
            return Err(format!(
                "mount: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
        Ok(Self { path })
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.path).status();
    }
}
