//! Measurement protocols of the trunk-bending machine and the analysis of what they measure.
//!
//! A *protocol* (idle, static hold, cyclic flexion, torque ramp) is a pure step function
//! `(state, sample, now) -> setpoint`; the *analysis* turns a recorded trial into the paper's
//! torque-angle characteristic (eq. 2 fit per flexion/extension *branch*) and stiffness figures.
//!
//! This crate reads no clock and starts no thread; its only I/O is
//! [`analysis::trial::read_trial_dir`], the thin edge that opens a trial's `samples.csv`.
#![deny(missing_docs)]

pub mod analysis;
/// The measurement protocols (idle, B set-up, static hold, cyclic flexion, torque ramp) as pure step functions.
pub mod protocol;
pub mod sample;
pub mod setpoint;

pub use sample::{DriveFeedback, DriveStatus, Sample};
pub use setpoint::{AxisSetpoint, Phase, Setpoint};
