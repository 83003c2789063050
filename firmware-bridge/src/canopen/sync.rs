//! SYNC producer (CiA 301 §7.2.5): an empty frame, or one with a counter, on COB-ID 0x080 every
//! communication cycle period (object 0x1006).

use std::time::Duration;

use super::interval::Interval;
use super::node_id::{COB_SYNC, std_frame};
use crate::frame::CanFrame;

/// Default SYNC period: one 50 Hz sample (DESIGN.md, "One 20 ms cycle").
pub const DEFAULT_SYNC_PERIOD: Duration = Duration::from_millis(20);

/// SYNC producer settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SyncConfig {
    /// Communication cycle period (object 0x1006).
    pub period: Duration,
    /// Synchronous counter overflow value (object 0x1019), 2..=240; `None`: no counter byte.
    pub counter_overflow: Option<u8>,
}

impl Default for SyncConfig {
    fn default() -> Self {
        Self {
            period: DEFAULT_SYNC_PERIOD,
            counter_overflow: None,
        }
    }
}

/// One SYNC that went out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SyncTick {
    /// The frame to send.
    pub frame: CanFrame,
    /// The counter it carries, if any.
    pub counter: Option<u8>,
    /// Periods skipped before it because the caller came late.
    pub missed: u64,
}

/// Produces SYNC frames at absolute deadlines; skips (and counts) missed periods.
#[derive(Debug, Clone)]
pub struct SyncProducer {
    interval: Interval,
    overflow: Option<u8>,
    counter: u8,
}

impl SyncProducer {
    /// A stopped producer. A counter overflow outside 2..=240 is clamped into it.
    pub fn new(config: SyncConfig) -> Self {
        Self {
            interval: Interval::new(config.period),
            overflow: config.counter_overflow.map(|o| o.clamp(2, 240)),
            counter: 1,
        }
    }

    /// Start: the first SYNC is due at `now`; the counter restarts at 1 (CiA 301 §7.2.5.2.1).
    pub fn start(&mut self, now: Duration) {
        self.counter = 1;
        self.interval.start(now);
    }

    /// Stop producing.
    pub fn stop(&mut self) {
        self.interval.stop();
    }

    /// When the next SYNC is due.
    pub fn poll_timeout(&self) -> Option<Duration> {
        self.interval.poll_timeout()
    }

    /// Total periods skipped so far.
    pub fn missed(&self) -> u64 {
        self.interval.missed()
    }

    /// The SYNC due at `now`, if one is.
    pub fn handle_timeout(&mut self, now: Duration) -> Option<SyncTick> {
        let missed = self.interval.tick(now)?;
        let counter = self.overflow.map(|overflow| {
            let c = self.counter;
            self.counter = if c >= overflow { 1 } else { c + 1 };
            c
        });
        let frame = match counter {
            Some(c) => std_frame(COB_SYNC, &[c]),
            None => std_frame(COB_SYNC, &[]),
        };
        Some(SyncTick {
            frame,
            counter,
            missed,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn sync_every_period_with_counter() {
        let mut p = SyncProducer::new(SyncConfig {
            period: 20 * MS,
            counter_overflow: Some(3),
        });
        assert_eq!(p.poll_timeout(), None);
        p.start(100 * MS);
        let mut counters = vec![];
        let mut now = 100 * MS;
        for _ in 0..5 {
            assert_eq!(p.poll_timeout(), Some(now));
            let t = p.handle_timeout(now).unwrap();
            assert_eq!(t.frame.std_id(), Some(0x080));
            assert_eq!(t.frame.payload().len(), 1);
            counters.push(t.counter.unwrap());
            assert!(p.handle_timeout(now).is_none());
            now += 20 * MS;
        }
        assert_eq!(counters, [1, 2, 3, 1, 2]);
    }

    #[test]
    fn sync_without_counter_is_empty() {
        let mut p = SyncProducer::new(SyncConfig::default());
        p.start(Duration::ZERO);
        let t = p.handle_timeout(Duration::ZERO).unwrap();
        assert_eq!(t.frame.to_string(), "080#");
        assert_eq!(p.poll_timeout(), Some(DEFAULT_SYNC_PERIOD));
        let t = p.handle_timeout(DEFAULT_SYNC_PERIOD * 3).unwrap();
        assert_eq!(t.missed, 2);
        assert_eq!(p.missed(), 2);
    }
}
