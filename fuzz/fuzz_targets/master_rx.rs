//! Arbitrary frame sequences fed to the CANopen master configured from the machine's bus map.
#![no_main]

use std::{sync::LazyLock, time::Duration};

use firmware_bridge::{
    busmap::BusMap,
    canopen::{Master, MasterConfig},
    frame::CanFrame,
};
use libfuzzer_sys::fuzz_target;

/// Parsed once: the bus map is not what this target fuzzes.
static CONFIG: LazyLock<Option<MasterConfig>> =
    LazyLock::new(|| BusMap::builtin().master_config(true).ok());

fuzz_target!(|data: &[u8]| {
    let Some(config) = CONFIG.clone() else {
        return;
    };
    let mut master = Master::new(config);
    master.start(Duration::ZERO);
    let mut now = Duration::ZERO;
    for chunk in data.chunks(11) {
        if chunk.len() < 3 {
            break;
        }
        let id = u16::from_le_bytes([chunk[0], chunk[1]]) & 0x7FF;
        let len = usize::from(chunk[2] % 9).min(chunk.len() - 3);
        if let Ok(f) = CanFrame::std(id, &chunk[3..3 + len]) {
            let _ = master.handle_frame(&f, now);
        }
        now += Duration::from_millis(u64::from(chunk[0] % 50));
        master.handle_timeout(now);
        while master.poll_transmit().is_some() {}
        while master.poll_event().is_some() {}
    }
});
