//! [`ObjectAddress`]: where an entry sits in an object dictionary (CiA 301 §7.4.1).

use std::fmt;

/// An object dictionary entry: its 16-bit index and 8-bit sub-index.
///
/// Shown as CiA 301 writes it, `0x6041:0` (index in hex, sub-index in decimal); on the bus as the
/// three multiplexer bytes of an SDO frame, index little-endian first (CiA 301 §7.2.4.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct ObjectAddress {
    /// The object's index.
    pub index: u16,
    /// The entry's sub-index (0 for a simple variable).
    pub sub: u8,
}

impl ObjectAddress {
    /// `index:sub`.
    pub const fn new(index: u16, sub: u8) -> Self {
        Self { index, sub }
    }

    /// The SDO multiplexer: index little-endian, then the sub-index.
    pub const fn to_mux(self) -> [u8; 3] {
        let [lo, hi] = self.index.to_le_bytes();
        [lo, hi, self.sub]
    }

    /// The address an SDO multiplexer names.
    pub const fn from_mux(mux: [u8; 3]) -> Self {
        Self::new(u16::from_le_bytes([mux[0], mux[1]]), mux[2])
    }
}

impl fmt::Display for ObjectAddress {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:#06x}:{}", self.index, self.sub)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mux_round_trips_and_reads_as_cia_301_writes_it() {
        let a = ObjectAddress::new(0x6041, 0);
        assert_eq!(a.to_mux(), [0x41, 0x60, 0]);
        assert_eq!(
            ObjectAddress::from_mux([0x00, 0x1a, 3]),
            ObjectAddress::new(0x1a00, 3)
        );
        assert_eq!(a.to_string(), "0x6041:0");
        assert_eq!(ObjectAddress::new(0x1a00, 3).to_string(), "0x1a00:3");
    }
}
