//! A *setpoint*: what a protocol asks of the two drives for the next cycle, before the safety
//! supervisor filters it. Also the *phase* every recorded row is labelled with.

use serde::{Deserialize, Serialize};

/// The label of a recorded row (DESIGN.md, `samples.csv` column `phase`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// No force applied: the investigator moves the table by hand.
    #[default]
    Idle,
    /// Static hold of a position.
    Hold,
    /// Cyclic flexion: moving towards the flexion amplitude.
    Flexion,
    /// Cyclic flexion: moving back towards neutral.
    Extension,
    /// Torque ramp (the paper's simulation protocol, sect. 2.5.12).
    Ramp,
    /// Stopping: torque removed after a trip or at the end.
    Stop,
}

impl Phase {
    /// The word written in `samples.csv`.
    pub fn as_str(self) -> &'static str {
        match self {
            Phase::Idle => "idle",
            Phase::Hold => "hold",
            Phase::Flexion => "flexion",
            Phase::Extension => "extension",
            Phase::Ramp => "ramp",
            Phase::Stop => "stop",
        }
    }

    /// Parse the word written in `samples.csv`.
    pub fn parse(word: &str) -> Option<Phase> {
        Some(match word.trim() {
            "idle" => Phase::Idle,
            "hold" => Phase::Hold,
            "flexion" => Phase::Flexion,
            "extension" => Phase::Extension,
            "ramp" => Phase::Ramp,
            "stop" => Phase::Stop,
            _ => return None,
        })
    }
}

/// What one axis is asked to do. Each variant maps to one CiA 402 mode of the drive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub enum AxisSetpoint {
    /// Power stage off (switch on disabled): no torque at all.
    #[default]
    Disabled,
    /// Cyclic synchronous torque (CST): this torque at the shaft, N m. Zero torque is idle mode.
    Torque {
        /// Target torque, N m.
        torque_nm: f64,
    },
    /// Cyclic synchronous position (CSP): be at this angle at the next SYNC.
    Position {
        /// Target angle, deg.
        angle_deg: f64,
        /// The trajectory's velocity at this point, deg/s (feed-forward and for the supervisor's
        /// velocity bound).
        velocity_deg_s: f64,
    },
    /// Profile position (PP): move to this angle with the drive's own profile (motor B set-up).
    Profile {
        /// Target angle, deg.
        angle_deg: f64,
        /// Profile velocity, deg/s.
        velocity_deg_s: f64,
    },
}

/// A protocol's request for the next cycle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Setpoint {
    /// Motor A (flexion/extension).
    pub a: AxisSetpoint,
    /// Motor B (length).
    pub b: AxisSetpoint,
    /// Label of this cycle's row.
    pub phase: Phase,
    /// Repetition counter (cyclic protocols; 0 elsewhere).
    pub cycle_index: u32,
    /// Raise the sync pulse output this cycle (start of a measurement, paper sect. 2.3.5).
    pub sync_pulse: bool,
}
