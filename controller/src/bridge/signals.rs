//! The bus-map signals the controller uses, resolved once to PDO slots.

use firmware_bridge::busmap::{BusMap, Direction, NodeRole};

use crate::recorder::MAX_EXTRA;

/// Prefix of the simulation-only values recorded as extra `samples.csv` columns.
pub const SIM_PREFIX: &str = "sim_";

/// Where a value sits: a PDO's COB-ID and the position in its mapping.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Slot {
    /// COB-ID.
    pub cob_id: u16,
    /// Position in the mapping.
    pub position: usize,
}

/// A required signal is missing from the bus map, or is in the wrong direction.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("bus map has no {direction} signal named {name:?}, which the controller needs")]
pub struct SignalsError {
    /// The signal.
    pub name: String,
    /// `TPDO` or `RPDO`.
    pub direction: &'static str,
}

/// The feedback slots of one drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DriveSlots {
    /// Statusword 0x6041.
    pub statusword: Slot,
    /// Position actual 0x6064, deg.
    pub position_deg: Slot,
    /// Torque actual 0x6077, N m.
    pub torque_nm: Slot,
    /// Velocity actual 0x606C, deg/s (optional in a map).
    pub velocity_deg_s: Option<Slot>,
}

/// The command slots of one drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DriveTargets {
    /// Target position 0x607A, deg.
    pub position_deg: Slot,
    /// Target torque 0x6071, N m.
    pub torque_nm: Slot,
    /// Controlword 0x6040.
    pub controlword: Slot,
    /// Target velocity 0x60FF, deg/s (optional).
    pub velocity_deg_s: Option<Slot>,
}

/// Every slot the controller reads or writes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Signals {
    /// Strain gauge A.
    pub torque_a_nm: Slot,
    /// Strain gauge B.
    pub torque_b_nm: Slot,
    /// Angle sensor A.
    pub angle_a_deg: Slot,
    /// Angle sensor B.
    pub angle_b_deg: Slot,
    /// Angle sensor S.
    pub angle_s_deg: Slot,
    /// E-stop input.
    pub estop: Slot,
    /// Lumbar angle of the simulated instrument, where the map has it.
    pub lumbar_deg: Option<Slot>,
    /// Names of the `sim_` TPDO signals of simulation-only nodes (at most [`MAX_EXTRA`], map
    /// order): recorded as `samples.csv` columns, never given to the protocol or the supervisor.
    pub sim_names: Vec<String>,
    /// Their slots, read only when the simulation-only nodes are taken (`None`: empty cells).
    pub sim_slots: Vec<Option<Slot>>,
    /// Drive A feedback.
    pub drive_a: DriveSlots,
    /// Drive B feedback.
    pub drive_b: DriveSlots,
    /// Drive A targets.
    pub drive_a_targets: DriveTargets,
    /// Drive B targets.
    pub drive_b_targets: DriveTargets,
    /// Sync pulse output.
    pub sync_pulse: Slot,
    /// The TPDOs that must arrive every cycle (COB-IDs, sorted).
    pub expected_tpdos: Vec<u16>,
}

fn get(map: &BusMap, name: &str, dir: Direction) -> Option<Slot> {
    map.signal(name)
        .filter(|r| r.direction == dir)
        .map(|r| Slot {
            cob_id: r.cob_id,
            position: r.position,
        })
}

fn need(map: &BusMap, name: &str, dir: Direction) -> Result<Slot, SignalsError> {
    get(map, name, dir).ok_or_else(|| SignalsError {
        name: name.into(),
        direction: match dir {
            Direction::Tpdo => "TPDO",
            Direction::Rpdo => "RPDO",
        },
    })
}

impl Signals {
    /// Resolve from a bus map. `with_simulation_only` also takes the simulated instrument.
    pub fn resolve(map: &BusMap, with_simulation_only: bool) -> Result<Self, SignalsError> {
        use Direction::{Rpdo, Tpdo};
        let drive = |p: &str| -> Result<DriveSlots, SignalsError> {
            Ok(DriveSlots {
                statusword: need(map, &format!("{p}_statusword"), Tpdo)?,
                position_deg: need(map, &format!("{p}_position_deg"), Tpdo)?,
                torque_nm: need(map, &format!("{p}_torque_nm"), Tpdo)?,
                velocity_deg_s: get(map, &format!("{p}_velocity_deg_s"), Tpdo),
            })
        };
        let targets = |p: &str| -> Result<DriveTargets, SignalsError> {
            Ok(DriveTargets {
                position_deg: need(map, &format!("{p}_target_position_deg"), Rpdo)?,
                torque_nm: need(map, &format!("{p}_target_torque_nm"), Rpdo)?,
                controlword: need(map, &format!("{p}_controlword"), Rpdo)?,
                velocity_deg_s: get(map, &format!("{p}_target_velocity_deg_s"), Rpdo),
            })
        };
        let lumbar_deg = if with_simulation_only {
            get(map, "lumbar_deg", Tpdo)
        } else {
            None
        };
        let sim_names = sim_columns(map);
        let sim_slots = sim_names
            .iter()
            .map(|n| {
                if with_simulation_only {
                    get(map, n, Tpdo)
                } else {
                    None
                }
            })
            .collect();
        let mut s = Signals {
            torque_a_nm: need(map, "torque_a_nm", Tpdo)?,
            torque_b_nm: need(map, "torque_b_nm", Tpdo)?,
            angle_a_deg: need(map, "angle_a_deg", Tpdo)?,
            angle_b_deg: need(map, "angle_b_deg", Tpdo)?,
            angle_s_deg: need(map, "angle_s_deg", Tpdo)?,
            estop: need(map, "estop", Tpdo)?,
            lumbar_deg,
            sim_names,
            sim_slots,
            drive_a: drive(NodeRole::DriveA.name())?,
            drive_b: drive(NodeRole::DriveB.name())?,
            drive_a_targets: targets(NodeRole::DriveA.name())?,
            drive_b_targets: targets(NodeRole::DriveB.name())?,
            sync_pulse: need(map, "sync_pulse", Rpdo)?,
            expected_tpdos: Vec::new(),
        };
        let mut cobs: Vec<u16> = [
            s.torque_a_nm,
            s.torque_b_nm,
            s.angle_a_deg,
            s.angle_b_deg,
            s.angle_s_deg,
            s.estop,
            s.drive_a.statusword,
            s.drive_a.position_deg,
            s.drive_a.torque_nm,
            s.drive_b.statusword,
            s.drive_b.position_deg,
            s.drive_b.torque_nm,
        ]
        .iter()
        .map(|x| x.cob_id)
        .chain(s.drive_a.velocity_deg_s.map(|x| x.cob_id))
        .chain(s.drive_b.velocity_deg_s.map(|x| x.cob_id))
        .chain(s.lumbar_deg.map(|x| x.cob_id))
        .collect();
        cobs.sort_unstable();
        cobs.dedup();
        s.expected_tpdos = cobs;
        Ok(s)
    }
}

/// The `sim_` TPDO signals of the map's simulation-only nodes, in map order, at most
/// [`MAX_EXTRA`] (the rest are left out with a log line): the `samples.csv` columns of the
/// simulated plant's internal values, present on hardware too (empty there).
pub fn sim_columns(map: &BusMap) -> Vec<String> {
    let mut names: Vec<String> = map
        .nodes
        .iter()
        .filter(|n| n.simulation_only)
        .flat_map(|n| n.tpdo.iter())
        .flat_map(|p| p.entry.iter())
        .filter(|e| e.signal.starts_with(SIM_PREFIX))
        .map(|e| e.signal.clone())
        .collect();
    if names.len() > MAX_EXTRA {
        tracing::warn!(
            left_out = ?&names[MAX_EXTRA..],
            "more sim_ signals than samples.csv columns; the rest are not recorded"
        );
        names.truncate(MAX_EXTRA);
    }
    names
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_builtin_map_has_every_signal() {
        let map = BusMap::builtin();
        let s = Signals::resolve(&map, true).unwrap();
        assert!(s.lumbar_deg.is_some());
        // sensor TPDO1+2, drive A TPDO1+2, drive B TPDO1+2, instrument TPDO1
        assert_eq!(s.expected_tpdos.len(), 7, "{:x?}", s.expected_tpdos);
        let hw = Signals::resolve(&map, false).unwrap();
        assert!(hw.lumbar_deg.is_none());
        assert_eq!(hw.expected_tpdos.len(), 6);
        // The instrument's L4/5 loads: named in both cases, read only in simulation.
        let names = [
            "sim_l45_compression_n",
            "sim_l45_shear_n",
            "sim_l45_moment_nm",
        ];
        assert_eq!(s.sim_names, names);
        assert_eq!(hw.sim_names, names);
        assert!(s.sim_slots.iter().all(|x| x.is_some()));
        assert!(hw.sim_slots.iter().all(|x| x.is_none()));
    }

    #[test]
    fn a_map_without_a_needed_signal_is_refused_by_name() {
        let text = BusMap::builtin()
            .to_toml()
            .unwrap()
            .replace("\"torque_a_nm\"", "\"torque_x_nm\"");
        let map = BusMap::from_toml(&text).unwrap();
        let e = Signals::resolve(&map, false).unwrap_err();
        assert_eq!(e.name, "torque_a_nm");
    }
}
