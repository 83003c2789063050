//! The small codes a [`LiveState`](crate::LiveState) carries as bytes, each as a type with one
//! encoder and one decoder.

/// How the controller's loop keeps time ([`LiveState::timing`](crate::LiveState::timing)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopTiming {
    /// Absolute deadlines on the monotonic clock: the machine's timing.
    RealTime,
    /// Virtual time, one period per cycle, as fast as the plant answers.
    LockStep,
    /// Virtual time, each cycle started no earlier than its wall-clock deadline.
    PacedLockStep,
}

impl LoopTiming {
    /// The byte on the wire.
    pub fn code(self) -> u8 {
        match self {
            Self::RealTime => 0,
            Self::LockStep => 1,
            Self::PacedLockStep => 2,
        }
    }

    /// The timing a byte names; `None` for a byte no controller sends.
    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Self::RealTime),
            1 => Some(Self::LockStep),
            2 => Some(Self::PacedLockStep),
            _ => None,
        }
    }

    /// How `trial.json` and the status bar name it.
    pub fn name(self) -> &'static str {
        match self {
            Self::RealTime => "real time",
            Self::LockStep => "lock-step",
            Self::PacedLockStep => "paced lock-step",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_timing_decodes_from_its_own_code() {
        for t in [
            LoopTiming::RealTime,
            LoopTiming::LockStep,
            LoopTiming::PacedLockStep,
        ] {
            assert_eq!(LoopTiming::from_code(t.code()), Some(t));
        }
        assert_eq!(LoopTiming::from_code(3), None);
    }
}
