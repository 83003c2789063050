//! The trial list: every trial folder under a directory, read with
//! [`analysis::trial::read_trial_dir`], analysed with
//! [`analysis::characteristic::analyze`] and summarised with
//! [`analysis::summary::summarize`]. A folder that cannot be read or
//! analysed keeps the reason. Reading is the only I/O here; the shell runs it off the UI loop.

use std::path::{Path, PathBuf};

use analysis::characteristic::{AnalysisOptions, AngleSource, analyze};
use analysis::summary::{BranchCounts, Quantity, QuantitySummary, summarize};
use analysis::trial::{TrialError, TrialInfo, TrialOutcome, read_trial_dir};
use std::sync::Arc;

/// The summary of one analysed trial.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialSummary {
    /// Rows of `samples.csv` read.
    pub rows: usize,
    /// The angle the characteristic is of.
    pub angle: AngleSource,
    /// Branches found and accepted.
    pub counts: BranchCounts,
    /// Median and quartiles per quantity (table 9's rows).
    pub quantities: Vec<QuantitySummary>,
    /// The last line was torn (a crash while recording) and dropped.
    pub torn_last_line: bool,
    /// Values missing or not finite.
    pub issues: usize,
    /// Why branches were not accepted, with how many of each (in order of first appearance).
    pub not_accepted: Vec<(String, usize)>,
}

impl TrialSummary {
    /// The reasons in one line: `1 cut short by a stop, 2 R >= 0.6 N m` (empty: none).
    pub fn not_accepted_words(&self) -> String {
        self.not_accepted
            .iter()
            .map(|(why, n)| format!("{n} {why}"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// One trial folder.
#[derive(Debug, Clone)]
pub struct TrialEntry {
    /// The folder.
    pub path: PathBuf,
    /// What `trial.json` says.
    pub info: TrialInfo,
    /// Its summary, or why there is none.
    pub summary: Result<TrialSummary, Unanalysable>,
}

/// Why a trial folder gives no summary.
#[derive(Debug, Clone, thiserror::Error)]
pub enum Unanalysable {
    /// `samples.csv` could not be read (shared: the entry is cloned with the list).
    #[error("{0}")]
    Samples(Arc<TrialError>),
    /// It has a header and no rows.
    #[error("samples.csv has no rows")]
    NoRows,
    /// Rows, but no flexion or extension branch.
    #[error("{rows} rows, but no flexion or extension branch to analyse")]
    NoBranch {
        /// The rows it has.
        rows: usize,
    },
}

impl TrialEntry {
    /// A label that tells trials apart at 80 columns, in columns: the start `MM-DD hh:mm:ss`,
    /// the subject (8 characters), the protocol in short (`idle`, `length`, `hold`, `cyclic`,
    /// `ramp`); the folder's name where `trial.json` says neither.
    pub fn label(&self) -> String {
        let i = &self.info;
        if i.subject.is_empty() && i.protocol.is_empty() {
            return self.path.file_name().map_or_else(
                || self.path.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            );
        }
        // 2026-12-18T13:32:38.123Z -> 12-18 13:32:38 (12-18 13:32 without seconds)
        let when = i
            .start_time
            .get(5..19)
            .filter(|t| !t.ends_with('Z'))
            .or_else(|| i.start_time.get(5..16))
            .unwrap_or("")
            .replace('T', " ");
        let protocol = match i.protocol.as_str() {
            "cyclic_flexion" => "cyclic",
            "torque_ramp" => "ramp",
            "static_hold" => "hold",
            "length_setup" => "length",
            other => other,
        };
        format!("{when:<14} {:<8.8} {protocol:.6}", i.subject)
    }

    /// The outcome in at most 5 characters for the list: its kind's ([`OutcomeKind::short`](analysis::trial::OutcomeKind::short)),
    /// `end` (a kind not recorded), `run`, `died`, `?`.
    pub fn outcome_short(&self, running_now: bool) -> &'static str {
        match &self.info.outcome {
            TrialOutcome::Ended { kind: Some(k), .. } => k.short(),
            TrialOutcome::Ended { kind: None, .. } => "end",
            TrialOutcome::NoOutcomeYet if running_now => "run",
            TrialOutcome::NoOutcomeYet => "died",
            TrialOutcome::Unknown => "?",
        }
    }

    /// The outcome in words; a trial without an outcome is running only when `live` (a controller
    /// is running a protocol now) and it is the newest such trial, else its controller died.
    pub fn outcome_word(&self, running_now: bool) -> String {
        match &self.info.outcome {
            TrialOutcome::Ended { text, .. } => self
                .info
                .outcome_words
                .clone()
                .unwrap_or_else(|| text.clone()),
            TrialOutcome::NoOutcomeYet if running_now => "running".into(),
            TrialOutcome::NoOutcomeYet => "died: ended without an outcome".into(),
            TrialOutcome::Unknown => "no trial.json".into(),
        }
    }
}

/// Read and analyse one trial folder.
pub fn analyse_trial(dir: &Path) -> TrialEntry {
    let summary = read_trial_dir(dir)
        .map_err(|e| Unanalysable::Samples(Arc::new(e)))
        .and_then(|samples| {
            if samples.is_empty() {
                return Err(Unanalysable::NoRows);
            }
            let analysis = analyze(&samples, &AnalysisOptions::default());
            if analysis.branches.is_empty() {
                return Err(Unanalysable::NoBranch {
                    rows: samples.len(),
                });
            }
            let (counts, quantities) = summarize(&analysis.branches);
            let mut not_accepted: Vec<(String, usize)> = Vec::new();
            for why in analysis.branches.iter().filter_map(|b| b.why_not()) {
                match not_accepted.iter_mut().find(|(w, _)| *w == why) {
                    Some((_, n)) => *n += 1,
                    None => not_accepted.push((why, 1)),
                }
            }
            Ok(TrialSummary {
                not_accepted,
                rows: samples.len(),
                angle: analysis.angle,
                counts,
                quantities,
                torn_last_line: samples.torn_last_line.is_some(),
                issues: samples.issues.len(),
            })
        });
    TrialEntry {
        path: dir.to_path_buf(),
        info: TrialInfo::read(dir),
        summary,
    }
}

/// Every sub-folder of `root`, newest start first (by `trial.json`'s start time, the folder
/// name where there is none), each analysed. `Err` when `root` cannot be listed.
pub fn load_trials(root: &Path) -> Result<Vec<TrialEntry>, String> {
    let listing =
        std::fs::read_dir(root).map_err(|e| format!("cannot list {}: {e}", root.display()))?;
    let dirs: Vec<PathBuf> = listing
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    let mut entries: Vec<TrialEntry> = dirs.iter().map(|d| analyse_trial(d)).collect();
    entries.sort_by(|a, b| (&b.info.start_time, &b.path).cmp(&(&a.info.start_time, &a.path)));
    Ok(entries)
}

/// The quantity's symbol and unit as table 9 prints them.
pub fn quantity_label(q: Quantity) -> &'static str {
    match q {
        Quantity::C => "C [N m deg^-nu]",
        Quantity::PhiTp => "phi_TP [deg]",
        Quantity::Nu => "nu",
        Quantity::MTp => "M_TP [N m]",
        Quantity::KTp => "k_TP [N m/deg]",
        Quantity::KLin => "k_lin [N m/deg]",
        Quantity::KTpPlus5 => "k_TP+5 [N m/deg]",
        Quantity::KTpPlus15 => "k_TP+15 [N m/deg]",
        Quantity::KM0 => "k_M0 [N m/deg]",
        Quantity::PhiM0 => "phi_M0 [deg]",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn folder(root: &Path, name: &str, json: Option<&str>) {
        let dir = root.join(name);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("samples.csv"),
            analysis::synthetic::bench_trial_csv(),
        )
        .unwrap();
        if let Some(j) = json {
            std::fs::write(dir.join("trial.json"), j).unwrap();
        }
    }

    #[test]
    fn a_start_time_without_seconds_keeps_its_date() {
        let e = TrialEntry {
            path: PathBuf::from("x"),
            info: TrialInfo {
                subject: "s01".into(),
                note: String::new(),
                protocol: "static_hold".into(),
                start_time: "2026-12-18T13:32Z".into(),
                outcome: TrialOutcome::Unknown,
                outcome_words: None,
            },
            summary: Err(Unanalysable::NoRows),
        };
        assert_eq!(e.label(), "12-18 13:32    s01      hold");
    }

    #[test]
    fn trials_are_listed_newest_start_first_with_their_outcome() {
        let root = std::env::temp_dir().join(format!("tbm-trial-list-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let meta = |start: &str, outcome: &str, kind: &str| {
            format!(
                r#"{{"subject":"s01","protocol":"cyclic_flexion","start_time":"{start}","outcome":"{outcome}"{kind}}}"#
            )
        };
        let kind = |k: &str| format!(r#","outcome_kind":"{k}""#);
        // Folder names in the opposite order to the start times.
        folder(
            &root,
            "a",
            Some(&meta("2026-12-18T13:40:00Z", "running", "")),
        );
        folder(
            &root,
            "b",
            Some(&meta(
                "2026-12-18T13:30:00Z",
                "tripped: torque_limit",
                &kind("tripped"),
            )),
        );
        folder(
            &root,
            "c",
            Some(&meta(
                "2026-12-18T13:20:00Z",
                "completed",
                &kind("completed"),
            )),
        );
        folder(&root, "d", None);
        // The kind, not the words: a text that reads like another kind does not fool the list;
        // a folder from before the kind was recorded, or with a kind unknown here, is `end`.
        folder(
            &root,
            "e",
            Some(&meta(
                "2026-12-18T13:10:00Z",
                "completed?",
                &kind("timed_out"),
            )),
        );
        folder(
            &root,
            "f",
            Some(&meta("2026-12-18T13:05:00Z", "completed", "")),
        );
        folder(
            &root,
            "g",
            Some(&meta("2026-12-18T13:00:00Z", "x", &kind("exploded"))),
        );
        let entries = load_trials(&root).unwrap();
        let names: Vec<&str> = entries
            .iter()
            .map(|e| e.path.file_name().unwrap().to_str().unwrap())
            .collect();
        assert_eq!(names, ["a", "b", "c", "e", "f", "g", "d"]);
        assert_eq!(entries[0].label(), "12-18 13:40:00 s01      cyclic");
        assert_eq!(entries[0].outcome_short(false), "died");
        assert_eq!(
            entries[0].outcome_word(false),
            "died: ended without an outcome"
        );
        assert_eq!(entries[0].outcome_short(true), "run");
        assert_eq!(entries[1].outcome_short(false), "trip");
        assert_eq!(entries[1].outcome_word(false), "tripped: torque_limit");
        assert_eq!(entries[2].outcome_short(false), "done");
        assert_eq!(entries[3].outcome_short(false), "tout");
        assert_eq!(entries[4].outcome_short(false), "end");
        assert_eq!(entries[5].outcome_short(false), "end");
        assert_eq!(entries[6].outcome_short(false), "?");
        assert_eq!(entries[6].label(), "d");
        let _ = std::fs::remove_dir_all(&root);
    }
}
