//! SDO abort codes (CiA 301 §7.2.4.3.17, table 22) with their names.

use std::fmt;

/// An SDO abort code. Unknown codes are kept as [`AbortCode::Other`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum AbortCode {
    /// 0x0503_0000 toggle bit not alternated.
    ToggleBit,
    /// 0x0504_0000 SDO protocol timed out.
    Timeout,
    /// 0x0504_0001 client/server command specifier not valid or unknown.
    CommandSpecifier,
    /// 0x0504_0002 invalid block size.
    BlockSize,
    /// 0x0504_0003 invalid sequence number.
    SequenceNumber,
    /// 0x0504_0004 CRC error.
    Crc,
    /// 0x0504_0005 out of memory.
    OutOfMemory,
    /// 0x0601_0000 unsupported access to an object.
    UnsupportedAccess,
    /// 0x0601_0001 attempt to read a write-only object.
    WriteOnly,
    /// 0x0601_0002 attempt to write a read-only object.
    ReadOnly,
    /// 0x0602_0000 object does not exist in the object dictionary.
    NoObject,
    /// 0x0604_0041 object cannot be mapped to the PDO.
    NotMappable,
    /// 0x0604_0042 number and length of mapped objects would exceed the PDO length.
    PdoLength,
    /// 0x0604_0043 general parameter incompatibility.
    ParameterIncompatible,
    /// 0x0604_0047 general internal incompatibility in the device.
    InternalIncompatible,
    /// 0x0606_0000 access failed due to a hardware error.
    Hardware,
    /// 0x0607_0010 data type does not match, length of service parameter does not match.
    LengthMismatch,
    /// 0x0607_0012 data type does not match, length of service parameter too high.
    LengthTooHigh,
    /// 0x0607_0013 data type does not match, length of service parameter too low.
    LengthTooLow,
    /// 0x0609_0011 sub-index does not exist.
    NoSubIndex,
    /// 0x0609_0030 invalid value for parameter (value range exceeded).
    ValueRange,
    /// 0x0609_0031 value of parameter written too high.
    ValueTooHigh,
    /// 0x0609_0032 value of parameter written too low.
    ValueTooLow,
    /// 0x0609_0036 maximum value is less than minimum value.
    MaxBelowMin,
    /// 0x060A_0023 resource not available: SDO connection.
    NoResource,
    /// 0x0800_0000 general error.
    General,
    /// 0x0800_0020 data cannot be transferred or stored to the application.
    CannotStore,
    /// 0x0800_0021 ... because of local control.
    LocalControl,
    /// 0x0800_0022 ... because of the present device state.
    DeviceState,
    /// 0x0800_0023 object dictionary dynamic generation failed or no object dictionary present.
    NoDictionary,
    /// 0x0800_0024 no data available.
    NoData,
    /// A code not in CiA 301's table (often manufacturer-specific).
    Other(u32),
}

/// Every named code, its number and its text: the one table both directions use.
const TABLE: &[(AbortCode, u32, &str)] = &[
    (
        AbortCode::ToggleBit,
        0x0503_0000,
        "toggle bit not alternated",
    ),
    (AbortCode::Timeout, 0x0504_0000, "SDO protocol timed out"),
    (
        AbortCode::CommandSpecifier,
        0x0504_0001,
        "command specifier not valid or unknown",
    ),
    (AbortCode::BlockSize, 0x0504_0002, "invalid block size"),
    (
        AbortCode::SequenceNumber,
        0x0504_0003,
        "invalid sequence number",
    ),
    (AbortCode::Crc, 0x0504_0004, "CRC error"),
    (AbortCode::OutOfMemory, 0x0504_0005, "out of memory"),
    (
        AbortCode::UnsupportedAccess,
        0x0601_0000,
        "unsupported access to an object",
    ),
    (
        AbortCode::WriteOnly,
        0x0601_0001,
        "attempt to read a write-only object",
    ),
    (
        AbortCode::ReadOnly,
        0x0601_0002,
        "attempt to write a read-only object",
    ),
    (AbortCode::NoObject, 0x0602_0000, "object does not exist"),
    (
        AbortCode::NotMappable,
        0x0604_0041,
        "object cannot be mapped to the PDO",
    ),
    (
        AbortCode::PdoLength,
        0x0604_0042,
        "mapped objects would exceed the PDO length",
    ),
    (
        AbortCode::ParameterIncompatible,
        0x0604_0043,
        "general parameter incompatibility",
    ),
    (
        AbortCode::InternalIncompatible,
        0x0604_0047,
        "general internal incompatibility in the device",
    ),
    (
        AbortCode::Hardware,
        0x0606_0000,
        "access failed due to a hardware error",
    ),
    (
        AbortCode::LengthMismatch,
        0x0607_0010,
        "data type or length does not match",
    ),
    (
        AbortCode::LengthTooHigh,
        0x0607_0012,
        "data type length too high",
    ),
    (
        AbortCode::LengthTooLow,
        0x0607_0013,
        "data type length too low",
    ),
    (
        AbortCode::NoSubIndex,
        0x0609_0011,
        "sub-index does not exist",
    ),
    (
        AbortCode::ValueRange,
        0x0609_0030,
        "value range of parameter exceeded",
    ),
    (
        AbortCode::ValueTooHigh,
        0x0609_0031,
        "value of parameter written too high",
    ),
    (
        AbortCode::ValueTooLow,
        0x0609_0032,
        "value of parameter written too low",
    ),
    (
        AbortCode::MaxBelowMin,
        0x0609_0036,
        "maximum value is less than minimum value",
    ),
    (
        AbortCode::NoResource,
        0x060A_0023,
        "resource not available: SDO connection",
    ),
    (AbortCode::General, 0x0800_0000, "general error"),
    (
        AbortCode::CannotStore,
        0x0800_0020,
        "data cannot be transferred or stored to the application",
    ),
    (
        AbortCode::LocalControl,
        0x0800_0021,
        "data cannot be transferred because of local control",
    ),
    (
        AbortCode::DeviceState,
        0x0800_0022,
        "data cannot be transferred in the present device state",
    ),
    (
        AbortCode::NoDictionary,
        0x0800_0023,
        "no object dictionary present",
    ),
    (AbortCode::NoData, 0x0800_0024, "no data available"),
];

impl AbortCode {
    /// The code for a number (unknown numbers become [`AbortCode::Other`]).
    pub fn from_u32(code: u32) -> Self {
        TABLE
            .iter()
            .find(|(_, c, _)| *c == code)
            .map_or(Self::Other(code), |(a, _, _)| *a)
    }

    /// The number on the wire.
    pub fn to_u32(self) -> u32 {
        match self {
            Self::Other(c) => c,
            named => TABLE
                .iter()
                .find(|(a, _, _)| *a == named)
                .map_or(0x0800_0000, |(_, c, _)| *c),
        }
    }

    /// CiA 301's text for the code, `None` for [`AbortCode::Other`].
    pub fn name(self) -> Option<&'static str> {
        TABLE
            .iter()
            .find(|(a, _, _)| *a == self)
            .map(|(_, _, n)| *n)
    }
}

impl From<u32> for AbortCode {
    fn from(code: u32) -> Self {
        Self::from_u32(code)
    }
}

impl From<AbortCode> for u32 {
    fn from(code: AbortCode) -> Self {
        code.to_u32()
    }
}

impl fmt::Display for AbortCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.name() {
            Some(n) => write!(f, "{:#010x} ({n})", self.to_u32()),
            None => write!(f, "{:#010x} (unknown abort code)", self.to_u32()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn named_codes() {
        assert_eq!(AbortCode::from_u32(0x0503_0000), AbortCode::ToggleBit);
        assert_eq!(AbortCode::from_u32(0x0601_0002), AbortCode::ReadOnly);
        assert_eq!(AbortCode::from_u32(0x0800_0022), AbortCode::DeviceState);
        assert_eq!(
            AbortCode::from_u32(0x0609_0011).name(),
            Some("sub-index does not exist")
        );
        assert_eq!(
            AbortCode::from_u32(0x1234_5678),
            AbortCode::Other(0x1234_5678)
        );
        assert_eq!(
            AbortCode::Timeout.to_string(),
            "0x05040000 (SDO protocol timed out)"
        );
        for (a, c, _) in TABLE {
            assert_eq!(a.to_u32(), *c);
        }
    }

    proptest! {
        #[test]
        fn round_trip(code in any::<u32>()) {
            prop_assert_eq!(AbortCode::from_u32(code).to_u32(), code);
        }
    }
}
