//! The trial list: every trial folder under a directory, read with
//! [`analysis::trial::read_trial_dir`], analysed with
//! [`analysis::characteristic::analyze`] and summarised with
//! [`analysis::summary::summarize`]. A folder that cannot be read or
//! analysed keeps the reason. Reading is the only I/O here; the shell runs it off the UI loop.

use std::path::{Path, PathBuf};

use analysis::characteristic::{AnalysisOptions, AngleSource, analyze};
use analysis::summary::{BranchCounts, Quantity, QuantitySummary, summarize};
use analysis::trial::read_trial_dir;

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
}

/// One trial folder.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialEntry {
    /// The folder.
    pub path: PathBuf,
    /// Its summary, or why there is none.
    pub summary: Result<TrialSummary, String>,
}

/// Read and analyse one trial folder.
pub fn analyse_trial(dir: &Path) -> TrialEntry {
    let summary = read_trial_dir(dir)
        .map_err(|e| e.to_string())
        .and_then(|samples| {
            if samples.is_empty() {
                return Err("samples.csv has no rows".to_string());
            }
            let analysis = analyze(&samples, &AnalysisOptions::default());
            if analysis.branches.is_empty() {
                return Err(format!(
                    "{} rows, but no flexion or extension branch to analyse",
                    samples.len()
                ));
            }
            let (counts, quantities) = summarize(&analysis.branches);
            Ok(TrialSummary {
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
        summary,
    }
}

/// Every sub-folder of `root`, newest name first, each analysed. `Err` when `root` cannot be
/// listed.
pub fn load_trials(root: &Path) -> Result<Vec<TrialEntry>, String> {
    let listing =
        std::fs::read_dir(root).map_err(|e| format!("cannot list {}: {e}", root.display()))?;
    let mut dirs: Vec<PathBuf> = listing
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    dirs.sort();
    dirs.reverse();
    Ok(dirs.iter().map(|d| analyse_trial(d)).collect())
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
