//! Do two logs of one bus agree frame for frame? A reference log (candump on the interface, which
//! sees every frame on the wire) against a node's own log (the controller's `bus.log`, which
//! covers only the node's lifetime and logs its own frames when it sends them).
//!
//! The node's log must appear in the reference as one span in which every frame is matched once,
//! and no frame of that span is missing from the node's log. Frames of different senders may be
//! interleaved differently in the two logs (a frame sent while another was already on its way in
//! is logged first by its sender), so a match may be displaced by at most `window` positions; the
//! order of equal frames is kept.

use super::LogEntry;

/// The outcome of [`compare`].
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Comparison {
    /// Frames of the node's log found in the reference.
    pub matched: usize,
    /// Frames in the node's log.
    pub log_frames: usize,
    /// The span of the reference that the node's log covers (`start..end`, indices).
    pub span: std::ops::Range<usize>,
    /// Indices into the node's log of frames not found in the reference.
    pub not_on_bus: Vec<usize>,
    /// Indices into the reference of frames inside the span that the node's log lacks.
    pub missed_by_log: Vec<usize>,
    /// The largest displacement of a match from the next unmatched reference frame.
    pub max_displacement: usize,
}

impl Comparison {
    /// Every frame of the node's log is on the bus, and nothing on the bus during its span is
    /// missing from it.
    pub fn agrees(&self) -> bool {
        self.log_frames > 0
            && self.matched == self.log_frames
            && self.not_on_bus.is_empty()
            && self.missed_by_log.is_empty()
    }
}

/// How many candidate starting points are tried before giving up (each costs one pass).
const MAX_STARTS: usize = 4096;

/// Align `log` (a node's own log) within `reference` (the whole bus); see the module doc.
pub fn compare(reference: &[LogEntry], log: &[LogEntry], window: usize) -> Comparison {
    let window = window.max(1);
    let Some(first) = log.first() else {
        return Comparison::default();
    };
    let mut best: Option<Comparison> = None;
    // A start is any reference frame equal to the log's first frame, nearest in time first (both
    // logs are stamped by one wall clock when they come from one machine).
    let mut starts: Vec<(std::time::Duration, usize)> = reference
        .iter()
        .enumerate()
        .filter(|(_, e)| e.frame == first.frame)
        .map(|(i, e)| (e.timestamp.abs_diff(first.timestamp), i))
        .collect();
    starts.sort_unstable();
    for &(_, start) in starts.iter().take(MAX_STARTS) {
        let c = align(reference, log, start, window);
        if c.agrees() {
            return c;
        }
        let better = best.as_ref().is_none_or(|b| {
            (c.matched, usize::MAX - c.missed_by_log.len())
                > (b.matched, usize::MAX - b.missed_by_log.len())
        });
        if better {
            best = Some(c);
        }
    }
    best.unwrap_or(Comparison {
        log_frames: log.len(),
        not_on_bus: (0..log.len()).collect(),
        ..Comparison::default()
    })
}

/// Greedy alignment from `start`: each log frame takes the first unused equal reference frame
/// from the lowest unsettled one to `window` past the furthest match. A reference frame falls out of reach (settled,
/// counted as missed if inside the span) once a match lies `window` or more beyond it.
fn align(reference: &[LogEntry], log: &[LogEntry], start: usize, window: usize) -> Comparison {
    let mut used = vec![false; reference.len()];
    let mut next = start; // lowest unsettled reference index
    let mut out = Comparison {
        log_frames: log.len(),
        ..Comparison::default()
    };
    let mut first_match: Option<usize> = None;
    let mut last_match = start;
    let mut frontier = start; // one past the furthest match
    for (i, entry) in log.iter().enumerate() {
        let end = (frontier + window).min(reference.len());
        let found = (next..end).find(|&j| !used[j] && reference[j].frame == entry.frame);
        match found {
            Some(j) => {
                used[j] = true;
                out.matched += 1;
                let displacement = (next..j).filter(|&k| !used[k]).count();
                out.max_displacement = out.max_displacement.max(displacement);
                first_match.get_or_insert(j);
                last_match = last_match.max(j);
                frontier = frontier.max(j + 1);
                while next < reference.len() && (used[next] || next + window <= j) {
                    next += 1;
                }
            }
            None => out.not_on_bus.push(i),
        }
        // A long run of misses means a wrong start: stop early.
        if out.not_on_bus.len() > window && out.matched < out.not_on_bus.len() {
            out.not_on_bus.extend(i + 1..log.len());
            break;
        }
    }
    let span_start = first_match.unwrap_or(start);
    out.span = span_start..(last_match + 1).max(span_start);
    out.missed_by_log = out.span.clone().filter(|&j| !used[j]).collect();
    out
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use super::*;
    use crate::frame::CanFrame;

    fn entry(id: u16, data: &[u8]) -> LogEntry {
        LogEntry {
            timestamp: Duration::ZERO,
            iface: "vcan0".into(),
            frame: CanFrame::std(id, data).unwrap(),
        }
    }

    /// A bus: SYNC, two TPDOs, one RPDO, repeated with a counter.
    fn bus(cycles: u8) -> Vec<LogEntry> {
        (0..cycles)
            .flat_map(|n| {
                [
                    entry(0x080, &[]),
                    entry(0x181, &[n]),
                    entry(0x183, &[n, 1]),
                    entry(0x201, &[n, 2]),
                ]
            })
            .collect()
    }

    #[test]
    fn a_window_of_the_bus_agrees() {
        let reference = bus(50);
        let log = reference[10..150].to_vec();
        let c = compare(&reference, &log, 4);
        assert!(c.agrees(), "{c:?}");
        assert_eq!(c.span, 10..150);
        assert_eq!(c.max_displacement, 0);
    }

    #[test]
    fn local_reordering_of_different_frames_is_tolerated_up_to_the_window() {
        let reference = bus(20);
        let mut log = reference[4..60].to_vec();
        log.swap(5, 6);
        log.swap(20, 22);
        let c = compare(&reference, &log, 4);
        assert!(c.agrees(), "{c:?}");
        assert_eq!(c.max_displacement, 2);
        let tight = compare(&reference, &log, 2);
        assert!(
            !tight.agrees(),
            "a displacement of 2 needs a window of 3: {tight:?}"
        );
    }

    #[test]
    fn a_frame_the_log_lacks_is_found() {
        let reference = bus(20);
        let mut log = reference[0..40].to_vec();
        let lost = log.remove(17);
        let c = compare(&reference, &log, 4);
        assert!(!c.agrees());
        assert_eq!(c.missed_by_log, vec![17]);
        assert_eq!(reference[17], lost);
    }

    #[test]
    fn a_frame_that_never_was_on_the_bus_is_found() {
        let reference = bus(20);
        let mut log = reference[0..40].to_vec();
        log.insert(9, entry(0x7ff, &[0xde, 0xad]));
        let c = compare(&reference, &log, 4);
        assert!(!c.agrees());
        assert_eq!(c.not_on_bus, vec![9]);
        assert!(c.missed_by_log.is_empty());
    }

    #[test]
    fn changed_data_is_a_disagreement() {
        let reference = bus(20);
        let mut log = reference[0..40].to_vec();
        log[30] = entry(0x181, &[99]);
        let c = compare(&reference, &log, 4);
        assert!(!c.agrees());
        assert_eq!(c.not_on_bus, vec![30]);
        assert_eq!(c.missed_by_log.len(), 1);
    }

    #[test]
    fn empty_and_unrelated_logs_do_not_agree() {
        let reference = bus(5);
        assert!(!compare(&reference, &[], 4).agrees());
        let other = vec![entry(0x555, &[1]); 3];
        let c = compare(&reference, &other, 4);
        assert!(!c.agrees());
        assert_eq!(c.not_on_bus.len(), 3);
    }
}
