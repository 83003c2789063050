//! "No one else", with a real second local user (created for the test where it runs as root, as
//! CI does, and removed after; elsewhere a `SKIPPED` line): the gateway refuses that user's
//! connections, a root that user made is refused, and the operator's controller stays out of
//! that user's reach while it goes on answering its operator.

use std::io::Read;
use std::os::unix::fs::PermissionsExt;
use std::process::{Command, Output};

use system_tests::{IpcRoot, KillOnDrop, is_root, spawn_gateway, spawn_gateway_with};

/// A local user of its own, removed (with everything it made in /tmp) when dropped.
struct OtherUser {
    name: String,
    uid: u32,
}

impl OtherUser {
    /// A new system user, or `None` (with a `SKIPPED` line) where users cannot be added.
    fn create(test: &str) -> Option<Self> {
        if !is_root() {
            eprintln!("SKIPPED {test}: adding a second user needs root (CI runs it)");
            return None;
        }
        let name = format!("tbmx{}{}", &test[..3], std::process::id() % 100_000);
        let ok = Command::new("useradd")
            .args([
                "--system",
                "--no-create-home",
                "--shell",
                "/usr/sbin/nologin",
                &name,
            ])
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            eprintln!("SKIPPED {test}: useradd failed");
            return None;
        }
        let out = Command::new("id").args(["-u", &name]).output().unwrap();
        let uid = String::from_utf8_lossy(&out.stdout).trim().parse().unwrap();
        Some(Self { name, uid })
    }

    /// Run `program args` as this user.
    fn run(&self, program: &str, args: &[&str]) -> Output {
        Command::new("runuser")
            .args(["-u", &self.name, "--", program])
            .args(args)
            .output()
            .expect("runuser runs")
    }

    /// Connect to 127.0.0.1:`port` as this user and return the gateway's first message.
    fn first_message(&self, port: u16) -> String {
        let script = format!(
            "import socket\ns = socket.create_connection(('127.0.0.1', {port}), timeout=10)\n\
             print(s.recv(300).decode())\n"
        );
        let out = self.run("python3", &["-c", &script]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).trim().to_string()
    }
}

impl Drop for OtherUser {
    fn drop(&mut self) {
        let _ = Command::new("userdel").arg(&self.name).status();
    }
}

/// The operator's own first message from the gateway.
fn own_first_message(port: u16) -> String {
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(std::time::Duration::from_secs(10)))
        .unwrap();
    let mut buf = [0u8; 300];
    let n = s.read(&mut buf).unwrap();
    String::from_utf8_lossy(&buf[..n]).trim().to_string()
}

/// Another user's client is sent `< error connection refused ... >` naming its uid, the
/// operator's is greeted; `--allow-uid` lets that user in.
#[test]
fn the_gateway_serves_only_its_own_user() {
    let Some(other) = OtherUser::create("gateway") else {
        return;
    };
    let root = IpcRoot::new("gwusers");
    let (_gw, port) = spawn_gateway(&root, "virtual:gwusers").unwrap();
    assert_eq!(own_first_message(port), "< hi >");
    let refused = other.first_message(port);
    assert!(
        refused.starts_with("< error connection refused: uid ")
            && refused.contains(&other.uid.to_string()),
        "{refused}"
    );
    let uid = other.uid.to_string();
    let (_gw2, port2) =
        spawn_gateway_with(&root, "virtual:gwallow", &["--allow-uid", &uid]).unwrap();
    assert_eq!(other.first_message(port2), "< hi >");
}

/// A root the other user made and left open (mode 0777, as `/tmp/tbm-ipc` was): refused,
/// naming its owner, and nothing is written into it.
#[test]
fn a_root_the_other_user_made_is_refused() {
    let Some(other) = OtherUser::create("hostileroot") else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("tbm-hostile-root-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let made = other.run("mkdir", &["-m", "0777", dir.to_str().unwrap()]);
    assert!(
        made.status.success(),
        "{}",
        String::from_utf8_lossy(&made.stderr)
    );
    let helper = IpcRoot::new("unused");
    let out = helper
        .command("tbm")
        .unwrap()
        .env("TBM_IPC_ROOT", &dir)
        .args(["run", "--serve", "--bus", "virtual:hostroot"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("belongs to uid {}", other.uid)),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        0,
        "nothing written"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The operator's controller under `tbm run --serve`: the other user can neither read its token,
/// nor put a token of its own in its place, nor attach to it; the operator's `tbm status` answers
/// before and after the attempts.
#[test]
fn the_operator_keeps_the_controller() {
    let Some(other) = OtherUser::create("operator") else {
        return;
    };
    let root = IpcRoot::new("keep");
    // As the default root is made: the operator's alone.
    std::fs::set_permissions(root.path(), std::fs::Permissions::from_mode(0o700)).unwrap();
    let serve = root
        .command("tbm")
        .unwrap()
        .args(["run", "--serve", "--bus", "virtual:keepctl"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let _serve = KillOnDrop(serve);
    let status = || {
        root.command("tbm")
            .unwrap()
            .args(["status"])
            .output()
            .unwrap()
    };
    let deadline =
        std::time::Instant::now() + system_tests::patience(std::time::Duration::from_secs(20));
    let mut before = status();
    while !before.status.success() && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(200));
        before = status();
    }
    assert!(
        before.status.success(),
        "{}",
        String::from_utf8_lossy(&before.stderr)
    );
    let token = root.path().join("machine.token");
    assert!(token.exists(), "the controller's token is where expected");
    let token_s = token.to_str().unwrap();
    let token_before = std::fs::read_to_string(&token).unwrap();
    // Read it, replace it, drop files beside it, attach as its UI: every attempt is refused.
    assert!(!other.run("cat", &[token_s]).status.success());
    assert!(
        !other
            .run("sh", &["-c", &format!("echo forged > {token_s}")])
            .status
            .success()
    );
    let beside = root.path().join("intruder");
    assert!(
        !other
            .run("touch", &[beside.to_str().unwrap()])
            .status
            .success()
    );
    let tbm = system_tests::bin_path("tbm").unwrap();
    let attach = Command::new("runuser")
        .args(["-u", &other.name, "--", tbm.to_str().unwrap(), "status"])
        .env("TBM_IPC_ROOT", root.path())
        .output()
        .unwrap();
    let why = String::from_utf8_lossy(&attach.stderr);
    assert!(
        !attach.status.success() && why.contains("belongs to uid"),
        "the other user reached the controller: {}{why}",
        String::from_utf8_lossy(&attach.stdout)
    );
    let after = status();
    assert!(
        after.status.success(),
        "{}",
        String::from_utf8_lossy(&after.stderr)
    );
    assert_eq!(
        std::fs::read_to_string(&token).unwrap(),
        token_before,
        "the token is the controller's own"
    );
}
