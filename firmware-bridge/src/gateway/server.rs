//! The socketcand raw-mode TCP server (`tbm bus gateway`): one bus endpoint per client.
//!
//! Loopback only, and no discovery beacon (socketcand's UDP broadcast is not implemented on
//! purpose). A hardware bus (`socketcan:`) is refused unless asked for, and then bridged listen-only
//! unless asked again: a frame injected onto the machine's bus would bypass every safety layer.

use std::{
    net::SocketAddr,
    sync::{
        Arc,
        atomic::{AtomicBool, AtomicUsize, Ordering},
    },
    thread,
    time::{Duration, SystemTime, UNIX_EPOCH},
};

use tokio::{
    io::{AsyncReadExt, AsyncWriteExt},
    net::{TcpListener, TcpStream},
    sync::{broadcast, mpsc, watch},
    task::JoinSet,
};

use super::peer;
use super::protocol::{ClientMsg, MessageSplitter, format_frame, parse_client};
use crate::bus::{self, AttachOptions, BusEvent, BusUrl};
use crate::frame::CanFrame;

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
    /// The bus could not be joined.
    #[error("cannot join the bus: {0}")]
    Bus(#[from] bus::BusError),
    /// Binding failed.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The cause.
        source: std::io::Error,
    },
}

/// Why a client was not served.
#[derive(Debug, thiserror::Error)]
enum Refusal {
    #[error("uid {uid} may not use this gateway (it serves uid {own}; see --allow-uid)")]
    OtherUser { uid: u32, own: u32 },
    #[error("the connecting socket is not listed by the kernel")]
    Unlisted,
    #[error("cannot tell who connected: {0}")]
    Unknown(std::io::Error),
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

/// Frames a client may fall behind the bus before it is told so and disconnected (at the bus's
/// ~350 frames/s, about 10 s); the others never wait for it.
const CLIENT_BACKLOG_FRAMES: usize = 4096;
/// Frames from all clients waiting to go onto the bus; a client sending faster waits (alone).
const TO_BUS_QUEUE_FRAMES: usize = 1024;
/// How long the bus pump waits for a frame before it looks at the clients' frames again.
const PUMP_WAIT: Duration = Duration::from_millis(1);
/// A client that has not entered raw mode within this is disconnected (never waits forever).
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);
/// A write to a client that takes longer than this (it reads nothing and its socket is full)
/// ends that client.
const WRITE_TIMEOUT: Duration = Duration::from_secs(2);
/// How often `serve` looks at its stop flag.
const STOP_POLL: Duration = Duration::from_millis(20);

/// A bound gateway, ready to serve: its listening socket and its one endpoint on the bus.
pub struct Gateway {
    cfg: GatewayConfig,
    listener: std::net::TcpListener,
    bus: Box<dyn bus::Bus>,
    bus_name: String,
    listen_only: bool,
}

/// One client's number, to tell its own frames apart.
type ClientId = u64;

/// What the bus pump hands every client.
#[derive(Debug, Clone)]
enum Heard {
    /// A frame on the bus (`from`: the client that sent it through the gateway, if one did).
    Frame {
        from: Option<ClientId>,
        frame: CanFrame,
        at: Duration,
    },
    /// A client's frame the bus refused, with why.
    SendFailed { client: ClientId, why: String },
}

/// A client's frame for the bus.
struct ToBus {
    from: ClientId,
    frame: CanFrame,
}

impl Gateway {
    /// Check the config, join the bus and bind the listening socket.
    pub fn bind(cfg: GatewayConfig) -> Result<Self, GatewayError> {
        let listen_only = listen_only(&cfg)?;
        let bus_name = cfg
            .bus_url
            .parse::<BusUrl>()
            .map(|u| u.name().to_string())
            .unwrap_or_default();
        let bus = bus::open(
            &cfg.bus_url,
            &AttachOptions {
                node_name: "gateway".into(),
                ..Default::default()
            },
        )?;
        let listener =
            std::net::TcpListener::bind(cfg.listen).map_err(|source| GatewayError::Bind {
                addr: cfg.listen,
                source,
            })?;
        Ok(Self {
            cfg,
            listener,
            bus,
            bus_name,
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

    /// Serve clients until `stop` is set: the clients on a tokio runtime of their own, one task
    /// each (a slow client falls behind alone, and is told so), the bus on one thread that pumps
    /// frames between the bus and the tasks. Returns once every client has ended.
    pub fn serve(self, stop: Arc<AtomicBool>) -> std::io::Result<()> {
        let Self {
            cfg,
            listener,
            bus,
            bus_name,
            listen_only,
        } = self;
        let (heard, _) = broadcast::channel(CLIENT_BACKLOG_FRAMES);
        let (to_bus, from_clients) = mpsc::channel(TO_BUS_QUEUE_FRAMES);
        let pump = {
            let heard = heard.clone();
            let stop = stop.clone();
            thread::Builder::new()
                .name("gateway-bus".into())
                .spawn(move || pump_bus(bus, &heard, from_clients, &stop))?
        };
        let hub = Arc::new(Hub {
            heard,
            to_bus,
            bus_name,
            listen_only,
        });
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        let served = runtime.block_on(accept_clients(&cfg, listener, hub, &stop));
        // The pump ends with the stop flag, or when it is the accept loop that failed.
        stop.store(true, Ordering::Relaxed);
        let _ = pump.join();
        served
    }
}

/// What every client task shares.
struct Hub {
    heard: broadcast::Sender<Heard>,
    to_bus: mpsc::Sender<ToBus>,
    bus_name: String,
    listen_only: bool,
}

/// The bus thread: every frame heard goes to every client; every client's frame goes onto the
/// bus and, since a bus never hands an endpoint its own frames, to the other clients too.
fn pump_bus(
    mut bus: Box<dyn bus::Bus>,
    heard: &broadcast::Sender<Heard>,
    mut from_clients: mpsc::Receiver<ToBus>,
    stop: &AtomicBool,
) {
    let mut failing = false;
    while !stop.load(Ordering::Relaxed) {
        while let Ok(ToBus { from, frame }) = from_clients.try_recv() {
            // No receivers is not an error: a send to nobody is dropped.
            let _ = match bus.send(&frame) {
                Ok(()) => heard.send(Heard::Frame {
                    from: Some(from),
                    frame,
                    at: now_epoch(),
                }),
                Err(e) => heard.send(Heard::SendFailed {
                    client: from,
                    why: e.to_string(),
                }),
            };
        }
        match bus.recv(PUMP_WAIT) {
            Ok(Some(BusEvent::Frame(frame))) => {
                failing = false;
                let _ = heard.send(Heard::Frame {
                    from: None,
                    frame,
                    at: now_epoch(),
                });
            }
            Ok(_) => failing = false,
            Err(e) => {
                if !failing {
                    tracing::warn!(error = %e, "gateway: the bus failed; clients hear nothing meanwhile");
                }
                failing = true;
                thread::sleep(STOP_POLL);
            }
        }
    }
}

/// Accept clients until `stop`; then tell every client task to end and wait for them.
async fn accept_clients(
    cfg: &GatewayConfig,
    listener: std::net::TcpListener,
    hub: Arc<Hub>,
    stop: &AtomicBool,
) -> std::io::Result<()> {
    listener.set_nonblocking(true)?;
    let server = listener.local_addr()?;
    let listener = TcpListener::from_std(listener)?;
    let (ending_tx, ending) = watch::channel(false);
    let active = Arc::new(AtomicUsize::new(0));
    let mut tasks = JoinSet::new();
    let mut poll = tokio::time::interval(STOP_POLL);
    let mut next_id: ClientId = 0;
    let result = loop {
        tokio::select! {
            _ = poll.tick() => {
                if stop.load(Ordering::Relaxed) {
                    break Ok(());
                }
                while tasks.try_join_next().is_some() {}
            }
            accepted = listener.accept() => {
                let (mut stream, peer) = match accepted {
                    Ok(a) => a,
                    Err(e) => break Err(e),
                };
                if let Err(why) = admit(cfg, peer, server) {
                    tracing::warn!(%peer, "gateway client refused: {why}");
                    let _ = stream.write_all(format!("< error connection refused: {why} >").as_bytes()).await;
                    continue;
                }
                if active.load(Ordering::Relaxed) >= cfg.max_clients {
                    tracing::warn!(%peer, "gateway full, client refused");
                    let _ = stream.write_all(b"< error too many clients >").await;
                    continue;
                }
                next_id += 1;
                let (hub, ending, active) = (hub.clone(), ending.clone(), active.clone());
                active.fetch_add(1, Ordering::Relaxed);
                let id = next_id;
                tasks.spawn(async move {
                    tracing::info!(%peer, "gateway client connected");
                    if let Err(e) = serve_client(stream, id, &hub, ending).await {
                        tracing::info!(%peer, error = %e, "gateway client ended");
                    }
                    active.fetch_sub(1, Ordering::Relaxed);
                });
            }
        }
    };
    let _ = ending_tx.send(true);
    // Each task ends at its next step; one stuck in a write to a client that reads nothing is
    // cut off.
    if tokio::time::timeout(Duration::from_secs(1), async {
        while tasks.join_next().await.is_some() {}
    })
    .await
    .is_err()
    {
        tasks.abort_all();
    }
    result
}

/// Whether the client at `peer` may be served: its socket must belong to this gateway's user or
/// to one of [`GatewayConfig::allowed_uids`].
fn admit(cfg: &GatewayConfig, peer: SocketAddr, server: SocketAddr) -> Result<(), Refusal> {
    let own = peer::own_uid();
    match peer::peer_uid(peer, server) {
        Ok(Some(uid)) if uid == own || cfg.allowed_uids.contains(&uid) => Ok(()),
        Ok(Some(uid)) => Err(Refusal::OtherUser { uid, own }),
        Ok(None) => Err(Refusal::Unlisted),
        Err(e) => Err(Refusal::Unknown(e)),
    }
}

fn now_epoch() -> Duration {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default()
}

/// `bytes` to a client, or an error when it takes longer than [`WRITE_TIMEOUT`].
async fn send_to<W: AsyncWriteExt + Unpin>(wr: &mut W, bytes: &[u8]) -> std::io::Result<()> {
    match tokio::time::timeout(WRITE_TIMEOUT, wr.write_all(bytes)).await {
        Ok(written) => written,
        Err(_) => Err(std::io::Error::new(
            std::io::ErrorKind::TimedOut,
            "the client reads nothing: disconnected",
        )),
    }
}

/// socketcand's error reply; `<` and `>` would end it early.
fn error_reply(why: &str) -> String {
    format!("< error {} >", why.replace(['<', '>'], ""))
}

/// One client: the handshake (open the bus's channel, rawmode), then frames both ways.
async fn serve_client(
    mut stream: TcpStream,
    id: ClientId,
    hub: &Hub,
    mut ending: watch::Receiver<bool>,
) -> std::io::Result<()> {
    stream.set_nodelay(true)?;
    // python-can compares the first read with "< hi >" exactly: send it alone.
    send_to(&mut stream, b"< hi >").await?;
    let mut splitter = MessageSplitter::default();
    let mut buf = [0u8; 1024];
    let mut opened = false;
    let deadline = tokio::time::Instant::now() + HANDSHAKE_TIMEOUT;
    loop {
        let n = tokio::select! {
            _ = ending.changed() => return Ok(()),
            _ = tokio::time::sleep_until(deadline) => {
                send_to(&mut stream, error_reply("no rawmode within 10 s: disconnected").as_bytes()).await?;
                return Ok(());
            }
            n = stream.read(&mut buf) => n?,
        };
        if n == 0 {
            return Ok(());
        }
        splitter.push(&buf[..n]);
        while let Some(msg) = splitter.next_message() {
            match msg.map(|m| parse_client(&m)) {
                Ok(Ok(ClientMsg::Open(ch))) if ch == hub.bus_name => {
                    opened = true;
                    send_to(&mut stream, b"< ok >").await?;
                }
                Ok(Ok(ClientMsg::Open(ch))) => {
                    let reply =
                        format!("unknown channel {ch}; this gateway serves {}", hub.bus_name);
                    send_to(&mut stream, error_reply(&reply).as_bytes()).await?;
                }
                Ok(Ok(ClientMsg::RawMode)) if opened => {
                    // The client hears the bus from before it is told "< ok >": every frame
                    // sent after its "< ok >" reaches it; what came before is not the client's.
                    let heard = hub.heard.subscribe();
                    send_to(&mut stream, b"< ok >").await?;
                    // Let the client read "< ok >" on its own before frames follow.
                    tokio::time::sleep(Duration::from_millis(20)).await;
                    return raw_mode(stream, id, splitter, hub, heard, ending).await;
                }
                Ok(Ok(ClientMsg::Echo)) => send_to(&mut stream, b"< echo >").await?,
                Ok(Ok(_)) => {
                    send_to(
                        &mut stream,
                        b"< error open a channel and enter rawmode first >",
                    )
                    .await?
                }
                Ok(Err(e)) | Err(e) => {
                    send_to(&mut stream, error_reply(&e.to_string()).as_bytes()).await?
                }
            }
        }
    }
}

/// Raw mode: the bus's frames (but the client's own) to the client, the client's frames to the
/// bus; a client too slow to keep up is told how many frames it lost and disconnected.
async fn raw_mode(
    stream: TcpStream,
    id: ClientId,
    mut splitter: MessageSplitter,
    hub: &Hub,
    mut heard: broadcast::Receiver<Heard>,
    mut ending: watch::Receiver<bool>,
) -> std::io::Result<()> {
    let (mut rd, mut wr) = stream.into_split();
    let mut buf = [0u8; 1024];
    let mut out = String::with_capacity(4096);
    loop {
        out.clear();
        tokio::select! {
            _ = ending.changed() => return Ok(()),
            got = heard.recv() => {
                let mut next = got;
                // Everything waiting, in one write.
                loop {
                    match next {
                        Ok(Heard::Frame { from, frame, at }) => {
                            if from != Some(id) {
                                out.push_str(&format_frame(&frame, at));
                            }
                        }
                        Ok(Heard::SendFailed { client, why }) => {
                            if client == id {
                                out.push_str(&error_reply(&why));
                            }
                        }
                        Err(broadcast::error::RecvError::Lagged(lost)) => {
                            out.push_str(&error_reply(&format!(
                                "this client fell {lost} frames behind the bus: disconnected"
                            )));
                            send_to(&mut wr, out.as_bytes()).await?;
                            return Ok(());
                        }
                        Err(broadcast::error::RecvError::Closed) => {
                            send_to(&mut wr, out.as_bytes()).await?;
                            return Ok(());
                        }
                    }
                    if out.len() > 3500 {
                        break;
                    }
                    next = match heard.try_recv() {
                        Ok(h) => Ok(h),
                        Err(broadcast::error::TryRecvError::Lagged(n)) => {
                            Err(broadcast::error::RecvError::Lagged(n))
                        }
                        Err(_) => break,
                    };
                }
                if !out.is_empty() {
                    send_to(&mut wr, out.as_bytes()).await?;
                }
            }
            n = rd.read(&mut buf) => {
                let n = n?;
                if n == 0 {
                    return Ok(());
                }
                splitter.push(&buf[..n]);
                while let Some(msg) = splitter.next_message() {
                    let reply = match msg.map(|m| parse_client(&m)) {
                        Ok(Ok(ClientMsg::Send(frame))) if hub.listen_only => {
                            tracing::warn!(%frame, "listen-only gateway: client frame not sent");
                            Some("< error listen-only gateway: frame not sent >".to_string())
                        }
                        Ok(Ok(ClientMsg::Send(frame))) => {
                            if hub.to_bus.send(ToBus { from: id, frame }).await.is_err() {
                                Some(error_reply("the gateway's bus has stopped"))
                            } else {
                                None
                            }
                        }
                        Ok(Ok(ClientMsg::Echo)) => Some("< echo >".into()),
                        Ok(Ok(_)) => Some("< error already in rawmode >".into()),
                        Ok(Err(e)) | Err(e) => Some(error_reply(&e.to_string())),
                    };
                    if let Some(r) = reply {
                        send_to(&mut wr, r.as_bytes()).await?;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{
        bus::{Bus, inproc::InProcHub},
        frame::CanFrame,
    };
    use std::io::{BufRead, Read, Write};
    use std::net::TcpStream;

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

    /// The thread of a gateway's `serve`.
    type Served = std::thread::JoinHandle<std::io::Result<()>>;

    /// A gateway serving the in-process bus `name` on a free port: its address, its stop flag
    /// and its thread.
    fn serving(name: &str) -> (SocketAddr, Arc<AtomicBool>, Served) {
        let gw = Gateway::bind(cfg(&format!("inproc:{name}"), "127.0.0.1:0")).unwrap();
        let addr = gw.local_addr().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let s2 = stop.clone();
        (addr, stop, thread::spawn(move || gw.serve(s2)))
    }

    /// A client speaking exactly as python-can's socketcand interface does.
    #[test]
    fn python_can_style_client_exchanges_frames() {
        let (addr, stop, server) = serving("gwtest");
        let mut peer = InProcHub::named("gwtest").attach(&AttachOptions::default());
        let mut c = raw_client(addr, "gwtest");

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

    /// A raw-mode client of the gateway at `addr` (bus channel `ch`).
    fn raw_client(addr: SocketAddr, ch: &str) -> TcpStream {
        let mut c = TcpStream::connect(addr).unwrap();
        c.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let mut buf = [0u8; 64];
        let n = c.read(&mut buf).unwrap();
        assert_eq!(&buf[..n], b"< hi >");
        c.write_all(format!("< open {ch} >").as_bytes()).unwrap();
        let n = c.read(&mut buf).unwrap();
        assert_eq!(&buf[..n], b"< ok >");
        c.write_all(b"< rawmode >").unwrap();
        let n = c.read(&mut buf).unwrap();
        assert_eq!(&buf[..n], b"< ok >");
        c
    }

    /// The next `< ... >` message the client is sent.
    fn next_msg(r: &mut std::io::BufReader<TcpStream>) -> String {
        let mut msg = Vec::new();
        r.read_until(b'>', &mut msg).unwrap();
        String::from_utf8(msg).unwrap().trim().to_string()
    }

    /// One client's frame reaches the bus and the other client, never its sender; a client that
    /// reads nothing stalls nobody: the others hear every frame, it is let go (told how far it
    /// fell behind when that can still be written); the stop ends the gateway with a client
    /// still connected.
    #[test]
    fn clients_hear_each_other_and_a_slow_one_stalls_nobody() {
        let (addr, stop, server) = serving("gwmany");
        let mut peer = InProcHub::named("gwmany").attach(&AttachOptions::default());
        let mut a = raw_client(addr, "gwmany");
        let b = raw_client(addr, "gwmany");
        // The slow client: in raw mode, reads nothing from here on.
        let slow = raw_client(addr, "gwmany");
        a.write_all(b"< send 123 2 aa bb >").unwrap();
        let got = peer.recv(Duration::from_secs(5)).unwrap();
        assert_eq!(
            got,
            Some(BusEvent::Frame(
                CanFrame::std(0x123, &[0xaa, 0xbb]).unwrap()
            ))
        );
        let mut rb = std::io::BufReader::new(b.try_clone().unwrap());
        let m = next_msg(&mut rb);
        assert!(
            m.starts_with("< frame 123 ") && m.ends_with(" AABB >"),
            "{m}"
        );
        // Far more frames than a client may fall behind, and than the sockets' buffers hold
        // (about 8 MB): b hears each.
        let total = 200_000_u32;
        let reader = thread::spawn(move || {
            (0..total)
                .map(|_| next_msg(&mut rb))
                .filter(|m| m.starts_with("< frame 181 "))
                .count()
        });
        for i in 0..total {
            peer.send(&CanFrame::std(0x181, &i.to_le_bytes()).unwrap())
                .unwrap();
            if i % 256 == 0 {
                thread::sleep(Duration::from_millis(2));
            }
        }
        assert_eq!(reader.join().unwrap(), total as usize);
        // The slow client was let go: its connection ends (EOF, not the read timeout), short
        // of the frames, with the reason when it could still be written.
        let mut rs = std::io::BufReader::new(slow);
        let mut text = String::new();
        std::io::Read::read_to_string(&mut rs, &mut text).unwrap();
        assert!(text.matches("< frame 181 ").count() < total as usize);
        if text.contains("< error ") {
            assert!(
                text.ends_with("frames behind the bus: disconnected >"),
                "{}",
                &text[text.len().saturating_sub(200)..]
            );
        }
        // a never heard its own frame back (its first message is the flood's); the stop ends the
        // gateway with b still connected.
        a.set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        let mut ra = std::io::BufReader::new(a.try_clone().unwrap());
        let first = next_msg(&mut ra);
        assert!(first.starts_with("< frame 181 "), "{first}");
        stop.store(true, Ordering::Relaxed);
        server.join().unwrap().unwrap();
    }

    /// A client that never enters raw mode does not hold its place forever.
    #[test]
    fn a_silent_client_is_told_and_let_go() {
        let (addr, stop, server) = serving("gwsilent");
        let mut c = TcpStream::connect(addr).unwrap();
        c.set_read_timeout(Some(HANDSHAKE_TIMEOUT * 2)).unwrap();
        let mut text = String::new();
        c.read_to_string(&mut text).unwrap();
        assert_eq!(text, "< hi >< error no rawmode within 10 s: disconnected >");
        stop.store(true, Ordering::Relaxed);
        server.join().unwrap().unwrap();
    }
}
