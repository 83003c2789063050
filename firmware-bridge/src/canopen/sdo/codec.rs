//! SDO frames both ways (CiA 301 §7.2.4.3): what a client sends ([`SdoRequest`], COB-ID
//! 0x600 + node) and what a server answers ([`SdoResponse`], 0x580 + node). Symmetric and
//! public so that an emulated drive's server reuses them. Block transfer is not supported.

use super::abort::AbortCode;
use crate::canopen::node_id::{NodeId, sdo_request_cob_id, sdo_response_cob_id, std_frame};
use crate::canopen::object::ObjectAddress;
use crate::frame::CanFrame;

/// SDO frames are always 8 bytes (CiA 301 §7.2.4.3.1).
pub const SDO_LEN: usize = 8;
/// Data bytes in one segment.
pub const SEGMENT_LEN: usize = 7;

/// Why an SDO frame could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SdoFrameError {
    /// Not 8 data bytes.
    #[error("SDO frame has {0} data bytes, expected 8")]
    WrongLength(usize),
    /// A command specifier this codec does not know (block transfer included).
    #[error("unknown or unsupported SDO command byte {0:#04x}")]
    UnknownCommand(u8),
}

/// The data part of an initiate download request or initiate upload response.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InitData {
    /// Expedited: the data (up to 4 bytes) is in the frame.
    Expedited {
        /// The bytes, zero-padded.
        data: [u8; 4],
        /// How many are meaningful (1..=4) if the size is indicated; `None`: all 4, unspecified.
        len: Option<u8>,
    },
    /// Segmented: the data follows in segments.
    Segmented {
        /// Total size if indicated.
        size: Option<u32>,
    },
}

impl InitData {
    /// Expedited data from 1..=4 bytes (`None` for other lengths).
    pub fn expedited(bytes: &[u8]) -> Option<Self> {
        if !(1..=4).contains(&bytes.len()) {
            return None;
        }
        let mut data = [0u8; 4];
        data[..bytes.len()].copy_from_slice(bytes);
        Some(Self::Expedited {
            data,
            len: Some(bytes.len() as u8),
        })
    }

    fn encode(&self, ccs: u8, out: &mut [u8; SDO_LEN]) {
        match *self {
            Self::Expedited { data, len } => {
                let (n, s) = match len {
                    Some(l) => (4 - l.clamp(1, 4), 1),
                    None => (0, 0),
                };
                out[0] = ccs << 5 | n << 2 | 0b10 | s;
                out[4..8].copy_from_slice(&data);
            }
            Self::Segmented { size } => {
                out[0] = ccs << 5 | u8::from(size.is_some());
                out[4..8].copy_from_slice(&size.unwrap_or(0).to_le_bytes());
            }
        }
    }

    fn decode(b: &[u8; SDO_LEN]) -> Self {
        let e = b[0] & 0b10 != 0;
        let s = b[0] & 0b01 != 0;
        let n = (b[0] >> 2) & 0b11;
        let data = [b[4], b[5], b[6], b[7]];
        match (e, s) {
            (true, true) => Self::Expedited {
                data,
                len: Some(4 - n),
            },
            (true, false) => Self::Expedited { data, len: None },
            (false, true) => Self::Segmented {
                size: Some(u32::from_le_bytes(data)),
            },
            (false, false) => Self::Segmented { size: None },
        }
    }
}

/// One segment of a segmented transfer: up to 7 bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Segment {
    /// Toggle bit: 0 on the first segment, alternating after.
    pub toggle: bool,
    /// Whether this is the last segment.
    pub last: bool,
    data: [u8; SEGMENT_LEN],
    len: u8,
}

impl Segment {
    /// A segment from up to 7 bytes (more are cut).
    pub fn new(toggle: bool, bytes: &[u8], last: bool) -> Self {
        let n = bytes.len().min(SEGMENT_LEN);
        let mut data = [0u8; SEGMENT_LEN];
        data[..n].copy_from_slice(&bytes[..n]);
        Self {
            toggle,
            last,
            data,
            len: n as u8,
        }
    }

    /// The bytes it carries.
    pub fn bytes(&self) -> &[u8] {
        &self.data[..usize::from(self.len)]
    }

    fn encode(&self, ccs: u8, out: &mut [u8; SDO_LEN]) {
        let n = SEGMENT_LEN as u8 - self.len;
        out[0] = ccs << 5 | u8::from(self.toggle) << 4 | n << 1 | u8::from(self.last);
        out[1..].copy_from_slice(&self.data);
    }

    fn decode(b: &[u8; SDO_LEN]) -> Self {
        let n = usize::from((b[0] >> 1) & 0b111);
        Self::new(b[0] & 0x10 != 0, &b[1..1 + SEGMENT_LEN - n], b[0] & 1 != 0)
    }
}

/// A frame from the SDO client to a server (client command specifier, CiA 301 §7.2.4.3.3-16).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoRequest {
    /// Initiate download (ccs 1): write `object`.
    InitiateDownload {
        /// The object.
        object: ObjectAddress,
        /// Expedited data or the size of a segmented one.
        data: InitData,
    },
    /// Download segment (ccs 0).
    DownloadSegment(Segment),
    /// Initiate upload (ccs 2): read `object`.
    InitiateUpload {
        /// The object.
        object: ObjectAddress,
    },
    /// Upload segment request (ccs 3).
    UploadSegment {
        /// Toggle bit.
        toggle: bool,
    },
    /// Abort transfer (cs 4).
    Abort {
        /// The object.
        object: ObjectAddress,
        /// Why.
        code: AbortCode,
    },
}

/// A frame from an SDO server to the client (server command specifier).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoResponse {
    /// Initiate download response (scs 3).
    InitiateDownload {
        /// The object.
        object: ObjectAddress,
    },
    /// Download segment response (scs 1).
    DownloadSegment {
        /// Toggle bit, echoing the segment's.
        toggle: bool,
    },
    /// Initiate upload response (scs 2).
    InitiateUpload {
        /// The object.
        object: ObjectAddress,
        /// Expedited data or the size of the segmented data.
        data: InitData,
    },
    /// Upload segment response (scs 0).
    UploadSegment(Segment),
    /// Abort transfer (cs 4).
    Abort {
        /// The object.
        object: ObjectAddress,
        /// Why.
        code: AbortCode,
    },
}

const CS_ABORT: u8 = 4;

fn put_mux(out: &mut [u8; SDO_LEN], object: ObjectAddress) {
    out[1..4].copy_from_slice(&object.to_mux());
}

fn mux(b: &[u8; SDO_LEN]) -> ObjectAddress {
    ObjectAddress::from_mux([b[1], b[2], b[3]])
}

fn encode_abort(object: ObjectAddress, code: AbortCode) -> [u8; SDO_LEN] {
    let mut out = [0u8; SDO_LEN];
    out[0] = CS_ABORT << 5;
    put_mux(&mut out, object);
    out[4..].copy_from_slice(&code.to_u32().to_le_bytes());
    out
}

fn abort_code(b: &[u8; SDO_LEN]) -> AbortCode {
    AbortCode::from_u32(u32::from_le_bytes([b[4], b[5], b[6], b[7]]))
}

fn eight(payload: &[u8]) -> Result<&[u8; SDO_LEN], SdoFrameError> {
    payload
        .try_into()
        .map_err(|_| SdoFrameError::WrongLength(payload.len()))
}

impl SdoRequest {
    /// The 8 data bytes.
    pub fn encode(&self) -> [u8; SDO_LEN] {
        let mut out = [0u8; SDO_LEN];
        match *self {
            Self::InitiateDownload { object, data } => {
                data.encode(1, &mut out);
                put_mux(&mut out, object);
            }
            Self::DownloadSegment(seg) => seg.encode(0, &mut out),
            Self::InitiateUpload { object } => {
                out[0] = 2 << 5;
                put_mux(&mut out, object);
            }
            Self::UploadSegment { toggle } => out[0] = 3 << 5 | u8::from(toggle) << 4,
            Self::Abort { object, code } => out = encode_abort(object, code),
        }
        out
    }

    /// Decode the 8 data bytes of a request.
    pub fn decode(payload: &[u8]) -> Result<Self, SdoFrameError> {
        let b = eight(payload)?;
        Ok(match b[0] >> 5 {
            0 => Self::DownloadSegment(Segment::decode(b)),
            1 => Self::InitiateDownload {
                object: mux(b),
                data: InitData::decode(b),
            },
            2 => Self::InitiateUpload { object: mux(b) },
            3 => Self::UploadSegment {
                toggle: b[0] & 0x10 != 0,
            },
            CS_ABORT => Self::Abort {
                object: mux(b),
                code: abort_code(b),
            },
            _ => return Err(SdoFrameError::UnknownCommand(b[0])),
        })
    }

    /// The frame to `node`'s server (COB-ID 0x600 + node).
    pub fn to_frame(&self, node: NodeId) -> CanFrame {
        std_frame(sdo_request_cob_id(node), &self.encode())
    }
}

impl SdoResponse {
    /// The 8 data bytes.
    pub fn encode(&self) -> [u8; SDO_LEN] {
        let mut out = [0u8; SDO_LEN];
        match *self {
            Self::InitiateDownload { object } => {
                out[0] = 3 << 5;
                put_mux(&mut out, object);
            }
            Self::DownloadSegment { toggle } => out[0] = 1 << 5 | u8::from(toggle) << 4,
            Self::InitiateUpload { object, data } => {
                data.encode(2, &mut out);
                put_mux(&mut out, object);
            }
            Self::UploadSegment(seg) => seg.encode(0, &mut out),
            Self::Abort { object, code } => out = encode_abort(object, code),
        }
        out
    }

    /// Decode the 8 data bytes of a response.
    pub fn decode(payload: &[u8]) -> Result<Self, SdoFrameError> {
        let b = eight(payload)?;
        Ok(match b[0] >> 5 {
            0 => Self::UploadSegment(Segment::decode(b)),
            1 => Self::DownloadSegment {
                toggle: b[0] & 0x10 != 0,
            },
            2 => Self::InitiateUpload {
                object: mux(b),
                data: InitData::decode(b),
            },
            3 => Self::InitiateDownload { object: mux(b) },
            CS_ABORT => Self::Abort {
                object: mux(b),
                code: abort_code(b),
            },
            _ => return Err(SdoFrameError::UnknownCommand(b[0])),
        })
    }

    /// The frame from `node`'s server (COB-ID 0x580 + node).
    pub fn to_frame(&self, node: NodeId) -> CanFrame {
        std_frame(sdo_response_cob_id(node), &self.encode())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn known_wire_bytes() {
        // Read 0x6041:00 -> 40 41 60 00 00 00 00 00.
        let r = SdoRequest::InitiateUpload {
            object: ObjectAddress::new(0x6041, 0),
        };
        assert_eq!(r.encode(), [0x40, 0x41, 0x60, 0, 0, 0, 0, 0]);
        // Write u16 800 to 0x6072:00 -> 2B 72 60 00 20 03 00 00.
        let w = SdoRequest::InitiateDownload {
            object: ObjectAddress::new(0x6072, 0),
            data: InitData::expedited(&800u16.to_le_bytes()).unwrap(),
        };
        assert_eq!(w.encode(), [0x2B, 0x72, 0x60, 0, 0x20, 0x03, 0, 0]);
        // Expedited upload response with 4 bytes: 43.
        let u = SdoResponse::decode(&[0x43, 0, 0x10, 0, 0x92, 0x01, 0x02, 0x00]).unwrap();
        assert_eq!(
            u,
            SdoResponse::InitiateUpload {
                object: ObjectAddress::new(0x1000, 0),
                data: InitData::Expedited {
                    data: [0x92, 0x01, 0x02, 0x00],
                    len: Some(4)
                }
            }
        );
        // Download response 60, abort 80.
        assert_eq!(
            SdoResponse::InitiateDownload {
                object: ObjectAddress::new(0x6072, 0)
            }
            .encode()[0],
            0x60
        );
        let a = SdoResponse::decode(&[0x80, 0x00, 0x20, 0x00, 0x00, 0x00, 0x02, 0x06]).unwrap();
        assert_eq!(
            a,
            SdoResponse::Abort {
                object: ObjectAddress::new(0x2000, 0),
                code: AbortCode::NoObject
            }
        );
        // Last upload segment with 3 bytes, toggle 1: 0001 100 1 = 0x19.
        let s = SdoResponse::UploadSegment(Segment::new(true, b"abc", true));
        assert_eq!(s.encode()[0], 0x19);
    }

    #[test]
    fn bad_sdo_frames_are_typed_errors() {
        assert_eq!(
            SdoResponse::decode(&[0x60, 0, 0]),
            Err(SdoFrameError::WrongLength(3))
        );
        assert_eq!(
            SdoRequest::decode(&[0; 9]),
            Err(SdoFrameError::WrongLength(9))
        );
        // Block upload (scs 6) and ccs 7 are not supported.
        assert_eq!(
            SdoResponse::decode(&[0xC0, 0, 0, 0, 0, 0, 0, 0]),
            Err(SdoFrameError::UnknownCommand(0xC0))
        );
        assert_eq!(
            SdoRequest::decode(&[0xE0, 0, 0, 0, 0, 0, 0, 0]),
            Err(SdoFrameError::UnknownCommand(0xE0))
        );
    }

    fn init_data() -> impl Strategy<Value = InitData> {
        prop_oneof![
            (any::<[u8; 4]>(), proptest::option::of(1u8..=4)).prop_map(|(d, len)| {
                // Unused bytes of a size-indicated expedited transfer are not carried.
                let mut data = d;
                if let Some(l) = len {
                    data[usize::from(l)..].fill(0);
                }
                InitData::Expedited { data, len }
            }),
            proptest::option::of(any::<u32>()).prop_map(|size| InitData::Segmented { size }),
        ]
    }

    fn segment() -> impl Strategy<Value = Segment> {
        (
            any::<bool>(),
            proptest::collection::vec(any::<u8>(), 0..=7),
            any::<bool>(),
        )
            .prop_map(|(t, d, l)| Segment::new(t, &d, l))
    }

    fn object() -> impl Strategy<Value = ObjectAddress> {
        (any::<u16>(), any::<u8>()).prop_map(|(index, sub)| ObjectAddress::new(index, sub))
    }

    fn request() -> impl Strategy<Value = SdoRequest> {
        prop_oneof![
            (object(), init_data())
                .prop_map(|(object, data)| SdoRequest::InitiateDownload { object, data }),
            segment().prop_map(SdoRequest::DownloadSegment),
            object().prop_map(|object| SdoRequest::InitiateUpload { object }),
            any::<bool>().prop_map(|toggle| SdoRequest::UploadSegment { toggle }),
            (object(), any::<u32>()).prop_map(|(object, c)| SdoRequest::Abort {
                object,
                code: AbortCode::from_u32(c),
            }),
        ]
    }

    fn response() -> impl Strategy<Value = SdoResponse> {
        prop_oneof![
            object().prop_map(|object| SdoResponse::InitiateDownload { object }),
            any::<bool>().prop_map(|toggle| SdoResponse::DownloadSegment { toggle }),
            (object(), init_data())
                .prop_map(|(object, data)| SdoResponse::InitiateUpload { object, data }),
            segment().prop_map(SdoResponse::UploadSegment),
            (object(), any::<u32>()).prop_map(|(object, c)| SdoResponse::Abort {
                object,
                code: AbortCode::from_u32(c),
            }),
        ]
    }

    proptest! {
        #[test]
        fn request_round_trip(r in request()) {
            prop_assert_eq!(SdoRequest::decode(&r.encode()), Ok(r));
        }

        #[test]
        fn response_round_trip(r in response()) {
            prop_assert_eq!(SdoResponse::decode(&r.encode()), Ok(r));
        }

        #[test]
        fn decoders_never_panic(data in proptest::collection::vec(any::<u8>(), 0..=8)) {
            let _ = SdoRequest::decode(&data);
            let _ = SdoResponse::decode(&data);
        }
    }
}
