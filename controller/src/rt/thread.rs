//! The real-time thread: SCHED_FIFO and locked memory when the system permits, and one plain log
//! line saying what was obtained.

use std::thread::{self, JoinHandle};

/// The SCHED_FIFO priority the real-time loop (and the benches that stand for it) asks for.
pub const LOOP_PRIORITY: i32 = 80;

/// What the thread got from the system.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RtSetup {
    /// SCHED_FIFO at this priority, if granted.
    pub fifo_priority: Option<i32>,
    /// `mlockall` succeeded.
    pub memory_locked: bool,
}

impl RtSetup {
    /// The operator-facing sentence.
    pub fn describe(&self) -> String {
        let sched = match self.fifo_priority {
            Some(p) => format!("SCHED_FIFO priority {p}"),
            None => "normal scheduling (SCHED_FIFO not permitted here)".into(),
        };
        let mem = if self.memory_locked {
            "memory locked"
        } else {
            "memory not locked (mlockall not permitted)"
        };
        format!("real-time loop: {sched}, {mem}")
    }
}

/// Ask for SCHED_FIFO `priority` for the calling thread and lock all memory.
fn make_realtime(priority: i32) -> RtSetup {
    // SAFETY: plain syscalls on the calling thread with a valid, initialised sched_param.
    let fifo = unsafe {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) == 0
    };
    // SAFETY: mlockall has no memory-safety preconditions.
    // MCL_CURRENT only: with MCL_FUTURE every later mapping is populated and pinned at once,
    // and the shared-memory bus maps large, sparse segments per peer (tens of MB each).
    let locked = unsafe { libc::mlockall(libc::MCL_CURRENT) == 0 };
    RtSetup {
        fifo_priority: fifo.then_some(priority),
        memory_locked: locked,
    }
}

/// Start `body` on a thread named `name`, made real-time first where permitted; `body` gets what
/// was obtained (and `realtime = false` skips asking, for lock-step runs).
pub fn spawn_rt<T: Send + 'static>(
    name: &str,
    realtime: bool,
    priority: i32,
    body: impl FnOnce(RtSetup) -> T + Send + 'static,
) -> std::io::Result<JoinHandle<T>> {
    let name_for_log = name.to_string();
    thread::Builder::new().name(name.into()).spawn(move || {
        let setup = if realtime {
            make_realtime(priority)
        } else {
            RtSetup {
                fifo_priority: None,
                memory_locked: false,
            }
        };
        tracing::debug!(thread = name_for_log, "{}", setup.describe());
        body(setup)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_setup_is_reported_either_way() {
        let setup = spawn_rt("rt-test", false, 50, |s| s)
            .unwrap()
            .join()
            .unwrap();
        assert!(setup.describe().contains("normal scheduling"));
    }
}
