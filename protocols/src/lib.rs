//! Measurement protocols of the trunk-bending machine and the analysis of what they measure.
//!
//! A *protocol* (idle, static hold, cyclic flexion, torque ramp) is a pure step function
//! `(state, sample, now) -> setpoint`; the *analysis* turns a recorded trial into the paper's
//! torque-angle characteristic (eq. 2 fit per flexion/extension *branch*) and stiffness figures.
//!
//! This crate does no I/O, reads no clock and starts no thread.
#![deny(missing_docs)]
