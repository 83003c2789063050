//! The bounded receive queue every transport uses: full means the oldest frame is dropped and
//! counted, never that a sender waits.

use std::collections::VecDeque;

use super::BusEvent;
use crate::frame::CanFrame;

/// A fixed-capacity FIFO of received frames that drops its oldest entry when full.
#[derive(Debug)]
pub(crate) struct RecvQueue {
    frames: VecDeque<CanFrame>,
    capacity: usize,
    /// Dropped since the last `Overflow` report.
    unreported: u64,
    /// Dropped since creation.
    pub(crate) dropped_total: u64,
}

impl RecvQueue {
    pub(crate) fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            frames: VecDeque::with_capacity(capacity),
            capacity,
            unreported: 0,
            dropped_total: 0,
        }
    }

    /// Append a frame, dropping the oldest when full.
    pub(crate) fn push(&mut self, frame: CanFrame) {
        if self.frames.len() == self.capacity {
            self.frames.pop_front();
            self.note_dropped(1);
        }
        self.frames.push_back(frame);
    }

    /// Count frames lost before they reached this queue (e.g. in shared memory).
    pub(crate) fn note_dropped(&mut self, n: u64) {
        self.unreported += n;
        self.dropped_total += n;
    }

    /// The next event: an overflow report first (so the gap is seen where it happened), then frames.
    pub(crate) fn pop(&mut self) -> Option<BusEvent> {
        if self.unreported > 0 {
            let dropped = std::mem::take(&mut self.unreported);
            return Some(BusEvent::Overflow { dropped });
        }
        self.frames.pop_front().map(super::classify)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_queue_drops_oldest_and_reports_once() {
        let mut q = RecvQueue::new(2);
        for i in 0..5u8 {
            q.push(CanFrame::std(0x100, &[i]).unwrap());
        }
        assert_eq!(q.pop(), Some(BusEvent::Overflow { dropped: 3 }));
        assert_eq!(
            q.pop(),
            Some(BusEvent::Frame(CanFrame::std(0x100, &[3]).unwrap()))
        );
        assert_eq!(
            q.pop(),
            Some(BusEvent::Frame(CanFrame::std(0x100, &[4]).unwrap()))
        );
        assert_eq!(q.pop(), None);
        assert_eq!(q.dropped_total, 3);
    }
}
