//! The commissioning record: what `tbm commission` wrote to each drive and had it store
//! (0x1010), with the drive's identity, kept beside the bus map (DESIGN.md, "The real machine").
//! At every start-up the controller reads each recorded value before it writes anything
//! ([`StepKind::Stored`]): a drive that holds something else (another drive, one restored to
//! its defaults, a map changed since) is refused.

use crate::canopen::ObjectAddress;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::mode::MODES_OF_OPERATION;
use super::startup::{
    ABORT_CONNECTION_OPTION, CONSUMER_HEARTBEAT_TIME, FOLLOWING_ERROR_WINDOW, IDENTITY, MAX_TORQUE,
    PRODUCER_HEARTBEAT_TIME, QUICK_STOP_OPTION, SOFTWARE_POSITION_LIMIT, StartupConfig,
    StartupStep, StepKind, le_signed, startup_steps,
};

/// The objects a commissioning stores and a start-up checks: index, sub-index, name, size in
/// bytes. A record naming anything else is refused.
pub const COMMISSIONED: [(ObjectAddress, &str, usize); 8] = [
    (ObjectAddress::new(MAX_TORQUE, 0), "max torque", 2),
    (
        ObjectAddress::new(QUICK_STOP_OPTION, 0),
        "quick stop option",
        2,
    ),
    (
        ObjectAddress::new(ABORT_CONNECTION_OPTION, 0),
        "abort connection option",
        2,
    ),
    (
        ObjectAddress::new(SOFTWARE_POSITION_LIMIT, 1),
        "software position limit min",
        4,
    ),
    (
        ObjectAddress::new(SOFTWARE_POSITION_LIMIT, 2),
        "software position limit max",
        4,
    ),
    (
        ObjectAddress::new(FOLLOWING_ERROR_WINDOW, 0),
        "following error window",
        4,
    ),
    (
        ObjectAddress::new(CONSUMER_HEARTBEAT_TIME, 1),
        "heartbeat consumer",
        4,
    ),
    (
        ObjectAddress::new(PRODUCER_HEARTBEAT_TIME, 0),
        "heartbeat producer",
        2,
    ),
];

/// The identity sub-indices of 0x1018 a record keeps, with their names.
pub const IDENTITY_FIELDS: [(u8, &str); 4] = [
    (1, "vendor-ID"),
    (2, "product code"),
    (3, "revision"),
    (4, "serial number"),
];

/// One stored value.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoredValue {
    /// What it is (for people; the index decides).
    pub what: String,
    /// Object.
    pub index: u16,
    /// Sub-index.
    pub sub: u8,
    /// The value, as a signed integer of the object's size.
    pub value: i64,
}

impl StoredValue {
    /// Its object (the file keeps `index` and `sub` as two keys).
    pub fn object(&self) -> ObjectAddress {
        ObjectAddress::new(self.index, self.sub)
    }
}

/// A drive's identity, 0x1018:1..4.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Identity {
    /// 0x1018:1.
    pub vendor_id: u32,
    /// 0x1018:2.
    pub product_code: u32,
    /// 0x1018:3.
    pub revision: u32,
    /// 0x1018:4: tells two drives of one model apart.
    pub serial_number: u32,
}

impl Identity {
    /// The four fields in sub-index order.
    pub fn fields(&self) -> [u32; 4] {
        [
            self.vendor_id,
            self.product_code,
            self.revision,
            self.serial_number,
        ]
    }
}

/// One commissioned drive.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeRecord {
    /// Its role's name in the bus map (`drive_a`).
    pub name: String,
    /// Its node id.
    pub id: u8,
    /// Who it was.
    pub identity: Identity,
    /// What it stored, read back after a reset.
    pub value: Vec<StoredValue>,
}

/// What `tbm commission` did, per drive.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommissioningRecord {
    /// When, RFC 3339 UTC.
    pub commissioned_at: String,
    /// The bus map it was done with, as named.
    pub busmap: String,
    /// The drives.
    pub node: Vec<NodeRecord>,
}

/// A record that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RecordError {
    /// Unreadable or not a record.
    #[error("commissioning record {path}: {reason}")]
    File {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
    /// The record and the bus map (with the limits in force) disagree: the drives were
    /// commissioned for other values.
    #[error(
        "{node}: {what} ({object}): the commissioning record says {recorded}, the bus map and limits now give {now}: \
         commission the drives again (tbm commission)"
    )]
    Differs {
        /// The drive.
        node: String,
        /// The object.
        what: &'static str,
        /// Its address.
        object: ObjectAddress,
        /// The record's value.
        recorded: i64,
        /// What the start-up would write.
        now: String,
    },
    /// The record has the drive but not this value (written by an older tbm, or by hand).
    #[error(
        "{node}: {what} ({object}) is not in the commissioning record: commission the drives again (tbm commission)"
    )]
    NotRecorded {
        /// The drive.
        node: String,
        /// The object.
        what: &'static str,
        /// Its address.
        object: ObjectAddress,
    },
    /// The record has the drive under another node id than the map.
    #[error(
        "{node} is node {map_id} in the bus map but node {recorded_id} in the commissioning record: commission the drives again (tbm commission)"
    )]
    OtherId {
        /// The drive.
        node: String,
        /// Its id in the map.
        map_id: u8,
        /// Its id in the record.
        recorded_id: u8,
    },
    /// The record has no entry for a drive of the map.
    #[error(
        "{node} (node {id}) is not in the commissioning record: commission it (tbm commission)"
    )]
    Missing {
        /// The drive.
        node: String,
        /// Its node id in the map.
        id: u8,
    },
}

/// The name and size of a commissioned object.
pub fn commissioned(object: ObjectAddress) -> Option<(&'static str, usize)> {
    COMMISSIONED
        .iter()
        .find(|(o, _, _)| *o == object)
        .map(|(_, what, len)| (*what, *len))
}

/// The writes of a commissioning: the start-up's, without the mode of operation (a setting of
/// the run, not a limit).
pub fn commissioning_steps(c: &StartupConfig) -> Vec<StartupStep> {
    startup_steps(c)
        .into_iter()
        .filter(|s| s.object.index != MODES_OF_OPERATION)
        .collect()
}

impl CommissioningRecord {
    /// Where the record of the bus map file `busmap` lives: beside it, `<stem>.commissioning.toml`.
    pub fn path_beside(busmap: &Path) -> PathBuf {
        busmap.with_extension("commissioning.toml")
    }

    /// Read and check a record.
    pub fn load(path: &Path) -> Result<Self, RecordError> {
        let err = |reason: String| RecordError::File {
            path: path.display().to_string(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let r: Self = toml::from_str(&text).map_err(|e| err(e.to_string()))?;
        for n in &r.node {
            for v in &n.value {
                if commissioned(v.object()).is_none() {
                    return Err(err(format!(
                        "{}: {} is not an object tbm commissions",
                        n.name,
                        v.object()
                    )));
                }
            }
        }
        Ok(r)
    }

    /// The record as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// The drive `name`'s entry.
    pub fn node(&self, name: &str) -> Option<&NodeRecord> {
        self.node.iter().find(|n| n.name == name)
    }

    /// Check that the drive `name` (node `id`) was commissioned with what its start-up `config`
    /// writes now.
    pub fn check_config(
        &self,
        name: &str,
        id: u8,
        config: &StartupConfig,
    ) -> Result<&NodeRecord, RecordError> {
        let Some(n) = self.node(name) else {
            return Err(RecordError::Missing {
                node: name.to_string(),
                id,
            });
        };
        if n.id != id {
            return Err(RecordError::OtherId {
                node: name.to_string(),
                map_id: id,
                recorded_id: n.id,
            });
        }
        for step in commissioning_steps(config) {
            let Some(recorded) = n.value.iter().find(|v| v.object() == step.object) else {
                return Err(RecordError::NotRecorded {
                    node: name.to_string(),
                    what: step.what,
                    object: step.object,
                });
            };
            let now = le_signed(&step.value);
            if recorded.value != now {
                return Err(RecordError::Differs {
                    node: name.to_string(),
                    what: step.what,
                    object: step.object,
                    recorded: recorded.value,
                    now: now.to_string(),
                });
            }
        }
        Ok(n)
    }
}

impl NodeRecord {
    /// The reads a start-up makes first: the identity (the very drive, by its serial number),
    /// then every stored value, each compared with the record and never written.
    pub fn checks(&self) -> Vec<StartupStep> {
        let mut steps: Vec<StartupStep> = IDENTITY_FIELDS
            .iter()
            .zip(self.identity.fields())
            .map(|((sub, what), value)| StartupStep {
                what,
                object: ObjectAddress::new(IDENTITY, *sub),
                value: value.to_le_bytes().to_vec(),
                read_back: ObjectAddress::new(IDENTITY, *sub),
                kind: StepKind::Stored,
            })
            .collect();
        for v in &self.value {
            let Some((what, len)) = commissioned(v.object()) else {
                continue; // refused at load
            };
            steps.push(StartupStep {
                what,
                object: v.object(),
                value: v.value.to_le_bytes()[..len].to_vec(),
                read_back: v.object(),
                kind: StepKind::Stored,
            });
        }
        steps
    }
}
