//! Emergency messages (CiA 301 §7.2.7.3.1): error code, error register (object 0x1001) and
//! five manufacturer-specific bytes, on COB-ID 0x080 + node.

use bitflags::bitflags;

use super::node_id::{NodeId, emcy_cob_id, std_frame};
use crate::frame::CanFrame;

bitflags! {
    /// Error register, object 0x1001 (CiA 301 §7.5.2.2).
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
    pub struct ErrorRegister: u8 {
        /// Generic error (mandatory).
        const GENERIC = 1 << 0;
        /// Current.
        const CURRENT = 1 << 1;
        /// Voltage.
        const VOLTAGE = 1 << 2;
        /// Temperature.
        const TEMPERATURE = 1 << 3;
        /// Communication error (overrun, error state).
        const COMMUNICATION = 1 << 4;
        /// Device profile specific.
        const DEVICE_PROFILE = 1 << 5;
        /// Reserved (always 0).
        const RESERVED = 1 << 6;
        /// Manufacturer-specific.
        const MANUFACTURER = 1 << 7;
    }
}

/// One emergency message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Emergency {
    /// Emergency error code (CiA 301 table 21; CiA 402 adds drive codes).
    pub code: u16,
    /// The node's error register.
    pub register: ErrorRegister,
    /// Manufacturer-specific error field.
    pub manufacturer: [u8; 5],
}

/// Why an EMCY frame could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum EmcyError {
    /// Not 8 data bytes.
    #[error("EMCY frame has {0} data bytes, expected 8")]
    WrongLength(usize),
}

/// Specific codes worth naming (CiA 301 table 21, CiA 402 annex).
const NAMES: &[(u16, &str)] = &[
    (0x0000, "error reset or no error"),
    (0x2310, "continuous over-current"),
    (0x3210, "DC link over-voltage"),
    (0x3220, "DC link under-voltage"),
    (0x4310, "drive temperature too high"),
    (0x5441, "safety input (STO) active"),
    (0x7121, "motor blocked"),
    (0x7305, "incremental sensor 1 fault"),
    (0x8110, "CAN overrun (objects lost)"),
    (0x8120, "CAN in error passive mode"),
    (0x8130, "life guard or heartbeat error"),
    (0x8140, "recovered from bus off"),
    (0x8150, "CAN-ID collision"),
    (0x8210, "PDO not processed due to length error"),
    (0x8220, "PDO length exceeded"),
    (
        0x8230,
        "DAM MPDO not processed, destination object not available",
    ),
    (0x8240, "unexpected SYNC data length"),
    (0x8250, "RPDO timeout"),
    (0x8611, "following error"),
];

/// Error classes by their upper byte or nibble (CiA 301 table 21).
const CLASSES: &[(u16, u16, &str)] = &[
    (0xFF00, 0x1000, "generic error"),
    (0xFF00, 0x2100, "current, device input side"),
    (0xFF00, 0x2200, "current inside the device"),
    (0xFF00, 0x2300, "current, device output side"),
    (0xF000, 0x2000, "current"),
    (0xFF00, 0x3100, "mains voltage"),
    (0xFF00, 0x3200, "voltage inside the device"),
    (0xFF00, 0x3300, "output voltage"),
    (0xF000, 0x3000, "voltage"),
    (0xFF00, 0x4100, "ambient temperature"),
    (0xFF00, 0x4200, "device temperature"),
    (0xF000, 0x4000, "temperature"),
    (0xFF00, 0x5000, "device hardware"),
    (0xFF00, 0x6100, "internal software"),
    (0xFF00, 0x6200, "user software"),
    (0xFF00, 0x6300, "data set"),
    (0xF000, 0x6000, "device software"),
    (0xFF00, 0x7000, "additional modules"),
    (0xF000, 0x7000, "additional modules"),
    (0xFF00, 0x8100, "communication"),
    (0xFF00, 0x8200, "protocol error"),
    (0xF000, 0x8000, "monitoring"),
    (0xFF00, 0x9000, "external error"),
    (0xFF00, 0xF000, "additional functions"),
    (0xFF00, 0xFF00, "device specific"),
];

/// A name for an emergency error code: the specific code if known, else its class.
pub fn error_code_name(code: u16) -> &'static str {
    if let Some((_, n)) = NAMES.iter().find(|(c, _)| *c == code) {
        return n;
    }
    CLASSES
        .iter()
        .find(|(mask, class, _)| code & mask == *class)
        .map_or("unknown error class", |(_, _, n)| n)
}

impl Emergency {
    /// Decode the 8 data bytes of an EMCY frame.
    pub fn decode(payload: &[u8]) -> Result<Self, EmcyError> {
        let b: &[u8; 8] = payload
            .try_into()
            .map_err(|_| EmcyError::WrongLength(payload.len()))?;
        Ok(Self {
            code: u16::from_le_bytes([b[0], b[1]]),
            register: ErrorRegister::from_bits_retain(b[2]),
            manufacturer: [b[3], b[4], b[5], b[6], b[7]],
        })
    }

    /// The 8 data bytes.
    pub fn encode(&self) -> [u8; 8] {
        let c = self.code.to_le_bytes();
        let m = self.manufacturer;
        [
            c[0],
            c[1],
            self.register.bits(),
            m[0],
            m[1],
            m[2],
            m[3],
            m[4],
        ]
    }

    /// The frame from `node` (COB-ID 0x080 + node).
    pub fn to_frame(&self, node: NodeId) -> CanFrame {
        std_frame(emcy_cob_id(node), &self.encode())
    }

    /// Whether this is the "error reset / no error" message (code 0x0000).
    pub fn is_reset(&self) -> bool {
        self.code == 0
    }

    /// A name for the error code.
    pub fn name(&self) -> &'static str {
        error_code_name(self.code)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn decode_heartbeat_error() {
        let e = Emergency::decode(&[0x30, 0x81, 0x11, 1, 2, 3, 4, 5]).unwrap();
        assert_eq!(e.code, 0x8130);
        assert_eq!(
            e.register,
            ErrorRegister::GENERIC | ErrorRegister::COMMUNICATION
        );
        assert_eq!(e.manufacturer, [1, 2, 3, 4, 5]);
        assert_eq!(e.name(), "life guard or heartbeat error");
        assert_eq!(error_code_name(0x2311), "current, device output side");
        assert_eq!(error_code_name(0x4399), "temperature");
        assert_eq!(error_code_name(0xFF01), "device specific");
        assert_eq!(error_code_name(0xA000), "unknown error class");
        assert_eq!(Emergency::decode(&[0; 5]), Err(EmcyError::WrongLength(5)));
    }

    proptest! {
        #[test]
        fn round_trip(b in any::<[u8; 8]>()) {
            let e = Emergency::decode(&b).unwrap();
            prop_assert_eq!(e.encode(), b);
            let _ = e.name();
        }

        #[test]
        fn never_panics(data in proptest::collection::vec(any::<u8>(), 0..=8)) {
            let _ = Emergency::decode(&data);
        }
    }
}
