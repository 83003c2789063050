//! Helpers shared by the system tests in `tests/tests/`: they start the real binaries (`tbm`,
//! `tbm-sim`) as separate processes over a bus, each test on its own iceoryx2 root folder.
#![deny(missing_docs)]

use std::{
    path::PathBuf,
    process::{Child, Command},
};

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

impl Drop for IpcRoot {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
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
