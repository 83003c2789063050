//! Controlword (0x6040) and statusword (0x6041) as bit flags (CiA 402-2 §8.4.1, §8.4.2).

use bitflags::bitflags;

bitflags! {
    /// Controlword, object 0x6040 (CiA 402-2 §8.4.1). Bits 4-6 and 9 are mode specific.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
    pub struct Controlword: u16 {
        /// Bit 0 switch on.
        const SWITCH_ON = 1 << 0;
        /// Bit 1 enable voltage.
        const ENABLE_VOLTAGE = 1 << 1;
        /// Bit 2 quick stop (0 = quick stop requested).
        const QUICK_STOP = 1 << 2;
        /// Bit 3 enable operation.
        const ENABLE_OPERATION = 1 << 3;
        /// Bit 4 mode specific (PP: new set-point; homing: start).
        const MODE_4 = 1 << 4;
        /// Bit 5 mode specific (PP: change set immediately).
        const MODE_5 = 1 << 5;
        /// Bit 6 mode specific (PP: relative).
        const MODE_6 = 1 << 6;
        /// Bit 7 fault reset, acting on its rising edge.
        const FAULT_RESET = 1 << 7;
        /// Bit 8 halt.
        const HALT = 1 << 8;
        /// Bit 9 mode specific (PP: change on set-point).
        const MODE_9 = 1 << 9;
        /// Bits 11-15 manufacturer specific.
        const MANUFACTURER = 0xF800;
    }
}

bitflags! {
    /// Statusword, object 0x6041 (CiA 402-2 §8.4.2).
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
    pub struct Statusword: u16 {
        /// Bit 0 ready to switch on.
        const READY_TO_SWITCH_ON = 1 << 0;
        /// Bit 1 switched on.
        const SWITCHED_ON = 1 << 1;
        /// Bit 2 operation enabled.
        const OPERATION_ENABLED = 1 << 2;
        /// Bit 3 fault.
        const FAULT = 1 << 3;
        /// Bit 4 voltage enabled.
        const VOLTAGE_ENABLED = 1 << 4;
        /// Bit 5 quick stop (0 = quick stop active).
        const QUICK_STOP = 1 << 5;
        /// Bit 6 switch on disabled.
        const SWITCH_ON_DISABLED = 1 << 6;
        /// Bit 7 warning.
        const WARNING = 1 << 7;
        /// Bit 8 manufacturer specific.
        const MANUFACTURER_8 = 1 << 8;
        /// Bit 9 remote: the controlword is processed.
        const REMOTE = 1 << 9;
        /// Bit 10 target reached.
        const TARGET_REACHED = 1 << 10;
        /// Bit 11 internal limit active.
        const INTERNAL_LIMIT = 1 << 11;
        /// Bit 12 mode specific (PP: set-point acknowledge; CSx: target value ignored).
        const MODE_12 = 1 << 12;
        /// Bit 13 mode specific (PP, CSP: following error).
        const MODE_13 = 1 << 13;
        /// Bits 14-15 manufacturer specific.
        const MANUFACTURER = 0xC000;
    }
}

/// Device control commands (CiA 402-2 table 31), canonical words; mode-specific and halt
/// bits clear. Fault reset acts on the rising edge of bit 7 only.
impl Controlword {
    /// Shutdown: to Ready to switch on.
    pub const CMD_SHUTDOWN: Self = Self::from_bits_retain(0x06);
    /// Switch on: to Switched on.
    pub const CMD_SWITCH_ON: Self = Self::from_bits_retain(0x07);
    /// Disable operation (from Operation enabled): the bits of switch on.
    pub const CMD_DISABLE_OPERATION: Self = Self::from_bits_retain(0x07);
    /// Enable operation: to Operation enabled.
    pub const CMD_ENABLE_OPERATION: Self = Self::from_bits_retain(0x0F);
    /// Disable voltage: to Switch on disabled.
    pub const CMD_DISABLE_VOLTAGE: Self = Self::from_bits_retain(0x00);
    /// Quick stop.
    pub const CMD_QUICK_STOP: Self = Self::from_bits_retain(0x02);
    /// Fault reset (bit 7; the edge counts).
    pub const CMD_FAULT_RESET: Self = Self::from_bits_retain(0x80);
}

impl Statusword {
    /// The bits that tell the power state when the quick-stop bit matters (CiA 402-2 table 30).
    pub const STATE_MASK_QS: Self = Self::from_bits_retain(0x6F);
    /// The bits that tell the power state when it does not.
    pub const STATE_MASK: Self = Self::from_bits_retain(0x4F);
}
