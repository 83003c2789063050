//! A *sample*: everything the controller knows about the machine after one 50 Hz cycle.
//!
//! The bridge assembles one [`Sample`] per SYNC from the PDOs of that cycle. A value that did not
//! arrive in this cycle is `None` (stale), never the previous value silently reused (DESIGN.md,
//! "one 20 ms cycle", step 3).

use serde::{Deserialize, Serialize};

/// Sampling period of the machine: 50 Hz (paper sect. 2.3.1).
pub const SAMPLE_PERIOD_S: f64 = 0.02;

/// The CiA 402 power state of a drive, as far as protocols and safety care.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum DriveStatus {
    /// Not ready / switch on disabled / ready to switch on / switched on: no torque.
    #[default]
    Disabled,
    /// Operation enabled: the drive follows its target.
    Enabled,
    /// Quick stop active: the drive is braking.
    QuickStop,
    /// Fault or fault reaction active.
    Fault,
}

/// The NMT state a node last announced in its heartbeat (CiA 301 §7.2.8.3.2.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeState {
    /// The boot-up message: the node has just initialised.
    BootUp,
    /// Pre-operational: SDO and NMT only, no PDOs.
    PreOperational,
    /// Operational: PDOs flow.
    Operational,
    /// Stopped: NMT and heartbeat only; RPDOs are ignored.
    Stopped,
}

/// What one drive reported in this cycle (its TPDO and heartbeat).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct DriveFeedback {
    /// Power state from the statusword; `None` when the status PDO did not arrive.
    pub status: Option<DriveStatus>,
    /// Torque actual (0x6077) in N m.
    pub torque_actual_nm: Option<f64>,
    /// Position actual (0x6064) as the axis angle in degrees.
    pub position_deg: Option<f64>,
    /// Velocity actual (0x606C) in deg/s.
    pub velocity_deg_s: Option<f64>,
    /// The drive's heartbeat is within its consumer time.
    pub heartbeat_ok: bool,
    /// Error code of an EMCY received in this cycle (0 = error reset is not reported here).
    pub emcy_code: Option<u16>,
    /// The NMT state of its last heartbeat; `None` before one was heard.
    pub nmt: Option<NodeState>,
    /// Boot-up messages heard from it since the controller started (a reset node shows as one
    /// more).
    pub boot_ups: u32,
}

/// Copies of the expected TPDOs: frames that were not taken as the cycle's data. Counted from
/// the previous sample's close to this one's (a copy after the previous cycle closed is counted
/// here).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct PdoCopies {
    /// A second (or later) frame on one expected TPDO's COB-ID after one SYNC: a duplicate. The
    /// first after the SYNC was taken; a duplicate never is.
    pub duplicates: u32,
    /// The first duplicated COB-ID.
    pub duplicate_cob_id: Option<u16>,
    /// Duplicates whose values differ from the first frame's: two senders on one COB-ID. Before
    /// the cycle closed, the cycle's values of that TPDO are unknown and its fields are left
    /// empty; after the close, the closed sample is not changed.
    pub conflicts: u32,
    /// The most frames heard on any one expected TPDO's COB-ID after one SYNC (1 on a healthy
    /// bus; 2 with a CAN double reception).
    pub most_of_one: u32,
    /// An expected TPDO first heard after its cycle had closed (too late to be used, and never
    /// used for the next cycle).
    pub late: u32,
}

impl PdoCopies {
    /// Whether there were none.
    pub fn is_empty(&self) -> bool {
        self.duplicates == 0 && self.late == 0
    }
}

/// One cycle's view of the machine.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Sample {
    /// Cycle number since the loop started (one per SYNC).
    pub cycle: u64,
    /// Time since the loop started, s (cycle times the SYNC period in lock-step).
    pub t_s: f64,
    /// Strain-gauge torque about axis A, N m.
    pub torque_a_nm: Option<f64>,
    /// Strain-gauge torque about axis B, N m.
    pub torque_b_nm: Option<f64>,
    /// Angle sensor A, deg (phi_A; -60 deg puts A-S on the global x axis, paper sect. 2.5.11).
    pub angle_a_deg: Option<f64>,
    /// Angle sensor B, deg.
    pub angle_b_deg: Option<f64>,
    /// Angle sensor S (mobile table hinge), deg.
    pub angle_s_deg: Option<f64>,
    /// Lumbar angle, deg, where an instrument gives it (simulated plant only; on hardware it comes
    /// from the motion-capture file afterwards).
    pub lumbar_deg: Option<f64>,
    /// The e-stop input of the sensor node (true = pressed).
    pub estop_pressed: Option<bool>,
    /// Drive A (flexion/extension motor).
    pub drive_a: DriveFeedback,
    /// Drive B (length adjustment motor).
    pub drive_b: DriveFeedback,
    /// The sensor node's heartbeat is within its consumer time (its loss trips, like a drive's).
    pub sensor_heartbeat_ok: bool,
    /// The COB-ID of a frame seen in this cycle on one of the controller's own COB-IDs (NMT,
    /// SYNC, its heartbeat, its RPDOs, its SDO requests) that it did not send: a second master.
    pub foreign_cob_id: Option<u16>,
    /// TPDO frames not taken as this cycle's data (duplicates, late answers).
    pub pdo_copies: PdoCopies,
}
