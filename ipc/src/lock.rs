//! One controller per instance: while it runs, a controller holds an exclusive lock
//! (`flock`) on `<IPC root>/<instance>.lock`, with its process id written inside. The kernel
//! drops the lock when the process ends, however it ends, so a stale file never blocks a start.

use std::{
    fs::{File, OpenOptions},
    io::{Read, Seek, Write},
    os::{fd::AsRawFd, unix::fs::OpenOptionsExt},
    path::PathBuf,
};

use firmware_bridge::bus::ipc_root;

use crate::Instance;

/// Why the instance could not be taken.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another controller runs as this instance.
    #[error(
        "another tbm{} is running as instance `{instance}`: stop it first (Ctrl-C in its terminal{}), or start this one with --instance OTHER_NAME",
        .pid.map(|p| format!(" (pid {p})")).unwrap_or_default(),
        .pid.map(|p| format!(", or `kill {p}`")).unwrap_or_default()
    )]
    Held {
        /// The instance.
        instance: String,
        /// The running controller's process id, as it wrote it.
        pid: Option<u32>,
    },
    /// The IPC root is not this user's own.
    #[error(transparent)]
    Root(#[from] ipc_root::IpcRootError),
    /// The lock file could not be opened or written.
    #[error("instance lock {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
}

/// The held lock of one instance; released when dropped (or when the process ends).
#[derive(Debug)]
pub struct InstanceLock {
    _file: File,
}

impl InstanceLock {
    /// Take `instance` for this process, or say who has it.
    pub fn acquire(instance: &Instance) -> Result<Self, LockError> {
        let path = instance.file("lock")?;
        let io = |source| LockError::Io {
            path: path.clone(),
            source,
        };
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .mode(0o600)
            .open(&path)
            .map_err(io)?;
        // SAFETY: flock on a descriptor this function owns; no memory is passed.
        let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
        if rc != 0 {
            let err = std::io::Error::last_os_error();
            if err.raw_os_error() == Some(libc::EWOULDBLOCK) {
                let mut text = String::new();
                let _ = file.read_to_string(&mut text);
                return Err(LockError::Held {
                    instance: instance.name().to_string(),
                    pid: text.trim().parse().ok(),
                });
            }
            return Err(io(err));
        }
        file.set_len(0).map_err(io)?;
        file.rewind().map_err(io)?;
        writeln!(file, "{}", std::process::id()).map_err(io)?;
        Ok(Self { _file: file })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_holder_is_told_the_first_ones_pid() {
        let instance = crate::test_instance("locktest");
        let first = InstanceLock::acquire(&instance).unwrap();
        // flock locks belong to the open file description: a second open in the same process
        // conflicts just as another process would.
        let e = InstanceLock::acquire(&instance).unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains(&format!("pid {}", std::process::id())) && text.contains("--instance"),
            "{text}"
        );
        drop(first);
        InstanceLock::acquire(&instance).unwrap();
    }
}
