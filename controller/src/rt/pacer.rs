//! Absolute deadlines (`next += period`), never "sleep 20 ms": late wake-ups do not drift the
//! schedule, and missed cycles are skipped and counted (tokio's `MissedTickBehavior::Skip`).

use std::time::Duration;

/// What a wake-up looked like.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wake {
    /// The deadline this wake-up was for.
    pub deadline: Duration,
    /// How late the wake-up was (now - deadline).
    pub lateness: Duration,
    /// Whole cycles skipped because the wake-up came more than a period late.
    pub missed: u32,
}

/// The schedule of a periodic loop.
#[derive(Debug, Clone)]
pub struct Pacer {
    period: Duration,
    next: Duration,
    /// Cycles skipped since the start.
    pub missed_total: u64,
    /// Wake-ups that came later than one period (overruns).
    pub overruns: u64,
}

impl Pacer {
    /// A schedule with its first deadline at `start`.
    pub fn new(period: Duration, start: Duration) -> Self {
        Self {
            period: period.max(Duration::from_micros(100)),
            next: start,
            missed_total: 0,
            overruns: 0,
        }
    }

    /// The period.
    pub fn period(&self) -> Duration {
        self.period
    }

    /// The deadline to sleep until.
    pub fn next_deadline(&self) -> Duration {
        self.next
    }

    /// Account for a wake-up at `now` (at or after the deadline) and schedule the next one.
    pub fn woke(&mut self, now: Duration) -> Wake {
        let deadline = self.next;
        let lateness = now.saturating_sub(deadline);
        let missed = (lateness.as_nanos() / self.period.as_nanos()) as u32;
        if missed > 0 {
            self.overruns += 1;
            self.missed_total += u64::from(missed);
        }
        self.next = deadline + self.period * (missed + 1);
        Wake {
            deadline,
            lateness,
            missed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: Duration = Duration::from_millis(20);

    #[test]
    fn on_time_wakeups_keep_the_grid() {
        let mut p = Pacer::new(P, Duration::ZERO);
        for k in 0..100u32 {
            let w = p.woke(P * k + Duration::from_micros(300));
            assert_eq!(w.deadline, P * k);
            assert_eq!(w.missed, 0);
        }
        assert_eq!(p.next_deadline(), P * 100, "no drift from late wake-ups");
        assert_eq!(p.overruns, 0);
    }

    #[test]
    fn a_stall_skips_and_counts_missed_cycles() {
        let mut p = Pacer::new(P, Duration::ZERO);
        p.woke(Duration::ZERO);
        let w = p.woke(P + P * 3 + Duration::from_millis(5)); // woke 3.25 periods late
        assert_eq!(w.missed, 3);
        assert_eq!(p.next_deadline(), P * 5, "back on the grid, no burst");
        assert_eq!((p.overruns, p.missed_total), (1, 3));
    }
}
