//! The SDO client for one node: one transfer at a time, the rest queued; expedited and
//! segmented upload and download with toggle checks and a per-request timeout. On a protocol
//! error or a timeout it sends an abort to the server.

use std::collections::VecDeque;
use std::time::Duration;

use super::abort::AbortCode;
use super::codec::{InitData, SEGMENT_LEN, SdoFrameError, SdoRequest, SdoResponse, Segment};
use crate::canopen::node_id::NodeId;
use crate::canopen::object::ObjectAddress;
use crate::frame::CanFrame;

/// Default time to wait for each server response.
pub const DEFAULT_SDO_TIMEOUT: Duration = Duration::from_millis(500);
/// Largest upload the client accepts; a bigger one is aborted with "out of memory".
pub const DEFAULT_MAX_UPLOAD: usize = 64 * 1024;

/// One SDO access.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SdoOp {
    /// Upload (read) an object.
    Read {
        /// The object.
        object: ObjectAddress,
    },
    /// Download (write) bytes, little-endian, to an object.
    Write {
        /// The object.
        object: ObjectAddress,
        /// The value's bytes.
        data: Vec<u8>,
    },
}

impl SdoOp {
    /// The object it reads or writes.
    pub fn object(&self) -> ObjectAddress {
        match self {
            Self::Read { object } | Self::Write { object, .. } => *object,
        }
    }
}

/// Names one submitted transfer; given back in its [`SdoEvent`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct TransferId(pub u64);

/// What went wrong in the protocol (the client then aborts with [`ProtocolError::abort_code`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ProtocolError {
    /// The frame itself did not decode.
    #[error(transparent)]
    Frame(#[from] SdoFrameError),
    /// A segment or its confirmation carried the wrong toggle bit.
    #[error("toggle bit {got} where {expected} was due")]
    Toggle {
        /// Toggle expected.
        expected: bool,
        /// Toggle received.
        got: bool,
    },
    /// A response of a kind that does not fit the transfer's state.
    #[error("unexpected SDO response (command byte {0:#04x})")]
    Unexpected(u8),
    /// The initiate response names another object.
    #[error("response for {object} does not match the request")]
    WrongObject {
        /// The object the response names.
        object: ObjectAddress,
    },
    /// The uploaded bytes differ from the size the server indicated.
    #[error("server indicated {indicated} bytes but sent {received}")]
    SizeMismatch {
        /// Size indicated.
        indicated: u32,
        /// Bytes received.
        received: usize,
    },
    /// The upload is larger than the client accepts.
    #[error("upload of at least {0} bytes is larger than accepted")]
    TooLarge(usize),
    /// A response arrived while no transfer was running.
    #[error("SDO response while no transfer is running")]
    Unsolicited,
}

impl ProtocolError {
    /// The abort code the client sends for it.
    pub fn abort_code(&self) -> AbortCode {
        match self {
            Self::Frame(SdoFrameError::UnknownCommand(_)) | Self::Unexpected(_) => {
                AbortCode::CommandSpecifier
            }
            Self::Toggle { .. } => AbortCode::ToggleBit,
            Self::SizeMismatch { .. } => AbortCode::LengthMismatch,
            Self::TooLarge(_) => AbortCode::OutOfMemory,
            Self::Frame(SdoFrameError::WrongLength(_))
            | Self::WrongObject { .. }
            | Self::Unsolicited => AbortCode::General,
        }
    }
}

/// Why a transfer failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SdoError {
    /// The server aborted.
    #[error("server aborted: {0}")]
    Aborted(AbortCode),
    /// No response within the timeout; the client sent abort 0x0504_0000.
    #[error("no SDO response within {0:?}")]
    Timeout(Duration),
    /// The server broke the protocol; the client sent an abort.
    #[error("SDO protocol error: {0}")]
    Protocol(ProtocolError),
    /// Cancelled by the master (e.g. the node rebooted).
    #[error("SDO transfer cancelled")]
    Cancelled,
}

/// A finished transfer's result.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SdoDone {
    /// The bytes read.
    Read(Vec<u8>),
    /// The write was confirmed.
    Written,
}

/// A transfer finished.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SdoEvent {
    /// Which transfer.
    pub id: TransferId,
    /// The server's node.
    pub node: NodeId,
    /// The object.
    pub object: ObjectAddress,
    /// What came of it.
    pub result: Result<SdoDone, SdoError>,
}

#[derive(Debug)]
enum Stage {
    /// Expedited or segmented download initiated, awaiting the initiate response.
    DownloadInit { data: Vec<u8>, segmented: bool },
    /// Sent a segment, awaiting its confirmation.
    DownloadSegment {
        data: Vec<u8>,
        pos: usize,
        toggle: bool,
        last: bool,
    },
    /// Upload initiated.
    UploadInit,
    /// Requested a segment.
    UploadSegment {
        buf: Vec<u8>,
        size: Option<u32>,
        toggle: bool,
    },
}

#[derive(Debug)]
struct Active {
    id: TransferId,
    object: ObjectAddress,
    stage: Stage,
    deadline: Duration,
}

/// SDO client towards one node's default server.
#[derive(Debug)]
pub struct SdoClient {
    node: NodeId,
    timeout: Duration,
    max_upload: usize,
    queue: VecDeque<(TransferId, SdoOp)>,
    active: Option<Active>,
    transmit: VecDeque<CanFrame>,
    events: VecDeque<SdoEvent>,
}

impl SdoClient {
    /// A client for `node` waiting `timeout` for each response.
    pub fn new(node: NodeId, timeout: Duration) -> Self {
        Self {
            node,
            timeout,
            max_upload: DEFAULT_MAX_UPLOAD,
            queue: VecDeque::new(),
            active: None,
            transmit: VecDeque::new(),
            events: VecDeque::new(),
        }
    }

    /// Accept uploads up to `bytes` long.
    pub fn with_max_upload(mut self, bytes: usize) -> Self {
        self.max_upload = bytes;
        self
    }

    /// The server's node.
    pub fn node(&self) -> NodeId {
        self.node
    }

    /// Whether a transfer is running.
    pub fn is_busy(&self) -> bool {
        self.active.is_some()
    }

    /// Transfers waiting behind the running one.
    pub fn queued(&self) -> usize {
        self.queue.len()
    }

    /// Queue a transfer; it starts at once if none is running.
    pub fn submit(&mut self, id: TransferId, op: SdoOp, now: Duration) {
        self.queue.push_back((id, op));
        self.start_next(now);
    }

    /// Fail the running and every queued transfer with [`SdoError::Cancelled`]; nothing is sent.
    pub fn cancel_all(&mut self) {
        if let Some(a) = self.active.take() {
            self.finish(a.id, a.object, Err(SdoError::Cancelled));
        }
        while let Some((id, op)) = self.queue.pop_front() {
            self.finish(id, op.object(), Err(SdoError::Cancelled));
        }
    }

    /// Feed the payload of a frame from the server (COB-ID 0x580 + node), received at `now`.
    ///
    /// A bad or unexpected frame fails the running transfer (with an abort sent) and is also
    /// returned as the error; a response while idle is [`ProtocolError::Unsolicited`].
    pub fn handle_response(&mut self, payload: &[u8], now: Duration) -> Result<(), ProtocolError> {
        let Some(active) = self.active.take() else {
            return Err(ProtocolError::Unsolicited);
        };
        let response = match SdoResponse::decode(payload) {
            Ok(r) => r,
            Err(e) => return Err(self.protocol_error(active, e.into(), now)),
        };
        if let SdoResponse::Abort { code, .. } = response {
            self.finish(active.id, active.object, Err(SdoError::Aborted(code)));
            self.start_next(now);
            return Ok(());
        }
        match self.step(active, response, now) {
            Ok(()) => Ok(()),
            Err((active, e)) => Err(self.protocol_error(active, e, now)),
        }
    }

    /// When the running request times out.
    pub fn poll_timeout(&self) -> Option<Duration> {
        self.active.as_ref().map(|a| a.deadline)
    }

    /// Check the timeout at `now`: past it, abort with 0x0504_0000 and fail the transfer.
    pub fn handle_timeout(&mut self, now: Duration) {
        if let Some(a) = self.active.take_if(|a| now >= a.deadline) {
            self.send(SdoRequest::Abort {
                object: a.object,
                code: AbortCode::Timeout,
            });
            self.finish(a.id, a.object, Err(SdoError::Timeout(self.timeout)));
            self.start_next(now);
        }
    }

    /// The next frame to send to the server.
    #[must_use]
    pub fn poll_transmit(&mut self) -> Option<CanFrame> {
        self.transmit.pop_front()
    }

    /// The next finished transfer.
    #[must_use]
    pub fn poll_event(&mut self) -> Option<SdoEvent> {
        self.events.pop_front()
    }

    fn send(&mut self, request: SdoRequest) {
        self.transmit.push_back(request.to_frame(self.node));
    }

    fn finish(&mut self, id: TransferId, object: ObjectAddress, result: Result<SdoDone, SdoError>) {
        self.events.push_back(SdoEvent {
            id,
            node: self.node,
            object,
            result,
        });
    }

    fn protocol_error(&mut self, a: Active, e: ProtocolError, now: Duration) -> ProtocolError {
        self.send(SdoRequest::Abort {
            object: a.object,
            code: e.abort_code(),
        });
        self.finish(a.id, a.object, Err(SdoError::Protocol(e)));
        self.start_next(now);
        e
    }

    fn start_next(&mut self, now: Duration) {
        if self.active.is_some() {
            return;
        }
        let Some((id, op)) = self.queue.pop_front() else {
            return;
        };
        let object = op.object();
        let stage = match op {
            SdoOp::Read { .. } => {
                self.send(SdoRequest::InitiateUpload { object });
                Stage::UploadInit
            }
            SdoOp::Write { data, .. } => {
                let (init, segmented) = match InitData::expedited(&data) {
                    Some(e) => (e, false),
                    None => (
                        InitData::Segmented {
                            size: Some(u32::try_from(data.len()).unwrap_or(u32::MAX)),
                        },
                        true,
                    ),
                };
                self.send(SdoRequest::InitiateDownload { object, data: init });
                Stage::DownloadInit { data, segmented }
            }
        };
        self.active = Some(Active {
            id,
            object,
            stage,
            deadline: now + self.timeout,
        });
    }

    /// Send the segment of `data` from `pos` and wait for its confirmation.
    fn send_download_segment(&mut self, a: &mut Active, data: Vec<u8>, pos: usize, toggle: bool) {
        let end = (pos + SEGMENT_LEN).min(data.len());
        let last = end == data.len();
        self.send(SdoRequest::DownloadSegment(Segment::new(
            toggle,
            &data[pos..end],
            last,
        )));
        a.stage = Stage::DownloadSegment {
            data,
            pos: end,
            toggle,
            last,
        };
    }

    /// Advance the transfer by one server response (not an abort).
    fn step(
        &mut self,
        mut a: Active,
        response: SdoResponse,
        now: Duration,
    ) -> Result<(), (Active, ProtocolError)> {
        let command = response.encode()[0];
        let stage = std::mem::replace(&mut a.stage, Stage::UploadInit);
        let done = match (stage, response) {
            (Stage::DownloadInit { data, segmented }, SdoResponse::InitiateDownload { object }) => {
                if object != a.object {
                    return Err((a, ProtocolError::WrongObject { object }));
                }
                if segmented {
                    self.send_download_segment(&mut a, data, 0, false);
                    None
                } else {
                    Some(SdoDone::Written)
                }
            }
            (
                Stage::DownloadSegment {
                    data,
                    pos,
                    toggle,
                    last,
                },
                SdoResponse::DownloadSegment { toggle: got },
            ) => {
                if got != toggle {
                    return Err((
                        a,
                        ProtocolError::Toggle {
                            expected: toggle,
                            got,
                        },
                    ));
                }
                if last {
                    Some(SdoDone::Written)
                } else {
                    self.send_download_segment(&mut a, data, pos, !toggle);
                    None
                }
            }
            (Stage::UploadInit, SdoResponse::InitiateUpload { object, data }) => {
                if object != a.object {
                    return Err((a, ProtocolError::WrongObject { object }));
                }
                match data {
                    InitData::Expedited { data, len } => {
                        let n = usize::from(len.unwrap_or(4).clamp(1, 4));
                        Some(SdoDone::Read(data[..n].to_vec()))
                    }
                    InitData::Segmented { size } => {
                        let want = size.map_or(0, |s| usize::try_from(s).unwrap_or(usize::MAX));
                        if want > self.max_upload {
                            return Err((a, ProtocolError::TooLarge(want)));
                        }
                        self.send(SdoRequest::UploadSegment { toggle: false });
                        a.stage = Stage::UploadSegment {
                            buf: Vec::with_capacity(want),
                            size,
                            toggle: false,
                        };
                        None
                    }
                }
            }
            (
                Stage::UploadSegment {
                    mut buf,
                    size,
                    toggle,
                },
                SdoResponse::UploadSegment(seg),
            ) => {
                if seg.toggle != toggle {
                    return Err((
                        a,
                        ProtocolError::Toggle {
                            expected: toggle,
                            got: seg.toggle,
                        },
                    ));
                }
                buf.extend_from_slice(seg.bytes());
                if buf.len() > self.max_upload {
                    return Err((a, ProtocolError::TooLarge(buf.len())));
                }
                if seg.last {
                    if let Some(s) = size
                        && usize::try_from(s).ok() != Some(buf.len())
                    {
                        return Err((
                            a,
                            ProtocolError::SizeMismatch {
                                indicated: s,
                                received: buf.len(),
                            },
                        ));
                    }
                    Some(SdoDone::Read(buf))
                } else {
                    self.send(SdoRequest::UploadSegment { toggle: !toggle });
                    a.stage = Stage::UploadSegment {
                        buf,
                        size,
                        toggle: !toggle,
                    };
                    None
                }
            }
            _ => return Err((a, ProtocolError::Unexpected(command))),
        };
        match done {
            Some(result) => {
                self.finish(a.id, a.object, Ok(result));
                self.start_next(now);
            }
            None => {
                a.deadline = now + self.timeout;
                self.active = Some(a);
            }
        }
        Ok(())
    }
}
