//! The small codes a [`LiveState`](crate::LiveState) carries as bytes, each as a type with one
//! encoder and one decoder.

/// An enum of codes carried as one byte: its `code`, its one decoder `from_code` (`None` for a
/// byte no controller sends) and `ALL`.
macro_rules! byte_code {
    (
        $(#[$meta:meta])*
        pub enum $name:ident {
            $($(#[$vmeta:meta])* $variant:ident = $code:literal),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub enum $name {
            $($(#[$vmeta])* $variant),+
        }

        impl $name {
            /// Every value, in code order.
            pub const ALL: &'static [Self] = &[$(Self::$variant),+];

            /// The byte on the wire.
            pub const fn code(self) -> u8 {
                match self {
                    $(Self::$variant => $code),+
                }
            }

            /// The value a byte names; `None` for a byte no controller sends.
            pub const fn from_code(code: u8) -> Option<Self> {
                match code {
                    $($code => Some(Self::$variant),)+
                    _ => None,
                }
            }
        }
    };
}

pub(crate) use byte_code;

byte_code! {
    /// How the controller's loop keeps time ([`LiveState::timing`](crate::LiveState::timing)).
    pub enum LoopTiming {
        /// Absolute deadlines on the monotonic clock: the machine's timing.
        RealTime = 0,
        /// Virtual time, one period per cycle, as fast as the plant answers.
        LockStep = 1,
        /// Virtual time, each cycle started no earlier than its wall-clock deadline.
        PacedLockStep = 2,
    }
}

impl LoopTiming {
    /// How `trial.json` and the status bar name it.
    pub fn name(self) -> &'static str {
        match self {
            Self::RealTime => "real time",
            Self::LockStep => "lock-step",
            Self::PacedLockStep => "paced lock-step",
        }
    }
}

/// The supervisor's state ([`LiveState::safety`](crate::LiveState::safety)): the safety crate's
/// type, which owns its byte and its word.
pub use safety::SafetyLevel;

byte_code! {
    /// How far the controller has brought the nodes up
    /// ([`LiveState::connection`](crate::LiveState::connection)).
    pub enum ConnectionState {
        /// Waiting for the nodes' boot-up.
        Booting = 0,
        /// Configuring the nodes by SDO.
        Configuring = 1,
        /// Every node operational, PDOs flowing.
        Ready = 2,
        /// A node's start-up failed.
        Failed = 3,
    }
}

byte_code! {
    /// A drive's power state as the supervisor reads its statusword
    /// ([`LiveState::drive_status`](crate::LiveState::drive_status); 255: not known).
    pub enum DrivePower {
        /// Power stage off.
        Disabled = 0,
        /// Operation enabled: it follows its target.
        Enabled = 1,
        /// Quick stop active.
        QuickStop = 2,
        /// Fault.
        Fault = 3,
    }
}

byte_code! {
    /// The running protocol's phase ([`LiveState::phase`](crate::LiveState::phase); 255: no
    /// protocol runs).
    pub enum LivePhase {
        /// No force: the investigator moves the table.
        Idle = 0,
        /// Static hold.
        Hold = 1,
        /// Cyclic flexion, towards the amplitude.
        Flexion = 2,
        /// Cyclic flexion, back towards neutral.
        Extension = 3,
        /// Torque ramp.
        Ramp = 4,
        /// Stopping.
        Stop = 5,
    }
}

/// [`LiveState::phase`](crate::LiveState::phase) while no protocol runs.
pub const PHASE_NONE: u8 = 255;
/// [`LiveState::drive_status`](crate::LiveState::drive_status) of a drive not heard from.
pub const DRIVE_UNKNOWN: u8 = 255;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_decodes_to_itself_and_nothing_else_decodes() {
        fn check<T: Copy + PartialEq + std::fmt::Debug>(
            all: &[T],
            code: fn(T) -> u8,
            from: fn(u8) -> Option<T>,
        ) {
            for &v in all {
                assert_eq!(from(code(v)), Some(v));
            }
            let decoded = (0..=u8::MAX).filter(|&b| from(b).is_some()).count();
            assert_eq!(decoded, all.len());
        }
        check(LoopTiming::ALL, LoopTiming::code, LoopTiming::from_code);
        check(SafetyLevel::ALL, SafetyLevel::code, SafetyLevel::from_code);
        check(
            ConnectionState::ALL,
            ConnectionState::code,
            ConnectionState::from_code,
        );
        check(DrivePower::ALL, DrivePower::code, DrivePower::from_code);
        check(LivePhase::ALL, LivePhase::code, LivePhase::from_code);
        check(
            crate::RequestKind::ALL,
            crate::RequestKind::code,
            crate::RequestKind::from_code,
        );
        assert_eq!(LivePhase::from_code(PHASE_NONE), None);
        assert_eq!(DrivePower::from_code(DRIVE_UNKNOWN), None);
    }
}
