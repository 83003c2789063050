//! The *IPC root*: the folder where the shared-memory bus and the controller's IPC (its session
//! token, iceoryx2's files) live. It belongs to its user: whoever can write into it can take the
//! controller away from its operator, so a root made by someone else is refused, never used.
//!
//! Which folder: the one named by the caller, else `$TBM_IPC_ROOT`, else `$XDG_RUNTIME_DIR/tbm`,
//! else `/tmp/tbm-ipc-<uid>`. It is created with mode 0700; an existing one must be a real
//! directory (not a symbolic link), owned by this user, and writable by nobody else.

use std::{
    fs::DirBuilder,
    io,
    os::unix::fs::{DirBuilderExt, MetadataExt},
    path::{Path, PathBuf},
};

/// The environment variable naming the IPC root.
pub const IPC_ROOT_ENV: &str = "TBM_IPC_ROOT";

/// Why an IPC root cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum IpcRootError {
    /// It exists and is not a directory (a file, a symbolic link, ...).
    #[error(
        "the IPC root {} is not a directory of its own (a file or a symbolic link is there): remove it, or set {IPC_ROOT_ENV} to a folder of yours",
        .0.display()
    )]
    NotADirectory(PathBuf),
    /// It belongs to another user, who could take the controller away.
    #[error(
        "the IPC root {} belongs to uid {owner}, not to you (uid {me}): another user may have made it to take the controller; remove it, or set {IPC_ROOT_ENV} to a folder of yours",
        path.display()
    )]
    OwnedByOther {
        /// The folder.
        path: PathBuf,
        /// Its owner.
        owner: u32,
        /// This process' user.
        me: u32,
    },
    /// Its group or others may write into it.
    #[error(
        "the IPC root {} may be written by others (mode {mode:o}): run `chmod 700 {}`, or set {IPC_ROOT_ENV} to a folder of yours",
        path.display(),
        path.display()
    )]
    WritableByOthers {
        /// The folder.
        path: PathBuf,
        /// Its permission bits.
        mode: u32,
    },
    /// It could not be created or examined.
    #[error("the IPC root {}: {source}", path.display())]
    Io {
        /// The folder.
        path: PathBuf,
        /// The cause.
        source: io::Error,
    },
}

/// The user this process runs as.
pub fn current_uid() -> u32 {
    // SAFETY: getuid has no preconditions and cannot fail.
    unsafe { libc::getuid() }
}

/// The IPC root in force: `explicit`, else `$TBM_IPC_ROOT`, else the per-user default.
pub fn resolve(explicit: Option<&Path>) -> PathBuf {
    if let Some(p) = explicit {
        return p.to_path_buf();
    }
    if let Some(p) = std::env::var_os(IPC_ROOT_ENV).filter(|p| !p.is_empty()) {
        return PathBuf::from(p);
    }
    default_root(
        std::env::var_os("XDG_RUNTIME_DIR").map(PathBuf::from),
        current_uid(),
    )
}

/// The per-user default: `$XDG_RUNTIME_DIR/tbm` when that is set, else `/tmp/tbm-ipc-<uid>`.
fn default_root(xdg_runtime_dir: Option<PathBuf>, uid: u32) -> PathBuf {
    match xdg_runtime_dir.filter(|p| p.is_absolute()) {
        Some(dir) => dir.join("tbm"),
        None => PathBuf::from(format!("/tmp/tbm-ipc-{uid}")),
    }
}

/// Create `root` (mode 0700, its parents as needed) or check the one that is there; see the
/// module doc for what is refused.
pub fn ensure(root: &Path) -> Result<(), IpcRootError> {
    let io = |source| IpcRootError::Io {
        path: root.to_path_buf(),
        source,
    };
    match DirBuilder::new().mode(0o700).recursive(false).create(root) {
        Ok(()) => return Ok(()),
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            if let Some(parent) = root.parent() {
                DirBuilder::new()
                    .mode(0o755)
                    .recursive(true)
                    .create(parent)
                    .map_err(io)?;
            }
            match DirBuilder::new().mode(0o700).create(root) {
                Ok(()) => return Ok(()),
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {}
                Err(e) => return Err(io(e)),
            }
        }
        Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(io(e)),
    }
    check(root, current_uid())
}

/// Check an existing root for `uid`.
fn check(root: &Path, uid: u32) -> Result<(), IpcRootError> {
    let meta = std::fs::symlink_metadata(root).map_err(|source| IpcRootError::Io {
        path: root.to_path_buf(),
        source,
    })?;
    if !meta.file_type().is_dir() {
        return Err(IpcRootError::NotADirectory(root.to_path_buf()));
    }
    if meta.uid() != uid {
        return Err(IpcRootError::OwnedByOther {
            path: root.to_path_buf(),
            owner: meta.uid(),
            me: uid,
        });
    }
    let mode = meta.mode() & 0o7777;
    if mode & 0o022 != 0 {
        return Err(IpcRootError::WritableByOthers {
            path: root.to_path_buf(),
            mode,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::os::unix::fs::PermissionsExt;

    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("tbm-root-test-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let _ = std::fs::remove_file(&d);
        d
    }

    #[test]
    fn the_default_is_per_user() {
        assert_eq!(
            default_root(Some("/run/user/1000".into()), 1000),
            PathBuf::from("/run/user/1000/tbm")
        );
        assert_eq!(default_root(None, 1000), PathBuf::from("/tmp/tbm-ipc-1000"));
        assert_eq!(
            default_root(Some("relative".into()), 7),
            PathBuf::from("/tmp/tbm-ipc-7")
        );
    }

    #[test]
    fn a_new_root_is_made_owner_only() {
        let d = scratch("new").join("inner");
        ensure(&d).unwrap();
        let mode = std::fs::metadata(&d).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o700);
        ensure(&d).unwrap();
        let _ = std::fs::remove_dir_all(d.parent().unwrap());
    }

    #[test]
    fn a_root_others_may_write_is_refused() {
        let d = scratch("open");
        std::fs::create_dir(&d).unwrap();
        std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = ensure(&d).unwrap_err();
        assert!(
            matches!(e, IpcRootError::WritableByOthers { mode: 0o777, .. }),
            "{e}"
        );
        assert!(e.to_string().contains("chmod 700"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_file_or_a_link_in_its_place_is_refused() {
        let f = scratch("file");
        std::fs::write(&f, "x").unwrap();
        assert!(matches!(
            ensure(&f).unwrap_err(),
            IpcRootError::NotADirectory(_)
        ));
        let l = scratch("link");
        let target = scratch("target");
        std::fs::create_dir(&target).unwrap();
        std::os::unix::fs::symlink(&target, &l).unwrap();
        assert!(matches!(
            ensure(&l).unwrap_err(),
            IpcRootError::NotADirectory(_)
        ));
        let _ = std::fs::remove_file(&f);
        let _ = std::fs::remove_file(&l);
        let _ = std::fs::remove_dir_all(&target);
    }

    #[test]
    fn a_root_of_another_user_is_refused() {
        let d = scratch("other");
        std::fs::create_dir(&d).unwrap();
        std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o700)).unwrap();
        let me = current_uid();
        let e = check(&d, me.wrapping_add(1)).unwrap_err();
        assert!(
            matches!(e, IpcRootError::OwnedByOther { owner, .. } if owner == me),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&d);
    }
}
