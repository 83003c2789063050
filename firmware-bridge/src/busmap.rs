//! The machine's bus map: node ids, PDO mappings and their scaling to engineering units, as
//! TOML (`busmap/default.toml` is built in). A bad map is refused at load with the offending
//! key named: unknown keys, node ids out of range or used twice, duplicate COB-IDs or signal
//! names, mappings over 64 bits, bad scales.
//!
//! A *signal* is one mapped object under its name (e.g. `torque_a_nm`), the unit the
//! controller reads and writes.

use crate::canopen::ObjectAddress;
use std::collections::BTreeMap;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::canopen::node_id::{rpdo_cob_id, tpdo_cob_id};
use crate::canopen::pdo::{PdoEntry, PdoMapping};
use crate::canopen::sync::SyncConfig;
use crate::canopen::{MasterConfig, NodeConfig, NodeId, PdoConfig};
use crate::cia402::{Mode, StartupConfig};

/// What a node is to the machine: the role the controller and the simulated plant know it by.
/// The bus map names each node's section after its role ([`NodeRole::name`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeRole {
    /// Motor A's drive: bends the lumbar spine through the mobile table.
    DriveA,
    /// Motor B's drive: adjusts for the subject's length.
    DriveB,
    /// The sensor node: strain gauges and angle sensors.
    Sensor,
    /// The simulated plant's instrument (simulation-only values); absent on the machine.
    Instrument,
}

impl NodeRole {
    /// Every role, in the order per-node arrays use ([`NodeRole::index`]).
    pub const ALL: [Self; 4] = [Self::DriveA, Self::DriveB, Self::Sensor, Self::Instrument];
    /// The two drives, A then B.
    pub const DRIVES: [Self; 2] = [Self::DriveA, Self::DriveB];

    /// The name of its `[[node]]` section in the bus map.
    pub const fn name(self) -> &'static str {
        match self {
            Self::DriveA => "drive_a",
            Self::DriveB => "drive_b",
            Self::Sensor => "sensor",
            Self::Instrument => "instrument",
        }
    }

    /// The role whose section is named `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|r| r.name() == name)
    }

    /// The command line's parser: a role by its section name, or the names there are.
    pub fn parse(name: &str) -> Result<Self, UnknownRole> {
        Self::from_name(name).ok_or_else(|| UnknownRole(name.to_string()))
    }

    /// Its place in [`NodeRole::ALL`] (and in every per-node array).
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// One value per node of the machine's bus, indexed by [`NodeRole`] (never by a bare number).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PerRole<T>([T; 4]);

impl<T> PerRole<T> {
    /// The value of each role from `f`.
    pub fn from_fn(mut f: impl FnMut(NodeRole) -> T) -> Self {
        Self(NodeRole::ALL.map(&mut f))
    }

    /// Each value through `f`.
    pub fn map<U>(self, mut f: impl FnMut(NodeRole, T) -> U) -> PerRole<U> {
        let [r0, r1, r2, r3] = NodeRole::ALL;
        let [a, b, c, d] = self.0;
        PerRole([f(r0, a), f(r1, b), f(r2, c), f(r3, d)])
    }

    /// The values with their roles, in [`NodeRole::ALL`]'s order.
    pub fn iter(&self) -> impl Iterator<Item = (NodeRole, &T)> {
        NodeRole::ALL.into_iter().zip(&self.0)
    }

    /// The values in [`NodeRole::ALL`]'s order: the layout of a fixed-size wire array.
    pub fn into_array(self) -> [T; 4] {
        self.0
    }
}

impl<T> std::ops::Index<NodeRole> for PerRole<T> {
    type Output = T;

    fn index(&self, role: NodeRole) -> &T {
        &self.0[role.index()]
    }
}

impl<T> std::ops::IndexMut<NodeRole> for PerRole<T> {
    fn index_mut(&mut self, role: NodeRole) -> &mut T {
        &mut self.0[role.index()]
    }
}

/// A node name that is no role of the machine's bus (its message lists the names there are).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("no node {0:?}: one of {names}", names = role_names())]
pub struct UnknownRole(pub String);

fn role_names() -> String {
    let names: Vec<&str> = NodeRole::ALL.iter().map(|r| r.name()).collect();
    names.join(", ")
}

impl std::fmt::Display for NodeRole {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The built-in map's text.
pub const DEFAULT_TOML: &str = include_str!("../busmap/default.toml");

/// The whole map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusMap {
    /// The master's settings.
    pub master: MasterSection,
    /// The nodes, `[[node]]`.
    #[serde(rename = "node", default)]
    pub nodes: Vec<NodeSection>,
}

fn default_sync_ms() -> u32 {
    20
}
fn default_heartbeat_ms() -> u32 {
    100
}
fn default_sdo_timeout_ms() -> u32 {
    500
}
fn default_consumer_ms() -> u32 {
    300
}
fn default_transmission() -> u8 {
    1
}
fn default_scale() -> f64 {
    1.0
}

/// `[master]`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MasterSection {
    /// The master's node id, 1..=127.
    pub node_id: u8,
    /// SYNC period, ms (0: the master produces no SYNC).
    #[serde(default = "default_sync_ms")]
    pub sync_period_ms: u32,
    /// SYNC counter overflow value 2..=240 (object 0x1019); absent: no counter.
    #[serde(default)]
    pub sync_counter_overflow: Option<u8>,
    /// The master's heartbeat period, ms (0: none).
    #[serde(default = "default_heartbeat_ms")]
    pub heartbeat_period_ms: u32,
    /// SDO response timeout, ms.
    #[serde(default = "default_sdo_timeout_ms")]
    pub sdo_timeout_ms: u32,
}

/// What a node is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NodeKind {
    /// A CiA 402 drive; needs a `[node.drive]` section.
    Drive,
    /// The sensor node (gauges, angles, e-stop in, sync pulse out).
    Sensor,
    /// A measuring instrument (the simulated plant's lumbar angle and loads).
    Instrument,
}

/// `[[node]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSection {
    /// Unique name (`[a-z0-9_]+`).
    pub name: String,
    /// Node id, 1..=127.
    pub id: u8,
    /// What it is.
    pub kind: NodeKind,
    /// The master's heartbeat consumer time for it, ms (0: loss not reported).
    #[serde(default = "default_consumer_ms")]
    pub heartbeat_timeout_ms: u32,
    /// The node's own heartbeat period, ms (0x1017, written and read back at start-up; 0: no
    /// heartbeat). Under `heartbeat_timeout_ms`, and required when that is set.
    #[serde(default)]
    pub producer_heartbeat_ms: u16,
    /// Present only on the simulated plant's bus.
    #[serde(default)]
    pub simulation_only: bool,
    /// The identity the node must report (0x1018), checked at every start-up before anything is
    /// written to it; absent: not checked (the built-in map names no vendor).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identity: Option<IdentitySection>,
    /// Start-up values of a drive.
    #[serde(default)]
    pub drive: Option<DriveSection>,
    /// PDOs the node transmits.
    #[serde(default)]
    pub tpdo: Vec<PdoSection>,
    /// PDOs the node receives.
    #[serde(default)]
    pub rpdo: Vec<PdoSection>,
}

/// `[node.identity]`: what the node's identity object 0x1018 must hold (CiA 301 §7.5.2.37).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IdentitySection {
    /// Vendor-ID, 0x1018:1.
    pub vendor_id: u32,
    /// Product code, 0x1018:2.
    pub product_code: u32,
    /// Revision number, 0x1018:3 (absent: any).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub revision: Option<u32>,
}

/// A mode of operation as written in the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ModeName {
    /// Profile position.
    Pp,
    /// Cyclic synchronous position.
    Csp,
    /// Cyclic synchronous velocity.
    Csv,
    /// Cyclic synchronous torque.
    Cst,
}

impl From<ModeName> for Mode {
    fn from(m: ModeName) -> Self {
        match m {
            ModeName::Pp => Mode::ProfilePosition,
            ModeName::Csp => Mode::CyclicSyncPosition,
            ModeName::Csv => Mode::CyclicSyncVelocity,
            ModeName::Cst => Mode::CyclicSyncTorque,
        }
    }
}

/// `[node.drive]`: what the start-up sequence writes and reads back.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveSection {
    /// Mode of operation (0x6060).
    pub mode: ModeName,
    /// Max torque, per mille of rated torque (0x6072).
    pub max_torque_permille: u16,
    /// Quick stop option code (0x605A).
    pub quick_stop_option: i16,
    /// Abort connection option code (0x6007).
    pub abort_connection_option: i16,
    /// The drive's consumer time for the master's heartbeat, ms (0x1016 sub 1).
    pub consumer_heartbeat_ms: u16,
    /// Following error window, in the drive's position signal's unit (0x6065; absent: the
    /// drive's own).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub following_error_window_deg: Option<f64>,
    /// Software position limits, min and max, deg (0x607D). Not in a map file: the controller
    /// sets them from its limits (the machine's angle range of the axis, recorded in trial.json
    /// with the limits), the one source.
    #[serde(skip)]
    pub position_limit_deg: Option<[f64; 2]>,
}

/// `[[node.tpdo]]` / `[[node.rpdo]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdoSection {
    /// PDO number 1..=4 (its default COB-ID follows from it).
    pub number: u8,
    /// COB-ID, if not the default of the predefined connection set.
    #[serde(default)]
    pub cob_id: Option<u16>,
    /// Transmission type (0x1800/0x1400 sub 2): 0..=240 synchronous, 254/255 event-driven.
    #[serde(default = "default_transmission")]
    pub transmission: u8,
    /// Mapped objects in order, least significant bit first.
    pub entry: Vec<EntrySection>,
}

/// One mapped object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EntrySection {
    /// The signal's unique name, with its unit (`torque_a_nm`).
    pub signal: String,
    /// Object index.
    pub index: u16,
    /// Sub-index.
    #[serde(default)]
    pub sub: u8,
    /// Length in bits, 1..=64.
    pub bits: u8,
    /// Signed integer.
    #[serde(default)]
    pub signed: bool,
    /// Engineering units per increment.
    #[serde(default = "default_scale")]
    pub scale: f64,
    /// Engineering value at raw 0.
    #[serde(default)]
    pub offset: f64,
    /// Unit, for people.
    #[serde(default)]
    pub unit: String,
}

/// Why a map was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BusMapError {
    /// Not TOML, an unknown key, a missing key, or a value of the wrong type (the message
    /// names the key and its line).
    #[error("bus map: {0}")]
    Parse(String),
    /// A value that breaks a rule.
    #[error("bus map: {key}: {problem}")]
    Invalid {
        /// The offending key, e.g. `node[2].tpdo[0].entry[1].bits`.
        key: String,
        /// What is wrong.
        problem: String,
    },
}

/// Why a bus map file could not be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BusMapFileError {
    /// The file cannot be read.
    #[error("cannot read the bus map {}: {reason}", path.display())]
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// The system's words.
        reason: String,
    },
    /// The file is not a valid map.
    #[error("{}: {error}", path.display())]
    Refused {
        /// The file.
        path: std::path::PathBuf,
        /// The broken rule.
        error: BusMapError,
    },
}

fn invalid(key: impl Into<String>, problem: impl Into<String>) -> BusMapError {
    BusMapError::Invalid {
        key: key.into(),
        problem: problem.into(),
    }
}

/// Direction of a PDO, seen from the node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Direction {
    /// The node transmits it; the master receives.
    Tpdo,
    /// The node receives it; the master transmits.
    Rpdo,
}

/// Where a signal lives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SignalRef {
    /// The node.
    pub node: NodeId,
    /// TPDO or RPDO.
    pub direction: Direction,
    /// The PDO's COB-ID.
    pub cob_id: u16,
    /// Position in the PDO's mapping (and in [`crate::canopen::MasterEvent::Pdo`] values).
    pub position: usize,
}

impl PdoSection {
    /// The COB-ID: the given one or the default for the number.
    pub fn resolved_cob_id(&self, node: NodeId, direction: Direction) -> Option<u16> {
        self.cob_id.or(match direction {
            Direction::Tpdo => tpdo_cob_id(self.number, node),
            Direction::Rpdo => rpdo_cob_id(self.number, node),
        })
    }

    /// The mapping, checked.
    pub fn mapping(&self) -> Result<PdoMapping, crate::canopen::pdo::PdoError> {
        PdoMapping::new(
            self.entry
                .iter()
                .map(|e| PdoEntry {
                    object: ObjectAddress::new(e.index, e.sub),
                    bits: e.bits,
                    signed: e.signed,
                    scale: e.scale,
                    offset: e.offset,
                })
                .collect(),
        )
    }
}

impl NodeSection {
    /// The node id, if in range (always, in a validated map).
    pub fn node_id(&self) -> Option<NodeId> {
        NodeId::new(self.id).ok()
    }

    fn pdos(&self) -> impl Iterator<Item = (Direction, usize, &PdoSection)> {
        let t = self
            .tpdo
            .iter()
            .enumerate()
            .map(|(j, p)| (Direction::Tpdo, j, p));
        let r = self
            .rpdo
            .iter()
            .enumerate()
            .map(|(j, p)| (Direction::Rpdo, j, p));
        t.chain(r)
    }
}

fn dir_key(d: Direction) -> &'static str {
    match d {
        Direction::Tpdo => "tpdo",
        Direction::Rpdo => "rpdo",
    }
}

impl BusMap {
    /// The built-in map of the machine (`busmap/default.toml`).
    pub fn builtin() -> Self {
        match Self::from_toml(DEFAULT_TOML) {
            Ok(m) => m,
            Err(e) => unreachable!("the built-in bus map is valid (tested): {e}"),
        }
    }

    /// Parse and validate a map.
    pub fn from_toml(text: &str) -> Result<Self, BusMapError> {
        let map: Self = toml::from_str(text).map_err(|e| BusMapError::Parse(e.to_string()))?;
        map.validate()?;
        Ok(map)
    }

    /// Read, parse and validate the map in `path`, or the built-in map for `None`: what every
    /// program that takes `--busmap` uses, so that each refuses a map in the same words.
    pub fn load(path: Option<&std::path::Path>) -> Result<Self, BusMapFileError> {
        let Some(path) = path else {
            return Ok(Self::builtin());
        };
        let text = std::fs::read_to_string(path).map_err(|e| BusMapFileError::Read {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        Self::from_toml(&text).map_err(|error| BusMapFileError::Refused {
            path: path.to_path_buf(),
            error,
        })
    }

    /// The map as TOML.
    pub fn to_toml(&self) -> Result<String, BusMapError> {
        toml::to_string(self).map_err(|e| BusMapError::Parse(e.to_string()))
    }

    /// Check every rule; the first broken one is returned with its key.
    pub fn validate(&self) -> Result<(), BusMapError> {
        let m = &self.master;
        let master =
            NodeId::new(m.node_id).map_err(|e| invalid("master.node_id", e.to_string()))?;
        if let Some(o) = m.sync_counter_overflow
            && !(2..=240).contains(&o)
        {
            return Err(invalid(
                "master.sync_counter_overflow",
                format!("{o} is outside 2..=240"),
            ));
        }
        if m.sdo_timeout_ms == 0 {
            return Err(invalid("master.sdo_timeout_ms", "must be over 0"));
        }
        let mut ids: BTreeMap<u8, String> = BTreeMap::new();
        ids.insert(master.get(), "master".into());
        let mut names: BTreeMap<&str, String> = BTreeMap::new();
        let mut cobs: BTreeMap<u16, String> = BTreeMap::new();
        let mut signals: BTreeMap<&str, String> = BTreeMap::new();
        for (i, n) in self.nodes.iter().enumerate() {
            let at = format!("node[{i}]");
            let valid_name = !n.name.is_empty()
                && n.name
                    .bytes()
                    .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_');
            if !valid_name {
                return Err(invalid(
                    format!("{at}.name"),
                    format!("{:?} is not a name of [a-z0-9_]", n.name),
                ));
            }
            if let Some(other) = names.insert(&n.name, at.clone()) {
                return Err(invalid(
                    format!("{at}.name"),
                    format!("{:?} is already the name of {other}", n.name),
                ));
            }
            let node = NodeId::new(n.id).map_err(|e| invalid(format!("{at}.id"), e.to_string()))?;
            if let Some(other) = ids.insert(n.id, at.clone()) {
                return Err(invalid(
                    format!("{at}.id"),
                    format!("node id {} is already used by {other}", n.id),
                ));
            }
            match (n.kind, &n.drive) {
                (NodeKind::Drive, None) => {
                    return Err(invalid(format!("{at}.drive"), "a drive needs [node.drive]"));
                }
                (NodeKind::Sensor | NodeKind::Instrument, Some(_)) => {
                    return Err(invalid(
                        format!("{at}.drive"),
                        "only a drive has [node.drive]",
                    ));
                }
                _ => {}
            }
            if let Some(w) = n.drive.and_then(|d| d.following_error_window_deg)
                && !(w.is_finite() && w > 0.0)
            {
                return Err(invalid(
                    format!("{at}.drive.following_error_window_deg"),
                    format!("{w} must be a positive number"),
                ));
            }
            let producer_ms = u32::from(n.producer_heartbeat_ms);
            if n.heartbeat_timeout_ms > 0 && producer_ms == 0 {
                return Err(invalid(
                    format!("{at}.producer_heartbeat_ms"),
                    format!(
                        "missing or 0, but the master expects a heartbeat within {} ms \
                         (heartbeat_timeout_ms)",
                        n.heartbeat_timeout_ms
                    ),
                ));
            }
            if n.heartbeat_timeout_ms > 0 && producer_ms >= n.heartbeat_timeout_ms {
                return Err(invalid(
                    format!("{at}.producer_heartbeat_ms"),
                    format!(
                        "{producer_ms} is not under heartbeat_timeout_ms = {}",
                        n.heartbeat_timeout_ms
                    ),
                ));
            }
            for (dir, j, p) in n.pdos() {
                let pat = format!("{at}.{}[{j}]", dir_key(dir));
                if !(1..=4).contains(&p.number) && p.cob_id.is_none() {
                    return Err(invalid(
                        format!("{pat}.number"),
                        format!("{} is outside 1..=4 and no cob_id is given", p.number),
                    ));
                }
                if !matches!(p.transmission, 0..=240 | 252..=255) {
                    return Err(invalid(
                        format!("{pat}.transmission"),
                        format!("{} is reserved (0..=240, 252..=255)", p.transmission),
                    ));
                }
                // The controller takes each cycle's values from the first frame of each TPDO
                // after its SYNC, and a second frame with other values is a second sender.
                if dir == Direction::Tpdo && p.transmission != 1 {
                    return Err(invalid(
                        format!("{pat}.transmission"),
                        format!(
                            "{}: a TPDO must be sent on every SYNC (1), the controller reads one \
                             frame of it per cycle",
                            p.transmission
                        ),
                    ));
                }
                let cob = p.resolved_cob_id(node, dir).unwrap_or(0);
                if !(0x181..=0x57F).contains(&cob) {
                    return Err(invalid(
                        format!("{pat}.cob_id"),
                        format!("{cob:#05x} is outside the PDO range 0x181..=0x57F"),
                    ));
                }
                if let Some(other) = cobs.insert(cob, pat.clone()) {
                    return Err(invalid(
                        format!("{pat}.cob_id"),
                        format!("COB-ID {cob:#05x} is already used by {other}"),
                    ));
                }
                if p.entry.is_empty() {
                    return Err(invalid(
                        format!("{pat}.entry"),
                        "a PDO maps at least one object",
                    ));
                }
                let mut total = 0u32;
                for (k, e) in p.entry.iter().enumerate() {
                    let eat = format!("{pat}.entry[{k}]");
                    if e.signal.is_empty() {
                        return Err(invalid(format!("{eat}.signal"), "empty signal name"));
                    }
                    if let Some(other) = signals.insert(&e.signal, eat.clone()) {
                        return Err(invalid(
                            format!("{eat}.signal"),
                            format!("{:?} is already mapped at {other}", e.signal),
                        ));
                    }
                    if !(1..=64).contains(&e.bits) {
                        return Err(invalid(
                            format!("{eat}.bits"),
                            format!("{} is outside 1..=64", e.bits),
                        ));
                    }
                    if !e.scale.is_finite() || e.scale == 0.0 {
                        return Err(invalid(format!("{eat}.scale"), "must be finite and not 0"));
                    }
                    if !e.offset.is_finite() {
                        return Err(invalid(format!("{eat}.offset"), "must be finite"));
                    }
                    total += u32::from(e.bits);
                }
                if total > 64 {
                    return Err(invalid(
                        format!("{pat}.entry"),
                        format!("mapping of {total} bits exceeds the 64 bits of a PDO"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The node in the role `role`.
    pub fn node(&self, role: NodeRole) -> Option<&NodeSection> {
        self.nodes.iter().find(|n| n.name == role.name())
    }

    /// Where the signal `name` is mapped.
    pub fn signal(&self, name: &str) -> Option<SignalRef> {
        self.nodes.iter().find_map(|n| {
            let node = n.node_id()?;
            n.pdos().find_map(|(direction, _, p)| {
                let position = p.entry.iter().position(|e| e.signal == name)?;
                Some(SignalRef {
                    node,
                    direction,
                    cob_id: p.resolved_cob_id(node, direction)?,
                    position,
                })
            })
        })
    }

    /// Every signal in map order, with its entry (unit, scaling) and where it lives.
    pub fn signals(&self) -> Vec<(&EntrySection, SignalRef)> {
        let mut out = vec![];
        for n in &self.nodes {
            let Some(node) = n.node_id() else { continue };
            for (direction, _, p) in n.pdos() {
                let Some(cob_id) = p.resolved_cob_id(node, direction) else {
                    continue;
                };
                for (position, e) in p.entry.iter().enumerate() {
                    out.push((
                        e,
                        SignalRef {
                            node,
                            direction,
                            cob_id,
                            position,
                        },
                    ));
                }
            }
        }
        out
    }

    /// The master's configuration; nodes flagged `simulation_only` only if asked.
    pub fn master_config(&self, with_simulation_only: bool) -> Result<MasterConfig, BusMapError> {
        let m = &self.master;
        let node_id =
            NodeId::new(m.node_id).map_err(|e| invalid("master.node_id", e.to_string()))?;
        let ms = |v: u32| Duration::from_millis(u64::from(v));
        let mut config = MasterConfig::new(node_id);
        config.sync = (m.sync_period_ms > 0).then(|| SyncConfig {
            period: ms(m.sync_period_ms),
            counter_overflow: m.sync_counter_overflow,
        });
        config.heartbeat_period = ms(m.heartbeat_period_ms);
        config.sdo_timeout = ms(m.sdo_timeout_ms);
        for (i, n) in self.nodes.iter().enumerate() {
            if n.simulation_only && !with_simulation_only {
                continue;
            }
            let node = n
                .node_id()
                .ok_or_else(|| invalid(format!("node[{i}].id"), "out of range"))?;
            config.nodes.push(NodeConfig {
                id: node,
                heartbeat_timeout: ms(n.heartbeat_timeout_ms),
            });
            for (dir, j, p) in n.pdos() {
                let key = format!("node[{i}].{}[{j}]", dir_key(dir));
                let cob_id = p
                    .resolved_cob_id(node, dir)
                    .ok_or_else(|| invalid(format!("{key}.cob_id"), "no COB-ID"))?;
                let mapping = p
                    .mapping()
                    .map_err(|e| invalid(format!("{key}.entry"), e.to_string()))?;
                let pdo = PdoConfig {
                    cob_id,
                    node,
                    mapping,
                };
                match dir {
                    Direction::Tpdo => config.tpdos.push(pdo),
                    Direction::Rpdo => config.rpdos.push(pdo),
                }
            }
        }
        Ok(config)
    }

    /// The start-up values of the drive in the role `role` (`None` if it is not a drive).
    /// Positions in degrees become the drive's increments through its target position signal
    /// (see [`Self::position_increments`]); where the map has none, they are left out (and
    /// [`Self::set_position_limits`] refused them).
    pub fn startup_config(&self, role: NodeRole) -> Option<StartupConfig> {
        let n = self.node(role)?;
        let d = n.drive?;
        let to_i32 = |v: f64| v.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
        Some(StartupConfig {
            master: NodeId::new(self.master.node_id).ok()?,
            consumer_time_ms: d.consumer_heartbeat_ms,
            producer_time_ms: n.producer_heartbeat_ms,
            max_torque_permille: d.max_torque_permille,
            quick_stop_option: d.quick_stop_option,
            abort_connection_option: d.abort_connection_option,
            mode: d.mode.into(),
            position_limits_inc: d.position_limit_deg.and_then(|[min, max]| {
                let (a, b) = (
                    self.position_increments(role, min)?,
                    self.position_increments(role, max)?,
                );
                // A negative scale turns the range round: the drive's min is the lower count.
                Some([to_i32(a.min(b)), to_i32(a.max(b))])
            }),
            following_error_window_inc: d.following_error_window_deg.and_then(|w| {
                let (scale, _) = self.position_scaling(role)?;
                Some((w / scale).abs().round().min(f64::from(u32::MAX)) as u32)
            }),
        })
    }

    /// The scale and offset of the drive in `role`'s target position (the RPDO signal
    /// `<name>_target_position_deg`, the object 0x607D limits; else its actual position
    /// `<name>_position_deg`): `deg = raw * scale + offset`.
    pub fn position_scaling(&self, role: NodeRole) -> Option<(f64, f64)> {
        let signals = self.signals();
        let find = |name: String| {
            signals
                .iter()
                .find(|(e, _)| e.signal == name)
                .map(|(e, _)| (e.scale, e.offset))
        };
        find(format!("{}_target_position_deg", role.name()))
            .or_else(|| find(format!("{}_position_deg", role.name())))
            .filter(|(s, o)| s.is_finite() && *s != 0.0 && o.is_finite())
    }

    /// An angle of the drive in `role`, deg, in the drive's position increments.
    pub fn position_increments(&self, role: NodeRole, deg: f64) -> Option<f64> {
        let (scale, offset) = self.position_scaling(role)?;
        Some(((deg - offset) / scale).round()).filter(|v| v.is_finite())
    }

    /// Set the software position limits the drive in `role` gets at start-up (0x607D), deg:
    /// the machine's angle range of its axis. Refused, with the reason, when the map has no
    /// position signal of that drive to convert them with (the limits would silently be left out).
    pub fn set_position_limits(
        &mut self,
        role: NodeRole,
        min_deg: f64,
        max_deg: f64,
    ) -> Result<(), BusMapError> {
        if self.node(role).and_then(|n| n.drive).is_none() {
            return Ok(());
        }
        if self.position_scaling(role).is_none() {
            return Err(invalid(
                role.name().to_string(),
                format!(
                    "no {0}_target_position_deg or {0}_position_deg signal with a scale: the drive's \
                     position limits (0x607D) cannot be converted to its increments",
                    role.name()
                ),
            ));
        }
        if let Some(d) = self
            .nodes
            .iter_mut()
            .find(|n| n.name == role.name())
            .and_then(|n| n.drive.as_mut())
        {
            d.position_limit_deg = Some([min_deg, max_deg]);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Position limits and the following error window in the drive's increments, through its
    /// target position's scale and offset; a negative scale keeps min below max; a map without
    /// a position signal refuses the limits rather than leaving them out.
    #[test]
    fn position_limits_follow_the_target_positions_scaling() {
        let mut m = BusMap::builtin();
        m.set_position_limits(NodeRole::DriveA, -120.0, 0.0)
            .unwrap();
        let c = m.startup_config(NodeRole::DriveA).unwrap();
        assert_eq!(c.position_limits_inc, Some([-136_533, 0]));
        assert_eq!(c.following_error_window_inc, Some(5_689));
        let toml = DEFAULT_TOML.replacen(
            "{ signal = \"drive_a_target_position_deg\", index = 0x607A, bits = 32, signed = true, scale = 0.00087890625, unit = \"deg\" }",
            "{ signal = \"drive_a_target_position_deg\", index = 0x607A, bits = 32, signed = true, scale = -0.00087890625, offset = 10.0, unit = \"deg\" }",
            1,
        );
        assert_ne!(toml, DEFAULT_TOML);
        let mut m = BusMap::from_toml(&toml).unwrap();
        m.set_position_limits(NodeRole::DriveA, -120.0, 0.0)
            .unwrap();
        let c = m.startup_config(NodeRole::DriveA).unwrap();
        // (deg - 10) / -scale: 0 deg is 11378, -120 deg 147911; min below max.
        assert_eq!(c.position_limits_inc, Some([11_378, 147_911]));
        assert_eq!(c.following_error_window_inc, Some(5_689));
        // The limits survive a round trip of the map as TOML (they are not part of it).
        assert!(BusMap::from_toml(&m.to_toml().unwrap()).is_ok());
        let mut none = BusMap::builtin();
        for n in &mut none.nodes {
            for p in n.tpdo.iter_mut().chain(n.rpdo.iter_mut()) {
                for e in &mut p.entry {
                    if e.signal.starts_with("drive_b_") && e.signal.contains("position") {
                        e.signal = e.signal.replace("position", "place");
                    }
                }
            }
        }
        let e = none
            .set_position_limits(NodeRole::DriveB, -1.0, 1.0)
            .unwrap_err();
        assert!(e.to_string().contains("cannot be converted"), "{e}");
    }

    #[test]
    fn builtin_map_is_the_machine() {
        let m = BusMap::builtin();
        let ids: Vec<_> = m.nodes.iter().map(|n| (n.name.as_str(), n.id)).collect();
        assert_eq!(
            ids,
            [
                ("drive_a", 1),
                ("drive_b", 2),
                ("sensor", 3),
                ("instrument", 10)
            ]
        );
        assert!(m.node(NodeRole::Instrument).unwrap().simulation_only);
        for s in [
            "torque_a_nm",
            "torque_b_nm",
            "angle_a_deg",
            "angle_b_deg",
            "angle_s_deg",
            "estop",
            "sensor_status",
        ] {
            let r = m.signal(s).unwrap();
            assert_eq!((r.node.get(), r.direction), (3, Direction::Tpdo), "{s}");
        }
        let sync = m.signal("sync_pulse").unwrap();
        assert_eq!((sync.cob_id, sync.direction), (0x203, Direction::Rpdo));
        assert_eq!(m.signal("lumbar_deg").unwrap().node.get(), 10);
        let cw = m.signal("drive_a_controlword").unwrap();
        assert_eq!((cw.cob_id, cw.position), (0x201, 2));

        let all = m.signals();
        assert_eq!(all.len(), 30);
        for (e, r) in &all {
            assert_eq!(m.signal(&e.signal), Some(*r));
        }

        let hw = m.master_config(false).unwrap();
        assert_eq!(hw.nodes.len(), 3);
        let sim = m.master_config(true).unwrap();
        assert_eq!(sim.nodes.len(), 4);
        assert_eq!(sim.sync.unwrap().period, Duration::from_millis(20));
        assert!(sim.tpdos.iter().any(|p| p.cob_id == 0x18A));

        let s = m.startup_config(NodeRole::DriveA).unwrap();
        assert_eq!(s.max_torque_permille, 800);
        assert_eq!(s.master.get(), 127);
        assert!(m.startup_config(NodeRole::Sensor).is_none());
    }

    #[test]
    fn builtin_scaling() {
        let m = BusMap::builtin().master_config(false).unwrap();
        let tpdo = m.tpdos.iter().find(|p| p.cob_id == 0x181).unwrap();
        // -409600 increments (one output turn) and 800 per mille.
        let mut p = vec![0x37, 0x06];
        p.extend_from_slice(&(-409_600i32).to_le_bytes());
        p.extend_from_slice(&800i16.to_le_bytes());
        let v = tpdo.mapping.unpack(&p).unwrap();
        assert!((v[1] + 360.0).abs() < 1e-9);
        assert!((v[2] - 80.0).abs() < 1e-9);
    }

    #[test]
    fn toml_round_trip() {
        let m = BusMap::builtin();
        let text = m.to_toml().unwrap();
        assert_eq!(BusMap::from_toml(&text).unwrap(), m);
    }

    /// Replace the first occurrence of `from` in the default map, load it, return the error.
    fn refused(from: &str, to: &str) -> BusMapError {
        assert!(DEFAULT_TOML.contains(from), "{from}");
        let text = DEFAULT_TOML.replacen(from, to, 1);
        BusMap::from_toml(&text).unwrap_err()
    }

    fn key_of(e: &BusMapError) -> &str {
        match e {
            BusMapError::Invalid { key, .. } => key,
            BusMapError::Parse(_) => panic!("parse error: {e}"),
        }
    }

    #[test]
    fn bad_maps_name_the_key() {
        let cases = [
            ("node_id = 127", "node_id = 0", "master.node_id"),
            ("id = 2\n", "id = 128\n", "node[1].id"),
            ("id = 2\n", "id = 1\n", "node[1].id"),
            ("id = 3\n", "id = 127\n", "node[2].id"),
            ("name = \"drive_b\"", "name = \"drive_a\"", "node[1].name"),
            ("name = \"drive_b\"", "name = \"Drive B\"", "node[1].name"),
            (
                "number = 2\nentry = [\n  { signal = \"drive_a_mode_display\"",
                "number = 1\nentry = [\n  { signal = \"drive_a_mode_display\"",
                "node[0].tpdo[1].cob_id",
            ),
            (
                "number = 1\n",
                "number = 1\ncob_id = 0x182\n",
                "node[1].tpdo[0].cob_id",
            ),
            (
                "number = 1\n",
                "number = 1\ncob_id = 0x701\n",
                "node[0].tpdo[0].cob_id",
            ),
            ("number = 1\n", "number = 5\n", "node[0].tpdo[0].number"),
            (
                "number = 1\n",
                "number = 1\ntransmission = 250\n",
                "node[0].tpdo[0].transmission",
            ),
            (
                "number = 1\n",
                "number = 1\ntransmission = 255\n",
                "node[0].tpdo[0].transmission",
            ),
            (
                "index = 0x6041, bits = 16 }",
                "index = 0x6041, bits = 24 }",
                "node[0].tpdo[0].entry",
            ),
            (
                "index = 0x6041, bits = 16 }",
                "index = 0x6041, bits = 0 }",
                "node[0].tpdo[0].entry[0].bits",
            ),
            (
                "scale = 0.1,",
                "scale = 0.0,",
                "node[0].tpdo[0].entry[2].scale",
            ),
            (
                "signal = \"drive_b_statusword\"",
                "signal = \"drive_a_statusword\"",
                "node[1].tpdo[0].entry[0].signal",
            ),
            ("kind = \"sensor\"", "kind = \"drive\"", "node[2].drive"),
            (
                "producer_heartbeat_ms = 100",
                "producer_heartbeat_ms = 300",
                "node[0].producer_heartbeat_ms",
            ),
            (
                "sync_period_ms = 20",
                "sync_period_ms = 20\nsync_counter_overflow = 1",
                "master.sync_counter_overflow",
            ),
        ];
        for (from, to, key) in cases {
            let e = refused(from, to);
            assert_eq!(key_of(&e), key, "{to}: {e}");
        }
    }

    #[test]
    fn every_node_produces_a_heartbeat_under_its_timeout() {
        let m = BusMap::builtin();
        for n in &m.nodes {
            assert_eq!(n.producer_heartbeat_ms, 100, "{}", n.name);
        }
        assert_eq!(
            m.startup_config(NodeRole::DriveB).unwrap().producer_time_ms,
            100
        );
        // Sensor (node[2]) and instrument (node[3]): a missing or zero period is refused while
        // the master expects a heartbeat; accepted when it does not.
        let sensor = "name = \"sensor\"\nid = 3\nkind = \"sensor\"\nheartbeat_timeout_ms = 300\n";
        let without =
            DEFAULT_TOML.replacen(&format!("{sensor}producer_heartbeat_ms = 100"), sensor, 1);
        assert_ne!(without, DEFAULT_TOML);
        let e = BusMap::from_toml(&without).unwrap_err();
        assert_eq!(key_of(&e), "node[2].producer_heartbeat_ms", "{e}");
        assert!(e.to_string().contains("300 ms"), "{e}");
        let instrument =
            "simulation_only = true\nheartbeat_timeout_ms = 300\nproducer_heartbeat_ms = 100";
        let e = refused(instrument, &instrument.replace("= 100", "= 0"));
        assert_eq!(key_of(&e), "node[3].producer_heartbeat_ms", "{e}");
        let unwatched = without.replacen(sensor, &sensor.replace("= 300", "= 0"), 1);
        let m = BusMap::from_toml(&unwatched).unwrap();
        assert_eq!(m.node(NodeRole::Sensor).unwrap().producer_heartbeat_ms, 0);
        // A bad type names the key.
        let e = refused("producer_heartbeat_ms = 100", "producer_heartbeat_ms = -1");
        assert!(e.to_string().contains("producer_heartbeat_ms"), "{e}");
        // The drives' old place for it is refused, naming the key (one source of truth).
        let e = refused(
            "consumer_heartbeat_ms = 300",
            "consumer_heartbeat_ms = 300\nproducer_heartbeat_ms = 100",
        );
        match &e {
            BusMapError::Parse(msg) => assert!(msg.contains("producer_heartbeat_ms"), "{msg}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn unknown_and_mistyped_keys_are_parse_errors_naming_the_key() {
        for (from, to, named) in [
            (
                "sdo_timeout_ms = 500",
                "sdo_timeout_ms = 500\nsdo_timout = 1",
                "sdo_timout",
            ),
            ("kind = \"drive\"", "kind = \"drive\"\nbaud = 1000", "baud"),
            ("bits = 16 }", "bits = 16, gain = 2 }", "gain"),
            ("id = 1\n", "id = 300\n", "id"),
            ("mode = \"csp\"", "mode = \"torque\"", "mode"),
        ] {
            let e = refused(from, to);
            match &e {
                BusMapError::Parse(msg) => assert!(msg.contains(named), "{named} not in {msg}"),
                other => panic!("{other:?}"),
            }
        }
        assert!(matches!(
            BusMap::from_toml("this is not toml"),
            Err(BusMapError::Parse(_))
        ));
        assert!(matches!(
            BusMap::from_toml("[[node]]\nname = \"x\""),
            Err(BusMapError::Parse(_))
        ));
    }
}
