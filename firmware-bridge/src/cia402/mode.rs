//! Modes of operation (0x6060) and their display (0x6061), CiA 402-2 §8.4.3.

use std::fmt;

/// Modes of operation object (i8).
pub const MODES_OF_OPERATION: u16 = 0x6060;
/// Modes of operation display object (i8).
pub const MODES_OF_OPERATION_DISPLAY: u16 = 0x6061;

/// A mode of operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// 1: profile position (PP).
    ProfilePosition,
    /// 3: profile velocity (PV).
    ProfileVelocity,
    /// 4: profile torque (PT).
    ProfileTorque,
    /// 6: homing.
    Homing,
    /// 7: interpolated position.
    InterpolatedPosition,
    /// 8: cyclic synchronous position (CSP).
    CyclicSyncPosition,
    /// 9: cyclic synchronous velocity (CSV).
    CyclicSyncVelocity,
    /// 10: cyclic synchronous torque (CST).
    CyclicSyncTorque,
}

impl Mode {
    /// The value of 0x6060 / 0x6061.
    pub const fn to_i8(self) -> i8 {
        match self {
            Self::ProfilePosition => 1,
            Self::ProfileVelocity => 3,
            Self::ProfileTorque => 4,
            Self::Homing => 6,
            Self::InterpolatedPosition => 7,
            Self::CyclicSyncPosition => 8,
            Self::CyclicSyncVelocity => 9,
            Self::CyclicSyncTorque => 10,
        }
    }

    /// The mode for a value of 0x6061; `None` for 0 (no mode), manufacturer modes and others.
    pub const fn from_i8(v: i8) -> Option<Self> {
        Some(match v {
            1 => Self::ProfilePosition,
            3 => Self::ProfileVelocity,
            4 => Self::ProfileTorque,
            6 => Self::Homing,
            7 => Self::InterpolatedPosition,
            8 => Self::CyclicSyncPosition,
            9 => Self::CyclicSyncVelocity,
            10 => Self::CyclicSyncTorque,
            _ => return None,
        })
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::ProfilePosition => "PP",
            Self::ProfileVelocity => "PV",
            Self::ProfileTorque => "PT",
            Self::Homing => "homing",
            Self::InterpolatedPosition => "IP",
            Self::CyclicSyncPosition => "CSP",
            Self::CyclicSyncVelocity => "CSV",
            Self::CyclicSyncTorque => "CST",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        for v in i8::MIN..=i8::MAX {
            if let Some(m) = Mode::from_i8(v) {
                assert_eq!(m.to_i8(), v);
            }
        }
        assert_eq!(Mode::from_i8(10), Some(Mode::CyclicSyncTorque));
        assert_eq!(Mode::from_i8(0), None);
        assert_eq!(Mode::from_i8(-1), None);
    }
}
