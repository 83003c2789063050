//! The loop's clock: `CLOCK_MONOTONIC` as time since the clock was made, and sleeps until an
//! absolute deadline on it (`clock_nanosleep` with `TIMER_ABSTIME`), so that a wake-up that comes
//! late never shifts the next one.

use std::time::Duration;

/// `CLOCK_MONOTONIC`, from when the clock was made.
#[derive(Debug, Clone, Copy)]
pub struct MonotonicClock {
    /// The clock's zero, as `CLOCK_MONOTONIC` reads it.
    epoch: Duration,
}

/// `CLOCK_MONOTONIC` now.
fn monotonic() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec to write; CLOCK_MONOTONIC exists on every Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

impl MonotonicClock {
    /// A clock whose zero is now.
    pub fn new() -> Self {
        Self { epoch: monotonic() }
    }

    /// The time since the clock's zero.
    pub fn now(&self) -> Duration {
        monotonic().saturating_sub(self.epoch)
    }

    /// Sleep until the clock reads `at` (at once when it has passed); a signal does not cut the
    /// sleep short.
    pub fn sleep_until(&self, at: Duration) {
        let abs = self.epoch + at;
        let ts = libc::timespec {
            tv_sec: abs.as_secs() as libc::time_t,
            tv_nsec: abs.subsec_nanos() as libc::c_long,
        };
        loop {
            // SAFETY: `ts` is a valid timespec; no remaining time is asked for (absolute).
            let rc = unsafe {
                libc::clock_nanosleep(
                    libc::CLOCK_MONOTONIC,
                    libc::TIMER_ABSTIME,
                    &ts,
                    std::ptr::null_mut(),
                )
            };
            // clock_nanosleep returns the error number itself; EINTR: sleep on to the same
            // deadline. Nothing else can fail with a valid clock and timespec.
            if rc != libc::EINTR {
                debug_assert_eq!(rc, 0, "clock_nanosleep failed");
                return;
            }
        }
    }
}

impl Default for MonotonicClock {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sleeps_until_the_absolute_deadline() {
        let c = MonotonicClock::new();
        let at = c.now() + Duration::from_millis(30);
        c.sleep_until(at);
        let woke = c.now();
        assert!(woke >= at, "woke at {woke:?}, before {at:?}");
        // A deadline that has passed returns at once.
        c.sleep_until(Duration::ZERO);
    }
}
