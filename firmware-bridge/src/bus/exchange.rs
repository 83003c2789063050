//! A two-party frame exchange for measuring a transport: one-way latency at a fixed rate, then a
//! flood at full speed checked for loss and order. Used by `tbm bench bus` and the two-process
//! tests; the roles run in separate processes, so the clock is the shared wall clock
//! (`CLOCK_REALTIME`), read here at the edge.

use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use super::{Bus, BusError, BusEvent};
use crate::frame::CanFrame;

/// COB-ID of latency probes (8 bytes: send time in ns since the epoch, little endian).
pub const PROBE_ID: u16 = 0x100;
/// COB-ID of flood frames (bytes 0..4: sequence number from 0, little endian).
pub const FLOOD_ID: u16 = 0x200;
/// COB-ID that ends a phase (byte 0: 1 = end of probes, 2 = end of flood).
pub const END_ID: u16 = 0x7F0;

/// What the receiving side measured.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExchangeReport {
    /// One-way latencies of the probes, in microseconds, sorted.
    pub latencies_us: Vec<f64>,
    /// Flood frames received.
    pub flood_received: u64,
    /// Flood frames expected (the sender's count, from the end marker).
    pub flood_expected: u64,
    /// Flood frames that arrived out of order.
    pub flood_reordered: u64,
    /// Frames the transport reported as dropped.
    pub dropped: u64,
    /// From first to last flood frame received.
    pub flood_duration_s: f64,
}

impl ExchangeReport {
    /// The q-quantile (0..=1) of the latencies, in microseconds.
    pub fn latency_quantile_us(&self, q: f64) -> Option<f64> {
        if self.latencies_us.is_empty() {
            return None;
        }
        let idx = ((self.latencies_us.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize;
        self.latencies_us.get(idx).copied()
    }

    /// Received flood frames per second.
    pub fn flood_rate_hz(&self) -> f64 {
        if self.flood_duration_s > 0.0 {
            self.flood_received as f64 / self.flood_duration_s
        } else {
            0.0
        }
    }
}

fn epoch_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

fn frame(id: u16, data: &[u8]) -> CanFrame {
    // The ids and lengths here are constants within range.
    CanFrame::std(id, data).unwrap_or_else(|_| unreachable!("constant frame"))
}

/// Send `probes` latency probes at `rate_hz` (absolute deadlines), then `flood` frames back to
/// back, each phase closed by an end marker.
pub fn run_sender(
    bus: &mut dyn Bus,
    probes: u32,
    rate_hz: f64,
    flood: u32,
) -> Result<(), BusError> {
    let period = Duration::from_secs_f64(1.0 / rate_hz.max(1.0));
    let start = Instant::now();
    for i in 0..probes {
        let deadline = start + period * i;
        let now = Instant::now();
        if deadline > now {
            std::thread::sleep(deadline - now);
        }
        bus.send(&frame(PROBE_ID, &epoch_ns().to_le_bytes()))?;
    }
    bus.send(&frame(END_ID, &[1]))?;
    for seq in 0..flood {
        bus.send(&frame(FLOOD_ID, &seq.to_le_bytes()))?;
    }
    let mut end = [2u8, 0, 0, 0, 0];
    end[1..].copy_from_slice(&flood.to_le_bytes());
    bus.send(&frame(END_ID, &end))?;
    Ok(())
}

/// Receive until the flood's end marker (or `idle_timeout` without frames).
pub fn run_receiver(bus: &mut dyn Bus, idle_timeout: Duration) -> Result<ExchangeReport, BusError> {
    let mut r = ExchangeReport::default();
    let mut next_seq: u64 = 0;
    let mut first: Option<Instant> = None;
    let mut last = Instant::now();
    while let Some(ev) = bus.recv(idle_timeout)? {
        let f = match ev {
            BusEvent::Frame(f) => f,
            BusEvent::Overflow { dropped } => {
                r.dropped += dropped;
                continue;
            }
            BusEvent::Error(..) => continue,
        };
        match (f.std_id(), f.payload()) {
            (Some(PROBE_ID), p) if p.len() == 8 => {
                let mut b = [0u8; 8];
                b.copy_from_slice(p);
                let sent = u64::from_le_bytes(b);
                let lat = epoch_ns().saturating_sub(sent) as f64 / 1000.0;
                r.latencies_us.push(lat);
            }
            (Some(FLOOD_ID), p) if p.len() == 4 => {
                let now = Instant::now();
                first.get_or_insert(now);
                last = now;
                let seq = u64::from(u32::from_le_bytes([p[0], p[1], p[2], p[3]]));
                // A gap is a loss (counted by the transport); going backwards is a reordering.
                if seq < next_seq {
                    r.flood_reordered += 1;
                }
                next_seq = next_seq.max(seq + 1);
                r.flood_received += 1;
            }
            (Some(END_ID), [2, a, b, c, d]) => {
                r.flood_expected = u64::from(u32::from_le_bytes([*a, *b, *c, *d]));
                break;
            }
            _ => {}
        }
    }
    if let Some(f) = first {
        r.flood_duration_s = last.duration_since(f).as_secs_f64();
    }
    r.latencies_us.sort_by(f64::total_cmp);
    r.dropped = r.dropped.max(bus.stats().dropped);
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bus::{AttachOptions, inproc::InProcHub};

    #[test]
    fn exchange_over_inproc_is_complete_and_ordered() {
        let hub = InProcHub::new();
        let mut rx = hub.attach(&AttachOptions {
            queue_len: 20_000,
            ..Default::default()
        });
        let mut tx = hub.attach(&AttachOptions::default());
        run_sender(&mut tx, 10, 1000.0, 10_000).unwrap();
        let r = run_receiver(&mut rx, Duration::from_secs(5)).unwrap();
        assert_eq!(r.latencies_us.len(), 10);
        assert_eq!(
            (
                r.flood_received,
                r.flood_expected,
                r.flood_reordered,
                r.dropped
            ),
            (10_000, 10_000, 0, 0)
        );
        assert!(r.latency_quantile_us(0.5).is_some());
    }
}
