//! "No one else": the controller's IPC root belongs to its user, and instance names stay inside
//! it. A root that another user made, or that others may write, is refused with a message that
//! says what to do, before anything is started.

use std::process::Output;

use system_tests::{IpcRoot, is_root};

fn tbm_with_root(root: &std::path::Path, args: &[&str]) -> Output {
    let helper = IpcRoot::new("unused");
    helper
        .command("tbm")
        .unwrap()
        .env("TBM_IPC_ROOT", root)
        .args(args)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("tbm-users-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    let _ = std::fs::remove_file(&d);
    d
}

/// `tbm run --serve` with `TBM_IPC_ROOT` at `root` fails before it starts anything, saying each
/// of `words`.
fn assert_root_refused(root: &std::path::Path, bus: &str, words: &[&str]) {
    let out = tbm_with_root(root, &["run", "--serve", "--bus", bus]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    for w in words {
        assert!(stderr(&out).contains(w), "{w:?} not in: {}", stderr(&out));
    }
}

/// A pre-created root with mode 0777 (as `/tmp/tbm-ipc` was): refused, nothing written there.
#[test]
fn a_root_that_others_may_write_is_refused() {
    use std::os::unix::fs::PermissionsExt;
    let d = scratch("open");
    std::fs::create_dir(&d).unwrap();
    std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o777)).unwrap();
    assert_root_refused(
        &d,
        "virtual:openroot",
        &["may be written by others", "chmod 700"],
    );
    let written = std::fs::read_dir(&d).unwrap().count();
    assert_eq!(written, 0, "nothing was written");
    let _ = std::fs::remove_dir_all(&d);
}

/// A plain file where the root should be: refused with a message, not a bare "File exists".
#[test]
fn a_file_in_place_of_the_root_is_refused() {
    let f = scratch("file");
    std::fs::write(&f, "").unwrap();
    assert_root_refused(&f, "virtual:fileroot", &["is not a directory of its own"]);
    let _ = std::fs::remove_file(&f);
}

/// A root owned by another user (here: made by root, handed to `nobody`), with mode 0700:
/// refused, naming its owner.
#[test]
fn a_root_of_another_user_is_refused() {
    if !is_root() {
        eprintln!("SKIPPED another-user root test: chown needs root (CI runs it)");
        return;
    }
    let d = scratch("other");
    std::fs::create_dir(&d).unwrap();
    std::os::unix::fs::chown(&d, Some(65534), Some(65534)).unwrap();
    assert_root_refused(&d, "virtual:otherroot", &["belongs to uid 65534"]);
    let _ = std::fs::remove_dir_all(&d);
}

/// `--instance ../../evil` would name files outside the root: refused by the command line.
#[test]
fn an_instance_name_that_leaves_the_root_is_refused() {
    let root = IpcRoot::new("instance");
    for cmd in [&["status"][..], &["ui"][..], &["run", "--serve"][..]] {
        let out = root
            .command("tbm")
            .unwrap()
            .args(cmd)
            .args(["--instance", "../../evil"])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{cmd:?}: {}", stderr(&out));
        assert!(
            stderr(&out).contains("use only letters, digits"),
            "{cmd:?}: {}",
            stderr(&out)
        );
    }
    assert!(!std::path::Path::new("/tmp/evil.token").exists());
}

/// A second controller on the same instance is told which one runs and what to do.
#[test]
fn running_twice_on_one_instance_names_the_running_controller() {
    let root = IpcRoot::new("twice");
    let first = root
        .command("tbm")
        .unwrap()
        .args([
            "run",
            "--serve",
            "--bus",
            "virtual:twice",
            "--instance",
            "twice",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let first = system_tests::KillOnDrop(first);
    let lock = root.path().join("twice.lock");
    let deadline =
        std::time::Instant::now() + system_tests::patience(std::time::Duration::from_secs(10));
    while std::fs::read_to_string(&lock).map_or(true, |t| t.trim().is_empty()) {
        assert!(
            std::time::Instant::now() < deadline,
            "the first tbm took no lock"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let out = root
        .command("tbm")
        .unwrap()
        .args([
            "run",
            "--serve",
            "--bus",
            "virtual:twice",
            "--instance",
            "twice",
        ])
        .output()
        .unwrap();
    let pid = first.0.id();
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(
        stderr(&out).contains(&format!(
            "another tbm (pid {pid}) is running as instance `twice`"
        )),
        "{}",
        stderr(&out)
    );
}
