//! The measurement protocols of the trunk-bending machine, and the sample and setpoint they speak.
//!
//! A *protocol* (idle, B set-up, static hold, cyclic flexion, torque ramp) is a pure step function
//! `(state, sample, now) -> setpoint`, its parameters a serde document with the paper's defaults.
//! The analysis of what they measure is the `analysis` crate.
//!
//! This crate does no I/O: it reads no clock, no file, and starts no thread.
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod examples;
/// The measurement protocols (idle, B set-up, static hold, cyclic flexion, torque ramp) as pure step functions.
pub mod protocol;
pub mod sample;
pub mod setpoint;

pub use sample::{DriveFeedback, DriveStatus, NodeState, PdoCopies, Sample};
pub use setpoint::{AxisSetpoint, Phase, Setpoint};
