//! How the writer thread tells the loop that recording failed, without locks.

use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};

/// Why the recorder stopped writing: the supervisor's own word for it, so that it trips on it.
pub use safety::RecorderFault;

/// Shared between the loop (reads) and the writer thread (writes).
#[derive(Debug, Default)]
pub struct RecorderHealth {
    fault: AtomicU8,
    rows_written: AtomicU64,
    frames_written: AtomicU64,
}

impl RecorderHealth {
    /// The first fault, if any.
    pub fn fault(&self) -> Option<RecorderFault> {
        match self.fault.load(Ordering::Acquire) {
            1 => Some(RecorderFault::DiskFull),
            2 => Some(RecorderFault::WriteFailed),
            _ => None,
        }
    }

    pub(super) fn set_fault(&self, f: RecorderFault) {
        let code = match f {
            RecorderFault::DiskFull => 1,
            RecorderFault::WriteFailed => 2,
        };
        let _ = self
            .fault
            .compare_exchange(0, code, Ordering::AcqRel, Ordering::Acquire);
    }

    /// Rows handed to the kernel so far.
    pub fn rows_written(&self) -> u64 {
        self.rows_written.load(Ordering::Relaxed)
    }

    /// Bus frames handed to the kernel so far.
    pub fn frames_written(&self) -> u64 {
        self.frames_written.load(Ordering::Relaxed)
    }

    pub(super) fn add_rows(&self, n: u64) {
        self.rows_written.fetch_add(n, Ordering::Relaxed);
    }

    pub(super) fn add_frames(&self, n: u64) {
        self.frames_written.fetch_add(n, Ordering::Relaxed);
    }
}
