//! [`NodeStartupLink`]: one node on a [`Master`] and its start-up sequence, with the master's
//! events routed to it, its SDO accesses submitted and tracked, and the start-up run again
//! after a reboot. The sensor and the instrument need only that. [`DriveLink`] is a drive: the
//! same start-up link, then its CiA 402 drive client on top. Glue only; the controller still
//! decides the goal and packs the RPDO.

use std::time::Duration;

use super::drive::{DEFAULT_TRANSITION_TIMEOUT, DriveClient};
use super::startup::{
    Startup, StartupStatus, StartupStep, identity_steps, producer_heartbeat_step, startup_steps,
};
use crate::busmap::{BusMap, Direction, NodeRole};
use crate::canopen::heartbeat::HeartbeatEvent;
use crate::canopen::sdo::{SdoEvent, SdoOp, TransferId};
use crate::canopen::{Master, MasterEvent, NodeId};

/// Where a value sits: a PDO's COB-ID and the position in its mapping.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PdoSlot {
    /// COB-ID.
    pub cob_id: u16,
    /// Position in the mapping.
    pub position: usize,
}

/// A drive on the bus, seen by the master.
#[derive(Debug, Clone)]
pub struct DriveLink {
    /// The node, its start-up and every SDO access in flight (the start-up's and the client's).
    base: NodeStartupLink,
    statusword: PdoSlot,
    mode_display: Option<PdoSlot>,
    controlword: Option<PdoSlot>,
    client: DriveClient,
}

impl DriveLink {
    /// A link for `node` whose statusword arrives at `statusword`.
    pub fn new(node: NodeId, statusword: PdoSlot, startup: Startup, client: DriveClient) -> Self {
        Self {
            base: NodeStartupLink::new(node, startup),
            statusword,
            mode_display: None,
            controlword: None,
            client,
        }
    }

    /// The link of the drive in the role `role` (its section `<name>` in the bus map): its
    /// start-up from `[node.drive]`, its statusword from the TPDO signal `<name>_statusword`,
    /// its mode display (if mapped) from `<name>_mode_display`, its controlword slot from the
    /// RPDO signal `<name>_controlword`.
    pub fn from_busmap(map: &BusMap, role: NodeRole) -> Option<Self> {
        let name = role.name();
        let node = map.node(role)?.node_id()?;
        let startup = map.startup_config(role)?;
        let slot = |signal: String, dir: Direction| {
            map.signal(&signal)
                .filter(|r| r.node == node && r.direction == dir)
                .map(|r| PdoSlot {
                    cob_id: r.cob_id,
                    position: r.position,
                })
        };
        let statusword = slot(format!("{name}_statusword"), Direction::Tpdo)?;
        let mut steps = map
            .node(role)?
            .identity
            .as_ref()
            .map(identity_steps)
            .unwrap_or_default();
        steps.extend(startup_steps(&startup));
        let mut link = Self::new(
            node,
            statusword,
            Startup::new(steps),
            DriveClient::new(startup.mode, DEFAULT_TRANSITION_TIMEOUT),
        );
        link.mode_display = slot(format!("{name}_mode_display"), Direction::Tpdo);
        link.controlword = slot(format!("{name}_controlword"), Direction::Rpdo);
        Some(link)
    }

    /// The drive's node.
    pub fn node(&self) -> NodeId {
        self.base.node
    }

    /// Make `checks` (reads only: a commissioning record's) the first steps of every start-up of
    /// this drive, this one and those after a reboot.
    pub fn check_first(&mut self, checks: Vec<StartupStep>) {
        self.base.check_first(checks);
    }

    /// Where the controlword goes in the RPDO, if the map says.
    pub fn controlword_slot(&self) -> Option<PdoSlot> {
        self.controlword
    }

    /// The start-up's status.
    pub fn startup_status(&self) -> &StartupStatus {
        self.base.startup_status()
    }

    /// The drive client.
    pub fn client(&self) -> &DriveClient {
        &self.client
    }

    /// Whether an SDO access of this drive is submitted and not yet answered (lock-step waits for
    /// it so that SDO traffic never races the SYNCs).
    pub fn sdo_in_flight(&self) -> bool {
        self.base.sdo_in_flight()
    }

    /// The drive client, to set goals and take the controlword and events.
    pub fn client_mut(&mut self) -> &mut DriveClient {
        &mut self.client
    }

    /// Feed a master event; returns whether it concerned this drive. A reboot resets the
    /// client and restarts the start-up (the drive lost its settings).
    pub fn handle_event(&mut self, event: &MasterEvent, now: Duration) -> bool {
        match event {
            MasterEvent::Pdo { cob_id, values, .. } => {
                let mut mine = false;
                if *cob_id == self.statusword.cob_id
                    && let Some(v) = values.get(self.statusword.position)
                {
                    self.client.handle_statusword(*v as u16, now);
                    mine = true;
                }
                if let Some(slot) = self.mode_display
                    && *cob_id == slot.cob_id
                    && let Some(v) = values.get(slot.position)
                {
                    self.client.handle_mode_display(*v as i8, now);
                    mine = true;
                }
                mine
            }
            MasterEvent::Heartbeat(HeartbeatEvent::Rebooted { node }) if *node == self.node() => {
                self.client.reset(now);
                self.base.handle_event(event, now)
            }
            // SDO answers: the start-up's first, then the client's.
            _ => {
                let client = &mut self.client;
                self.base
                    .handle_event_then(event, now, |e, now| client.handle_sdo(e, now))
            }
        }
    }

    /// Submit the start-up's and the client's pending SDO accesses to the master (the
    /// client's only once the start-up is done).
    pub fn pump(&mut self, master: &mut Master, now: Duration) {
        self.base.pump(master, now);
        if *self.base.startup_status() == StartupStatus::Done {
            while let Some(op) = self.client.poll_sdo() {
                self.base.submit(master, op, now);
            }
        }
    }
}

/// A node that is not a drive, seen by the master: its start-up (the producer heartbeat,
/// 0x1017, written and read back), run again after a reboot (the node lost its settings).
#[derive(Debug, Clone)]
pub struct NodeStartupLink {
    node: NodeId,
    startup: Startup,
    transfers: Vec<TransferId>,
}

impl NodeStartupLink {
    /// The start-up of the node in the role `role` in a bus map (`None` if it has no valid id).
    pub fn from_busmap(map: &BusMap, role: NodeRole) -> Option<Self> {
        let n = map.node(role)?;
        let mut steps = n.identity.as_ref().map(identity_steps).unwrap_or_default();
        steps.push(producer_heartbeat_step(n.producer_heartbeat_ms));
        Some(Self::new(n.node_id()?, Startup::new(steps)))
    }

    /// A link for `node` running `startup`.
    pub fn new(node: NodeId, startup: Startup) -> Self {
        Self {
            node,
            startup,
            transfers: vec![],
        }
    }

    /// The node.
    pub fn node(&self) -> NodeId {
        self.node
    }

    /// Put `checks` before the start-up's steps (it has not begun: call before the first pump).
    pub fn check_first(&mut self, mut checks: Vec<StartupStep>) {
        checks.extend(self.startup.steps().iter().cloned());
        self.startup = Startup::new(checks);
    }

    /// The start-up's status.
    pub fn startup_status(&self) -> &StartupStatus {
        self.startup.status()
    }

    /// Whether an SDO access of this node is submitted and not yet answered.
    pub fn sdo_in_flight(&self) -> bool {
        !self.transfers.is_empty()
    }

    /// Feed a master event; returns whether it concerned this node. A reboot restarts the
    /// start-up.
    pub fn handle_event(&mut self, event: &MasterEvent, now: Duration) -> bool {
        self.handle_event_then(event, now, |_, _| false)
    }

    /// [`Self::handle_event`], with the answers of this node's SDO accesses that the start-up
    /// does not claim given to `other` (a drive's client).
    fn handle_event_then(
        &mut self,
        event: &MasterEvent,
        now: Duration,
        mut other: impl FnMut(&SdoEvent, Duration) -> bool,
    ) -> bool {
        match event {
            MasterEvent::Sdo(e) if e.node == self.node => {
                let Some(i) = self.transfers.iter().position(|id| *id == e.id) else {
                    return false;
                };
                self.transfers.swap_remove(i);
                let _ = self.startup.handle_sdo(e, now) || other(e, now);
                true
            }
            MasterEvent::Heartbeat(HeartbeatEvent::Rebooted { node }) if *node == self.node => {
                self.startup = Startup::new(self.startup.steps().to_vec());
                self.transfers.clear();
                true
            }
            _ => false,
        }
    }

    /// Submit the start-up's pending SDO accesses to the master.
    pub fn pump(&mut self, master: &mut Master, now: Duration) {
        while let Some(op) = self.startup.poll_sdo() {
            self.submit(master, op, now);
        }
    }

    /// Submit one SDO access of this node and track it until it is answered.
    fn submit(&mut self, master: &mut Master, op: SdoOp, now: Duration) {
        self.transfers.push(master.sdo(self.node, op, now));
    }
}
