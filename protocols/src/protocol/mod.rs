//! The measurement protocols: pure step functions from a [`Sample`] to a [`Setpoint`].
//!
//! Words: a *protocol* is one measuring procedure of the paper's sect. 2.2 (idle, static hold,
//! cyclic flexion; the torque ramp of sect. 2.5.12; the set-up move of motor B); its *spec*
//! ([`ProtocolSpec`]) is its TOML description, validated and built against the subject's
//! [`SubjectSetup`] into a running [`Protocol`]. The controller calls [`Protocol::step`] once per
//! 50 Hz cycle with that cycle's sample and the supervisor's verdict ([`StepInput`]); the
//! setpoint it returns is for the next SYNC and still goes through the safety supervisor.
//!
//! [`ProtocolSpec`]: crate::protocol::ProtocolSpec
//! [`SubjectSetup`]: crate::protocol::SubjectSetup
//! [`Protocol`]: crate::protocol::Protocol
//! [`Protocol::step`]: crate::protocol::Protocol::step
//! [`StepInput`]: crate::protocol::StepInput
//!
//! Time comes only from the samples (`t_s`, else `cycle`); nothing here reads a clock, does I/O
//! or allocates in a step.
//!
//! ```
//! use protocols::protocol::{ProtocolSpec, StepInput, SubjectSetup};
//! use protocols::Sample;
//!
//! let spec = ProtocolSpec::from_toml("protocol = \"cyclic_flexion\"\nrepetitions = 2\n")?;
//! let subject = SubjectSetup {
//!     neutral_angle_a_deg: Some(-50.0),
//!     rom_flexion_angle_a_deg: Some(-10.0),
//!     rom_extension_angle_a_deg: None,
//!     length_b_deg: 0.0,
//! };
//! let mut protocol = spec.build(&subject)?;
//! let sample = Sample { angle_a_deg: Some(-50.0), ..Sample::default() };
//! let setpoint = protocol.step(&StepInput { sample: &sample, warning: false, stop_requested: false, paused: false });
//! assert_eq!(protocol.progress().cycles_total, 2);
//! # let _ = setpoint;
//! # Ok::<(), protocols::protocol::ProtocolError>(())
//! ```

mod axis_b;
pub mod capture;
pub mod clock;
pub mod curve;
pub mod cyclic;
pub mod error;
pub mod hold;
pub mod idle;
pub mod length_setup;
pub mod limits;
pub mod ramp;
mod run;
pub mod scurve;
pub mod spec;
pub mod subject;

#[cfg(test)]
mod harness;
#[cfg(test)]
mod props;

pub use capture::{NeutralCapture, RomCapture};
pub use curve::{LengthCurve, MotorBMode};
pub use cyclic::{CyclicFlexion, CyclicFlexionParams};
pub use error::{ProtocolError, SubjectField};
pub use hold::{StaticHold, StaticHoldParams};
pub use idle::{Idle, IdleParams};
pub use length_setup::{LengthSetup, LengthSetupParams};
pub use ramp::{TorqueRamp, TorqueRampParams};
pub use spec::ProtocolSpec;
pub use subject::SubjectSetup;

use crate::sample::Sample;
use crate::setpoint::{Phase, Setpoint};

/// What one step of a protocol is given: this cycle's sample and the safety supervisor's view.
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a> {
    /// This cycle's sample.
    pub sample: &'a Sample,
    /// The supervisor's warning band is reached (default 90 % of the torque limit): the protocol
    /// reverses or holds instead of pushing on.
    pub warning: bool,
    /// The operator asked to stop: the protocol goes to its safe end and finishes.
    pub stop_requested: bool,
    /// The operator's pause, held for as long as it lasts: a pausable protocol
    /// ([`Protocol::pausable`]) holds (a moving table brakes with its bounded acceleration and
    /// jerk, then holds its angle; a torque ramp holds its torque) and, once it is false again,
    /// goes on where it stopped. Others ignore it.
    pub paused: bool,
}

/// How far a protocol has come.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// The phase of the latest setpoint.
    pub phase: Phase,
    /// The current repetition, 1-based (0 before the first and in set-up moves).
    pub cycle: u32,
    /// Repetitions in total (0 for protocols without repetitions).
    pub cycles_total: u32,
    /// Time since the protocol's first step, s.
    pub elapsed_s: f64,
    /// Estimate of the time left, s (`None` when the protocol runs until stopped).
    pub remaining_s: Option<f64>,
    /// How often the protocol reacted to the supervisor's warning (early reversals and paused
    /// starts of a flexion, released ramps, braked approaches, warnings while holding).
    pub warning_events: u32,
}

/// How a protocol ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// It ran to its end.
    Completed,
    /// The operator stopped it; it went to its safe end.
    Stopped,
    /// It did not reach its goal in time (the B set-up move); it went to its safe end.
    TimedOut,
}

/// A running protocol: a pure state machine stepped once per 50 Hz cycle.
pub trait Protocol: Send + std::fmt::Debug {
    /// Take this cycle's sample; return the setpoint for the next SYNC. After the protocol has
    /// finished it keeps returning its safe end (phase [`Phase::Stop`]).
    #[must_use]
    fn step(&mut self, input: &StepInput<'_>) -> Setpoint;

    /// How far the protocol has come.
    fn progress(&self) -> Progress;

    /// How the protocol ended (`None` while it runs).
    fn outcome(&self) -> Option<Outcome>;

    /// Whether [`StepInput::paused`] holds it (cyclic flexion, static hold, torque ramp); the
    /// others (idle, the B set-up move) have nothing to hold and ignore it.
    fn pausable(&self) -> bool {
        false
    }

    /// Whether the investigator guides the table by hand while it runs (idle: no force on A):
    /// the set-up captures (neutral, ROM) may run beside it (paper sect. 2.2).
    fn hand_guided(&self) -> bool {
        false
    }

    /// The protocol has ended (completed, stopped or timed out).
    fn is_finished(&self) -> bool {
        self.outcome().is_some()
    }
}
