//! `trial.json`: what a reader needs to interpret a trial folder.

use serde::{Deserialize, Serialize};

/// The trial's description. Unknown to the recorder beyond serialising it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TrialMeta {
    /// Subject id as the operator entered it.
    pub subject: String,
    /// The operator's note on this trial (empty: none).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub note: String,
    /// Protocol name (idle, hold, cyclic, ramp, ...).
    pub protocol: String,
    /// Protocol parameters as given (TOML table as JSON).
    pub parameters: serde_json::Value,
    /// Safety limits in force (JSON).
    pub limits: serde_json::Value,
    /// `hardware` or `simulated`.
    pub plant: String,
    /// `tbm` version.
    pub software_version: String,
    /// The bus URL.
    pub bus: String,
    /// The bus map the trial ran with (node ids, PDO mappings, scaling); null in trials
    /// recorded before it was written.
    #[serde(default)]
    pub busmap: serde_json::Value,
    /// The drives' commissioning record the start-up checked them against (`tbm commission`:
    /// date, each drive's identity and stored limits); null when there was none.
    #[serde(default, skip_serializing_if = "serde_json::Value::is_null")]
    pub commissioning: serde_json::Value,
    /// How the loop kept time: `real time`, `lock-step` or `paced lock-step` (empty in folders
    /// written before it was recorded).
    #[serde(default)]
    pub timing: String,
    /// Start, RFC 3339 UTC.
    pub start_time: String,
    /// Wall-clock time of the sync pulse, s since the epoch, once raised.
    pub sync_pulse_wall_s: Option<f64>,
    /// End, RFC 3339 UTC, once finished.
    pub end_time: Option<String>,
    /// How it ended (completed, stopped, tripped: cause, recorder fault, ...); [`Self::RUNNING`]
    /// from the start until then, so that a trial whose controller died says so.
    pub outcome: Option<String>,
    /// The same outcome in the operator's words (a trip by its cause's words, not its JSON), for
    /// the trial list; written with the outcome at the end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outcome_words: Option<String>,
    /// The outcome's kind, for readers (never the words): written with the outcome at the end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outcome_kind: Option<analysis::trial::OutcomeKind>,
}

impl TrialMeta {
    /// The outcome written at the start and replaced at the end.
    pub const RUNNING: &'static str = analysis::trial::RUNNING;

    /// What a reader says of a folder whose `trial.json` still says [`Self::RUNNING`] once its
    /// controller is gone.
    pub const DIED: &'static str = "ended without an outcome (the controller died)";
}
