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
}

impl Sample {
    /// Angular velocity of axis A from this and the previous sample, deg/s (`None` if either angle
    /// is stale or the time step is not positive).
    pub fn angle_a_rate_deg_s(&self, previous: &Sample) -> Option<f64> {
        let dt = self.t_s - previous.t_s;
        match (self.angle_a_deg, previous.angle_a_deg) {
            (Some(a), Some(b)) if dt > 0.0 => Some((a - b) / dt),
            _ => None,
        }
    }
}
