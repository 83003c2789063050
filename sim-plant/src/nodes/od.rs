//! The object dictionary of an emulated node as a table (CiA 301 §7.4): every entry with its data
//! type, access and value range, so that the SDO server checks existence, access, length and
//! range in one place and the EDS file (CiA 306) is rendered from the same table.

use firmware_bridge::canopen::ObjectAddress;
use firmware_bridge::canopen::sdo::AbortCode;

/// A CiA 301 basic data type (§7.1.6) as the emulated nodes use them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DataType {
    /// BOOLEAN (0x0001), one byte 0/1.
    Bool,
    /// INTEGER8 (0x0002).
    I8,
    /// INTEGER16 (0x0003).
    I16,
    /// INTEGER32 (0x0004).
    I32,
    /// UNSIGNED8 (0x0005).
    U8,
    /// UNSIGNED16 (0x0006).
    U16,
    /// UNSIGNED32 (0x0007).
    U32,
    /// VISIBLE_STRING (0x0009), read-only here.
    Str,
}

impl DataType {
    /// Bytes of a value; `None` for a string.
    pub const fn size(self) -> Option<usize> {
        match self {
            Self::Bool | Self::I8 | Self::U8 => Some(1),
            Self::I16 | Self::U16 => Some(2),
            Self::I32 | Self::U32 => Some(4),
            Self::Str => None,
        }
    }

    /// The data type index of CiA 301 table 44 (EDS `DataType=`).
    pub const fn code(self) -> u16 {
        match self {
            Self::Bool => 0x0001,
            Self::I8 => 0x0002,
            Self::I16 => 0x0003,
            Self::I32 => 0x0004,
            Self::U8 => 0x0005,
            Self::U16 => 0x0006,
            Self::U32 => 0x0007,
            Self::Str => 0x0009,
        }
    }

    /// Whether the type is a signed integer.
    pub const fn signed(self) -> bool {
        matches!(self, Self::I8 | Self::I16 | Self::I32)
    }

    /// The full range of the type.
    pub const fn range(self) -> (i64, i64) {
        match self {
            Self::Bool => (0, 1),
            Self::I8 => (i8::MIN as i64, i8::MAX as i64),
            Self::I16 => (i16::MIN as i64, i16::MAX as i64),
            Self::I32 => (i32::MIN as i64, i32::MAX as i64),
            Self::U8 => (0, u8::MAX as i64),
            Self::U16 => (0, u16::MAX as i64),
            Self::U32 => (0, u32::MAX as i64),
            Self::Str => (0, 0),
        }
    }

    /// Little-endian bytes of an integer value (truncated to the type's size).
    pub fn encode(self, v: i64) -> Vec<u8> {
        let n = self.size().unwrap_or(0);
        v.to_le_bytes()[..n].to_vec()
    }

    /// The integer in `bytes` (exactly the type's size), sign-extended if signed.
    pub fn decode(self, bytes: &[u8]) -> Option<i64> {
        let n = self.size()?;
        if bytes.len() != n {
            return None;
        }
        let mut b = [0u8; 8];
        b[..n].copy_from_slice(bytes);
        let raw = i64::from_le_bytes(b);
        Some(if self.signed() {
            let shift = 64 - 8 * n as u32;
            (raw << shift) >> shift
        } else {
            raw
        })
    }
}

/// Access to an entry (CiA 306 `AccessType`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Access {
    /// Read only; may change (`ro`).
    Ro,
    /// Read and write (`rw`).
    Rw,
    /// Write only (`wo`).
    Wo,
    /// Constant (`const`).
    Const,
}

impl Access {
    /// Whether SDO upload is allowed.
    pub const fn readable(self) -> bool {
        !matches!(self, Self::Wo)
    }

    /// Whether SDO download is allowed.
    pub const fn writable(self) -> bool {
        matches!(self, Self::Rw | Self::Wo)
    }

    /// The EDS spelling.
    pub const fn eds(self) -> &'static str {
        match self {
            Self::Ro => "ro",
            Self::Rw => "rw",
            Self::Wo => "wo",
            Self::Const => "const",
        }
    }
}

/// One entry (index, sub-index) of an object dictionary.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Entry {
    /// Object index.
    pub index: u16,
    /// Sub-index.
    pub sub: u8,
    /// Name (the object's name for sub 0 of a variable).
    pub name: &'static str,
    /// Data type.
    pub dtype: DataType,
    /// Access.
    pub access: Access,
    /// Whether it may be mapped into a PDO.
    pub pdo: bool,
    /// Smallest value accepted by a write.
    pub min: i64,
    /// Largest value accepted by a write.
    pub max: i64,
}

impl Entry {
    /// Its address.
    pub fn object(&self) -> ObjectAddress {
        ObjectAddress::new(self.index, self.sub)
    }

    /// An entry over the full range of its type.
    pub const fn new(
        index: u16,
        sub: u8,
        name: &'static str,
        dtype: DataType,
        access: Access,
    ) -> Self {
        let (min, max) = dtype.range();
        Self {
            index,
            sub,
            name,
            dtype,
            access,
            pdo: false,
            min,
            max,
        }
    }

    /// The same entry, PDO-mappable.
    pub const fn mappable(mut self) -> Self {
        self.pdo = true;
        self
    }

    /// The same entry with a narrower write range.
    pub const fn range(mut self, min: i64, max: i64) -> Self {
        self.min = min;
        self.max = max;
        self
    }
}

/// A value read from or written to an entry.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Value {
    /// Any integer type (and BOOLEAN).
    Int(i64),
    /// A VISIBLE_STRING.
    Str(String),
}

impl Value {
    /// The integer, 0 for a string.
    pub fn int(&self) -> i64 {
        match self {
            Self::Int(v) => *v,
            Self::Str(_) => 0,
        }
    }

    /// The bytes on the wire for an entry of type `dtype`.
    pub fn to_bytes(&self, dtype: DataType) -> Vec<u8> {
        match self {
            Self::Int(v) => dtype.encode(*v),
            Self::Str(s) => s.as_bytes().to_vec(),
        }
    }
}

/// Find the entry of `(index, sub)` in a table sorted by index and sub-index; the abort code
/// CiA 301 names when it is missing (no object, or the object without that sub-index).
pub fn lookup(entries: &[Entry], object: ObjectAddress) -> Result<&Entry, AbortCode> {
    match entries.binary_search_by_key(&object, |e| e.object()) {
        Ok(i) => Ok(&entries[i]),
        Err(_) if entries.iter().any(|e| e.index == object.index) => Err(AbortCode::NoSubIndex),
        Err(_) => Err(AbortCode::NoObject),
    }
}

/// Check an SDO download of `data` to `entry`: access, length (0x0607_0010) and range
/// (0x0609_0030); the decoded value on success.
pub fn check_write(entry: &Entry, data: &[u8]) -> Result<i64, AbortCode> {
    if !entry.access.writable() {
        return Err(AbortCode::ReadOnly);
    }
    let v = entry.dtype.decode(data).ok_or(AbortCode::LengthMismatch)?;
    if v < entry.min || v > entry.max {
        return Err(AbortCode::ValueRange);
    }
    Ok(v)
}

/// Sort a table and check that no entry is listed twice.
pub fn finish_table(mut entries: Vec<Entry>) -> Vec<Entry> {
    entries.sort_by_key(|e| (e.index, e.sub));
    entries.dedup_by_key(|e| (e.index, e.sub));
    entries
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codec_and_checks() {
        assert_eq!(DataType::I16.decode(&[0xFE, 0xFF]), Some(-2));
        assert_eq!(DataType::U16.decode(&[0xFE, 0xFF]), Some(0xFFFE));
        assert_eq!(DataType::U16.decode(&[0xFE]), None);
        assert_eq!(DataType::I32.encode(-1), vec![0xFF; 4]);
        let e = Entry::new(0x6060, 0, "Modes of operation", DataType::I8, Access::Rw).range(1, 10);
        assert_eq!(check_write(&e, &[8]), Ok(8));
        assert_eq!(check_write(&e, &[8, 0]), Err(AbortCode::LengthMismatch));
        assert_eq!(check_write(&e, &[0xFF]), Err(AbortCode::ValueRange));
        let ro = Entry::new(0x6041, 0, "Statusword", DataType::U16, Access::Ro);
        assert_eq!(check_write(&ro, &[0, 0]), Err(AbortCode::ReadOnly));
        let t = finish_table(vec![ro, e]);
        assert_eq!(
            lookup(&t, ObjectAddress::new(0x6041, 0)).map(|e| e.name),
            Ok("Statusword")
        );
        assert_eq!(
            lookup(&t, ObjectAddress::new(0x6041, 1)),
            Err(AbortCode::NoSubIndex)
        );
        assert_eq!(
            lookup(&t, ObjectAddress::new(0x6042, 0)),
            Err(AbortCode::NoObject)
        );
    }
}
