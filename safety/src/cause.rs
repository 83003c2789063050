//! *Trip causes*: why the supervisor removed torque, with the values that made it do so.
//!
//! Every cause has a fieldless [`CauseKind`]; the latched set of a trip is a [`CauseSet`], a
//! bitset over the kinds, so that keeping "every cause seen while tripped" never allocates.

use std::fmt;

use protocols::{DriveStatus, NodeState, Sample};
use serde::{Serialize, Serializer};

/// One of the two motor axes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    /// Motor A: flexion/extension about axis A.
    A,
    /// Motor B: length adjustment about joint B.
    B,
}

impl Axis {
    /// Both axes, A first.
    pub const BOTH: [Axis; 2] = [Axis::A, Axis::B];

    /// Index into per-axis arrays: A = 0, B = 1.
    pub fn index(self) -> usize {
        match self {
            Axis::A => 0,
            Axis::B => 1,
        }
    }
}

/// One value per axis, indexed by [`Axis`] (never by a bare number).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PerAxis<T>([T; 2]);

impl<T: Copy> PerAxis<T> {
    /// `value` for both axes.
    pub const fn both(value: T) -> Self {
        Self([value; 2])
    }
}

impl<T> PerAxis<T> {
    /// `a` for axis A and `b` for axis B.
    pub const fn new(a: T, b: T) -> Self {
        Self([a, b])
    }

    /// The value of each axis from `f`.
    pub fn from_fn(mut f: impl FnMut(Axis) -> T) -> Self {
        Self(Axis::BOTH.map(&mut f))
    }

    /// Each value through `f`.
    pub fn map<U>(self, mut f: impl FnMut(Axis, T) -> U) -> PerAxis<U> {
        let [a, b] = self.0;
        PerAxis([f(Axis::A, a), f(Axis::B, b)])
    }

    /// The values with their axes, A first.
    pub fn iter(&self) -> impl Iterator<Item = (Axis, &T)> {
        Axis::BOTH.into_iter().zip(&self.0)
    }

    /// The values, A first.
    pub fn values(&self) -> impl Iterator<Item = &T> {
        self.0.iter()
    }

    /// The values to change, A first.
    pub fn values_mut(&mut self) -> impl Iterator<Item = &mut T> {
        self.0.iter_mut()
    }

    /// The values to change with their axes, A first.
    pub fn iter_mut(&mut self) -> impl Iterator<Item = (Axis, &mut T)> {
        Axis::BOTH.into_iter().zip(&mut self.0)
    }
}

impl<T> std::ops::Index<Axis> for PerAxis<T> {
    type Output = T;

    fn index(&self, axis: Axis) -> &T {
        &self.0[axis.index()]
    }
}

impl<T> std::ops::IndexMut<Axis> for PerAxis<T> {
    fn index_mut(&mut self, axis: Axis) -> &mut T {
        &mut self.0[axis.index()]
    }
}

/// A sample field whose absence (stale, or a non-finite value) trips.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Field {
    /// Strain-gauge torque A (`Sample::torque_a_nm`).
    TorqueA,
    /// Strain-gauge torque B (`Sample::torque_b_nm`).
    TorqueB,
    /// Angle sensor A (`Sample::angle_a_deg`).
    AngleA,
    /// Angle sensor B (`Sample::angle_b_deg`).
    AngleB,
    /// Angle sensor S (`Sample::angle_s_deg`).
    AngleS,
    /// The e-stop input (`Sample::estop_pressed`).
    Estop,
    /// Drive A's statusword (`Sample::drive_a.status`).
    DriveAStatus,
    /// Drive B's statusword (`Sample::drive_b.status`).
    DriveBStatus,
}

impl Field {
    /// Every watched field, in evaluation order.
    pub const ALL: [Field; 8] = [
        Field::TorqueA,
        Field::TorqueB,
        Field::AngleA,
        Field::AngleB,
        Field::AngleS,
        Field::Estop,
        Field::DriveAStatus,
        Field::DriveBStatus,
    ];

    /// Index into per-field arrays (position in [`Field::ALL`]).
    pub fn index(self) -> usize {
        self as usize
    }

    /// Whether this field carries a usable value in `s` (present and, for numbers, finite).
    pub fn is_fresh(self, s: &Sample) -> bool {
        fn finite(v: Option<f64>) -> bool {
            v.is_some_and(f64::is_finite)
        }
        match self {
            Field::TorqueA => finite(s.torque_a_nm),
            Field::TorqueB => finite(s.torque_b_nm),
            Field::AngleA => finite(s.angle_a_deg),
            Field::AngleB => finite(s.angle_b_deg),
            Field::AngleS => finite(s.angle_s_deg),
            Field::Estop => s.estop_pressed.is_some(),
            Field::DriveAStatus => s.drive_a.status.is_some(),
            Field::DriveBStatus => s.drive_b.status.is_some(),
        }
    }

    /// The kind of this field's [`TripCause::Stale`].
    fn stale_kind(self) -> CauseKind {
        match self {
            Field::TorqueA => CauseKind::StaleTorqueA,
            Field::TorqueB => CauseKind::StaleTorqueB,
            Field::AngleA => CauseKind::StaleAngleA,
            Field::AngleB => CauseKind::StaleAngleB,
            Field::AngleS => CauseKind::StaleAngleS,
            Field::Estop => CauseKind::StaleEstop,
            Field::DriveAStatus => CauseKind::StaleDriveAStatus,
            Field::DriveBStatus => CauseKind::StaleDriveBStatus,
        }
    }
}

/// Where a measured velocity came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum VelocitySource {
    /// Difference of two consecutive angle-sensor readings.
    AngleSensor,
    /// The drive's velocity actual (0x606C).
    Drive,
}

/// Why a proposed setpoint was refused (it never reaches the drive).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SetpointFault {
    /// A NaN or infinite target, velocity or torque.
    NotFinite,
    /// A position target with neither a previous command nor a measured position to limit the
    /// step against.
    NoPositionReference,
}

/// Why the recorder stopped recording (the recorder reports it; the supervisor trips on it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RecorderFault {
    /// No space left on the device (ENOSPC, EDQUOT).
    DiskFull,
    /// Any other write or sync error.
    WriteFailed,
}

/// What went wrong on the CAN bus in a cycle, as the loop saw it (the loop reports it; the
/// supervisor trips on it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BusFault {
    /// The CAN controller is bus-off, or the interface is down: nothing can be sent.
    BusOff,
    /// The CAN controller is error-passive: its frames may no longer reach the others.
    ErrorPassive,
    /// The transmit queue stayed full through the cycle's retries: a frame was not sent.
    TxQueueFull,
    /// The other side of the bus is gone (a shared-memory peer, a closed socket).
    PeerGone,
    /// Any other failure to send or receive.
    Io,
}

/// Why the supervisor tripped, with the values that caused it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "cause")]
pub enum TripCause {
    /// Power-on / restart interlock: a new supervisor starts tripped and needs an acknowledge.
    StartInterlock,
    /// Strain-gauge torque over its limit (strictly greater).
    TorqueOverLimit {
        /// Axis.
        axis: Axis,
        /// Measured torque, N m.
        torque_nm: f64,
        /// The limit, N m.
        limit_nm: f64,
    },
    /// Measured angular velocity over the trip bound.
    VelocityOverLimit {
        /// Axis.
        axis: Axis,
        /// Where the velocity was measured.
        source: VelocitySource,
        /// Measured velocity, deg/s.
        velocity_deg_s: f64,
        /// The trip bound, deg/s.
        limit_deg_s: f64,
    },
    /// Angle sensor outside the machine's angle range.
    AngleOutOfRange {
        /// Axis.
        axis: Axis,
        /// Measured angle, deg.
        angle_deg: f64,
        /// Range minimum, deg.
        min_deg: f64,
        /// Range maximum, deg.
        max_deg: f64,
    },
    /// Angle sensor A outside the subject's ROM widened by its margin.
    RomExceeded {
        /// Measured phi_A, deg.
        angle_deg: f64,
        /// ROM minimum minus margin, deg.
        min_deg: f64,
        /// ROM maximum plus margin, deg.
        max_deg: f64,
    },
    /// A field missing (or non-finite) for more consecutive cycles than its tolerance.
    Stale {
        /// The field.
        field: Field,
        /// Consecutive cycles without a usable value.
        cycles: u32,
    },
    /// A drive's heartbeat not within its consumer time for more cycles than tolerated.
    HeartbeatLost {
        /// Axis.
        axis: Axis,
        /// Consecutive cycles without heartbeat.
        cycles: u32,
    },
    /// The sensor node's heartbeat not within its consumer time for more cycles than tolerated.
    SensorHeartbeatLost {
        /// Consecutive cycles without heartbeat.
        cycles: u32,
    },
    /// An EMCY from a drive.
    Emcy {
        /// Axis.
        axis: Axis,
        /// EMCY error code.
        code: u16,
    },
    /// A drive in Fault while it was asked to follow a setpoint.
    DriveFault {
        /// Axis.
        axis: Axis,
    },
    /// Gauge torque and drive torque actual disagree beyond the threshold for too long.
    TorqueDisagreement {
        /// Axis.
        axis: Axis,
        /// Strain-gauge torque, N m.
        gauge_nm: f64,
        /// Drive torque actual (0x6077), N m.
        drive_nm: f64,
        /// Consecutive disagreeing cycles.
        cycles: u32,
    },
    /// Angle sensor A and drive A position actual disagree beyond the threshold for too long.
    AngleDisagreement {
        /// Angle sensor A, deg.
        sensor_deg: f64,
        /// Drive A position actual (0x6064), deg.
        drive_deg: f64,
        /// Consecutive disagreeing cycles.
        cycles: u32,
    },
    /// The loop missed more cycles than tolerated.
    LoopOverrun {
        /// Cycles missed before this one.
        missed_cycles: u32,
    },
    /// The operator's stop.
    OperatorStop,
    /// The e-stop input is pressed.
    EstopPressed,
    /// A frame on one of the controller's own COB-IDs (NMT, SYNC, heartbeat, RPDO, SDO request)
    /// that it did not send: another master is on the bus and may command the drives.
    ForeignMaster {
        /// The COB-ID.
        cob_id: u16,
    },
    /// No sign of the operator's UI within the watchdog time while a protocol runs.
    OperatorAbsent {
        /// Cycles since the UI was last seen (`None`: never).
        cycles_ago: Option<u32>,
    },
    /// The recorder's queue is full: a sample would be lost.
    RecorderFull,
    /// Copies of expected TPDOs (a second frame on one COB-ID after one SYNC) in more
    /// consecutive cycles than tolerated, one with other values than the first (which of the
    /// two is real is unknown), or more frames of one TPDO after one SYNC than a healthy bus
    /// delivers: a second sender on the nodes' COB-IDs.
    PdoDuplicate {
        /// The first duplicated COB-ID of the tripping cycle.
        cob_id: u16,
        /// Consecutive cycles with duplicates.
        cycles: u32,
    },
    /// A gauge torque changed from one cycle to the next by more than the machine can.
    TorqueStep {
        /// Axis.
        axis: Axis,
        /// The previous cycle's reading, N m.
        from_nm: f64,
        /// This cycle's reading, N m.
        to_nm: f64,
        /// The bound, N m.
        max_nm: f64,
    },
    /// The CAN bus failed in this cycle: a command may not have reached the drives.
    BusFault {
        /// What failed.
        fault: BusFault,
    },
    /// The recorder could not write the trial (a full disk, a write error): nothing more would
    /// be recorded, so nothing more may move.
    RecorderFault {
        /// What failed.
        fault: RecorderFault,
    },
    /// A drive's heartbeat says it left NMT Operational: it ignores every RPDO, the quick stop
    /// included.
    DriveNotOperational {
        /// Axis.
        axis: Axis,
        /// The state its heartbeat announced.
        state: NodeState,
    },
    /// A drive reports operation enabled while the controller commands it off, for more cycles
    /// than [`DRIVE_MISMATCH_TOLERANCE_CYCLES`](crate::DRIVE_MISMATCH_TOLERANCE_CYCLES): someone
    /// else commands it, or it does not obey.
    DriveStateMismatch {
        /// Axis.
        axis: Axis,
        /// What the drive reports.
        status: DriveStatus,
        /// Consecutive disagreeing cycles.
        cycles: u32,
    },
    /// A proposed setpoint the filter refuses.
    InvalidSetpoint {
        /// Axis.
        axis: Axis,
        /// Why.
        fault: SetpointFault,
    },
}

impl TripCause {
    /// The kind of this cause.
    pub fn kind(&self) -> CauseKind {
        use CauseKind as K;
        let by_axis = |axis: &Axis, a: K, b: K| match axis {
            Axis::A => a,
            Axis::B => b,
        };
        match self {
            TripCause::StartInterlock => K::StartInterlock,
            TripCause::TorqueOverLimit { axis, .. } => {
                by_axis(axis, K::TorqueAOverLimit, K::TorqueBOverLimit)
            }
            TripCause::VelocityOverLimit { axis, .. } => {
                by_axis(axis, K::VelocityAOverLimit, K::VelocityBOverLimit)
            }
            TripCause::AngleOutOfRange { axis, .. } => {
                by_axis(axis, K::AngleAOutOfRange, K::AngleBOutOfRange)
            }
            TripCause::RomExceeded { .. } => K::RomExceeded,
            TripCause::Stale { field, .. } => field.stale_kind(),
            TripCause::HeartbeatLost { axis, .. } => {
                by_axis(axis, K::HeartbeatLostA, K::HeartbeatLostB)
            }
            TripCause::SensorHeartbeatLost { .. } => K::HeartbeatLostSensor,
            TripCause::Emcy { axis, .. } => by_axis(axis, K::EmcyA, K::EmcyB),
            TripCause::DriveFault { axis } => by_axis(axis, K::DriveFaultA, K::DriveFaultB),
            TripCause::TorqueDisagreement { axis, .. } => {
                by_axis(axis, K::TorqueDisagreementA, K::TorqueDisagreementB)
            }
            TripCause::AngleDisagreement { .. } => K::AngleDisagreementA,
            TripCause::LoopOverrun { .. } => K::LoopOverrun,
            TripCause::OperatorStop => K::OperatorStop,
            TripCause::EstopPressed => K::EstopPressed,
            TripCause::ForeignMaster { .. } => K::ForeignMaster,
            TripCause::OperatorAbsent { .. } => K::OperatorAbsent,
            TripCause::RecorderFull => K::RecorderFull,
            TripCause::RecorderFault { .. } => K::RecorderFault,
            TripCause::PdoDuplicate { .. } => K::PdoDuplicate,
            TripCause::BusFault { .. } => K::BusFault,
            TripCause::TorqueStep { axis, .. } => by_axis(axis, K::TorqueStepA, K::TorqueStepB),
            TripCause::DriveNotOperational { axis, .. } => {
                by_axis(axis, K::DriveNotOperationalA, K::DriveNotOperationalB)
            }
            TripCause::DriveStateMismatch { axis, .. } => {
                by_axis(axis, K::DriveStateMismatchA, K::DriveStateMismatchB)
            }
            TripCause::InvalidSetpoint { axis, .. } => {
                by_axis(axis, K::InvalidSetpointA, K::InvalidSetpointB)
            }
        }
    }
}

/// Defines [`CauseKind`] with its evaluation order, names and docs from one list.
macro_rules! cause_kinds {
    ($($kind:ident => $name:literal, $doc:literal;)*) => {
        /// The kind of a [`TripCause`], without its values: one bit of a [`CauseSet`].
        ///
        /// The order is the evaluation order: when several causes appear in the same cycle, the
        /// first kind in this order is the trip's primary cause (the torque limit comes first).
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[repr(u8)]
        pub enum CauseKind {
            $(#[doc = $doc] $kind,)*
        }

        impl CauseKind {
            /// Every kind, in evaluation order.
            pub const ALL: &'static [CauseKind] = &[$(CauseKind::$kind,)*];

            /// The name written in events.jsonl (a stable key for tools).
            pub fn name(self) -> &'static str {
                match self {
                    $(CauseKind::$kind => $name,)*
                }
            }

            /// The kind in the operator's words, as a refusal lists it (its doc line).
            pub fn words(self) -> &'static str {
                match self {
                    $(CauseKind::$kind => $doc,)*
                }
            }
        }
    };
}

cause_kinds! {
    TorqueAOverLimit => "torque_a_over_limit", "Torque A over its limit.";
    TorqueBOverLimit => "torque_b_over_limit", "Torque B over its limit.";
    EstopPressed => "estop_pressed", "The e-stop input is pressed.";
    ForeignMaster => "foreign_master", "Foreign traffic: a frame on the controller's own COB-IDs it did not send.";
    BusFault => "bus_fault", "The CAN bus failed (bus-off, error-passive, a frame not sent).";
    PdoDuplicate => "pdo_duplicate", "Conflicting TPDO copies, a third copy after one SYNC, or copies in consecutive cycles.";
    OperatorStop => "operator_stop", "The operator's stop.";
    InvalidSetpointA => "invalid_setpoint_a", "A refused setpoint for axis A.";
    InvalidSetpointB => "invalid_setpoint_b", "A refused setpoint for axis B.";
    RomExceeded => "rom_exceeded", "Angle A outside the subject's ROM plus margin.";
    AngleAOutOfRange => "angle_a_out_of_range", "Angle A outside the machine's range.";
    AngleBOutOfRange => "angle_b_out_of_range", "Angle B outside the machine's range.";
    VelocityAOverLimit => "velocity_a_over_limit", "Axis A velocity over its trip bound.";
    VelocityBOverLimit => "velocity_b_over_limit", "Axis B velocity over its trip bound.";
    TorqueStepA => "torque_step_a", "Gauge A stepped more in one cycle than the machine can.";
    TorqueStepB => "torque_step_b", "Gauge B stepped more in one cycle than the machine can.";
    DriveNotOperationalA => "drive_not_operational_a", "Drive A left NMT Operational.";
    DriveNotOperationalB => "drive_not_operational_b", "Drive B left NMT Operational.";
    StaleTorqueA => "stale_torque_a", "Torque A missing.";
    StaleTorqueB => "stale_torque_b", "Torque B missing.";
    StaleAngleA => "stale_angle_a", "Angle A missing.";
    StaleAngleB => "stale_angle_b", "Angle B missing.";
    StaleAngleS => "stale_angle_s", "Angle S missing.";
    StaleEstop => "stale_estop", "E-stop input missing.";
    StaleDriveAStatus => "stale_drive_a_status", "Drive A statusword missing.";
    StaleDriveBStatus => "stale_drive_b_status", "Drive B statusword missing.";
    HeartbeatLostA => "heartbeat_lost_a", "Drive A heartbeat lost.";
    HeartbeatLostB => "heartbeat_lost_b", "Drive B heartbeat lost.";
    HeartbeatLostSensor => "heartbeat_lost_sensor", "Sensor node heartbeat lost.";
    EmcyA => "emcy_a", "EMCY from drive A.";
    EmcyB => "emcy_b", "EMCY from drive B.";
    DriveFaultA => "drive_fault_a", "Drive A in Fault.";
    DriveFaultB => "drive_fault_b", "Drive B in Fault.";
    DriveStateMismatchA => "drive_state_mismatch_a", "Drive A enabled while commanded off.";
    DriveStateMismatchB => "drive_state_mismatch_b", "Drive B enabled while commanded off.";
    TorqueDisagreementA => "torque_disagreement_a", "Gauge A disagrees with drive A's torque.";
    TorqueDisagreementB => "torque_disagreement_b", "Gauge B disagrees with drive B's torque.";
    AngleDisagreementA => "angle_disagreement_a", "Angle sensor A disagrees with drive A's position.";
    LoopOverrun => "loop_overrun", "More missed cycles than tolerated.";
    OperatorAbsent => "operator_absent", "The operator's UI went silent (presence watchdog).";
    RecorderFull => "recorder_full", "The recorder's queue is full.";
    RecorderFault => "recorder_fault", "The recorder cannot write (disk full, write error).";
    StartInterlock => "start_interlock", "Restart interlock after power-on.";
}

/// Number of cause kinds (the size of per-kind arrays).
pub const CAUSE_KINDS: usize = CauseKind::ALL.len();

// A `CauseSet` is a `u64`.
const _: () = assert!(CAUSE_KINDS <= 64);

impl CauseKind {
    /// Index into per-kind arrays.
    pub fn index(self) -> usize {
        self as usize
    }
}

impl fmt::Display for CauseKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A set of cause kinds (a bitset: `Copy`, never allocates). Iterates in evaluation order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CauseSet(u64);

impl CauseSet {
    /// The empty set.
    pub const EMPTY: CauseSet = CauseSet(0);

    /// Add a kind.
    pub fn insert(&mut self, kind: CauseKind) {
        self.0 |= 1 << kind.index();
    }

    /// Whether the set holds `kind`.
    pub fn contains(self, kind: CauseKind) -> bool {
        self.0 & (1 << kind.index()) != 0
    }

    /// Whether the set is empty.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Number of kinds in the set.
    pub fn len(self) -> usize {
        self.0.count_ones() as usize
    }

    /// The kinds in the set, in evaluation order.
    pub fn iter(self) -> impl Iterator<Item = CauseKind> {
        CauseKind::ALL
            .iter()
            .copied()
            .filter(move |k| self.contains(*k))
    }
}

/// The kinds in the operator's words, `; ` between them (events.jsonl keeps the names).
impl fmt::Display for CauseSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, kind) in self.iter().enumerate() {
            if i > 0 {
                f.write_str("; ")?;
            }
            f.write_str(kind.words().trim_end_matches('.'))?;
        }
        Ok(())
    }
}

impl Serialize for CauseSet {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_seq(self.iter().map(CauseKind::name))
    }
}

/// A latched cause: what, in which cycle, and the sample that showed it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Trip {
    /// `Sample::cycle` of the cycle that latched it.
    pub cycle: u64,
    /// The cause and its values.
    pub cause: TripCause,
    /// The sample of that cycle.
    pub sample: Sample,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_are_unique_and_indexed_in_order() {
        for (i, k) in CauseKind::ALL.iter().enumerate() {
            assert_eq!(k.index(), i);
        }
        let mut names: Vec<_> = CauseKind::ALL.iter().map(|k| k.name()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), CAUSE_KINDS);
    }

    #[test]
    fn torque_a_is_the_first_kind() {
        assert_eq!(CauseKind::ALL[0], CauseKind::TorqueAOverLimit);
    }

    #[test]
    fn set_lists_kinds_in_order() {
        let mut s = CauseSet::EMPTY;
        s.insert(CauseKind::RecorderFull);
        s.insert(CauseKind::TorqueAOverLimit);
        s.insert(CauseKind::TorqueAOverLimit);
        assert_eq!(s.len(), 2);
        assert_eq!(
            s.to_string(),
            "Torque A over its limit; The recorder's queue is full"
        );
        assert!(s.contains(CauseKind::RecorderFull));
        assert!(!s.contains(CauseKind::EmcyA));
    }

    #[test]
    fn field_index_matches_all() {
        for (i, f) in Field::ALL.iter().enumerate() {
            assert_eq!(f.index(), i);
        }
    }
}

impl fmt::Display for Axis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Axis::A => "A",
            Axis::B => "B",
        })
    }
}

/// What the operator calls a watched field.
fn field_words(field: Field) -> &'static str {
    match field {
        Field::TorqueA => "gauge torque A",
        Field::TorqueB => "gauge torque B",
        Field::AngleA => "angle sensor A",
        Field::AngleB => "angle sensor B",
        Field::AngleS => "angle sensor S",
        Field::Estop => "the e-stop input",
        Field::DriveAStatus => "drive A's status",
        Field::DriveBStatus => "drive B's status",
    }
}

/// A trip cause in the operator's words, short enough for one line of the UI (`events.jsonl`
/// keeps the cause's JSON form with every value).
impl fmt::Display for TripCause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            TripCause::StartInterlock => {
                f.write_str("restart interlock after power-on: acknowledge with A")
            }
            TripCause::TorqueOverLimit {
                axis,
                torque_nm,
                limit_nm,
            } => write!(
                f,
                "torque {axis} {torque_nm:.1} N m over the limit {limit_nm:.0} N m"
            ),
            TripCause::VelocityOverLimit {
                axis,
                source,
                velocity_deg_s,
                limit_deg_s,
            } => {
                let by = match source {
                    VelocitySource::AngleSensor => "angle sensor",
                    VelocitySource::Drive => "drive",
                };
                write!(
                    f,
                    "velocity {axis} {velocity_deg_s:.1} deg/s ({by}) over {limit_deg_s:.1} deg/s"
                )
            }
            TripCause::AngleOutOfRange {
                axis,
                angle_deg,
                min_deg,
                max_deg,
            } => write!(
                f,
                "angle {axis} {angle_deg:.1} deg outside the machine's {min_deg:.0} .. {max_deg:.0} deg"
            ),
            TripCause::RomExceeded {
                angle_deg,
                min_deg,
                max_deg,
            } => write!(
                f,
                "angle A {angle_deg:.1} deg outside ROM+margin {min_deg:.1} .. {max_deg:.1} deg"
            ),
            TripCause::Stale { field, cycles } => {
                write!(f, "{} missing for {cycles} cycles", field_words(field))
            }
            TripCause::HeartbeatLost { axis, cycles } => {
                write!(f, "drive {axis} silent (no heartbeat for {cycles} cycles)")
            }
            TripCause::SensorHeartbeatLost { cycles } => {
                write!(f, "sensor node silent (no heartbeat for {cycles} cycles)")
            }
            TripCause::Emcy { axis, code } => write!(f, "drive {axis} reported error {code:04X}h"),
            TripCause::DriveFault { axis } => write!(f, "drive {axis} in fault"),
            TripCause::TorqueDisagreement {
                axis,
                gauge_nm,
                drive_nm,
                cycles,
            } => write!(
                f,
                "torque {axis}: gauge {gauge_nm:.1} vs drive {drive_nm:.1} N m ({cycles} cycles)"
            ),
            TripCause::AngleDisagreement {
                sensor_deg,
                drive_deg,
                cycles,
            } => write!(
                f,
                "angle A: sensor {sensor_deg:.1} vs drive {drive_deg:.1} deg ({cycles} cycles)"
            ),
            TripCause::LoopOverrun { missed_cycles } => {
                write!(
                    f,
                    "the control loop fell behind ({missed_cycles} cycles missed)"
                )
            }
            TripCause::OperatorStop => f.write_str("operator stop"),
            TripCause::EstopPressed => f.write_str("e-stop pressed"),
            TripCause::ForeignMaster { cob_id } => write!(
                f,
                "another master on the bus (frame on our COB-ID {cob_id:03X}h)"
            ),
            TripCause::OperatorAbsent { cycles_ago } => match cycles_ago {
                Some(n) => write!(f, "no operator: the UI was last seen {n} cycles ago"),
                None => f.write_str("no operator: the UI was never seen"),
            },
            TripCause::RecorderFull => {
                f.write_str("the recorder fell behind: a sample would have been lost")
            }
            TripCause::PdoDuplicate { cob_id, cycles } => write!(
                f,
                "second sender on the bus (PDO {cob_id:03X}h copied, {cycles} cycles)"
            ),
            TripCause::TorqueStep {
                axis,
                from_nm,
                to_nm,
                max_nm,
            } => write!(
                f,
                "torque {axis} jumped {from_nm:.1} -> {to_nm:.1} N m in a cycle (max {max_nm:.0})"
            ),
            TripCause::BusFault { fault } => f.write_str(match fault {
                BusFault::BusOff => "CAN bus off",
                BusFault::ErrorPassive => "CAN bus error-passive",
                BusFault::TxQueueFull => "CAN transmit queue full",
                BusFault::PeerGone => "the virtual bus's other end is gone",
                BusFault::Io => "the CAN interface failed (down?)",
            }),
            TripCause::RecorderFault { fault } => f.write_str(match fault {
                RecorderFault::DiskFull => "the disk is full: recording stopped",
                RecorderFault::WriteFailed => "the trial could not be written: recording stopped",
            }),
            TripCause::DriveNotOperational { axis, state } => {
                let state = match state {
                    NodeState::BootUp => "rebooted",
                    NodeState::PreOperational => "pre-operational",
                    NodeState::Operational => "operational",
                    NodeState::Stopped => "stopped",
                };
                write!(f, "drive {axis} left operation (NMT {state})")
            }
            TripCause::DriveStateMismatch {
                axis,
                status,
                cycles,
            } => {
                let status = match status {
                    DriveStatus::Disabled => "disabled",
                    DriveStatus::Enabled => "enabled",
                    DriveStatus::QuickStop => "quick stop",
                    DriveStatus::Fault => "fault",
                };
                write!(
                    f,
                    "drive {axis} {status} against the command ({cycles} cycles)"
                )
            }
            TripCause::InvalidSetpoint { axis, fault } => f.write_str(match (axis, fault) {
                (Axis::A, SetpointFault::NotFinite) => "protocol setpoint A not a number",
                (Axis::B, SetpointFault::NotFinite) => "protocol setpoint B not a number",
                (Axis::A, SetpointFault::NoPositionReference) => {
                    "setpoint A has no position reference (angle unknown)"
                }
                (Axis::B, SetpointFault::NoPositionReference) => {
                    "setpoint B has no position reference (angle unknown)"
                }
            }),
        }
    }
}

#[cfg(test)]
mod words_tests {
    use super::*;

    /// Every cause reads as words on one line of an 80-column screen, no JSON.
    #[test]
    fn every_cause_reads_as_one_short_line_of_words() {
        let causes = [
            TripCause::StartInterlock,
            TripCause::TorqueOverLimit {
                axis: Axis::A,
                torque_nm: -81.26,
                limit_nm: 80.0,
            },
            TripCause::VelocityOverLimit {
                axis: Axis::A,
                source: VelocitySource::AngleSensor,
                velocity_deg_s: 123.456,
                limit_deg_s: 25.0,
            },
            TripCause::AngleOutOfRange {
                axis: Axis::B,
                angle_deg: 190.0,
                min_deg: -5.0,
                max_deg: 180.0,
            },
            TripCause::RomExceeded {
                angle_deg: -47.54,
                min_deg: -45.32,
                max_deg: 12.25,
            },
            TripCause::Stale {
                field: Field::DriveAStatus,
                cycles: 3,
            },
            TripCause::HeartbeatLost {
                axis: Axis::B,
                cycles: 12,
            },
            TripCause::SensorHeartbeatLost { cycles: 12 },
            TripCause::Emcy {
                axis: Axis::A,
                code: 0x8130,
            },
            TripCause::DriveFault { axis: Axis::A },
            TripCause::TorqueDisagreement {
                axis: Axis::A,
                gauge_nm: 40.04,
                drive_nm: -12.5,
                cycles: 10,
            },
            TripCause::AngleDisagreement {
                sensor_deg: -40.0,
                drive_deg: -20.0,
                cycles: 10,
            },
            TripCause::LoopOverrun { missed_cycles: 4 },
            TripCause::OperatorStop,
            TripCause::EstopPressed,
            TripCause::ForeignMaster { cob_id: 0x201 },
            TripCause::OperatorAbsent { cycles_ago: None },
            TripCause::OperatorAbsent {
                cycles_ago: Some(151),
            },
            TripCause::RecorderFull,
            TripCause::PdoDuplicate {
                cob_id: 0x183,
                cycles: 3,
            },
            TripCause::TorqueStep {
                axis: Axis::A,
                from_nm: 1.0,
                to_nm: -77.77,
                max_nm: 20.0,
            },
            TripCause::BusFault {
                fault: BusFault::BusOff,
            },
            TripCause::RecorderFault {
                fault: RecorderFault::DiskFull,
            },
            TripCause::DriveNotOperational {
                axis: Axis::A,
                state: NodeState::Stopped,
            },
            TripCause::DriveStateMismatch {
                axis: Axis::A,
                status: DriveStatus::Enabled,
                cycles: 5,
            },
            TripCause::InvalidSetpoint {
                axis: Axis::B,
                fault: SetpointFault::NoPositionReference,
            },
        ];
        for c in causes {
            let text = c.to_string();
            // The UI's log line "TRIPPED at cycle 12345: " and the cause fit in 80 columns.
            assert!(text.len() <= 80 - 24, "{} chars: {text}", text.len());
            assert!(!text.contains(['{', '"', '_']), "{text}");
        }
        assert_eq!(
            TripCause::RomExceeded {
                angle_deg: -47.54,
                min_deg: -45.32,
                max_deg: 12.25
            }
            .to_string(),
            "angle A -47.5 deg outside ROM+margin -45.3 .. 12.2 deg"
        );
    }
}
