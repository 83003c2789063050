//! Node ids and the COB-IDs of the predefined connection set (CiA 301 §7.3.5).

use std::fmt;

use crate::frame::{CanFrame, Id, MAX_DLC, StandardId};

/// A CANopen node id, always in `1..=127` (CiA 301 §7.3.5; 0 addresses "all nodes" in NMT only).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct NodeId(u8);

/// A number outside `1..=127` was given as a node id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("node id {0} is outside 1..=127")]
pub struct NodeIdError(pub u8);

impl NodeId {
    /// Smallest node id.
    pub const MIN: u8 = 1;
    /// Largest node id.
    pub const MAX: u8 = 127;

    /// A node id from a number, checked to be in `1..=127`.
    pub const fn new(raw: u8) -> Result<Self, NodeIdError> {
        if raw >= Self::MIN && raw <= Self::MAX {
            Ok(Self(raw))
        } else {
            Err(NodeIdError(raw))
        }
    }

    /// The number, `1..=127`.
    pub const fn get(self) -> u8 {
        self.0
    }
}

impl TryFrom<u8> for NodeId {
    type Error = NodeIdError;
    fn try_from(raw: u8) -> Result<Self, NodeIdError> {
        Self::new(raw)
    }
}

impl fmt::Display for NodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// NMT command COB-ID (CiA 301 §7.2.8.3.1).
pub const COB_NMT: u16 = 0x000;
/// SYNC COB-ID (object 0x1005, CiA 301 §7.2.5).
pub const COB_SYNC: u16 = 0x080;
/// EMCY base: `0x080 + node` (object 0x1014, CiA 301 §7.2.7).
pub const COB_EMCY: u16 = 0x080;
/// TPDO1..4 bases: `base + node` (objects 0x1800..0x1803 sub 1).
pub const COB_TPDO: [u16; 4] = [0x180, 0x280, 0x380, 0x480];
/// RPDO1..4 bases: `base + node` (objects 0x1400..0x1403 sub 1).
pub const COB_RPDO: [u16; 4] = [0x200, 0x300, 0x400, 0x500];
/// SDO server-to-client (response) base: `0x580 + node` (object 0x1200 sub 2).
pub const COB_SDO_TX: u16 = 0x580;
/// SDO client-to-server (request) base: `0x600 + node` (object 0x1200 sub 1).
pub const COB_SDO_RX: u16 = 0x600;
/// NMT error control (heartbeat, boot-up) base: `0x700 + node` (CiA 301 §7.2.8.3.2).
pub const COB_HEARTBEAT: u16 = 0x700;

/// What a COB-ID of the predefined connection set carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CobFunction {
    /// NMT command.
    Nmt,
    /// SYNC.
    Sync,
    /// Emergency of a node.
    Emcy(NodeId),
    /// TPDO `n` (1..=4) of a node.
    Tpdo(u8, NodeId),
    /// RPDO `n` (1..=4) of a node.
    Rpdo(u8, NodeId),
    /// SDO response from a node's server.
    SdoResponse(NodeId),
    /// SDO request to a node's server.
    SdoRequest(NodeId),
    /// Heartbeat or boot-up of a node.
    Heartbeat(NodeId),
}

/// EMCY COB-ID of a node.
pub const fn emcy_cob_id(node: NodeId) -> u16 {
    COB_EMCY + node.0 as u16
}

/// Default TPDO COB-ID of a node, `pdo` 1..=4 (others give `None`).
pub const fn tpdo_cob_id(pdo: u8, node: NodeId) -> Option<u16> {
    match pdo {
        1..=4 => Some(COB_TPDO[(pdo - 1) as usize] + node.0 as u16),
        _ => None,
    }
}

/// Default RPDO COB-ID of a node, `pdo` 1..=4 (others give `None`).
pub const fn rpdo_cob_id(pdo: u8, node: NodeId) -> Option<u16> {
    match pdo {
        1..=4 => Some(COB_RPDO[(pdo - 1) as usize] + node.0 as u16),
        _ => None,
    }
}

/// SDO response COB-ID of a node (server to client).
pub const fn sdo_response_cob_id(node: NodeId) -> u16 {
    COB_SDO_TX + node.0 as u16
}

/// SDO request COB-ID of a node (client to server).
pub const fn sdo_request_cob_id(node: NodeId) -> u16 {
    COB_SDO_RX + node.0 as u16
}

/// Heartbeat / boot-up COB-ID of a node.
pub const fn heartbeat_cob_id(node: NodeId) -> u16 {
    COB_HEARTBEAT + node.0 as u16
}

/// The function of an 11-bit COB-ID in the predefined connection set, `None` outside it.
pub fn classify(cob_id: u16) -> Option<CobFunction> {
    match cob_id {
        COB_NMT => return Some(CobFunction::Nmt),
        COB_SYNC => return Some(CobFunction::Sync),
        _ => {}
    }
    let node = NodeId::new((cob_id & 0x7F) as u8).ok()?;
    let f = match cob_id & 0x780 {
        0x080 => CobFunction::Emcy(node),
        0x180 => CobFunction::Tpdo(1, node),
        0x200 => CobFunction::Rpdo(1, node),
        0x280 => CobFunction::Tpdo(2, node),
        0x300 => CobFunction::Rpdo(2, node),
        0x380 => CobFunction::Tpdo(3, node),
        0x400 => CobFunction::Rpdo(3, node),
        0x480 => CobFunction::Tpdo(4, node),
        0x500 => CobFunction::Rpdo(4, node),
        0x580 => CobFunction::SdoResponse(node),
        0x600 => CobFunction::SdoRequest(node),
        0x700 => CobFunction::Heartbeat(node),
        _ => return None,
    };
    Some(f)
}

/// A standard data frame from a COB-ID and up to 8 bytes. The id is masked to 11 bits and the
/// payload cut to 8 bytes, so this cannot fail; callers pass CANopen ids built from a [`NodeId`].
pub(crate) fn std_frame(cob_id: u16, payload: &[u8]) -> CanFrame {
    let id = StandardId::new(cob_id & 0x7FF).unwrap_or(StandardId::ZERO);
    let n = payload.len().min(MAX_DLC);
    match CanFrame::data(Id::Standard(id), &payload[..n]) {
        Ok(f) => f,
        Err(_) => unreachable!("payload is at most 8 bytes"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn node_id_range() {
        assert_eq!(NodeId::new(0), Err(NodeIdError(0)));
        assert_eq!(NodeId::new(128), Err(NodeIdError(128)));
        assert_eq!(NodeId::new(1).map(NodeId::get), Ok(1));
        assert_eq!(NodeId::new(127).map(NodeId::get), Ok(127));
    }

    proptest! {
        #[test]
        fn cob_ids_round_trip(n in 1u8..=127, pdo in 1u8..=4) {
            let node = NodeId::new(n).unwrap();
            prop_assert_eq!(classify(emcy_cob_id(node)), Some(CobFunction::Emcy(node)));
            prop_assert_eq!(classify(tpdo_cob_id(pdo, node).unwrap()), Some(CobFunction::Tpdo(pdo, node)));
            prop_assert_eq!(classify(rpdo_cob_id(pdo, node).unwrap()), Some(CobFunction::Rpdo(pdo, node)));
            prop_assert_eq!(classify(sdo_response_cob_id(node)), Some(CobFunction::SdoResponse(node)));
            prop_assert_eq!(classify(sdo_request_cob_id(node)), Some(CobFunction::SdoRequest(node)));
            prop_assert_eq!(classify(heartbeat_cob_id(node)), Some(CobFunction::Heartbeat(node)));
        }

        #[test]
        fn classify_never_panics(cob in any::<u16>()) {
            let _ = classify(cob);
        }
    }

    #[test]
    fn outside_the_connection_set() {
        assert_eq!(classify(0x100), None);
        assert_eq!(classify(0x180), None); // node 0
        assert_eq!(classify(0x7E5), None); // LSS
        assert_eq!(classify(0x000), Some(CobFunction::Nmt));
        assert_eq!(classify(0x080), Some(CobFunction::Sync));
    }
}
