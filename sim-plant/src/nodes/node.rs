//! [`CanopenNode`]: the CiA 301 slave side every emulated node shares, around an
//! [`Application`] (the drive, the sensor node, the instrument).
//!
//! It owns NMT (boot-up, Pre-operational / Operational / Stopped, reset node and reset
//! communication), the heartbeat producer (0x1017) and consumer (0x1016, with the
//! communication-error behaviour 0x1029:1 and EMCY 0x8130 on a loss), the SDO server, the PDOs of
//! the bus map (communication and mapping objects 0x1400/0x1600/0x1800/0x1A00, read-only), EMCY
//! production, the identity objects, and the store of parameters (0x1010 "save" keeps every
//! settable parameter, taken back at each reset as a drive's non-volatile memory gives them;
//! 0x1011 "load" brings back the defaults from the next reset on). RPDOs are latched when they arrive and applied on the
//! next SYNC, the controlword (0x6040) after the other fields; TPDOs are sampled and sent on
//! SYNC (transmission types 1..=240 every n-th SYNC; 0, 254 and 255 on a change, checked at each
//! SYNC: no inhibit or event timer yet). PDOs flow only in Operational. Sans-IO: frames and
//! `now` in, frames out.

use std::collections::VecDeque;
use std::time::Duration;

use firmware_bridge::busmap::{Direction, NodeSection};
use firmware_bridge::canopen::NodeId;
use firmware_bridge::canopen::ObjectAddress;
use firmware_bridge::canopen::emcy::{Emergency, ErrorRegister};
use firmware_bridge::canopen::heartbeat::{HeartbeatConsumer, HeartbeatEvent, HeartbeatProducer};
use firmware_bridge::canopen::nmt::{
    NmtCommand, NmtState, NmtTarget, decode_heartbeat, decode_nmt, encode_heartbeat,
};
use firmware_bridge::canopen::node_id::{COB_NMT, COB_SYNC, heartbeat_cob_id, sdo_request_cob_id};
use firmware_bridge::canopen::pdo::{PdoBytes, PdoMapping};
use firmware_bridge::canopen::sdo::AbortCode;
use firmware_bridge::cia402::{
    LOAD_SIGNATURE, RESTORE_DEFAULT_PARAMETERS, SAVE_SIGNATURE, STORE_PARAMETERS,
};
use firmware_bridge::frame::{CanFrame, FrameKind};

use super::od::{Access, DataType as T, Entry, Value, check_write, finish_table, lookup};
use super::sdo_server::{SdoServer, SdoStep};

/// EMCY: life guard or heartbeat error (CiA 301 table 21).
pub const EMCY_HEARTBEAT: u16 = 0x8130;
/// EMCY: PDO not processed due to length error.
pub const EMCY_PDO_LENGTH: u16 = 0x8210;
/// EMCY: PDO length exceeded.
pub const EMCY_PDO_TOO_LONG: u16 = 0x8220;
/// EMCY: unexpected SYNC data length.
pub const EMCY_SYNC_LENGTH: u16 = 0x8240;
/// EMCY: error reset or no error (sent when an error is over; its register shows what is left).
pub const EMCY_ERROR_RESET: u16 = 0x0000;

/// The communication errors a node has (CiA 301 error register bit 4), each over with an EMCY
/// 0x0000 (besides an RPDO's length error, kept on the PDO).
#[derive(Debug, Clone, Copy, Default)]
struct CommErrors {
    /// The master's heartbeat is lost (0x8130), until it is heard again.
    heartbeat: bool,
    /// A SYNC with data came (0x8240), until a plain SYNC.
    sync_length: bool,
}
/// Controlword (CiA 402-2 §8.4.1): applied after the other fields of its PDO.
pub const CONTROLWORD: u16 = 0x6040;

/// What an application gets when it is called: the time and a place for emergencies.
#[derive(Debug, Default)]
pub struct Ctx {
    /// Now, as the caller's clock says.
    pub now: Duration,
    /// Emergency error codes to send, with the error register bits to raise.
    pub emergencies: Vec<(u16, ErrorRegister)>,
}

impl Ctx {
    /// A context at `now`.
    pub fn at(now: Duration) -> Self {
        Self {
            now,
            emergencies: Vec::new(),
        }
    }

    /// Send an emergency with `code`.
    pub fn emcy(&mut self, code: u16, register: ErrorRegister) {
        self.emergencies.push((code, register));
    }
}

/// The device behind a node: its application objects (0x2000..=0x9FFF) and behaviour.
pub trait Application {
    /// Device type, object 0x1000 (low 16 bits: the device profile, e.g. 402).
    fn device_type(&self) -> u32;
    /// Manufacturer device name, object 0x1008.
    fn device_name(&self) -> &'static str;
    /// Product code, object 0x1018:2.
    fn product_code(&self) -> u32;
    /// The application's entries (outside 0x1000..=0x1FFF).
    fn entries(&self) -> Vec<Entry>;
    /// The value of one of its entries (`None`: not one of them).
    fn read(&self, object: ObjectAddress) -> Option<Value>;
    /// Write a value already checked against its entry's type, access and range.
    fn write(&mut self, object: ObjectAddress, value: i64, ctx: &mut Ctx) -> Result<(), AbortCode>;
    /// The error register, object 0x1001.
    fn error_register(&self) -> ErrorRegister;
    /// Called on each SYNC in Operational, after the RPDOs are applied, before TPDOs are sampled.
    fn on_sync(&mut self, ctx: &mut Ctx);
    /// The master's heartbeat was lost (after the EMCY 0x8130 went out).
    fn on_connection_lost(&mut self, ctx: &mut Ctx);
    /// NMT reset node: back to the power-on values.
    fn reset(&mut self);
}

#[derive(Debug, Clone)]
struct Pdo {
    number: u8,
    cob_id: u16,
    transmission: u8,
    mapping: PdoMapping,
    /// SYNCs counted towards the transmission type (TPDO).
    syncs: u8,
    /// Last bytes sent (TPDO, for the event-driven types).
    last: Option<PdoBytes>,
    /// Bytes latched since the last SYNC (RPDO).
    latched: Option<[u8; 8]>,
    /// A length error was reported and not yet cleared by a good PDO.
    length_error: bool,
}

/// Names of PDO mapping entries 1..=8.
const MAPPED: [&str; 8] = [
    "Mapped object 1",
    "Mapped object 2",
    "Mapped object 3",
    "Mapped object 4",
    "Mapped object 5",
    "Mapped object 6",
    "Mapped object 7",
    "Mapped object 8",
];

/// The communication profile area (CiA 301 §7.4.8): what a reset communication restores.
const COMMUNICATION_AREA: std::ops::RangeInclusive<u16> = 0x1000..=0x1FFF;

/// Power-on value of 0x1029:1: enter Pre-operational on a communication error (CiA 301 §7.5.2.32).
const COMM_ERROR_PRE_OPERATIONAL: u8 = 0;

/// Why a node could not be built from its bus map section.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("node {node}: {problem}")]
pub struct NodeError {
    /// The node's name.
    pub node: String,
    /// What is wrong.
    pub problem: String,
}

/// One emulated CANopen slave.
#[derive(Debug, Clone)]
pub struct CanopenNode<A> {
    id: NodeId,
    name: String,
    nmt: Option<NmtState>,
    heartbeat_ms: u16,
    producer: HeartbeatProducer,
    consumer_word: u32,
    consumer: Option<HeartbeatConsumer>,
    comm_error: u8,
    comm_errors: CommErrors,
    sdo: SdoServer,
    tpdos: Vec<Pdo>,
    rpdos: Vec<Pdo>,
    entries: Vec<Entry>,
    tx: VecDeque<CanFrame>,
    /// What 0x1010 stored, taken back at every reset.
    stored: Vec<StoredParameter>,
    /// The store changed since [`CanopenNode::take_store_change`].
    store_changed: bool,
    app: A,
}

/// One parameter a node stored on command (0x1010 "save"), as its non-volatile memory holds it.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoredParameter {
    /// Object.
    pub index: u16,
    /// Sub-index.
    pub sub: u8,
    /// Its bytes, little-endian.
    pub bytes: Vec<u8>,
}

impl StoredParameter {
    /// Its object (the file keeps `index` and `sub` as two keys).
    pub fn object(&self) -> ObjectAddress {
        ObjectAddress::new(self.index, self.sub)
    }
}

impl<A: Application> CanopenNode<A> {
    /// The node of a bus map section around `app`; powered off until [`boot`](Self::boot).
    pub fn new(section: &NodeSection, app: A) -> Result<Self, NodeError> {
        let err = |problem: String| NodeError {
            node: section.name.clone(),
            problem,
        };
        let id = section
            .node_id()
            .ok_or_else(|| err(format!("id {} out of range", section.id)))?;
        let pdos = |dir: Direction, list: &[firmware_bridge::busmap::PdoSection]| {
            list.iter()
                .map(|p| {
                    Ok(Pdo {
                        number: p.number,
                        cob_id: p
                            .resolved_cob_id(id, dir)
                            .ok_or_else(|| err(format!("PDO {} has no COB-ID", p.number)))?,
                        transmission: p.transmission,
                        mapping: p.mapping().map_err(|e| err(e.to_string()))?,
                        syncs: 0,
                        last: None,
                        latched: None,
                        length_error: false,
                    })
                })
                .collect::<Result<Vec<_>, NodeError>>()
        };
        let tpdos = pdos(Direction::Tpdo, &section.tpdo)?;
        let rpdos = pdos(Direction::Rpdo, &section.rpdo)?;
        for p in tpdos.iter().chain(&rpdos) {
            if !(1..=4).contains(&p.number) {
                return Err(err(format!("PDO number {} outside 1..=4", p.number)));
            }
        }
        let mut entries = comm_entries(&tpdos, &rpdos);
        let app_entries = app.entries();
        for e in &app_entries {
            if (0x1000..=0x1FFF).contains(&e.index) {
                return Err(err(format!(
                    "application entry {:#06x} is in the communication area",
                    e.index
                )));
            }
        }
        entries.extend(app_entries);
        let entries = finish_table(entries);
        for p in tpdos.iter().chain(&rpdos) {
            for m in p.mapping.entries() {
                match lookup(&entries, m.object) {
                    Ok(e) if e.pdo => {}
                    _ => {
                        return Err(err(format!(
                            "PDO {} maps {} which is not a mappable object",
                            p.number, m.object
                        )));
                    }
                }
            }
        }
        Ok(Self {
            id,
            name: section.name.clone(),
            nmt: None,
            heartbeat_ms: 0,
            producer: HeartbeatProducer::new(id, Duration::ZERO, NmtState::PreOperational),
            consumer_word: 0,
            consumer: None,
            comm_error: COMM_ERROR_PRE_OPERATIONAL,
            comm_errors: CommErrors::default(),
            sdo: SdoServer::new(),
            tpdos,
            rpdos,
            entries,
            tx: VecDeque::new(),
            stored: Vec::new(),
            store_changed: false,
            app,
        })
    }

    /// The node id.
    pub fn id(&self) -> NodeId {
        self.id
    }

    /// The bus map name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The NMT state (`None` before boot).
    pub fn nmt_state(&self) -> Option<NmtState> {
        self.nmt
    }

    /// The object dictionary table.
    pub fn entries(&self) -> &[Entry] {
        &self.entries
    }

    /// The application.
    pub fn app(&self) -> &A {
        &self.app
    }

    /// Call the application (fault injection, physics coupling) with a context at `now`; its
    /// emergencies are sent.
    pub fn with_app<R>(&mut self, now: Duration, f: impl FnOnce(&mut A, &mut Ctx) -> R) -> R {
        let mut ctx = Ctx::at(now);
        let r = f(&mut self.app, &mut ctx);
        self.flush(ctx);
        r
    }

    /// Power off and on again: the application's state and the communication settings back to
    /// their power-on values, then what the node stored, then [`Self::boot`] (the `reboot`
    /// fault; as NMT Reset Node).
    pub fn power_cycle(&mut self, now: Duration) {
        self.app.reset();
        self.restore_stored(now, |index| !COMMUNICATION_AREA.contains(&index));
        self.boot(now);
    }

    /// Power on (or reset communication): the communication settings back to their power-on
    /// values and what the node stored of them, the boot-up message, Pre-operational.
    pub fn boot(&mut self, now: Duration) {
        self.reset_communication();
        self.restore_stored(now, |index| COMMUNICATION_AREA.contains(&index));
        self.tx
            .push_back(encode_heartbeat(self.id, NmtState::BootUp));
        self.set_nmt(NmtState::PreOperational);
        self.restart_producer(now);
    }

    /// Power on: the application's stored parameters written back (before [`Self::boot`], which
    /// does the communication's).
    pub fn restore_application(&mut self, now: Duration) {
        self.restore_stored(now, |index| !COMMUNICATION_AREA.contains(&index));
    }

    /// What the node stored (0x1010), in the order it took them.
    pub fn stored(&self) -> &[StoredParameter] {
        &self.stored
    }

    /// Give the node what its memory held (a plant restarted with its store): in force from the
    /// next [`Self::power_cycle`] or [`Self::boot`] on.
    pub fn set_stored(&mut self, stored: Vec<StoredParameter>) {
        self.stored = stored;
    }

    /// Whether the store changed (a save or a restore of the defaults) since the last call.
    pub fn take_store_change(&mut self) -> bool {
        std::mem::take(&mut self.store_changed)
    }

    /// 0x1010:1 "save": every parameter the master may set (readable and writable, and not
    /// process data: nothing mapped into one of the node's PDOs), as it is now.
    fn save_parameters(&mut self) {
        let mapped: Vec<ObjectAddress> = self
            .tpdos
            .iter()
            .chain(&self.rpdos)
            .flat_map(|p| p.mapping.entries().iter().map(|m| m.object))
            .collect();
        let keys: Vec<ObjectAddress> = self
            .entries
            .iter()
            .filter(|e| e.access.readable() && e.access.writable())
            .filter(|e| !mapped.contains(&e.object()))
            .filter(|e| ![STORE_PARAMETERS, RESTORE_DEFAULT_PARAMETERS].contains(&e.index))
            .map(Entry::object)
            .collect();
        self.stored = keys
            .into_iter()
            .filter_map(|object| {
                let bytes = self.read_bytes(object).ok()?;
                Some(StoredParameter {
                    index: object.index,
                    sub: object.sub,
                    bytes,
                })
            })
            .collect();
        self.store_changed = true;
    }

    /// Write back the stored parameters whose index `which` selects (a value the table refuses
    /// now is left at its default).
    fn restore_stored(&mut self, now: Duration, which: impl Fn(u16) -> bool) {
        let stored = std::mem::take(&mut self.stored);
        for p in stored.iter().filter(|p| which(p.index)) {
            let _ = self.write_bytes(p.object(), &p.bytes, now);
        }
        self.stored = stored;
    }

    fn reset_communication(&mut self) {
        self.heartbeat_ms = 0;
        self.consumer_word = 0;
        self.consumer = None;
        self.comm_error = COMM_ERROR_PRE_OPERATIONAL;
        self.comm_errors = CommErrors::default();
        self.sdo.reset();
        for p in self.tpdos.iter_mut().chain(self.rpdos.iter_mut()) {
            p.syncs = 0;
            p.last = None;
            p.latched = None;
            p.length_error = false;
        }
    }

    fn set_nmt(&mut self, state: NmtState) {
        self.nmt = Some(state);
        self.producer.set_state(state);
    }

    fn restart_producer(&mut self, now: Duration) {
        let period = Duration::from_millis(u64::from(self.heartbeat_ms));
        let state = self.nmt.unwrap_or(NmtState::PreOperational);
        self.producer = HeartbeatProducer::new(self.id, period, state);
        self.producer.start(now + period);
    }

    /// Feed a frame seen on the bus at `now`. Never panics; what is not for this node is ignored.
    pub fn handle_frame(&mut self, frame: &CanFrame, now: Duration) {
        if self.nmt.is_none() {
            return;
        }
        let (FrameKind::Data, Some(cob)) = (frame.kind(), frame.std_id()) else {
            return;
        };
        let payload = frame.payload();
        if cob == COB_NMT {
            self.handle_nmt(payload, now);
        } else if cob == COB_SYNC {
            let bad_length = payload.len() > 1;
            if self.nmt == Some(NmtState::Operational) && bad_length != self.comm_errors.sync_length
            {
                self.comm_errors.sync_length = bad_length;
                let mut ctx = Ctx::at(now);
                if bad_length {
                    ctx.emcy(EMCY_SYNC_LENGTH, ErrorRegister::COMMUNICATION);
                } else {
                    ctx.emcy(EMCY_ERROR_RESET, ErrorRegister::empty());
                }
                self.flush(ctx);
            }
            self.on_sync(now);
        } else if cob == sdo_request_cob_id(self.id) {
            if matches!(
                self.nmt,
                Some(NmtState::PreOperational | NmtState::Operational)
            ) {
                self.handle_sdo(payload, now);
            }
        } else if let Some(c) = &mut self.consumer
            && cob == heartbeat_cob_id(c.node())
        {
            if let Ok(state) = decode_heartbeat(payload) {
                c.handle_heartbeat(state, now);
            }
            self.consumer_events(now);
        } else if let Some(i) = self.rpdos.iter().position(|p| p.cob_id == cob) {
            self.latch_rpdo(i, payload, now);
        }
    }

    fn handle_nmt(&mut self, payload: &[u8], now: Duration) {
        let Ok((command, target)) = decode_nmt(payload) else {
            return;
        };
        if let NmtTarget::Node(n) = target
            && n != self.id
        {
            return;
        }
        match command {
            NmtCommand::Start => self.set_nmt(NmtState::Operational),
            NmtCommand::Stop => self.set_nmt(NmtState::Stopped),
            NmtCommand::EnterPreOperational => self.set_nmt(NmtState::PreOperational),
            NmtCommand::ResetNode => self.power_cycle(now),
            NmtCommand::ResetCommunication => self.boot(now),
        }
    }

    fn latch_rpdo(&mut self, i: usize, payload: &[u8], now: Duration) {
        if self.nmt != Some(NmtState::Operational) {
            return;
        }
        let p = &mut self.rpdos[i];
        let dlc = p.mapping.dlc();
        let mut ctx = Ctx::at(now);
        if payload.len() < dlc {
            if !p.length_error {
                p.length_error = true;
                ctx.emcy(EMCY_PDO_LENGTH, ErrorRegister::COMMUNICATION);
            }
        } else {
            if payload.len() > dlc && !p.length_error {
                p.length_error = true;
                ctx.emcy(EMCY_PDO_TOO_LONG, ErrorRegister::COMMUNICATION);
            } else if payload.len() == dlc && p.length_error {
                p.length_error = false;
                ctx.emcy(EMCY_ERROR_RESET, ErrorRegister::empty());
            }
            let mut b = [0u8; 8];
            b[..dlc].copy_from_slice(&payload[..dlc]);
            p.latched = Some(b);
            if matches!(p.transmission, 254 | 255) {
                self.apply_rpdos(&mut ctx);
            }
        }
        self.flush(ctx);
    }

    /// Apply the latched RPDOs: every field but the controlword first, then the controlwords.
    fn apply_rpdos(&mut self, ctx: &mut Ctx) {
        let mut writes: Vec<(ObjectAddress, i64)> = Vec::new();
        for p in &mut self.rpdos {
            let Some(bytes) = p.latched.take() else {
                continue;
            };
            let Ok(raw) = p.mapping.unpack_raw(&bytes[..p.mapping.dlc()]) else {
                continue;
            };
            for (e, r) in p.mapping.entries().iter().zip(raw.iter().copied()) {
                writes.push((e.object, e.raw_to_int(r) as i64));
            }
        }
        writes.sort_by_key(|(object, _)| object.index == CONTROLWORD);
        for (object, v) in writes {
            // A PDO write of a bad value is dropped, as a drive drops it (no SDO to abort).
            if let Ok(e) = lookup(&self.entries, object)
                && v >= e.min
                && v <= e.max
            {
                let _ = self.app.write(object, v, ctx);
            }
        }
    }

    /// A SYNC at `now`: in Operational, apply the RPDOs, run the application's cycle, send the
    /// TPDOs due; in Pre-operational only the application's cycle runs (its values stay fresh
    /// for SDO reads); in Stopped nothing.
    pub fn on_sync(&mut self, now: Duration) {
        let operational = self.nmt == Some(NmtState::Operational);
        if !operational && self.nmt != Some(NmtState::PreOperational) {
            return;
        }
        let mut ctx = Ctx::at(now);
        if operational {
            self.apply_rpdos(&mut ctx);
        }
        self.app.on_sync(&mut ctx);
        self.flush(ctx);
        if !operational {
            return;
        }
        for i in 0..self.tpdos.len() {
            let p = &self.tpdos[i];
            let due = match p.transmission {
                1..=240 => p.syncs.saturating_add(1) >= p.transmission,
                _ => true,
            };
            let raw: Vec<u64> = p
                .mapping
                .entries()
                .iter()
                .map(|e| {
                    let v = self.app.read(e.object).map_or(0, |v| v.int());
                    v as u64
                })
                .collect();
            let Ok(bytes) = p.mapping.pack_raw(&raw) else {
                continue;
            };
            let p = &mut self.tpdos[i];
            let send = match p.transmission {
                1..=240 => due,
                _ => p.last != Some(bytes),
            };
            p.syncs = if due { 0 } else { p.syncs + 1 };
            if send {
                p.last = Some(bytes);
                if let Ok(f) = CanFrame::std(p.cob_id, bytes.as_bytes()) {
                    self.tx.push_back(f);
                }
            }
        }
    }

    fn handle_sdo(&mut self, payload: &[u8], now: Duration) {
        let response = match self.sdo.handle_request(payload) {
            SdoStep::Nothing => return,
            SdoStep::Respond(r) => r,
            SdoStep::Read { object } => {
                let r = self.read_bytes(object);
                self.sdo.complete_read(object, r)
            }
            SdoStep::Write { object, data } => {
                let r = self.write_bytes(object, &data, now);
                self.sdo.complete_write(object, r)
            }
        };
        self.tx.push_back(response.to_frame(self.id));
    }

    /// Read an object as the SDO server does (existence, access, bytes).
    pub fn read_bytes(&self, object: ObjectAddress) -> Result<Vec<u8>, AbortCode> {
        let e = lookup(&self.entries, object)?;
        if !e.access.readable() {
            return Err(AbortCode::WriteOnly);
        }
        Ok(self.value(object).to_bytes(e.dtype))
    }

    /// Write an object as the SDO server does (existence, access, length, range, device state).
    pub fn write_bytes(
        &mut self,
        object: ObjectAddress,
        data: &[u8],
        now: Duration,
    ) -> Result<(), AbortCode> {
        let e = lookup(&self.entries, object)?;
        let v = check_write(e, data)?;
        match (object.index, object.sub) {
            (0x1016, 1) => {
                self.consumer_word = v as u32;
                let node = ((v >> 16) & 0xFF) as u8;
                let ms = (v & 0xFFFF) as u64;
                self.consumer = match NodeId::new(node) {
                    Ok(n) if ms > 0 => Some(HeartbeatConsumer::new(n, Duration::from_millis(ms))),
                    _ => None,
                };
                Ok(())
            }
            (0x1017, 0) => {
                self.heartbeat_ms = v as u16;
                self.restart_producer(now);
                Ok(())
            }
            (0x1029, 1) => {
                self.comm_error = v as u8;
                Ok(())
            }
            (STORE_PARAMETERS, 1) if v as u32 == SAVE_SIGNATURE => {
                self.save_parameters();
                Ok(())
            }
            (RESTORE_DEFAULT_PARAMETERS, 1) if v as u32 == LOAD_SIGNATURE => {
                // CiA 301 §7.5.2.14: the defaults are in force after the next reset.
                self.stored.clear();
                self.store_changed = true;
                Ok(())
            }
            (STORE_PARAMETERS | RESTORE_DEFAULT_PARAMETERS, 1) => Err(AbortCode::CannotStore),
            _ => {
                let mut ctx = Ctx::at(now);
                let r = self.app.write(object, v, &mut ctx);
                self.flush(ctx);
                r
            }
        }
    }

    /// The value of any entry of the table.
    pub fn value(&self, object: ObjectAddress) -> Value {
        let ObjectAddress { index, sub } = object;
        let pdo = |list: &[Pdo], base: u16| {
            list.iter()
                .find(|p| base + u16::from(p.number) - 1 == index)
                .cloned()
        };
        let int = Value::Int;
        match index {
            0x1000 => int(i64::from(self.app.device_type())),
            0x1001 => int(i64::from(self.error_register().bits())),
            0x1008 => Value::Str(self.app.device_name().into()),
            0x1009 => Value::Str("1.0".into()),
            0x100A => Value::Str(env!("CARGO_PKG_VERSION").into()),
            0x1016 => int(if sub == 0 {
                1
            } else {
                i64::from(self.consumer_word)
            }),
            0x1017 => int(i64::from(self.heartbeat_ms)),
            0x1018 => int(match sub {
                0 => 4,
                2 => i64::from(self.app.product_code()),
                3 => 0x0001_0000,
                4 => i64::from(self.id.get()),
                _ => 0,
            }),
            // Sub 0: the highest sub-index; sub 1: saves / restores on command (bit 0).
            STORE_PARAMETERS | RESTORE_DEFAULT_PARAMETERS => int(1),
            0x1029 => int(if sub == 0 {
                1
            } else {
                i64::from(self.comm_error)
            }),
            0x1400..=0x1403 | 0x1800..=0x1803 => {
                let (list, base) = if index < 0x1800 {
                    (&self.rpdos, 0x1400)
                } else {
                    (&self.tpdos, 0x1800)
                };
                let p = pdo(list, base);
                int(match (sub, p) {
                    (0, _) => 5,
                    (1, Some(p)) => i64::from(p.cob_id),
                    (2, Some(p)) => i64::from(p.transmission),
                    _ => 0,
                })
            }
            0x1600..=0x1603 | 0x1A00..=0x1A03 => {
                let (list, base) = if index < 0x1A00 {
                    (&self.rpdos, 0x1600)
                } else {
                    (&self.tpdos, 0x1A00)
                };
                let Some(p) = pdo(list, base) else {
                    return int(0);
                };
                let m = p.mapping.entries();
                int(match sub {
                    0 => m.len() as i64,
                    s => m
                        .get(usize::from(s) - 1)
                        .map_or(0, |e| i64::from(e.mapping_word())),
                })
            }
            _ => self.app.read(object).unwrap_or(Value::Int(0)),
        }
    }

    /// When [`handle_timeout`](Self::handle_timeout) is due next.
    pub fn poll_timeout(&self) -> Option<Duration> {
        self.nmt?;
        let c = self.consumer.as_ref().and_then(|c| c.poll_timeout());
        [self.producer.poll_timeout(), c]
            .into_iter()
            .flatten()
            .min()
    }

    /// Run what is due at `now`: the own heartbeat, the master's heartbeat deadline.
    pub fn handle_timeout(&mut self, now: Duration) {
        if self.nmt.is_none() {
            return;
        }
        if let Some(f) = self.producer.handle_timeout(now) {
            self.tx.push_back(f);
        }
        if let Some(c) = &mut self.consumer {
            c.handle_timeout(now);
        }
        self.consumer_events(now);
    }

    fn consumer_events(&mut self, now: Duration) {
        let Some(c) = &mut self.consumer else {
            return;
        };
        let mut lost = false;
        let mut recovered = false;
        while let Some(e) = c.poll_event() {
            match e {
                HeartbeatEvent::Lost { node, .. } => {
                    tracing::warn!(
                        node = %self.name,
                        master = %node,
                        "heartbeat of the master lost: EMCY 0x8130 and the abort connection reaction"
                    );
                    lost = true;
                }
                HeartbeatEvent::Recovered { .. } => recovered = true,
                _ => {}
            }
        }
        if recovered && self.comm_errors.heartbeat && !lost {
            // The error is over (the reaction it caused, e.g. a drive's fault, stays).
            self.comm_errors.heartbeat = false;
            let mut ctx = Ctx::at(now);
            ctx.emcy(EMCY_ERROR_RESET, ErrorRegister::empty());
            self.flush(ctx);
        }
        if !lost {
            return;
        }
        self.comm_errors.heartbeat = true;
        let mut ctx = Ctx::at(now);
        ctx.emcy(EMCY_HEARTBEAT, ErrorRegister::COMMUNICATION);
        self.flush(ctx);
        let mut ctx = Ctx::at(now);
        self.app.on_connection_lost(&mut ctx);
        self.flush(ctx);
        if self.comm_error == 0 && self.nmt == Some(NmtState::Operational) {
            self.set_nmt(NmtState::PreOperational);
        } else if self.comm_error == 2 {
            self.set_nmt(NmtState::Stopped);
        }
    }

    fn flush(&mut self, ctx: Ctx) {
        if !matches!(
            self.nmt,
            Some(NmtState::PreOperational | NmtState::Operational)
        ) {
            return;
        }
        for (code, register) in ctx.emergencies {
            // The register the EMCY carries is the one 0x1001 reads from now on.
            let register = if code == EMCY_ERROR_RESET {
                self.error_register()
            } else {
                self.error_register() | register | ErrorRegister::GENERIC
            };
            let e = Emergency {
                code,
                register,
                manufacturer: [0; 5],
            };
            self.tx.push_back(e.to_frame(self.id));
        }
    }

    /// The error register, object 0x1001 (CiA 301 §7.5.2.2): the application's errors and the
    /// node's communication errors that are not over, with bit 0 (generic) whenever any is set.
    pub fn error_register(&self) -> ErrorRegister {
        let mut r = self.app.error_register();
        let c = self.comm_errors;
        if c.heartbeat || c.sync_length || self.rpdos.iter().any(|p| p.length_error) {
            r |= ErrorRegister::COMMUNICATION;
        }
        if !r.is_empty() {
            r |= ErrorRegister::GENERIC;
        }
        r
    }

    /// The next frame to send.
    #[must_use]
    pub fn poll_transmit(&mut self) -> Option<CanFrame> {
        self.tx.pop_front()
    }
}

/// The communication area of the dictionary (CiA 301 §7.5.2) for these PDOs.
fn comm_entries(tpdos: &[Pdo], rpdos: &[Pdo]) -> Vec<Entry> {
    use Access::{Const, Ro, Rw};
    let mut e = vec![
        Entry::new(0x1000, 0, "Device type", T::U32, Const),
        Entry::new(0x1001, 0, "Error register", T::U8, Ro).mappable(),
        Entry::new(0x1008, 0, "Manufacturer device name", T::Str, Const),
        Entry::new(0x1009, 0, "Manufacturer hardware version", T::Str, Const),
        Entry::new(0x100A, 0, "Manufacturer software version", T::Str, Const),
        Entry::new(STORE_PARAMETERS, 0, "Store parameters", T::U8, Const),
        Entry::new(STORE_PARAMETERS, 1, "Save all parameters", T::U32, Rw),
        Entry::new(
            RESTORE_DEFAULT_PARAMETERS,
            0,
            "Restore default parameters",
            T::U8,
            Const,
        ),
        Entry::new(
            RESTORE_DEFAULT_PARAMETERS,
            1,
            "Restore all default parameters",
            T::U32,
            Rw,
        ),
        Entry::new(0x1016, 0, "Consumer heartbeat time", T::U8, Const),
        Entry::new(0x1016, 1, "Consumer heartbeat time 1", T::U32, Rw),
        Entry::new(0x1017, 0, "Producer heartbeat time", T::U16, Rw),
        Entry::new(0x1018, 0, "Identity object", T::U8, Const),
        Entry::new(0x1018, 1, "Vendor-ID", T::U32, Const),
        Entry::new(0x1018, 2, "Product code", T::U32, Const),
        Entry::new(0x1018, 3, "Revision number", T::U32, Const),
        Entry::new(0x1018, 4, "Serial number", T::U32, Const),
        Entry::new(0x1029, 0, "Error behaviour", T::U8, Const),
        Entry::new(0x1029, 1, "Communication error", T::U8, Rw).range(0, 2),
    ];
    for (list, comm, map, comm_name, map_name) in [
        (
            rpdos,
            0x1400u16,
            0x1600u16,
            "RPDO communication parameter",
            "RPDO mapping parameter",
        ),
        (
            tpdos,
            0x1800,
            0x1A00,
            "TPDO communication parameter",
            "TPDO mapping parameter",
        ),
    ] {
        for p in list {
            let c = comm + u16::from(p.number) - 1;
            let m = map + u16::from(p.number) - 1;
            e.push(Entry::new(c, 0, comm_name, T::U8, Const));
            e.push(Entry::new(c, 1, "COB-ID used by PDO", T::U32, Ro));
            e.push(Entry::new(c, 2, "Transmission type", T::U8, Ro));
            e.push(Entry::new(c, 3, "Inhibit time", T::U16, Ro));
            e.push(Entry::new(c, 5, "Event timer", T::U16, Ro));
            e.push(Entry::new(m, 0, map_name, T::U8, Ro));
            for (k, name) in MAPPED.iter().enumerate().take(p.mapping.entries().len()) {
                e.push(Entry::new(m, k as u8 + 1, name, T::U32, Ro));
            }
        }
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nodes::builtin_drive_a;
    use firmware_bridge::canopen::nmt::encode_nmt;
    use firmware_bridge::canopen::sdo::SdoRequest;

    fn frames<A: Application>(n: &mut CanopenNode<A>) -> Vec<String> {
        std::iter::from_fn(|| n.poll_transmit())
            .map(|f| f.to_string())
            .collect()
    }

    fn sync() -> CanFrame {
        CanFrame::std(0x080, &[]).unwrap()
    }

    #[test]
    fn pdos_only_in_operational_sdo_not_in_stopped() {
        let mut n = builtin_drive_a().unwrap();
        let t = Duration::ZERO;
        assert_eq!(frames(&mut n), ["701#00"]);
        n.handle_frame(&sync(), t);
        assert!(frames(&mut n).is_empty(), "no TPDO in Pre-operational");
        n.handle_frame(&encode_nmt(NmtCommand::Start, NmtTarget::All), t);
        n.handle_frame(&sync(), t);
        let f = frames(&mut n);
        assert_eq!(f.len(), 2, "{f:?}");
        assert!(f[0].starts_with("181#") && f[1].starts_with("281#"));
        let read = SdoRequest::InitiateUpload {
            object: ObjectAddress::new(0x6041, 0),
        }
        .to_frame(n.id());
        n.handle_frame(&read, t);
        assert_eq!(frames(&mut n).len(), 1);
        // An NMT command for another node changes nothing.
        let other = NmtTarget::Node(NodeId::new(2).unwrap());
        n.handle_frame(&encode_nmt(NmtCommand::Stop, other), t);
        assert_eq!(n.nmt_state(), Some(NmtState::Operational));
        n.handle_frame(&encode_nmt(NmtCommand::Stop, NmtTarget::All), t);
        n.handle_frame(&sync(), t);
        n.handle_frame(&read, t);
        assert!(frames(&mut n).is_empty(), "stopped: no PDO, no SDO");
        // Heartbeats go on in Stopped, with its state.
        n.write_bytes(ObjectAddress::new(0x1017, 0), &[0, 0], t)
            .unwrap_or(());
        n.handle_frame(
            &encode_nmt(NmtCommand::EnterPreOperational, NmtTarget::All),
            t,
        );
        n.write_bytes(ObjectAddress::new(0x1017, 0), &100u16.to_le_bytes(), t)
            .unwrap();
        n.handle_frame(&encode_nmt(NmtCommand::Stop, NmtTarget::All), t);
        n.handle_timeout(Duration::from_millis(100));
        assert_eq!(frames(&mut n), ["701#04"]);
    }

    /// The master (node 0x7F) heartbeats at `t` ms; drive A consumes it with 100 ms.
    fn consuming_drive(abort_connection_option: i16) -> CanopenNode<super::super::drive::DriveApp> {
        let mut n = builtin_drive_a().unwrap();
        let t = Duration::ZERO;
        n.write_bytes(
            ObjectAddress::new(0x6007, 0),
            &abort_connection_option.to_le_bytes(),
            t,
        )
        .unwrap();
        n.write_bytes(
            ObjectAddress::new(0x1016, 1),
            &((0x7Fu32 << 16) | 100).to_le_bytes(),
            t,
        )
        .unwrap();
        n.handle_frame(&encode_nmt(NmtCommand::Start, NmtTarget::All), t);
        n.handle_frame(&CanFrame::std(0x77F, &[0x05]).unwrap(), t);
        let _ = frames(&mut n);
        n
    }

    /// 0x1010 "save" keeps the parameters across a reset node and a power cycle, process data
    /// excepted; 0x1011 "load" brings back the defaults from the next reset on; a wrong
    /// signature is refused.
    #[test]
    fn stored_parameters_survive_resets_until_the_defaults_are_restored() {
        let mut n = builtin_drive_a().unwrap();
        let t = Duration::ZERO;
        let read = |n: &CanopenNode<_>, i, s| n.read_bytes(ObjectAddress::new(i, s)).unwrap();
        n.write_bytes(ObjectAddress::new(0x6072, 0), &800u16.to_le_bytes(), t)
            .unwrap();
        n.write_bytes(ObjectAddress::new(0x1017, 0), &100u16.to_le_bytes(), t)
            .unwrap();
        n.write_bytes(ObjectAddress::new(0x607D, 1), &(-5000i32).to_le_bytes(), t)
            .unwrap();
        assert_eq!(
            n.write_bytes(ObjectAddress::new(STORE_PARAMETERS, 1), b"nope", t),
            Err(AbortCode::CannotStore)
        );
        n.write_bytes(ObjectAddress::new(STORE_PARAMETERS, 1), b"save", t)
            .unwrap();
        assert!(n.take_store_change());
        assert!(
            n.stored()
                .iter()
                .all(|p| p.index != 0x6040 && p.index != 0x607A),
            "no process data"
        );
        n.write_bytes(ObjectAddress::new(0x6072, 0), &600u16.to_le_bytes(), t)
            .unwrap();
        n.handle_frame(&encode_nmt(NmtCommand::ResetNode, NmtTarget::All), t);
        assert_eq!(read(&n, 0x6072, 0), 800u16.to_le_bytes());
        assert_eq!(read(&n, 0x1017, 0), 100u16.to_le_bytes());
        assert_eq!(read(&n, 0x607D, 1), (-5000i32).to_le_bytes());
        n.power_cycle(t);
        assert_eq!(read(&n, 0x6072, 0), 800u16.to_le_bytes());
        // Restore: still in force until the next reset, the defaults after it.
        n.write_bytes(
            ObjectAddress::new(RESTORE_DEFAULT_PARAMETERS, 1),
            b"load",
            t,
        )
        .unwrap();
        assert!(n.take_store_change());
        assert_eq!(read(&n, 0x6072, 0), 800u16.to_le_bytes());
        n.handle_frame(&encode_nmt(NmtCommand::ResetNode, NmtTarget::All), t);
        assert_eq!(read(&n, 0x6072, 0), 1000u16.to_le_bytes());
        assert_eq!(read(&n, 0x1017, 0), 0u16.to_le_bytes());
    }

    fn master_heartbeat(n: &mut CanopenNode<super::super::drive::DriveApp>, ms: u64) {
        n.handle_frame(
            &CanFrame::std(0x77F, &[0x05]).unwrap(),
            Duration::from_millis(ms),
        );
    }

    fn error_register(n: &CanopenNode<super::super::drive::DriveApp>) -> i64 {
        match n.value(ObjectAddress::new(0x1001, 0)) {
            Value::Int(v) => v,
            other => panic!("0x1001 reads {other:?}"),
        }
    }

    /// CiA 301 §7.2.7: the error register reads what the last EMCY said, and an error that is over
    /// is followed by EMCY 0x0000 with the register left.
    #[test]
    fn a_lost_master_heartbeat_sets_the_error_register_until_it_is_back() {
        // 0x6007 = 3: quick stop, no fault of the drive's own.
        let mut n = consuming_drive(3);
        assert_eq!(error_register(&n), 0);
        n.handle_timeout(Duration::from_millis(150));
        assert_eq!(
            frames(&mut n)[0],
            "081#3081110000000000",
            "EMCY 0x8130, register 0x11"
        );
        assert_eq!(error_register(&n), 0x11, "0x1001 as the EMCY said");
        master_heartbeat(&mut n, 200);
        assert_eq!(
            frames(&mut n),
            ["081#0000000000000000"],
            "error reset, nothing left"
        );
        assert_eq!(error_register(&n), 0);
    }

    #[test]
    fn a_fault_the_loss_caused_stays_in_the_register_until_it_is_reset() {
        // 0x6007 = 1: the drive faults with 0x8130.
        let mut n = consuming_drive(1);
        n.handle_timeout(Duration::from_millis(150));
        assert_eq!(frames(&mut n)[0], "081#3081110000000000");
        assert_eq!(error_register(&n), 0x11);
        master_heartbeat(&mut n, 200);
        // The loss is over, the drive's fault is not: the reset says what is left.
        assert_eq!(frames(&mut n), ["081#0000110000000000"]);
        assert_eq!(error_register(&n), 0x11);
        // Fault reset (controlword bit 7): nothing left.
        n.write_bytes(
            ObjectAddress::new(0x6040, 0),
            &0x0080u16.to_le_bytes(),
            Duration::from_millis(220),
        )
        .unwrap();
        assert!(
            frames(&mut n).contains(&"081#0000000000000000".to_string()),
            "error reset after the fault reset"
        );
        assert_eq!(error_register(&n), 0);
    }

    #[test]
    fn a_good_pdo_after_a_length_error_resets_it() {
        let mut n = builtin_drive_a().unwrap();
        let t = Duration::ZERO;
        n.handle_frame(&encode_nmt(NmtCommand::Start, NmtTarget::All), t);
        let _ = frames(&mut n);
        n.handle_frame(&CanFrame::std(0x201, &[1, 2, 3]).unwrap(), t);
        assert_eq!(frames(&mut n), ["081#1082110000000000"]);
        assert_eq!(n.value(ObjectAddress::new(0x1001, 0)), Value::Int(0x11));
        n.handle_frame(&CanFrame::std(0x201, &[0; 8]).unwrap(), t);
        assert_eq!(frames(&mut n), ["081#0000000000000000"]);
        assert_eq!(n.value(ObjectAddress::new(0x1001, 0)), Value::Int(0));
    }

    #[test]
    fn bad_rpdo_and_sync_lengths_give_emcy() {
        let mut n = builtin_drive_a().unwrap();
        let t = Duration::ZERO;
        n.handle_frame(&encode_nmt(NmtCommand::Start, NmtTarget::All), t);
        let _ = frames(&mut n);
        n.handle_frame(&CanFrame::std(0x201, &[1, 2, 3]).unwrap(), t);
        n.handle_frame(&CanFrame::std(0x201, &[1, 2, 3]).unwrap(), t);
        assert_eq!(frames(&mut n), ["081#1082110000000000"], "once, 0x8210");
        n.handle_frame(&CanFrame::std(0x080, &[1, 2]).unwrap(), t);
        let f = frames(&mut n);
        assert_eq!(f[0], "081#4082110000000000", "0x8240");
    }

    #[test]
    fn rpdo_applies_on_sync_with_the_controlword_last() {
        let mut n = builtin_drive_a().unwrap();
        let t = Duration::ZERO;
        n.handle_frame(&encode_nmt(NmtCommand::Start, NmtTarget::All), t);
        // Target 1000 inc, torque 0, controlword shutdown.
        let mut p = 1000i32.to_le_bytes().to_vec();
        p.extend(0i16.to_le_bytes());
        p.extend(0x06u16.to_le_bytes());
        n.handle_frame(&CanFrame::std(0x201, &p).unwrap(), t);
        assert_eq!(
            n.value(ObjectAddress::new(0x607A, 0)),
            Value::Int(0),
            "latched, not applied"
        );
        n.handle_frame(&sync(), t);
        assert_eq!(n.value(ObjectAddress::new(0x607A, 0)), Value::Int(1000));
        assert_eq!(
            n.app().state(),
            firmware_bridge::cia402::PowerState::ReadyToSwitchOn
        );
    }
}
