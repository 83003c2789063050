//! Reading a recorded trial's `samples.csv` (DESIGN.md, "Recorded trial").
//!
//! Columns are found by name; the first ten are required:
//! `t_s,cycle,phase,torque_a_nm,torque_b_nm,angle_a_deg,angle_b_deg,angle_s_deg,lumbar_deg,safety`;
//! further columns are ignored. The recorder writes whole lines, so a last line without its newline
//! is *torn*: it is dropped and reported in [`Samples::torn_last_line`]. An empty or non-finite value
//! becomes NaN and is listed in [`Samples::issues`] (an empty `lumbar_deg` is normal: no instrument
//! gave it, and it is not listed). Text that is not a number, an unknown phase or a row with too few
//! fields before the last line is an error with its line number. Parsing is pure
//! ([`read_samples`] takes any reader); [`read_trial_dir`] is the thin file edge.

use safety::SafetyLevel;
use std::io::Read;
use std::path::Path;

pub use protocols::Phase;

/// What is wrong with one value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IssueKind {
    /// The field is empty.
    Missing,
    /// The field is NaN or infinite.
    NonFinite,
}

/// A value that is missing or not finite; it is stored as NaN.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SampleIssue {
    /// 1-based line in the file (the header is line 1).
    pub line: usize,
    /// Column name.
    pub column: &'static str,
    /// What is wrong.
    pub kind: IssueKind,
}

/// Why a trial could not be read.
#[derive(Debug, thiserror::Error)]
pub enum TrialError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The input is not UTF-8.
    #[error("samples.csv is not UTF-8")]
    NotUtf8,
    /// The input has no header line.
    #[error("samples.csv is empty")]
    Empty,
    /// A required column is missing from the header.
    #[error("samples.csv has no column {0:?}")]
    MissingColumn(&'static str),
    /// A row is malformed.
    #[error("line {line}: {reason}")]
    BadRow {
        /// 1-based line.
        line: usize,
        /// What is wrong.
        reason: String,
    },
}

/// The samples of one trial, one entry per 50 Hz cycle in every vector.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Samples {
    /// Time since start, s.
    pub t_s: Vec<f64>,
    /// Cycle number of the cyclic protocol.
    pub cycle: Vec<u32>,
    /// Protocol phase.
    pub phase: Vec<Phase>,
    /// Torque of motor A (strain gauge), N m.
    pub torque_a_nm: Vec<f64>,
    /// Torque of motor B, N m.
    pub torque_b_nm: Vec<f64>,
    /// Angle of axis A, deg.
    pub angle_a_deg: Vec<f64>,
    /// Angle of axis B, deg.
    pub angle_b_deg: Vec<f64>,
    /// Angle of hinge S, deg.
    pub angle_s_deg: Vec<f64>,
    /// Lumbar angle, deg (NaN where no instrument gave it).
    pub lumbar_deg: Vec<f64>,
    /// Safety state as recorded.
    pub safety: Vec<SafetyLevel>,
    /// Missing and non-finite values (stored as NaN).
    pub issues: Vec<SampleIssue>,
    /// 1-based line number of a torn (dropped) last line.
    pub torn_last_line: Option<usize>,
}

impl Samples {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// Whether any sample carries a lumbar angle.
    pub fn has_lumbar(&self) -> bool {
        self.lumbar_deg.iter().any(|v| v.is_finite())
    }
}

/// The first columns of `samples.csv`, always in this order (DESIGN.md, "Recorded trial"); the
/// recorder writes them, this reader requires them. `cycle` is the protocol's repetition index.
pub const COLUMNS: [&str; 10] = [
    "t_s",
    "cycle",
    "phase",
    "torque_a_nm",
    "torque_b_nm",
    "angle_a_deg",
    "angle_b_deg",
    "angle_s_deg",
    "lumbar_deg",
    "safety",
];

/// What kind of end a trial had: `outcome_kind` in `trial.json`, written by the recorder beside
/// the outcome's text, so that readers never tell outcomes apart by their words.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutcomeKind {
    /// The protocol ran to its end.
    Completed,
    /// The operator stopped it; it went to its safe end.
    Stopped,
    /// It did not reach its goal in time.
    TimedOut,
    /// The safety supervisor tripped (the operator's stop key included).
    Tripped,
    /// The recorder could not write the trial.
    RecorderFault,
    /// The controller's loop ended before the protocol did.
    Interrupted,
    /// The protocol could not start.
    NotStarted,
}

impl OutcomeKind {
    /// At most 5 characters, for a list: `done`, `stop`, `tout`, `trip`, `rec!`, `intr`, `nost`.
    pub fn short(self) -> &'static str {
        match self {
            Self::Completed => "done",
            Self::Stopped => "stop",
            Self::TimedOut => "tout",
            Self::Tripped => "trip",
            Self::RecorderFault => "rec!",
            Self::Interrupted => "intr",
            Self::NotStarted => "nost",
        }
    }
}

/// How a trial ended, from its `trial.json`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TrialOutcome {
    /// `trial.json` still says `running`: the trial runs now, or its controller died before
    /// writing an outcome (only a live controller can tell which).
    NoOutcomeYet,
    /// The recorded outcome.
    Ended {
        /// Its kind (`None` in folders written before `outcome_kind` was recorded, or with a
        /// kind this version does not know).
        kind: Option<OutcomeKind>,
        /// Its text (completed, stopped by the operator, tripped: cause, ...).
        text: String,
    },
    /// No readable `trial.json`.
    Unknown,
}

/// What `trial.json` says of a trial.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TrialInfo {
    /// Subject id.
    pub subject: String,
    /// The operator's note on the trial (empty: none).
    pub note: String,
    /// Protocol name.
    pub protocol: String,
    /// Start, RFC 3339 UTC (empty when unknown).
    pub start_time: String,
    /// How it ended.
    pub outcome: TrialOutcome,
    /// How it ended in the operator's words (`outcome_words`; absent in folders written before
    /// it was recorded).
    pub outcome_words: Option<String>,
}

/// The word `trial.json` carries while a trial runs (the recorder's `TrialMeta::RUNNING`).
pub const RUNNING: &str = "running";

impl TrialInfo {
    /// Reads `dir/trial.json`; a missing or unreadable file gives empty fields and
    /// [`TrialOutcome::Unknown`].
    pub fn read(dir: &Path) -> Self {
        let json = std::fs::read_to_string(dir.join("trial.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
        let field = |k: &str| {
            json.as_ref()
                .and_then(|j| j.get(k))
                .and_then(|v| v.as_str())
                .map(String::from)
        };
        let outcome = match (&json, field("outcome")) {
            (None, _) => TrialOutcome::Unknown,
            (Some(_), Some(o)) if o == RUNNING => TrialOutcome::NoOutcomeYet,
            (Some(j), Some(text)) => TrialOutcome::Ended {
                kind: j
                    .get("outcome_kind")
                    .and_then(|k| serde_json::from_value(k.clone()).ok()),
                text,
            },
            (Some(_), None) => TrialOutcome::NoOutcomeYet,
        };
        Self {
            subject: field("subject").unwrap_or_default(),
            note: field("note").unwrap_or_default(),
            protocol: field("protocol").unwrap_or_default(),
            start_time: field("start_time").unwrap_or_default(),
            outcome_words: field("outcome_words"),
            outcome,
        }
    }
}

/// Read `samples.csv` of the trial folder `dir`.
pub fn read_trial_dir(dir: &Path) -> Result<Samples, TrialError> {
    let path = dir.join("samples.csv");
    let file = std::fs::File::open(&path).map_err(|source| TrialError::Io {
        path: path.display().to_string(),
        source,
    })?;
    read_samples(std::io::BufReader::new(file)).map_err(|e| match e {
        TrialError::Io { source, .. } => TrialError::Io {
            path: path.display().to_string(),
            source,
        },
        other => other,
    })
}

/// Parse a `samples.csv` from `reader`.
pub fn read_samples<R: Read>(mut reader: R) -> Result<Samples, TrialError> {
    let mut bytes = Vec::new();
    reader
        .read_to_end(&mut bytes)
        .map_err(|source| TrialError::Io {
            path: "<reader>".into(),
            source,
        })?;
    let text = String::from_utf8(bytes).map_err(|_| TrialError::NotUtf8)?;
    let mut out = Samples::default();
    let body = if text.is_empty() || text.ends_with('\n') {
        text.as_str()
    } else {
        let cut = text.rfind('\n').map_or(0, |i| i + 1);
        if cut > 0 {
            out.torn_last_line = Some(text[..cut].lines().count() + 1);
        }
        &text[..cut]
    };
    if body.trim().is_empty() {
        return Err(TrialError::Empty);
    }
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .from_reader(body.as_bytes());
    let header = rdr
        .headers()
        .map_err(|e| TrialError::BadRow {
            line: 1,
            reason: e.to_string(),
        })?
        .clone();
    let mut idx = [0usize; 10];
    for (k, name) in COLUMNS.iter().enumerate() {
        idx[k] = header
            .iter()
            .position(|h| h.trim() == *name)
            .ok_or(TrialError::MissingColumn(name))?;
    }
    let width = idx.iter().copied().max().unwrap_or(0) + 1;
    // One record, refilled row by row: a trial has tens of thousands of rows.
    let mut rec = csv::StringRecord::new();
    for line in 2.. {
        let more = rdr.read_record(&mut rec).map_err(|e| TrialError::BadRow {
            line,
            reason: e.to_string(),
        })?;
        if !more {
            break;
        }
        if rec.len() < width {
            return Err(TrialError::BadRow {
                line,
                reason: format!("{} fields, expected at least {width}", rec.len()),
            });
        }
        let field = |k: usize| rec.get(idx[k]).unwrap_or("").trim();
        let mut number = |k: usize, quiet_if_empty: bool| -> Result<f64, TrialError> {
            let s = field(k);
            if s.is_empty() {
                if !quiet_if_empty {
                    out.issues.push(SampleIssue {
                        line,
                        column: COLUMNS[k],
                        kind: IssueKind::Missing,
                    });
                }
                return Ok(f64::NAN);
            }
            let v: f64 = s.parse().map_err(|_| TrialError::BadRow {
                line,
                reason: format!("{}: {s:?} is not a number", COLUMNS[k]),
            })?;
            if !v.is_finite() {
                out.issues.push(SampleIssue {
                    line,
                    column: COLUMNS[k],
                    kind: IssueKind::NonFinite,
                });
                return Ok(f64::NAN);
            }
            Ok(v)
        };
        let t = number(0, false)?;
        let ta = number(3, false)?;
        let tb = number(4, false)?;
        let aa = number(5, false)?;
        let ab = number(6, false)?;
        let as_ = number(7, false)?;
        let lumbar = number(8, true)?;
        let cycle: u32 = field(1).parse().map_err(|_| TrialError::BadRow {
            line,
            reason: format!("cycle: {:?} is not a cycle number", field(1)),
        })?;
        let phase = Phase::parse(field(2)).ok_or_else(|| TrialError::BadRow {
            line,
            reason: format!("phase: {:?} is not a phase", field(2)),
        })?;
        out.t_s.push(t);
        out.cycle.push(cycle);
        out.phase.push(phase);
        out.torque_a_nm.push(ta);
        out.torque_b_nm.push(tb);
        out.angle_a_deg.push(aa);
        out.angle_b_deg.push(ab);
        out.angle_s_deg.push(as_);
        out.lumbar_deg.push(lumbar);
        let safety = SafetyLevel::parse(field(9)).ok_or_else(|| TrialError::BadRow {
            line,
            reason: format!("safety: {:?} is not a safety state", field(9)),
        })?;
        out.safety.push(safety);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "t_s,cycle,phase,torque_a_nm,torque_b_nm,angle_a_deg,angle_b_deg,angle_s_deg,lumbar_deg,safety,sim_x\n";

    #[test]
    fn reads_rows_and_drops_a_torn_last_line() {
        let text = format!(
            "{HEADER}0.00,1,flexion,1.5,0.1,-60,10,5,-25.6,armed,3\n0.02,1,flexion,1.6,0.1,-59.8,10,5,,armed,3\n0.04,1,flex"
        );
        let s = read_samples(text.as_bytes()).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s.torn_last_line, Some(4));
        assert_eq!(s.phase, vec![Phase::Flexion, Phase::Flexion]);
        assert!(s.lumbar_deg[1].is_nan());
        assert!(s.issues.is_empty());
        assert!(s.has_lumbar());
    }

    #[test]
    fn missing_and_nan_values_are_issues() {
        let text = format!("{HEADER}0.00,1,extension,,0.1,NaN,10,5,,tripped,\n");
        let s = read_samples(text.as_bytes()).unwrap();
        assert_eq!(s.len(), 1);
        assert_eq!(
            s.issues,
            vec![
                SampleIssue {
                    line: 2,
                    column: "torque_a_nm",
                    kind: IssueKind::Missing
                },
                SampleIssue {
                    line: 2,
                    column: "angle_a_deg",
                    kind: IssueKind::NonFinite
                },
            ]
        );
        assert!(s.torque_a_nm[0].is_nan() && s.angle_a_deg[0].is_nan());
    }

    #[test]
    fn malformed_input_is_an_error_with_a_line() {
        assert!(matches!(read_samples(&b""[..]), Err(TrialError::Empty)));
        assert!(matches!(
            read_samples(&b"t_s,cycle\n"[..]),
            Err(TrialError::MissingColumn("phase"))
        ));
        let text = format!("{HEADER}0.00,1,wobble,1,1,1,1,1,,armed\n");
        assert!(matches!(
            read_samples(text.as_bytes()),
            Err(TrialError::BadRow { line: 2, .. })
        ));
        let text = format!("{HEADER}0.00,1,idle,abc,1,1,1,1,,armed\n");
        assert!(matches!(
            read_samples(text.as_bytes()),
            Err(TrialError::BadRow { line: 2, .. })
        ));
        let text = format!("{HEADER}0.00,1,idle,1,1,1,1,1,,ok\n");
        assert!(matches!(
            read_samples(text.as_bytes()),
            Err(TrialError::BadRow { line: 2, reason }) if reason == "safety: \"ok\" is not a safety state"
        ));
        let text = format!("{HEADER}0.00,1,idle\n0.02,1,idle,1,1,1,1,1,,armed\n");
        assert!(matches!(
            read_samples(text.as_bytes()),
            Err(TrialError::BadRow { line: 2, .. })
        ));
        // Only a header and a torn line: no samples, not an error.
        let text = format!("{HEADER}0.00,1,id");
        let s = read_samples(text.as_bytes()).unwrap();
        assert!(s.is_empty());
        assert_eq!(s.torn_last_line, Some(2));
    }
}
