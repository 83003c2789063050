//! The reference for `tbm bench loop`: rt-tests' `cyclictest` at the loop's period and priority,
//! run in the same invocation, its wake-up latency histogram read back.

use std::process::Command;

/// Histogram buckets (1 us each) cyclictest keeps: one period; later wake-ups are overflows.
const HISTOGRAM_US: u32 = 20_000;

/// Wake-up latencies of one cyclictest run.
#[derive(Debug, Clone, PartialEq)]
pub struct Latencies {
    /// Wake-ups measured.
    pub samples: u64,
    /// Median, us.
    pub p50_us: f64,
    /// 99th percentile, us.
    pub p99_us: f64,
    /// Largest, us.
    pub max_us: f64,
}

/// Why there is no reference.
#[derive(Debug, thiserror::Error)]
pub enum CyclictestError {
    /// Not installed.
    #[error("cyclictest is not installed (Debian: apt-get install rt-tests)")]
    Missing,
    /// It ran and failed.
    #[error("cyclictest failed: {0}")]
    Failed(String),
    /// Its output was not understood.
    #[error("cyclictest printed no histogram")]
    NoHistogram,
}

/// Read cyclictest's `-h` output (`LATENCY_US COUNT` lines, `# Max Latencies: N`,
/// `# Histogram Overflows: N`) into its quantiles; overflows count as the maximum.
pub fn parse(text: &str) -> Option<Latencies> {
    let mut buckets: Vec<(u32, u64)> = Vec::new();
    let mut max_us = None;
    let mut overflows = 0u64;
    for line in text.lines() {
        if let Some(v) = line.strip_prefix("# Max Latencies:") {
            max_us = v
                .split_whitespace()
                .next()
                .and_then(|v| v.parse::<u32>().ok());
        } else if let Some(v) = line.strip_prefix("# Histogram Overflows:") {
            overflows = v
                .split_whitespace()
                .next()
                .and_then(|v| v.parse().ok())
                .unwrap_or(0);
        } else if !line.starts_with('#') {
            let mut f = line.split_whitespace();
            if let (Some(us), Some(n), None) = (f.next(), f.next(), f.next())
                && let (Ok(us), Ok(n)) = (us.parse::<u32>(), n.parse::<u64>())
            {
                buckets.push((us, n));
            }
        }
    }
    let max_us = f64::from(max_us?);
    let in_range: u64 = buckets.iter().map(|b| b.1).sum();
    let samples = in_range + overflows;
    if samples == 0 {
        return None;
    }
    let quantile = |p: f64| {
        let rank = ((samples - 1) as f64 * p).round() as u64;
        let mut seen = 0;
        for &(us, n) in &buckets {
            seen += n;
            if seen > rank {
                return f64::from(us);
            }
        }
        max_us
    };
    Some(Latencies {
        samples,
        p50_us: quantile(0.5),
        p99_us: quantile(0.99),
        max_us,
    })
}

/// Run cyclictest for `cycles` wake-ups at 20 ms (clock_nanosleep on absolute deadlines, as the
/// loop waits), at SCHED_FIFO `priority` when given (the loop's, where it got one).
pub fn run(cycles: u64, priority: Option<u8>) -> Result<Latencies, CyclictestError> {
    let mut c = Command::new("cyclictest");
    c.args(["-q", "-i", "20000", "-h"])
        .arg(HISTOGRAM_US.to_string())
        .arg("-l")
        .arg(cycles.to_string());
    if let Some(p) = priority {
        c.args(["-p", &p.to_string()]);
    }
    let out = c.output().map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => CyclictestError::Missing,
        _ => CyclictestError::Failed(e.to_string()),
    })?;
    if !out.status.success() {
        return Err(CyclictestError::Failed(
            String::from_utf8_lossy(&out.stderr).trim().to_string(),
        ));
    }
    parse(&String::from_utf8_lossy(&out.stdout)).ok_or(CyclictestError::NoHistogram)
}

#[cfg(test)]
mod tests {
    use super::*;

    const OUT: &str = "# /dev/cpu_dma_latency set to 0us
# Histogram
000000 000000
000010 000050
000011 000040
000030 000009
# Total: 000000100
# Min Latencies: 00010
# Avg Latencies: 00012
# Max Latencies: 00090
# Histogram Overflows: 00001
# Histogram Overflow at cycle number:
# Thread 0: 00042
";

    #[test]
    fn quantiles_come_from_the_histogram_and_overflows_count_as_the_maximum() {
        let l = parse(OUT).unwrap();
        assert_eq!(l.samples, 100);
        assert_eq!(l.p50_us, 11.0);
        assert_eq!(
            l.p99_us, 30.0,
            "the 99th of 100 samples; the 100th is the overflow"
        );
        assert_eq!(l.max_us, 90.0);
    }

    #[test]
    fn no_histogram_is_none() {
        assert_eq!(parse("cyclictest: invalid option\n"), None);
    }
}
