//! The start-up sequence of a drive: the SDO writes safety relies on (DESIGN.md, "Safety",
//! layer 1), each read back and compared, after the node's identity is checked against the bus
//! map's (when it names one). A differing read-back or identity is a typed error.

use crate::canopen::ObjectAddress;
use std::time::Duration;

use super::mode::{MODES_OF_OPERATION, MODES_OF_OPERATION_DISPLAY, Mode};
use crate::busmap::IdentitySection;
use crate::canopen::NodeId;
use crate::canopen::sdo::{SdoDone, SdoError, SdoEvent, SdoOp};

/// Abort connection option code (CiA 402-2 §8.4.9, i16).
pub const ABORT_CONNECTION_OPTION: u16 = 0x6007;
/// Quick stop option code (CiA 402-2 §8.4.10, i16).
pub const QUICK_STOP_OPTION: u16 = 0x605A;
/// Max torque, per mille of rated torque (CiA 402-2 §8.4.31, u16).
pub const MAX_TORQUE: u16 = 0x6072;
/// Consumer heartbeat time (CiA 301 §7.5.2.33, u32 array: node id << 16 | time ms).
pub const CONSUMER_HEARTBEAT_TIME: u16 = 0x1016;
/// Producer heartbeat time (CiA 301 §7.5.2.34, u16 ms).
pub const PRODUCER_HEARTBEAT_TIME: u16 = 0x1017;
/// Software position limit (CiA 402-2 §12.3.2, i32 array: 1 min, 2 max, position units).
pub const SOFTWARE_POSITION_LIMIT: u16 = 0x607D;
/// Following error window (CiA 402-2 §12.3.1, u32 position units).
pub const FOLLOWING_ERROR_WINDOW: u16 = 0x6065;
/// Store parameters (CiA 301 §7.5.2.13, sub 1 "save all parameters").
pub const STORE_PARAMETERS: u16 = 0x1010;
/// Restore default parameters (CiA 301 §7.5.2.14, sub 1 "all parameters", in force after the
/// next reset).
pub const RESTORE_DEFAULT_PARAMETERS: u16 = 0x1011;
/// The signature written to 0x1010 to store: ASCII "save", little-endian (CiA 301 §7.5.2.13).
pub const SAVE_SIGNATURE: u32 = u32::from_le_bytes(*b"save");
/// The signature written to 0x1011 to restore the defaults: ASCII "load" (CiA 301 §7.5.2.14).
pub const LOAD_SIGNATURE: u32 = u32::from_le_bytes(*b"load");

/// What a drive must hold before it is started.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StartupConfig {
    /// The master's node id, whose heartbeat the drive consumes.
    pub master: NodeId,
    /// The drive's consumer time for the master's heartbeat, ms (0x1016 sub 1).
    pub consumer_time_ms: u16,
    /// The drive's own heartbeat period, ms (0x1017).
    pub producer_time_ms: u16,
    /// Max torque, per mille of rated torque (0x6072).
    pub max_torque_permille: u16,
    /// Quick stop option code (0x605A).
    pub quick_stop_option: i16,
    /// Abort connection option code (0x6007): what the drive does when the master's heartbeat
    /// is lost.
    pub abort_connection_option: i16,
    /// Mode of operation (0x6060, read back from 0x6061).
    pub mode: Mode,
    /// Software position limits, min and max, position units (0x607D:1, :2).
    pub position_limits_inc: Option<[i32; 2]>,
    /// Following error window, position units (0x6065).
    pub following_error_window_inc: Option<u32>,
}

/// One write and its read-back.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StartupStep {
    /// What it is, for messages.
    pub what: &'static str,
    /// Object written.
    pub object: ObjectAddress,
    /// Bytes written (little-endian).
    pub value: Vec<u8>,
    /// Object read back (0x6061 for 0x6060, otherwise the one written).
    pub read_back: ObjectAddress,
    /// Written and read back, or only read and compared.
    pub kind: StepKind,
}

/// What a start-up step does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepKind {
    /// Write the value, read it back, compare.
    Write,
    /// Only read: the node's identity must be the expected u32 (never written).
    Identity,
    /// Only read: the value the node holds must be the commissioning record's (never written:
    /// what a drive holds before the start-up writes anything is what it stored).
    Stored,
}

impl StepKind {
    /// Whether the step only reads.
    pub fn check_only(self) -> bool {
        self != StepKind::Write
    }
}

/// The steps in order: torque limit and stop behaviour first, then heartbeats, then the mode.
pub fn startup_steps(c: &StartupConfig) -> Vec<StartupStep> {
    let step = |what, index, sub, value: Vec<u8>| StartupStep {
        what,
        object: ObjectAddress::new(index, sub),
        value,
        read_back: ObjectAddress::new(index, sub),
        kind: StepKind::Write,
    };
    let consumer = u32::from(c.master.get()) << 16 | u32::from(c.consumer_time_ms);
    let mut steps = vec![
        step(
            "max torque",
            MAX_TORQUE,
            0,
            c.max_torque_permille.to_le_bytes().to_vec(),
        ),
        step(
            "quick stop option",
            QUICK_STOP_OPTION,
            0,
            c.quick_stop_option.to_le_bytes().to_vec(),
        ),
        step(
            "abort connection option",
            ABORT_CONNECTION_OPTION,
            0,
            c.abort_connection_option.to_le_bytes().to_vec(),
        ),
        step(
            "heartbeat consumer",
            CONSUMER_HEARTBEAT_TIME,
            1,
            consumer.to_le_bytes().to_vec(),
        ),
        producer_heartbeat_step(c.producer_time_ms),
        StartupStep {
            what: "mode of operation",
            object: ObjectAddress::new(MODES_OF_OPERATION, 0),
            value: vec![c.mode.to_i8() as u8],
            read_back: ObjectAddress::new(MODES_OF_OPERATION_DISPLAY, 0),
            kind: StepKind::Write,
        },
    ];
    // The drive's own limits, where the machine sets them: after the torque limit, before the
    // heartbeats (the mode stays last).
    let mut limits = Vec::new();
    if let Some([min, max]) = c.position_limits_inc {
        limits.push(step(
            "software position limit min",
            SOFTWARE_POSITION_LIMIT,
            1,
            min.to_le_bytes().to_vec(),
        ));
        limits.push(step(
            "software position limit max",
            SOFTWARE_POSITION_LIMIT,
            2,
            max.to_le_bytes().to_vec(),
        ));
    }
    if let Some(w) = c.following_error_window_inc {
        limits.push(step(
            "following error window",
            FOLLOWING_ERROR_WINDOW,
            0,
            w.to_le_bytes().to_vec(),
        ));
    }
    steps.splice(3..3, limits);
    steps
}

/// The write of a node's own heartbeat period (0x1017), read back: every node's start-up
/// has it, a drive's among its other steps.
pub fn producer_heartbeat_step(producer_time_ms: u16) -> StartupStep {
    StartupStep {
        what: "heartbeat producer",
        object: ObjectAddress::new(PRODUCER_HEARTBEAT_TIME, 0),
        value: producer_time_ms.to_le_bytes().to_vec(),
        read_back: ObjectAddress::new(PRODUCER_HEARTBEAT_TIME, 0),
        kind: StepKind::Write,
    }
}

/// Identity object (CiA 301 §7.5.2.37): 1 vendor-ID, 2 product code, 3 revision (u32).
pub const IDENTITY: u16 = 0x1018;

/// The reads that check a node's identity against `expected`, first in its start-up: a node other
/// than the map's is refused before anything is written to it.
pub fn identity_steps(expected: &IdentitySection) -> Vec<StartupStep> {
    let check = |what, sub, value: u32| StartupStep {
        what,
        object: ObjectAddress::new(IDENTITY, sub),
        value: value.to_le_bytes().to_vec(),
        read_back: ObjectAddress::new(IDENTITY, sub),
        kind: StepKind::Identity,
    };
    let mut steps = vec![
        check("vendor-ID", 1, expected.vendor_id),
        check("product code", 2, expected.product_code),
    ];
    if let Some(r) = expected.revision {
        steps.push(check("revision", 3, r));
    }
    steps
}

/// Why the start-up failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StartupError {
    /// A write or read-back failed.
    #[error("{what} ({object}): {error}")]
    Sdo {
        /// The step.
        what: &'static str,
        /// Object.
        object: ObjectAddress,
        /// Why.
        error: SdoError,
    },
    /// The read-back differs from what was written.
    #[error("{what} ({object}): wrote {wrote:02x?}, read back {read:02x?}")]
    Mismatch {
        /// The step.
        what: &'static str,
        /// Object read back.
        object: ObjectAddress,
        /// Bytes written.
        wrote: Vec<u8>,
        /// Bytes read.
        read: Vec<u8>,
    },
    /// The node does not hold what its commissioning record says it stored.
    #[error(
        "{what} ({object}): the commissioning record says {recorded}, the drive holds {read}: \
         commission it again (tbm commission) or bring back the drive that was commissioned"
    )]
    NotAsCommissioned {
        /// The step.
        what: &'static str,
        /// Object read.
        object: ObjectAddress,
        /// The record's value, as written for people.
        recorded: String,
        /// The node's.
        read: String,
    },
    /// The node is not the one the bus map names.
    #[error(
        "{what} ({object}): the bus map expects {expected:#010x}, the node reports {read:#010x}"
    )]
    Identity {
        /// The step.
        what: &'static str,
        /// Object read.
        object: ObjectAddress,
        /// The map's value.
        expected: u32,
        /// The node's.
        read: u32,
    },
}

impl StartupError {
    /// A failed check of an identity read (`check_only` step).
    fn identity(step: &StartupStep, read: Vec<u8>) -> Self {
        let word = |b: &[u8]| {
            let mut w = [0u8; 4];
            let n = b.len().min(4);
            w[..n].copy_from_slice(&b[..n]);
            u32::from_le_bytes(w)
        };
        StartupError::Identity {
            what: step.what,
            object: step.read_back,
            expected: word(&step.value),
            read: word(&read),
        }
    }

    /// A failed check of a stored value (`Stored` step).
    fn not_as_commissioned(step: &StartupStep, read: &[u8]) -> Self {
        StartupError::NotAsCommissioned {
            what: step.what,
            object: step.read_back,
            recorded: shown(step.read_back, &step.value),
            read: shown(step.read_back, read),
        }
    }
}

/// A value read from `object` for people: the identity in hex, anything else as a signed number.
fn shown(object: ObjectAddress, b: &[u8]) -> String {
    if object.index == IDENTITY {
        let mut w = [0u8; 4];
        let n = b.len().min(4);
        w[..n].copy_from_slice(&b[..n]);
        format!("{:#010x}", u32::from_le_bytes(w))
    } else {
        le_signed(b).to_string()
    }
}

/// Little-endian bytes (1 to 8) as a sign-extended integer.
pub fn le_signed(b: &[u8]) -> i64 {
    let n = b.len().min(8);
    if n == 0 {
        return 0;
    }
    let mut w = [0u8; 8];
    w[..n].copy_from_slice(&b[..n]);
    let v = i64::from_le_bytes(w);
    let shift = 64 - 8 * n as u32;
    if shift == 0 { v } else { (v << shift) >> shift }
}

/// Where a start-up stands.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StartupStatus {
    /// Steps remain.
    Running,
    /// Every value is written and confirmed.
    Done,
    /// Stopped at a step.
    Failed(StartupError),
}

/// Whether a read-back equals what was written: the same bytes, or those followed by zero
/// or sign-extension bytes (a server that answers a 2-byte object with 4 unsized bytes).
pub fn same_value(wrote: &[u8], read: &[u8]) -> bool {
    if wrote.is_empty() || read.is_empty() {
        return wrote == read;
    }
    let n = wrote.len().min(read.len());
    if wrote[..n] != read[..n] {
        return false;
    }
    let rest = if wrote.len() > read.len() {
        &wrote[n..]
    } else {
        &read[n..]
    };
    let sign = if wrote[n - 1] & 0x80 != 0 { 0xFF } else { 0x00 };
    rest.iter().all(|b| *b == sign) || rest.iter().all(|b| *b == 0)
}

/// Whether an identity read is the expected u32 exactly: 1 to 4 bytes, zero-extended (never
/// sign-extended, as [`same_value`] allows for a written value).
fn same_identity(expected: &[u8], read: &[u8]) -> bool {
    if read.is_empty() || read.len() > 4 || expected.len() > 4 {
        return false;
    }
    let word = |b: &[u8]| {
        let mut w = [0u8; 4];
        w[..b.len()].copy_from_slice(b);
        u32::from_le_bytes(w)
    };
    word(expected) == word(read)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Write,
    AwaitWrite,
    Read,
    AwaitRead,
}

/// Runs the steps one SDO access at a time: write, read back, compare, next.
#[derive(Debug, Clone)]
pub struct Startup {
    steps: Vec<StartupStep>,
    at: usize,
    phase: Phase,
    status: StartupStatus,
}

impl Startup {
    /// A start-up running `steps`.
    pub fn new(steps: Vec<StartupStep>) -> Self {
        let status = if steps.is_empty() {
            StartupStatus::Done
        } else {
            StartupStatus::Running
        };
        Self {
            steps,
            at: 0,
            phase: Phase::Write,
            status,
        }
    }

    /// The steps.
    pub fn steps(&self) -> &[StartupStep] {
        &self.steps
    }

    /// Running, done or failed.
    pub fn status(&self) -> &StartupStatus {
        &self.status
    }

    /// The next SDO access to run (one at a time; report it to [`handle_sdo`](Self::handle_sdo)).
    #[must_use]
    pub fn poll_sdo(&mut self) -> Option<SdoOp> {
        if self.status != StartupStatus::Running {
            return None;
        }
        let step = self.steps.get(self.at)?;
        match self.phase {
            Phase::Write if step.kind.check_only() => {
                self.phase = Phase::AwaitRead;
                Some(SdoOp::Read {
                    object: step.read_back,
                })
            }
            Phase::Write => {
                self.phase = Phase::AwaitWrite;
                Some(SdoOp::Write {
                    object: step.object,
                    data: step.value.clone(),
                })
            }
            Phase::Read => {
                self.phase = Phase::AwaitRead;
                Some(SdoOp::Read {
                    object: step.read_back,
                })
            }
            Phase::AwaitWrite | Phase::AwaitRead => None,
        }
    }

    /// Feed the result of the access last polled; returns whether it was the awaited one.
    pub fn handle_sdo(&mut self, event: &SdoEvent, _now: Duration) -> bool {
        let Some(step) = self.steps.get(self.at) else {
            return false;
        };
        let awaited = match self.phase {
            Phase::AwaitWrite => step.object,
            Phase::AwaitRead => step.read_back,
            Phase::Write | Phase::Read => return false,
        };
        if event.object != awaited {
            return false;
        }
        let fail = |error| StartupError::Sdo {
            what: step.what,
            object: awaited,
            error,
        };
        match (&event.result, self.phase) {
            (Err(e), _) => self.status = StartupStatus::Failed(fail(*e)),
            (Ok(_), Phase::AwaitWrite) => self.phase = Phase::Read,
            (Ok(SdoDone::Read(read)), _)
                if match step.kind {
                    StepKind::Identity => same_identity(&step.value, read),
                    StepKind::Write | StepKind::Stored => same_value(&step.value, read),
                } =>
            {
                self.at += 1;
                self.phase = Phase::Write;
                if self.at == self.steps.len() {
                    self.status = StartupStatus::Done;
                }
            }
            (Ok(done), _) => {
                let read = match done {
                    SdoDone::Read(r) => r.clone(),
                    SdoDone::Written => vec![],
                };
                match step.kind {
                    StepKind::Identity => {
                        self.status = StartupStatus::Failed(StartupError::identity(step, read));
                        return true;
                    }
                    StepKind::Stored => {
                        self.status =
                            StartupStatus::Failed(StartupError::not_as_commissioned(step, &read));
                        return true;
                    }
                    StepKind::Write => {}
                }
                self.status = StartupStatus::Failed(StartupError::Mismatch {
                    what: step.what,
                    object: awaited,
                    wrote: step.value.clone(),
                    read,
                });
            }
        }
        true
    }
}
