//! The control core for one machine: the CANopen master, both drive links and the sample
//! assembler, driven by frames and `now` (sans-IO). The loop shell feeds it frames, calls
//! [`Control::begin_cycle`] at each deadline and [`Control::close_cycle`] once the cycle's PDOs are
//! in, and sends what [`Control::poll_transmit`] returns.
//!
//! Bring-up: NMT reset communication → boot-ups → each drive's start-up (writes and reads back
//! 0x6072, 0x605A, 0x6007, 0x1016, 0x1017, 0x6060) and the other nodes' (0x1017: the sensor,
//! and the instrument when simulated) → NMT start → [`Connection::Ready`]. From then on
//! every cycle yields a [`Sample`]; drives stay disabled until commanded.

mod command;

use std::time::Duration;

use firmware_bridge::{
    busmap::{BusMap, BusMapError, NodeRole, PerRole},
    canopen::{
        Master, MasterEvent, NodeId,
        heartbeat::{HeartbeatEvent, Liveness},
        nmt::{NmtCommand, NmtState, NmtTarget},
    },
    cia402::{DriveLink, Goal, Mode, NodeStartupLink, PowerState, StartupStatus, Statusword},
    frame::CanFrame,
};
use protocols::{NodeState, Sample};
use safety::{Axis, LadderActions, PerAxis};

use crate::bridge::{SampleAssembler, Signals, SignalsError, SimValues};
pub use command::AxisCommand;

/// The sample's word for a heartbeat's NMT state.
fn node_state(s: NmtState) -> NodeState {
    match s {
        NmtState::BootUp => NodeState::BootUp,
        NmtState::PreOperational => NodeState::PreOperational,
        NmtState::Operational => NodeState::Operational,
        NmtState::Stopped => NodeState::Stopped,
    }
}

/// Where the connection to the machine's nodes stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Connection {
    /// Waiting for the nodes' boot-ups after NMT reset communication.
    Booting,
    /// Drive start-up SDOs in progress.
    Configuring,
    /// All nodes operational; samples flow.
    Ready,
    /// A start-up failed (a read-back differed, an SDO aborted): the reason is in the log.
    Failed,
}

/// Why the control core could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    /// The bus map is invalid.
    #[error(transparent)]
    BusMap(#[from] BusMapError),
    /// A needed signal is missing.
    #[error(transparent)]
    Signals(#[from] SignalsError),
    /// A drive is missing from the bus map.
    #[error("bus map has no drive named {0}")]
    NoDrive(NodeRole),
    /// The sensor node is missing from the bus map.
    #[error("bus map has no node named sensor")]
    NoSensor,
}

/// Something the loop should know or log.
#[derive(Debug, Clone, PartialEq)]
pub enum ControlEvent {
    /// The connection state changed.
    Connection(Connection),
    /// A node's start-up failed (text for the log).
    StartupFailed {
        /// The node.
        node: NodeRole,
        /// Why.
        reason: String,
    },
    /// A node's heartbeat was lost.
    HeartbeatLost(NodeId),
    /// A node rebooted.
    Rebooted(NodeId),
    /// A node that rebooted while the others ran (the instrument) was configured and started
    /// again by itself.
    Restarted(NodeRole),
    /// A frame on one of the controller's own COB-IDs that it did not send: a second master.
    ForeignFrame {
        /// The COB-ID.
        cob_id: u16,
    },
    /// The SYNC producer was called late and skipped this many periods: the drives saw a gap
    /// in the SYNCs.
    SyncSkipped {
        /// Periods skipped before the SYNC just sent.
        missed: u64,
    },
    /// The stop ladder sent an NMT reset node to this drive.
    ResetNodeSent(NodeRole),
    /// The stop ladder silenced (`true`) or resumed (`false`) the master's heartbeat.
    HeartbeatSilenced(bool),
    /// Such a node's start-up failed; it stays pre-operational, the run goes on.
    RestartFailed {
        /// The node.
        node: NodeRole,
        /// Why.
        reason: String,
    },
    /// A frame that was not understood (kept for the log; the bus log has the frame). Only the
    /// first [`UNKNOWN_FRAMES_NAMED`] are named; after them, [`ControlEvent::UnknownFrames`].
    Unknown(String),
    /// More frames were not understood since the last report (a babbling node must not flood
    /// the log or cost the loop an allocation per frame): reported at most once a second.
    UnknownFrames {
        /// Since the last report.
        since_last: u64,
        /// Since the start.
        total: u64,
    },
}

/// Frames not understood that are named one by one before they are only counted.
pub const UNKNOWN_FRAMES_NAMED: u64 = 10;

/// Cycles between two counts of frames not understood (1 s at 50 Hz).
const UNKNOWN_REPORT_CYCLES: u64 = 50;

/// Lock-step: cycles in a row without any TPDO after which the nodes that answered before are no
/// longer waited for in full (a held-up plant is waited for; a silent bus costs the guard only
/// this often).
pub const EMPTY_CYCLES_WAITED_IN_FULL: u32 = 3;

/// The nodes that are not drives and get a start-up (0x1017) when on the bus.
const OTHER_NODES: [NodeRole; 2] = [NodeRole::Sensor, NodeRole::Instrument];

/// The control core.
pub struct Control {
    master: Master,
    drives: PerAxis<DriveLink>,
    drive_nodes: PerAxis<NodeId>,
    /// Start-ups of the other nodes on this bus, with their names.
    others: Vec<(NodeRole, NodeStartupLink)>,
    /// Nodes outside the safety chain (the instrument) that rebooted while the connection was
    /// ready: configured and started again on their own, the run going on.
    restarting: Vec<NodeId>,
    /// The watched nodes, in [`NodeRole::ALL`]'s order (`None`: not on this bus).
    heartbeat_nodes: PerRole<Option<NodeId>>,
    nodes: Vec<NodeId>,
    assembler: SampleAssembler,
    connection: Connection,
    booted: Vec<NodeId>,
    emcy: PerAxis<Option<u16>>,
    /// Boot-ups heard from each drive since the start (its reset node shows as one more).
    boot_ups: PerAxis<u32>,
    events: std::collections::VecDeque<ControlEvent>,
    rpdo: command::RpdoImage,
    /// The profile-position handshake of each drive.
    pp: PerAxis<command::PpHandshake>,
    started: bool,
    /// The cycle's SYNC went out with the nodes operational, so its PDOs are due.
    awaiting_pdos: bool,
    /// The expected TPDOs that answered the previous cycle that awaited PDOs (all of them
    /// before the first): a TPDO missing there is waited for only briefly in lock-step. A cycle
    /// in which nothing answered keeps the set before it (see [`EMPTY_CYCLES_WAITED_IN_FULL`]).
    answered_last: u64,
    /// Consecutive cycles that awaited PDOs and got none.
    empty_cycles: u32,
    /// Frames not understood: since the start, as of the last report, and the cycle of that.
    unknown_total: u64,
    unknown_reported: u64,
    unknown_report_cycle: u64,
}

impl Control {
    /// A core for the machine a bus map describes. `simulated` also takes the simulation-only
    /// instrument node.
    pub fn new(map: &BusMap, simulated: bool) -> Result<Self, ControlError> {
        let config = map.master_config(simulated)?;
        let nodes: Vec<NodeId> = config.nodes.iter().map(|n| n.id).collect();
        let heartbeat_nodes = PerRole::from_fn(|role| {
            map.node(role)
                .and_then(|n| n.node_id())
                .filter(|id| nodes.contains(id))
        });
        let signals = Signals::resolve(map, simulated)?;
        let link = |axis| {
            let role = drive_role(axis);
            DriveLink::from_busmap(map, role).ok_or(ControlError::NoDrive(role))
        };
        let drives = PerAxis::new(link(Axis::A)?, link(Axis::B)?);
        let drive_nodes = PerAxis::from_fn(|axis| drives[axis].node());
        if map.node(NodeRole::Sensor).is_none() {
            return Err(ControlError::NoSensor);
        }
        // The simulation-only instrument is not in `nodes` on hardware: no start-up there.
        let others = OTHER_NODES
            .into_iter()
            .filter_map(|role| Some((role, NodeStartupLink::from_busmap(map, role)?)))
            .filter(|(_, l)| nodes.contains(&l.node()))
            .collect();
        let rpdo = command::RpdoImage::new(&config, &signals);
        Ok(Self {
            master: Master::new(config),
            drives,
            drive_nodes,
            others,
            restarting: Vec::new(),
            heartbeat_nodes,
            nodes,
            assembler: SampleAssembler::new(signals),
            connection: Connection::Booting,
            booted: Vec::new(),
            emcy: PerAxis::both(None),
            boot_ups: PerAxis::both(0),
            events: std::collections::VecDeque::with_capacity(
                firmware_bridge::canopen::QUEUE_CAPACITY,
            ),
            rpdo,
            pp: Default::default(),
            started: false,
            awaiting_pdos: false,
            answered_last: u64::MAX,
            empty_cycles: 0,
            unknown_total: 0,
            unknown_reported: 0,
            unknown_report_cycle: 0,
        })
    }

    /// Check each drive against its commissioning record first in every start-up (its identity
    /// and every stored value read before anything is written); refused when the record does
    /// not hold what the bus map and limits give now.
    pub fn check_commissioned(
        &mut self,
        map: &BusMap,
        record: &firmware_bridge::cia402::commissioning::CommissioningRecord,
    ) -> Result<(), firmware_bridge::cia402::commissioning::RecordError> {
        for (axis, link) in self.drives.iter_mut() {
            let role = drive_role(axis);
            let Some(config) = map.startup_config(role) else {
                continue;
            };
            let node = record.check_config(role.name(), link.node().get(), &config)?;
            link.check_first(node.checks());
        }
        Ok(())
    }

    /// How long ago each node was last heard at `now` (heartbeat or boot-up); `None` when never
    /// heard or not on this bus.
    pub fn heartbeat_ages(&self, now: Duration) -> PerRole<Option<Duration>> {
        self.heartbeat_nodes.map(|_, n| {
            n.and_then(|n| self.master.heartbeat_heard_at(n))
                .map(|t| now.saturating_sub(t))
        })
    }

    /// The NMT state each node last announced.
    pub fn nmt_states(&self) -> PerRole<Option<NmtState>> {
        self.heartbeat_nodes
            .map(|_, n| n.and_then(|n| self.master.node_state(n)))
    }

    /// Where the connection stands.
    pub fn connection(&self) -> Connection {
        self.connection
    }

    /// Start at `now`: SYNC and heartbeat timers begin, all nodes are reset (communication) so
    /// that their boot-ups start the bring-up.
    pub fn start(&mut self, now: Duration) {
        self.master.start(now);
        self.master
            .nmt(NmtCommand::ResetCommunication, NmtTarget::All);
        self.started = true;
    }

    /// A frame from the bus.
    pub fn handle_frame(&mut self, frame: &CanFrame, now: Duration) {
        if let Err(e) = self.master.handle_frame(frame, now) {
            self.unknown_total += 1;
            if self.unknown_total <= UNKNOWN_FRAMES_NAMED {
                self.unknown_reported = self.unknown_total;
                self.events.push_back(ControlEvent::Unknown(e.to_string()));
            }
        }
        self.process(now);
    }

    /// Advance timers to `now`: at a cycle deadline this emits the SYNC. Starts a new sample.
    pub fn begin_cycle(&mut self, cycle: u64, now: Duration) {
        if self.unknown_total > self.unknown_reported
            && cycle >= self.unknown_report_cycle + UNKNOWN_REPORT_CYCLES
        {
            self.events.push_back(ControlEvent::UnknownFrames {
                since_last: self.unknown_total - self.unknown_reported,
                total: self.unknown_total,
            });
            self.unknown_reported = self.unknown_total;
            self.unknown_report_cycle = cycle;
        }
        self.master.handle_timeout(now);
        self.process(now);
        if !self.awaiting_pdos {
            self.answered_last = self.assembler.all();
        } else if self.assembler.arrived() != 0 {
            self.answered_last = self.assembler.arrived();
            self.empty_cycles = 0;
        } else {
            // Nothing at all: the plant (or this process) was held up, or the whole bus fell
            // silent. The first is waited for in full, a few cycles long; then the second.
            self.empty_cycles = self.empty_cycles.saturating_add(1);
            if self.empty_cycles > EMPTY_CYCLES_WAITED_IN_FULL {
                self.answered_last = 0;
            }
        }
        self.assembler.begin(cycle, now.as_secs_f64());
        self.emcy = PerAxis::both(None);
        self.awaiting_pdos = self.connection == Connection::Ready;
    }

    /// Whether the cycle can be closed: every expected TPDO arrived and no SDO access is in
    /// flight (so that, in lock-step, SDO traffic never races the SYNCs). Before the nodes are
    /// operational, never: the loop's guard time decides.
    pub fn cycle_complete(&self) -> bool {
        let sdo_idle = self.sdo_idle();
        match self.connection {
            // PDOs flow only after the NMT start: a cycle that began before it waits for none.
            Connection::Ready if self.awaiting_pdos => self.assembler.complete() && sdo_idle,
            Connection::Ready => sdo_idle,
            Connection::Failed => true,
            Connection::Booting | Connection::Configuring => false,
        }
    }

    /// Whether the cycle has what it can still expect: every TPDO that answered the previous
    /// cycle arrived and no SDO access is in flight. Only the TPDOs of a node that fell silent
    /// are still missing; lock-step waits for them only briefly (the supervisor has tripped on
    /// their first missing cycle, or they are simulation-only).
    pub fn cycle_settled(&self) -> bool {
        match self.connection {
            Connection::Ready if self.awaiting_pdos => {
                self.cycle_complete()
                    || (self.sdo_idle() && self.assembler.arrived_all_of(self.answered_last))
            }
            _ => self.cycle_complete(),
        }
    }

    /// No SDO access of any node is in flight.
    fn sdo_idle(&self) -> bool {
        !self.drives.values().any(DriveLink::sdo_in_flight)
            && !self.others.iter().any(|(_, l)| l.sdo_in_flight())
    }

    /// Why the cycle is not complete (for the log when a collect window closes early).
    pub fn pending(&self) -> String {
        let others: Vec<_> = self.others.iter().map(|(_, l)| l.sdo_in_flight()).collect();
        let arrived = self.assembler.arrived();
        let missing: Vec<String> = self
            .assembler
            .signals()
            .expected_tpdos
            .iter()
            .enumerate()
            .filter(|(i, _)| arrived & (1u64 << (*i).min(63)) == 0)
            .map(|(_, cob)| format!("{cob:#05X}"))
            .collect();
        format!(
            "connection {:?}, awaiting PDOs {}, sample complete {} (missing TPDOs [{}]), SDO in flight [{}, {}] {others:?}",
            self.connection,
            self.awaiting_pdos,
            self.assembler.complete(),
            missing.join(", "),
            self.drives[Axis::A].sdo_in_flight(),
            self.drives[Axis::B].sdo_in_flight()
        )
    }

    /// Close the cycle's sample: what arrived, plus the drives' and the sensor's heartbeat health
    /// and the drives' EMCYs.
    pub fn close_cycle(&mut self) -> Sample {
        let hb = self
            .drive_nodes
            .map(|_, n| self.master.liveness(n) == Some(Liveness::Alive));
        self.assembler.set_drive_health(hb, self.emcy);
        // The sensor's heartbeat is safety-relevant; the instrument's (simulation only) is not.
        let sensor = self.heartbeat_nodes[NodeRole::Sensor];
        let sensor_ok = sensor.is_some_and(|n| self.master.liveness(n) == Some(Liveness::Alive));
        self.assembler.set_sensor_health(sensor_ok);
        let nmt = self
            .drive_nodes
            .map(|_, n| self.master.node_state(n).map(node_state));
        self.assembler.set_drive_nmt(nmt, self.boot_ups);
        *self.assembler.close()
    }

    /// The cycle's simulation-only values (recorded, never a control or safety input), in the
    /// order of [`Self::sim_columns`].
    pub fn sim_values(&self) -> SimValues {
        *self.assembler.sim_values()
    }

    /// The `sim_` column names of the bus map (present on hardware too, empty there).
    pub fn sim_columns(&self) -> &[String] {
        &self.assembler.signals().sim_names
    }

    /// Pack the cycle's decision into RPDOs (once the nodes are operational) and let the drive
    /// links submit their SDO accesses.
    pub fn send_commands(
        &mut self,
        now: Duration,
        commands: &PerAxis<AxisCommand>,
        sync_pulse: bool,
    ) {
        if self.connection == Connection::Ready {
            for (axis, c) in commands.iter() {
                let client = self.drives[axis].client_mut();
                if client.goal() != c.goal {
                    client.set_goal(c.goal, now);
                }
                if let Some(mode) = c.mode
                    && client.confirmed_mode() != Some(mode)
                {
                    client.set_mode(mode, now);
                }
                let pp_active = c.goal == Goal::Enabled
                    && c.mode == Some(Mode::ProfilePosition)
                    && client.confirmed_mode() == Some(Mode::ProfilePosition)
                    && client.power_state() == Some(PowerState::OperationEnabled);
                let ack = client
                    .statusword()
                    .is_some_and(|w| w.contains(Statusword::MODE_12));
                client.set_mode_bits(self.pp[axis].bits(pp_active, c.position_deg, ack));
                let cw = client.controlword().bits();
                self.rpdo.set_drive(axis, c, cw);
            }
            self.rpdo.set_sync_pulse(sync_pulse);
            self.rpdo.send(&mut self.master);
        }
        for d in self.drives.values_mut() {
            d.pump(&mut self.master, now);
        }
        for (_, l) in &mut self.others {
            l.pump(&mut self.master, now);
        }
    }

    /// Carry out what the safety stop ladder asks this cycle: an NMT reset node to each drive
    /// named, and the master's heartbeat silenced or resumed. Whatever the connection's state:
    /// a stopped or unconfigured drive still obeys NMT.
    pub fn apply_ladder(&mut self, actions: &LadderActions, now: Duration) {
        for (axis, reset) in actions.reset_node.iter() {
            if *reset {
                self.master.nmt(
                    NmtCommand::ResetNode,
                    NmtTarget::Node(self.drive_nodes[axis]),
                );
                self.events
                    .push_back(ControlEvent::ResetNodeSent(drive_role(axis)));
            }
        }
        if actions.silence_heartbeat != self.master.heartbeat_silenced() {
            self.master
                .silence_heartbeat(actions.silence_heartbeat, now);
            self.events
                .push_back(ControlEvent::HeartbeatSilenced(actions.silence_heartbeat));
        }
    }

    /// The next frame to send.
    pub fn poll_transmit(&mut self) -> Option<CanFrame> {
        self.master.poll_transmit()
    }

    /// The next event for the loop's log.
    pub fn poll_event(&mut self) -> Option<ControlEvent> {
        self.events.pop_front()
    }

    fn set_connection(&mut self, c: Connection) {
        if self.connection != c {
            if c != Connection::Ready {
                // A node lost (a reboot) mid-cycle: this SYNC's PDOs are no longer due, so the
                // cycle is not held open for them (the supervisor sees them missing all the same).
                self.awaiting_pdos = false;
            }
            self.connection = c;
            self.events.push_back(ControlEvent::Connection(c));
        }
    }

    fn process(&mut self, now: Duration) {
        while let Some(ev) = self.master.poll_event() {
            for d in self.drives.values_mut() {
                d.handle_event(&ev, now);
            }
            for (_, l) in &mut self.others {
                l.handle_event(&ev, now);
            }
            match &ev {
                MasterEvent::Pdo { cob_id, values, .. } => self.assembler.on_pdo(*cob_id, values),
                // The bus's side of a loop overrun (the supervisor trips on the pacer's count).
                MasterEvent::SyncOverrun { missed } => self
                    .events
                    .push_back(ControlEvent::SyncSkipped { missed: *missed }),
                MasterEvent::ForeignFrame { cob_id } => {
                    self.assembler.on_foreign(*cob_id);
                    self.events
                        .push_back(ControlEvent::ForeignFrame { cob_id: *cob_id });
                }
                // An error reset (0x0000) says an error is over: no cause to trip on.
                MasterEvent::Emergency { node, emergency } if !emergency.is_reset() => {
                    if let Some(axis) = self.axis_of(*node) {
                        self.emcy[axis] = Some(emergency.code);
                    }
                }
                MasterEvent::Heartbeat(HeartbeatEvent::BootUp { node }) => {
                    self.count_boot_up(*node);
                    if !self.booted.contains(node) {
                        self.booted.push(*node);
                    }
                }
                MasterEvent::Heartbeat(HeartbeatEvent::Lost { node, .. }) => {
                    self.events.push_back(ControlEvent::HeartbeatLost(*node));
                }
                MasterEvent::Heartbeat(HeartbeatEvent::Rebooted { node }) => {
                    self.count_boot_up(*node);
                    self.events.push_back(ControlEvent::Rebooted(*node));
                    // A rebooted drive or sensor lost its settings and is pre-operational: bring
                    // it up again (its PDOs stop meanwhile, which the supervisor trips on).
                    let sensor = self
                        .others
                        .iter()
                        .any(|(n, l)| *n == NodeRole::Sensor && l.node() == *node);
                    if self.axis_of(*node).is_some() || sensor {
                        self.set_connection(Connection::Configuring);
                    } else if self.others.iter().any(|(_, l)| l.node() == *node)
                        && !self.restarting.contains(node)
                    {
                        // The instrument: only its own start-up again, then its NMT start.
                        self.restarting.push(*node);
                    }
                }
                _ => {}
            }
        }
        if !self.started {
            return;
        }
        if self.connection == Connection::Booting
            && self.nodes.iter().all(|n| self.booted.contains(n))
        {
            self.set_connection(Connection::Configuring);
        }
        if self.connection == Connection::Configuring {
            for d in self.drives.values_mut() {
                d.pump(&mut self.master, now);
            }
            for (_, l) in &mut self.others {
                l.pump(&mut self.master, now);
            }
            let drives = &self.drives;
            let statuses = Axis::BOTH
                .into_iter()
                .map(|axis| (drive_role(axis), drives[axis].startup_status()))
                .chain(self.others.iter().map(|(n, l)| (*n, l.startup_status())));
            let mut all_done = true;
            for (name, status) in statuses {
                match status {
                    StartupStatus::Failed(e) => {
                        let reason = e.to_string();
                        self.events
                            .push_back(ControlEvent::StartupFailed { node: name, reason });
                        self.set_connection(Connection::Failed);
                        return;
                    }
                    StartupStatus::Running => all_done = false,
                    StartupStatus::Done => {}
                }
            }
            if all_done {
                self.restarting.clear();
                self.master.nmt(NmtCommand::Start, NmtTarget::All);
                for d in self.drives.values_mut() {
                    d.client_mut().set_goal(Goal::Disabled, now);
                }
                self.set_connection(Connection::Ready);
            }
        }
        if self.connection == Connection::Ready && !self.restarting.is_empty() {
            self.restart_others(now);
        }
    }

    fn count_boot_up(&mut self, node: NodeId) {
        if let Some(axis) = self.axis_of(node) {
            self.boot_ups[axis] = self.boot_ups[axis].saturating_add(1);
        }
    }

    /// The axis whose drive `node` is.
    fn axis_of(&self, node: NodeId) -> Option<Axis> {
        self.drive_nodes
            .iter()
            .find(|(_, n)| **n == node)
            .map(|(axis, _)| axis)
    }

    /// Run the start-up of the nodes in `restarting` and start each once it is done (a failed
    /// one is reported and left pre-operational: it is outside the safety chain).
    fn restart_others(&mut self, now: Duration) {
        for (name, l) in &mut self.others {
            let node = l.node();
            if !self.restarting.contains(&node) {
                continue;
            }
            l.pump(&mut self.master, now);
            let done = match l.startup_status() {
                StartupStatus::Running => false,
                StartupStatus::Done => {
                    self.master.nmt(NmtCommand::Start, NmtTarget::Node(node));
                    self.events.push_back(ControlEvent::Restarted(*name));
                    true
                }
                StartupStatus::Failed(e) => {
                    self.events.push_back(ControlEvent::RestartFailed {
                        node: *name,
                        reason: e.to_string(),
                    });
                    true
                }
            };
            if done {
                self.restarting.retain(|n| *n != node);
            }
        }
    }
}

/// The bus map's role of the drive of `axis`.
fn drive_role(axis: Axis) -> NodeRole {
    match axis {
        Axis::A => NodeRole::DriveA,
        Axis::B => NodeRole::DriveB,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cycle begun late skips SYNC periods, and the bus's side of that is an event, not
    /// dropped (the supervisor trips on the pacer's own count of missed cycles).
    #[test]
    fn a_late_cycle_says_how_many_sync_periods_it_skipped() {
        let mut c = Control::new(&BusMap::builtin(), true).unwrap();
        let period = Duration::from_millis(20);
        c.start(Duration::ZERO);
        c.begin_cycle(0, Duration::ZERO);
        c.begin_cycle(1, period);
        let skipped = |c: &mut Control| {
            std::iter::from_fn(|| c.poll_event())
                .filter_map(|e| match e {
                    ControlEvent::SyncSkipped { missed } => Some(missed),
                    _ => None,
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(skipped(&mut c), Vec::<u64>::new());
        c.begin_cycle(2, period * 5);
        assert_eq!(skipped(&mut c), vec![3]);
    }
}
