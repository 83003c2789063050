//! The investigator's hands on the mobile table (sect. 2.2).

/// The investigator's hands on the mobile table (sect. 2.2: neutral and ROM are found by moving
/// the table by hand in idle mode). The push acts at hinge S, at right angles to A-S, so it is a
/// torque about axis A on the machine (flexion positive) that the strain gauge, on the motor
/// shaft, does not see.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Hand {
    /// Hands off the table.
    #[default]
    Off,
    /// A steady push, N m about axis A.
    Torque {
        /// Torque about axis A, N m (flexion positive).
        torque_nm: f64,
    },
    /// The hands guide the table towards an angle of A, as a compliant arm does: a spring and
    /// damper about axis A ([`HAND_STIFFNESS_NM_PER_DEG`], [`HAND_DAMPING_NMS_PER_DEG`]), the push
    /// never beyond [`HAND_MAX_TORQUE_NM`].
    Guide {
        /// The angle of A the hands move the table to, deg.
        angle_a_deg: f64,
    },
}

/// The largest torque about axis A the investigator's hands exert, N m (CHOICE: a two-handed
/// push of about 150 N at the 0.42 m of |AS|).
pub const HAND_MAX_TORQUE_NM: f64 = 60.0;
/// Stiffness of the guiding hands about axis A, N m/deg (CHOICE: 115 N m/rad is 650 N/m at S,
/// within the hundreds of N/m of a human arm's end-point stiffness, Mussa-Ivaldi et al. 1985;
/// against the subject's ~1 N m/deg the table stops a third of the way short of the aim, as a
/// hand does that meets resistance).
pub const HAND_STIFFNESS_NM_PER_DEG: f64 = 2.0;
/// How fast the guiding hands move their aim, deg/s (CHOICE: the investigator moves the table
/// slowly to the extremes, at the paper's 10 deg/s of the protocols, sect. 2.2, well inside the
/// supervisor's velocity bound).
pub const HAND_GUIDE_VELOCITY_DEG_S: f64 = 10.0;
/// Damping of the guiding hands about axis A, N m s/deg (CHOICE: about critical for the table,
/// lever and coupled subject, ~4.5 kg m^2, with the stiffness above: the investigator moves
/// the table to the aim without overshoot).
pub const HAND_DAMPING_NMS_PER_DEG: f64 = 0.8;

impl Hand {
    /// The torque about axis A at angle `angle_deg` and velocity `velocity_deg_s` of A, N m, the
    /// guiding hands aiming at `aim_deg` moving at `aim_velocity_deg_s`.
    pub fn torque_nm(
        &self,
        angle_deg: f64,
        velocity_deg_s: f64,
        aim_deg: f64,
        aim_velocity_deg_s: f64,
    ) -> f64 {
        let t = match *self {
            Hand::Off => 0.0,
            Hand::Torque { torque_nm } => torque_nm,
            Hand::Guide { .. } => {
                HAND_STIFFNESS_NM_PER_DEG * (aim_deg - angle_deg)
                    + HAND_DAMPING_NMS_PER_DEG * (aim_velocity_deg_s - velocity_deg_s)
            }
        };
        if t.is_finite() {
            t.clamp(-HAND_MAX_TORQUE_NM, HAND_MAX_TORQUE_NM)
        } else {
            0.0
        }
    }
}
