//! `tbm commission`: write the machine's limits to each drive, have it store them (0x1010), and
//! prove it kept them (issue 18, point 3).
//!
//! A sans-IO core ([`Commissioner`]) fed with frames and time. It first listens (a SYNC, an NMT
//! command or another SDO client means a master runs the bus: it stops before sending
//! anything). Then, one drive after the other:
//! 1. reads the identity 0x1018:1..4 (and checks it against the bus map's, when it names one);
//! 2. writes what the controller's start-up writes, less the mode of operation (0x6072 max
//!    torque, 0x605A and 0x6007 stop behaviour, 0x607D position limits, 0x6065 following error
//!    window, 0x1016 and 0x1017 heartbeats), each read back;
//! 3. writes "save" to 0x1010:1;
//! 4. resets the node (NMT reset node) and waits for its boot-up;
//! 5. reads every value again, as the start-up checks of [`NodeRecord::checks`] do.
//!
//! What it produces is a [`CommissioningRecord`] with each drive's identity and values.

use std::collections::VecDeque;
use std::time::Duration;

use firmware_bridge::busmap::{BusMap, NodeRole};
use firmware_bridge::canopen::nmt::{
    NmtCommand, NmtState, NmtTarget, decode_heartbeat, encode_nmt,
};
use firmware_bridge::canopen::node_id::{CobFunction, classify};
use firmware_bridge::canopen::sdo::client::{SdoClient, SdoDone, SdoOp, TransferId};
use firmware_bridge::canopen::{NodeId, ObjectAddress};
use firmware_bridge::cia402::commissioning::{
    CommissioningRecord, IDENTITY_FIELDS, Identity, NodeRecord, StoredValue, commissioned,
    commissioning_steps,
};
use firmware_bridge::cia402::{
    IDENTITY, SAVE_SIGNATURE, STORE_PARAMETERS, Startup, StartupStatus, StartupStep, le_signed,
};
use firmware_bridge::frame::CanFrame;

/// How long the commissioning listens before it sends anything: two SYNC periods of 50 Hz and
/// more (a running master shows).
pub const LISTEN: Duration = Duration::from_millis(100);
/// How long a drive may take to boot after its reset node.
pub const BOOT_TIMEOUT: Duration = Duration::from_secs(10);

/// The bus map with what the machine's limits give the drives: each drive's software position
/// limits (0x607D) are its axis's angle range (the one source of that range is `limits`).
/// Refused when a drive's position cannot be converted to its increments.
pub fn with_machine_limits(
    mut map: BusMap,
    limits: &safety::Limits,
) -> Result<BusMap, firmware_bridge::busmap::BusMapError> {
    for (role, axis) in [
        (NodeRole::DriveA, &limits.axis_a),
        (NodeRole::DriveB, &limits.axis_b),
    ] {
        map.set_position_limits(role, axis.angle_min_deg, axis.angle_max_deg)?;
    }
    Ok(map)
}

/// Where the commissioning record of a bus map lives: beside the map file, or for the built-in
/// map `$XDG_CONFIG_HOME/tbm/builtin.commissioning.toml` (`~/.config/...`); `None` when neither
/// can be named.
pub fn record_path(busmap: Option<&std::path::Path>) -> Option<std::path::PathBuf> {
    match busmap {
        Some(map) => Some(CommissioningRecord::path_beside(map)),
        None => {
            let config = std::env::var_os("XDG_CONFIG_HOME")
                .filter(|v| !v.is_empty())
                .map(std::path::PathBuf::from)
                .or_else(|| {
                    std::env::var_os("HOME")
                        .filter(|v| !v.is_empty())
                        .map(|h| std::path::PathBuf::from(h).join(".config"))
                })?;
            Some(config.join("tbm").join("builtin.commissioning.toml"))
        }
    }
}

/// Why a commissioning stopped.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CommissionError {
    /// Another master is at work on the bus.
    #[error("a master runs this bus (SYNC, NMT or SDO traffic heard): stop it (tbm run) first")]
    MasterRunning,
    /// The bus map has no such drive.
    #[error("the bus map has no {0}")]
    NoDrive(&'static str),
    /// An SDO access, write, read-back or identity check failed.
    #[error("{node} (node {id}): {reason}")]
    Node {
        /// The drive.
        node: &'static str,
        /// Its id.
        id: u8,
        /// What failed.
        reason: String,
    },
    /// The drive did not come back after its reset.
    #[error("{node} (node {id}): no boot-up within {BOOT_TIMEOUT:?} of its reset node")]
    NoBoot {
        /// The drive.
        node: &'static str,
        /// Its id.
        id: u8,
    },
}

#[derive(Debug, Clone)]
struct Job {
    role: NodeRole,
    node: NodeId,
    steps: Vec<StartupStep>,
    expected: Option<firmware_bridge::busmap::IdentitySection>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Listen,
    /// Reading 0x1018 sub `IDENTITY_FIELDS[i]`.
    Identity(usize),
    Write,
    Save,
    AwaitBoot(Duration),
    Verify,
    Done,
}

/// The commissioning of every drive of a bus map.
#[derive(Debug)]
pub struct Commissioner {
    jobs: Vec<Job>,
    at: usize,
    phase: Phase,
    listen_until: Duration,
    sdo_timeout: Duration,
    client: Option<SdoClient>,
    awaiting: Option<TransferId>,
    next_id: u64,
    startup: Option<Startup>,
    identity: [u32; 4],
    tx: VecDeque<CanFrame>,
    records: Vec<NodeRecord>,
    failed: Option<CommissionError>,
    progress: Vec<String>,
}

impl Commissioner {
    /// The commissioning of the drives of `map` (whose position limits are set), starting at
    /// `start`.
    pub fn new(
        map: &BusMap,
        start: Duration,
        sdo_timeout: Duration,
    ) -> Result<Self, CommissionError> {
        let mut jobs = Vec::new();
        for role in NodeRole::DRIVES {
            let section = map
                .node(role)
                .ok_or(CommissionError::NoDrive(role.name()))?;
            let node = section
                .node_id()
                .ok_or(CommissionError::NoDrive(role.name()))?;
            let config = map
                .startup_config(role)
                .ok_or(CommissionError::NoDrive(role.name()))?;
            jobs.push(Job {
                role,
                node,
                steps: commissioning_steps(&config),
                expected: section.identity,
            });
        }
        Ok(Self {
            jobs,
            at: 0,
            phase: Phase::Listen,
            listen_until: start + LISTEN,
            sdo_timeout,
            client: None,
            awaiting: None,
            next_id: 0,
            startup: None,
            identity: [0; 4],
            tx: VecDeque::new(),
            records: Vec::new(),
            failed: None,
            progress: Vec::new(),
        })
    }

    fn job(&self) -> Option<&Job> {
        self.jobs.get(self.at)
    }

    fn fail(&mut self, reason: String) {
        if let Some(j) = self.job() {
            self.failed = Some(CommissionError::Node {
                node: j.role.name(),
                id: j.node.get(),
                reason,
            });
        }
        self.phase = Phase::Done;
    }

    /// A frame heard on the bus at `now`.
    pub fn handle_frame(&mut self, frame: &CanFrame, now: Duration) {
        let Some(cob) = frame.std_id() else { return };
        match classify(cob) {
            // Our own requests are not heard back: these are another master's.
            Some(CobFunction::Sync | CobFunction::Nmt | CobFunction::SdoRequest(_))
                if self.phase != Phase::Done =>
            {
                self.failed = Some(CommissionError::MasterRunning);
                self.phase = Phase::Done;
            }
            Some(CobFunction::Heartbeat(node)) => {
                if let Phase::AwaitBoot(_) = self.phase
                    && Some(node) == self.job().map(|j| j.node)
                    && decode_heartbeat(frame.payload()) == Ok(NmtState::BootUp)
                {
                    self.say(format!("{}: booted again", self.name()));
                    self.client = self.job().map(|j| SdoClient::new(j.node, self.sdo_timeout));
                    self.startup = None;
                    self.phase = Phase::Verify;
                    self.step(now);
                }
            }
            Some(CobFunction::SdoResponse(node)) => {
                if let Some(c) = self.client.as_mut().filter(|c| c.node() == node) {
                    let _ = c.handle_response(frame.payload(), now);
                    self.collect(now);
                }
            }
            _ => {}
        }
    }

    /// Time passed: the listening ends, SDO accesses and the boot wait time out.
    pub fn handle_timeout(&mut self, now: Duration) {
        match self.phase {
            Phase::Listen if now >= self.listen_until => {
                self.start_job(now);
            }
            Phase::AwaitBoot(deadline) if now >= deadline => {
                if let Some(j) = self.job() {
                    self.failed = Some(CommissionError::NoBoot {
                        node: j.role.name(),
                        id: j.node.get(),
                    });
                }
                self.phase = Phase::Done;
            }
            _ => {}
        }
        if let Some(c) = &mut self.client {
            c.handle_timeout(now);
        }
        self.collect(now);
    }

    /// When [`Self::handle_timeout`] is due next.
    pub fn poll_timeout(&self) -> Option<Duration> {
        match self.phase {
            Phase::Listen => Some(self.listen_until),
            Phase::AwaitBoot(d) => Some(d),
            Phase::Done => None,
            _ => self.client.as_ref().and_then(SdoClient::poll_timeout),
        }
    }

    /// The next frame to send.
    pub fn poll_transmit(&mut self) -> Option<CanFrame> {
        if let Some(f) = self.tx.pop_front() {
            return Some(f);
        }
        self.client.as_mut().and_then(SdoClient::poll_transmit)
    }

    /// Lines for the operator, in order, since the last call.
    pub fn take_progress(&mut self) -> Vec<String> {
        std::mem::take(&mut self.progress)
    }

    /// Whether it finished, done or failed.
    pub fn is_done(&self) -> bool {
        self.phase == Phase::Done
    }

    /// The record once every drive is done, or why it stopped. `commissioned_at` and `busmap`
    /// name the moment and the map.
    pub fn result(
        &self,
        commissioned_at: String,
        busmap: String,
    ) -> Result<CommissioningRecord, CommissionError> {
        if let Some(e) = &self.failed {
            return Err(e.clone());
        }
        Ok(CommissioningRecord {
            commissioned_at,
            busmap,
            node: self.records.clone(),
        })
    }

    fn name(&self) -> &'static str {
        self.job().map_or("?", |j| j.role.name())
    }

    fn say(&mut self, line: String) {
        self.progress.push(line);
    }

    fn start_job(&mut self, now: Duration) {
        let Some(j) = self.job() else {
            self.phase = Phase::Done;
            return;
        };
        self.client = Some(SdoClient::new(j.node, self.sdo_timeout));
        self.phase = Phase::Identity(0);
        self.step(now);
    }

    fn submit(&mut self, op: SdoOp, now: Duration) {
        self.next_id += 1;
        let id = TransferId(self.next_id);
        if let Some(c) = &mut self.client {
            c.submit(id, op, now);
            self.awaiting = Some(id);
        }
    }

    /// Begin what the phase asks for.
    fn step(&mut self, now: Duration) {
        match self.phase {
            Phase::Identity(i) => {
                let sub = IDENTITY_FIELDS[i].0;
                self.submit(
                    SdoOp::Read {
                        object: ObjectAddress::new(IDENTITY, sub),
                    },
                    now,
                );
            }
            Phase::Write | Phase::Verify => {
                if self.startup.is_none() {
                    let steps = match self.phase {
                        Phase::Write => self.job().map(|j| j.steps.clone()).unwrap_or_default(),
                        _ => self.record().checks(),
                    };
                    self.startup = Some(Startup::new(steps));
                }
                self.pump_startup(now);
            }
            Phase::Save => self.submit(
                SdoOp::Write {
                    object: ObjectAddress::new(STORE_PARAMETERS, 1),
                    data: SAVE_SIGNATURE.to_le_bytes().to_vec(),
                },
                now,
            ),
            Phase::Listen | Phase::AwaitBoot(_) | Phase::Done => {}
        }
    }

    fn pump_startup(&mut self, now: Duration) {
        let Some(s) = &mut self.startup else { return };
        match s.status().clone() {
            StartupStatus::Running => {
                if let Some(op) = s.poll_sdo() {
                    self.submit(op, now);
                }
            }
            StartupStatus::Failed(e) => self.fail(e.to_string()),
            StartupStatus::Done => {
                self.startup = None;
                match self.phase {
                    Phase::Write => {
                        self.say(format!("{}: limits written and read back", self.name()));
                        self.phase = Phase::Save;
                        self.step(now);
                    }
                    Phase::Verify => {
                        let r = self.record();
                        self.say(format!(
                            "{}: {} values kept across a reset node",
                            self.name(),
                            r.value.len()
                        ));
                        self.records.push(r);
                        self.at += 1;
                        self.client = None;
                        self.start_job(now);
                    }
                    _ => {}
                }
            }
        }
    }

    /// The record of the current drive: its identity and what it was given.
    fn record(&self) -> NodeRecord {
        let Some(j) = self.job() else {
            return NodeRecord {
                name: String::new(),
                id: 0,
                identity: Identity {
                    vendor_id: 0,
                    product_code: 0,
                    revision: 0,
                    serial_number: 0,
                },
                value: vec![],
            };
        };
        let [vendor_id, product_code, revision, serial_number] = self.identity;
        NodeRecord {
            name: j.role.name().to_string(),
            id: j.node.get(),
            identity: Identity {
                vendor_id,
                product_code,
                revision,
                serial_number,
            },
            value: j
                .steps
                .iter()
                .filter_map(|s| {
                    let (what, _) = commissioned(s.object)?;
                    Some(StoredValue {
                        what: what.to_string(),
                        index: s.object.index,
                        sub: s.object.sub,
                        value: le_signed(&s.value),
                    })
                })
                .collect(),
        }
    }

    /// Take the finished SDO accesses and move on.
    fn collect(&mut self, now: Duration) {
        loop {
            let Some(ev) = self.client.as_mut().and_then(SdoClient::poll_event) else {
                return;
            };
            if Some(ev.id) != self.awaiting {
                continue;
            }
            self.awaiting = None;
            match self.phase {
                Phase::Identity(i) => {
                    let (sub, what) = IDENTITY_FIELDS[i];
                    let value = match &ev.result {
                        Ok(SdoDone::Read(b)) if !b.is_empty() && b.len() <= 4 => {
                            let mut w = [0u8; 4];
                            w[..b.len()].copy_from_slice(b);
                            u32::from_le_bytes(w)
                        }
                        Ok(_) => {
                            self.fail(format!("{what} (0x1018:{sub}): not a 32-bit value"));
                            return;
                        }
                        Err(e) => {
                            self.fail(format!("{what} (0x1018:{sub}): {e}"));
                            return;
                        }
                    };
                    self.identity[i] = value;
                    if let Some(problem) = self.identity_problem(sub, what, value) {
                        self.fail(problem);
                        return;
                    }
                    if i + 1 < IDENTITY_FIELDS.len() {
                        self.phase = Phase::Identity(i + 1);
                    } else {
                        let [v, p, r, s] = self.identity;
                        self.say(format!(
                            "{}: vendor {v:#010x}, product {p:#010x}, revision {r:#010x}, serial {s:#010x}",
                            self.name()
                        ));
                        self.phase = Phase::Write;
                    }
                    self.step(now);
                }
                Phase::Write | Phase::Verify => {
                    if let Some(s) = &mut self.startup {
                        s.handle_sdo(&ev, now);
                    }
                    self.pump_startup(now);
                }
                Phase::Save => match ev.result {
                    Ok(_) => {
                        self.say(format!("{}: stored (0x1010:1 \"save\")", self.name()));
                        if let Some(j) = self.job() {
                            let reset = encode_nmt(NmtCommand::ResetNode, NmtTarget::Node(j.node));
                            self.tx.push_back(reset);
                        }
                        self.client = None;
                        self.phase = Phase::AwaitBoot(now + BOOT_TIMEOUT);
                    }
                    Err(e) => {
                        self.fail(format!("store parameters (0x1010:1): {e}"));
                        return;
                    }
                },
                Phase::Listen | Phase::AwaitBoot(_) | Phase::Done => {}
            }
        }
    }

    /// The difference from the bus map's identity, if it names one.
    fn identity_problem(&self, sub: u8, what: &str, value: u32) -> Option<String> {
        let e = self.job()?.expected?;
        let expected = match sub {
            1 => Some(e.vendor_id),
            2 => Some(e.product_code),
            3 => e.revision,
            _ => None,
        }?;
        (expected != value).then(|| {
            format!(
                "{what} (0x1018:{sub}): the bus map expects {expected:#010x}, the node reports {value:#010x}"
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use firmware_bridge::canopen::nmt::encode_heartbeat;

    fn commissioner() -> Commissioner {
        Commissioner::new(
            &BusMap::builtin(),
            Duration::ZERO,
            Duration::from_millis(50),
        )
        .unwrap()
    }

    /// Nothing goes out while it listens; a SYNC heard then (another master) ends it unsent.
    #[test]
    fn a_running_master_stops_it_before_anything_is_sent() {
        let mut c = commissioner();
        c.handle_timeout(Duration::from_millis(10));
        assert!(c.poll_transmit().is_none(), "silent while listening");
        c.handle_frame(
            &CanFrame::std(0x080, &[]).unwrap(),
            Duration::from_millis(20),
        );
        assert!(c.is_done());
        c.handle_timeout(LISTEN);
        assert!(c.poll_transmit().is_none());
        assert_eq!(
            c.result(String::new(), String::new()),
            Err(CommissionError::MasterRunning)
        );
    }

    /// After the listening it asks drive A its identity; a drive that never answers is named
    /// with the object, and a boot-up heard out of turn changes nothing.
    #[test]
    fn an_unanswered_identity_read_names_the_drive_and_the_object() {
        let mut c = commissioner();
        c.handle_timeout(LISTEN);
        let f = c.poll_transmit().expect("an SDO request");
        assert_eq!(f.std_id(), Some(0x601));
        assert_eq!(&f.payload()[1..4], &[0x18, 0x10, 1], "0x1018:1");
        let node = NodeId::new(1).unwrap();
        c.handle_frame(&encode_heartbeat(node, NmtState::BootUp), LISTEN);
        assert!(!c.is_done());
        c.handle_timeout(LISTEN + Duration::from_millis(60));
        assert!(c.is_done());
        let e = c
            .result(String::new(), String::new())
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("drive_a (node 1): vendor-ID (0x1018:1): no SDO response"),
            "{e}"
        );
    }
}
