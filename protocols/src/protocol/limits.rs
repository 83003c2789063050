//! Hard bounds every protocol parameter is checked against, and the machine's sign convention.
//!
//! These are not the safety supervisor's limits (those come from its own file and are enforced on
//! every sample); they bound what a protocol may *ask for*, so that no protocol file can describe
//! a motion or a torque the machine must never be asked to make.

/// Machine torque limit about axis A, N m: the machine torque M_A "was set to maximally 80 Nm"
/// (paper sect. 3.1.1). No protocol may command more, whatever its file says.
pub const TORQUE_LIMIT_A_NM: f64 = 80.0;

/// Hard maximum angular velocity of axis A a protocol may ask for, deg/s (three times the paper's
/// 10 deg/s; a machine bound, not a paper value).
pub const MAX_VELOCITY_A_DEG_S: f64 = 30.0;

/// Hard maximum angular acceleration of axis A a protocol may ask for, deg/s^2.
pub const MAX_ACCEL_A_DEG_S2: f64 = 200.0;

/// Hard maximum angular jerk of axis A a protocol may ask for, deg/s^3.
pub const MAX_JERK_A_DEG_S3: f64 = 2000.0;

/// Most repetitions any protocol may run.
pub const MAX_REPETITIONS: u32 = 100;

/// Longest duration of any timed part of a protocol, s (one hour).
pub const MAX_DURATION_S: f64 = 3600.0;

/// Hard maximum angular velocity of axis B (length adjustment), deg/s.
pub const MAX_VELOCITY_B_DEG_S: f64 = 10.0;

/// Steepest length-compensation curve: degrees of B per degree of A.
pub const MAX_CURVE_SLOPE: f64 = 1.0;

/// Largest offset of B a length-compensation curve may ask for, deg.
pub const MAX_CURVE_OFFSET_B_DEG: f64 = 30.0;

/// Most points in a length-compensation curve.
pub const MAX_CURVE_POINTS: usize = 64;

/// Smallest flexion range of motion (neutral to flexion extreme) a protocol accepts, deg.
pub const MIN_ROM_SPAN_DEG: f64 = 2.0;

/// Largest span of angle A (range of motion, approach) any protocol accepts, deg.
pub const MAX_ANGLE_SPAN_DEG: f64 = 180.0;

/// Flexion is the direction of increasing phi_A, and a positive M_A drives it: in the paper's
/// simulation M_A > 0 bends the trunk while phi_AS (= phi_A + 60 deg) grows from 10 deg to about
/// 60 deg (sect. 2.5.11, 2.5.12). Every protocol uses this one sign.
pub const FLEXION_SIGN: f64 = 1.0;
