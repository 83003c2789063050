//! `bus.log`: every frame of a trial in candump `-l` format, and its replay onto a bus.
//!
//! One line per frame: `(1700000000.123456) vcan0 181#0102` — wall-clock seconds with six
//! decimals, interface name, and the frame in candump's compact notation (`ID#DATA`; 3 hex digits
//! for standard ids, 8 for extended ids and error frames, `R` or `R<len>` for remote frames).
//! Files written here are read by can-utils (`canplayer`, `log2asc`), and candump's logs are read
//! here. A torn last line (a crash mid-write) is reported as such, never as corruption.

use std::{
    io::{self, BufRead, Write},
    time::Duration,
};

mod compare;

pub use compare::{Comparison, compare};

use crate::{
    bus::{Bus, BusError},
    frame::{CanFrame, EFF_MASK, ERR_FLAG, ext_id, std_id},
};

/// One logged frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogEntry {
    /// Wall-clock time since the Unix epoch (microsecond resolution in the file).
    pub timestamp: Duration,
    /// Interface name as candump writes it (`can0`, `vcan0`, a virtual bus name).
    pub iface: String,
    /// The frame.
    pub frame: CanFrame,
}

/// Why a log line could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LogParseError {
    /// The line is not `(SECS.USECS) IFACE FRAME`.
    #[error("line {line}: expected '(secs.usecs) iface id#data', got {text:?}")]
    Shape {
        /// 1-based line number.
        line: usize,
        /// The offending text (shortened).
        text: String,
    },
    /// The timestamp is not `digits.digits`.
    #[error("line {line}: bad timestamp {text:?}")]
    Timestamp {
        /// 1-based line number.
        line: usize,
        /// The timestamp text.
        text: String,
    },
    /// The frame part is malformed (id, hex data, length, CAN FD `##`).
    #[error("line {line}: bad frame {text:?}: {why}")]
    Frame {
        /// 1-based line number.
        line: usize,
        /// The frame text.
        text: String,
        /// What is wrong with it.
        why: FrameTextError,
    },
    /// The last line has no newline and does not parse: the writer was cut off.
    #[error("line {line}: torn last line (writer interrupted), ignored")]
    TornLastLine {
        /// 1-based line number.
        line: usize,
    },
    /// Reading failed.
    #[error("read failed: {0}")]
    Io(String),
}

/// What is wrong with a frame in candump's compact notation.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameTextError {
    /// No `#` between id and data.
    #[error("no '#'")]
    NoSeparator,
    /// `##`: a CAN FD frame.
    #[error("CAN FD frames ('##') are not classic CAN")]
    CanFd,
    /// The id is not hexadecimal.
    #[error("id {0:?} is not hex")]
    IdNotHex(String),
    /// The id has neither 3 (standard) nor 8 (extended) digits.
    #[error("id has {0} hex digits; expected 3 or 8")]
    IdDigits(usize),
    /// More than 8 data bytes.
    #[error("more than 8 data bytes")]
    TooLong,
    /// An odd number of hex digits in the data.
    #[error("odd number of hex digits")]
    OddDigits,
    /// A data byte that is not hexadecimal.
    #[error("{0:?} is not hex")]
    DataNotHex(String),
    /// A remote frame's length is not one digit.
    #[error("remote length {0:?}")]
    RemoteLength(String),
    /// The frame itself is invalid (an id out of range, a length over 8).
    #[error(transparent)]
    Frame(#[from] crate::frame::FrameError),
}

fn short(s: &str) -> String {
    s.chars().take(80).collect()
}

/// Parse candump's compact frame notation (`181#0102`, `12345678#R`, `20000040#00...`).
pub fn parse_frame(text: &str) -> Result<CanFrame, FrameTextError> {
    let (id_txt, data_txt) = text.split_once('#').ok_or(FrameTextError::NoSeparator)?;
    if data_txt.starts_with('#') {
        return Err(FrameTextError::CanFd);
    }
    let not_hex = || FrameTextError::IdNotHex(short(id_txt));
    if id_txt.is_empty() || !id_txt.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(not_hex());
    }
    let id = match id_txt.len() {
        3 => std_id(u16::from_str_radix(id_txt, 16).map_err(|_| not_hex())?)?,
        8 => {
            let id_val = u32::from_str_radix(id_txt, 16).map_err(|_| not_hex())?;
            if id_val & ERR_FLAG != 0 {
                let data = parse_hex(data_txt)?;
                let mut details = [0u8; 8];
                details[..data.len()].copy_from_slice(&data);
                return Ok(CanFrame::error(id_val & EFF_MASK, details)?);
            }
            ext_id(id_val)?
        }
        n => return Err(FrameTextError::IdDigits(n)),
    };
    if let Some(rest) = data_txt
        .strip_prefix('R')
        .or_else(|| data_txt.strip_prefix('r'))
    {
        let len = match rest {
            "" => 0,
            d if d.len() == 1 => d
                .parse::<usize>()
                .map_err(|_| FrameTextError::RemoteLength(short(d)))?,
            d => return Err(FrameTextError::RemoteLength(short(d))),
        };
        return Ok(CanFrame::remote(id, len)?);
    }
    let data = parse_hex(data_txt)?;
    Ok(CanFrame::data(id, &data)?)
}

fn parse_hex(s: &str) -> Result<Vec<u8>, FrameTextError> {
    // candump -l never writes separators, but cansend accepts '.', so tolerate it.
    let digits: Vec<u8> = s.bytes().filter(|&b| b != b'.').collect();
    if !digits.len().is_multiple_of(2) {
        return Err(FrameTextError::OddDigits);
    }
    if digits.len() > 16 {
        return Err(FrameTextError::TooLong);
    }
    digits
        .chunks(2)
        .map(|p| {
            let hi = (p[0] as char).to_digit(16);
            let lo = (p[1] as char).to_digit(16);
            match (hi, lo) {
                (Some(h), Some(l)) => Ok((h * 16 + l) as u8),
                _ => Err(FrameTextError::DataNotHex(
                    String::from_utf8_lossy(p).into_owned(),
                )),
            }
        })
        .collect()
}

/// Parse one `bus.log` line (without its newline). `line_no` is used in errors.
pub fn parse_line(text: &str, line_no: usize) -> Result<LogEntry, LogParseError> {
    let shape = || LogParseError::Shape {
        line: line_no,
        text: short(text),
    };
    let rest = text.trim_end().strip_prefix('(').ok_or_else(shape)?;
    let (ts, rest) = rest.split_once(')').ok_or_else(shape)?;
    let mut parts = rest.split_whitespace();
    let (iface, frame_txt) = match (parts.next(), parts.next(), parts.next()) {
        (Some(i), Some(f), None) => (i, f),
        // candump -l -x / extra columns are not ours; refuse rather than guess.
        _ => return Err(shape()),
    };
    let timestamp = parse_timestamp(ts).ok_or_else(|| LogParseError::Timestamp {
        line: line_no,
        text: short(ts),
    })?;
    let frame = parse_frame(frame_txt).map_err(|why| LogParseError::Frame {
        line: line_no,
        text: short(frame_txt),
        why,
    })?;
    Ok(LogEntry {
        timestamp,
        iface: iface.to_string(),
        frame,
    })
}

fn parse_timestamp(ts: &str) -> Option<Duration> {
    let (s, us) = ts.split_once('.')?;
    if s.is_empty() || us.is_empty() || us.len() > 9 {
        return None;
    }
    if !s.bytes().all(|b| b.is_ascii_digit()) || !us.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let secs: u64 = s.parse().ok()?;
    let frac: u32 = us.parse().ok()?;
    let nanos = frac.checked_mul(10u32.pow(9 - us.len() as u32))?;
    Some(Duration::new(secs, nanos))
}

/// Format one entry as a `bus.log` line (without newline).
pub fn format_line(timestamp: Duration, iface: &str, frame: &CanFrame) -> String {
    format!(
        "({}.{:06}) {} {}",
        timestamp.as_secs(),
        timestamp.subsec_micros(),
        iface,
        frame
    )
}

/// Writes `bus.log` lines to any writer (a `BufWriter<File>` in the recorder).
pub struct LogWriter<W: Write> {
    out: W,
    iface: String,
    line: String,
}

impl<W: Write> LogWriter<W> {
    /// A writer that names `iface` on every line.
    pub fn new(out: W, iface: impl Into<String>) -> Self {
        Self {
            out,
            iface: iface.into(),
            line: String::with_capacity(64),
        }
    }

    /// Append one frame.
    pub fn write(&mut self, timestamp: Duration, frame: &CanFrame) -> io::Result<()> {
        use std::fmt::Write as _;
        self.line.clear();
        // Writing into a String cannot fail.
        let _ = writeln!(
            self.line,
            "({}.{:06}) {} {}",
            timestamp.as_secs(),
            timestamp.subsec_micros(),
            self.iface,
            frame
        );
        self.out.write_all(self.line.as_bytes())
    }

    /// Flush the underlying writer.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    /// The underlying writer, borrowed (e.g. to sync its file).
    pub fn get_ref(&self) -> &W {
        &self.out
    }

    /// The underlying writer.
    pub fn into_inner(self) -> W {
        self.out
    }
}

/// Read a whole log. Malformed lines are errors with their line number, except a torn last line,
/// which comes back as [`LogParseError::TornLastLine`] in the second element so the caller can say
/// so and go on with what was read.
pub fn read_log(
    input: impl BufRead,
) -> Result<(Vec<LogEntry>, Option<LogParseError>), LogParseError> {
    let mut entries = Vec::new();
    let mut lines = input.split(b'\n').enumerate().peekable();
    while let Some((i, line)) = lines.next() {
        let line_no = i + 1;
        let bytes = line.map_err(|e| LogParseError::Io(e.to_string()))?;
        let is_last = lines.peek().is_none();
        let text = String::from_utf8_lossy(&bytes);
        if text.trim().is_empty() {
            continue;
        }
        match parse_line(&text, line_no) {
            Ok(e) => entries.push(e),
            // `split` gives no empty element after a final '\n', so the last element is
            // unterminated exactly when the file does not end in a newline.
            Err(_) if is_last => {
                return Ok((entries, Some(LogParseError::TornLastLine { line: line_no })));
            }
            Err(e) => return Err(e),
        }
    }
    Ok((entries, None))
}

/// How fast a log is replayed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplayPace {
    /// Keep the recorded gaps between frames.
    Recorded,
    /// Send back to back.
    AsFastAsPossible,
}

/// Send the frames of `entries` onto `bus`. With [`ReplayPace::Recorded`], `wait(offset)` is called
/// before each frame with its offset from the first frame; the caller sleeps until then (a real
/// clock in `tbm bus replay`, nothing in tests). Returns the number of frames sent.
pub fn replay(
    entries: &[LogEntry],
    bus: &mut dyn Bus,
    pace: ReplayPace,
    mut wait: impl FnMut(Duration),
) -> Result<u64, BusError> {
    let Some(first) = entries.first() else {
        return Ok(0);
    };
    let mut sent = 0;
    for e in entries {
        if pace == ReplayPace::Recorded {
            wait(e.timestamp.saturating_sub(first.timestamp));
        }
        // Error frames cannot be sent on a real bus; a replay skips them.
        if e.frame.kind() == crate::frame::FrameKind::Error {
            continue;
        }
        bus.send(&e.frame)?;
        sent += 1;
    }
    Ok(sent)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bus::{AttachOptions, BusEvent, inproc::InProcHub};
    use proptest::prelude::*;

    #[test]
    fn reads_candump_lines() {
        let e = parse_line("(1700000000.123456) vcan0 181#0102", 1).unwrap();
        assert_eq!(e.timestamp, Duration::new(1_700_000_000, 123_456_000));
        assert_eq!(e.iface, "vcan0");
        assert_eq!(e.frame, CanFrame::std(0x181, &[1, 2]).unwrap());
        let r = parse_line("(1.000001) can0 12345678#R", 1).unwrap();
        assert_eq!(r.frame.kind(), crate::frame::FrameKind::Remote);
        assert!(r.frame.is_extended());
        let err = parse_line("(1.000001) can0 20000040#0000000000000000", 1).unwrap();
        assert_eq!(err.frame.kind(), crate::frame::FrameKind::Error);
        assert_eq!(
            format_line(e.timestamp, "vcan0", &e.frame),
            "(1700000000.123456) vcan0 181#0102"
        );
    }

    #[test]
    fn malformed_lines_are_typed_errors() {
        let bad = [
            ("", "shape"),
            ("1700000000.1 vcan0 181#01", "shape"),
            ("(17x.1) vcan0 181#01", "timestamp"),
            ("(1.1) vcan0", "shape"),
            ("(1.1) vcan0 181#01 extra", "shape"),
            ("(1.1) vcan0 181#0", "frame"),
            ("(1.1) vcan0 181#zz", "frame"),
            ("(1.1) vcan0 800#01", "frame"),
            ("(1.1) vcan0 18#01", "frame"),
            ("(1.1) vcan0 181#010203040506070809", "frame"),
            ("(1.1) vcan0 181##1122", "frame"),
            ("(1.1) vcan0 181#R9", "frame"),
            ("(1.1) vcan0 181", "frame"),
        ];
        for (line, kind) in bad {
            let e = parse_line(line, 7).unwrap_err();
            let ok = match kind {
                "shape" => matches!(e, LogParseError::Shape { line: 7, .. }),
                "timestamp" => matches!(e, LogParseError::Timestamp { line: 7, .. }),
                _ => matches!(e, LogParseError::Frame { line: 7, .. }),
            };
            assert!(ok, "{line:?} gave {e:?}");
        }
    }

    #[test]
    fn torn_last_line_is_tolerated_not_earlier_ones() {
        let text = b"(1.000000) v 181#01\n(1.000100) v 181#02\n(1.0002";
        let (entries, torn) = read_log(&text[..]).unwrap();
        assert_eq!(entries.len(), 2);
        assert_eq!(torn, Some(LogParseError::TornLastLine { line: 3 }));
        let text = b"(1.000000) v 181#01\ngarbage\n(1.000100) v 181#02\n";
        assert!(matches!(
            read_log(&text[..]),
            Err(LogParseError::Shape { line: 2, .. })
        ));
    }

    #[test]
    fn replay_sends_in_order_and_paces() {
        let hub = InProcHub::new();
        let mut tx = hub.attach(&AttachOptions::default());
        let mut rx = hub.attach(&AttachOptions::default());
        let text = b"(10.000000) v 080#\n(10.020000) v 181#0102\n(10.040000) v 20000040#0000000000000000\n";
        let (entries, _) = read_log(&text[..]).unwrap();
        let mut waits = vec![];
        let sent = replay(&entries, &mut tx, ReplayPace::Recorded, |d| waits.push(d)).unwrap();
        assert_eq!(sent, 2);
        assert_eq!(
            waits,
            vec![
                Duration::ZERO,
                Duration::from_millis(20),
                Duration::from_millis(40)
            ]
        );
        assert_eq!(
            rx.recv(Duration::ZERO).unwrap(),
            Some(BusEvent::Frame(entries[0].frame))
        );
        assert_eq!(
            rx.recv(Duration::ZERO).unwrap(),
            Some(BusEvent::Frame(entries[1].frame))
        );
    }

    fn any_frame() -> impl Strategy<Value = CanFrame> {
        prop_oneof![
            (0u16..=0x7FF, proptest::collection::vec(any::<u8>(), 0..=8))
                .prop_map(|(i, d)| CanFrame::std(i, &d).unwrap()),
            (
                0u32..=EFF_MASK,
                proptest::collection::vec(any::<u8>(), 0..=8)
            )
                .prop_map(|(i, d)| CanFrame::data(ext_id(i).unwrap(), &d).unwrap()),
            (0u16..=0x7FF, 0usize..=8)
                .prop_map(|(i, n)| CanFrame::remote(std_id(i).unwrap(), n).unwrap()),
            (0u32..=EFF_MASK, any::<[u8; 8]>()).prop_map(|(c, d)| CanFrame::error(c, d).unwrap()),
        ]
    }

    proptest! {
        #[test]
        fn write_read_round_trip(frames in proptest::collection::vec((0u64..4_000_000_000, 0u32..1_000_000, any_frame()), 0..50)) {
            let mut w = LogWriter::new(Vec::new(), "vcan0");
            for (s, us, f) in &frames {
                w.write(Duration::new(*s, us * 1000), f).unwrap();
            }
            let bytes = w.into_inner();
            let (entries, torn) = read_log(&bytes[..]).unwrap();
            prop_assert!(torn.is_none());
            prop_assert_eq!(entries.len(), frames.len());
            for (e, (s, us, f)) in entries.iter().zip(&frames) {
                prop_assert_eq!(e.timestamp, Duration::new(*s, us * 1000));
                prop_assert_eq!(&e.iface, "vcan0");
                prop_assert_eq!(e.frame, *f);
            }
        }

        #[test]
        fn parse_line_never_panics(s in "\\PC{0,60}") {
            let _ = parse_line(&s, 1);
        }

        #[test]
        fn parse_frame_never_panics(s in "[0-9A-Fa-f#Rr.]{0,30}") {
            let _ = parse_frame(&s);
        }
    }
}
