//! A periodic deadline that keeps absolute time (`next += period`) and skips missed ticks,
//! counting them (tokio's `MissedTickBehavior::Skip`).

use std::time::Duration;

/// A periodic timer driven by the caller's `now`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Interval {
    period: Duration,
    next: Option<Duration>,
    missed: u64,
}

impl Interval {
    /// A stopped timer with this period (a zero period never fires).
    pub fn new(period: Duration) -> Self {
        Self {
            period,
            next: None,
            missed: 0,
        }
    }

    /// The period.
    pub fn period(&self) -> Duration {
        self.period
    }

    /// Start (or restart): the first tick is due at `now`.
    pub fn start(&mut self, now: Duration) {
        if !self.period.is_zero() {
            self.next = Some(now);
        }
    }

    /// Stop; no more ticks until [`start`](Self::start).
    pub fn stop(&mut self) {
        self.next = None;
    }

    /// Whether it is running.
    pub fn is_running(&self) -> bool {
        self.next.is_some()
    }

    /// When the next tick is due.
    pub fn poll_timeout(&self) -> Option<Duration> {
        self.next
    }

    /// Ticks skipped so far because the caller came late.
    pub fn missed(&self) -> u64 {
        self.missed
    }

    /// If a tick is due at `now`: `Some(missed)`, the number of whole periods skipped before it.
    pub fn tick(&mut self, now: Duration) -> Option<u64> {
        let next = self.next?;
        if now < next {
            return None;
        }
        let late = (now - next).as_nanos() / self.period.as_nanos().max(1);
        let late = u64::try_from(late).unwrap_or(u64::MAX);
        let steps = u32::try_from(late.saturating_add(1)).unwrap_or(u32::MAX);
        self.next = self
            .period
            .checked_mul(steps)
            .and_then(|d| next.checked_add(d));
        self.missed = self.missed.saturating_add(late);
        Some(late)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn absolute_deadlines_and_skip() {
        let mut i = Interval::new(20 * MS);
        assert_eq!(i.tick(Duration::ZERO), None);
        i.start(5 * MS);
        assert_eq!(i.poll_timeout(), Some(5 * MS));
        assert_eq!(i.tick(4 * MS), None);
        assert_eq!(i.tick(5 * MS), Some(0));
        assert_eq!(i.poll_timeout(), Some(25 * MS));
        // 3 ms late: no drift, the next deadline stays on the grid.
        assert_eq!(i.tick(28 * MS), Some(0));
        assert_eq!(i.poll_timeout(), Some(45 * MS));
        // A stall of 2.5 periods: two ticks skipped and counted, back on the grid.
        assert_eq!(i.tick(95 * MS), Some(2));
        assert_eq!(i.poll_timeout(), Some(105 * MS));
        assert_eq!(i.missed(), 2);
        i.stop();
        assert_eq!(i.tick(200 * MS), None);
    }

    #[test]
    fn zero_period_never_fires() {
        let mut i = Interval::new(Duration::ZERO);
        i.start(MS);
        assert_eq!(i.poll_timeout(), None);
        assert_eq!(i.tick(10 * MS), None);
    }
}
