//! The session token: proof that a command comes from the operator's session.

use std::{
    fs::{self, OpenOptions},
    io::{Read, Write},
    os::unix::fs::OpenOptionsExt,
    path::PathBuf,
};

use firmware_bridge::bus::ipc_root;

use crate::Instance;

/// A random 128-bit token.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct SessionToken(pub u128);

impl std::fmt::Debug for SessionToken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SessionToken(..)")
    }
}

/// The token file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum TokenError {
    /// I/O on the token file.
    #[error("session token {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The IPC root is not this user's own.
    #[error(transparent)]
    Root(#[from] ipc_root::IpcRootError),
    /// The file does not hold a token.
    #[error("session token {0}: not a token (is another tbm running? start the UI from it)")]
    Malformed(PathBuf),
}

fn path(instance: &Instance) -> Result<PathBuf, TokenError> {
    Ok(instance.file("token")?)
}

impl SessionToken {
    /// A fresh token from the kernel's random source, written to the instance's token file
    /// (mode 0600, replacing an old one).
    pub fn create(instance: &Instance) -> Result<Self, TokenError> {
        let p = path(instance)?;
        let io = |source| TokenError::Io {
            path: p.clone(),
            source,
        };
        let mut raw = [0u8; 16];
        fs::File::open("/dev/urandom")
            .and_then(|mut f| f.read_exact(&mut raw))
            .map_err(io)?;
        let token = u128::from_le_bytes(raw);
        let _ = fs::remove_file(&p);
        let mut f = OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(&p)
            .map_err(io)?;
        writeln!(f, "{token:032x}").map_err(io)?;
        Ok(Self(token))
    }

    /// Read the instance's token (what a UI started by the operator does).
    pub fn read(instance: &Instance) -> Result<Self, TokenError> {
        let p = path(instance)?;
        let text = fs::read_to_string(&p).map_err(|source| TokenError::Io {
            path: p.clone(),
            source,
        })?;
        u128::from_str_radix(text.trim(), 16)
            .map(Self)
            .map_err(|_| TokenError::Malformed(p))
    }
}
