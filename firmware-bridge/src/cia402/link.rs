//! [`DriveLink`]: one drive on a [`Master`]: its start-up sequence, then its drive client,
//! with the master's events routed to them and their SDO accesses submitted to the master.
//! Glue only; the controller still decides the goal and packs the RPDO. [`NodeStartupLink`]
//! does the same for a node that is not a drive (the sensor, the instrument): its start-up only.

use std::time::Duration;

use super::drive::{DEFAULT_TRANSITION_TIMEOUT, DriveClient};
use super::startup::{Startup, StartupStatus, producer_heartbeat_step, startup_steps};
use crate::busmap::{BusMap, Direction};
use crate::canopen::heartbeat::HeartbeatEvent;
use crate::canopen::sdo::TransferId;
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
    node: NodeId,
    statusword: PdoSlot,
    mode_display: Option<PdoSlot>,
    controlword: Option<PdoSlot>,
    startup: Startup,
    client: DriveClient,
    transfers: Vec<TransferId>,
}

impl DriveLink {
    /// A link for `node` whose statusword arrives at `statusword`.
    pub fn new(node: NodeId, statusword: PdoSlot, startup: Startup, client: DriveClient) -> Self {
        Self {
            node,
            statusword,
            mode_display: None,
            controlword: None,
            startup,
            client,
            transfers: vec![],
        }
    }

    /// The link of the drive `name` in a bus map: its start-up from `[node.drive]`, its
    /// statusword from the TPDO signal `<name>_statusword`, its mode display (if mapped) from
    /// `<name>_mode_display`, its controlword slot from the RPDO signal `<name>_controlword`.
    pub fn from_busmap(map: &BusMap, name: &str) -> Option<Self> {
        let node = map.node(name)?.node_id()?;
        let startup = map.startup_config(name)?;
        let slot = |signal: String, dir: Direction| {
            map.signal(&signal)
                .filter(|r| r.node == node && r.direction == dir)
                .map(|r| PdoSlot {
                    cob_id: r.cob_id,
                    position: r.position,
                })
        };
        let statusword = slot(format!("{name}_statusword"), Direction::Tpdo)?;
        let mut link = Self::new(
            node,
            statusword,
            Startup::new(startup_steps(&startup)),
            DriveClient::new(startup.mode, DEFAULT_TRANSITION_TIMEOUT),
        );
        link.mode_display = slot(format!("{name}_mode_display"), Direction::Tpdo);
        link.controlword = slot(format!("{name}_controlword"), Direction::Rpdo);
        Some(link)
    }

    /// The drive's node.
    pub fn node(&self) -> NodeId {
        self.node
    }

    /// Where the controlword goes in the RPDO, if the map says.
    pub fn controlword_slot(&self) -> Option<PdoSlot> {
        self.controlword
    }

    /// The start-up's status.
    pub fn startup_status(&self) -> &StartupStatus {
        self.startup.status()
    }

    /// The drive client.
    pub fn client(&self) -> &DriveClient {
        &self.client
    }

    /// Whether an SDO access of this drive is submitted and not yet answered (lock-step waits for
    /// it so that SDO traffic never races the SYNCs).
    pub fn sdo_in_flight(&self) -> bool {
        !self.transfers.is_empty()
    }

    /// The drive client, to set goals and take the controlword and events.
    pub fn client_mut(&mut self) -> &mut DriveClient {
        &mut self.client
    }

    /// Feed a master event; returns whether it concerned this drive. A reboot resets the
    /// client and restarts the start-up (the drive lost its settings).
    pub fn handle_event(&mut self, event: &MasterEvent, now: Duration) -> bool {
        match event {
            MasterEvent::Sdo(e) if e.node == self.node => {
                let Some(i) = self.transfers.iter().position(|id| *id == e.id) else {
                    return false;
                };
                self.transfers.swap_remove(i);
                let _ = self.startup.handle_sdo(e, now) || self.client.handle_sdo(e, now);
                true
            }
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
            MasterEvent::Heartbeat(HeartbeatEvent::Rebooted { node }) if *node == self.node => {
                self.client.reset(now);
                self.startup = Startup::new(self.startup.steps().to_vec());
                self.transfers.clear();
                true
            }
            _ => false,
        }
    }

    /// Submit the start-up's and the client's pending SDO accesses to the master (the
    /// client's only once the start-up is done).
    pub fn pump(&mut self, master: &mut Master, now: Duration) {
        while let Some(op) = self.startup.poll_sdo() {
            self.transfers.push(master.sdo(self.node, op, now));
        }
        if *self.startup.status() == StartupStatus::Done {
            while let Some(op) = self.client.poll_sdo() {
                self.transfers.push(master.sdo(self.node, op, now));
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
    /// The start-up of the node `name` in a bus map (`None` if it has no valid id).
    pub fn from_busmap(map: &BusMap, name: &str) -> Option<Self> {
        let n = map.node(name)?;
        Some(Self {
            node: n.node_id()?,
            startup: Startup::new(vec![producer_heartbeat_step(n.producer_heartbeat_ms)]),
            transfers: vec![],
        })
    }

    /// The node.
    pub fn node(&self) -> NodeId {
        self.node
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
        match event {
            MasterEvent::Sdo(e) if e.node == self.node => {
                let Some(i) = self.transfers.iter().position(|id| *id == e.id) else {
                    return false;
                };
                self.transfers.swap_remove(i);
                self.startup.handle_sdo(e, now);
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
            self.transfers.push(master.sdo(self.node, op, now));
        }
    }
}
