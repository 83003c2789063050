//! An in-process bus: endpoints in threads of one process, for unit tests and an embedded plant.
//!
//! Same semantics as the other transports: every frame reaches every other endpoint in send order
//! (a single lock orders all senders), own frames only on request, a full queue drops the oldest.

use std::{
    collections::HashMap,
    sync::{Arc, Condvar, Mutex, OnceLock, Weak},
    time::{Duration, Instant},
};

use super::{AttachOptions, Bus, BusError, BusErrorKind, BusEvent, BusStats, queue::RecvQueue};
use crate::frame::CanFrame;

struct Inbox {
    queue: Mutex<RecvQueue>,
    ready: Condvar,
}

struct Member {
    id: u64,
    recv_own: bool,
    inbox: Weak<Inbox>,
}

#[derive(Default)]
struct HubState {
    next_id: u64,
    members: Vec<Member>,
}

/// A bus inside one process. Cloning gives another handle to the same bus.
#[derive(Clone, Default)]
pub struct InProcHub {
    name: String,
    state: Arc<Mutex<HubState>>,
}

fn registry() -> &'static Mutex<HashMap<String, InProcHub>> {
    static REGISTRY: OnceLock<Mutex<HashMap<String, InProcHub>>> = OnceLock::new();
    REGISTRY.get_or_init(Default::default)
}

impl InProcHub {
    /// A new, unnamed bus (not reachable by URL).
    pub fn new() -> Self {
        Self {
            name: "anonymous".into(),
            state: Arc::default(),
        }
    }

    /// The process-wide bus of this name (`inproc:NAME`), created on first use.
    pub fn named(name: &str) -> Self {
        let mut reg = registry().lock().unwrap_or_else(|e| e.into_inner());
        reg.entry(name.to_string())
            .or_insert_with(|| Self {
                name: name.to_string(),
                state: Arc::default(),
            })
            .clone()
    }

    /// Attach a new endpoint.
    pub fn attach(&self, options: &AttachOptions) -> InProcBus {
        let inbox = Arc::new(Inbox {
            queue: Mutex::new(RecvQueue::new(options.queue_len)),
            ready: Condvar::new(),
        });
        let mut st = self.state.lock().unwrap_or_else(|e| e.into_inner());
        st.next_id += 1;
        let id = st.next_id;
        st.members.retain(|m| m.inbox.strong_count() > 0);
        st.members.push(Member {
            id,
            recv_own: options.recv_own,
            inbox: Arc::downgrade(&inbox),
        });
        InProcBus {
            id,
            url: format!("inproc:{}", self.name),
            hub: self.clone(),
            inbox,
            stats: BusStats::default(),
        }
    }
}

/// One endpoint on an [`InProcHub`].
pub struct InProcBus {
    id: u64,
    url: String,
    hub: InProcHub,
    inbox: Arc<Inbox>,
    stats: BusStats,
}

impl Bus for InProcBus {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        let st = self.hub.state.lock().map_err(|_| {
            BusError::new(BusErrorKind::PeerGone, &self.url, "in-process bus poisoned")
        })?;
        for m in &st.members {
            if m.id == self.id && !m.recv_own {
                continue;
            }
            if let Some(inbox) = m.inbox.upgrade() {
                let mut q = inbox.queue.lock().unwrap_or_else(|e| e.into_inner());
                q.push(*frame);
                inbox.ready.notify_one();
            }
        }
        self.stats.sent += 1;
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<BusEvent>, BusError> {
        let deadline = Instant::now().checked_add(timeout);
        let mut q = self.inbox.queue.lock().unwrap_or_else(|e| e.into_inner());
        loop {
            if let Some(ev) = q.pop() {
                self.stats.dropped = q.dropped_total;
                if matches!(ev, BusEvent::Frame(_) | BusEvent::Error(..)) {
                    self.stats.received += 1;
                }
                return Ok(Some(ev));
            }
            let left = match deadline {
                Some(d) => d.saturating_duration_since(Instant::now()),
                None => Duration::from_secs(3600),
            };
            if left.is_zero() {
                return Ok(None);
            }
            q = self
                .inbox
                .ready
                .wait_timeout(q, left)
                .map(|(g, _)| g)
                .unwrap_or_else(|e| e.into_inner().0);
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

    fn f(id: u16, b: u8) -> CanFrame {
        CanFrame::std(id, &[b]).unwrap()
    }

    #[test]
    fn others_receive_in_order_own_only_on_request() {
        let hub = InProcHub::new();
        let mut a = hub.attach(&AttachOptions::default());
        let mut b = hub.attach(&AttachOptions::default());
        let mut own = hub.attach(&AttachOptions {
            recv_own: true,
            ..Default::default()
        });
        for i in 0..10 {
            a.send(&f(0x181, i)).unwrap();
        }
        own.send(&f(0x182, 99)).unwrap();
        for i in 0..10 {
            assert_eq!(
                b.recv(Duration::ZERO).unwrap(),
                Some(BusEvent::Frame(f(0x181, i)))
            );
        }
        assert_eq!(
            b.recv(Duration::ZERO).unwrap(),
            Some(BusEvent::Frame(f(0x182, 99)))
        );
        assert_eq!(
            a.recv(Duration::ZERO).unwrap(),
            Some(BusEvent::Frame(f(0x182, 99)))
        );
        assert_eq!(
            a.recv(Duration::ZERO).unwrap(),
            None,
            "a must not get its own frames"
        );
        for i in 0..10 {
            assert_eq!(
                own.recv(Duration::ZERO).unwrap(),
                Some(BusEvent::Frame(f(0x181, i)))
            );
        }
        assert_eq!(
            own.recv(Duration::ZERO).unwrap(),
            Some(BusEvent::Frame(f(0x182, 99)))
        );
    }

    #[test]
    fn slow_receiver_never_blocks_sender() {
        let hub = InProcHub::new();
        let mut a = hub.attach(&AttachOptions::default());
        let mut b = hub.attach(&AttachOptions {
            queue_len: 4,
            ..Default::default()
        });
        for i in 0..100 {
            a.send(&f(0x100, i)).unwrap();
        }
        assert_eq!(
            b.recv(Duration::ZERO).unwrap(),
            Some(BusEvent::Overflow { dropped: 96 })
        );
        assert_eq!(
            b.recv(Duration::ZERO).unwrap(),
            Some(BusEvent::Frame(f(0x100, 96)))
        );
        assert_eq!(b.stats().dropped, 96);
    }

    #[test]
    fn recv_waits_for_another_thread() {
        let hub = InProcHub::named("recv-wait-test");
        let mut b = hub.attach(&AttachOptions::default());
        let h = std::thread::spawn(move || {
            let mut a = InProcHub::named("recv-wait-test").attach(&AttachOptions::default());
            a.send(&f(0x700, 5)).unwrap();
        });
        let ev = b.recv(Duration::from_secs(10)).unwrap();
        h.join().unwrap();
        assert_eq!(ev, Some(BusEvent::Frame(f(0x700, 5))));
    }
}
