//! `virtual:NAME`: a CAN bus in shared memory on iceoryx2, for machines without vcan.
//!
//! Each attached endpoint is an iceoryx2 node with one publisher and one subscriber on the service
//! `tbm/can/NAME` (payload: Linux' 16-byte `can_frame` plus a per-sender sequence number and send
//! time), and a notifier/listener pair on `tbm/can/NAME/wake` so that a receiver sleeps instead of
//! polling. Semantics, the same as SocketCAN's:
//! - every frame reaches every other endpoint; one sender's frames arrive in send order, and frames
//!   of several senders that are waiting together are delivered in send-time order;
//! - an endpoint gets its own frames only with `recv_own` (`CAN_RAW_RECV_OWN_MSGS`);
//! - a full receive queue drops the oldest frame (iceoryx2 "safe overflow"); the gap is counted
//!   from the sequence numbers and reported as [`BusEvent::Overflow`]; a sender never blocks
//!   (frames lost before the first one received from a sender cannot be counted);
//! - a process killed with SIGKILL leaves stale iceoryx2 resources: every attach removes those of
//!   dead nodes first, so nothing stops the next process.
//!
//! iceoryx2 keeps its files under the IPC root ([`AttachOptions::ipc_root`], else
//! [`ipc_root::resolve`]: `$TBM_IPC_ROOT` or the per-user default), which tests point at a
//! private folder. Its log goes through `tracing` (target `iceoryx2_bb_loggers`), which `tbm`
//! keeps off the operator's terminal.

use std::{
    collections::HashMap,
    time::{Duration, Instant, SystemTime, UNIX_EPOCH},
};

use iceoryx2::{
    node::NodeState,
    port::{listener::Listener, notifier::Notifier, publisher::Publisher, subscriber::Subscriber},
    prelude::*,
};

use super::{AttachOptions, Bus, BusError, BusErrorKind, BusEvent, BusStats, queue::RecvQueue};
use crate::frame::{CanFrame, RawFrame};

/// Most endpoints on one virtual bus.
pub const MAX_ENDPOINTS: usize = 16;
/// Largest receive queue an endpoint may ask for (frames).
pub const MAX_QUEUE_LEN: usize = 65536;
/// Environment variable naming the folder iceoryx2 keeps its files in ([`super::ipc_root`]).
pub use super::ipc_root::IPC_ROOT_ENV;
use super::ipc_root::{self, IpcRootError};

/// One frame in shared memory: Linux' `can_frame` layout plus ordering data.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("tbm::ShmCanFrame")]
struct ShmFrame {
    can_id: u32,
    len: u8,
    pad: [u8; 3],
    data: [u8; 8],
    /// Per-sender sequence number, from 1.
    seq: u64,
    /// CLOCK_REALTIME at send, ns (orders frames of several senders).
    sent_ns: u64,
}

/// The iceoryx2 configuration of this project's processes: the IPC root `root` (`None`: the one
/// in force, [`ipc_root::resolve`]), created or checked first ([`ipc_root::ensure`]: it must
/// belong to this user alone).
pub fn ipc_config(root: Option<&std::path::Path>) -> Result<Config, IpcRootError> {
    let root = ipc_root::resolve(root);
    ipc_root::ensure(&root)?;
    let mut text = root.to_string_lossy().into_owned();
    if !text.ends_with('/') {
        text.push('/');
    }
    let path = Path::new(text.as_bytes()).map_err(|e| IpcRootError::Io {
        path: root.clone(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidInput, format!("{e:?}")),
    })?;
    let mut config = Config::default();
    config.global.set_root_path(&path);
    Ok(config)
}

/// Remove what dead iceoryx2 nodes (e.g. processes killed with SIGKILL) left behind. Returns how
/// many dead nodes were cleaned.
pub fn cleanup_dead_nodes(config: &Config) -> usize {
    let mut cleaned = 0;
    let _ = Node::<ipc_threadsafe::Service>::list(config, |state| {
        if let NodeState::Dead(view) = state
            && view.try_remove_stale_resources().is_ok()
        {
            cleaned += 1;
        }
        CallbackProgression::Continue
    });
    if cleaned > 0 {
        // Routine after a killed run (the crash tests kill on purpose): said as what it is.
        tracing::info!(
            "tidied the shared memory left by {cleaned} earlier process(es) that ended without closing it"
        );
    }
    cleaned
}

/// An endpoint on a `virtual:NAME` bus.
pub struct ShmBus {
    url: String,
    recv_own: bool,
    publisher: Publisher<ipc_threadsafe::Service, ShmFrame, ()>,
    subscriber: Subscriber<ipc_threadsafe::Service, ShmFrame, ()>,
    notifier: Notifier<ipc_threadsafe::Service>,
    listener: Listener<ipc_threadsafe::Service>,
    own_id: u128,
    seq: u64,
    /// Last sequence number seen per sender, to count frames lost in shared memory.
    last_seq: HashMap<u128, u64>,
    batch: Vec<ShmFrame>,
    queue: RecvQueue,
    stats: BusStats,
    spin: Duration,
    // Dropped last: the ports above belong to this node.
    _node: Node<ipc_threadsafe::Service>,
}

fn shm_err(url: &str, kind: BusErrorKind, what: &str, e: impl std::fmt::Debug) -> BusError {
    BusError::new(kind, url, format!("{what}: {e:?}"))
}

impl ShmBus {
    /// Attach to the virtual bus `name`, creating it when this is the first endpoint.
    pub fn attach(name: &str, options: &AttachOptions) -> Result<Self, BusError> {
        let url = format!("virtual:{name}");
        let io = BusErrorKind::Io;
        let config = ipc_config(options.ipc_root.as_deref())
            .map_err(|e| BusError::new(io, &url, e.to_string()))?;
        cleanup_dead_nodes(&config);

        let node_name =
            NodeName::new(&options.node_name).map_err(|e| shm_err(&url, io, "bad node name", e))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc_threadsafe::Service>()
            .map_err(|e| shm_err(&url, io, "cannot create iceoryx2 node", e))?;

        let frames_name: ServiceName = format!("tbm/can/{name}")
            .as_str()
            .try_into()
            .map_err(|e| shm_err(&url, BusErrorKind::NotFound, "bad service name", e))?;
        let wake_name: ServiceName = format!("tbm/can/{name}/wake")
            .as_str()
            .try_into()
            .map_err(|e| shm_err(&url, BusErrorKind::NotFound, "bad service name", e))?;

        let frames = node
            .service_builder(&frames_name)
            .publish_subscribe::<ShmFrame>()
            .max_publishers(MAX_ENDPOINTS)
            .max_subscribers(MAX_ENDPOINTS)
            .max_nodes(MAX_ENDPOINTS)
            .subscriber_max_buffer_size(MAX_QUEUE_LEN)
            .subscriber_max_borrowed_samples(1)
            .history_size(0)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| shm_err(&url, io, "cannot open the bus service", e))?;
        let wake = node
            .service_builder(&wake_name)
            .event()
            .max_listeners(MAX_ENDPOINTS)
            .max_notifiers(MAX_ENDPOINTS)
            .max_nodes(MAX_ENDPOINTS)
            .open_or_create()
            .map_err(|e| shm_err(&url, io, "cannot open the wake-up service", e))?;

        let queue_len = options.queue_len.clamp(1, MAX_QUEUE_LEN);
        let publisher = frames
            .publisher_builder()
            .create()
            .map_err(|e| shm_err(&url, io, "cannot attach (too many endpoints?)", e))?;
        let subscriber = frames
            .subscriber_builder()
            .buffer_size(queue_len)
            .create()
            .map_err(|e| shm_err(&url, io, "cannot attach (too many endpoints?)", e))?;
        let notifier = wake
            .notifier_builder()
            .create()
            .map_err(|e| shm_err(&url, io, "cannot create notifier", e))?;
        let listener = wake
            .listener_builder()
            .create()
            .map_err(|e| shm_err(&url, io, "cannot create listener", e))?;
        let own_id = publisher.id().value();
        Ok(Self {
            url,
            recv_own: options.recv_own,
            publisher,
            subscriber,
            notifier,
            listener,
            own_id,
            seq: 0,
            last_seq: HashMap::with_capacity(MAX_ENDPOINTS),
            batch: Vec::with_capacity(queue_len),
            queue: RecvQueue::new(queue_len),
            stats: BusStats::default(),
            spin: options.spin,
            _node: node,
        })
    }

    /// Move everything waiting in shared memory into the local queue, in send order.
    fn drain(&mut self) -> Result<(), BusError> {
        self.batch.clear();
        loop {
            let sample = self
                .subscriber
                .receive()
                .map_err(|e| shm_err(&self.url, BusErrorKind::PeerGone, "receive failed", e))?;
            let Some(sample) = sample else { break };
            let origin = sample.origin().value();
            let f = *sample.payload();
            drop(sample);
            let last = self.last_seq.entry(origin).or_insert(0);
            if *last != 0 && f.seq > *last + 1 {
                self.queue.note_dropped(f.seq - *last - 1);
            }
            *last = f.seq;
            if origin == self.own_id && !self.recv_own {
                continue;
            }
            self.batch.push(f);
            if self.batch.len() == self.batch.capacity() {
                break;
            }
        }
        // Stable: one sender's frames keep their order; several senders' are merged by send time.
        self.batch.sort_by_key(|f| f.sent_ns);
        for f in self.batch.drain(..) {
            let raw = RawFrame {
                can_id: f.can_id,
                len: f.len,
                pad: [0; 3],
                data: f.data,
            };
            match CanFrame::from_raw(&raw) {
                Ok(frame) => self.queue.push(frame),
                Err(e) => {
                    tracing::warn!(url = %self.url, error = %e, "malformed frame in shared memory dropped")
                }
            }
        }
        Ok(())
    }

    fn pop(&mut self) -> Option<BusEvent> {
        let ev = self.queue.pop()?;
        self.stats.dropped = self.queue.dropped_total;
        if !matches!(ev, BusEvent::Overflow { .. }) {
            self.stats.received += 1;
        }
        Some(ev)
    }
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

impl Bus for ShmBus {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        let raw = frame.to_raw();
        self.seq += 1;
        let payload = ShmFrame {
            can_id: raw.can_id,
            len: raw.len,
            pad: [0; 3],
            data: raw.data,
            seq: self.seq,
            sent_ns: now_ns(),
        };
        self.publisher
            .send_copy(payload)
            .map_err(|e| shm_err(&self.url, BusErrorKind::Io, "send failed", e))?;
        self.notifier
            .notify()
            .map_err(|e| shm_err(&self.url, BusErrorKind::Io, "wake-up failed", e))?;
        self.stats.sent += 1;
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<BusEvent>, BusError> {
        if let Some(ev) = self.pop() {
            return Ok(Some(ev));
        }
        let deadline = Instant::now().checked_add(timeout);
        loop {
            self.drain()?;
            if let Some(ev) = self.pop() {
                return Ok(Some(ev));
            }
            let left = deadline
                .map(|d| d.saturating_duration_since(Instant::now()))
                .unwrap_or(Duration::from_secs(3600));
            if left.is_zero() {
                return Ok(None);
            }
            // Optionally poll for a while before sleeping: a sleeping receiver is woken by the
            // scheduler, which on a virtual machine can take milliseconds now and then.
            if !self.spin.is_zero() {
                let until = Instant::now() + self.spin.min(left);
                while Instant::now() < until {
                    if self.subscriber.has_samples().unwrap_or(true) {
                        break;
                    }
                    std::hint::spin_loop();
                }
                if self.subscriber.has_samples().unwrap_or(true) {
                    continue;
                }
            }
            self.listener
                .timed_wait(|_| {}, left)
                .map_err(|e| shm_err(&self.url, BusErrorKind::Io, "wait failed", e))?;
        }
    }

    fn stats(&self) -> BusStats {
        self.stats
    }

    fn url(&self) -> &str {
        &self.url
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Attach options in this test binary's private IPC root (no test touches the environment).
    fn private(node_name: &str) -> AttachOptions {
        AttachOptions {
            node_name: node_name.into(),
            ipc_root: Some(
                std::env::temp_dir().join(format!("tbm-ipc-unit-{}", std::process::id())),
            ),
            ..Default::default()
        }
    }

    fn f(id: u16, b: u8) -> CanFrame {
        CanFrame::std(id, &[b]).unwrap()
    }

    #[test]
    fn two_endpoints_exchange_frames_in_order() {
        let opts = |n: &str, own| AttachOptions {
            recv_own: own,
            queue_len: 256,
            ..private(n)
        };
        let mut a = ShmBus::attach("unit1", &opts("a", false)).unwrap();
        let mut b = ShmBus::attach("unit1", &opts("b", true)).unwrap();
        for i in 0..100 {
            a.send(&f(0x181, i)).unwrap();
        }
        b.send(&f(0x80, 0)).unwrap();
        for i in 0..100 {
            assert_eq!(
                b.recv(Duration::from_secs(5)).unwrap(),
                Some(BusEvent::Frame(f(0x181, i)))
            );
        }
        assert_eq!(
            b.recv(Duration::from_secs(5)).unwrap(),
            Some(BusEvent::Frame(f(0x80, 0)))
        );
        assert_eq!(
            a.recv(Duration::from_secs(5)).unwrap(),
            Some(BusEvent::Frame(f(0x80, 0)))
        );
        assert_eq!(
            a.recv(Duration::ZERO).unwrap(),
            None,
            "no own frames without recv_own"
        );
    }

    #[test]
    fn full_queue_drops_oldest_and_counts() {
        let mut a = ShmBus::attach("unit2", &private("fast")).unwrap();
        let mut b = ShmBus::attach(
            "unit2",
            &AttachOptions {
                queue_len: 8,
                ..private("slow")
            },
        )
        .unwrap();
        // The first frame from a sender is the baseline of its sequence numbers.
        a.send(&f(0x100, 255)).unwrap();
        assert_eq!(
            b.recv(Duration::from_secs(5)).unwrap(),
            Some(BusEvent::Frame(f(0x100, 255)))
        );
        for i in 0..50 {
            a.send(&f(0x100, i)).unwrap();
        }
        assert_eq!(
            b.recv(Duration::from_secs(5)).unwrap(),
            Some(BusEvent::Overflow { dropped: 42 })
        );
        for i in 42..50 {
            assert_eq!(
                b.recv(Duration::ZERO).unwrap(),
                Some(BusEvent::Frame(f(0x100, i)))
            );
        }
        assert_eq!(b.stats().dropped, 42);
    }
}
