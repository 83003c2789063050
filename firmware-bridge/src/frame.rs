//! Classic CAN frames (CAN 2.0A/B): 11- or 29-bit identifiers, 0..=8 data bytes, data, remote and
//! error frames.
//!
//! Identifiers are the validated `embedded-can` types; constructing an invalid frame is a typed
//! [`FrameError`]. [`RawFrame`] is the fixed 16-byte layout of Linux' `struct can_frame`, which the
//! shared-memory bus carries so that it moves the very same bytes as SocketCAN.

use std::fmt;

pub use embedded_can::{ExtendedId, Id, StandardId};

/// Linux `CAN_EFF_FLAG`: the identifier is 29 bits.
pub const EFF_FLAG: u32 = 0x8000_0000;
/// Linux `CAN_RTR_FLAG`: remote transmission request.
pub const RTR_FLAG: u32 = 0x4000_0000;
/// Linux `CAN_ERR_FLAG`: error frame; the identifier bits are the error class.
pub const ERR_FLAG: u32 = 0x2000_0000;
/// Mask of a 29-bit identifier (or of an error class).
pub const EFF_MASK: u32 = 0x1FFF_FFFF;
/// Mask of an 11-bit identifier.
pub const SFF_MASK: u32 = 0x0000_07FF;
/// Most data bytes a classic CAN frame carries.
pub const MAX_DLC: usize = 8;

/// Why a frame could not be built or decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// More than 8 data bytes (or a length field over 8).
    #[error("CAN frame length {0} exceeds 8 bytes")]
    TooLong(usize),
    /// An 11-bit identifier over 0x7FF.
    #[error("standard CAN id {0:#x} exceeds 0x7FF")]
    StandardIdRange(u32),
    /// A 29-bit identifier over 0x1FFFFFFF.
    #[error("extended CAN id {0:#x} exceeds 0x1FFFFFFF")]
    ExtendedIdRange(u32),
    /// An error class outside the 29 bits Linux uses.
    #[error("error class {0:#x} exceeds 29 bits")]
    ErrorClassRange(u32),
}

/// What a frame is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FrameKind {
    /// A data frame: `len` bytes of payload.
    Data,
    /// A remote transmission request for `len` bytes; carries no payload.
    Remote,
    /// An error frame as SocketCAN reports it: `id` holds the error class (`CAN_ERR_*` bits),
    /// the 8 data bytes the details.
    Error,
}

/// One classic CAN frame. Always valid: the constructors check every field.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanFrame {
    id: Id,
    kind: FrameKind,
    len: u8,
    data: [u8; MAX_DLC],
}

/// A standard (11-bit) identifier from a number, checked.
pub fn std_id(raw: u16) -> Result<Id, FrameError> {
    StandardId::new(raw)
        .map(Id::Standard)
        .ok_or(FrameError::StandardIdRange(u32::from(raw)))
}

/// An extended (29-bit) identifier from a number, checked.
pub fn ext_id(raw: u32) -> Result<Id, FrameError> {
    ExtendedId::new(raw)
        .map(Id::Extended)
        .ok_or(FrameError::ExtendedIdRange(raw))
}

/// The identifier as a plain number (without flags).
pub fn id_raw(id: Id) -> u32 {
    match id {
        Id::Standard(s) => u32::from(s.as_raw()),
        Id::Extended(e) => e.as_raw(),
    }
}

impl CanFrame {
    /// A data frame with up to 8 bytes.
    pub fn data(id: Id, payload: &[u8]) -> Result<Self, FrameError> {
        if payload.len() > MAX_DLC {
            return Err(FrameError::TooLong(payload.len()));
        }
        let mut data = [0u8; MAX_DLC];
        data[..payload.len()].copy_from_slice(payload);
        Ok(Self {
            id,
            kind: FrameKind::Data,
            len: payload.len() as u8,
            data,
        })
    }

    /// A data frame with a standard identifier: the common case on a CANopen bus.
    pub fn std(id: u16, payload: &[u8]) -> Result<Self, FrameError> {
        Self::data(std_id(id)?, payload)
    }

    /// A remote frame requesting `len` bytes.
    pub fn remote(id: Id, len: usize) -> Result<Self, FrameError> {
        if len > MAX_DLC {
            return Err(FrameError::TooLong(len));
        }
        Ok(Self {
            id,
            kind: FrameKind::Remote,
            len: len as u8,
            data: [0; MAX_DLC],
        })
    }

    /// An error frame with the given error class (`CAN_ERR_*` bits) and details.
    pub fn error(class: u32, details: [u8; MAX_DLC]) -> Result<Self, FrameError> {
        let id = ExtendedId::new(class).ok_or(FrameError::ErrorClassRange(class))?;
        Ok(Self {
            id: Id::Extended(id),
            kind: FrameKind::Error,
            len: MAX_DLC as u8,
            data: details,
        })
    }

    /// The identifier (for an error frame: the error class as a 29-bit value).
    pub fn id(&self) -> Id {
        self.id
    }

    /// The identifier as a plain number.
    pub fn raw_id(&self) -> u32 {
        id_raw(self.id)
    }

    /// The 11-bit identifier of a standard data or remote frame, `None` otherwise.
    pub fn std_id(&self) -> Option<u16> {
        match (self.kind, self.id) {
            (FrameKind::Error, _) => None,
            (_, Id::Standard(s)) => Some(s.as_raw()),
            (_, Id::Extended(_)) => None,
        }
    }

    /// Data, remote or error.
    pub fn kind(&self) -> FrameKind {
        self.kind
    }

    /// Whether the identifier is 29 bits (always true for error frames).
    pub fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }

    /// The data length code: payload length, or requested length of a remote frame.
    pub fn dlc(&self) -> usize {
        usize::from(self.len)
    }

    /// The payload (empty for a remote frame).
    pub fn payload(&self) -> &[u8] {
        match self.kind {
            FrameKind::Remote => &[],
            _ => &self.data[..usize::from(self.len)],
        }
    }

    /// Linux `can_id` with its EFF/RTR/ERR flags.
    pub fn can_id_with_flags(&self) -> u32 {
        let raw = self.raw_id();
        match self.kind {
            FrameKind::Error => ERR_FLAG | raw,
            FrameKind::Remote => RTR_FLAG | raw | if self.is_extended() { EFF_FLAG } else { 0 },
            FrameKind::Data => raw | if self.is_extended() { EFF_FLAG } else { 0 },
        }
    }

    /// The frame in Linux' `struct can_frame` layout.
    pub fn to_raw(&self) -> RawFrame {
        let mut data = [0u8; MAX_DLC];
        data[..self.payload().len()].copy_from_slice(self.payload());
        RawFrame {
            can_id: self.can_id_with_flags(),
            len: self.len,
            pad: [0; 3],
            data,
        }
    }

    /// Decode Linux' `struct can_frame` layout, checking every field.
    pub fn from_raw(raw: &RawFrame) -> Result<Self, FrameError> {
        let len = usize::from(raw.len);
        if len > MAX_DLC {
            return Err(FrameError::TooLong(len));
        }
        if raw.can_id & ERR_FLAG != 0 {
            return Self::error(raw.can_id & EFF_MASK, raw.data);
        }
        let id = if raw.can_id & EFF_FLAG != 0 {
            ext_id(raw.can_id & EFF_MASK)?
        } else {
            let v = raw.can_id & !(RTR_FLAG);
            if v > SFF_MASK {
                return Err(FrameError::StandardIdRange(v));
            }
            std_id(v as u16)?
        };
        if raw.can_id & RTR_FLAG != 0 {
            Self::remote(id, len)
        } else {
            Self::data(id, &raw.data[..len])
        }
    }
}

impl fmt::Debug for CanFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

/// candump's compact notation: `181#0102`, `12345678#R2`, error frames with the ERR flag.
impl fmt::Display for CanFrame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.kind {
            FrameKind::Error => write!(f, "{:08X}#", ERR_FLAG | self.raw_id())?,
            _ if self.is_extended() => write!(f, "{:08X}#", self.raw_id())?,
            _ => write!(f, "{:03X}#", self.raw_id())?,
        }
        match self.kind {
            FrameKind::Remote => {
                write!(f, "R")?;
                if self.len > 0 {
                    write!(f, "{}", self.len)?;
                }
            }
            _ => {
                for b in self.payload() {
                    write!(f, "{b:02X}")?;
                }
            }
        }
        Ok(())
    }
}

impl embedded_can::Frame for CanFrame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        Self::data(id.into(), data).ok()
    }

    fn new_remote(id: impl Into<Id>, dlc: usize) -> Option<Self> {
        Self::remote(id.into(), dlc).ok()
    }

    fn is_extended(&self) -> bool {
        CanFrame::is_extended(self)
    }

    fn is_remote_frame(&self) -> bool {
        self.kind == FrameKind::Remote
    }

    fn id(&self) -> Id {
        self.id
    }

    fn dlc(&self) -> usize {
        CanFrame::dlc(self)
    }

    fn data(&self) -> &[u8] {
        self.payload()
    }
}

/// Linux' `struct can_frame`: 16 bytes, the unit SocketCAN and the virtual bus move.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(C)]
pub struct RawFrame {
    /// Identifier with the EFF/RTR/ERR flags.
    pub can_id: u32,
    /// Payload length 0..=8.
    pub len: u8,
    /// Padding (zero).
    pub pad: [u8; 3],
    /// Payload, zero-padded.
    pub data: [u8; MAX_DLC],
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn invalid_frames_are_typed_errors() {
        assert_eq!(
            CanFrame::std(0x800, &[]),
            Err(FrameError::StandardIdRange(0x800))
        );
        assert_eq!(CanFrame::std(0x1, &[0; 9]), Err(FrameError::TooLong(9)));
        assert_eq!(
            ext_id(0x2000_0000),
            Err(FrameError::ExtendedIdRange(0x2000_0000))
        );
        assert_eq!(
            CanFrame::remote(std_id(1).unwrap(), 9),
            Err(FrameError::TooLong(9))
        );
        let raw = RawFrame {
            can_id: 0x123,
            len: 9,
            ..Default::default()
        };
        assert_eq!(CanFrame::from_raw(&raw), Err(FrameError::TooLong(9)));
        let raw = RawFrame {
            can_id: 0x7FF + 1,
            len: 0,
            ..Default::default()
        };
        assert!(CanFrame::from_raw(&raw).is_err());
    }

    #[test]
    fn display_is_candump_notation() {
        assert_eq!(
            CanFrame::std(0x181, &[1, 2]).unwrap().to_string(),
            "181#0102"
        );
        assert_eq!(CanFrame::std(0x80, &[]).unwrap().to_string(), "080#");
        let r = CanFrame::remote(ext_id(0x1234_5678).unwrap(), 2).unwrap();
        assert_eq!(r.to_string(), "12345678#R2");
        let e = CanFrame::error(0x40, [0; 8]).unwrap();
        assert_eq!(e.to_string(), "20000040#0000000000000000");
    }

    fn any_frame() -> impl Strategy<Value = CanFrame> {
        let data = (
            prop_oneof![
                (0u16..=0x7FF).prop_map(|v| std_id(v).unwrap()),
                (0u32..=EFF_MASK).prop_map(|v| ext_id(v).unwrap())
            ],
            proptest::collection::vec(any::<u8>(), 0..=8),
        )
            .prop_map(|(id, d)| CanFrame::data(id, &d).unwrap());
        let remote = (0u16..=0x7FF, 0usize..=8)
            .prop_map(|(v, n)| CanFrame::remote(std_id(v).unwrap(), n).unwrap());
        let error =
            (0u32..=EFF_MASK, any::<[u8; 8]>()).prop_map(|(c, d)| CanFrame::error(c, d).unwrap());
        prop_oneof![data, remote, error]
    }

    proptest! {
        #[test]
        fn raw_round_trip(frame in any_frame()) {
            prop_assert_eq!(CanFrame::from_raw(&frame.to_raw()), Ok(frame));
        }

        #[test]
        fn from_raw_never_panics(can_id in any::<u32>(), len in any::<u8>(), data in any::<[u8; 8]>()) {
            let _ = CanFrame::from_raw(&RawFrame { can_id, len, pad: [0; 3], data });
        }
    }
}
