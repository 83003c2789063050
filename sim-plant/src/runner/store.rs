//! The emulated nodes' non-volatile memory on disk: one file per node, `<name>.json` in the
//! plant's store folder (`tbm-sim --store DIR`), so that what a node stored (0x1010) survives
//! the plant's restarts as it survives a drive's power-off.

use std::io;
use std::path::{Path, PathBuf};

use crate::nodes::SimMachine;
use crate::nodes::node::StoredParameter;

/// The store folder.
#[derive(Debug, Clone)]
pub struct ParameterFiles {
    dir: PathBuf,
}

impl ParameterFiles {
    /// The store in `dir` (created when missing).
    pub fn open(dir: &Path) -> io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(Self {
            dir: dir.to_path_buf(),
        })
    }

    fn path(&self, node: &str) -> PathBuf {
        self.dir.join(format!("{node}.json"))
    }

    /// Give each node of `machine` what its file holds (before the machine boots); returns the
    /// nodes that had one. A file that cannot be read is an error, not a node with defaults.
    pub fn load_into(&self, machine: &mut SimMachine, nodes: &[&str]) -> io::Result<Vec<String>> {
        let mut loaded = Vec::new();
        for name in nodes {
            let path = self.path(name);
            let text = match std::fs::read_to_string(&path) {
                Ok(t) => t,
                Err(e) if e.kind() == io::ErrorKind::NotFound => continue,
                Err(e) => return Err(e),
            };
            let stored: Vec<StoredParameter> = serde_json::from_str(&text).map_err(|e| {
                io::Error::new(
                    io::ErrorKind::InvalidData,
                    format!("{}: {e}", path.display()),
                )
            })?;
            if machine.set_stored(name, stored) {
                loaded.push(name.to_string());
            }
        }
        Ok(loaded)
    }

    /// Write what `node` stored, replacing its file atomically (an empty store removes it).
    pub fn save(&self, node: &str, stored: &[StoredParameter]) -> io::Result<()> {
        let path = self.path(node);
        if stored.is_empty() {
            return match std::fs::remove_file(&path) {
                Err(e) if e.kind() != io::ErrorKind::NotFound => Err(e),
                _ => Ok(()),
            };
        }
        let tmp = self.dir.join(format!(".{node}.json.tmp"));
        let text = serde_json::to_string_pretty(stored).map_err(io::Error::other)?;
        std::fs::write(&tmp, text)?;
        std::fs::File::open(&tmp)?.sync_all()?;
        std::fs::rename(&tmp, &path)
    }
}
