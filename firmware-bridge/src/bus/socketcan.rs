//! `socketcan:IFACE`: a Linux SocketCAN raw socket (`can0` on the machine, `vcan0` for rehearsal).
//!
//! Error frames are enabled and reported as [`BusEvent::Error`] with the decoded controller state
//! (bus-off, error-passive, ...). On a kernel without CAN the open fails with
//! [`BusErrorKind::Unsupported`] and a message naming the cause. The socket's receive buffer is
//! sized for [`AttachOptions::queue_len`] frames, so a burst (a babbling node, the controller
//! descheduled for 100 ms) waits in the kernel instead of being dropped there.

use std::{io, os::fd::AsRawFd as _, time::Duration};

use embedded_can::Frame as _;
use socketcan::{CanSocket, Socket, SocketOptions};

use super::{AttachOptions, Bus, BusError, BusErrorKind, BusEvent, BusStats};
use crate::frame::{CanFrame, FrameKind};

/// Receive-buffer bytes asked per frame of [`AttachOptions::queue_len`]: the kernel accounts a
/// CAN frame's whole socket buffer (its truesize, several hundred bytes), not its 16 bytes.
const RCVBUF_BYTES_PER_FRAME: usize = 1024;

/// An open SocketCAN raw socket.
pub struct SocketCanBus {
    url: String,
    socket: CanSocket,
    nonblocking: bool,
    timeout: Option<Duration>,
    stats: BusStats,
}

/// Explain an `open` failure in operator words.
fn open_error(iface: &str, url: &str, e: &io::Error) -> BusError {
    match e.raw_os_error() {
        // The kernel has no CAN protocol family (no can.ko / CONFIG_CAN).
        Some(libc::EAFNOSUPPORT) => BusError::new(
            BusErrorKind::Unsupported,
            url,
            format!(
                "this kernel has no SocketCAN (socket(AF_CAN) failed: {e}); \
                 use --bus virtual:NAME for the shared-memory bus, or a kernel with the can and can-raw modules"
            ),
        ),
        Some(libc::ENODEV) => BusError::new(
            BusErrorKind::NotFound,
            url,
            format!(
                "no CAN interface named {iface} ({e}); for a virtual one: \
                 ip link add dev {iface} type vcan && ip link set up {iface}"
            ),
        ),
        Some(libc::EPERM | libc::EACCES) => {
            BusError::new(BusErrorKind::Permission, url, e.to_string())
        }
        _ => BusError::new(BusErrorKind::Io, url, format!("cannot open {iface}: {e}")),
    }
}

impl SocketCanBus {
    /// Open and bind a raw CAN socket on `iface`.
    pub fn open(iface: &str, options: &AttachOptions) -> Result<Self, BusError> {
        let url = format!("socketcan:{iface}");
        let socket = CanSocket::open(iface).map_err(|e| open_error(iface, &url, &e))?;
        let setup = |r: io::Result<()>, what: &str| {
            r.map_err(|e| BusError::new(BusErrorKind::Io, &url, format!("{what}: {e}")))
        };
        setup(socket.set_error_filter_accept_all(), "enable error frames")?;
        setup(
            socket.set_recv_own_msgs(options.recv_own),
            "set recv_own_msgs",
        )?;
        let wanted = options.queue_len.saturating_mul(RCVBUF_BYTES_PER_FRAME);
        match set_receive_buffer(&socket, wanted) {
            Ok(got) if got < wanted => tracing::info!(
                "{url}: receive buffer {} KiB of the {} KiB asked (raise net.core.rmem_max)",
                got / 1024,
                wanted / 1024
            ),
            Ok(_) => {}
            Err(e) => tracing::warn!("{url}: cannot size the receive buffer: {e}"),
        }
        Ok(Self {
            url,
            socket,
            nonblocking: false,
            timeout: None,
            stats: BusStats::default(),
        })
    }

    /// The socket's receive buffer as the kernel reports it, bytes.
    pub fn receive_buffer_bytes(&self) -> io::Result<usize> {
        receive_buffer(&self.socket)
    }

    fn io_error(&self, what: &str, e: &io::Error) -> BusError {
        let kind = match e.raw_os_error() {
            Some(libc::ENOBUFS) => BusErrorKind::TxQueueFull,
            // The interface is down, or the controller bus-off.
            Some(libc::ENETDOWN) => BusErrorKind::BusOff,
            // The interface was removed.
            Some(libc::ENXIO | libc::ENODEV) => BusErrorKind::PeerGone,
            _ => BusErrorKind::Io,
        };
        BusError::new(kind, &self.url, format!("{what}: {e}"))
    }

    fn set_wait(&mut self, timeout: Duration) -> Result<(), BusError> {
        if timeout.is_zero() {
            if !self.nonblocking {
                self.socket
                    .set_nonblocking(true)
                    .map_err(|e| self.io_error("set nonblocking", &e))?;
                self.nonblocking = true;
            }
            return Ok(());
        }
        if self.nonblocking {
            self.socket
                .set_nonblocking(false)
                .map_err(|e| self.io_error("set blocking", &e))?;
            self.nonblocking = false;
        }
        if self.timeout != Some(timeout) {
            self.socket
                .set_read_timeout(timeout)
                .map_err(|e| self.io_error("set read timeout", &e))?;
            self.timeout = Some(timeout);
        }
        Ok(())
    }
}

/// Whether `iface` is a virtual network device (vcan, vxcan: it lives under
/// `/sys/devices/virtual/net/`), i.e. no machine is wired to it directly; `None` when there is no
/// such interface. A virtual interface may still be bridged to hardware with `cangw`, which this
/// cannot see.
pub fn interface_is_virtual(iface: &str) -> Option<bool> {
    if iface.is_empty() || iface.contains('/') || iface.starts_with('.') {
        return None;
    }
    let path = std::fs::canonicalize(std::path::Path::new("/sys/class/net").join(iface)).ok()?;
    Some(path.starts_with("/sys/devices/virtual/net"))
}

/// Convert a frame read from the kernel into ours.
fn from_socketcan(frame: &socketcan::CanFrame) -> Option<CanFrame> {
    match frame {
        socketcan::CanFrame::Data(d) => CanFrame::data(d.id(), d.data()).ok(),
        socketcan::CanFrame::Remote(r) => CanFrame::remote(r.id(), r.dlc()).ok(),
        socketcan::CanFrame::Error(e) => {
            let mut details = [0u8; 8];
            let d = e.data();
            details[..d.len().min(8)].copy_from_slice(&d[..d.len().min(8)]);
            CanFrame::error(e.error_bits(), details).ok()
        }
    }
}

impl Bus for SocketCanBus {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        let out = match frame.kind() {
            FrameKind::Data => socketcan::CanFrame::new(frame.id(), frame.payload()),
            FrameKind::Remote => socketcan::CanFrame::new_remote(frame.id(), frame.dlc()),
            FrameKind::Error => {
                return Err(BusError::new(
                    BusErrorKind::Io,
                    &self.url,
                    "error frames are generated by the controller and cannot be sent",
                ));
            }
        };
        let out =
            out.ok_or_else(|| BusError::new(BusErrorKind::Io, &self.url, "frame rejected"))?;
        self.socket
            .write_frame(&out)
            .map_err(|e| self.io_error("send", &e))?;
        self.stats.sent += 1;
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<BusEvent>, BusError> {
        self.set_wait(timeout)?;
        match self.socket.read_frame() {
            Ok(f) => match from_socketcan(&f) {
                Some(frame) => {
                    self.stats.received += 1;
                    Ok(Some(super::classify(frame)))
                }
                None => Err(BusError::new(
                    BusErrorKind::Io,
                    &self.url,
                    "kernel delivered a frame that is not classic CAN",
                )),
            },
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock
                        | io::ErrorKind::TimedOut
                        | io::ErrorKind::Interrupted
                ) =>
            {
                Ok(None)
            }
            Err(e) => Err(self.io_error("receive", &e)),
        }
    }

    fn stats(&self) -> BusStats {
        self.stats
    }

    fn url(&self) -> &str {
        &self.url
    }
}

/// Ask for a receive buffer of `bytes` (beyond `net.core.rmem_max` where the process may,
/// `SO_RCVBUFFORCE`); returns what the kernel granted.
fn set_receive_buffer(socket: &CanSocket, bytes: usize) -> io::Result<usize> {
    let value = libc::c_int::try_from(bytes).unwrap_or(libc::c_int::MAX);
    let set = |option: libc::c_int| {
        // SAFETY: the descriptor is an open socket owned by `socket`; the option value is a
        // c_int whose size is passed with it.
        unsafe {
            libc::setsockopt(
                socket.as_raw_fd(),
                libc::SOL_SOCKET,
                option,
                std::ptr::from_ref(&value).cast(),
                std::mem::size_of::<libc::c_int>() as libc::socklen_t,
            )
        }
    };
    if set(libc::SO_RCVBUFFORCE) != 0 && set(libc::SO_RCVBUF) != 0 {
        return Err(io::Error::last_os_error());
    }
    receive_buffer(socket)
}

/// `SO_RCVBUF` of `socket`, bytes.
fn receive_buffer(socket: &CanSocket) -> io::Result<usize> {
    let mut value: libc::c_int = 0;
    let mut len = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
    // SAFETY: as in `set_receive_buffer`; `value` and `len` are valid for the call.
    let r = unsafe {
        libc::getsockopt(
            socket.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            std::ptr::from_mut(&mut value).cast(),
            &mut len,
        )
    };
    if r != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(usize::try_from(value).unwrap_or(0))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The interface the SocketCAN tests use, or why they skip. Where `TBM_REQUIRE_SOCKETCAN` is
    /// set (the VM suite, `tests/vm/run`), a missing interface fails the test instead.
    fn test_iface() -> Result<String, String> {
        let iface = std::env::var("TBM_TEST_CAN_IFACE").unwrap_or_else(|_| "vcan0".into());
        match CanSocket::open(&iface) {
            Ok(_) => Ok(iface),
            Err(e) => {
                let why = format!(
                    "SKIPPED socketcan tests: cannot open {iface}: {e} (run them for real: bash tests/vm/run)"
                );
                assert!(
                    std::env::var_os("TBM_REQUIRE_SOCKETCAN").is_none(),
                    "TBM_REQUIRE_SOCKETCAN is set: {why}"
                );
                Err(why)
            }
        }
    }

    /// Say why a test skips where `cargo test` shows it: the harness captures `eprintln!` of a
    /// passing test, not writes to the stderr handle.
    fn skip(why: &str) {
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr().lock(), "{why}");
    }

    /// Run `ip` (busybox or iproute2) on the test interface; only where the suite owns it.
    fn ip_link(iface: &str, state: &str) {
        let status = std::process::Command::new("ip")
            .args(["link", "set", state, "dev", iface])
            .status()
            .expect("run ip");
        assert!(status.success(), "ip link set {state} dev {iface}");
    }

    #[test]
    fn error_frames_on_the_wire_are_reported_decoded() {
        let iface = match test_iface() {
            Ok(i) => i,
            Err(why) => return skip(&why),
        };
        let mut bus = SocketCanBus::open(&iface, &AttachOptions::default()).unwrap();
        // A vcan has no controller to raise error frames; a raw socket may inject one, and the
        // kernel delivers it only to sockets that asked for error frames (as ours did).
        let injector = CanSocket::open(&iface).unwrap();
        let bus_off = socketcan::CanErrorFrame::new_error(0x40, &[0; 8]).unwrap();
        injector
            .write_frame(&socketcan::CanFrame::Error(bus_off))
            .unwrap();
        let passive =
            socketcan::CanErrorFrame::new_error(0x04, &[0, 0x20, 0, 0, 0, 0, 0, 0]).unwrap();
        injector
            .write_frame(&socketcan::CanFrame::Error(passive))
            .unwrap();
        let mut seen = vec![];
        while let Some(ev) = bus.recv(Duration::from_secs(2)).unwrap() {
            if let BusEvent::Error(e, _) = ev {
                seen.push(e);
            }
            if seen.len() == 2 {
                break;
            }
        }
        assert_eq!(
            seen,
            [
                super::super::ControllerError::BusOff,
                super::super::ControllerError::ErrorPassive
            ]
        );
        // Sending an error frame ourselves is refused with a reason, not passed to the kernel.
        let ours = CanFrame::error(0x40, [0; 8]).unwrap();
        assert!(bus.send(&ours).is_err());
    }

    #[test]
    fn an_interface_going_down_is_reported_as_bus_off() {
        let iface = match test_iface() {
            Ok(i) => i,
            Err(why) => return skip(&why),
        };
        if std::env::var_os("TBM_REQUIRE_SOCKETCAN").is_none() {
            return skip(&format!(
                "SKIPPED interface-down test: it takes {iface} down; only the VM suite runs it"
            ));
        }
        let mut bus = SocketCanBus::open(&iface, &AttachOptions::default()).unwrap();
        ip_link(&iface, "down");
        let result = bus.send(&CanFrame::std(0x123, &[1]).unwrap());
        ip_link(&iface, "up");
        let err = result.expect_err("send on a downed interface must fail");
        assert_eq!(err.kind, BusErrorKind::BusOff, "{err}");
        // Once up again, the same socket carries frames.
        let mut peer = SocketCanBus::open(&iface, &AttachOptions::default()).unwrap();
        let f = CanFrame::std(0x124, &[2]).unwrap();
        bus.send(&f).unwrap();
        assert_eq!(
            peer.recv(Duration::from_secs(1)).unwrap(),
            Some(BusEvent::Frame(f))
        );
    }

    /// The receive buffer holds `queue_len` frames: a burst of 1,000 frames sent while the
    /// receiver reads nothing all arrive (the kernel's default buffer holds some 200-300).
    #[test]
    fn a_burst_waits_in_the_socket_instead_of_being_dropped() {
        let iface = match test_iface() {
            Ok(i) => i,
            Err(why) => return skip(&why),
        };
        let options = AttachOptions {
            queue_len: 4096,
            ..AttachOptions::default()
        };
        let mut rx = SocketCanBus::open(&iface, &options).unwrap();
        let granted = rx.receive_buffer_bytes().unwrap();
        // As root (the VM suite) the size is forced past net.core.rmem_max.
        if std::env::var_os("TBM_REQUIRE_SOCKETCAN").is_some() {
            assert!(granted >= 4096 * RCVBUF_BYTES_PER_FRAME, "{granted} bytes");
        }
        let mut tx = SocketCanBus::open(&iface, &AttachOptions::default()).unwrap();
        const BURST: u16 = 1000;
        for k in 0..BURST {
            let f = CanFrame::std(0x300, &k.to_le_bytes()).unwrap();
            loop {
                match tx.send(&f) {
                    Ok(()) => break,
                    Err(e) if e.kind == BusErrorKind::TxQueueFull => {
                        std::thread::sleep(Duration::from_millis(1));
                    }
                    Err(e) => panic!("{e}"),
                }
            }
        }
        for k in 0..BURST {
            let want = CanFrame::std(0x300, &k.to_le_bytes()).unwrap();
            match rx.recv(Duration::from_secs(1)).unwrap() {
                Some(BusEvent::Frame(f)) => assert_eq!(f, want, "frame {k}"),
                other => panic!("frame {k} of the burst: {other:?} ({granted} bytes of buffer)"),
            }
        }
    }

    #[test]
    fn loopback_is_virtual_and_a_missing_interface_is_unknown() {
        assert_eq!(interface_is_virtual("lo"), Some(true));
        assert_eq!(interface_is_virtual("nosuchcan9"), None);
        assert_eq!(interface_is_virtual("../lo"), None);
    }

    #[test]
    fn open_failure_names_the_cause() {
        let err = match SocketCanBus::open("nosuchcan9", &AttachOptions::default()) {
            Err(e) => e,
            Ok(_) => panic!("an interface named nosuchcan9 should not exist"),
        };
        // Without AF_CAN: Unsupported, naming the kernel; with it: NotFound, naming the interface.
        match err.kind {
            BusErrorKind::Unsupported => assert!(err.message.contains("no SocketCAN"), "{err}"),
            BusErrorKind::NotFound => assert!(err.message.contains("nosuchcan9"), "{err}"),
            k => panic!("unexpected kind {k:?}: {err}"),
        }
    }

    #[test]
    fn vcan_round_trip_timeout_and_own_messages() {
        let iface = match test_iface() {
            Ok(i) => i,
            Err(why) => return skip(&why),
        };
        let opts = AttachOptions::default();
        let mut a = SocketCanBus::open(&iface, &opts).unwrap();
        let mut b = SocketCanBus::open(&iface, &opts).unwrap();
        let mut own = SocketCanBus::open(
            &iface,
            &AttachOptions {
                recv_own: true,
                ..opts.clone()
            },
        )
        .unwrap();
        // Receive timeout on an idle bus.
        assert_eq!(b.recv(Duration::from_millis(20)).unwrap(), None);
        let f = CanFrame::std(0x181, &[1, 2, 3]).unwrap();
        a.send(&f).unwrap();
        assert_eq!(
            b.recv(Duration::from_secs(1)).unwrap(),
            Some(BusEvent::Frame(f))
        );
        assert_eq!(
            own.recv(Duration::from_secs(1)).unwrap(),
            Some(BusEvent::Frame(f))
        );
        assert_eq!(
            a.recv(Duration::ZERO).unwrap(),
            None,
            "no own frames without recv_own"
        );
        let g = CanFrame::std(0x182, &[9]).unwrap();
        own.send(&g).unwrap();
        assert_eq!(
            own.recv(Duration::from_secs(1)).unwrap(),
            Some(BusEvent::Frame(g))
        );
    }
}
