//! Raw frames, PDOs of the machine's bus map, SDO responses and requests, EMCY: no input panics.
#![no_main]

use firmware_bridge::canopen::MasterConfig;
use firmware_bridge::{
    busmap::BusMap,
    canopen::{
        emcy::Emergency,
        sdo::{SdoRequest, SdoResponse},
    },
    frame::{CanFrame, RawFrame},
};
use libfuzzer_sys::fuzz_target;
use std::sync::LazyLock;

/// Parsed once: the bus map is not what this target fuzzes.
static CONFIG: LazyLock<Option<MasterConfig>> =
    LazyLock::new(|| BusMap::builtin().master_config(true).ok());

fuzz_target!(|data: &[u8]| {
    if data.len() < 13 {
        return;
    }
    let mut payload = [0u8; 8];
    payload.copy_from_slice(&data[5..13]);
    let raw = RawFrame {
        can_id: u32::from_le_bytes([data[0], data[1], data[2], data[3]]),
        len: data[4],
        pad: [0; 3],
        data: payload,
    };
    let _ = CanFrame::from_raw(&raw);
    let body = &data[13..];
    let _ = SdoResponse::decode(&payload);
    let _ = SdoRequest::decode(&payload);
    let _ = Emergency::decode(body);
    if let Some(config) = CONFIG.as_ref() {
        for pdo in config.tpdos.iter().chain(&config.rpdos) {
            let _ = pdo.mapping.unpack(&body[..body.len().min(8)]);
        }
    }
});
