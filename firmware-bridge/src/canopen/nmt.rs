//! NMT node control commands and the NMT states a node reports in its heartbeat
//! (CiA 301 §7.2.8.3.1 and §7.2.8.3.2).

use std::fmt;

use super::node_id::{COB_NMT, NodeId, heartbeat_cob_id, std_frame};
use crate::frame::CanFrame;

/// An NMT node control command (CiA 301 §7.2.8.3.1, command specifier byte).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NmtCommand {
    /// Start remote node: to Operational (0x01).
    Start,
    /// Stop remote node: to Stopped (0x02).
    Stop,
    /// Enter Pre-operational (0x80).
    EnterPreOperational,
    /// Reset node: application and communication (0x81).
    ResetNode,
    /// Reset communication (0x82).
    ResetCommunication,
}

impl NmtCommand {
    /// The command specifier byte.
    pub const fn to_byte(self) -> u8 {
        match self {
            Self::Start => 0x01,
            Self::Stop => 0x02,
            Self::EnterPreOperational => 0x80,
            Self::ResetNode => 0x81,
            Self::ResetCommunication => 0x82,
        }
    }

    /// The command for a specifier byte.
    pub const fn from_byte(b: u8) -> Result<Self, NmtError> {
        Ok(match b {
            0x01 => Self::Start,
            0x02 => Self::Stop,
            0x80 => Self::EnterPreOperational,
            0x81 => Self::ResetNode,
            0x82 => Self::ResetCommunication,
            _ => return Err(NmtError::UnknownCommand(b)),
        })
    }
}

/// Whom an NMT command addresses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NmtTarget {
    /// Every node (node id byte 0).
    All,
    /// One node.
    Node(NodeId),
}

/// The NMT state a node reports (heartbeat byte, CiA 301 §7.2.8.3.2.1, bit 7 masked).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NmtState {
    /// Boot-up message (0x00): the node has just initialised and enters Pre-operational.
    BootUp,
    /// Stopped (0x04).
    Stopped,
    /// Operational (0x05): PDOs flow.
    Operational,
    /// Pre-operational (0x7F): SDO and NMT only.
    PreOperational,
}

impl NmtState {
    /// The state byte.
    pub const fn to_byte(self) -> u8 {
        match self {
            Self::BootUp => 0x00,
            Self::Stopped => 0x04,
            Self::Operational => 0x05,
            Self::PreOperational => 0x7F,
        }
    }

    /// The state for a heartbeat byte; bit 7 (the node-guarding toggle) is ignored.
    pub const fn from_byte(b: u8) -> Result<Self, NmtError> {
        Ok(match b & 0x7F {
            0x00 => Self::BootUp,
            0x04 => Self::Stopped,
            0x05 => Self::Operational,
            0x7F => Self::PreOperational,
            _ => return Err(NmtError::UnknownState(b)),
        })
    }
}

impl fmt::Display for NmtState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::BootUp => "boot-up",
            Self::Stopped => "stopped",
            Self::Operational => "operational",
            Self::PreOperational => "pre-operational",
        })
    }
}

/// Why an NMT or heartbeat frame could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum NmtError {
    /// The frame has the wrong number of data bytes.
    #[error("NMT frame has {got} data bytes, expected {expected}")]
    WrongLength {
        /// Bytes expected.
        expected: usize,
        /// Bytes received.
        got: usize,
    },
    /// Unknown command specifier.
    #[error("unknown NMT command specifier {0:#04x}")]
    UnknownCommand(u8),
    /// Node id byte over 127.
    #[error("NMT node id {0} is outside 0..=127")]
    BadNodeId(u8),
    /// Unknown heartbeat state byte.
    #[error("unknown NMT state byte {0:#04x}")]
    UnknownState(u8),
}

/// The NMT command frame (COB-ID 0x000, 2 bytes).
pub fn encode_nmt(command: NmtCommand, target: NmtTarget) -> CanFrame {
    let node = match target {
        NmtTarget::All => 0,
        NmtTarget::Node(n) => n.get(),
    };
    std_frame(COB_NMT, &[command.to_byte(), node])
}

/// Decode the payload of an NMT command frame.
pub fn decode_nmt(payload: &[u8]) -> Result<(NmtCommand, NmtTarget), NmtError> {
    let [cs, node] = *payload else {
        return Err(NmtError::WrongLength {
            expected: 2,
            got: payload.len(),
        });
    };
    let command = NmtCommand::from_byte(cs)?;
    let target = match node {
        0 => NmtTarget::All,
        n => NmtTarget::Node(NodeId::new(n).map_err(|_| NmtError::BadNodeId(n))?),
    };
    Ok((command, target))
}

/// A heartbeat (or, with [`NmtState::BootUp`], boot-up) frame of a node.
pub fn encode_heartbeat(node: NodeId, state: NmtState) -> CanFrame {
    std_frame(heartbeat_cob_id(node), &[state.to_byte()])
}

/// Decode the payload of a heartbeat / boot-up frame.
pub fn decode_heartbeat(payload: &[u8]) -> Result<NmtState, NmtError> {
    let [b] = *payload else {
        return Err(NmtError::WrongLength {
            expected: 1,
            got: payload.len(),
        });
    };
    NmtState::from_byte(b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const COMMANDS: [NmtCommand; 5] = [
        NmtCommand::Start,
        NmtCommand::Stop,
        NmtCommand::EnterPreOperational,
        NmtCommand::ResetNode,
        NmtCommand::ResetCommunication,
    ];
    const STATES: [NmtState; 4] = [
        NmtState::BootUp,
        NmtState::Stopped,
        NmtState::Operational,
        NmtState::PreOperational,
    ];

    #[test]
    fn nmt_wire_format() {
        let n = NodeId::new(2).unwrap();
        assert_eq!(
            encode_nmt(NmtCommand::Start, NmtTarget::Node(n)).to_string(),
            "000#0102"
        );
        assert_eq!(
            encode_nmt(NmtCommand::ResetCommunication, NmtTarget::All).to_string(),
            "000#8200"
        );
        assert_eq!(
            encode_heartbeat(n, NmtState::PreOperational).to_string(),
            "702#7F"
        );
    }

    #[test]
    fn bad_nmt_frames_are_typed_errors() {
        assert_eq!(
            decode_nmt(&[1]),
            Err(NmtError::WrongLength {
                expected: 2,
                got: 1
            })
        );
        assert_eq!(decode_nmt(&[3, 1]), Err(NmtError::UnknownCommand(3)));
        assert_eq!(decode_nmt(&[1, 200]), Err(NmtError::BadNodeId(200)));
        assert_eq!(decode_heartbeat(&[0x06]), Err(NmtError::UnknownState(0x06)));
        assert_eq!(
            decode_heartbeat(&[]),
            Err(NmtError::WrongLength {
                expected: 1,
                got: 0
            })
        );
    }

    proptest! {
        #[test]
        fn nmt_round_trip(c in 0usize..5, n in 0u8..=127) {
            let target = NodeId::new(n).map(NmtTarget::Node).unwrap_or(NmtTarget::All);
            let f = encode_nmt(COMMANDS[c], target);
            prop_assert_eq!(decode_nmt(f.payload()), Ok((COMMANDS[c], target)));
        }

        #[test]
        fn heartbeat_round_trip(s in 0usize..4, n in 1u8..=127) {
            let f = encode_heartbeat(NodeId::new(n).unwrap(), STATES[s]);
            prop_assert_eq!(decode_heartbeat(f.payload()), Ok(STATES[s]));
        }

        #[test]
        fn decoders_never_panic(data in proptest::collection::vec(any::<u8>(), 0..=8)) {
            let _ = decode_nmt(&data);
            let _ = decode_heartbeat(&data);
        }
    }
}
