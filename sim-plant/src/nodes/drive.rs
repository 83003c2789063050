//! The emulated CiA 402 servo drive (drive A on axis A, drive B on joint B).
//!
//! The power state machine is firmware-bridge's one table ([`transition`]): a controlword is
//! decoded with [`Command::decode`] and only a transition of the table changes the state, so an
//! illegal controlword is ignored as a drive ignores it. The drive adds what the table leaves to
//! it: transition 12 after the quick stop completes for 0x605A in 0..=3, transition 16 only for
//! 0x605A in 5..=8, transition 14 after the fault reaction's braking.
//!
//! Modes PP (1), CSP (8), CSV (9) and CST (10); 0x6061 shows the mode written to 0x6060. In
//! Operation enabled the drive commands the physics' inner loops (CSP/PP: position, CSV:
//! velocity, CST: torque), always limited to 0x6072; in Quick stop active and Fault reaction
//! active it brakes on the quick stop deceleration (0x6085); in every other state the power stage
//! is off ([`DriveMode::Free`]). A following error in CSP/PP (0x6065 window for longer than
//! 0x6066) is a fault with EMCY 0x8611; in CSP the drive interpolates linearly between the SYNC
//! targets over the interpolation time period 0x60C2 (default 0: none); every fault sends an EMCY, a fault reset (rising edge of
//! controlword bit 7) sends EMCY 0x0000.

use firmware_bridge::canopen::ObjectAddress;
use firmware_bridge::canopen::emcy::ErrorRegister;
use firmware_bridge::canopen::sdo::AbortCode;
use firmware_bridge::cia402::{Command, Controlword, PowerState, Statusword, Trigger, transition};

use super::node::{Application, Ctx};
use super::od::{Access, DataType as T, Entry, Value};
use crate::physics::{DriveCommand, DriveMode};

/// Device type 0x1000: CiA 402 servo drive (profile 402, type bits 0x0002).
pub const DEVICE_TYPE_SERVO: u32 = 0x0002_0192;
/// EMCY: following error (CiA 402-2 annex).
pub const EMCY_FOLLOWING_ERROR: u16 = 0x8611;
/// EMCY: continuous over-current (the default of an injected drive fault).
pub const EMCY_OVER_CURRENT: u16 = 0x2310;
/// The error register bit an error code belongs to (CiA 301 table 21's code ranges).
fn register_of(code: u16) -> ErrorRegister {
    if code == EMCY_FOLLOWING_ERROR {
        ErrorRegister::DEVICE_PROFILE
    } else if code & 0xF000 == 0x2000 {
        ErrorRegister::CURRENT
    } else if matches!(code & 0xFF00, 0x8100 | 0x8200) {
        ErrorRegister::COMMUNICATION
    } else {
        ErrorRegister::MANUFACTURER
    }
}

/// Mode values of 0x6060 the drive supports: PP, CSP, CSV, CST (CiA 402-2 §8.4.3).
pub const SUPPORTED_MODES: [i8; 4] = [1, 8, 9, 10];

/// Fixed properties of the drive and its axis (the bus map's scaling: see `busmap/default.toml`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveConfig {
    /// Rated torque at the axis, mN m (0x6076): 100 N m, so 1 per mille = 0.1 N m.
    pub rated_torque_mnm: u32,
    /// Hardware peak torque at the axis, N m (the physics' drive limit).
    pub peak_torque_nm: f64,
    /// Encoder increments per output revolution (4096 x gear 100).
    pub increments_per_rev: u32,
    /// Product code in 0x1018:2.
    pub product_code: u32,
}

impl Default for DriveConfig {
    fn default() -> Self {
        Self {
            rated_torque_mnm: 100_000,
            peak_torque_nm: 150.0,
            increments_per_rev: 409_600,
            product_code: 0x0000_0402,
        }
    }
}

/// Power-on values of the drive's parameters.
mod defaults {
    /// 0x6072 max torque, per mille: 100 % of rated until the master writes its limit.
    pub const MAX_TORQUE_PERMILLE: u16 = 1000;
    /// 0x605A quick stop option: 2 = quick stop ramp, then switch on disabled.
    pub const QUICK_STOP_OPTION: i16 = 2;
    /// 0x6007 abort connection option: 1 = fault (what many drives ship with).
    pub const ABORT_CONNECTION_OPTION: i16 = 1;
    /// 0x6085 quick stop deceleration, increments/s^2: 200 deg/s^2.
    pub const QUICK_STOP_DECEL_INC_S2: u32 = 227_556;
    /// 0x6081 profile velocity, increments/s: 10 deg/s.
    pub const PROFILE_VELOCITY_INC_S: u32 = 11_378;
    /// 0x6065 following error window, increments: 5 deg.
    pub const FOLLOWING_WINDOW_INC: u32 = 5_689;
    /// 0x607D software position limits, increments: the whole range, no limit.
    pub const POSITION_LIMIT_INC: [i32; 2] = [i32::MIN, i32::MAX];
    /// 0x6066 following error time out, ms.
    pub const FOLLOWING_TIMEOUT_MS: u16 = 100;
    /// 0x6067 position window, increments: 0.1 deg.
    pub const POSITION_WINDOW_INC: u32 = 114;
    /// 0x60C2:1 interpolation time period value (x 10^index s): 0, no interpolation, each
    /// target taken at the SYNC. Issue 16: the SYNC period (20) makes the recorded loop work
    /// positive, but the fits of the resulting simulated branches do not all converge yet.
    pub const INTERPOLATION_PERIOD_VALUE: u8 = 0;
    /// 0x60C2:2 interpolation time index: -3 (ms).
    pub const INTERPOLATION_PERIOD_INDEX: i8 = -3;
}

/// Axis speed under which a braking drive counts as stopped, deg/s.
const STANDSTILL_DEG_S: f64 = 0.5;

/// The drive's application state.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveApp {
    config: DriveConfig,
    name: &'static str,
    state: PowerState,
    controlword: Controlword,
    mode_requested: i8,
    mode_display: i8,
    target_position_inc: i32,
    /// 0x607D:1, :2: targets are limited to [min, max] (none while min > max).
    position_limit_inc: [i32; 2],
    target_velocity_inc_s: i32,
    target_torque_permille: i16,
    max_torque_permille: u16,
    quick_stop_option: i16,
    abort_connection_option: i16,
    quick_stop_decel_inc_s2: u32,
    profile_velocity_inc_s: u32,
    following_window_inc: u32,
    following_timeout_ms: u16,
    position_window_inc: u32,
    position_offset_inc: i64,
    error_code: u16,
    // Actual values, from the last physics step.
    position_inc: i32,
    velocity_inc_s: i32,
    torque_permille: i16,
    internal_limit: bool,
    // Internal state.
    brake_velocity_deg_s: Option<f64>,
    following_s: f64,
    following_error: bool,
    pp_demand_inc: f64,
    pp_target_inc: i64,
    target_reached: bool,
    /// 0x60C2:1 and :2, the CSP interpolation time period (value x 10^index s).
    interpolation_period: (u8, i8),
    /// CSP fine interpolation, while CSP runs in Operation enabled.
    csp: Option<CspInterpolation>,
    /// A fault injected or detected, raised on the next application call.
    forced_fault: Option<u16>,
}

/// Linear fine interpolation of CSP (CiA 402-2 §11, 0x60C0 = 0): a new target received at a
/// SYNC is reached over one interpolation time period (0x60C2) in the drive's control cycles,
/// starting from the demand where it stands. Real drives interpolate so; taking each target as
/// a step made the axis accelerate in a pulse after every SYNC, and a gauge sampled at the SYNC
/// saw that pulse at the same phase every time (issue 16: negative loop work).
#[derive(Debug, Clone, Copy, PartialEq)]
struct CspInterpolation {
    from_inc: f64,
    to_inc: i32,
    elapsed_s: f64,
    demand_inc: f64,
}

impl CspInterpolation {
    /// Advance one control cycle of `period_s` towards `target_inc`; the new demand.
    fn advance(&mut self, target_inc: i32, span_s: f64, period_s: f64) -> f64 {
        if target_inc != self.to_inc {
            self.from_inc = self.demand_inc;
            self.to_inc = target_inc;
            self.elapsed_s = 0.0;
        }
        self.elapsed_s += period_s;
        let share = if span_s > 0.0 {
            (self.elapsed_s / span_s).min(1.0)
        } else {
            1.0
        };
        self.demand_inc = self.from_inc + (f64::from(self.to_inc) - self.from_inc) * share;
        self.demand_inc
    }
}

impl DriveApp {
    /// A powered-off drive (Not ready to switch on until its node boots).
    pub fn new(name: &'static str, config: DriveConfig) -> Self {
        Self {
            config,
            name,
            state: PowerState::NotReadyToSwitchOn,
            controlword: Controlword::empty(),
            mode_requested: 0,
            mode_display: 0,
            target_position_inc: 0,
            position_limit_inc: defaults::POSITION_LIMIT_INC,
            target_velocity_inc_s: 0,
            target_torque_permille: 0,
            max_torque_permille: defaults::MAX_TORQUE_PERMILLE,
            quick_stop_option: defaults::QUICK_STOP_OPTION,
            abort_connection_option: defaults::ABORT_CONNECTION_OPTION,
            quick_stop_decel_inc_s2: defaults::QUICK_STOP_DECEL_INC_S2,
            profile_velocity_inc_s: defaults::PROFILE_VELOCITY_INC_S,
            following_window_inc: defaults::FOLLOWING_WINDOW_INC,
            following_timeout_ms: defaults::FOLLOWING_TIMEOUT_MS,
            position_window_inc: defaults::POSITION_WINDOW_INC,
            position_offset_inc: 0,
            error_code: 0,
            position_inc: 0,
            velocity_inc_s: 0,
            torque_permille: 0,
            internal_limit: false,
            brake_velocity_deg_s: None,
            following_s: 0.0,
            following_error: false,
            pp_demand_inc: 0.0,
            pp_target_inc: 0,
            target_reached: false,
            interpolation_period: (
                defaults::INTERPOLATION_PERIOD_VALUE,
                defaults::INTERPOLATION_PERIOD_INDEX,
            ),
            csp: None,
            forced_fault: None,
        }
    }

    /// The CSP interpolation time period 0x60C2, s (0: none, each target is taken at once).
    fn interpolation_period_s(&self) -> f64 {
        let (value, index) = self.interpolation_period;
        f64::from(value) * 10f64.powi(i32::from(index))
    }

    /// The CSP position demand for the next `period_s`, increments: the fine interpolation of
    /// the drive's control cycle between the SYNC targets (0x60C0 = 0, linear, the CiA 402
    /// default).
    fn csp_demand_inc(&mut self, period_s: f64) -> f64 {
        let target = self.target_position_inc;
        let span_s = self.interpolation_period_s();
        let csp = self.csp.get_or_insert(CspInterpolation {
            from_inc: f64::from(target),
            to_inc: target,
            elapsed_s: span_s,
            demand_inc: f64::from(target),
        });
        csp.advance(target, span_s, period_s)
    }

    /// A target position limited to the software position limits (0x607D, CiA 402-2 §12.3.2).
    fn limited(&self, target_inc: i32) -> i32 {
        let [min, max] = self.position_limit_inc;
        if min <= max {
            target_inc.clamp(min, max)
        } else {
            target_inc
        }
    }

    /// The power state.
    pub fn state(&self) -> PowerState {
        self.state
    }

    /// The mode shown in 0x6061.
    pub fn mode_display(&self) -> i8 {
        self.mode_display
    }

    /// The error code 0x603F (0: none).
    pub fn error_code(&self) -> u16 {
        self.error_code
    }

    /// The statusword 0x6041.
    pub fn statusword(&self) -> Statusword {
        use PowerState as S;
        let mut sw = self.state.statusword() | Statusword::REMOTE;
        if matches!(
            self.state,
            S::ReadyToSwitchOn
                | S::SwitchedOn
                | S::OperationEnabled
                | S::QuickStopActive
                | S::FaultReactionActive
        ) {
            sw |= Statusword::VOLTAGE_ENABLED;
        }
        if self.state != S::QuickStopActive {
            sw |= Statusword::QUICK_STOP;
        }
        if self.target_reached {
            sw |= Statusword::TARGET_REACHED;
        }
        if self.internal_limit {
            sw |= Statusword::INTERNAL_LIMIT;
        }
        if self.state == S::OperationEnabled {
            let cyclic = matches!(self.mode_display, 8..=10);
            let pp_ack = self.mode_display == 1 && self.controlword.contains(Controlword::MODE_4);
            if cyclic || pp_ack {
                sw |= Statusword::MODE_12;
            }
        }
        if self.following_error {
            sw |= Statusword::MODE_13;
        }
        sw
    }

    fn deg_per_inc(&self) -> f64 {
        360.0 / f64::from(self.config.increments_per_rev)
    }

    fn rated_nm(&self) -> f64 {
        f64::from(self.config.rated_torque_mnm) / 1000.0
    }

    /// The torque limit in force, N m: 0x6072 of the rated torque, never above the hardware peak.
    pub fn max_torque_nm(&self) -> f64 {
        (f64::from(self.max_torque_permille) * self.rated_nm() / 1000.0)
            .min(self.config.peak_torque_nm)
    }

    fn enter(&mut self, to: PowerState) {
        use PowerState as S;
        if to == self.state {
            return;
        }
        tracing::debug!(drive = self.name, from = %self.state, to = %to, "power state");
        let from = self.state;
        self.state = to;
        match to {
            S::OperationEnabled => {
                self.brake_velocity_deg_s = None;
                self.pp_demand_inc = f64::from(self.position_inc);
                self.pp_target_inc = i64::from(self.position_inc);
                self.following_s = 0.0;
            }
            S::QuickStopActive | S::FaultReactionActive => {
                let v = f64::from(self.velocity_inc_s) * self.deg_per_inc();
                let powered = from.may_produce_torque();
                self.brake_velocity_deg_s = Some(if powered { v } else { 0.0 });
            }
            _ => self.brake_velocity_deg_s = None,
        }
    }

    /// Take the transition of the table for `trigger`, with the drive's own conditions.
    fn trigger(&mut self, trigger: Trigger, ctx: &mut Ctx) {
        let Some(t) = transition(self.state, trigger) else {
            return;
        };
        match t.number {
            // Quick stop active -> Operation enabled only for 0x605A 5..=8.
            16 if !(5..=8).contains(&self.quick_stop_option) => return,
            15 => {
                self.error_code = 0;
                self.following_error = false;
                ctx.emcy(super::node::EMCY_ERROR_RESET, ErrorRegister::empty());
            }
            _ => {}
        }
        self.enter(t.to);
        if t.number == 11 && self.quick_stop_option == 0 {
            // 0x605A = 0: disable drive function, no braking.
            self.trigger(Trigger::Automatic, ctx);
        }
    }

    /// Raise a fault with `code` (EMCY sent); ignored in the fault states.
    pub fn fault(&mut self, code: u16, ctx: &mut Ctx) {
        self.fault_with(code, ctx, true);
    }

    fn fault_with(&mut self, code: u16, ctx: &mut Ctx, send_emcy: bool) {
        if transition(self.state, Trigger::Fault).is_none() {
            return;
        }
        tracing::warn!(
            drive = self.name,
            code = format_args!("{code:#06x}"),
            "drive fault"
        );
        self.error_code = code;
        if send_emcy {
            ctx.emcy(code, register_of(code));
        }
        let powered = self.state.may_produce_torque();
        self.trigger(Trigger::Fault, ctx);
        if !powered {
            // Nothing to brake with the power stage off: the reaction is done at once (14).
            self.trigger(Trigger::Automatic, ctx);
        }
    }

    /// Inject a drive fault (fault injection: raised on the next call with a context).
    pub fn inject_fault(&mut self, code: u16) {
        self.forced_fault = Some(code);
    }

    fn apply_controlword(&mut self, cw: Controlword, ctx: &mut Ctx) {
        let previous = self.controlword;
        self.controlword = cw;
        // PP: new set-point on the rising edge of bit 4 (bit 6: relative).
        if self.mode_display == 1
            && cw.contains(Controlword::MODE_4)
            && !previous.contains(Controlword::MODE_4)
        {
            let target = i64::from(self.target_position_inc);
            self.pp_target_inc = if cw.contains(Controlword::MODE_6) {
                self.pp_target_inc + target
            } else {
                target
            };
            self.target_reached = false;
        }
        if let Some(command) = Command::decode(cw, previous) {
            self.trigger(Trigger::Command(command), ctx);
        }
    }

    /// The command to the physics for the next `period_s`; advances the braking ramp and the PP
    /// profile.
    pub fn command(&mut self, period_s: f64, ctx: &mut Ctx) -> DriveCommand {
        use PowerState as S;
        if let Some(code) = self.forced_fault.take() {
            self.fault(code, ctx);
        }
        let max_torque_nm = self.max_torque_nm();
        let deg = self.deg_per_inc();
        let halt = self.controlword.contains(Controlword::HALT);
        let decel_deg_s2 = f64::from(self.quick_stop_decel_inc_s2) * deg;
        let brake = |v: &mut f64| {
            let step = decel_deg_s2 * period_s;
            *v = if v.abs() <= step {
                0.0
            } else {
                *v - step * v.signum()
            };
            DriveMode::Velocity { velocity_deg_s: *v }
        };
        let mode = match self.state {
            S::OperationEnabled if halt => {
                let v = self
                    .brake_velocity_deg_s
                    .get_or_insert(f64::from(self.velocity_inc_s) * deg);
                brake(v)
            }
            S::OperationEnabled => {
                self.brake_velocity_deg_s = None;
                if self.mode_display != 8 {
                    self.csp = None;
                }
                match self.mode_display {
                    8 => DriveMode::Position {
                        angle_deg: self.csp_demand_inc(period_s) * deg,
                    },
                    1 => {
                        let step = f64::from(self.profile_velocity_inc_s) * period_s;
                        let d = self.pp_target_inc as f64 - self.pp_demand_inc;
                        self.pp_demand_inc += d.clamp(-step, step);
                        DriveMode::Position {
                            angle_deg: self.pp_demand_inc * deg,
                        }
                    }
                    9 => DriveMode::Velocity {
                        velocity_deg_s: f64::from(self.target_velocity_inc_s) * deg,
                    },
                    10 => {
                        let limit = f64::from(self.max_torque_permille);
                        let t = f64::from(self.target_torque_permille).clamp(-limit, limit);
                        DriveMode::Torque {
                            torque_nm: (t * self.rated_nm() / 1000.0)
                                .clamp(-max_torque_nm, max_torque_nm),
                        }
                    }
                    _ => DriveMode::Free,
                }
            }
            S::QuickStopActive | S::FaultReactionActive => {
                self.csp = None;
                let v = self.brake_velocity_deg_s.get_or_insert(0.0);
                brake(v)
            }
            _ => {
                self.csp = None;
                DriveMode::Free
            }
        };
        if halt {
            self.csp = None;
        }
        DriveCommand {
            mode,
            max_torque_nm,
        }
    }

    /// Take the physics' actual values after a step of `period_s`: position, velocity, motor
    /// torque; check the following error; finish a quick stop or a fault reaction.
    pub fn update(
        &mut self,
        angle_deg: f64,
        velocity_deg_s: f64,
        motor_torque_nm: f64,
        period_s: f64,
        ctx: &mut Ctx,
    ) {
        use PowerState as S;
        let deg = self.deg_per_inc();
        let clamp_i32 = |v: f64| v.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
        self.position_inc = clamp_i32(angle_deg / deg + self.position_offset_inc as f64);
        self.velocity_inc_s = clamp_i32(velocity_deg_s / deg);
        let permille = motor_torque_nm / self.rated_nm() * 1000.0;
        self.torque_permille = permille.round().clamp(-32768.0, 32767.0) as i16;
        self.internal_limit = self.state.may_produce_torque()
            && motor_torque_nm.abs() >= self.max_torque_nm() * 0.995;
        // Following error (CSP, PP).
        if self.state == S::OperationEnabled && matches!(self.mode_display, 1 | 8) {
            let demand = if self.mode_display == 8 {
                self.csp
                    .map_or(f64::from(self.target_position_inc), |c| c.demand_inc)
            } else {
                self.pp_demand_inc
            };
            if (demand - f64::from(self.position_inc)).abs() > f64::from(self.following_window_inc)
            {
                self.following_s += period_s;
                if self.following_s * 1000.0 > f64::from(self.following_timeout_ms) {
                    self.following_error = true;
                    self.fault(EMCY_FOLLOWING_ERROR, ctx);
                }
            } else {
                self.following_s = 0.0;
            }
        }
        self.target_reached = match (self.state, self.mode_display) {
            (S::OperationEnabled, 1) => {
                self.pp_demand_inc == self.pp_target_inc as f64
                    && (self.pp_target_inc - i64::from(self.position_inc)).abs()
                        <= i64::from(self.position_window_inc)
            }
            (S::QuickStopActive, _) => velocity_deg_s.abs() < STANDSTILL_DEG_S,
            _ => false,
        };
        let stopped =
            self.brake_velocity_deg_s == Some(0.0) && velocity_deg_s.abs() < STANDSTILL_DEG_S;
        match self.state {
            S::QuickStopActive if stopped && (0..=4).contains(&self.quick_stop_option) => {
                self.trigger(Trigger::Automatic, ctx);
            }
            S::FaultReactionActive if stopped => self.trigger(Trigger::Automatic, ctx),
            _ => {}
        }
    }

    /// The boot of the node: initialisation done (transition 1).
    pub fn power_on(&mut self) {
        let mut ctx = Ctx::default();
        self.trigger(Trigger::Automatic, &mut ctx);
    }
}

/// The drive's application objects (CiA 402-2 §8.4 and one manufacturer object).
fn drive_entries() -> Vec<Entry> {
    use Access::{Const, Ro, Rw, Wo};
    let modes = (1, 10);
    vec![
        Entry::new(0x2100, 0, "Position preset (manufacturer)", T::I32, Wo),
        Entry::new(0x603F, 0, "Error code", T::U16, Ro).mappable(),
        Entry::new(0x6007, 0, "Abort connection option code", T::I16, Rw).range(0, 3),
        Entry::new(0x6040, 0, "Controlword", T::U16, Rw).mappable(),
        Entry::new(0x6041, 0, "Statusword", T::U16, Ro).mappable(),
        Entry::new(0x605A, 0, "Quick stop option code", T::I16, Rw).range(0, 6),
        Entry::new(0x6060, 0, "Modes of operation", T::I8, Rw)
            .mappable()
            .range(modes.0, modes.1),
        Entry::new(0x6061, 0, "Modes of operation display", T::I8, Ro).mappable(),
        Entry::new(0x6064, 0, "Position actual value", T::I32, Ro).mappable(),
        Entry::new(0x6065, 0, "Following error window", T::U32, Rw),
        Entry::new(0x607D, 0, "Software position limit", T::U8, Const),
        Entry::new(0x607D, 1, "Min position limit", T::I32, Rw),
        Entry::new(0x607D, 2, "Max position limit", T::I32, Rw),
        Entry::new(0x6066, 0, "Following error time out", T::U16, Rw),
        Entry::new(0x6067, 0, "Position window", T::U32, Rw),
        Entry::new(0x606C, 0, "Velocity actual value", T::I32, Ro).mappable(),
        Entry::new(0x6071, 0, "Target torque", T::I16, Rw).mappable(),
        Entry::new(0x6072, 0, "Max torque", T::U16, Rw)
            .mappable()
            .range(0, 1500),
        Entry::new(0x6076, 0, "Motor rated torque", T::U32, Const),
        Entry::new(0x6077, 0, "Torque actual value", T::I16, Ro).mappable(),
        Entry::new(0x607A, 0, "Target position", T::I32, Rw).mappable(),
        Entry::new(0x6081, 0, "Profile velocity", T::U32, Rw).mappable(),
        Entry::new(0x6085, 0, "Quick stop deceleration", T::U32, Rw).range(1, u32::MAX as i64),
        Entry::new(0x60C0, 0, "Interpolation sub mode select", T::I16, Rw).range(0, 0),
        Entry::new(0x60C2, 0, "Interpolation time period", T::U8, Const),
        Entry::new(0x60C2, 1, "Interpolation time period value", T::U8, Rw),
        Entry::new(0x60C2, 2, "Interpolation time index", T::I8, Rw).range(-6, 0),
        Entry::new(0x6502, 0, "Supported drive modes", T::U32, Const),
        Entry::new(0x60FF, 0, "Target velocity", T::I32, Rw).mappable(),
    ]
}

impl Application for DriveApp {
    fn device_type(&self) -> u32 {
        DEVICE_TYPE_SERVO
    }

    fn device_name(&self) -> &'static str {
        "tbm-sim CiA 402 servo drive"
    }

    fn product_code(&self) -> u32 {
        self.config.product_code
    }

    fn entries(&self) -> Vec<Entry> {
        drive_entries()
    }

    fn read(&self, object: ObjectAddress) -> Option<Value> {
        let ObjectAddress { index, sub } = object;
        let v: i64 = match (index, sub) {
            (0x603F, 0) => self.error_code.into(),
            (0x6007, 0) => self.abort_connection_option.into(),
            (0x6040, 0) => self.controlword.bits().into(),
            (0x6041, 0) => self.statusword().bits().into(),
            (0x605A, 0) => self.quick_stop_option.into(),
            (0x6060, 0) => self.mode_requested.into(),
            (0x6061, 0) => self.mode_display.into(),
            (0x6064, 0) => self.position_inc.into(),
            (0x6065, 0) => self.following_window_inc.into(),
            (0x607D, 0) => 2,
            (0x607D, 1) => self.position_limit_inc[0].into(),
            (0x607D, 2) => self.position_limit_inc[1].into(),
            (0x6066, 0) => self.following_timeout_ms.into(),
            (0x6067, 0) => self.position_window_inc.into(),
            (0x606C, 0) => self.velocity_inc_s.into(),
            (0x6071, 0) => self.target_torque_permille.into(),
            (0x6072, 0) => self.max_torque_permille.into(),
            (0x6076, 0) => self.config.rated_torque_mnm.into(),
            (0x6077, 0) => self.torque_permille.into(),
            (0x607A, 0) => self.target_position_inc.into(),
            (0x6081, 0) => self.profile_velocity_inc_s.into(),
            (0x6085, 0) => self.quick_stop_decel_inc_s2.into(),
            // Bits 0 (PP), 7 (CSP), 8 (CSV), 9 (CST) (CiA 402-2 §8.4.4).
            (0x60C0, 0) => 0,
            (0x60C2, 0) => 2,
            (0x60C2, 1) => self.interpolation_period.0.into(),
            (0x60C2, 2) => self.interpolation_period.1.into(),
            (0x6502, 0) => 0x0000_0381,
            (0x60FF, 0) => self.target_velocity_inc_s.into(),
            _ => return None,
        };
        Some(Value::Int(v))
    }

    fn write(&mut self, object: ObjectAddress, v: i64, ctx: &mut Ctx) -> Result<(), AbortCode> {
        let ObjectAddress { index, sub } = object;
        use PowerState as S;
        match (index, sub) {
            (0x2100, 0) => {
                if self.state.may_produce_torque() || self.state == S::SwitchedOn {
                    return Err(AbortCode::DeviceState);
                }
                let physics_inc = i64::from(self.position_inc) - self.position_offset_inc;
                self.position_offset_inc = v - physics_inc;
                self.position_inc = v as i32;
            }
            (0x6007, 0) => self.abort_connection_option = v as i16,
            (0x6040, 0) => self.apply_controlword(Controlword::from_bits_retain(v as u16), ctx),
            (0x605A, 0) => {
                if !matches!(v, 0 | 1 | 2 | 5 | 6) {
                    return Err(AbortCode::ValueRange);
                }
                self.quick_stop_option = v as i16;
            }
            (0x6060, 0) => {
                if !SUPPORTED_MODES.contains(&(v as i8)) {
                    return Err(AbortCode::ValueRange);
                }
                if matches!(self.state, S::QuickStopActive | S::FaultReactionActive) {
                    return Err(AbortCode::DeviceState);
                }
                self.mode_requested = v as i8;
                if self.mode_display != v as i8 {
                    self.csp = None;
                    self.mode_display = v as i8;
                    self.pp_demand_inc = f64::from(self.position_inc);
                    self.pp_target_inc = i64::from(self.position_inc);
                    self.following_s = 0.0;
                }
            }
            (0x6065, 0) => self.following_window_inc = v as u32,
            (0x6066, 0) => self.following_timeout_ms = v as u16,
            (0x6067, 0) => self.position_window_inc = v as u32,
            (0x6071, 0) => self.target_torque_permille = v as i16,
            (0x6072, 0) => self.max_torque_permille = v as u16,
            (0x607A, 0) => self.target_position_inc = self.limited(v as i32),
            (0x607D, 1) => self.position_limit_inc[0] = v as i32,
            (0x607D, 2) => self.position_limit_inc[1] = v as i32,
            (0x6081, 0) => self.profile_velocity_inc_s = v as u32,
            (0x6085, 0) => self.quick_stop_decel_inc_s2 = v as u32,
            (0x60C0, 0) => {}
            (0x60C2, 1) => self.interpolation_period.0 = v as u8,
            (0x60C2, 2) => self.interpolation_period.1 = v as i8,
            (0x60FF, 0) => self.target_velocity_inc_s = v as i32,
            _ => return Err(AbortCode::ReadOnly),
        }
        Ok(())
    }

    fn error_register(&self) -> ErrorRegister {
        if self.error_code == 0 {
            ErrorRegister::empty()
        } else {
            ErrorRegister::GENERIC | register_of(self.error_code)
        }
    }

    fn on_sync(&mut self, ctx: &mut Ctx) {
        if let Some(code) = self.forced_fault.take() {
            self.fault(code, ctx);
        }
    }

    fn on_connection_lost(&mut self, ctx: &mut Ctx) {
        // 0x6007 (CiA 402-2 §8.4.9): 1 fault, 2 disable voltage, 3 quick stop.
        match self.abort_connection_option {
            // The node has sent EMCY 0x8130 already.
            1 => self.fault_with(super::node::EMCY_HEARTBEAT, ctx, false),
            2 => self.trigger(Trigger::Command(Command::DisableVoltage), ctx),
            3 => self.trigger(Trigger::Command(Command::QuickStop), ctx),
            _ => {}
        }
    }

    fn reset(&mut self) {
        *self = Self::new(self.name, self.config);
        self.power_on();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use PowerState as S;

    fn drive() -> (DriveApp, Ctx) {
        let mut d = DriveApp::new("test", DriveConfig::default());
        d.power_on();
        (d, Ctx::default())
    }

    fn cw(d: &mut DriveApp, ctx: &mut Ctx, bits: u16) -> PowerState {
        d.write(ObjectAddress::new(0x6040, 0), i64::from(bits), ctx)
            .unwrap();
        d.state()
    }

    /// Every controlword transition of the table, driven through 0x6040, with the statusword
    /// pattern of CiA 402-2 table 30 after each.
    #[test]
    fn transitions_through_the_controlword() {
        let (mut d, mut c) = drive();
        assert_eq!(d.state(), S::SwitchOnDisabled); // 1
        let steps: [(u16, S, u16, u16); 12] = [
            (0x06, S::ReadyToSwitchOn, 0x6F, 0x21),  // 2
            (0x07, S::SwitchedOn, 0x6F, 0x23),       // 3
            (0x0F, S::OperationEnabled, 0x6F, 0x27), // 4
            (0x07, S::SwitchedOn, 0x6F, 0x23),       // 5
            (0x06, S::ReadyToSwitchOn, 0x6F, 0x21),  // 6
            (0x00, S::SwitchOnDisabled, 0x4F, 0x40), // 7
            (0x06, S::ReadyToSwitchOn, 0x6F, 0x21),
            (0x07, S::SwitchedOn, 0x6F, 0x23),
            (0x00, S::SwitchOnDisabled, 0x4F, 0x40), // 10
            (0x06, S::ReadyToSwitchOn, 0x6F, 0x21),
            (0x0F, S::ReadyToSwitchOn, 0x6F, 0x21), // illegal: 3 first
            (0x07, S::SwitchedOn, 0x6F, 0x23),
        ];
        for (bits, state, mask, pattern) in steps {
            assert_eq!(cw(&mut d, &mut c, bits), state, "cw {bits:#04x}");
            assert_eq!(d.statusword().bits() & mask, pattern, "cw {bits:#04x}");
        }
        assert_eq!(cw(&mut d, &mut c, 0x0F), S::OperationEnabled);
        assert_eq!(cw(&mut d, &mut c, 0x06), S::ReadyToSwitchOn); // 8
        for bits in [0x07, 0x0F] {
            cw(&mut d, &mut c, bits);
        }
        assert_eq!(cw(&mut d, &mut c, 0x00), S::SwitchOnDisabled); // 9
        for bits in [0x06, 0x07, 0x0F] {
            cw(&mut d, &mut c, bits);
        }
        // 11: quick stop; the statusword's bit 5 drops.
        assert_eq!(cw(&mut d, &mut c, 0x02), S::QuickStopActive);
        assert_eq!(d.statusword().bits() & 0x6F, 0x07);
        // 16 is refused with 0x605A = 2; 12 by disable voltage.
        assert_eq!(cw(&mut d, &mut c, 0x0F), S::QuickStopActive);
        assert_eq!(cw(&mut d, &mut c, 0x00), S::SwitchOnDisabled);
        // 13, 14 (power stage off: at once), 15 on the rising edge only.
        d.fault(EMCY_OVER_CURRENT, &mut c);
        assert_eq!(d.state(), S::Fault);
        assert_eq!(d.statusword().bits() & 0x4F, 0x08);
        assert_eq!(c.emergencies, vec![(0x2310, ErrorRegister::CURRENT)]);
        assert_eq!(
            cw(&mut d, &mut c, 0x06),
            S::Fault,
            "only a reset leaves Fault"
        );
        assert_eq!(cw(&mut d, &mut c, 0x86), S::SwitchOnDisabled);
        assert_eq!(d.error_code(), 0);
        assert_eq!(c.emergencies.last(), Some(&(0, ErrorRegister::empty())));
    }

    #[test]
    fn fault_reaction_brakes_then_faults() {
        let (mut d, mut c) = drive();
        d.write(ObjectAddress::new(0x6060, 0), 9, &mut c).unwrap();
        for bits in [0x06, 0x07, 0x0F] {
            cw(&mut d, &mut c, bits);
        }
        // Moving at 30 deg/s when the fault comes.
        d.update(0.0, 30.0, 5.0, 0.02, &mut c);
        d.fault(0x4310, &mut c);
        assert_eq!(d.state(), S::FaultReactionActive);
        let mut v = 30.0;
        for _ in 0..20 {
            if d.state() != S::FaultReactionActive {
                break;
            }
            let cmd = d.command(0.02, &mut c);
            let DriveMode::Velocity { velocity_deg_s } = cmd.mode else {
                panic!("brakes on velocity: {cmd:?}");
            };
            assert!(velocity_deg_s <= v);
            v = velocity_deg_s;
            d.update(0.0, v, 0.0, 0.02, &mut c);
        }
        assert_eq!(d.state(), S::Fault);
        assert_eq!(d.command(0.02, &mut c).mode, DriveMode::Free);
    }

    #[test]
    fn modes_map_to_the_physics() {
        let (mut d, mut c) = drive();
        assert_eq!(d.command(0.02, &mut c).mode, DriveMode::Free);
        d.write(ObjectAddress::new(0x6072, 0), 500, &mut c).unwrap();
        for bits in [0x06, 0x07, 0x0F] {
            cw(&mut d, &mut c, bits);
        }
        d.write(ObjectAddress::new(0x6060, 0), 10, &mut c).unwrap();
        d.write(ObjectAddress::new(0x6071, 0), -900, &mut c)
            .unwrap();
        let cmd = d.command(0.02, &mut c);
        assert_eq!(cmd.mode, DriveMode::Torque { torque_nm: -50.0 });
        assert_eq!(cmd.max_torque_nm, 50.0);
        d.write(ObjectAddress::new(0x6060, 0), 9, &mut c).unwrap();
        d.write(ObjectAddress::new(0x60FF, 0), 4096, &mut c)
            .unwrap();
        assert_eq!(
            d.command(0.02, &mut c).mode,
            DriveMode::Velocity {
                velocity_deg_s: 3.6
            }
        );
        d.write(ObjectAddress::new(0x6060, 0), 8, &mut c).unwrap();
        d.write(ObjectAddress::new(0x607A, 0), -40_960, &mut c)
            .unwrap();
        assert_eq!(
            d.command(0.02, &mut c).mode,
            DriveMode::Position { angle_deg: -36.0 }
        );
        assert_eq!(d.read(ObjectAddress::new(0x6061, 0)), Some(Value::Int(8)));
        assert_eq!(
            d.write(ObjectAddress::new(0x6060, 0), 3, &mut c),
            Err(AbortCode::ValueRange)
        );
    }

    #[test]
    fn csp_interpolates_each_target_over_the_interpolation_period() {
        let (mut d, mut c) = drive();
        for bits in [0x06, 0x07, 0x0F] {
            cw(&mut d, &mut c, bits);
        }
        d.write(ObjectAddress::new(0x6060, 0), 8, &mut c).unwrap();
        d.write(ObjectAddress::new(0x60C2, 1), 20, &mut c).unwrap();
        d.write(ObjectAddress::new(0x607A, 0), 0, &mut c).unwrap();
        let angle = |d: &mut DriveApp, c: &mut Ctx| match d.command(0.001, c).mode {
            DriveMode::Position { angle_deg } => angle_deg,
            other => panic!("not CSP: {other:?}"),
        };
        assert_eq!(angle(&mut d, &mut c), 0.0);
        // A new target (3.6 deg) at a SYNC: reached linearly over 20 ms of 1 ms cycles.
        d.write(ObjectAddress::new(0x607A, 0), 4096, &mut c)
            .unwrap();
        let path: Vec<f64> = (0..25).map(|_| angle(&mut d, &mut c)).collect();
        for (k, a) in path.iter().enumerate() {
            let want = 3.6 * ((k + 1) as f64 / 20.0).min(1.0);
            assert!((a - want).abs() < 1e-9, "cycle {k}: {a} vs {want}");
        }
        // A target that comes before the last is reached starts from where the demand stands.
        d.write(ObjectAddress::new(0x607A, 0), 0, &mut c).unwrap();
        for _ in 0..10 {
            angle(&mut d, &mut c);
        }
        d.write(ObjectAddress::new(0x607A, 0), 4096, &mut c)
            .unwrap();
        let a = angle(&mut d, &mut c);
        assert!((a - (1.8 + 1.8 / 20.0)).abs() < 1e-9, "{a}");
        // 0x60C2 = 0: every target at once.
        d.write(ObjectAddress::new(0x60C2, 1), 0, &mut c).unwrap();
        d.write(ObjectAddress::new(0x607A, 0), -4096, &mut c)
            .unwrap();
        assert!((angle(&mut d, &mut c) + 3.6).abs() < 1e-9);
        assert_eq!(d.read(ObjectAddress::new(0x60C2, 2)), Some(Value::Int(-3)));
    }

    #[test]
    fn profile_position_moves_at_the_profile_velocity_and_reports_target_reached() {
        let (mut d, mut c) = drive();
        d.write(ObjectAddress::new(0x6060, 0), 1, &mut c).unwrap();
        for bits in [0x06, 0x07, 0x0F] {
            cw(&mut d, &mut c, bits);
        }
        d.write(ObjectAddress::new(0x607A, 0), 11_378, &mut c)
            .unwrap(); // 10 deg
        cw(&mut d, &mut c, 0x1F); // new set-point
        assert!(
            d.statusword().contains(Statusword::MODE_12),
            "set-point acknowledged"
        );
        let mut angle = 0.0;
        for _ in 0..60 {
            let DriveMode::Position { angle_deg } = d.command(0.02, &mut c).mode else {
                panic!("PP commands a position");
            };
            assert!(angle_deg - angle <= 10.0 * 0.02 + 1e-3, "profile velocity");
            angle = angle_deg;
            d.update(angle, 10.0, 0.0, 0.02, &mut c);
        }
        assert!(d.statusword().contains(Statusword::TARGET_REACHED));
        assert!((angle - 10.0).abs() < 0.01);
    }
}
