//! PDO codec from a mapping (CiA 301 §7.4.7.1, objects 0x1600/0x1A00): objects packed
//! little-endian, least significant bit first, in mapping order, at most 64 bits; each scaled
//! linearly to engineering units (`value = raw * scale + offset`).

use crate::canopen::object::ObjectAddress;
use crate::frame::MAX_DLC;

/// One mapped object.
#[derive(Debug, Clone, PartialEq)]
pub struct PdoEntry {
    /// The mapped object.
    pub object: ObjectAddress,
    /// Length in bits, 1..=64.
    pub bits: u8,
    /// Two's complement signed (INTEGERn) rather than unsigned.
    pub signed: bool,
    /// Engineering units per increment (e.g. N m per mille of rated torque), finite and non-zero.
    pub scale: f64,
    /// Engineering value at raw 0.
    pub offset: f64,
}

impl PdoEntry {
    /// An unscaled entry (scale 1, offset 0).
    pub fn raw(object: ObjectAddress, bits: u8, signed: bool) -> Self {
        Self {
            object,
            bits,
            signed,
            scale: 1.0,
            offset: 0.0,
        }
    }

    /// The same entry with a scale and offset.
    pub fn scaled(self, scale: f64, offset: f64) -> Self {
        Self {
            scale,
            offset,
            ..self
        }
    }

    /// The mapping parameter word `0xIIIISSLL` (objects 0x1600.. / 0x1A00.. sub 1..).
    pub fn mapping_word(&self) -> u32 {
        u32::from(self.object.index) << 16 | u32::from(self.object.sub) << 8 | u32::from(self.bits)
    }

    fn mask(&self) -> u64 {
        match self.bits {
            64.. => u64::MAX,
            b => (1u64 << b) - 1,
        }
    }

    /// The raw bit pattern as an integer (sign-extended if signed).
    pub fn raw_to_int(&self, raw: u64) -> i128 {
        let raw = raw & self.mask();
        let b = u32::from(self.bits.clamp(1, 64));
        if self.signed {
            let shift = 64 - b;
            i128::from(((raw << shift) as i64) >> shift)
        } else {
            i128::from(raw)
        }
    }

    /// Engineering value of a raw bit pattern.
    pub fn to_eng(&self, raw: u64) -> f64 {
        self.raw_to_int(raw) as f64 * self.scale + self.offset
    }

    fn range(&self) -> (i128, i128) {
        let b = u32::from(self.bits.clamp(1, 64));
        if self.signed {
            (-(1i128 << (b - 1)), (1i128 << (b - 1)) - 1)
        } else {
            (0, (1i128 << b) - 1)
        }
    }

    /// Raw bit pattern of an integer, if it fits the entry.
    pub fn int_to_raw(&self, v: i128) -> Option<u64> {
        let (lo, hi) = self.range();
        (lo..=hi).contains(&v).then(|| (v as u64) & self.mask())
    }

    /// Raw bit pattern of an engineering value (rounded to the nearest increment).
    pub fn from_eng(&self, value: f64) -> Option<u64> {
        let x = ((value - self.offset) / self.scale).round();
        if !x.is_finite() {
            return None;
        }
        let (lo, hi) = self.range();
        if x < lo as f64 || x > hi as f64 {
            return None;
        }
        self.int_to_raw(x as i128)
    }
}

/// Most entries one mapping may have (CiA 301 allows 64 one-bit entries; no PDO of this
/// machine needs more than a handful, and a fixed bound keeps decoding allocation-free).
pub const MAX_PDO_ENTRIES: usize = 16;

/// The values of one PDO, one per mapped entry, held inline (no allocation per frame).
#[derive(Clone, Copy, PartialEq)]
pub struct PdoValues<T: Copy + Default> {
    vals: [T; MAX_PDO_ENTRIES],
    len: u8,
}

impl<T: Copy + Default> PdoValues<T> {
    /// Values copied from a slice of at most [`MAX_PDO_ENTRIES`] (longer input is cut).
    pub fn from_slice(values: &[T]) -> Self {
        let mut vals = [T::default(); MAX_PDO_ENTRIES];
        let n = values.len().min(MAX_PDO_ENTRIES);
        vals[..n].copy_from_slice(&values[..n]);
        Self { vals, len: n as u8 }
    }

    /// The values as a slice.
    pub fn as_slice(&self) -> &[T] {
        &self.vals[..usize::from(self.len)]
    }
}

impl<T: Copy + Default> std::ops::Deref for PdoValues<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        self.as_slice()
    }
}

impl<T: Copy + Default + std::fmt::Debug> std::fmt::Debug for PdoValues<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.as_slice()).finish()
    }
}

/// Why a mapping could not be built or a PDO could not be packed or unpacked.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PdoError {
    /// A mapping over 64 bits.
    #[error("mapping of {0} bits exceeds the 64 bits of a PDO")]
    TooManyBits(u32),
    /// More entries than [`MAX_PDO_ENTRIES`].
    #[error("mapping of {0} entries exceeds the {MAX_PDO_ENTRIES} this implementation holds")]
    TooManyEntries(usize),
    /// An entry of 0 or more than 64 bits.
    #[error("entry {entry} has {bits} bits; 1..=64 allowed")]
    BadBitLength {
        /// Position in the mapping.
        entry: usize,
        /// Its bit length.
        bits: u8,
    },
    /// A scale that is zero or not finite, or an offset that is not finite.
    #[error("entry {entry} has a zero or non-finite scale or offset")]
    BadScale {
        /// Position in the mapping.
        entry: usize,
    },
    /// Fewer data bytes than the mapping needs.
    #[error("truncated PDO: {got} data bytes, mapping needs {expected}")]
    Truncated {
        /// Bytes the mapping needs.
        expected: usize,
        /// Bytes received.
        got: usize,
    },
    /// More data bytes than the mapping has.
    #[error("wrong PDO length: {got} data bytes, mapping has {expected}")]
    WrongLength {
        /// Bytes the mapping has.
        expected: usize,
        /// Bytes received.
        got: usize,
    },
    /// Not one value per entry.
    #[error("{got} values for a mapping of {expected} entries")]
    ValueCount {
        /// Entries.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A value that does not fit its entry.
    #[error("value {value} does not fit entry {entry}")]
    OutOfRange {
        /// Position in the mapping.
        entry: usize,
        /// The value.
        value: f64,
    },
}

/// Up to 8 bytes of packed PDO data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PdoBytes {
    data: [u8; MAX_DLC],
    len: u8,
}

impl PdoBytes {
    /// The bytes.
    pub fn as_bytes(&self) -> &[u8] {
        &self.data[..usize::from(self.len)]
    }
}

/// A validated PDO mapping: at most 64 bits of entries.
#[derive(Debug, Clone, PartialEq)]
pub struct PdoMapping {
    entries: Vec<PdoEntry>,
    bits: u32,
}

impl PdoMapping {
    /// A mapping of these entries, checked (bit lengths, total, scales).
    pub fn new(entries: Vec<PdoEntry>) -> Result<Self, PdoError> {
        if entries.len() > MAX_PDO_ENTRIES {
            return Err(PdoError::TooManyEntries(entries.len()));
        }
        let mut bits = 0u32;
        for (i, e) in entries.iter().enumerate() {
            if !(1..=64).contains(&e.bits) {
                return Err(PdoError::BadBitLength {
                    entry: i,
                    bits: e.bits,
                });
            }
            if !e.scale.is_finite() || e.scale == 0.0 || !e.offset.is_finite() {
                return Err(PdoError::BadScale { entry: i });
            }
            bits += u32::from(e.bits);
        }
        if bits > 64 {
            return Err(PdoError::TooManyBits(bits));
        }
        Ok(Self { entries, bits })
    }

    /// The entries in order.
    pub fn entries(&self) -> &[PdoEntry] {
        &self.entries
    }

    /// Total mapped bits.
    pub fn bits(&self) -> u32 {
        self.bits
    }

    /// Data bytes of the PDO: the mapped bits rounded up to whole bytes.
    pub fn dlc(&self) -> usize {
        self.bits.div_ceil(8) as usize
    }

    /// The raw bit pattern of each entry.
    pub fn unpack_raw(&self, payload: &[u8]) -> Result<PdoValues<u64>, PdoError> {
        let expected = self.dlc();
        if payload.len() < expected {
            return Err(PdoError::Truncated {
                expected,
                got: payload.len(),
            });
        }
        if payload.len() > expected {
            return Err(PdoError::WrongLength {
                expected,
                got: payload.len(),
            });
        }
        let mut word = [0u8; 8];
        word[..expected].copy_from_slice(payload);
        let word = u64::from_le_bytes(word);
        let mut at = 0u32;
        let mut out = PdoValues::from_slice(&[]);
        for (i, e) in self.entries.iter().enumerate() {
            out.vals[i] = word.checked_shr(at).unwrap_or(0) & e.mask();
            at += u32::from(e.bits);
        }
        out.len = self.entries.len() as u8;
        Ok(out)
    }

    /// The engineering value of each entry.
    pub fn unpack(&self, payload: &[u8]) -> Result<PdoValues<f64>, PdoError> {
        let raw = self.unpack_raw(payload)?;
        let mut out = PdoValues::from_slice(&[]);
        for (i, (e, r)) in self.entries.iter().zip(raw.iter()).enumerate() {
            out.vals[i] = e.to_eng(*r);
        }
        out.len = raw.len;
        Ok(out)
    }

    /// Pack raw bit patterns, one per entry; each must fit its bit length (signed ones may be
    /// given sign-extended).
    pub fn pack_raw(&self, raw: &[u64]) -> Result<PdoBytes, PdoError> {
        if raw.len() != self.entries.len() {
            return Err(PdoError::ValueCount {
                expected: self.entries.len(),
                got: raw.len(),
            });
        }
        let mut word = 0u64;
        let mut at = 0u32;
        for (i, (e, &r)) in self.entries.iter().zip(raw).enumerate() {
            let fits =
                r & !e.mask() == 0 || (e.signed && e.int_to_raw(i128::from(r as i64)).is_some());
            if !fits {
                return Err(PdoError::OutOfRange {
                    entry: i,
                    value: r as f64,
                });
            }
            word |= (r & e.mask()).checked_shl(at).unwrap_or(0);
            at += u32::from(e.bits);
        }
        let mut data = [0u8; MAX_DLC];
        data.copy_from_slice(&word.to_le_bytes());
        Ok(PdoBytes {
            data,
            len: self.dlc() as u8,
        })
    }

    /// Pack engineering values, one per entry, rounded to the nearest increment.
    pub fn pack(&self, values: &[f64]) -> Result<PdoBytes, PdoError> {
        if values.len() != self.entries.len() {
            return Err(PdoError::ValueCount {
                expected: self.entries.len(),
                got: values.len(),
            });
        }
        let mut raw = [0u64; MAX_PDO_ENTRIES];
        for (i, (e, &v)) in self.entries.iter().zip(values).enumerate() {
            raw[i] = e
                .from_eng(v)
                .ok_or(PdoError::OutOfRange { entry: i, value: v })?;
        }
        self.pack_raw(&raw[..values.len()])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Drive TPDO: statusword, position actual (increments -> deg), torque actual (per mille
    /// of a 100 N m rated torque -> N m).
    fn drive_tpdo() -> PdoMapping {
        PdoMapping::new(vec![
            PdoEntry::raw(ObjectAddress::new(0x6041, 0), 16, false),
            PdoEntry::raw(ObjectAddress::new(0x6064, 0), 32, true).scaled(360.0 / 409_600.0, 0.0),
            PdoEntry::raw(ObjectAddress::new(0x6077, 0), 16, true).scaled(0.1, 0.0),
        ])
        .unwrap()
    }

    #[test]
    fn drive_pdo_scaling() {
        let m = drive_tpdo();
        assert_eq!(m.dlc(), 8);
        assert_eq!(m.entries()[0].mapping_word(), 0x6041_0010);
        // statusword 0x0627, position -102400 inc = -90 deg, torque -300 per mille = -30 N m.
        let mut p = vec![0x27, 0x06];
        p.extend_from_slice(&(-102_400i32).to_le_bytes());
        p.extend_from_slice(&(-300i16).to_le_bytes());
        let v = m.unpack(&p).unwrap();
        assert_eq!(v[0], 0x0627 as f64);
        assert!((v[1] + 90.0).abs() < 1e-9);
        assert!((v[2] + 30.0).abs() < 1e-9);
        assert_eq!(m.pack(&v).unwrap().as_bytes(), &p[..]);
    }

    #[test]
    fn bit_fields() {
        // 1-bit e-stop, 7-bit status, 16-bit signed angle.
        let m = PdoMapping::new(vec![
            PdoEntry::raw(ObjectAddress::new(0x6020, 1), 1, false),
            PdoEntry::raw(ObjectAddress::new(0x2100, 0), 7, false),
            PdoEntry::raw(ObjectAddress::new(0x7130, 5), 16, true).scaled(0.01, 0.0),
        ])
        .unwrap();
        assert_eq!(m.dlc(), 3);
        let b = m.pack(&[1.0, 5.0, -12.34]).unwrap();
        assert_eq!(b.as_bytes()[0], 0b0000_1011);
        let v = m.unpack(b.as_bytes()).unwrap();
        assert_eq!(v[..2], [1.0, 5.0]);
        assert!((v[2] + 12.34).abs() < 1e-9);
    }

    #[test]
    fn bad_input_is_typed() {
        let m = drive_tpdo();
        assert_eq!(
            m.unpack(&[0; 7]),
            Err(PdoError::Truncated {
                expected: 8,
                got: 7
            })
        );
        let small = PdoMapping::new(vec![PdoEntry::raw(
            ObjectAddress::new(0x6040, 0),
            16,
            false,
        )])
        .unwrap();
        assert_eq!(
            small.unpack(&[0; 3]),
            Err(PdoError::WrongLength {
                expected: 2,
                got: 3
            })
        );
        assert_eq!(
            small.pack(&[70_000.0]),
            Err(PdoError::OutOfRange {
                entry: 0,
                value: 70_000.0
            })
        );
        assert_eq!(
            small
                .pack(&[f64::NAN])
                .map_err(|e| matches!(e, PdoError::OutOfRange { .. })),
            Err(true)
        );
        assert_eq!(
            small.pack(&[]),
            Err(PdoError::ValueCount {
                expected: 1,
                got: 0
            })
        );
        assert_eq!(
            PdoMapping::new(vec![
                PdoEntry::raw(ObjectAddress::new(0x6064, 0), 32, true);
                3
            ]),
            Err(PdoError::TooManyBits(96))
        );
        assert_eq!(
            PdoMapping::new(vec![PdoEntry::raw(ObjectAddress::new(0x6064, 0), 0, true)]),
            Err(PdoError::BadBitLength { entry: 0, bits: 0 })
        );
        assert_eq!(
            PdoMapping::new(vec![
                PdoEntry::raw(ObjectAddress::new(0x6064, 0), 8, true).scaled(0.0, 0.0)
            ]),
            Err(PdoError::BadScale { entry: 0 })
        );
    }

    /// Entries of random lengths, cut where the next would pass 64 bits.
    fn mapping() -> impl Strategy<Value = PdoMapping> {
        proptest::collection::vec((1u8..=64, any::<bool>()), 1..=8).prop_map(|spec| {
            let mut total = 0u32;
            let entries = spec
                .into_iter()
                .take_while(|(bits, _)| {
                    total += u32::from(*bits);
                    total <= 64
                })
                .enumerate()
                .map(|(i, (bits, signed))| {
                    PdoEntry::raw(ObjectAddress::new(0x2000 + i as u16, 0), bits, signed)
                })
                .collect();
            PdoMapping::new(entries).unwrap()
        })
    }

    proptest! {
        #[test]
        fn raw_round_trip(m in mapping(), seed in any::<[u64; 8]>()) {
            let raw: Vec<u64> = m.entries().iter().zip(seed).map(|(e, s)| s & e.mask()).collect();
            let packed = m.pack_raw(&raw).unwrap();
            prop_assert_eq!(packed.as_bytes().len(), m.dlc());
            let back = m.unpack_raw(packed.as_bytes()).unwrap();
            prop_assert_eq!(back.as_slice(), raw.as_slice());
        }

        #[test]
        fn scaled_round_trip(raw in any::<i16>(), scale in 0.001f64..10.0, offset in -100f64..100.0) {
            let m = PdoMapping::new(vec![PdoEntry::raw(ObjectAddress::new(0x6077, 0), 16, true).scaled(scale, offset)]).unwrap();
            let bytes = raw.to_le_bytes();
            let v = m.unpack(&bytes).unwrap();
            let packed = m.pack(&v).unwrap();
            prop_assert_eq!(packed.as_bytes(), &bytes[..]);
        }

        #[test]
        fn unpack_never_panics(m in mapping(), data in proptest::collection::vec(any::<u8>(), 0..=8)) {
            let _ = m.unpack(&data);
        }
    }
}
