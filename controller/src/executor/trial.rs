//! One trial: its plan, its folder and recorder, its `trial.json` (opened and closed by the trial
//! shell, [`super::shell`], never on the real-time thread).

use std::{path::PathBuf, time::SystemTime};

use protocols::protocol::ProtocolSpec;

use crate::{
    recorder::{
        Record, Recorder, RecorderFault, RecorderOptions, TrialDirError, TrialMeta, timestamp,
    },
    rt::Timing,
};
use safety::Limits;

use super::outcome::TrialOutcome;

/// What to run: a protocol for a subject.
#[derive(Debug, Clone)]
pub struct TrialPlan {
    /// The protocol, validated.
    pub spec: ProtocolSpec,
    /// Subject id.
    pub subject: String,
    /// The operator's note for this trial (empty: none).
    pub note: String,
}

impl TrialPlan {
    /// The protocol's TOML name.
    pub fn spec_name(&self) -> &'static str {
        self.spec.name()
    }
}

/// What every trial of this run shares.
#[derive(Debug, Clone)]
pub struct TrialSettings {
    /// Folder under which each trial gets its own folder.
    pub out_dir: PathBuf,
    /// The plant is the simulation.
    pub simulated: bool,
    /// The bus URL.
    pub bus_url: String,
    /// Interface name for `bus.log`.
    pub bus_iface: String,
    /// The `sim_` columns of `samples.csv` (the bus map's simulation-only values; empty cells
    /// on hardware).
    pub sim_columns: Vec<String>,
    /// The bus map in use, for trial.json.
    pub busmap: serde_json::Value,
    /// The drives' commissioning record checked at start-up, for trial.json (null: none).
    pub commissioning: serde_json::Value,
    /// How the loop keeps time (real time, lock-step, paced lock-step).
    pub timing: Timing,
}

/// A trial being recorded.
pub(super) struct RunningTrial {
    pub(super) recorder: Recorder,
    meta: TrialMeta,
}

fn subject_slug(s: &str) -> String {
    let slug: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .take(40)
        .collect();
    if slug.is_empty() {
        "subject".into()
    } else {
        slug
    }
}

impl RunningTrial {
    pub(super) fn open(
        plan: &TrialPlan,
        settings: &TrialSettings,
        limits: &Limits,
    ) -> Result<Self, TrialDirError> {
        let now = SystemTime::now();
        let name = format!(
            "{}-{}-{}",
            subject_slug(&plan.subject),
            plan.spec_name(),
            timestamp::compact_utc(now)
        );
        let mut dir = settings.out_dir.join(&name);
        let mut n = 1;
        while dir.exists() {
            n += 1;
            dir = settings.out_dir.join(format!("{name}-{n}"));
        }
        let meta = TrialMeta {
            subject: plan.subject.clone(),
            note: plan.note.clone(),
            protocol: plan.spec_name().into(),
            parameters: serde_json::to_value(&plan.spec).unwrap_or_default(),
            limits: serde_json::to_value(limits).unwrap_or_default(),
            plant: if settings.simulated {
                "simulated"
            } else {
                "hardware"
            }
            .into(),
            software_version: concat!("tbm ", env!("CARGO_PKG_VERSION")).into(),
            bus: settings.bus_url.clone(),
            busmap: settings.busmap.clone(),
            commissioning: settings.commissioning.clone(),
            timing: settings.timing.kind().name().into(),
            start_time: timestamp::rfc3339_utc(now),
            // Replaced atomically at the end: a folder still saying this lost its controller.
            outcome: Some(TrialMeta::RUNNING.into()),
            ..TrialMeta::default()
        };
        let recorder = Recorder::create(
            &dir,
            &meta,
            RecorderOptions {
                bus_iface: settings.bus_iface.clone(),
                extra_columns: settings.sim_columns.clone(),
                ..RecorderOptions::default()
            },
        )?;
        Ok(Self { recorder, meta })
    }

    pub(super) fn sync_pulse(&mut self, wall_s: f64) {
        if self.meta.sync_pulse_wall_s.is_none() {
            self.meta.sync_pulse_wall_s = Some(wall_s);
            let _ = self
                .recorder
                .record(Record::Meta(Box::new(self.meta.clone())));
        }
    }

    /// Write the outcome into `trial.json`, drain and close the files (waits for the disk: the
    /// trial shell's thread only).
    pub(super) fn finish(mut self, outcome: &TrialOutcome) -> Option<RecorderFault> {
        self.meta.end_time = Some(timestamp::rfc3339_utc(SystemTime::now()));
        self.meta.outcome = Some(outcome.to_string());
        self.meta.outcome_words = Some(outcome.words());
        self.meta.outcome_kind = Some(outcome.kind());
        // Waits behind a full queue (a trip): the final meta must not be lost.
        if self
            .recorder
            .record(Record::Meta(Box::new(self.meta.clone())))
            .is_err()
        {
            tracing::error!(
                dir = %self.recorder.dir().display(),
                "the outcome could not be written to trial.json: the writer had stopped"
            );
        }
        self.recorder.finish()
    }
}
