//! The CiA 402 power drive state machine (CiA 402-2 §8.1.3, figure 16) as one transition
//! table, the statusword decoding of its states (table 30) and the controlword commands
//! (table 31). The drive client plans with it; an emulated drive executes it.

use std::fmt;

use super::words::{Controlword, Statusword};

/// The eight states of the power drive state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PowerState {
    /// Initialising; the drive leaves it by itself.
    NotReadyToSwitchOn,
    /// Power stage off; the start of every enable sequence.
    SwitchOnDisabled,
    /// High voltage may be applied; power stage off.
    ReadyToSwitchOn,
    /// Power stage on, no torque.
    SwitchedOn,
    /// The drive follows its set-points.
    OperationEnabled,
    /// The quick-stop function is running or done (per 0x605A).
    QuickStopActive,
    /// A fault was detected; the fault reaction (0x605E) is running.
    FaultReactionActive,
    /// Fault: power stage off until a fault reset.
    Fault,
}

/// `(mask, value, state)`: `statusword & mask == value` (CiA 402-2 table 30).
const STATE_PATTERNS: [(u16, u16, PowerState); 8] = {
    let m = Statusword::STATE_MASK.bits();
    let q = Statusword::STATE_MASK_QS.bits();
    [
        (m, 0x00, PowerState::NotReadyToSwitchOn),
        (m, 0x40, PowerState::SwitchOnDisabled),
        (q, 0x21, PowerState::ReadyToSwitchOn),
        (q, 0x23, PowerState::SwitchedOn),
        (q, 0x27, PowerState::OperationEnabled),
        (q, 0x07, PowerState::QuickStopActive),
        (m, 0x0F, PowerState::FaultReactionActive),
        (m, 0x08, PowerState::Fault),
    ]
};

impl PowerState {
    /// All eight states.
    pub const ALL: [Self; 8] = [
        Self::NotReadyToSwitchOn,
        Self::SwitchOnDisabled,
        Self::ReadyToSwitchOn,
        Self::SwitchedOn,
        Self::OperationEnabled,
        Self::QuickStopActive,
        Self::FaultReactionActive,
        Self::Fault,
    ];

    /// The state a statusword reports; `None` for a pattern CiA 402 does not define.
    pub fn from_statusword(sw: Statusword) -> Option<Self> {
        STATE_PATTERNS
            .iter()
            .find(|(mask, value, _)| sw.bits() & mask == *value)
            .map(|(_, _, s)| *s)
    }

    /// The state bits of this state's statusword (what an emulated drive reports; other bits
    /// such as voltage enabled or remote are the drive's to add).
    pub fn statusword(self) -> Statusword {
        let value = STATE_PATTERNS
            .iter()
            .find(|(_, _, s)| *s == self)
            .map_or(0, |(_, v, _)| *v);
        Statusword::from_bits_retain(value)
    }

    /// Whether the drive may produce torque in this state.
    pub fn may_produce_torque(self) -> bool {
        matches!(
            self,
            Self::OperationEnabled | Self::QuickStopActive | Self::FaultReactionActive
        )
    }
}

impl fmt::Display for PowerState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::NotReadyToSwitchOn => "not ready to switch on",
            Self::SwitchOnDisabled => "switch on disabled",
            Self::ReadyToSwitchOn => "ready to switch on",
            Self::SwitchedOn => "switched on",
            Self::OperationEnabled => "operation enabled",
            Self::QuickStopActive => "quick stop active",
            Self::FaultReactionActive => "fault reaction active",
            Self::Fault => "fault",
        })
    }
}

/// A device control command (CiA 402-2 table 31).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// Shutdown: `0xxx x110`.
    Shutdown,
    /// Switch on, and from Operation enabled "disable operation": `0xxx 0111`.
    SwitchOn,
    /// Enable operation: `0xxx 1111`.
    EnableOperation,
    /// Disable voltage: `0xxx xx0x`.
    DisableVoltage,
    /// Quick stop: `0xxx x01x`.
    QuickStop,
    /// Fault reset: a rising edge of bit 7.
    FaultReset,
}

impl Command {
    /// "Disable operation" has the bits of switch on; the state tells them apart.
    pub const DISABLE_OPERATION: Self = Self::SwitchOn;

    /// The canonical controlword of the command (mode-specific and halt bits clear).
    pub fn controlword(self) -> Controlword {
        match self {
            Self::Shutdown => Controlword::CMD_SHUTDOWN,
            Self::SwitchOn => Controlword::CMD_SWITCH_ON,
            Self::EnableOperation => Controlword::CMD_ENABLE_OPERATION,
            Self::DisableVoltage => Controlword::CMD_DISABLE_VOLTAGE,
            Self::QuickStop => Controlword::CMD_QUICK_STOP,
            Self::FaultReset => Controlword::CMD_FAULT_RESET,
        }
    }

    /// The command a drive sees in `cw`, given the controlword before it (for the fault-reset
    /// edge). With bit 7 held high no command is given.
    pub fn decode(cw: Controlword, previous: Controlword) -> Option<Self> {
        let fault_reset = Controlword::FAULT_RESET;
        if cw.contains(fault_reset) {
            return (!previous.contains(fault_reset)).then_some(Self::FaultReset);
        }
        let b = cw.bits();
        Some(if b & 0x02 == 0 {
            Self::DisableVoltage
        } else if b & 0x04 == 0 {
            Self::QuickStop
        } else if b & 0x01 == 0 {
            Self::Shutdown
        } else if b & 0x08 == 0 {
            Self::SwitchOn
        } else {
            Self::EnableOperation
        })
    }
}

/// What moves the state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Trigger {
    /// A controlword command.
    Command(Command),
    /// The drive moves by itself (initialisation done, fault reaction or quick stop done).
    Automatic,
    /// The drive detected a fault.
    Fault,
}

/// Where a transition starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Source {
    /// One state.
    State(PowerState),
    /// Any state except the fault states themselves.
    Any,
}

/// One numbered transition of CiA 402-2 figure 16.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Transition {
    /// Its number in the standard.
    pub number: u8,
    /// From.
    pub from: Source,
    /// On.
    pub trigger: Trigger,
    /// To.
    pub to: PowerState,
}

const fn t(number: u8, from: PowerState, trigger: Trigger, to: PowerState) -> Transition {
    Transition {
        number,
        from: Source::State(from),
        trigger,
        to,
    }
}

use Command as C;
use PowerState as S;
use Trigger::{Automatic, Command as Cmd};

/// The state machine, one line per transition (CiA 402-2 §8.1.3.2). Transition 12 happens
/// automatically when the quick stop completes with 0x605A in 0..=3; transition 16 only with
/// 0x605A in 5..=8 (the drive decides).
pub const TRANSITIONS: &[Transition] = &[
    t(1, S::NotReadyToSwitchOn, Automatic, S::SwitchOnDisabled),
    t(2, S::SwitchOnDisabled, Cmd(C::Shutdown), S::ReadyToSwitchOn),
    t(3, S::ReadyToSwitchOn, Cmd(C::SwitchOn), S::SwitchedOn),
    t(
        4,
        S::SwitchedOn,
        Cmd(C::EnableOperation),
        S::OperationEnabled,
    ),
    t(
        5,
        S::OperationEnabled,
        Cmd(C::DISABLE_OPERATION),
        S::SwitchedOn,
    ),
    t(6, S::SwitchedOn, Cmd(C::Shutdown), S::ReadyToSwitchOn),
    t(
        7,
        S::ReadyToSwitchOn,
        Cmd(C::DisableVoltage),
        S::SwitchOnDisabled,
    ),
    t(
        7,
        S::ReadyToSwitchOn,
        Cmd(C::QuickStop),
        S::SwitchOnDisabled,
    ),
    t(8, S::OperationEnabled, Cmd(C::Shutdown), S::ReadyToSwitchOn),
    t(
        9,
        S::OperationEnabled,
        Cmd(C::DisableVoltage),
        S::SwitchOnDisabled,
    ),
    t(
        10,
        S::SwitchedOn,
        Cmd(C::DisableVoltage),
        S::SwitchOnDisabled,
    ),
    t(10, S::SwitchedOn, Cmd(C::QuickStop), S::SwitchOnDisabled),
    t(
        11,
        S::OperationEnabled,
        Cmd(C::QuickStop),
        S::QuickStopActive,
    ),
    t(
        12,
        S::QuickStopActive,
        Cmd(C::DisableVoltage),
        S::SwitchOnDisabled,
    ),
    t(12, S::QuickStopActive, Automatic, S::SwitchOnDisabled),
    Transition {
        number: 13,
        from: Source::Any,
        trigger: Trigger::Fault,
        to: S::FaultReactionActive,
    },
    t(14, S::FaultReactionActive, Automatic, S::Fault),
    t(15, S::Fault, Cmd(C::FaultReset), S::SwitchOnDisabled),
    t(
        16,
        S::QuickStopActive,
        Cmd(C::EnableOperation),
        S::OperationEnabled,
    ),
];

/// The transition `trigger` takes from `state`, if any (otherwise the state stays).
pub fn transition(state: PowerState, trigger: Trigger) -> Option<&'static Transition> {
    TRANSITIONS.iter().find(|t| {
        t.trigger == trigger
            && match t.from {
                Source::State(s) => s == state,
                Source::Any => !matches!(state, S::FaultReactionActive | S::Fault),
            }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cw(bits: u16) -> Controlword {
        Controlword::from_bits_retain(bits)
    }

    #[test]
    fn statusword_decodes_all_eight_states() {
        let cases = [
            (0x0000, S::NotReadyToSwitchOn),
            (0x0020, S::NotReadyToSwitchOn),
            (0x0040, S::SwitchOnDisabled),
            (0x0060, S::SwitchOnDisabled),
            (0x0021, S::ReadyToSwitchOn),
            (0x0031, S::ReadyToSwitchOn),
            (0x0023, S::SwitchedOn),
            (0x0027, S::OperationEnabled),
            (0x0637, S::OperationEnabled),
            (0x0007, S::QuickStopActive),
            (0x0017, S::QuickStopActive),
            (0x000F, S::FaultReactionActive),
            (0x002F, S::FaultReactionActive),
            (0x0008, S::Fault),
            (0x0028, S::Fault),
            (0x0218, S::Fault),
        ];
        for (bits, state) in cases {
            assert_eq!(
                PowerState::from_statusword(Statusword::from_bits_retain(bits)),
                Some(state),
                "{bits:#06x}"
            );
        }
        // Bits outside the masks do not matter; undefined patterns decode to nothing.
        assert_eq!(
            PowerState::from_statusword(Statusword::from_bits_retain(0xFF90 | 0x27)),
            Some(S::OperationEnabled)
        );
        assert_eq!(
            PowerState::from_statusword(Statusword::from_bits_retain(0x0001)),
            None
        );
        for s in PowerState::ALL {
            assert_eq!(PowerState::from_statusword(s.statusword()), Some(s));
        }
    }

    #[test]
    fn exhaustive_statusword_decoding_never_panics() {
        for bits in 0..=u16::MAX {
            let _ = PowerState::from_statusword(Statusword::from_bits_retain(bits));
        }
    }

    #[test]
    fn command_decoding() {
        let none = Controlword::empty();
        for c in [
            C::Shutdown,
            C::SwitchOn,
            C::EnableOperation,
            C::DisableVoltage,
            C::QuickStop,
            C::FaultReset,
        ] {
            assert_eq!(Command::decode(c.controlword(), none), Some(c));
        }
        // "x" bits do not matter.
        assert_eq!(Command::decode(cw(0x0E), none), Some(C::Shutdown));
        assert_eq!(Command::decode(cw(0x0B), none), Some(C::QuickStop));
        assert_eq!(Command::decode(cw(0x0D), none), Some(C::DisableVoltage));
        assert_eq!(Command::decode(cw(0x010F), none), Some(C::EnableOperation));
        // Fault reset acts on the edge only.
        assert_eq!(Command::decode(cw(0x80), cw(0x80)), None);
        assert_eq!(Command::decode(cw(0x8F), cw(0x0F)), Some(C::FaultReset));
    }

    /// Every transition of the table, one by one: from its state, its trigger leads to its
    /// target (the first matching line decides, so duplicates must agree).
    #[test]
    fn each_transition() {
        for tr in TRANSITIONS {
            let froms: Vec<PowerState> = match tr.from {
                Source::State(s) => vec![s],
                Source::Any => PowerState::ALL
                    .into_iter()
                    .filter(|s| !matches!(s, S::FaultReactionActive | S::Fault))
                    .collect(),
            };
            for from in froms {
                let got = transition(from, tr.trigger).map(|t| (t.number, t.to));
                assert_eq!(got, Some((tr.number, tr.to)), "{from} on {:?}", tr.trigger);
            }
        }
        let numbers: Vec<u8> = TRANSITIONS.iter().map(|t| t.number).collect();
        for n in 1..=16 {
            assert!(numbers.contains(&n), "transition {n} missing");
        }
    }

    #[test]
    fn illegal_commands_change_nothing() {
        assert!(transition(S::SwitchOnDisabled, Cmd(C::EnableOperation)).is_none());
        assert!(transition(S::SwitchOnDisabled, Cmd(C::SwitchOn)).is_none());
        assert!(transition(S::Fault, Cmd(C::Shutdown)).is_none());
        assert!(transition(S::Fault, Trigger::Fault).is_none());
        assert!(transition(S::FaultReactionActive, Cmd(C::FaultReset)).is_none());
        assert!(transition(S::NotReadyToSwitchOn, Cmd(C::Shutdown)).is_none());
        assert!(transition(S::ReadyToSwitchOn, Cmd(C::EnableOperation)).is_none());
    }
}
