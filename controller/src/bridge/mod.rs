//! Between the CANopen master and the controller's words: PDO values in, one [`Sample`] per
//! cycle out; drive commands in, RPDO values out. Pure: fed with master events and cycle numbers.
//!
//! [`Sample`]: protocols::Sample

mod assembler;
mod signals;

pub use assembler::{SampleAssembler, SimValues};
pub use signals::{DriveSlots, DriveTargets, SIM_PREFIX, Signals, SignalsError, Slot, sim_columns};
