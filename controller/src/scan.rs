//! `tbm bus scan`: which nodes answer on a bus, who they are, and whether that is what the bus map
//! expects (issue 18, point 2).
//!
//! A sans-IO core ([`Scanner`]) fed with frames and time: it first only listens for a while
//! (heartbeats give each node's NMT state; it sends nothing onto the bus then), then asks every node
//! id its device type and reads each expected, heard or answering node's identity over SDO (0x1000 device type, 0x1001 error register, 0x1008
//! name, 0x100A software version, 0x1017 heartbeat time, 0x1018:1..4 identity). It sends SDO reads
//! and the aborts of those left unanswered (CiA 301), never an NMT command: a scan leaves every
//! node in the state it found it. Whenever another master shows (a SYNC, an NMT command, an SDO
//! request), it stops asking at once and reports what it has. The report ([`ScanReport`]) compares each node with the
//! bus map: silent expected nodes, nodes the map does not name, a device profile other than the
//! node's kind (CiA 402 for a drive, CiA 404 for the sensor node) and a set error register are
//! named as problems.

use std::collections::BTreeMap;
use std::time::Duration;

use firmware_bridge::busmap::{BusMap, NodeKind, NodeRole};
use firmware_bridge::canopen::nmt::{NmtState, decode_heartbeat};
use firmware_bridge::canopen::node_id::{CobFunction, classify};
use firmware_bridge::canopen::sdo::client::{SdoClient, SdoDone, SdoError, SdoOp, TransferId};
use firmware_bridge::canopen::{NodeId, ObjectAddress};
use firmware_bridge::frame::CanFrame;
use serde::Serialize;

/// How long the scan listens before it asks anything: a few of the machine's 100 ms heartbeat
/// periods.
pub const DEFAULT_LISTEN: Duration = Duration::from_millis(350);

/// The least listening: two SYNC periods of 50 Hz (a running master is heard before the scan
/// asks anything, whatever `--listen-ms` says).
pub const MIN_LISTEN: Duration = Duration::from_millis(40);

/// The objects read of every node, in this order.
pub const OBJECTS: [(Field, ObjectAddress); 9] = [
    (Field::DeviceType, ObjectAddress::new(0x1000, 0)),
    (Field::ErrorRegister, ObjectAddress::new(0x1001, 0)),
    (Field::HeartbeatMs, ObjectAddress::new(0x1017, 0)),
    (Field::DeviceName, ObjectAddress::new(0x1008, 0)),
    (Field::SoftwareVersion, ObjectAddress::new(0x100A, 0)),
    (Field::VendorId, ObjectAddress::new(0x1018, 1)),
    (Field::ProductCode, ObjectAddress::new(0x1018, 2)),
    (Field::Revision, ObjectAddress::new(0x1018, 3)),
    (Field::Serial, ObjectAddress::new(0x1018, 4)),
];

/// One read object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Field {
    /// 0x1000.
    DeviceType,
    /// 0x1001.
    ErrorRegister,
    /// 0x1017, the producer heartbeat time (0: none; the master sets it at start-up).
    HeartbeatMs,
    /// 0x1008.
    DeviceName,
    /// 0x100A.
    SoftwareVersion,
    /// 0x1018:1.
    VendorId,
    /// 0x1018:2.
    ProductCode,
    /// 0x1018:3.
    Revision,
    /// 0x1018:4.
    Serial,
}

/// The device profile (low 16 bits of 0x1000) a node of `kind` must report (`None`: any).
pub fn expected_profile(kind: NodeKind) -> Option<u16> {
    match kind {
        NodeKind::Drive => Some(402),
        NodeKind::Sensor => Some(404),
        NodeKind::Instrument => None,
    }
}

/// What the scan found of one node.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NodeReport {
    /// Node id.
    pub id: u8,
    /// Its role in the bus map (`None`: the map does not name this id).
    pub role: Option<NodeRole>,
    /// Its kind in the bus map.
    pub kind: Option<NodeKind>,
    /// Whether the map marks it as present only on the simulated plant's bus.
    pub simulation_only: bool,
    /// The NMT state of its last heartbeat (`None`: none heard).
    pub nmt: Option<String>,
    /// 0x1000.
    pub device_type: Option<u32>,
    /// 0x1001.
    pub error_register: Option<u8>,
    /// 0x1017, ms.
    pub heartbeat_ms: Option<u16>,
    /// 0x1008.
    pub device_name: Option<String>,
    /// 0x100A.
    pub software_version: Option<String>,
    /// 0x1018:1..4: vendor, product code, revision, serial.
    pub identity: [Option<u32>; 4],
    /// Objects that could not be read, with why.
    pub unread: Vec<(Field, String)>,
    /// Where the node differs from what the bus map expects, in the operator's words.
    pub problems: Vec<String>,
}

/// The scan's result: every expected or heard node, by id.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScanReport {
    /// The nodes.
    pub nodes: Vec<NodeReport>,
    /// A SYNC was heard while listening: a master runs this bus, so the scan asked nothing (its
    /// SDO requests would collide with the master's on the nodes' one SDO server) and reports
    /// the heartbeats only.
    pub master_running: bool,
}

impl ScanReport {
    /// Whether every node is what the map expects.
    pub fn is_ok(&self) -> bool {
        !self.master_running && self.nodes.iter().all(|n| n.problems.is_empty())
    }

    /// The report as a table for a terminal, one node per line and its problems under it.
    pub fn render(&self) -> String {
        let mut out = String::from(
            "node role         NMT              device type  vendor      product     revision    name (software)\n",
        );
        let hex = |v: Option<u32>| v.map_or("-".to_string(), |v| format!("{v:#010x}"));
        for n in &self.nodes {
            let role = n.role.map_or("(not in map)", NodeRole::name);
            let name = match (&n.device_name, &n.software_version) {
                (Some(d), Some(s)) => format!("{d} ({s})"),
                (Some(d), None) => d.clone(),
                (None, _) => "-".into(),
            };
            let nmt = match (&n.nmt, n.heartbeat_ms) {
                (Some(s), _) => s.clone(),
                (None, Some(0)) => "(heartbeat off)".into(),
                (None, _) => "no heartbeat".into(),
            };
            out.push_str(&format!(
                "{:>4} {role:<12} {nmt:<16} {:<12} {:<11} {:<11} {:<11} {name}\n",
                n.id,
                hex(n.device_type),
                hex(n.identity[0]),
                hex(n.identity[1]),
                hex(n.identity[2]),
            ));
            if let Some(e) = n.error_register.filter(|&e| e != 0) {
                out.push_str(&format!("     error register {e:#04x}\n"));
            }
            for p in &n.problems {
                out.push_str(&format!("     PROBLEM: {p}\n"));
            }
        }
        if self.master_running {
            out.push_str(
                "a master runs this bus (SYNC heard): only listened, no SDO read (stop it to scan)\n",
            );
        }
        out.push_str(if self.is_ok() {
            "every node is what the bus map expects\n"
        } else {
            "the bus differs from the bus map (PROBLEM lines above)\n"
        });
        out
    }
}

#[derive(Debug, Default)]
struct Found {
    nmt: Option<NmtState>,
    values: BTreeMap<Field, Result<Vec<u8>, SdoError>>,
}

/// The scan in progress.
#[derive(Debug)]
pub struct Scanner {
    map: BusMap,
    listen: Duration,
    listen_until: Duration,
    sdo_timeout: Duration,
    asked: bool,
    sync_heard: bool,
    found: BTreeMap<u8, Found>,
    clients: BTreeMap<u8, SdoClient>,
    fields: BTreeMap<(u8, u64), Field>,
    next: u64,
}

impl Scanner {
    /// A scan against `map`, listening until `start + listen`, each SDO read timing out after
    /// `sdo_timeout`.
    pub fn new(map: &BusMap, start: Duration, listen: Duration, sdo_timeout: Duration) -> Self {
        Self {
            map: map.clone(),
            listen: listen.max(MIN_LISTEN),
            listen_until: start + listen.max(MIN_LISTEN),
            sdo_timeout,
            asked: false,
            sync_heard: false,
            found: BTreeMap::new(),
            clients: BTreeMap::new(),
            fields: BTreeMap::new(),
            next: 0,
        }
    }

    /// A frame heard on the bus at `now`.
    pub fn handle_frame(&mut self, frame: &CanFrame, now: Duration) {
        let Some(cob) = frame.std_id() else {
            return;
        };
        match classify(cob) {
            Some(CobFunction::Heartbeat(node)) => {
                if let Ok(state) = decode_heartbeat(frame.payload()) {
                    self.found.entry(node.get()).or_default().nmt = Some(state);
                }
            }
            // Another master at work (its SYNC, an NMT command, an SDO request: the scan's own
            // frames are not heard back): the scan stops asking at once, whenever that is.
            Some(CobFunction::Sync | CobFunction::Nmt | CobFunction::SdoRequest(_)) => {
                self.stand_down(now);
            }
            Some(CobFunction::SdoResponse(node)) if !self.sync_heard => {
                if let Some(c) = self.clients.get_mut(&node.get()) {
                    let _ = c.handle_response(frame.payload(), now);
                }
                self.collect(now);
            }
            _ => {}
        }
    }

    /// A master runs the bus: every read still to come is dropped unsent (its SDO requests and
    /// the scan's would meet on the nodes' one SDO server); what was read is kept.
    fn stand_down(&mut self, now: Duration) {
        if self.sync_heard {
            return;
        }
        self.sync_heard = true;
        for c in self.clients.values_mut() {
            c.cancel_all();
            while c.poll_transmit().is_some() {}
        }
        self.collect(now);
        for n in &self.map.nodes {
            self.found.entry(n.id).or_default();
        }
    }

    /// Time passed: the listening ends, SDO reads time out.
    pub fn handle_timeout(&mut self, now: Duration) {
        if self.sync_heard {
            self.asked = true;
            return;
        }
        if !self.asked && now >= self.listen_until {
            self.asked = true;
            // Every node id is asked its device type, as CANopen scanners do (python-canopen's
            // `NodeScanner.search`): a node whose heartbeat is still off (0x1017 = 0 until a
            // master sets it) answers that. Expected and heard nodes are asked everything.
            for id in NodeId::MIN..=NodeId::MAX {
                let Ok(node) = NodeId::new(id) else { continue };
                self.clients
                    .insert(id, SdoClient::new(node, self.sdo_timeout));
                let wanted =
                    self.map.nodes.iter().any(|n| n.id == id) || self.found.contains_key(&id);
                if wanted {
                    self.found.entry(id).or_default();
                    self.ask_all(id, now);
                } else {
                    self.ask(id, OBJECTS[0], now);
                }
            }
        }
        for c in self.clients.values_mut() {
            c.handle_timeout(now);
        }
        self.collect(now);
    }

    /// When [`handle_timeout`](Self::handle_timeout) is due next.
    pub fn poll_timeout(&self) -> Option<Duration> {
        if !self.asked {
            return Some(self.listen_until);
        }
        self.clients
            .values()
            .filter_map(SdoClient::poll_timeout)
            .min()
    }

    /// The next frame to send (SDO requests only).
    pub fn poll_transmit(&mut self) -> Option<CanFrame> {
        if self.sync_heard {
            return None;
        }
        self.clients.values_mut().find_map(SdoClient::poll_transmit)
    }

    /// Whether every read has finished (answered, aborted or timed out).
    pub fn is_done(&self) -> bool {
        self.asked
            && self
                .clients
                .values()
                .all(|c| !c.is_busy() && c.queued() == 0)
    }

    fn ask(&mut self, id: u8, (field, object): (Field, ObjectAddress), now: Duration) {
        if let Some(c) = self.clients.get_mut(&id) {
            self.next += 1;
            self.fields.insert((id, self.next), field);
            c.submit(TransferId(self.next), SdoOp::Read { object }, now);
        }
    }

    fn ask_all(&mut self, id: u8, now: Duration) {
        for object in OBJECTS {
            self.ask(id, object, now);
        }
    }

    /// Take the finished reads; a node that answered its device type unasked gets the rest.
    fn collect(&mut self, now: Duration) {
        let mut newcomers = Vec::new();
        for (&id, c) in self.clients.iter_mut() {
            while let Some(ev) = c.poll_event() {
                let Some(&field) = self.fields.get(&(id, ev.id.0)) else {
                    continue;
                };
                let value = ev.result.map(|d| match d {
                    SdoDone::Read(bytes) => bytes,
                    SdoDone::Written => Vec::new(),
                });
                let known = self.found.contains_key(&id);
                if !known && value.is_err() {
                    continue; // nobody there
                }
                if !known {
                    newcomers.push(id);
                }
                self.found
                    .entry(id)
                    .or_default()
                    .values
                    .insert(field, value);
            }
        }
        for id in newcomers {
            for object in &OBJECTS[1..] {
                self.ask(id, *object, now);
            }
        }
    }

    /// What was found, compared with the bus map.
    pub fn report(&self) -> ScanReport {
        let nodes = self
            .found
            .iter()
            .map(|(&id, f)| node_report(&self.map, id, f, self.sync_heard, self.listen))
            .collect();
        ScanReport {
            nodes,
            master_running: self.sync_heard,
        }
    }
}

fn node_report(
    map: &BusMap,
    id: u8,
    f: &Found,
    listened_only: bool,
    listened: Duration,
) -> NodeReport {
    let section = map.nodes.iter().find(|n| n.id == id);
    let int = |field| {
        f.values
            .get(&field)
            .and_then(|v| v.as_ref().ok())
            .and_then(|b| {
                (!b.is_empty() && b.len() <= 4).then(|| {
                    let mut w = [0u8; 4];
                    w[..b.len()].copy_from_slice(b);
                    u32::from_le_bytes(w)
                })
            })
    };
    let text = |field| {
        f.values.get(&field).and_then(|v| v.as_ref().ok()).map(|b| {
            String::from_utf8_lossy(b)
                .trim_end_matches('\0')
                .to_string()
        })
    };
    let unread: Vec<(Field, String)> = f
        .values
        .iter()
        .filter_map(|(field, v)| v.as_ref().err().map(|e| (*field, e.to_string())))
        .collect();
    let answered = f.values.values().any(Result::is_ok);
    let device_type = int(Field::DeviceType);
    let error_register = int(Field::ErrorRegister).and_then(|v| u8::try_from(v).ok());
    let heartbeat_ms = int(Field::HeartbeatMs).and_then(|v| u16::try_from(v).ok());
    let sized = |field: Field, bytes: usize| {
        f.values
            .get(&field)
            .and_then(|v| v.as_ref().ok())
            .filter(|b| b.len() > bytes && b[bytes..].iter().any(|&x| x != 0))
            .map(|b| {
                format!(
                    "node {id}: {field:?} is {} bytes, {b:02x?}; CiA 301 says {bytes}",
                    b.len()
                )
            })
    };
    let mut problems: Vec<String> = [
        sized(Field::DeviceType, 4),
        sized(Field::ErrorRegister, 1),
        sized(Field::HeartbeatMs, 2),
    ]
    .into_iter()
    .flatten()
    .collect();
    match section {
        None if id == map.master.node_id => {}
        None => problems.push(format!(
            "node {id} answers but the bus map names no node {id}"
        )),
        Some(s) => {
            if f.nmt.is_none() && !answered && !listened_only {
                problems.push(if s.simulation_only {
                    format!(
                        "{} (node {id}, simulated plant only) does not answer: no heartbeat, no SDO reply",
                        s.name
                    )
                } else {
                    format!(
                        "{} (node {id}) does not answer: no heartbeat, no SDO reply",
                        s.name
                    )
                });
            }
            if let (Some(profile), Some(dt)) = (expected_profile(s.kind), device_type)
                && (dt & 0xFFFF) as u16 != profile
            {
                problems.push(format!(
                    "{} (node {id}) reports device profile {} (0x1000 = {dt:#010x}); a {} must be CiA {profile}",
                    s.name,
                    dt & 0xFFFF,
                    kind_word(s.kind)
                ));
            }
        }
    }
    if let Some(e) = error_register.filter(|&e| e != 0) {
        problems.push(format!(
            "node {id} reports an error: error register 0x1001 = {e:#04x}"
        ));
    }
    if let Some(s) = section
        && f.nmt.is_some()
        && !answered
        && !f.values.is_empty()
    {
        problems.push(format!(
            "{} (node {id}) sends heartbeats but answers no SDO read",
            s.name
        ));
    }
    if listened_only && f.nmt.is_none() {
        problems.push(format!("node {id}: no heartbeat heard"));
    }
    // Only where the scan listened for two of its periods.
    if let Some(period) = heartbeat_ms.filter(|&p| p > 0)
        && f.nmt.is_none()
        && Duration::from_millis(2 * u64::from(period)) <= listened
    {
        problems.push(format!(
            "node {id} should send a heartbeat every {period} ms (0x1017) but none was heard"
        ));
    }
    NodeReport {
        id,
        role: section.and_then(|s| NodeRole::from_name(&s.name)),
        kind: section.map(|s| s.kind),
        simulation_only: section.is_some_and(|s| s.simulation_only),
        nmt: f.nmt.map(|s| s.to_string()),
        device_type,
        error_register,
        heartbeat_ms,
        device_name: text(Field::DeviceName),
        software_version: text(Field::SoftwareVersion),
        identity: [
            int(Field::VendorId),
            int(Field::ProductCode),
            int(Field::Revision),
            int(Field::Serial),
        ],
        unread,
        problems,
    }
}

fn kind_word(kind: NodeKind) -> &'static str {
    match kind {
        NodeKind::Drive => "drive",
        NodeKind::Sensor => "sensor node",
        NodeKind::Instrument => "instrument",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use firmware_bridge::canopen::nmt::encode_heartbeat;
    use firmware_bridge::canopen::sdo::codec::{InitData, SdoResponse};

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    /// An expedited upload answer of `node` for the request in `req`.
    fn answer(node: u8, req: &CanFrame, value: &[u8]) -> CanFrame {
        let d = req.payload();
        let resp = SdoResponse::InitiateUpload {
            object: ObjectAddress::from_mux([d[1], d[2], d[3]]),
            data: InitData::expedited(value).unwrap(),
        };
        resp.to_frame(NodeId::new(node).unwrap())
    }

    /// It listens first (nothing sent), then reads every object of every expected or heard
    /// node; silence, a stranger, a wrong profile and a set error register are problems.
    #[test]
    fn a_scan_reports_each_node_against_the_map() {
        let map = BusMap::builtin();
        let mut s = Scanner::new(&map, ms(0), ms(350), ms(100));
        s.handle_timeout(ms(100));
        assert!(
            s.poll_transmit().is_none(),
            "nothing is sent while listening"
        );
        for id in [1, 2, 3, 42] {
            let node = NodeId::new(id).unwrap();
            s.handle_frame(&encode_heartbeat(node, NmtState::PreOperational), ms(120));
        }
        s.handle_timeout(ms(350));
        // Drive A answers everything as a CiA 402 drive, drive B as a CiA 404 device with an
        // error; the sensor node and 42 answer nothing; the instrument (10) is silent.
        for _ in 0..200 {
            let mut sent = Vec::new();
            while let Some(f) = s.poll_transmit() {
                sent.push(f);
            }
            for f in &sent {
                let node = (f.std_id().unwrap() - 0x600) as u8;
                let d = f.payload();
                let index = u16::from_le_bytes([d[1], d[2]]);
                let value: Vec<u8> = match (node, index) {
                    (1, 0x1000) => 0x0002_0192u32.to_le_bytes().to_vec(),
                    (2, 0x1000) => 0x000F_0194u32.to_le_bytes().to_vec(),
                    (2, 0x1001) => vec![0x11],
                    (1, 0x1001) => vec![0],
                    (1 | 2, 0x1017) => 100u16.to_le_bytes().to_vec(),
                    (1 | 2, 0x1008) => b"drv".to_vec(),
                    (1 | 2, _) => 7u32.to_le_bytes().to_vec(),
                    (50, 0x1000) => 0x0002_0192u32.to_le_bytes().to_vec(),
                    (50, 0x1008) => b"stranger".to_vec(),
                    _ => continue,
                };
                s.handle_frame(&answer(node, f, &value), ms(360));
            }
            if sent.is_empty() {
                break;
            }
        }
        s.handle_timeout(ms(2000));
        while s.poll_transmit().is_some() {}
        for t in (2000..10_000).step_by(100) {
            s.handle_timeout(ms(t));
            while s.poll_transmit().is_some() {}
        }
        assert!(s.is_done());
        let r = s.report();
        let ids: Vec<u8> = r.nodes.iter().map(|n| n.id).collect();
        assert_eq!(ids, [1, 2, 3, 10, 42, 50]);
        let node = |id| r.nodes.iter().find(|n| n.id == id).unwrap();
        assert!(node(1).problems.is_empty(), "{:?}", node(1));
        assert_eq!(node(1).device_name.as_deref(), Some("drv"));
        assert_eq!(node(1).nmt.as_deref(), Some("pre-operational"));
        assert_eq!(node(1).identity, [Some(7); 4]);
        let p2 = node(2).problems.join(" | ");
        assert!(
            p2.contains("device profile 404") && p2.contains("must be CiA 402"),
            "{p2}"
        );
        assert!(p2.contains("error register 0x1001 = 0x11"), "{p2}");
        // The sensor node heartbeats but its SDO times out: every object unread, said so.
        assert_eq!(node(3).unread.len(), OBJECTS.len(), "{:?}", node(3));
        assert!(
            node(3).problems[0].contains("answers no SDO read"),
            "{:?}",
            node(3)
        );
        assert!(
            node(10).problems[0].contains("does not answer"),
            "{:?}",
            node(10)
        );
        assert!(
            node(42).problems[0].contains("names no node 42"),
            "{:?}",
            node(42)
        );
        assert!(!r.is_ok());
        let text = r.render();
        assert!(
            text.contains("(not in map)") && text.contains("PROBLEM"),
            "{text}"
        );
    }

    /// A SYNC while listening means a master runs the bus: nothing is asked.
    #[test]
    fn a_running_master_is_left_alone() {
        let map = BusMap::builtin();
        let mut s = Scanner::new(&map, ms(0), ms(350), ms(100));
        s.handle_frame(
            &CanFrame::data(firmware_bridge::frame::std_id(0x080).unwrap(), &[]).unwrap(),
            ms(20),
        );
        let node = NodeId::new(1).unwrap();
        s.handle_frame(&encode_heartbeat(node, NmtState::Operational), ms(100));
        s.handle_timeout(ms(400));
        assert!(s.poll_transmit().is_none());
        assert!(s.is_done());
        let r = s.report();
        assert!(r.master_running && !r.is_ok());
        assert_eq!(r.nodes.len(), 4);
        assert_eq!(r.nodes[0].nmt.as_deref(), Some("operational"));
        assert!(r.nodes[0].problems.is_empty(), "{:?}", r.nodes[0]);
        assert!(r.render().contains("a master runs this bus"));
    }

    /// A master that starts while the scan is asking (its NMT command or SDO request) stops
    /// the scan at once: nothing more is sent, what was read is kept.
    #[test]
    fn a_master_starting_mid_scan_stops_it() {
        for intruder in [
            CanFrame::data(firmware_bridge::frame::std_id(0x000).unwrap(), &[0x81, 0]).unwrap(),
            CanFrame::data(
                firmware_bridge::frame::std_id(0x601).unwrap(),
                &[0x40, 0, 0x10, 0, 0, 0, 0, 0],
            )
            .unwrap(),
            CanFrame::data(firmware_bridge::frame::std_id(0x080).unwrap(), &[]).unwrap(),
        ] {
            let map = BusMap::builtin();
            let mut s = Scanner::new(&map, ms(0), ms(350), ms(100));
            s.handle_timeout(ms(350));
            let first = s.poll_transmit().expect("asking");
            s.handle_frame(&answer(1, &first, &0x0002_0192u32.to_le_bytes()), ms(355));
            s.handle_frame(&intruder, ms(356));
            assert!(
                s.poll_transmit().is_none(),
                "{intruder:?}: nothing more is sent"
            );
            s.handle_timeout(ms(5000));
            assert!(s.poll_transmit().is_none());
            assert!(s.is_done());
            let r = s.report();
            assert!(r.master_running);
            let d = r.nodes.iter().find(|n| n.id == 1).unwrap();
            assert_eq!(d.device_type, Some(0x0002_0192), "kept: {d:?}");
        }
    }

    /// The master's own heartbeat is not a stranger; a value longer than its object is a
    /// problem, not a truncated number.
    #[test]
    fn the_master_is_no_stranger_and_sizes_are_checked() {
        let map = BusMap::builtin();
        let mut s = Scanner::new(&map, ms(0), ms(350), ms(100));
        let master = NodeId::new(map.master.node_id).unwrap();
        s.handle_frame(&encode_heartbeat(master, NmtState::Operational), ms(10));
        s.handle_timeout(ms(350));
        let mut sent = Vec::new();
        while let Some(f) = s.poll_transmit() {
            sent.push(f);
        }
        for f in &sent {
            let node = (f.std_id().unwrap() - 0x600) as u8;
            if node == 1 {
                s.handle_frame(&answer(1, f, &0x0002_0192u32.to_le_bytes()), ms(360));
            }
        }
        let mut more = Vec::new();
        while let Some(f) = s.poll_transmit() {
            more.push(f);
        }
        let er = more
            .iter()
            .find(|f| f.payload()[1] == 0x01 && f.payload()[2] == 0x10)
            .unwrap();
        s.handle_frame(&answer(1, er, &[0x00, 0x01]), ms(370));
        let r = s.report();
        let m = r.nodes.iter().find(|n| n.id == map.master.node_id).unwrap();
        assert!(m.problems.is_empty(), "{m:?}");
        let d = r.nodes.iter().find(|n| n.id == 1).unwrap();
        assert_eq!(d.error_register, None, "{d:?}");
        assert!(
            d.problems
                .iter()
                .any(|p| p.contains("ErrorRegister is 2 bytes")),
            "{d:?}"
        );
    }
}
