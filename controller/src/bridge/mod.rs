//! Between the CANopen master and the controller's words: PDO values in, one [`Sample`] per
//! cycle out; drive commands in, RPDO values out. Pure: fed with master events and cycle numbers.
//!
//! [`Sample`]: protocols::Sample

mod assembler;
mod signals;

pub use assembler::SampleAssembler;
pub use signals::{DriveSlots, DriveTargets, Signals, SignalsError, Slot};
