//! *Limits*: the bounds the supervisor enforces, read from TOML and validated at load.
//!
//! Every key is optional (defaults below); unknown keys are refused; every value is checked and
//! a refusal names the offending key. The torque limit of axis A can be lowered, never raised
//! above [`TORQUE_A_HARD_MAX_NM`].
//!
//! ```toml
//! warning_fraction = 0.9
//! [axis_a]
//! torque_limit_nm = 80.0
//! [rom]            # set from the ROM capture; absent until then
//! min_deg = -70.0
//! max_deg = -20.0
//! margin_deg = 3.0
//! [stale]          # cycles a field may be missing before it trips
//! torque_a = 0
//! ```

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Hard maximum and default of the torque limit of axis A, N m: "the machine resistance
/// measured as the torque M_A around the machine axis A [...] was set to maximally 80 Nm"
/// (paper sect. 3.1.1; DESIGN.md "What the machine is"). The one source is the protocols'
/// [`TORQUE_LIMIT_A_NM`](protocols::protocol::limits::TORQUE_LIMIT_A_NM); a controller test ties
/// the bus map's drive limit (0x6072 per mille) to it.
pub const TORQUE_A_HARD_MAX_NM: f64 = protocols::protocol::limits::TORQUE_LIMIT_A_NM;

/// Default torque limit of axis B, N m (length adjustment needs far less than flexion).
pub const TORQUE_B_DEFAULT_NM: f64 = 40.0;

/// Hard maximum of the torque limit of axis B, N m: the drives' max torque 0x6072 = 800 per
/// mille of the 100 N m rated torque (firmware-bridge/busmap/default.toml).
pub const TORQUE_B_HARD_MAX_NM: f64 = 80.0;

/// Default warning band: 90 % of the limit (issue 5, "Safety supervisor").
pub const WARNING_FRACTION_DEFAULT: f64 = 0.9;

/// Default plausibility bound on a gauge torque's step from one 20 ms cycle to the next, N m.
/// The largest step of normal operation measured on the simulated plant is 1.4 N m per cycle
/// (every protocol of the VM suite's trials, a spastic subject's rise included; only the quick
/// stop's release after a trip is larger); a spoofed or corrupted reading that jumps by more
/// than 14 times that is refused. A gauge offset within it is left to the gauge/drive
/// disagreement check.
pub const TORQUE_STEP_MAX_NM_DEFAULT: f64 = 20.0;

/// Most cycles a stale field, a lost heartbeat or an overrun may be tolerated (100 ms at
/// 50 Hz): issue 5's system test wants a silent sensor node tripped within 2 cycles by default.
pub const MAX_TOLERANCE_CYCLES: u32 = 5;

/// Longest configurable disagreement duration and quick-stop wait, cycles (2 s at 50 Hz).
pub const MAX_DURATION_CYCLES: u32 = 100;

/// Longest operator-presence watchdog, cycles (10 s at 50 Hz).
pub const MAX_WATCHDOG_CYCLES: u32 = 500;

/// Bounds of one motor axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AxisLimits {
    /// |strain-gauge torque| above this trips; torque targets are clamped to it, N m.
    pub torque_limit_nm: f64,
    /// Command side: position targets move at most this fast (step per cycle), deg/s.
    pub max_velocity_deg_s: f64,
    /// Measurement side: a measured |velocity| above this trips, deg/s (>= max_velocity_deg_s).
    pub trip_velocity_deg_s: f64,
    /// Machine angle range, minimum, deg.
    pub angle_min_deg: f64,
    /// Machine angle range, maximum, deg.
    pub angle_max_deg: f64,
}

/// The subject's range of motion on phi_A, from the ROM capture.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RomBounds {
    /// Smallest phi_A reached in the ROM capture, deg.
    pub min_deg: f64,
    /// Largest phi_A reached in the ROM capture, deg.
    pub max_deg: f64,
    /// Position targets stay inside [min, max]; the measured angle trips outside
    /// [min - margin, max + margin], deg.
    pub margin_deg: f64,
}

/// The margin beyond the subject's ROM at which the measured angle trips, deg (default).
pub const ROM_MARGIN_DEG_DEFAULT: f64 = 3.0;

impl RomBounds {
    /// The ROM from the operator's extremes of phi_A (flexion and extension, either may be
    /// unknown; an unknown side is bounded by the machine's range `axis`); `None` when neither
    /// is known.
    pub fn from_extremes(
        flexion_deg: Option<f64>,
        extension_deg: Option<f64>,
        axis: &AxisLimits,
    ) -> Option<RomBounds> {
        if flexion_deg.is_none() && extension_deg.is_none() {
            return None;
        }
        let flexion_positive = protocols::protocol::limits::FLEXION_SIGN > 0.0;
        let (flexion_side, extension_side) = if flexion_positive {
            (axis.angle_max_deg, axis.angle_min_deg)
        } else {
            (axis.angle_min_deg, axis.angle_max_deg)
        };
        let a = flexion_deg.unwrap_or(flexion_side);
        let b = extension_deg.unwrap_or(extension_side);
        Some(RomBounds {
            min_deg: a.min(b),
            max_deg: a.max(b),
            margin_deg: ROM_MARGIN_DEG_DEFAULT,
        })
    }
}

/// Consecutive cycles each field may be missing before it trips (0: the first miss trips).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StaleTolerance {
    /// Torque A, cycles.
    pub torque_a: u32,
    /// Torque B, cycles.
    pub torque_b: u32,
    /// Angle A, cycles.
    pub angle_a: u32,
    /// Angle B, cycles.
    pub angle_b: u32,
    /// Angle S, cycles.
    pub angle_s: u32,
    /// E-stop input, cycles.
    pub estop: u32,
    /// Drive statuswords (A and B), cycles.
    pub drive_status: u32,
}

/// Everything the supervisor enforces. Build with [`Limits::default`] or [`Limits::from_toml`];
/// the supervisor validates again whatever it is given.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Limits {
    /// Motor A (flexion/extension).
    pub axis_a: AxisLimits,
    /// Motor B (length).
    pub axis_b: AxisLimits,
    /// Warning band: |torque| at or above this fraction of the limit, in (0, 1].
    pub warning_fraction: f64,
    /// Subject ROM on phi_A; `None` until captured.
    pub rom: Option<RomBounds>,
    /// Stale tolerance per field.
    pub stale: StaleTolerance,
    /// Consecutive cycles a drive heartbeat may be lost before it trips.
    pub heartbeat_loss_cycles: u32,
    /// Gauge vs drive torque-actual difference that counts as disagreement, N m.
    pub torque_disagreement_nm: f64,
    /// Trip when torques disagree for more consecutive cycles than this.
    pub torque_disagreement_cycles: u32,
    /// Largest change of a strain-gauge torque from one cycle to the next that the machine can
    /// make, N m (a larger step is a spoofed, corrupted or broken reading and trips).
    pub torque_step_max_nm: f64,
    /// Trip when cycles with duplicated TPDOs follow each other for more cycles than this.
    pub pdo_duplicate_cycles: u32,
    /// Angle sensor A vs drive A position difference that counts as disagreement, deg.
    pub angle_disagreement_deg: f64,
    /// Trip when angles disagree for more consecutive cycles than this.
    pub angle_disagreement_cycles: u32,
    /// Trip when the loop missed more cycles than this before a cycle (1: beyond one cycle).
    pub overrun_tolerance_cycles: u32,
    /// While a protocol runs, trip when the UI was last seen more cycles ago than this.
    pub operator_watchdog_cycles: u32,
    /// After a trip, command quick stop for at most this many cycles, then disable.
    pub quick_stop_max_cycles: u32,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            axis_a: AxisLimits {
                torque_limit_nm: TORQUE_A_HARD_MAX_NM,
                // Cyclic flexion runs at 10 deg/s (paper sect. 2.3.1).
                max_velocity_deg_s: 20.0,
                trip_velocity_deg_s: 30.0,
                // Placeholder until the machine's end stops are measured (phi_A = -50 deg at
                // rest in the paper's model, sect. 2.5.11).
                angle_min_deg: -120.0,
                angle_max_deg: 0.0,
            },
            axis_b: AxisLimits {
                torque_limit_nm: TORQUE_B_DEFAULT_NM,
                max_velocity_deg_s: 10.0,
                trip_velocity_deg_s: 15.0,
                // Placeholder until the machine's end stops are measured: phi_B is the angle of
                // B-S against A-B, about 104 deg in the plant's geometry (sim-plant/MODEL.md).
                angle_min_deg: -170.0,
                angle_max_deg: 170.0,
            },
            warning_fraction: WARNING_FRACTION_DEFAULT,
            rom: None,
            stale: StaleTolerance::default(),
            heartbeat_loss_cycles: 0,
            torque_disagreement_nm: 10.0,
            torque_disagreement_cycles: 5,
            torque_step_max_nm: TORQUE_STEP_MAX_NM_DEFAULT,
            pdo_duplicate_cycles: 2,
            angle_disagreement_deg: 2.0,
            angle_disagreement_cycles: 5,
            overrun_tolerance_cycles: 1,
            operator_watchdog_cycles: 50,
            quick_stop_max_cycles: 25,
        }
    }
}

/// A limits file or value refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LimitsError {
    /// Not TOML, a wrong type, a negative count or an unknown key (the message names it).
    #[error("limits file: {0}")]
    Parse(String),
    /// A value out of its allowed range.
    #[error("limits: `{key}` = {value}: {reason}")]
    Invalid {
        /// The offending key, dotted as in the file (`axis_a.torque_limit_nm`).
        key: &'static str,
        /// Its value.
        value: f64,
        /// What is wrong with it.
        reason: &'static str,
    },
}

/// An [`LimitsError::Invalid`].
fn invalid(key: &'static str, value: f64, reason: &'static str) -> LimitsError {
    LimitsError::Invalid { key, value, reason }
}

/// `v` must be finite.
fn finite(key: &'static str, v: f64) -> Result<(), LimitsError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(key, v, "not a finite number"))
    }
}

/// `v` must be finite and greater than zero.
fn positive(key: &'static str, v: f64) -> Result<(), LimitsError> {
    finite(key, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(invalid(key, v, "must be greater than zero"))
    }
}

/// A count of cycles must not exceed `max`.
fn at_most(key: &'static str, v: u32, max: u32) -> Result<(), LimitsError> {
    if v <= max {
        Ok(())
    } else {
        Err(invalid(key, f64::from(v), "too many cycles"))
    }
}

/// The file keys of one axis' values, for refusals that name them.
struct AxisKeys {
    /// `torque_limit_nm`.
    torque: &'static str,
    /// Why a torque limit above the hard maximum is refused (with its source).
    torque_over_max: &'static str,
    /// `max_velocity_deg_s`.
    max_velocity: &'static str,
    /// `trip_velocity_deg_s`.
    trip_velocity: &'static str,
    /// `angle_min_deg`.
    angle_min: &'static str,
    /// `angle_max_deg`.
    angle_max: &'static str,
}

/// Keys of `[axis_a]`.
const AXIS_A_KEYS: AxisKeys = AxisKeys {
    torque: "axis_a.torque_limit_nm",
    torque_over_max: "above the hard maximum of 80 N m (paper sect. 3.1.1)",
    max_velocity: "axis_a.max_velocity_deg_s",
    trip_velocity: "axis_a.trip_velocity_deg_s",
    angle_min: "axis_a.angle_min_deg",
    angle_max: "axis_a.angle_max_deg",
};

/// Keys of `[axis_b]`.
const AXIS_B_KEYS: AxisKeys = AxisKeys {
    torque: "axis_b.torque_limit_nm",
    torque_over_max: "above the hard maximum of 80 N m (drive max torque 0x6072)",
    max_velocity: "axis_b.max_velocity_deg_s",
    trip_velocity: "axis_b.trip_velocity_deg_s",
    angle_min: "axis_b.angle_min_deg",
    angle_max: "axis_b.angle_max_deg",
};

impl AxisLimits {
    /// Check one axis; `torque_max_nm` is its hard maximum.
    fn validate(&self, keys: &AxisKeys, torque_max_nm: f64) -> Result<(), LimitsError> {
        positive(keys.torque, self.torque_limit_nm)?;
        if self.torque_limit_nm > torque_max_nm {
            return Err(invalid(
                keys.torque,
                self.torque_limit_nm,
                keys.torque_over_max,
            ));
        }
        positive(keys.max_velocity, self.max_velocity_deg_s)?;
        positive(keys.trip_velocity, self.trip_velocity_deg_s)?;
        if self.trip_velocity_deg_s < self.max_velocity_deg_s {
            return Err(invalid(
                keys.trip_velocity,
                self.trip_velocity_deg_s,
                "below max_velocity_deg_s: every commanded motion would trip",
            ));
        }
        finite(keys.angle_min, self.angle_min_deg)?;
        finite(keys.angle_max, self.angle_max_deg)?;
        if self.angle_min_deg >= self.angle_max_deg {
            return Err(invalid(
                keys.angle_max,
                self.angle_max_deg,
                "not above angle_min_deg",
            ));
        }
        Ok(())
    }

    /// The allowed position-target interval: the machine range, narrowed to `rom` if given.
    pub fn allowed_deg(&self, rom: Option<&RomBounds>) -> (f64, f64) {
        match rom {
            Some(r) => (
                self.angle_min_deg.max(r.min_deg),
                self.angle_max_deg.min(r.max_deg),
            ),
            None => (self.angle_min_deg, self.angle_max_deg),
        }
    }
}

impl RomBounds {
    /// The trip interval: [min - margin, max + margin], deg.
    pub fn trip_bounds_deg(&self) -> (f64, f64) {
        (
            self.min_deg - self.margin_deg,
            self.max_deg + self.margin_deg,
        )
    }
}

impl Limits {
    /// Parse and validate a limits file.
    pub fn from_toml(text: &str) -> Result<Limits, LimitsError> {
        Limits::default().with_toml(text)
    }

    /// The keys of `text` over these limits (what the operator changes while the controller
    /// runs: the keys not given, a captured ROM included, stay as they are); validated.
    pub fn with_toml(&self, text: &str) -> Result<Limits, LimitsError> {
        let file: LimitsFile =
            toml::from_str(text).map_err(|e| LimitsError::Parse(e.to_string()))?;
        let limits = file.over(self);
        limits.validate()?;
        Ok(limits)
    }

    /// Check every value; the error names the first offending key.
    pub fn validate(&self) -> Result<(), LimitsError> {
        self.axis_a.validate(&AXIS_A_KEYS, TORQUE_A_HARD_MAX_NM)?;
        self.axis_b.validate(&AXIS_B_KEYS, TORQUE_B_HARD_MAX_NM)?;
        positive("warning_fraction", self.warning_fraction)?;
        if self.warning_fraction > 1.0 {
            return Err(invalid(
                "warning_fraction",
                self.warning_fraction,
                "above 1",
            ));
        }
        if let Some(rom) = &self.rom {
            finite("rom.min_deg", rom.min_deg)?;
            finite("rom.max_deg", rom.max_deg)?;
            finite("rom.margin_deg", rom.margin_deg)?;
            if rom.margin_deg < 0.0 {
                return Err(invalid("rom.margin_deg", rom.margin_deg, "negative"));
            }
            if rom.min_deg >= rom.max_deg {
                return Err(invalid("rom.max_deg", rom.max_deg, "not above rom.min_deg"));
            }
            if rom.min_deg < self.axis_a.angle_min_deg {
                return Err(invalid(
                    "rom.min_deg",
                    rom.min_deg,
                    "below axis_a.angle_min_deg",
                ));
            }
            if rom.max_deg > self.axis_a.angle_max_deg {
                return Err(invalid(
                    "rom.max_deg",
                    rom.max_deg,
                    "above axis_a.angle_max_deg",
                ));
            }
        }
        let s = &self.stale;
        at_most("stale.torque_a", s.torque_a, MAX_TOLERANCE_CYCLES)?;
        at_most("stale.torque_b", s.torque_b, MAX_TOLERANCE_CYCLES)?;
        at_most("stale.angle_a", s.angle_a, MAX_TOLERANCE_CYCLES)?;
        at_most("stale.angle_b", s.angle_b, MAX_TOLERANCE_CYCLES)?;
        at_most("stale.angle_s", s.angle_s, MAX_TOLERANCE_CYCLES)?;
        at_most("stale.estop", s.estop, MAX_TOLERANCE_CYCLES)?;
        at_most("stale.drive_status", s.drive_status, MAX_TOLERANCE_CYCLES)?;
        at_most(
            "heartbeat_loss_cycles",
            self.heartbeat_loss_cycles,
            MAX_TOLERANCE_CYCLES,
        )?;
        at_most(
            "overrun_tolerance_cycles",
            self.overrun_tolerance_cycles,
            MAX_TOLERANCE_CYCLES,
        )?;
        positive("torque_disagreement_nm", self.torque_disagreement_nm)?;
        at_most(
            "torque_disagreement_cycles",
            self.torque_disagreement_cycles,
            MAX_DURATION_CYCLES,
        )?;
        positive("torque_step_max_nm", self.torque_step_max_nm)?;
        at_most(
            "pdo_duplicate_cycles",
            self.pdo_duplicate_cycles,
            MAX_TOLERANCE_CYCLES,
        )?;
        positive("angle_disagreement_deg", self.angle_disagreement_deg)?;
        at_most(
            "angle_disagreement_cycles",
            self.angle_disagreement_cycles,
            MAX_DURATION_CYCLES,
        )?;
        if self.operator_watchdog_cycles == 0 {
            return Err(invalid(
                "operator_watchdog_cycles",
                0.0,
                "must be at least 1",
            ));
        }
        at_most(
            "operator_watchdog_cycles",
            self.operator_watchdog_cycles,
            MAX_WATCHDOG_CYCLES,
        )?;
        if self.quick_stop_max_cycles == 0 {
            return Err(invalid("quick_stop_max_cycles", 0.0, "must be at least 1"));
        }
        at_most(
            "quick_stop_max_cycles",
            self.quick_stop_max_cycles,
            MAX_DURATION_CYCLES,
        )?;
        Ok(())
    }

    /// These limits with the subject's ROM from a capture (validate before use).
    pub fn with_rom(mut self, rom: RomBounds) -> Limits {
        self.rom = Some(rom);
        self
    }

    /// The limits of one axis.
    pub fn axis(&self, axis: super::cause::Axis) -> &AxisLimits {
        match axis {
            super::cause::Axis::A => &self.axis_a,
            super::cause::Axis::B => &self.axis_b,
        }
    }
}

/// The file's shape: every key optional, so a partial `[axis_b]` keeps axis B's own defaults.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(
    clippy::missing_docs_in_private_items,
    reason = "mirrors `Limits` field by field"
)]
struct LimitsFile {
    axis_a: Option<AxisFile>,
    axis_b: Option<AxisFile>,
    warning_fraction: Option<f64>,
    rom: Option<RomBounds>,
    stale: Option<StaleTolerance>,
    heartbeat_loss_cycles: Option<u32>,
    torque_disagreement_nm: Option<f64>,
    torque_disagreement_cycles: Option<u32>,
    torque_step_max_nm: Option<f64>,
    pdo_duplicate_cycles: Option<u32>,
    angle_disagreement_deg: Option<f64>,
    angle_disagreement_cycles: Option<u32>,
    overrun_tolerance_cycles: Option<u32>,
    operator_watchdog_cycles: Option<u32>,
    quick_stop_max_cycles: Option<u32>,
}

/// An `[axis_*]` table: every key optional.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(
    clippy::missing_docs_in_private_items,
    reason = "mirrors `AxisLimits` field by field"
)]
struct AxisFile {
    torque_limit_nm: Option<f64>,
    max_velocity_deg_s: Option<f64>,
    trip_velocity_deg_s: Option<f64>,
    angle_min_deg: Option<f64>,
    angle_max_deg: Option<f64>,
}

impl AxisFile {
    /// The keys given, over the defaults `d`.
    fn over(self, d: AxisLimits) -> AxisLimits {
        AxisLimits {
            torque_limit_nm: self.torque_limit_nm.unwrap_or(d.torque_limit_nm),
            max_velocity_deg_s: self.max_velocity_deg_s.unwrap_or(d.max_velocity_deg_s),
            trip_velocity_deg_s: self.trip_velocity_deg_s.unwrap_or(d.trip_velocity_deg_s),
            angle_min_deg: self.angle_min_deg.unwrap_or(d.angle_min_deg),
            angle_max_deg: self.angle_max_deg.unwrap_or(d.angle_max_deg),
        }
    }
}

impl LimitsFile {
    /// The keys given, over `d`.
    fn over(self, d: &Limits) -> Limits {
        Limits {
            axis_a: self.axis_a.unwrap_or_default().over(d.axis_a),
            axis_b: self.axis_b.unwrap_or_default().over(d.axis_b),
            warning_fraction: self.warning_fraction.unwrap_or(d.warning_fraction),
            rom: self.rom.or(d.rom),
            stale: self.stale.unwrap_or(d.stale),
            heartbeat_loss_cycles: self
                .heartbeat_loss_cycles
                .unwrap_or(d.heartbeat_loss_cycles),
            torque_disagreement_nm: self
                .torque_disagreement_nm
                .unwrap_or(d.torque_disagreement_nm),
            torque_disagreement_cycles: self
                .torque_disagreement_cycles
                .unwrap_or(d.torque_disagreement_cycles),
            torque_step_max_nm: self.torque_step_max_nm.unwrap_or(d.torque_step_max_nm),
            pdo_duplicate_cycles: self.pdo_duplicate_cycles.unwrap_or(d.pdo_duplicate_cycles),
            angle_disagreement_deg: self
                .angle_disagreement_deg
                .unwrap_or(d.angle_disagreement_deg),
            angle_disagreement_cycles: self
                .angle_disagreement_cycles
                .unwrap_or(d.angle_disagreement_cycles),
            overrun_tolerance_cycles: self
                .overrun_tolerance_cycles
                .unwrap_or(d.overrun_tolerance_cycles),
            operator_watchdog_cycles: self
                .operator_watchdog_cycles
                .unwrap_or(d.operator_watchdog_cycles),
            quick_stop_max_cycles: self
                .quick_stop_max_cycles
                .unwrap_or(d.quick_stop_max_cycles),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key_of(e: &LimitsError) -> &'static str {
        match e {
            LimitsError::Invalid { key, .. } => key,
            LimitsError::Parse(m) => panic!("expected Invalid, got Parse({m})"),
        }
    }

    #[test]
    fn defaults_are_valid_and_at_the_paper_limit() {
        let d = Limits::default();
        d.validate().unwrap();
        assert_eq!(d.axis_a.torque_limit_nm, 80.0);
        assert_eq!(d.axis_b.torque_limit_nm, TORQUE_B_DEFAULT_NM);
        assert_eq!(d.warning_fraction, 0.9);
        assert_eq!(d.stale, StaleTolerance::default());
        assert_eq!(d.overrun_tolerance_cycles, 1);
        assert_eq!(Limits::from_toml("").unwrap(), d);
    }

    #[test]
    fn keys_over_current_limits_keep_the_others_and_the_rom() {
        let base =
            Limits::from_toml("overrun_tolerance_cycles = 3\n[axis_a]\ntorque_limit_nm = 60.0\n")
                .unwrap()
                .with_rom(RomBounds {
                    min_deg: -60.0,
                    max_deg: -20.0,
                    margin_deg: 3.0,
                });
        let l = base
            .with_toml("[axis_b]\ntorque_limit_nm = 30.0\n")
            .unwrap();
        assert_eq!(l.axis_b.torque_limit_nm, 30.0);
        assert_eq!(l.axis_a.torque_limit_nm, 60.0);
        assert_eq!(l.overrun_tolerance_cycles, 3);
        assert_eq!(l.rom, base.rom);
        let e = base
            .with_toml("[axis_a]\ntorque_limit_nm = 81.0\n")
            .unwrap_err();
        assert_eq!(key_of(&e), "axis_a.torque_limit_nm");
    }

    #[test]
    fn partial_file_keeps_other_defaults() {
        let l = Limits::from_toml(
            "[axis_a]\ntorque_limit_nm = 60.0\n[axis_b]\nmax_velocity_deg_s = 5.0\n",
        )
        .unwrap();
        assert_eq!(l.axis_a.torque_limit_nm, 60.0);
        assert_eq!(l.axis_b.torque_limit_nm, TORQUE_B_DEFAULT_NM);
        assert_eq!(l.axis_b.max_velocity_deg_s, 5.0);
    }

    #[test]
    fn exactly_80_accepted_81_refused() {
        assert!(Limits::from_toml("[axis_a]\ntorque_limit_nm = 80.0\n").is_ok());
        let e = Limits::from_toml("[axis_a]\ntorque_limit_nm = 81.0\n").unwrap_err();
        assert_eq!(key_of(&e), "axis_a.torque_limit_nm");
        assert!(e.to_string().contains("axis_a.torque_limit_nm"), "{e}");
        let e = Limits::from_toml("[axis_a]\ntorque_limit_nm = 80.0001\n").unwrap_err();
        assert_eq!(key_of(&e), "axis_a.torque_limit_nm");
    }

    #[test]
    fn unknown_key_refused_and_named() {
        let e = Limits::from_toml("torque_limit = 70.0\n").unwrap_err();
        assert!(matches!(e, LimitsError::Parse(_)));
        assert!(e.to_string().contains("torque_limit"), "{e}");
        let e = Limits::from_toml("[axis_a]\ntorque_nm = 70.0\n").unwrap_err();
        assert!(e.to_string().contains("torque_nm"), "{e}");
        let e = Limits::from_toml("[stale]\ntorque_c = 1\n").unwrap_err();
        assert!(e.to_string().contains("torque_c"), "{e}");
    }

    #[test]
    fn nan_inf_and_negative_refused() {
        let e = Limits::from_toml("[axis_a]\ntorque_limit_nm = nan\n").unwrap_err();
        assert_eq!(key_of(&e), "axis_a.torque_limit_nm");
        let e = Limits::from_toml("[axis_b]\nmax_velocity_deg_s = inf\n").unwrap_err();
        assert_eq!(key_of(&e), "axis_b.max_velocity_deg_s");
        let e = Limits::from_toml("[axis_a]\ntorque_limit_nm = -10.0\n").unwrap_err();
        assert_eq!(key_of(&e), "axis_a.torque_limit_nm");
        let e = Limits::from_toml("warning_fraction = nan\n").unwrap_err();
        assert_eq!(key_of(&e), "warning_fraction");
        let e = Limits::from_toml("torque_disagreement_nm = -1.0\n").unwrap_err();
        assert_eq!(key_of(&e), "torque_disagreement_nm");
        let e = Limits::from_toml("[rom]\nmin_deg = -70.0\nmax_deg = -20.0\nmargin_deg = -1.0\n")
            .unwrap_err();
        assert_eq!(key_of(&e), "rom.margin_deg");
        // A negative count is not a u32: refused by the parser, which names the key.
        let e = Limits::from_toml("heartbeat_loss_cycles = -1\n").unwrap_err();
        assert!(e.to_string().contains("heartbeat_loss_cycles"), "{e}");
    }

    #[test]
    fn other_ranges_refused() {
        let cases = [
            (
                "[axis_b]\ntorque_limit_nm = 90.0\n",
                "axis_b.torque_limit_nm",
            ),
            ("warning_fraction = 1.5\n", "warning_fraction"),
            (
                "[axis_a]\ntrip_velocity_deg_s = 5.0\n",
                "axis_a.trip_velocity_deg_s",
            ),
            ("[axis_a]\nangle_min_deg = 10.0\n", "axis_a.angle_max_deg"),
            (
                "[rom]\nmin_deg = -20.0\nmax_deg = -70.0\nmargin_deg = 1.0\n",
                "rom.max_deg",
            ),
            (
                "[rom]\nmin_deg = -200.0\nmax_deg = -70.0\nmargin_deg = 1.0\n",
                "rom.min_deg",
            ),
            ("[stale]\nangle_s = 6\n", "stale.angle_s"),
            (
                "overrun_tolerance_cycles = 50\n",
                "overrun_tolerance_cycles",
            ),
            ("operator_watchdog_cycles = 0\n", "operator_watchdog_cycles"),
            ("quick_stop_max_cycles = 0\n", "quick_stop_max_cycles"),
        ];
        for (text, key) in cases {
            let e = Limits::from_toml(text).unwrap_err();
            assert_eq!(key_of(&e), key, "{text}");
        }
    }

    #[test]
    fn rom_parsed_and_narrows_the_allowed_interval() {
        let l = Limits::from_toml("[rom]\nmin_deg = -70.0\nmax_deg = -20.0\nmargin_deg = 3.0\n")
            .unwrap();
        let rom = l.rom.unwrap();
        assert_eq!(l.axis_a.allowed_deg(Some(&rom)), (-70.0, -20.0));
        assert_eq!(rom.trip_bounds_deg(), (-73.0, -17.0));
    }
}
