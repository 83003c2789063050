//! The emulated CiA 402 drive's frame handler (NMT, SDO server, RPDO, SYNC): no frame sequence
//! panics it.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    sim_plant::nodes::fuzz_one(data);
});
