//! The socketcand ASCII protocol, raw mode only (pure: text in, frames and replies out).
//!
//! Server → client: `< hi >`, `< ok >`, `< error TEXT >`, `< echo >`, and in raw mode
//! `< frame ID SECS.USECS DATA >` (ID 3 hex digits for standard, 8 for extended; DATA hex).
//! Client → server: `< open CH >`, `< rawmode >`, `< echo >`, `< send ID LEN B0 B1 ... >` (bytes as
//! hex, with or without leading zeros, as python-can writes them).

use std::time::Duration;

use crate::frame::{CanFrame, ext_id, std_id};

/// A message from a socketcand client.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ClientMsg {
    /// `< open CH >`: attach to channel CH.
    Open(String),
    /// `< rawmode >`: switch to raw frame mode.
    RawMode,
    /// `< echo >`: liveness check, answered with `< echo >`.
    Echo,
    /// `< send ID LEN DATA... >`: put a frame on the bus.
    Send(CanFrame),
}

/// Why a client message was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ProtocolError {
    /// Not of the form `< word ... >`.
    #[error("not a socketcand message: {0:?}")]
    Shape(String),
    /// A command this gateway does not implement (bcmode, controlmode, filters, ...).
    #[error("unsupported command {0:?} (this gateway speaks raw mode only)")]
    Unsupported(String),
    /// A malformed `send`.
    #[error("bad send: {0}")]
    BadSend(String),
}

/// Longest message accepted before the buffer is declared garbage (a `send` of 8 bytes is ~40).
pub const MAX_MESSAGE_LEN: usize = 256;

/// Parse one complete message `< ... >`.
pub fn parse_client(msg: &str) -> Result<ClientMsg, ProtocolError> {
    let inner = msg
        .trim()
        .strip_prefix('<')
        .and_then(|s| s.strip_suffix('>'))
        .ok_or_else(|| ProtocolError::Shape(msg.chars().take(60).collect()))?;
    let mut words = inner.split_whitespace();
    match words.next() {
        Some("open") => match (words.next(), words.next()) {
            (Some(ch), None) => Ok(ClientMsg::Open(ch.to_string())),
            _ => Err(ProtocolError::Shape(msg.chars().take(60).collect())),
        },
        Some("rawmode") => Ok(ClientMsg::RawMode),
        Some("echo") => Ok(ClientMsg::Echo),
        Some("send") => parse_send(words).map(ClientMsg::Send),
        Some(other) => Err(ProtocolError::Unsupported(other.chars().take(20).collect())),
        None => Err(ProtocolError::Shape(msg.chars().take(60).collect())),
    }
}

fn parse_send<'a>(mut words: impl Iterator<Item = &'a str>) -> Result<CanFrame, ProtocolError> {
    let bad = |s: &str| ProtocolError::BadSend(s.to_string());
    let id_txt = words.next().ok_or_else(|| bad("no id"))?;
    let len_txt = words.next().ok_or_else(|| bad("no length"))?;
    let id_val = u32::from_str_radix(id_txt, 16).map_err(|_| bad("id is not hex"))?;
    let id = if id_txt.len() > 3 {
        ext_id(id_val)
    } else if id_val <= 0x7FF {
        std_id(id_val as u16)
    } else {
        return Err(bad("standard id over 7FF"));
    }
    .map_err(|e| bad(&e.to_string()))?;
    let len = usize::from_str_radix(len_txt, 16).map_err(|_| bad("length is not hex"))?;
    if len > 8 {
        return Err(bad("length over 8"));
    }
    let mut data = [0u8; 8];
    let mut n = 0;
    for w in words {
        if n == 8 {
            return Err(bad("more than 8 data bytes"));
        }
        data[n] = u8::from_str_radix(w, 16).map_err(|_| bad("data byte is not hex"))?;
        n += 1;
    }
    if n != len {
        return Err(bad("length does not match the data bytes"));
    }
    CanFrame::data(id, &data[..n]).map_err(|e| bad(&e.to_string()))
}

/// `< frame ID SECS.USECS DATA >` for a received frame (`timestamp` since the Unix epoch).
pub fn format_frame(frame: &CanFrame, timestamp: Duration) -> String {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(48);
    let id = if frame.is_extended() {
        format!("{:08X}", frame.raw_id())
    } else {
        format!("{:03X}", frame.raw_id())
    };
    let _ = write!(
        s,
        "< frame {id} {}.{:06} ",
        timestamp.as_secs(),
        timestamp.subsec_micros()
    );
    for b in frame.payload() {
        let _ = write!(s, "{b:02X}");
    }
    s.push_str(" >");
    s
}

/// Splits a byte stream into `< ... >` messages; garbage between messages is skipped and counted.
#[derive(Debug, Default)]
pub struct MessageSplitter {
    buf: Vec<u8>,
}

impl MessageSplitter {
    /// Append received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// The next complete message, or `Err` with skipped garbage, or `None` when more bytes are
    /// needed.
    pub fn next_message(&mut self) -> Option<Result<String, ProtocolError>> {
        let start = match self.buf.iter().position(|&b| b == b'<') {
            Some(p) => p,
            None => {
                if self.buf.iter().all(|b| b.is_ascii_whitespace()) {
                    self.buf.clear();
                    return None;
                }
                let junk = String::from_utf8_lossy(&self.buf)
                    .chars()
                    .take(60)
                    .collect();
                self.buf.clear();
                return Some(Err(ProtocolError::Shape(junk)));
            }
        };
        if start > 0 && !self.buf[..start].iter().all(|b| b.is_ascii_whitespace()) {
            let junk = String::from_utf8_lossy(&self.buf[..start])
                .chars()
                .take(60)
                .collect();
            self.buf.drain(..start);
            return Some(Err(ProtocolError::Shape(junk)));
        }
        self.buf.drain(..start);
        match self.buf.iter().position(|&b| b == b'>') {
            Some(end) => {
                let msg: Vec<u8> = self.buf.drain(..=end).collect();
                Some(Ok(String::from_utf8_lossy(&msg).into_owned()))
            }
            None if self.buf.len() > MAX_MESSAGE_LEN => {
                let junk = String::from_utf8_lossy(&self.buf)
                    .chars()
                    .take(60)
                    .collect();
                self.buf.clear();
                Some(Err(ProtocolError::Shape(junk)))
            }
            None => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn parses_python_can_messages() {
        assert_eq!(
            parse_client("< open vcan0 >"),
            Ok(ClientMsg::Open("vcan0".into()))
        );
        assert_eq!(parse_client("< rawmode >"), Ok(ClientMsg::RawMode));
        assert_eq!(parse_client("< echo >"), Ok(ClientMsg::Echo));
        // python-can: f"< send {id:03X} {len:X} {' '.join(f'{x:x}' for x in data)} >"
        assert_eq!(
            parse_client("< send 601 8 40 0 10 0 0 0 0 0 >"),
            Ok(ClientMsg::Send(
                CanFrame::std(0x601, &[0x40, 0, 0x10, 0, 0, 0, 0, 0]).unwrap()
            ))
        );
        assert_eq!(
            parse_client("< send 000 0  >"),
            Ok(ClientMsg::Send(CanFrame::std(0, &[]).unwrap()))
        );
        let ext = parse_client("< send 1234ABCD 1 ff >").unwrap();
        assert!(matches!(ext, ClientMsg::Send(f) if f.is_extended() && f.raw_id() == 0x1234ABCD));
    }

    #[test]
    fn refuses_malformed_messages() {
        for bad in [
            "open vcan0",
            "< >",
            "< open >",
            "< send >",
            "< send 601 >",
            "< send 601 9 0 0 0 0 0 0 0 0 0 >",
            "< send 601 2 1 >",
            "< send 601 1 1 2 >",
            "< send 800 0 >",
            "< send zz 0 >",
            "< send 601 1 100 >",
            "< send 3FFFFFFFF 0 >",
        ] {
            assert!(parse_client(bad).is_err(), "{bad:?} accepted");
        }
        assert!(matches!(
            parse_client("< bcmode >"),
            Err(ProtocolError::Unsupported(_))
        ));
    }

    #[test]
    fn formats_frames_as_socketcand() {
        let f = CanFrame::std(0x181, &[1, 2, 0xAB]).unwrap();
        assert_eq!(
            format_frame(&f, Duration::new(1_680_000_000, 5_000)),
            "< frame 181 1680000000.000005 0102AB >"
        );
        let e = CanFrame::std(0x80, &[]).unwrap();
        assert_eq!(format_frame(&e, Duration::ZERO), "< frame 080 0.000000  >");
    }

    #[test]
    fn splitter_handles_partial_and_garbage() {
        let mut s = MessageSplitter::default();
        s.push(b"< open vc");
        assert_eq!(s.next_message(), None);
        s.push(b"an0 >< rawmode >junk< echo >");
        assert_eq!(s.next_message(), Some(Ok("< open vcan0 >".into())));
        assert_eq!(s.next_message(), Some(Ok("< rawmode >".into())));
        assert!(matches!(s.next_message(), Some(Err(_))));
        assert_eq!(s.next_message(), Some(Ok("< echo >".into())));
        s.push(&[b'<'; 300]);
        assert!(
            matches!(s.next_message(), Some(Err(_))),
            "overlong message is dropped"
        );
    }

    proptest! {
        #[test]
        fn never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
            let mut s = MessageSplitter::default();
            s.push(&bytes);
            while let Some(m) = s.next_message() {
                if let Ok(m) = m { let _ = parse_client(&m); }
            }
        }

        #[test]
        fn send_round_trips(id in 0u16..=0x7FF, data in proptest::collection::vec(any::<u8>(), 0..=8)) {
            let words: Vec<String> = data.iter().map(|b| format!("{b:x}")).collect();
            let msg = format!("< send {id:03X} {:X} {} >", data.len(), words.join(" "));
            prop_assert_eq!(parse_client(&msg), Ok(ClientMsg::Send(CanFrame::std(id, &data).unwrap())));
        }
    }
}
