//! Marker data from the motion-capture system (sect. 2.3.5): a CSV with its own clock, aligned
//! to the trial by the sync pulse that the machine emits at the start of every measurement.
//!
//! Columns by name: `t_s` (the motion-capture clock, s), `sync` (the recorded pulse input; high
//! is `>= 0.5`), `l45_x_m`, `l45_y_m` (the L4/5 joint centre in the machine's table plane, A at
//! the origin, m: the motion-capture processing estimates it from the SIPS and L5 markers as in
//! sect. 2.3.3). Further columns are ignored. Pure: [`read_markers`] takes any reader.
//!
//! Alignment: the first rising edge of `sync` in the marker file is the trial's sync-pulse time
//! (`events.jsonl`, the same clock as `samples.csv`); marker values are interpolated linearly at
//! each sample's time, NaN outside the marker recording.

use std::io::Read;

/// Marker samples.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Markers {
    /// Motion-capture clock, s (strictly increasing).
    pub t_s: Vec<f64>,
    /// Sync input.
    pub sync: Vec<f64>,
    /// L4/5 joint centre, x, m.
    pub l45_x_m: Vec<f64>,
    /// L4/5 joint centre, y, m.
    pub l45_y_m: Vec<f64>,
}

/// Why a marker file cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MarkerError {
    /// Not readable or not UTF-8.
    #[error("cannot read the marker file: {0}")]
    Read(String),
    /// A required column is missing.
    #[error("the marker file has no column {0:?}")]
    MissingColumn(&'static str),
    /// A row is malformed.
    #[error("marker file line {line}: {reason}")]
    BadRow {
        /// 1-based line.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// Time does not increase.
    #[error("marker file line {line}: t_s does not increase")]
    TimeNotIncreasing {
        /// 1-based line.
        line: usize,
    },
    /// No rising edge of the sync input.
    #[error("the marker file has no rising edge of the sync pulse (sync is {0})")]
    NoSyncEdge(&'static str),
}

/// Marker columns required.
pub const MARKER_COLUMNS: [&str; 4] = ["t_s", "sync", "l45_x_m", "l45_y_m"];

/// Parse a marker CSV.
pub fn read_markers<R: Read>(reader: R) -> Result<Markers, MarkerError> {
    let mut rdr = csv::ReaderBuilder::new().flexible(true).from_reader(reader);
    let header = rdr
        .headers()
        .map_err(|e| MarkerError::Read(e.to_string()))?
        .clone();
    let mut idx = [0usize; 4];
    for (k, name) in MARKER_COLUMNS.iter().enumerate() {
        idx[k] = header
            .iter()
            .position(|h| h.trim() == *name)
            .ok_or(MarkerError::MissingColumn(name))?;
    }
    let mut m = Markers::default();
    for (row, rec) in rdr.records().enumerate() {
        let line = row + 2;
        let rec = rec.map_err(|e| MarkerError::BadRow {
            line,
            reason: e.to_string(),
        })?;
        let mut v = [0.0; 4];
        for (k, name) in MARKER_COLUMNS.iter().enumerate() {
            let s = rec.get(idx[k]).unwrap_or("").trim();
            v[k] = if s.is_empty() {
                f64::NAN
            } else {
                s.parse().map_err(|_| MarkerError::BadRow {
                    line,
                    reason: format!("{name}: {s:?} is not a number"),
                })?
            };
        }
        if !v[0].is_finite() {
            return Err(MarkerError::BadRow {
                line,
                reason: "t_s is missing".into(),
            });
        }
        if m.t_s.last().is_some_and(|&t| v[0] <= t) {
            return Err(MarkerError::TimeNotIncreasing { line });
        }
        m.t_s.push(v[0]);
        m.sync.push(v[1]);
        m.l45_x_m.push(v[2]);
        m.l45_y_m.push(v[3]);
    }
    Ok(m)
}

impl Markers {
    /// Marker time of the first rising edge of `sync` (low `< 0.5`, then high).
    pub fn sync_edge_s(&self) -> Result<f64, MarkerError> {
        let high = |v: f64| v >= 0.5;
        let edge = self
            .sync
            .windows(2)
            .position(|w| !high(w[0]) && high(w[1]) && w[0].is_finite());
        match edge {
            Some(i) => Ok(self.t_s[i + 1]),
            None if self.sync.iter().all(|v| high(*v)) && !self.sync.is_empty() => {
                Err(MarkerError::NoSyncEdge("high from the first row"))
            }
            None => Err(MarkerError::NoSyncEdge("never rising")),
        }
    }

    /// The L4/5 joint centre at each trial time `trial_t_s`, given the trial's sync-pulse time
    /// on the same clock; NaN outside the marker recording or where a marker value is missing.
    pub fn l45_at(
        &self,
        trial_t_s: &[f64],
        trial_sync_t_s: f64,
    ) -> Result<Vec<[f64; 2]>, MarkerError> {
        let offset = self.sync_edge_s()? - trial_sync_t_s;
        Ok(trial_t_s
            .iter()
            .map(|t| {
                let tm = t + offset;
                [
                    interpolate(&self.t_s, &self.l45_x_m, tm),
                    interpolate(&self.t_s, &self.l45_y_m, tm),
                ]
            })
            .collect())
    }
}

/// Linear interpolation of `(t, y)` at `at`; NaN outside `t` or when `at` is not finite.
fn interpolate(t: &[f64], y: &[f64], at: f64) -> f64 {
    if !at.is_finite() || t.is_empty() || at < t[0] || at > t[t.len() - 1] {
        return f64::NAN;
    }
    let i = t.partition_point(|&x| x <= at);
    if i == 0 {
        return y[0];
    }
    if i >= t.len() {
        return y[t.len() - 1];
    }
    let (t0, t1) = (t[i - 1], t[i]);
    let w = (at - t0) / (t1 - t0);
    y[i - 1] + w * (y[i] - y[i - 1])
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "t_s,sync,l45_x_m,l45_y_m,extra\n\
        100.00,0,0.10,0.00,x\n\
        100.01,0,0.11,0.01,x\n\
        100.02,1,0.12,0.02,x\n\
        100.03,1,0.13,0.03,x\n\
        100.04,0,0.14,0.04,x\n";

    #[test]
    fn aligned_by_the_sync_edge_and_interpolated() {
        let m = read_markers(TEXT.as_bytes()).unwrap();
        assert_eq!(m.sync_edge_s().unwrap(), 100.02);
        // The trial's pulse at t = 0.5 s: trial 0.5 is marker 100.02.
        let l = m
            .l45_at(&[0.48, 0.5, 0.505, 0.52, 0.53, 0.47], 0.5)
            .unwrap();
        assert!((l[0][0] - 0.10).abs() < 1e-12);
        assert!((l[1][0] - 0.12).abs() < 1e-12 && (l[1][1] - 0.02).abs() < 1e-12);
        assert!((l[2][0] - 0.125).abs() < 1e-9);
        assert!((l[3][0] - 0.14).abs() < 1e-12);
        assert!(l[4][0].is_nan(), "after the marker recording");
        assert!(l[5][0].is_nan(), "before it");
    }

    #[test]
    fn bad_marker_files_are_errors() {
        assert_eq!(
            read_markers(&b"t_s,sync,l45_x_m\n"[..]),
            Err(MarkerError::MissingColumn("l45_y_m"))
        );
        let text = "t_s,sync,l45_x_m,l45_y_m\n1,0,0,0\n1,1,0,0\n";
        assert_eq!(
            read_markers(text.as_bytes()),
            Err(MarkerError::TimeNotIncreasing { line: 3 })
        );
        let text = "t_s,sync,l45_x_m,l45_y_m\n1,0,abc,0\n";
        assert!(matches!(
            read_markers(text.as_bytes()),
            Err(MarkerError::BadRow { line: 2, .. })
        ));
        let m = read_markers("t_s,sync,l45_x_m,l45_y_m\n1,1,0,0\n2,1,0,0\n".as_bytes()).unwrap();
        assert_eq!(
            m.sync_edge_s(),
            Err(MarkerError::NoSyncEdge("high from the first row"))
        );
        let m = read_markers("t_s,sync,l45_x_m,l45_y_m\n1,0,0,0\n2,0,0,0\n".as_bytes()).unwrap();
        assert_eq!(
            m.sync_edge_s(),
            Err(MarkerError::NoSyncEdge("never rising"))
        );
    }
}
