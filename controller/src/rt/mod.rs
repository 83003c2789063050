//! Keeping time: absolute deadlines, overrun counting, and a real-time thread where the system
//! permits. The cycle logic itself never reads a clock; it is handed `now`.

pub mod bus_watch;
mod clock;
mod cycle_loop;
mod pacer;
mod thread;

pub use clock::MonotonicClock;
pub use cycle_loop::{CycleHandler, CycleInfo, CycleLoop, Decision, LoopReport, Timing};
pub use pacer::{Pacer, Wake};
pub use thread::{LOOP_PRIORITY, RtSetup, spawn_rt};
