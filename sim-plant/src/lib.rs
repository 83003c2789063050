//! The virtual plant: the trunk-bending machine with a subject in it, as the controller sees it.
//!
//! `physics` is the pure model (machine mechanics and a reduced musculoskeletal lumbar spine after
//! the paper's sect. 2.5); it does no I/O and reads no clock. The plant speaks only CAN: nothing here
//! is known to the controller except through the bus.
#![deny(missing_docs)]
