//! "No lost frames on join" (issue "Ready for the real machine", point 5): a CAN node sees every
//! frame sent after it is on the bus. Many rounds of fresh endpoints: two attach, the first sends
//! a burst at once, the second must receive every frame of it, in order. In-process on the
//! shared-memory bus, and through `tbm bus gateway` with raw socketcand clients (a client is on
//! the bus once it has read the `< ok >` of its `< rawmode >`).

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use firmware_bridge::{
    bus::{AttachOptions, Bus, BusEvent, shm::ShmBus},
    frame::CanFrame,
};
use system_tests::{IpcRoot, patience, spawn_gateway};

const ROUNDS: usize = 20;
const BURST: usize = 50;

fn burst_frame(k: usize) -> CanFrame {
    CanFrame::std(0x123, &[(k & 0xFF) as u8, (k >> 8) as u8]).unwrap()
}

#[test]
fn a_fresh_endpoint_gets_every_frame_sent_after_it_attached() {
    let root = IpcRoot::new("join-shm");
    let attach = |node: &str| {
        ShmBus::attach(
            "join",
            &AttachOptions {
                node_name: node.into(),
                ipc_root: Some(root.path().to_path_buf()),
                ..Default::default()
            },
        )
        .unwrap()
    };
    let mut short = Vec::new();
    for round in 0..ROUNDS {
        let mut sender = attach("sender");
        let mut receiver = attach("receiver");
        for k in 0..BURST {
            sender.send(&burst_frame(k)).unwrap();
        }
        let mut got = Vec::new();
        let deadline = Instant::now() + patience(Duration::from_secs(2));
        while got.len() < BURST && Instant::now() < deadline {
            if let Some(BusEvent::Frame(f)) = receiver.recv(Duration::from_millis(50)).unwrap() {
                got.push(f);
            }
        }
        if got.len() != BURST {
            short.push((round, got.len()));
        } else {
            assert_eq!(
                got,
                (0..BURST).map(burst_frame).collect::<Vec<_>>(),
                "in order"
            );
        }
    }
    assert!(
        short.is_empty(),
        "(round, frames received of {BURST}): {short:?}"
    );
}

/// A raw socketcand client of the gateway.
struct Client {
    reader: BufReader<TcpStream>,
    stream: TcpStream,
}

impl Client {
    /// Connect and shake hands; returns once the `< ok >` of `< rawmode >` is read.
    fn join(port: u16, channel: &str) -> Self {
        let stream = TcpStream::connect(("127.0.0.1", port)).unwrap();
        stream
            .set_read_timeout(Some(patience(Duration::from_secs(5))))
            .unwrap();
        let mut c = Self {
            reader: BufReader::new(stream.try_clone().unwrap()),
            stream,
        };
        assert_eq!(c.message(), "< hi >");
        c.stream
            .write_all(format!("< open {channel} >").as_bytes())
            .unwrap();
        assert_eq!(c.message(), "< ok >");
        c.stream.write_all(b"< rawmode >").unwrap();
        assert_eq!(c.message(), "< ok >");
        c
    }

    /// The next `< ... >` message (`""` at a timeout or the end).
    fn message(&mut self) -> String {
        let mut buf = Vec::new();
        if self.reader.read_until(b'>', &mut buf).is_err() {
            return String::new();
        }
        let text = String::from_utf8_lossy(&buf);
        text.trim_start_matches(|c: char| c != '<').to_string()
    }

    fn send(&mut self, f: &CanFrame) {
        let data: Vec<String> = f.payload().iter().map(|b| format!("{b:x}")).collect();
        let msg = format!(
            "< send {:x} {} {} >",
            f.std_id().unwrap(),
            data.len(),
            data.join(" ")
        );
        self.stream.write_all(msg.as_bytes()).unwrap();
    }
}

#[test]
fn a_gateway_client_gets_every_frame_sent_after_its_ok() {
    let root = IpcRoot::new("join-gw");
    let (_gw, port) = spawn_gateway(&root, "virtual:joingw").unwrap();
    let mut short = Vec::new();
    for round in 0..ROUNDS {
        let mut sender = Client::join(port, "joingw");
        let mut receiver = Client::join(port, "joingw");
        for k in 0..BURST {
            sender.send(&burst_frame(k));
        }
        receiver
            .stream
            .set_read_timeout(Some(patience(Duration::from_millis(1500))))
            .unwrap();
        let mut got: Vec<u16> = Vec::new();
        while got.len() < BURST {
            let m = receiver.message();
            if m.is_empty() {
                break;
            }
            if m.starts_with("< frame 123 ") {
                // "< frame 123 SECS.USECS DATA >": the burst index, little-endian.
                let data = m.trim_end_matches(" >").rsplit(' ').next().unwrap_or("");
                let k = data.get(0..4).and_then(|d| {
                    u16::from_str_radix(&format!("{}{}", &d[2..4], &d[0..2]), 16).ok()
                });
                got.push(k.unwrap_or(u16::MAX));
            }
        }
        if got.len() != BURST {
            short.push((round, got.len(), got.first().copied()));
        } else {
            assert_eq!(
                got,
                (0..BURST as u16).collect::<Vec<_>>(),
                "round {round}: in order"
            );
        }
        drop(sender);
        let mut rest = Vec::new();
        let _ = receiver
            .stream
            .set_read_timeout(Some(Duration::from_millis(1)));
        let _ = receiver.stream.read_to_end(&mut rest);
    }
    assert!(
        short.is_empty(),
        "(round, frames received of {BURST}, the first one's index): {short:?}"
    );
}
