//! Heartbeat producer (object 0x1017) and consumer (object 0x1016), CiA 301 §7.2.8.3.2.3.
//!
//! A consumer watches one node. Monitoring begins with the node's first heartbeat; a boot-up
//! message seen after the node was alive is a reboot.

use super::QUEUE_CAPACITY;
use std::collections::VecDeque;
use std::time::Duration;

use super::interval::Interval;
use super::nmt::{NmtState, encode_heartbeat};
use super::node_id::NodeId;
use crate::frame::CanFrame;

/// Default heartbeat producer time of the master.
pub const DEFAULT_HEARTBEAT_PERIOD: Duration = Duration::from_millis(100);
/// Default heartbeat consumer time per watched node (three producer periods).
pub const DEFAULT_HEARTBEAT_TIMEOUT: Duration = Duration::from_millis(300);

/// Sends the master's own heartbeat at absolute deadlines.
#[derive(Debug, Clone)]
pub struct HeartbeatProducer {
    node: NodeId,
    state: NmtState,
    interval: Interval,
}

impl HeartbeatProducer {
    /// A stopped producer for `node` reporting `state`; a zero period never sends.
    pub fn new(node: NodeId, period: Duration, state: NmtState) -> Self {
        Self {
            node,
            state,
            interval: Interval::new(period),
        }
    }

    /// Start: the first heartbeat is due at `now`.
    pub fn start(&mut self, now: Duration) {
        self.interval.start(now);
    }

    /// Stop sending.
    pub fn stop(&mut self) {
        self.interval.stop();
    }

    /// The state reported from the next heartbeat on.
    pub fn set_state(&mut self, state: NmtState) {
        self.state = state;
    }

    /// When the next heartbeat is due.
    pub fn poll_timeout(&self) -> Option<Duration> {
        self.interval.poll_timeout()
    }

    /// The heartbeat due at `now`, if one is.
    pub fn handle_timeout(&mut self, now: Duration) -> Option<CanFrame> {
        self.interval.tick(now)?;
        Some(encode_heartbeat(self.node, self.state))
    }
}

/// What a heartbeat consumer saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeartbeatEvent {
    /// A boot-up message from a node that was not being monitored.
    BootUp {
        /// The node.
        node: NodeId,
    },
    /// The first heartbeat: monitoring begins.
    Started {
        /// The node.
        node: NodeId,
        /// The state it reported.
        state: NmtState,
    },
    /// The node reported a different NMT state.
    StateChanged {
        /// The node.
        node: NodeId,
        /// The state before.
        from: NmtState,
        /// The state now.
        to: NmtState,
    },
    /// No heartbeat within the consumer time (CiA 301 "heartbeat event").
    Lost {
        /// The node.
        node: NodeId,
        /// The state it reported last.
        last_state: NmtState,
        /// When its last heartbeat arrived.
        last_seen: Duration,
    },
    /// A heartbeat from a node that was lost.
    Recovered {
        /// The node.
        node: NodeId,
        /// The state it reports.
        state: NmtState,
    },
    /// A boot-up message from a node that was alive or lost: it has reset. Monitoring begins
    /// again with its next heartbeat.
    Rebooted {
        /// The node.
        node: NodeId,
    },
}

/// Where a consumer stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Liveness {
    /// Not monitored yet (no heartbeat since start or since boot-up).
    Waiting,
    /// Heartbeats arrive in time.
    Alive,
    /// The last heartbeat is older than the consumer time.
    Lost,
}

/// Watches one node's heartbeat with its own consumer time.
#[derive(Debug, Clone)]
pub struct HeartbeatConsumer {
    node: NodeId,
    timeout: Duration,
    liveness: Liveness,
    state: Option<NmtState>,
    last_seen: Duration,
    /// When any message of the node (heartbeat or boot-up) last arrived.
    heard_at: Option<Duration>,
    events: VecDeque<HeartbeatEvent>,
}

impl HeartbeatConsumer {
    /// A consumer for `node`; a zero `timeout` tracks states but never reports a loss.
    pub fn new(node: NodeId, timeout: Duration) -> Self {
        Self {
            node,
            timeout,
            liveness: Liveness::Waiting,
            state: None,
            last_seen: Duration::ZERO,
            heard_at: None,
            events: VecDeque::with_capacity(QUEUE_CAPACITY),
        }
    }

    /// The watched node.
    pub fn node(&self) -> NodeId {
        self.node
    }

    /// The consumer time.
    pub fn timeout(&self) -> Duration {
        self.timeout
    }

    /// The NMT state last reported (boot-up included), `None` before any message.
    pub fn state(&self) -> Option<NmtState> {
        self.state
    }

    /// Waiting, alive or lost.
    pub fn liveness(&self) -> Liveness {
        self.liveness
    }

    /// When the node's last heartbeat or boot-up arrived; `None` before the first.
    pub fn heard_at(&self) -> Option<Duration> {
        self.heard_at
    }

    /// Feed a heartbeat or boot-up of this node, received at `now`.
    pub fn handle_heartbeat(&mut self, state: NmtState, now: Duration) {
        let node = self.node;
        let before = self.state;
        self.state = Some(state);
        self.heard_at = Some(now);
        if state == NmtState::BootUp {
            let event = match self.liveness {
                Liveness::Waiting => HeartbeatEvent::BootUp { node },
                Liveness::Alive | Liveness::Lost => HeartbeatEvent::Rebooted { node },
            };
            self.liveness = Liveness::Waiting;
            self.events.push_back(event);
            return;
        }
        self.last_seen = now;
        match (self.liveness, before) {
            (Liveness::Waiting, _) => {
                self.events
                    .push_back(HeartbeatEvent::Started { node, state });
            }
            (Liveness::Lost, _) => {
                self.events
                    .push_back(HeartbeatEvent::Recovered { node, state });
            }
            (Liveness::Alive, Some(from)) if from != state => {
                self.events.push_back(HeartbeatEvent::StateChanged {
                    node,
                    from,
                    to: state,
                });
            }
            (Liveness::Alive, _) => {}
        }
        self.liveness = Liveness::Alive;
    }

    /// When the current heartbeat expires (only while alive).
    pub fn poll_timeout(&self) -> Option<Duration> {
        match self.liveness {
            Liveness::Alive if !self.timeout.is_zero() => self.last_seen.checked_add(self.timeout),
            _ => None,
        }
    }

    /// Check the deadline at `now`: past it, the node is lost (reported once).
    pub fn handle_timeout(&mut self, now: Duration) {
        if let Some(deadline) = self.poll_timeout()
            && now >= deadline
        {
            self.liveness = Liveness::Lost;
            self.events.push_back(HeartbeatEvent::Lost {
                node: self.node,
                last_state: self.state.unwrap_or(NmtState::PreOperational),
                last_seen: self.last_seen,
            });
        }
    }

    /// The next event.
    #[must_use]
    pub fn poll_event(&mut self) -> Option<HeartbeatEvent> {
        self.events.pop_front()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    fn drain(c: &mut HeartbeatConsumer) -> Vec<HeartbeatEvent> {
        std::iter::from_fn(|| c.poll_event()).collect()
    }

    #[test]
    fn producer_sends_at_its_period() {
        let n = NodeId::new(127).unwrap();
        let mut p = HeartbeatProducer::new(n, DEFAULT_HEARTBEAT_PERIOD, NmtState::Operational);
        assert_eq!(p.handle_timeout(Duration::ZERO), None);
        p.start(Duration::ZERO);
        assert_eq!(
            p.handle_timeout(Duration::ZERO).map(|f| f.to_string()),
            Some("77F#05".into())
        );
        assert_eq!(p.poll_timeout(), Some(100 * MS));
        assert_eq!(p.handle_timeout(99 * MS), None);
        assert!(p.handle_timeout(100 * MS).is_some());
    }

    /// The consumer in lock-step with a manual clock advanced by one 20 ms SYNC period.
    #[test]
    fn consumer_lock_step() {
        let node = NodeId::new(1).unwrap();
        let mut c = HeartbeatConsumer::new(node, DEFAULT_HEARTBEAT_TIMEOUT);
        let mut now = Duration::ZERO;
        let step = 20 * MS;
        // No monitoring before the first heartbeat, however long we wait.
        for _ in 0..50 {
            now += step;
            c.handle_timeout(now);
        }
        assert_eq!(c.poll_timeout(), None);
        assert!(drain(&mut c).is_empty());
        // Boot-up: not yet monitored.
        c.handle_heartbeat(NmtState::BootUp, now);
        assert_eq!(drain(&mut c), [HeartbeatEvent::BootUp { node }]);
        assert_eq!(c.liveness(), Liveness::Waiting);
        // First heartbeat at t0: monitoring begins.
        let t0 = now;
        c.handle_heartbeat(NmtState::PreOperational, t0);
        assert_eq!(
            drain(&mut c),
            [HeartbeatEvent::Started {
                node,
                state: NmtState::PreOperational
            }]
        );
        assert_eq!(c.poll_timeout(), Some(t0 + 300 * MS));
        // Heartbeats every 100 ms keep it alive; one says operational.
        for k in 1..=3u32 {
            now = t0 + 100 * MS * k;
            c.handle_timeout(now);
            c.handle_heartbeat(NmtState::Operational, now);
        }
        assert_eq!(
            drain(&mut c),
            [HeartbeatEvent::StateChanged {
                node,
                from: NmtState::PreOperational,
                to: NmtState::Operational
            }]
        );
        let last = now;
        // Silence: alive up to 280 ms after, lost exactly at 300 ms, reported once.
        for _ in 0..14 {
            now += step;
            c.handle_timeout(now);
        }
        assert_eq!(now, last + 280 * MS);
        assert!(drain(&mut c).is_empty());
        now += step;
        c.handle_timeout(now);
        assert_eq!(
            drain(&mut c),
            [HeartbeatEvent::Lost {
                node,
                last_state: NmtState::Operational,
                last_seen: last
            }]
        );
        now += step;
        c.handle_timeout(now);
        assert!(drain(&mut c).is_empty());
        assert_eq!(c.liveness(), Liveness::Lost);
        // It comes back.
        c.handle_heartbeat(NmtState::Operational, now);
        assert_eq!(
            drain(&mut c),
            [HeartbeatEvent::Recovered {
                node,
                state: NmtState::Operational
            }]
        );
        // And reboots: boot-up after being alive.
        now += step;
        c.handle_heartbeat(NmtState::BootUp, now);
        assert_eq!(drain(&mut c), [HeartbeatEvent::Rebooted { node }]);
        assert_eq!(c.state(), Some(NmtState::BootUp));
        assert_eq!(c.poll_timeout(), None);
    }

    #[test]
    fn heard_at_follows_every_message_and_survives_a_loss() {
        let node = NodeId::new(3).unwrap();
        let mut c = HeartbeatConsumer::new(node, 100 * MS);
        assert_eq!(c.heard_at(), None);
        c.handle_heartbeat(NmtState::BootUp, 10 * MS);
        assert_eq!(c.heard_at(), Some(10 * MS));
        c.handle_heartbeat(NmtState::Operational, 40 * MS);
        assert_eq!(c.heard_at(), Some(40 * MS));
        c.handle_timeout(500 * MS);
        assert_eq!(c.liveness(), Liveness::Lost);
        // The age of a lost node keeps growing from its last message.
        assert_eq!(c.heard_at(), Some(40 * MS));
    }

    #[test]
    fn zero_timeout_never_loses() {
        let node = NodeId::new(5).unwrap();
        let mut c = HeartbeatConsumer::new(node, Duration::ZERO);
        c.handle_heartbeat(NmtState::Operational, Duration::ZERO);
        c.handle_timeout(Duration::from_secs(100));
        assert_eq!(c.liveness(), Liveness::Alive);
    }
}
