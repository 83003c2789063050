//! The socketcand raw-mode TCP server (`tbm bus gateway`): one bus endpoint per client.
//!
//! Loopback only, and no discovery beacon (socketcand's UDP broadcast is not implemented on
//! purpose). A hardware bus (`socketcan:`) is refused unless asked for, and then bridged listen-only
//! unless asked again: a frame injected onto the machine's bus would bypass every safety layer.

use std::{
    io::{ErrorKind, Read, Write},
    net::{SocketAddr, TcpListener, TcpStream},
    sync::{
        Arc,
        atomic::{AtomicBool, AtomicUsize, Ordering},
    },
    thread,
    time::{Duration, SystemTime, UNIX_EPOCH},
};

use super::peer;
use super::protocol::{ClientMsg, MessageSplitter, format_frame, parse_client};
use crate::bus::{self, AttachOptions, BusEvent, BusUrl};

/// How the gateway is set up.
#[derive(Debug, Clone)]
pub struct GatewayConfig {
    /// The bus to bridge.
    pub bus_url: String,
    /// Where to listen; must be a loopback address.
    pub listen: SocketAddr,
    /// Allow bridging a hardware (`socketcan:`) bus at all (listen-only).
    pub allow_hardware: bool,
    /// Also allow clients to send frames onto a hardware bus.
    pub allow_hardware_send: bool,
    /// Most clients at once.
    pub max_clients: usize,
    /// Users besides the gateway's own whose clients are served (uids).
    pub allowed_uids: Vec<u32>,
}

/// Why the gateway would not start.
#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    /// The listen address is not loopback.
    #[error("refusing to listen on {0}: the gateway listens on loopback only (127.0.0.1 or ::1)")]
    NotLoopback(SocketAddr),
    /// A hardware bus without `--allow-hardware`.
    #[error(
        "refusing to bridge the hardware bus {0}: frames from a gateway client would bypass every safety layer; \
         pass --allow-hardware to bridge it listen-only"
    )]
    HardwareRefused(String),
    /// The bus URL is malformed.
    #[error("bad bus URL: {0}")]
    BadUrl(String),
    /// Binding failed.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The cause.
        source: std::io::Error,
    },
}

/// What the gateway decided about sending, from the config.
fn listen_only(cfg: &GatewayConfig) -> Result<bool, GatewayError> {
    if !cfg.listen.ip().is_loopback() {
        return Err(GatewayError::NotLoopback(cfg.listen));
    }
    let url: BusUrl = cfg
        .bus_url
        .parse()
        .map_err(|e: bus::BusUrlError| GatewayError::BadUrl(e.to_string()))?;
    match url {
        BusUrl::SocketCan(_) if !cfg.allow_hardware => {
            Err(GatewayError::HardwareRefused(cfg.bus_url.clone()))
        }
        BusUrl::SocketCan(_) => Ok(!cfg.allow_hardware_send),
        _ => Ok(false),
    }
}

/// A bound gateway, ready to serve.
pub struct Gateway {
    cfg: GatewayConfig,
    listener: TcpListener,
    listen_only: bool,
}

impl Gateway {
    /// Check the config and bind the listening socket.
    pub fn bind(cfg: GatewayConfig) -> Result<Self, GatewayError> {
        let listen_only = listen_only(&cfg)?;
        let listener = TcpListener::bind(cfg.listen).map_err(|source| GatewayError::Bind {
            addr: cfg.listen,
            source,
        })?;
        Ok(Self {
            cfg,
            listener,
            listen_only,
        })
    }

    /// The address actually bound (port 0 picks a free one).
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// Whether clients' frames are refused.
    pub fn is_listen_only(&self) -> bool {
        self.listen_only
    }

    /// Whether the client at `peer` may be served: its socket must belong to this gateway's
    /// user or to one of [`GatewayConfig::allowed_uids`]. The reason in words when not.
    fn admit(&self, peer: SocketAddr) -> Result<(), String> {
        let own = peer::own_uid();
        let server = self
            .listener
            .local_addr()
            .map_err(|e| format!("cannot tell who connected: {e}"))?;
        match peer::peer_uid(peer, server) {
            Ok(Some(uid)) if uid == own || self.cfg.allowed_uids.contains(&uid) => Ok(()),
            Ok(Some(uid)) => Err(format!(
                "connection refused: uid {uid} may not use this gateway (it serves uid {own}; see --allow-uid)"
            )),
            Ok(None) => {
                Err("connection refused: the connecting socket is not listed by the kernel".into())
            }
            Err(e) => Err(format!("cannot tell who connected: {e}")),
        }
    }

    /// Serve clients until `stop` is set.
    pub fn serve(self, stop: Arc<AtomicBool>) -> std::io::Result<()> {
        self.listener.set_nonblocking(true)?;
        let clients = Arc::new(AtomicUsize::new(0));
        let bus_name = self
            .cfg
            .bus_url
            .parse::<BusUrl>()
            .map(|u| u.name().to_string())
            .unwrap_or_default();
        while !stop.load(Ordering::Relaxed) {
            match self.listener.accept() {
                Ok((stream, peer)) => {
                    if let Err(why) = self.admit(peer) {
                        tracing::warn!(%peer, "gateway client refused: {why}");
                        let mut s = stream;
                        let _ = s.write_all(format!("< error {why} >").as_bytes());
                        continue;
                    }
                    if clients.load(Ordering::Relaxed) >= self.cfg.max_clients {
                        tracing::warn!(%peer, "gateway full, client refused");
                        let mut s = stream;
                        let _ = s.write_all(b"< error too many clients >");
                        continue;
                    }
                    clients.fetch_add(1, Ordering::Relaxed);
                    let session = Session {
                        url: self.cfg.bus_url.clone(),
                        bus_name: bus_name.clone(),
                        listen_only: self.listen_only,
                        stop: stop.clone(),
                    };
                    let clients = clients.clone();
                    thread::spawn(move || {
                        tracing::info!(%peer, "gateway client connected");
                        if let Err(e) = session.run(stream) {
                            tracing::info!(%peer, error = %e, "gateway client ended");
                        }
                        clients.fetch_sub(1, Ordering::Relaxed);
                    });
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => {
                    thread::sleep(Duration::from_millis(20));
                }
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }
}

struct Session {
    url: String,
    bus_name: String,
    listen_only: bool,
    stop: Arc<AtomicBool>,
}

fn now_epoch() -> Duration {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default()
}

impl Session {
    fn run(self, mut stream: TcpStream) -> std::io::Result<()> {
        stream.set_nodelay(true)?;
        // python-can compares the first read with "< hi >" exactly: send it alone.
        stream.write_all(b"< hi >")?;
        stream.set_read_timeout(Some(Duration::from_millis(50)))?;
        let mut splitter = MessageSplitter::default();
        let mut buf = [0u8; 1024];
        let mut opened = false;
        // Handshake: open, then rawmode.
        loop {
            if self.stop.load(Ordering::Relaxed) {
                return Ok(());
            }
            match stream.read(&mut buf) {
                Ok(0) => return Ok(()),
                Ok(n) => splitter.push(&buf[..n]),
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    continue;
                }
                Err(e) => return Err(e),
            }
            while let Some(msg) = splitter.next_message() {
                match msg.map(|m| parse_client(&m)) {
                    Ok(Ok(ClientMsg::Open(ch))) if ch == self.bus_name => {
                        opened = true;
                        stream.write_all(b"< ok >")?;
                    }
                    Ok(Ok(ClientMsg::Open(ch))) => {
                        let reply = format!(
                            "< error unknown channel {ch}; this gateway serves {} >",
                            self.bus_name
                        );
                        stream.write_all(reply.as_bytes())?;
                    }
                    Ok(Ok(ClientMsg::RawMode)) if opened => {
                        // The client's endpoint is on the bus before it is told so: every frame
                        // sent after its "< ok >" reaches it (attaching takes milliseconds on the
                        // shared-memory bus; frames sent meanwhile were lost before). What came
                        // before the "< ok >" is not the client's.
                        let mut bus = match self.attach() {
                            Ok(bus) => bus,
                            Err(e) => {
                                let reply =
                                    format!("< error {} >", e.to_string().replace(['<', '>'], ""));
                                stream.write_all(reply.as_bytes())?;
                                return Ok(());
                            }
                        };
                        while let Ok(Some(_)) = bus.recv(Duration::ZERO) {}
                        stream.write_all(b"< ok >")?;
                        // Let the client read "< ok >" on its own before frames follow.
                        thread::sleep(Duration::from_millis(20));
                        return self.raw_mode(stream, splitter, bus);
                    }
                    Ok(Ok(ClientMsg::Echo)) => stream.write_all(b"< echo >")?,
                    Ok(Ok(_)) => {
                        stream.write_all(b"< error open a channel and enter rawmode first >")?
                    }
                    Ok(Err(e)) | Err(e) => {
                        stream.write_all(
                            format!("< error {e} >").replace(['<', '>'], "").as_bytes(),
                        )?;
                    }
                }
            }
        }
    }

    /// This client's endpoint on the bus.
    fn attach(&self) -> Result<Box<dyn bus::Bus>, bus::BusError> {
        bus::open(
            &self.url,
            &AttachOptions {
                node_name: "gateway".into(),
                ..Default::default()
            },
        )
    }

    fn raw_mode(
        self,
        mut stream: TcpStream,
        mut splitter: MessageSplitter,
        mut bus: Box<dyn bus::Bus>,
    ) -> std::io::Result<()> {
        stream.set_nonblocking(true)?;
        let mut buf = [0u8; 1024];
        let mut out = String::with_capacity(4096);
        while !self.stop.load(Ordering::Relaxed) {
            // Bus → client: everything waiting, then a short wait for more.
            out.clear();
            let mut wait = Duration::from_millis(1);
            while let Ok(Some(ev)) = bus.recv(wait) {
                wait = Duration::ZERO;
                if let BusEvent::Frame(f) = ev {
                    out.push_str(&format_frame(&f, now_epoch()));
                }
                if out.len() > 3500 {
                    break;
                }
            }
            if !out.is_empty() {
                stream.set_nonblocking(false)?;
                stream.write_all(out.as_bytes())?;
                stream.set_nonblocking(true)?;
            }
            // Client → bus.
            match stream.read(&mut buf) {
                Ok(0) => return Ok(()),
                Ok(n) => splitter.push(&buf[..n]),
                Err(e) if e.kind() == ErrorKind::WouldBlock => {}
                Err(e) => return Err(e),
            }
            while let Some(msg) = splitter.next_message() {
                let reply = match msg.map(|m| parse_client(&m)) {
                    Ok(Ok(ClientMsg::Send(frame))) if self.listen_only => {
                        tracing::warn!(%frame, "listen-only gateway: client frame not sent");
                        Some("< error listen-only gateway: frame not sent >".to_string())
                    }
                    Ok(Ok(ClientMsg::Send(frame))) => match bus.send(&frame) {
                        Ok(()) => None,
                        Err(e) => Some(format!(
                            "< error {} >",
                            e.to_string().replace(['<', '>'], "")
                        )),
                    },
                    Ok(Ok(ClientMsg::Echo)) => Some("< echo >".into()),
                    Ok(Ok(_)) => Some("< error already in rawmode >".into()),
                    Ok(Err(e)) | Err(e) => Some(format!(
                        "< error {} >",
                        e.to_string().replace(['<', '>'], "")
                    )),
                };
                if let Some(r) = reply {
                    stream.set_nonblocking(false)?;
                    stream.write_all(r.as_bytes())?;
                    stream.set_nonblocking(true)?;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{
        bus::{Bus, inproc::InProcHub},
        frame::CanFrame,
    };
    use std::io::BufRead;

    fn cfg(url: &str, listen: &str) -> GatewayConfig {
        GatewayConfig {
            bus_url: url.into(),
            listen: listen.parse().unwrap(),
            allow_hardware: false,
            allow_hardware_send: false,
            max_clients: 4,
            allowed_uids: Vec::new(),
        }
    }

    #[test]
    fn refuses_non_loopback_and_hardware() {
        assert!(matches!(
            Gateway::bind(cfg("virtual:x", "0.0.0.0:0")),
            Err(GatewayError::NotLoopback(_))
        ));
        assert!(matches!(
            Gateway::bind(cfg("socketcan:can0", "127.0.0.1:0")),
            Err(GatewayError::HardwareRefused(_))
        ));
        let mut c = cfg("socketcan:can0", "127.0.0.1:0");
        c.allow_hardware = true;
        assert!(
            listen_only(&c).unwrap(),
            "hardware is listen-only unless asked again"
        );
        c.allow_hardware_send = true;
        assert!(!listen_only(&c).unwrap());
    }

    /// A client speaking exactly as python-can's socketcand interface does.
    #[test]
    fn python_can_style_client_exchanges_frames() {
        let gw = Gateway::bind(cfg("inproc:gwtest", "127.0.0.1:0")).unwrap();
        let addr = gw.local_addr().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let s2 = stop.clone();
        let server = thread::spawn(move || gw.serve(s2));
        let mut peer = InProcHub::named("gwtest").attach(&AttachOptions::default());

        let mut c = TcpStream::connect(addr).unwrap();
        c.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let mut buf = [0u8; 256];
        let n = c.read(&mut buf).unwrap();
        assert_eq!(&buf[..n], b"< hi >");
        c.write_all(b"< open gwtest >").unwrap();
        let n = c.read(&mut buf).unwrap();
        assert_eq!(&buf[..n], b"< ok >");
        c.write_all(b"< rawmode >").unwrap();
        let n = c.read(&mut buf).unwrap();
        assert_eq!(&buf[..n], b"< ok >");

        // client -> bus
        c.write_all(b"< send 601 8 40 0 10 0 0 0 0 0 >").unwrap();
        let got = peer.recv(Duration::from_secs(5)).unwrap();
        assert_eq!(
            got,
            Some(BusEvent::Frame(
                CanFrame::std(0x601, &[0x40, 0, 0x10, 0, 0, 0, 0, 0]).unwrap()
            ))
        );
        // bus -> client
        peer.send(&CanFrame::std(0x581, &[0x43, 0, 0x10, 0, 0x92, 1, 2, 0]).unwrap())
            .unwrap();
        let mut r = std::io::BufReader::new(c.try_clone().unwrap());
        let mut msg = Vec::new();
        r.read_until(b'>', &mut msg).unwrap();
        let msg = String::from_utf8(msg).unwrap();
        assert!(msg.starts_with("< frame 581 "), "{msg}");
        assert!(msg.ends_with(" 4300100092010200 >"), "{msg}");
        stop.store(true, Ordering::Relaxed);
        server.join().unwrap().unwrap();
    }
}
