//! The SDO client against a tiny scripted server, in lock-step with a manual `now`.

use std::collections::HashMap;
use std::time::Duration;

use super::*;
use crate::canopen::ObjectAddress;
use crate::canopen::node_id::{NodeId, sdo_request_cob_id, sdo_response_cob_id};
use crate::frame::CanFrame;

const MS: Duration = Duration::from_millis(1);

/// What the scripted server does wrong, if anything.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fault {
    None,
    /// Never answer.
    Silent,
    /// Answer segment number `n` (0-based) with the wrong toggle bit.
    WrongToggle(usize),
    /// Answer every request with this abort.
    Abort(AbortCode),
    /// Indicate one byte more than it sends in a segmented upload.
    WrongSize,
    /// Answer with a 3-byte frame.
    ShortFrame,
}

/// An SDO server over a map of objects, expedited and segmented, as the codec allows.
struct Server {
    node: NodeId,
    objects: HashMap<ObjectAddress, Vec<u8>>,
    fault: Fault,
    /// The running segmented transfers: the upload's data and next position, the download's object and data.
    upload: Option<(Vec<u8>, usize)>,
    download: Option<(ObjectAddress, Vec<u8>)>,
    segments: usize,
    aborts_seen: Vec<AbortCode>,
}

impl Server {
    fn new(node: NodeId, fault: Fault) -> Self {
        let mut objects = HashMap::new();
        objects.insert(
            ObjectAddress::new(0x1000, 0),
            0x0002_0192u32.to_le_bytes().to_vec(),
        );
        objects.insert(
            ObjectAddress::new(0x1008, 0),
            b"TBM drive emulator v1".to_vec(),
        );
        objects.insert(
            ObjectAddress::new(0x6072, 0),
            1000u16.to_le_bytes().to_vec(),
        );
        Self {
            node,
            objects,
            fault,
            upload: None,
            download: None,
            segments: 0,
            aborts_seen: vec![],
        }
    }

    fn handle(&mut self, frame: &CanFrame) -> Option<CanFrame> {
        assert_eq!(frame.std_id(), Some(sdo_request_cob_id(self.node)));
        let request = SdoRequest::decode(frame.payload()).expect("client sends valid frames");
        if let SdoRequest::Abort { code, .. } = request {
            self.aborts_seen.push(code);
            self.upload = None;
            self.download = None;
            return None;
        }
        let response = match self.fault {
            Fault::Silent => return None,
            Fault::Abort(code) => {
                let object = match request {
                    SdoRequest::InitiateDownload { object, .. }
                    | SdoRequest::InitiateUpload { object } => object,
                    _ => ObjectAddress::new(0, 0),
                };
                SdoResponse::Abort { object, code }
            }
            Fault::ShortFrame => {
                return Some(CanFrame::std(sdo_response_cob_id(self.node), &[0x60, 0, 0]).unwrap());
            }
            _ => self.serve(request),
        };
        Some(response.to_frame(self.node))
    }

    fn serve(&mut self, request: SdoRequest) -> SdoResponse {
        match request {
            SdoRequest::InitiateUpload { object } => match self.objects.get(&object) {
                None => SdoResponse::Abort {
                    object,
                    code: AbortCode::NoObject,
                },
                Some(v) if (1..=4).contains(&v.len()) => SdoResponse::InitiateUpload {
                    object,
                    data: InitData::expedited(v).unwrap(),
                },
                Some(v) => {
                    let size = v.len() as u32 + u32::from(self.fault == Fault::WrongSize);
                    self.upload = Some((v.clone(), 0));
                    SdoResponse::InitiateUpload {
                        object,
                        data: InitData::Segmented { size: Some(size) },
                    }
                }
            },
            SdoRequest::UploadSegment { toggle } => {
                let (data, pos) = self.upload.take().expect("upload running");
                let end = (pos + 7).min(data.len());
                let last = end == data.len();
                let n = self.segments;
                self.segments += 1;
                let toggle = toggle ^ (self.fault == Fault::WrongToggle(n));
                if !last {
                    self.upload = Some((data.clone(), end));
                }
                SdoResponse::UploadSegment(Segment::new(toggle, &data[pos..end], last))
            }
            SdoRequest::InitiateDownload { object, data } => match data {
                InitData::Expedited { data, len } => {
                    let n = usize::from(len.unwrap_or(4));
                    self.objects.insert(object, data[..n].to_vec());
                    SdoResponse::InitiateDownload { object }
                }
                InitData::Segmented { .. } => {
                    self.download = Some((object, vec![]));
                    SdoResponse::InitiateDownload { object }
                }
            },
            SdoRequest::DownloadSegment(seg) => {
                let (object, mut buf) = self.download.take().expect("download running");
                buf.extend_from_slice(seg.bytes());
                let n = self.segments;
                self.segments += 1;
                if seg.last {
                    self.objects.insert(object, buf);
                } else {
                    self.download = Some((object, buf));
                }
                SdoResponse::DownloadSegment {
                    toggle: seg.toggle ^ (self.fault == Fault::WrongToggle(n)),
                }
            }
            SdoRequest::Abort { .. } => unreachable!(),
        }
    }
}

/// Run client and server in lock-step until the client is idle, advancing `now` by 1 ms per
/// exchange; the server's frames are fed back. Returns the events.
fn run(client: &mut SdoClient, server: &mut Server, now: &mut Duration) -> Vec<SdoEvent> {
    let mut events = vec![];
    for _ in 0..10_000 {
        while let Some(f) = client.poll_transmit() {
            if let Some(r) = server.handle(&f) {
                let _ = client.handle_response(r.payload(), *now);
            }
        }
        events.extend(std::iter::from_fn(|| client.poll_event()));
        if !client.is_busy() {
            return events;
        }
        *now += MS;
        client.handle_timeout(*now);
    }
    panic!("client never finished");
}

fn node() -> NodeId {
    NodeId::new(1).unwrap()
}

#[test]
fn expedited_and_segmented_upload_and_download() {
    let mut c = SdoClient::new(node(), DEFAULT_SDO_TIMEOUT);
    let mut s = Server::new(node(), Fault::None);
    let mut now = Duration::ZERO;
    c.submit(
        TransferId(1),
        SdoOp::Read {
            object: ObjectAddress::new(0x1000, 0),
        },
        now,
    );
    c.submit(
        TransferId(2),
        SdoOp::Read {
            object: ObjectAddress::new(0x1008, 0),
        },
        now,
    );
    let long: Vec<u8> = (0..=100).collect();
    c.submit(
        TransferId(3),
        SdoOp::Write {
            object: ObjectAddress::new(0x2000, 1),
            data: long.clone(),
        },
        now,
    );
    c.submit(
        TransferId(4),
        SdoOp::Write {
            object: ObjectAddress::new(0x6072, 0),
            data: 800u16.to_le_bytes().to_vec(),
        },
        now,
    );
    // One transfer at a time: only the first request is out.
    assert_eq!(c.queued(), 3);
    let ev = run(&mut c, &mut s, &mut now);
    let results: Vec<_> = ev.iter().map(|e| (e.id.0, e.result.clone())).collect();
    assert_eq!(
        results,
        [
            (1, Ok(SdoDone::Read(0x0002_0192u32.to_le_bytes().to_vec()))),
            (2, Ok(SdoDone::Read(b"TBM drive emulator v1".to_vec()))),
            (3, Ok(SdoDone::Written)),
            (4, Ok(SdoDone::Written)),
        ]
    );
    assert_eq!(s.objects[&ObjectAddress::new(0x2000, 1)], long);
    assert_eq!(
        s.objects[&ObjectAddress::new(0x6072, 0)],
        800u16.to_le_bytes()
    );
    assert!(s.aborts_seen.is_empty());
}

#[test]
fn empty_and_exactly_seven_byte_downloads() {
    for len in [0usize, 5, 7, 14] {
        let mut c = SdoClient::new(node(), DEFAULT_SDO_TIMEOUT);
        let mut s = Server::new(node(), Fault::None);
        let mut now = Duration::ZERO;
        let data = vec![0xA5; len];
        c.submit(
            TransferId(0),
            SdoOp::Write {
                object: ObjectAddress::new(0x2001, 0),
                data: data.clone(),
            },
            now,
        );
        let ev = run(&mut c, &mut s, &mut now);
        assert_eq!(ev[0].result, Ok(SdoDone::Written));
        assert_eq!(s.objects[&ObjectAddress::new(0x2001, 0)], data);
    }
}

#[test]
fn server_abort_is_named_and_the_queue_goes_on() {
    let mut c = SdoClient::new(node(), DEFAULT_SDO_TIMEOUT);
    let mut s = Server::new(node(), Fault::None);
    let mut now = Duration::ZERO;
    c.submit(
        TransferId(1),
        SdoOp::Read {
            object: ObjectAddress::new(0x2222, 0),
        },
        now,
    );
    c.submit(
        TransferId(2),
        SdoOp::Read {
            object: ObjectAddress::new(0x6072, 0),
        },
        now,
    );
    let ev = run(&mut c, &mut s, &mut now);
    assert_eq!(ev[0].result, Err(SdoError::Aborted(AbortCode::NoObject)));
    assert_eq!(ev[1].result, Ok(SdoDone::Read(vec![0xE8, 0x03])));

    let mut s = Server::new(node(), Fault::Abort(AbortCode::ReadOnly));
    c.submit(
        TransferId(3),
        SdoOp::Write {
            object: ObjectAddress::new(0x6041, 0),
            data: vec![0, 0],
        },
        now,
    );
    let ev = run(&mut c, &mut s, &mut now);
    assert_eq!(ev[0].result, Err(SdoError::Aborted(AbortCode::ReadOnly)));
    assert!(s.aborts_seen.is_empty(), "no abort answers an abort");
}

#[test]
fn wrong_toggle_aborts_upload_and_download() {
    for n in 0..3 {
        let mut c = SdoClient::new(node(), DEFAULT_SDO_TIMEOUT);
        let mut s = Server::new(node(), Fault::WrongToggle(n));
        let mut now = Duration::ZERO;
        c.submit(
            TransferId(1),
            SdoOp::Read {
                object: ObjectAddress::new(0x1008, 0),
            },
            now,
        );
        let ev = run(&mut c, &mut s, &mut now);
        assert!(matches!(
            ev[0].result,
            Err(SdoError::Protocol(ProtocolError::Toggle { .. }))
        ));
        assert_eq!(s.aborts_seen, [AbortCode::ToggleBit]);

        let mut s = Server::new(node(), Fault::WrongToggle(n));
        c.submit(
            TransferId(2),
            SdoOp::Write {
                object: ObjectAddress::new(0x2000, 0),
                data: vec![1; 20],
            },
            now,
        );
        let ev = run(&mut c, &mut s, &mut now);
        assert!(matches!(
            ev[0].result,
            Err(SdoError::Protocol(ProtocolError::Toggle { .. }))
        ));
        assert_eq!(s.aborts_seen, [AbortCode::ToggleBit]);
    }
}

#[test]
fn size_mismatch_and_short_frame_abort() {
    let mut c = SdoClient::new(node(), DEFAULT_SDO_TIMEOUT);
    let mut s = Server::new(node(), Fault::WrongSize);
    let mut now = Duration::ZERO;
    c.submit(
        TransferId(1),
        SdoOp::Read {
            object: ObjectAddress::new(0x1008, 0),
        },
        now,
    );
    let ev = run(&mut c, &mut s, &mut now);
    assert!(matches!(
        ev[0].result,
        Err(SdoError::Protocol(ProtocolError::SizeMismatch { .. }))
    ));
    assert_eq!(s.aborts_seen, [AbortCode::LengthMismatch]);

    let mut s = Server::new(node(), Fault::ShortFrame);
    c.submit(
        TransferId(2),
        SdoOp::Read {
            object: ObjectAddress::new(0x1000, 0),
        },
        now,
    );
    let ev = run(&mut c, &mut s, &mut now);
    assert_eq!(
        ev[0].result,
        Err(SdoError::Protocol(ProtocolError::Frame(
            SdoFrameError::WrongLength(3)
        )))
    );
    assert_eq!(s.aborts_seen, [AbortCode::General]);
}

#[test]
fn upload_larger_than_accepted_is_aborted() {
    let mut c = SdoClient::new(node(), DEFAULT_SDO_TIMEOUT).with_max_upload(8);
    let mut s = Server::new(node(), Fault::None);
    let mut now = Duration::ZERO;
    c.submit(
        TransferId(1),
        SdoOp::Read {
            object: ObjectAddress::new(0x1008, 0),
        },
        now,
    );
    let ev = run(&mut c, &mut s, &mut now);
    assert_eq!(
        ev[0].result,
        Err(SdoError::Protocol(ProtocolError::TooLarge(21)))
    );
    assert_eq!(s.aborts_seen, [AbortCode::OutOfMemory]);
}

#[test]
fn timeout_sends_abort_and_starts_the_next() {
    let timeout = 50 * MS;
    let mut c = SdoClient::new(node(), timeout);
    let mut s = Server::new(node(), Fault::Silent);
    let mut now = Duration::from_secs(7);
    c.submit(
        TransferId(1),
        SdoOp::Read {
            object: ObjectAddress::new(0x1000, 0),
        },
        now,
    );
    c.submit(
        TransferId(2),
        SdoOp::Read {
            object: ObjectAddress::new(0x1000, 0),
        },
        now,
    );
    assert_eq!(c.poll_timeout(), Some(now + timeout));
    let start = now;
    let ev = run(&mut c, &mut s, &mut now);
    assert_eq!(ev.len(), 2);
    assert_eq!(ev[0].result, Err(SdoError::Timeout(timeout)));
    assert_eq!(ev[1].result, Err(SdoError::Timeout(timeout)));
    assert_eq!(now, start + 2 * timeout);
    assert_eq!(s.aborts_seen, [AbortCode::Timeout, AbortCode::Timeout]);
}

#[test]
fn unsolicited_and_unexpected_responses() {
    let mut c = SdoClient::new(node(), DEFAULT_SDO_TIMEOUT);
    let resp = SdoResponse::DownloadSegment { toggle: false }.encode();
    assert_eq!(
        c.handle_response(&resp, Duration::ZERO),
        Err(ProtocolError::Unsolicited)
    );
    assert!(c.poll_transmit().is_none());
    c.submit(
        TransferId(1),
        SdoOp::Read {
            object: ObjectAddress::new(0x1000, 0),
        },
        Duration::ZERO,
    );
    let _ = c.poll_transmit();
    assert_eq!(
        c.handle_response(&resp, Duration::ZERO),
        Err(ProtocolError::Unexpected(0x20))
    );
    let abort = SdoRequest::decode(c.poll_transmit().unwrap().payload()).unwrap();
    assert_eq!(
        abort,
        SdoRequest::Abort {
            object: ObjectAddress::new(0x1000, 0),
            code: AbortCode::CommandSpecifier
        }
    );
    // A response for another object.
    c.submit(
        TransferId(2),
        SdoOp::Read {
            object: ObjectAddress::new(0x1000, 0),
        },
        Duration::ZERO,
    );
    let _ = c.poll_transmit();
    let other = SdoResponse::InitiateUpload {
        object: ObjectAddress::new(0x1001, 0),
        data: InitData::expedited(&[0]).unwrap(),
    };
    assert_eq!(
        c.handle_response(&other.encode(), Duration::ZERO),
        Err(ProtocolError::WrongObject {
            object: ObjectAddress::new(0x1001, 0)
        })
    );
}

#[test]
fn cancel_all_fails_everything() {
    let mut c = SdoClient::new(node(), DEFAULT_SDO_TIMEOUT);
    c.submit(
        TransferId(1),
        SdoOp::Read {
            object: ObjectAddress::new(0x1000, 0),
        },
        Duration::ZERO,
    );
    c.submit(
        TransferId(2),
        SdoOp::Read {
            object: ObjectAddress::new(0x1000, 0),
        },
        Duration::ZERO,
    );
    c.cancel_all();
    let ev: Vec<_> = std::iter::from_fn(|| c.poll_event()).collect();
    assert_eq!(ev.len(), 2);
    assert!(ev.iter().all(|e| e.result == Err(SdoError::Cancelled)));
    assert!(!c.is_busy());
}

mod prop {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Whatever the server sends, the client never panics and ends idle or waiting.
        #[test]
        fn client_survives_any_response(
            write in any::<bool>(),
            len in 0usize..30,
            frames in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..=8), 0..20),
        ) {
            let mut c = SdoClient::new(node(), DEFAULT_SDO_TIMEOUT);
            let op = if write {
                SdoOp::Write { object: ObjectAddress::new(0x2000, 0), data: vec![7; len] }
            } else {
                SdoOp::Read { object: ObjectAddress::new(0x2000, 0) }
            };
            c.submit(TransferId(0), op, Duration::ZERO);
            for f in frames {
                let _ = c.handle_response(&f, Duration::ZERO);
                while c.poll_transmit().is_some() {}
            }
            c.handle_timeout(Duration::from_secs(1));
            prop_assert!(!c.is_busy());
        }

        /// Any byte string up to 200 bytes goes through a segmented download and back up.
        #[test]
        fn download_upload_round_trip(data in proptest::collection::vec(any::<u8>(), 0..200)) {
            let mut c = SdoClient::new(node(), DEFAULT_SDO_TIMEOUT);
            let mut s = Server::new(node(), Fault::None);
            let mut now = Duration::ZERO;
            c.submit(TransferId(0), SdoOp::Write { object: ObjectAddress::new(0x2100, 3), data: data.clone() }, now);
            c.submit(TransferId(1), SdoOp::Read { object: ObjectAddress::new(0x2100, 3) }, now);
            let ev = run(&mut c, &mut s, &mut now);
            prop_assert_eq!(&ev[0].result, &Ok(SdoDone::Written));
            if data.is_empty() {
                // An empty object is uploaded segmented with size 0.
                prop_assert_eq!(&ev[1].result, &Ok(SdoDone::Read(vec![])));
            } else {
                prop_assert_eq!(&ev[1].result, &Ok(SdoDone::Read(data)));
            }
        }
    }
}
