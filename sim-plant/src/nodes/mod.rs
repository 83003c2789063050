//! Sans-IO emulations of the machine's CANopen nodes, as real nodes behave, and the machine that
//! couples them to the physics.
//!
//! - [`od`]: the object dictionary as a table (types, access, ranges) and its checks.
//! - [`sdo_server`]: the SDO server (expedited and segmented), on firmware-bridge's codec.
//! - [`node`]: [`CanopenNode`], the CiA 301 slave every node shares (NMT, heartbeat producer and
//!   consumer, SDO, PDOs on SYNC, EMCY) around an [`node::Application`].
//! - [`drive`]: the CiA 402 servo drive (drive A, drive B). [`sensor`]: the sensor node.
//!   [`instrument`]: the simulation-only instrument node. [`prng`]: the seeded noise source.
//! - [`machine`]: [`SimMachine`], all of them and the physics, with the fault effects.
//! - [`eds`]: CiA 306 EDS files rendered from the nodes' tables.
//!
//! Nothing here reads a clock or touches a bus: frames and `now` go in through `handle_frame`,
//! `handle_timeout` and `advance`; frames come out of `poll_transmit`.

pub mod drive;
pub mod eds;
pub mod instrument;
pub mod machine;
pub mod node;
pub mod od;
pub mod prng;
pub mod sdo_server;
pub mod sensor;

pub use machine::{MachineConfig, MachineError, NodeRef, SimMachine};
pub use node::CanopenNode;

use std::time::Duration;

use firmware_bridge::busmap::{BusMap, NodeRole};
use firmware_bridge::frame::{CanFrame, RawFrame};

/// Drive A of the built-in bus map as a lone node, booted at time zero (tests, fuzzing).
pub fn builtin_drive_a() -> Option<CanopenNode<drive::DriveApp>> {
    let map = BusMap::builtin();
    let section = map.node(NodeRole::DriveA)?;
    let mut node = CanopenNode::new(
        section,
        drive::DriveApp::new(NodeRole::DriveA.name(), drive::DriveConfig::default()),
    )
    .ok()?;
    node.with_app(Duration::ZERO, |app, _| app.power_on());
    node.boot(Duration::ZERO);
    Some(node)
}

/// One fuzz input for a drive node's frame handler (wire it into a cargo-fuzz target as
/// `fuzz_target!(|data: &[u8]| sim_plant::nodes::fuzz_one(data))`).
///
/// The bytes are read as a sequence of records `[id_lo, id_hi | flags, len, data...]` (13 bits
/// of id, flags bit 5 extended / bit 6 remote, bit 7 "advance 20 ms"); each becomes a frame fed
/// to drive A, interleaved with physics-free time steps. Must never panic.
pub fn fuzz_one(data: &[u8]) {
    let Some(mut node) = builtin_drive_a() else {
        return;
    };
    let mut now = Duration::ZERO;
    let mut rest = data;
    while rest.len() >= 3 {
        let can_id = u32::from(rest[0]) | u32::from(rest[1] & 0x1F) << 8;
        let flags = rest[1];
        let len = usize::from(rest[2] % 9);
        let take = len.min(rest.len() - 3);
        let mut raw = RawFrame {
            can_id: can_id & 0x7FF,
            len: take as u8,
            ..RawFrame::default()
        };
        if flags & 0x20 != 0 {
            raw.can_id = can_id | firmware_bridge::frame::EFF_FLAG;
        }
        if flags & 0x40 != 0 {
            raw.can_id |= firmware_bridge::frame::RTR_FLAG;
        }
        raw.data[..take].copy_from_slice(&rest[3..3 + take]);
        rest = &rest[3 + take..];
        if let Ok(frame) = CanFrame::from_raw(&raw) {
            node.handle_frame(&frame, now);
        }
        if flags & 0x80 != 0 {
            now += Duration::from_millis(20);
            node.with_app(now, |app, c| {
                let _ = app.command(0.02, c);
                app.update(0.0, 0.0, 0.0, 0.02, c);
            });
            node.handle_timeout(now);
        }
        while node.poll_transmit().is_some() {}
    }
}
