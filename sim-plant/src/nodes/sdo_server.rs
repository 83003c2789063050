//! The SDO server of an emulated node (CiA 301 §7.2.4): expedited and segmented upload and
//! download, one transfer at a time, toggle checked, built on firmware-bridge's frame codec
//! ([`SdoRequest`] / [`SdoResponse`]).
//!
//! Sans-IO and without access to the dictionary itself: [`SdoServer::handle_request`] says what
//! to do ([`SdoStep`]); the node reads or writes the object and hands the result back with
//! [`SdoServer::complete_read`] / [`SdoServer::complete_write`], which give the response.

use firmware_bridge::canopen::ObjectAddress;
use firmware_bridge::canopen::sdo::{
    AbortCode, InitData, SdoFrameError, SdoRequest, SdoResponse, Segment,
};

/// Data bytes per segment (CiA 301 §7.2.4.3.4).
const SEGMENT_LEN: usize = 7;
/// Largest segmented download the server buffers; more is aborted with "out of memory".
pub const MAX_DOWNLOAD: usize = 1024;

/// What the node must do for one request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SdoStep {
    /// Send this response (a segment, a confirmation or an abort).
    Respond(SdoResponse),
    /// Read the object and pass the bytes (or the abort code) to [`SdoServer::complete_read`].
    Read {
        /// The object.
        object: ObjectAddress,
    },
    /// Write the bytes and pass the outcome to [`SdoServer::complete_write`].
    Write {
        /// The object.
        object: ObjectAddress,
        /// The bytes received.
        data: Vec<u8>,
    },
    /// Nothing to answer (a client abort).
    Nothing,
}

#[derive(Debug, Clone, Default, PartialEq, Eq)]
enum Transfer {
    #[default]
    Idle,
    Upload {
        object: ObjectAddress,
        data: Vec<u8>,
        pos: usize,
        toggle: bool,
    },
    Download {
        object: ObjectAddress,
        size: Option<u32>,
        data: Vec<u8>,
        toggle: bool,
    },
}

/// The default SDO server of one node.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SdoServer {
    transfer: Transfer,
}

fn abort(object: ObjectAddress, code: AbortCode) -> SdoStep {
    SdoStep::Respond(SdoResponse::Abort { object, code })
}

impl SdoServer {
    /// An idle server.
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether a segmented transfer is running.
    pub fn is_busy(&self) -> bool {
        self.transfer != Transfer::Idle
    }

    /// Forget any running transfer (NMT reset).
    pub fn reset(&mut self) {
        self.transfer = Transfer::Idle;
    }

    /// The object of the running transfer (0x0000:0 when idle, as an abort outside one names).
    fn mux(&self) -> ObjectAddress {
        match self.transfer {
            Transfer::Idle => ObjectAddress::new(0, 0),
            Transfer::Upload { object, .. } | Transfer::Download { object, .. } => object,
        }
    }

    /// Handle the 8 data bytes of a request frame (COB-ID 0x600 + node). A frame of the wrong
    /// length is ignored (CiA 301: not an SDO); an unknown command is aborted with 0x0504_0001.
    pub fn handle_request(&mut self, payload: &[u8]) -> SdoStep {
        let request = match SdoRequest::decode(payload) {
            Ok(r) => r,
            Err(SdoFrameError::WrongLength(_)) => return SdoStep::Nothing,
            Err(SdoFrameError::UnknownCommand(_)) => {
                let object = self.mux();
                self.transfer = Transfer::Idle;
                return abort(object, AbortCode::CommandSpecifier);
            }
        };
        match request {
            SdoRequest::Abort { .. } => {
                self.transfer = Transfer::Idle;
                SdoStep::Nothing
            }
            SdoRequest::InitiateUpload { object } => {
                self.transfer = Transfer::Idle;
                SdoStep::Read { object }
            }
            SdoRequest::InitiateDownload { object, data } => {
                self.transfer = Transfer::Idle;
                match data {
                    InitData::Expedited { data, len } => {
                        let n = usize::from(len.unwrap_or(4).clamp(1, 4));
                        SdoStep::Write {
                            object,
                            data: data[..n].to_vec(),
                        }
                    }
                    InitData::Segmented { size } => {
                        if size.is_some_and(|s| s as usize > MAX_DOWNLOAD) {
                            return abort(object, AbortCode::OutOfMemory);
                        }
                        self.transfer = Transfer::Download {
                            object,
                            size,
                            data: Vec::new(),
                            toggle: false,
                        };
                        SdoStep::Respond(SdoResponse::InitiateDownload { object })
                    }
                }
            }
            SdoRequest::DownloadSegment(seg) => self.download_segment(seg),
            SdoRequest::UploadSegment { toggle } => self.upload_segment(toggle),
        }
    }

    fn download_segment(&mut self, seg: Segment) -> SdoStep {
        let Transfer::Download {
            object,
            size,
            ref mut data,
            ref mut toggle,
        } = self.transfer
        else {
            return abort(ObjectAddress::new(0, 0), AbortCode::CommandSpecifier);
        };
        if seg.toggle != *toggle {
            self.transfer = Transfer::Idle;
            return abort(object, AbortCode::ToggleBit);
        }
        data.extend_from_slice(seg.bytes());
        if data.len() > MAX_DOWNLOAD {
            self.transfer = Transfer::Idle;
            return abort(object, AbortCode::OutOfMemory);
        }
        *toggle = !*toggle;
        if !seg.last {
            return SdoStep::Respond(SdoResponse::DownloadSegment { toggle: seg.toggle });
        }
        let data = std::mem::take(data);
        self.transfer = Transfer::Idle;
        if size.is_some_and(|s| s as usize != data.len()) {
            return abort(object, AbortCode::LengthMismatch);
        }
        // The final confirmation carries the last toggle; complete_write sends it.
        self.transfer = Transfer::Download {
            object,
            size,
            data: Vec::new(),
            toggle: seg.toggle,
        };
        SdoStep::Write { object, data }
    }

    fn upload_segment(&mut self, toggle_in: bool) -> SdoStep {
        let Transfer::Upload {
            object,
            ref data,
            ref mut pos,
            ref mut toggle,
        } = self.transfer
        else {
            return abort(ObjectAddress::new(0, 0), AbortCode::CommandSpecifier);
        };
        if toggle_in != *toggle {
            self.transfer = Transfer::Idle;
            return abort(object, AbortCode::ToggleBit);
        }
        let end = (*pos + SEGMENT_LEN).min(data.len());
        let last = end == data.len();
        let seg = Segment::new(*toggle, &data[*pos..end], last);
        *pos = end;
        *toggle = !*toggle;
        if last {
            self.transfer = Transfer::Idle;
        }
        SdoStep::Respond(SdoResponse::UploadSegment(seg))
    }

    /// The response to a [`SdoStep::Read`]: expedited up to 4 bytes, segmented beyond.
    pub fn complete_read(
        &mut self,
        object: ObjectAddress,
        result: Result<Vec<u8>, AbortCode>,
    ) -> SdoResponse {
        let data = match result {
            Ok(d) => d,
            Err(code) => return SdoResponse::Abort { object, code },
        };
        if let Some(init) = InitData::expedited(&data) {
            return SdoResponse::InitiateUpload { object, data: init };
        }
        let size = u32::try_from(data.len()).unwrap_or(u32::MAX);
        self.transfer = Transfer::Upload {
            object,
            data,
            pos: 0,
            toggle: false,
        };
        SdoResponse::InitiateUpload {
            object,
            data: InitData::Segmented { size: Some(size) },
        }
    }

    /// The response to a [`SdoStep::Write`]: the confirmation (expedited, or the last segment's)
    /// or the abort.
    pub fn complete_write(
        &mut self,
        object: ObjectAddress,
        result: Result<(), AbortCode>,
    ) -> SdoResponse {
        let segmented = std::mem::take(&mut self.transfer);
        match (result, segmented) {
            (Err(code), _) => SdoResponse::Abort { object, code },
            (Ok(()), Transfer::Download { toggle, .. }) => SdoResponse::DownloadSegment { toggle },
            (Ok(()), _) => SdoResponse::InitiateDownload { object },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn req(r: SdoRequest) -> [u8; 8] {
        r.encode()
    }

    #[test]
    fn segmented_upload_and_download() {
        let mut s = SdoServer::new();
        assert_eq!(
            s.handle_request(&req(SdoRequest::InitiateUpload {
                object: ObjectAddress::new(0x1008, 0)
            })),
            SdoStep::Read {
                object: ObjectAddress::new(0x1008, 0)
            }
        );
        let r = s.complete_read(ObjectAddress::new(0x1008, 0), Ok(b"tbm-sim drive".to_vec()));
        assert!(matches!(
            r,
            SdoResponse::InitiateUpload {
                data: InitData::Segmented { size: Some(13) },
                ..
            }
        ));
        let mut got = vec![];
        let mut toggle = false;
        loop {
            let SdoStep::Respond(SdoResponse::UploadSegment(seg)) =
                s.handle_request(&req(SdoRequest::UploadSegment { toggle }))
            else {
                panic!("segment expected");
            };
            got.extend_from_slice(seg.bytes());
            toggle = !toggle;
            if seg.last {
                break;
            }
        }
        assert_eq!(got, b"tbm-sim drive");
        assert!(!s.is_busy());
        // Wrong toggle on a download segment: abort 0x0503_0000.
        let _ = s.handle_request(&req(SdoRequest::InitiateDownload {
            object: ObjectAddress::new(0x2000, 0),
            data: InitData::Segmented { size: Some(9) },
        }));
        let step = s.handle_request(&req(SdoRequest::DownloadSegment(Segment::new(
            true, b"abc", false,
        ))));
        assert_eq!(
            step,
            SdoStep::Respond(SdoResponse::Abort {
                object: ObjectAddress::new(0x2000, 0),
                code: AbortCode::ToggleBit
            })
        );
        // A proper segmented download ends in a write and the last toggle's confirmation.
        let _ = s.handle_request(&req(SdoRequest::InitiateDownload {
            object: ObjectAddress::new(0x2000, 0),
            data: InitData::Segmented { size: Some(9) },
        }));
        let _ = s.handle_request(&req(SdoRequest::DownloadSegment(Segment::new(
            false, b"abcdefg", false,
        ))));
        let step = s.handle_request(&req(SdoRequest::DownloadSegment(Segment::new(
            true, b"hi", true,
        ))));
        assert_eq!(
            step,
            SdoStep::Write {
                object: ObjectAddress::new(0x2000, 0),
                data: b"abcdefghi".to_vec()
            }
        );
        assert_eq!(
            s.complete_write(ObjectAddress::new(0x2000, 0), Ok(())),
            SdoResponse::DownloadSegment { toggle: true }
        );
        assert_eq!(s.handle_request(&[0; 3]), SdoStep::Nothing);
    }
}
