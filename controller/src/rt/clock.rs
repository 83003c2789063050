//! Clocks the loop is handed: the machine's monotonic clock, or a manual one that lock-step
//! simulation advances.

use std::{
    sync::{
        Arc,
        atomic::{AtomicU64, Ordering},
    },
    time::{Duration, Instant},
};

/// A source of `now`, as time since the clock's own epoch.
pub trait Clock: Send {
    /// The current time.
    fn now(&self) -> Duration;
}

/// CLOCK_MONOTONIC, from when the clock was made.
#[derive(Debug, Clone, Copy)]
pub struct MonotonicClock {
    epoch: Instant,
}

impl MonotonicClock {
    /// A clock whose zero is now.
    pub fn new() -> Self {
        Self {
            epoch: Instant::now(),
        }
    }

    /// The instant a `now` of this clock stands for.
    pub fn instant(&self, at: Duration) -> Instant {
        self.epoch + at
    }
}

impl Default for MonotonicClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for MonotonicClock {
    fn now(&self) -> Duration {
        self.epoch.elapsed()
    }
}

/// A clock that moves only when told; every clone sees the same time.
#[derive(Debug, Clone, Default)]
pub struct ManualClock {
    ns: Arc<AtomicU64>,
}

impl ManualClock {
    /// A clock at zero.
    pub fn new() -> Self {
        Self::default()
    }

    /// Move forward by `d`.
    pub fn advance(&self, d: Duration) {
        self.ns.fetch_add(d.as_nanos() as u64, Ordering::AcqRel);
    }

    /// Set to `t` (never backwards).
    pub fn set(&self, t: Duration) {
        self.ns.fetch_max(t.as_nanos() as u64, Ordering::AcqRel);
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Duration {
        Duration::from_nanos(self.ns.load(Ordering::Acquire))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manual_clock_is_shared_and_monotonic() {
        let c = ManualClock::new();
        let d = c.clone();
        c.advance(Duration::from_millis(20));
        assert_eq!(d.now(), Duration::from_millis(20));
        d.set(Duration::from_millis(10));
        assert_eq!(c.now(), Duration::from_millis(20), "never backwards");
    }
}
