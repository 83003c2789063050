//! The `Bus` interface and its transports, chosen by a URL (`--bus`).
//!
//! | URL | transport |
//! |---|---|
//! | `socketcan:IFACE` | a Linux SocketCAN interface (`can0`, `vcan0`) |
//! | `virtual:NAME` | the shared-memory virtual bus on iceoryx2, for machines without vcan |
//! | `inproc:NAME` | an in-process bus (threads of one process; unit tests, embedded plant) |
//!
//! Every transport moves the same [`CanFrame`]s. A transport never blocks a sender on a slow
//! receiver: a full receive queue drops its oldest frame and counts it ([`BusEvent::Overflow`]).

use std::time::Duration;

use crate::frame::CanFrame;

pub mod exchange;
pub mod inproc;
pub mod ipc_root;
mod queue;
pub mod shm;
pub mod socketcan;
mod url;

pub use url::{BusUrl, BusUrlError};

/// What a receiver can see on a bus besides frames: the controller state as SocketCAN reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ControllerError {
    /// The controller went bus-off (too many transmit errors).
    BusOff,
    /// The controller is error-passive (receive or transmit).
    ErrorPassive,
    /// The error counters passed the warning level.
    ErrorWarning,
    /// The controller was restarted after bus-off.
    Restarted,
    /// No node acknowledged a frame.
    NoAck,
    /// Transmission timed out.
    TxTimeout,
    /// Arbitration was lost.
    LostArbitration,
    /// A protocol violation (bit, form, stuff error) on the wire.
    Protocol,
    /// A transceiver fault.
    Transceiver,
    /// A receive-buffer overflow in the controller.
    ControllerOverflow,
    /// Any other error frame; the raw error class is kept.
    Other(u32),
}

/// One thing received from a bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BusEvent {
    /// A data or remote frame from another node (or our own, when asked for).
    Frame(CanFrame),
    /// An error frame, decoded.
    Error(ControllerError, CanFrame),
    /// Frames were dropped because the receive queue was full (oldest first).
    Overflow {
        /// How many frames were lost since the last report.
        dropped: u64,
    },
}

/// Counters of one attachment to a bus.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BusStats {
    /// Frames sent by this endpoint.
    pub sent: u64,
    /// Frames delivered to this endpoint.
    pub received: u64,
    /// Frames lost to a full receive queue.
    pub dropped: u64,
}

/// What went wrong on a bus, as a kind generic code can react to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum BusErrorKind {
    /// The transport does not exist on this machine (e.g. a kernel without CAN).
    Unsupported,
    /// The interface or bus could not be found or opened.
    NotFound,
    /// Permission denied.
    Permission,
    /// The controller is bus-off: nothing can be sent.
    BusOff,
    /// The transmit queue is full.
    TxQueueFull,
    /// The other side is gone (shared-memory peer or socket closed).
    PeerGone,
    /// Any other I/O failure.
    Io,
}

/// A bus failure with the context an operator needs.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{url}: {message}")]
pub struct BusError {
    /// What kind of failure.
    pub kind: BusErrorKind,
    /// The bus it happened on.
    pub url: String,
    /// A plain sentence naming the cause.
    pub message: String,
}

impl BusError {
    /// A new error of `kind` on `url`.
    pub fn new(kind: BusErrorKind, url: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            kind,
            url: url.into(),
            message: message.into(),
        }
    }

    /// A failure the bus recovers from by itself (bus-off, the interface down, a full transmit
    /// queue): the frame is lost, the endpoint stays usable. A CAN node rides these out.
    pub fn is_transient(&self) -> bool {
        matches!(self.kind, BusErrorKind::BusOff | BusErrorKind::TxQueueFull)
    }
}

/// Options for attaching to a bus.
#[derive(Debug, Clone)]
pub struct AttachOptions {
    /// Receive our own frames back (SocketCAN's `CAN_RAW_RECV_OWN_MSGS`).
    pub recv_own: bool,
    /// Capacity of the receive queue in frames; when full, the oldest is dropped and counted.
    pub queue_len: usize,
    /// A name for this node (logs, iceoryx2 node name).
    pub node_name: String,
    /// Shared-memory bus: poll this long for a frame before sleeping (zero: sleep at once).
    /// Trades CPU for wake-up latency; the real-time loop uses it for its collect window.
    pub spin: Duration,
    /// Shared-memory bus: the iceoryx2 root folder; `None`: `$TBM_IPC_ROOT`, else the default.
    pub ipc_root: Option<std::path::PathBuf>,
}

impl Default for AttachOptions {
    fn default() -> Self {
        Self {
            recv_own: false,
            queue_len: 1024,
            node_name: "tbm".into(),
            spin: Duration::ZERO,
            ipc_root: None,
        }
    }
}

/// A classic CAN bus endpoint: send frames, receive what other nodes sent.
///
/// Implemented by SocketCAN, the shared-memory virtual bus and the in-process bus.
pub trait Bus: Send {
    /// Send one frame. Never waits for a receiver.
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError>;

    /// The next event, waiting at most `timeout` (zero: do not wait). `Ok(None)` on timeout.
    fn recv(&mut self, timeout: Duration) -> Result<Option<BusEvent>, BusError>;

    /// Counters since attach.
    fn stats(&self) -> BusStats;

    /// The URL this endpoint was opened with.
    fn url(&self) -> &str;
}

/// Open the bus a URL names.
pub fn open(url: &str, options: &AttachOptions) -> Result<Box<dyn Bus>, BusError> {
    let parsed: BusUrl = url
        .parse()
        .map_err(|e: BusUrlError| BusError::new(BusErrorKind::NotFound, url, e.to_string()))?;
    Ok(match parsed {
        BusUrl::SocketCan(iface) => Box::new(socketcan::SocketCanBus::open(&iface, options)?),
        BusUrl::Virtual(name) => Box::new(shm::ShmBus::attach(&name, options)?),
        BusUrl::InProc(name) => Box::new(inproc::InProcHub::named(&name).attach(options)),
    })
}

/// Linux `CAN_ERR_*` error classes (linux/can/error.h) this crate decodes.
pub mod error_class {
    /// TX timeout (by netdevice driver).
    pub const TX_TIMEOUT: u32 = 0x001;
    /// Lost arbitration (`data[0]` = bit).
    pub const LOSTARB: u32 = 0x002;
    /// Controller problems (`data[1]` says which).
    pub const CRTL: u32 = 0x004;
    /// Protocol violations.
    pub const PROT: u32 = 0x008;
    /// Transceiver status.
    pub const TRX: u32 = 0x010;
    /// No acknowledge on transmission.
    pub const ACK: u32 = 0x020;
    /// Bus off.
    pub const BUSOFF: u32 = 0x040;
    /// Bus error (may flood).
    pub const BUSERROR: u32 = 0x080;
    /// Controller restarted.
    pub const RESTARTED: u32 = 0x100;
    /// `data[1]`: RX buffer overflow.
    pub const CRTL_RX_OVERFLOW: u8 = 0x01;
    /// `data[1]`: TX buffer overflow.
    pub const CRTL_TX_OVERFLOW: u8 = 0x02;
    /// `data[1]`: RX or TX warning level reached.
    pub const CRTL_WARNING: u8 = 0x04 | 0x08;
    /// `data[1]`: RX or TX error passive.
    pub const CRTL_PASSIVE: u8 = 0x10 | 0x20;
}

/// The most severe controller state an error frame reports.
pub fn decode_error(frame: &CanFrame) -> ControllerError {
    use error_class as c;
    let class = frame.raw_id();
    let d1 = frame.payload().get(1).copied().unwrap_or(0);
    if class & c::BUSOFF != 0 {
        ControllerError::BusOff
    } else if class & c::CRTL != 0 && d1 & c::CRTL_PASSIVE != 0 {
        ControllerError::ErrorPassive
    } else if class & c::CRTL != 0 && d1 & c::CRTL_WARNING != 0 {
        ControllerError::ErrorWarning
    } else if class & c::CRTL != 0 && d1 & (c::CRTL_RX_OVERFLOW | c::CRTL_TX_OVERFLOW) != 0 {
        ControllerError::ControllerOverflow
    } else if class & c::RESTARTED != 0 {
        ControllerError::Restarted
    } else if class & c::ACK != 0 {
        ControllerError::NoAck
    } else if class & c::TX_TIMEOUT != 0 {
        ControllerError::TxTimeout
    } else if class & c::LOSTARB != 0 {
        ControllerError::LostArbitration
    } else if class & (c::PROT | c::BUSERROR) != 0 {
        ControllerError::Protocol
    } else if class & c::TRX != 0 {
        ControllerError::Transceiver
    } else {
        ControllerError::Other(class)
    }
}

/// A received frame as an event: error frames decoded, the rest passed on.
pub(crate) fn classify(frame: CanFrame) -> BusEvent {
    match frame.kind() {
        crate::frame::FrameKind::Error => BusEvent::Error(decode_error(&frame), frame),
        _ => BusEvent::Frame(frame),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_frames_decode_to_typed_states() {
        let e = |class, d1| CanFrame::error(class, [0, d1, 0, 0, 0, 0, 0, 0]).unwrap();
        assert_eq!(decode_error(&e(0x40, 0)), ControllerError::BusOff);
        assert_eq!(decode_error(&e(0x04, 0x20)), ControllerError::ErrorPassive);
        assert_eq!(decode_error(&e(0x04, 0x08)), ControllerError::ErrorWarning);
        assert_eq!(decode_error(&e(0x100, 0)), ControllerError::Restarted);
        assert_eq!(decode_error(&e(0x20, 0)), ControllerError::NoAck);
        assert_eq!(decode_error(&e(0x1000, 0)), ControllerError::Other(0x1000));
        assert!(matches!(
            classify(e(0x40, 0)),
            BusEvent::Error(ControllerError::BusOff, _)
        ));
    }

    #[test]
    fn open_refuses_bad_urls_with_reason() {
        let err = open("tcp:1", &AttachOptions::default()).err().unwrap();
        assert!(err.to_string().contains("unknown bus scheme"), "{err}");
    }
}
