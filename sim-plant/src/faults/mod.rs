//! Fault injection: what can go wrong with the machine, when, and for how long.
//!
//! A [`ScheduledFault`] is one [`Fault`] with the SYNC cycle it starts at (`at`, cycle 1 is the
//! first SYNC; 0: as soon as possible) and how many cycles it lasts (`for`; absent: until
//! cleared; one-shot faults such as a garbage burst ignore it). The same fault is written three
//! ways, all parsed into the one type:
//!
//! - on the command line and the control channel: `KIND[:key=value,...]`, e.g.
//!   `silence:node=drive_a,at=100,for=50` or `gauge-offset:axis=a,nm=2.5`;
//! - in a TOML scenario file: `[[fault]]` tables with `kind = "..."` and the same keys.
//!
//! An example: `sim-plant/src/faults/example-scenario.toml`. [`FaultEngine`] only keeps the
//! schedule; [`crate::nodes::SimMachine`] applies the effects on
//! the bus, and names every start and end in the plant's log.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::physics::MuscleSet;

/// An axis of the machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    /// Axis A (motor A, strain gauge A).
    A,
    /// Joint B (motor B, strain gauge B).
    B,
}

impl Axis {
    /// 0 for A, 1 for B.
    pub fn index(self) -> usize {
        match self {
            Self::A => 0,
            Self::B => 1,
        }
    }
}

/// A channel of the sensor node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Channel {
    /// Strain gauge A.
    TorqueA,
    /// Strain gauge B.
    TorqueB,
    /// Angle sensor phi_A.
    AngleA,
    /// Angle sensor phi_B.
    AngleB,
    /// Angle sensor phi_S.
    AngleS,
}

impl Channel {
    /// Position in 0x7130:1..=5 minus one.
    pub fn index(self) -> usize {
        match self {
            Self::TorqueA => 0,
            Self::TorqueB => 1,
            Self::AngleA => 2,
            Self::AngleB => 3,
            Self::AngleS => 4,
        }
    }
}

fn one() -> u8 {
    1
}
/// Most frames one burst (garbage, unknown) or one babbling cycle may add; a 1 Mbit/s bus carries
/// about 160 frames in a 20 ms cycle, so this is far past saturation already.
pub const MAX_FRAMES: u32 = 10_000;

fn default_count() -> u32 {
    20
}
fn default_babble_cob() -> u16 {
    0x001
}
fn default_per_cycle() -> u32 {
    50
}
fn default_drive_fault() -> u16 {
    0x2310
}
fn yes() -> bool {
    true
}
fn default_stimulation() -> f64 {
    0.02
}

/// One thing that goes wrong.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Fault {
    /// The node's transmitter goes quiet (no heartbeat, PDO, SDO response or EMCY); it still
    /// receives.
    Silence {
        /// Bus map node name.
        node: String,
    },
    /// A sensor channel holds its last sample (a stuck ADC): the TPDO keeps coming, unchanged.
    Freeze {
        /// Which channel.
        channel: Channel,
    },
    /// A TPDO of a node is not sent: the values it carries go stale.
    Stale {
        /// Bus map node name.
        node: String,
        /// TPDO number 1..=4.
        #[serde(default = "one")]
        tpdo: u8,
    },
    /// A strain gauge reads this much more.
    GaugeOffset {
        /// Which gauge.
        axis: Axis,
        /// Offset, N m.
        nm: f64,
    },
    /// A strain gauge drifts.
    GaugeDrift {
        /// Which gauge.
        axis: Axis,
        /// Drift, N m/s.
        nm_per_s: f64,
    },
    /// The drive's power stage produces this torque regardless of its loop and of 0x6072 (a
    /// current-loop glitch), up to the hardware peak.
    TorqueSpike {
        /// Which drive.
        axis: Axis,
        /// Torque, N m.
        nm: f64,
    },
    /// A spastic subject: the neural stimulation of `muscles` rising from `from` at `per_s` up
    /// to `max` (the physics' Hatze activation follows it; sect. 2.5.5, MODEL.md).
    Spastic {
        /// Stimulation at the start (the paper's 0.02).
        #[serde(default = "default_stimulation")]
        from: f64,
        /// Rise, 1/s.
        per_s: f64,
        /// Ceiling, 0..=1.
        max: f64,
        /// Which muscles: `dorsal` (the extensors, default), `ventral` or `all`.
        #[serde(default)]
        muscles: MuscleSet,
    },
    /// The drive faults with this EMCY code.
    DriveFault {
        /// Bus map node name.
        node: String,
        /// EMCY error code (default 0x2310 over-current).
        #[serde(default = "default_drive_fault")]
        code: u16,
    },
    /// A burst of random frames (random ids, lengths and data).
    Garbage {
        /// Frames.
        #[serde(default = "default_count")]
        count: u32,
    },
    /// A burst of well-formed frames no node of the bus map uses (extended ids, LSS, remote
    /// frames, unused COB-IDs).
    Unknown {
        /// Frames.
        #[serde(default = "default_count")]
        count: u32,
    },
    /// A node's TPDOs arrive this many SYNC cycles late.
    DelayPdo {
        /// Bus map node name.
        node: String,
        /// Delay, SYNC cycles.
        delay: u32,
    },
    /// The plant answers each SYNC this much later in wall time (lock-step: a loaded host or a
    /// slow plant computer; the plant's own time is unchanged).
    Lag {
        /// Wall-clock delay of the answers, ms.
        ms: u32,
    },
    /// A babbling node floods the bus with a high-priority COB-ID every cycle.
    Babble {
        /// The COB-ID it sends (default 0x001).
        #[serde(default = "default_babble_cob")]
        cob_id: u16,
        /// Frames per SYNC cycle.
        #[serde(default = "default_per_cycle")]
        per_cycle: u32,
    },
    /// The node loses power for a moment and boots again: its boot-up message, then
    /// pre-operational with its settings (0x1017, ...) and its application's state lost.
    Reboot {
        /// Bus map node name.
        node: String,
    },
    /// The e-stop is pressed (or released).
    Estop {
        /// Pressed.
        #[serde(default = "yes")]
        pressed: bool,
    },
}

impl Fault {
    /// The kind as written (`silence`, `gauge-offset`, ...).
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Silence { .. } => "silence",
            Self::Freeze { .. } => "freeze",
            Self::Stale { .. } => "stale",
            Self::GaugeOffset { .. } => "gauge-offset",
            Self::GaugeDrift { .. } => "gauge-drift",
            Self::TorqueSpike { .. } => "torque-spike",
            Self::Spastic { .. } => "spastic",
            Self::DriveFault { .. } => "drive-fault",
            Self::Garbage { .. } => "garbage",
            Self::Unknown { .. } => "unknown",
            Self::DelayPdo { .. } => "delay-pdo",
            Self::Babble { .. } => "babble",
            Self::Lag { .. } => "lag",
            Self::Estop { .. } => "estop",
            Self::Reboot { .. } => "reboot",
        }
    }

    /// Whether it happens once (a burst, a fault) rather than lasting.
    pub fn is_one_shot(&self) -> bool {
        matches!(
            self,
            Self::DriveFault { .. }
                | Self::Garbage { .. }
                | Self::Unknown { .. }
                | Self::Reboot { .. }
        )
    }
}

/// A fault and its time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScheduledFault {
    /// SYNC cycle it starts at (1 = the first SYNC); 0: as soon as possible.
    #[serde(default, alias = "at")]
    pub at_cycle: u64,
    /// Cycles it lasts; absent: until cleared.
    #[serde(default, alias = "for")]
    pub cycles: Option<u64>,
    /// What.
    #[serde(flatten)]
    pub fault: Fault,
}

impl fmt::Display for ScheduledFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let json = serde_json::to_string(&self.fault).unwrap_or_default();
        write!(f, "{} {json}", self.fault.kind())?;
        if self.at_cycle > 0 {
            write!(f, " at cycle {}", self.at_cycle)?;
        }
        if let Some(c) = self.cycles {
            write!(f, " for {c} cycles")?;
        }
        Ok(())
    }
}

/// Why a fault or scenario was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FaultError {
    /// A `KIND:key=value` spec did not parse.
    #[error("fault {spec:?}: {why}")]
    Spec {
        /// The text.
        spec: String,
        /// What is wrong.
        why: String,
    },
    /// A scenario file did not parse.
    #[error("scenario: {0}")]
    Scenario(String),
    /// A value that names nothing (an unknown node, a bad TPDO number).
    #[error("fault {kind}: {why}")]
    Invalid {
        /// The fault's kind.
        kind: &'static str,
        /// What is wrong.
        why: String,
    },
}

fn scalar(text: &str) -> toml::Value {
    let t = text.trim();
    if let Some(hex) = t.strip_prefix("0x").or_else(|| t.strip_prefix("0X"))
        && let Ok(v) = i64::from_str_radix(hex, 16)
    {
        return toml::Value::Integer(v);
    }
    if let Ok(v) = t.parse::<i64>() {
        return toml::Value::Integer(v);
    }
    if let Ok(v) = t.parse::<f64>() {
        return toml::Value::Float(v);
    }
    match t {
        "true" => toml::Value::Boolean(true),
        "false" => toml::Value::Boolean(false),
        _ => toml::Value::String(t.to_string()),
    }
}

/// Parse `KIND[:key=value,...]` (command line, control channel).
pub fn parse_spec(spec: &str) -> Result<ScheduledFault, FaultError> {
    let err = |why: String| FaultError::Spec {
        spec: spec.to_string(),
        why,
    };
    let (kind, rest) = spec.trim().split_once(':').unwrap_or((spec.trim(), ""));
    let mut table = toml::Table::new();
    table.insert("kind".into(), toml::Value::String(kind.trim().to_string()));
    for pair in rest.split(',').filter(|p| !p.trim().is_empty()) {
        let (k, v) = pair
            .split_once('=')
            .ok_or_else(|| err(format!("{pair:?} is not key=value")))?;
        table.insert(k.trim().to_string(), scalar(v));
    }
    // Integers where a float is expected are floats.
    let value = toml::Value::Table(table.clone());
    match value.try_into::<ScheduledFault>() {
        Ok(f) => Ok(f),
        Err(first) => {
            for (_, v) in table.iter_mut() {
                if let toml::Value::Integer(i) = *v {
                    *v = toml::Value::Float(i as f64);
                }
            }
            for key in [
                "at",
                "at_cycle",
                "for",
                "cycles",
                "count",
                "per_cycle",
                "tpdo",
                "code",
                "delay",
                "ms",
            ] {
                if let Some(toml::Value::Float(f)) = table.get(key).cloned() {
                    table.insert(key.into(), toml::Value::Integer(f as i64));
                }
            }
            toml::Value::Table(table)
                .try_into::<ScheduledFault>()
                .map_err(|_| err(first.to_string()))
        }
    }
}

/// A scenario file: `[[fault]]` entries.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// The faults in any order.
    #[serde(rename = "fault", default)]
    pub faults: Vec<ScheduledFault>,
}

impl Scenario {
    /// Parse a scenario file's text.
    pub fn from_toml(text: &str) -> Result<Self, FaultError> {
        toml::from_str(text).map_err(|e| FaultError::Scenario(e.to_string()))
    }
}

/// Identifies an active fault.
pub type FaultId = u64;

/// A fault that started or ended.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultChange {
    /// Its id.
    pub id: FaultId,
    /// What.
    pub fault: Fault,
}

/// The schedule: pending faults, and active ones with their end.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FaultEngine {
    next_id: FaultId,
    pending: Vec<(FaultId, ScheduledFault)>,
    active: Vec<(FaultId, Fault, Option<u64>)>,
}

impl FaultEngine {
    /// An empty schedule.
    pub fn new() -> Self {
        Self::default()
    }

    /// Add a fault; its id.
    pub fn add(&mut self, fault: ScheduledFault) -> FaultId {
        self.next_id += 1;
        self.pending.push((self.next_id, fault));
        self.next_id
    }

    /// The active faults.
    pub fn active(&self) -> impl Iterator<Item = &Fault> {
        self.active.iter().map(|(_, f, _)| f)
    }

    /// Faults waiting for their cycle.
    pub fn pending(&self) -> impl Iterator<Item = &ScheduledFault> {
        self.pending.iter().map(|(_, f)| f)
    }

    /// End every active fault and drop the pending ones; what ended.
    pub fn clear(&mut self) -> Vec<FaultChange> {
        self.pending.clear();
        self.active
            .drain(..)
            .map(|(id, fault, _)| FaultChange { id, fault })
            .collect()
    }

    /// At SYNC cycle `cycle`: the faults that end, then those that start (in id order).
    pub fn poll(&mut self, cycle: u64) -> (Vec<FaultChange>, Vec<FaultChange>) {
        let mut ended = vec![];
        self.active.retain(|(id, fault, until)| {
            let over = until.is_some_and(|u| cycle >= u);
            if over {
                ended.push(FaultChange {
                    id: *id,
                    fault: fault.clone(),
                });
            }
            !over
        });
        let mut started = vec![];
        let mut i = 0;
        while i < self.pending.len() {
            if self.pending[i].1.at_cycle <= cycle {
                let (id, sf) = self.pending.remove(i);
                if !sf.fault.is_one_shot() {
                    let until = sf.cycles.map(|c| cycle.saturating_add(c));
                    self.active.push((id, sf.fault.clone(), until));
                }
                started.push(FaultChange {
                    id,
                    fault: sf.fault,
                });
            } else {
                i += 1;
            }
        }
        (ended, started)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_and_scenarios_parse_to_the_same_fault() {
        let a = parse_spec("silence:node=drive_a,at=100,for=50").unwrap();
        assert_eq!(
            a,
            ScheduledFault {
                at_cycle: 100,
                cycles: Some(50),
                fault: Fault::Silence {
                    node: "drive_a".into()
                }
            }
        );
        let s = Scenario::from_toml(
            "[[fault]]\nat_cycle = 100\ncycles = 50\nkind = \"silence\"\nnode = \"drive_a\"\n",
        )
        .unwrap();
        assert_eq!(s.faults, vec![a]);
        assert_eq!(
            parse_spec("gauge-offset:axis=a,nm=2").unwrap().fault,
            Fault::GaugeOffset {
                axis: Axis::A,
                nm: 2.0
            }
        );
        assert_eq!(
            parse_spec("drive-fault:node=drive_b,code=0x7121")
                .unwrap()
                .fault,
            Fault::DriveFault {
                node: "drive_b".into(),
                code: 0x7121
            }
        );
        assert_eq!(
            parse_spec("garbage").unwrap().fault,
            Fault::Garbage { count: 20 }
        );
        assert!(parse_spec("silence").is_err());
        assert!(parse_spec("explode:node=x").is_err());
        assert!(parse_spec("silence:node").is_err());
    }

    #[test]
    fn example_scenario_parses() {
        let s = Scenario::from_toml(include_str!("example-scenario.toml")).unwrap();
        assert_eq!(s.faults.len(), 5);
        assert_eq!(s.faults[3].fault.kind(), "drive-fault");
        assert_eq!(
            s.faults[4].fault,
            Fault::Reboot {
                node: "instrument".into()
            }
        );
        assert!(s.faults[4].fault.is_one_shot());
        assert!(Scenario::from_toml("[[fault]]\nkind = \"silence\"\nnode = 3\n").is_err());
    }

    #[test]
    fn engine_starts_and_ends_on_cycles() {
        let mut e = FaultEngine::new();
        e.add(parse_spec("freeze:channel=torque_a,at=3,for=2").unwrap());
        e.add(parse_spec("garbage:count=5,at=4").unwrap());
        assert_eq!(e.poll(2), (vec![], vec![]));
        let (ended, started) = e.poll(3);
        assert!(ended.is_empty());
        assert_eq!(started.len(), 1);
        let (_, started) = e.poll(4);
        assert_eq!(started[0].fault, Fault::Garbage { count: 5 });
        assert_eq!(e.active().count(), 1);
        let (ended, _) = e.poll(5);
        assert_eq!(ended.len(), 1);
        assert_eq!(e.active().count(), 0);
    }
}
