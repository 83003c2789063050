//! The per-cycle state the controller publishes (`tbm/<instance>/state`).

use iceoryx2::{
    port::{publisher::Publisher, subscriber::Subscriber},
    prelude::*,
};

use super::{Instance, IpcError, Text, ipc_err, node, service_name};
use crate::codes::{ConnectionState, DrivePower, LivePhase, SafetyLevel};
use firmware_bridge::busmap::NodeRole;
use safety::PerAxis;

/// [`LiveState::nmt_state`] of a node whose state is not known.
pub const NMT_UNKNOWN: u8 = 0xFF;

/// Everything a monitor shows, one per cycle. NaN marks a stale or absent value.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("tbm::LiveState")]
pub struct LiveState {
    /// Loop cycle.
    pub cycle: u64,
    /// Time since the loop started, s.
    pub t_s: f64,
    /// Strain-gauge torque A, N m.
    pub torque_a_nm: f64,
    /// Strain-gauge torque B, N m.
    pub torque_b_nm: f64,
    /// Angle A, deg.
    pub angle_a_deg: f64,
    /// Angle B, deg.
    pub angle_b_deg: f64,
    /// Angle S, deg.
    pub angle_s_deg: f64,
    /// Lumbar angle, deg (simulated instrument only).
    pub lumbar_deg: f64,
    /// Commanded torque A (after the supervisor), N m; NaN unless A follows a torque target.
    pub command_torque_a_nm: f64,
    /// Commanded position A (after the supervisor), deg; NaN unless A follows a position
    /// target.
    pub command_angle_a_deg: f64,
    /// Torque limit of A, N m.
    pub limit_torque_a_nm: f64,
    /// Torque limit of B, N m.
    pub limit_torque_b_nm: f64,
    /// Warning level of A, N m.
    pub warning_torque_a_nm: f64,
    /// Warning band as a fraction of the torque limit.
    pub warning_fraction: f64,
    /// Highest commanded velocity of A, deg/s.
    pub max_velocity_a_deg_s: f64,
    /// Highest commanded velocity of B, deg/s.
    pub max_velocity_b_deg_s: f64,
    /// Machine range of A: lowest angle, deg.
    pub angle_min_a_deg: f64,
    /// Machine range of A: highest angle, deg.
    pub angle_max_a_deg: f64,
    /// The subject's length as angle B, the length set-up's target, deg (NaN: not given).
    pub subject_length_b_deg: f64,
    /// The subject's neutral angle A the controller holds, deg (NaN: not marked).
    pub neutral_a_deg: f64,
    /// The flexion extreme of the subject's ROM on angle A the controller holds, deg (NaN: none).
    pub rom_flexion_a_deg: f64,
    /// The extension extreme of that ROM, deg (NaN: none).
    pub rom_extension_a_deg: f64,
    /// Protocol elapsed time, s.
    pub elapsed_s: f64,
    /// Protocol remaining time, s (NaN: unknown).
    pub remaining_s: f64,
    /// Wake-ups later than a period since start.
    pub overruns: u64,
    /// Cycles closed without all their PDOs.
    pub incomplete_cycles: u64,
    /// Heartbeat age per node in [`NodeRole::ALL`]'s order, ms; u32::MAX = never (read it with
    /// [`Self::heartbeat_age_ms_of`]).
    pub heartbeat_age_ms: [u32; 4],
    /// NMT state per node (same order) as its heartbeat byte (0x05 operational, 0x7F
    /// pre-operational, 0x04 stopped, 0x00 boot-up); 0xFF: unknown ([`Self::nmt_state_of`]).
    pub nmt_state: [u8; 4],
    /// Current repetition.
    pub repetition: u32,
    /// Repetitions in total.
    pub repetitions_total: u32,
    /// The operator-presence watchdog, cycles.
    pub operator_watchdog_cycles: u32,
    /// 1 = simulated plant, 0 = hardware.
    pub simulated: u8,
    /// How the loop keeps time ([`LoopTiming`](crate::LoopTiming)'s code).
    pub timing: u8,
    /// The supervisor's state ([`SafetyLevel`]'s code; read it with [`Self::safety_level`]).
    pub safety: u8,
    /// The nodes' bring-up ([`ConnectionState`]'s code; [`Self::connection_state`]).
    pub connection: u8,
    /// Drive A and B ([`DrivePower`]'s code, [`DRIVE_UNKNOWN`](crate::DRIVE_UNKNOWN) when not
    /// known; [`Self::drive_power`]).
    pub drive_status: [u8; 2],
    /// The protocol's phase ([`LivePhase`]'s code, [`PHASE_NONE`](crate::PHASE_NONE) when none
    /// runs; [`Self::live_phase`]).
    pub phase: u8,
    /// 1 while a protocol runs.
    pub protocol_running: u8,
    /// 1 while a ROM test runs (begun, not ended).
    pub rom_test_running: u8,
    /// 1 while the operator has the running protocol paused.
    pub paused: u8,
    /// The primary trip cause, when tripped.
    pub trip_cause: Text,
    /// Why the protocol queued to start does not start yet (empty: nothing waits).
    pub start_blocked: Text,
    /// Name of the running protocol, or the last one.
    pub protocol: Text,
    /// The operator's note for the next trial the controller holds (empty: none).
    pub next_note: Text,
    /// The bus URL.
    pub bus: Text,
    /// Trials ended since the controller started (a new end: the UI's end-of-trial banner).
    pub trials_ended: u32,
    /// The folder name of the last trial that ended (under the controller's `--out`).
    pub last_trial: Text,
    /// The controller's trials directory (`--out`), absolute (empty: longer than a text holds,
    /// or not UTF-8); the UI's trial list follows it.
    pub trials_dir: Text,
    /// How the last trial ended, in the operator's words.
    pub last_outcome: Text,
    /// 1 when the last trial completed.
    pub last_completed: u8,
}

impl LiveState {
    /// How long ago `role`'s node was last heard, ms; `u32::MAX`: never.
    pub fn heartbeat_age_ms_of(&self, role: NodeRole) -> u32 {
        self.heartbeat_age_ms[role.index()]
    }

    /// `role`'s NMT state as its heartbeat byte; [`NMT_UNKNOWN`]: unknown.
    pub fn nmt_state_of(&self, role: NodeRole) -> u8 {
        self.nmt_state[role.index()]
    }

    /// The supervisor's state (`None`: a byte no controller sends).
    pub fn safety_level(&self) -> Option<SafetyLevel> {
        SafetyLevel::from_code(self.safety)
    }

    /// Whether the controller is tripped.
    pub fn is_tripped(&self) -> bool {
        self.safety_level() == Some(SafetyLevel::Tripped)
    }

    /// The nodes' bring-up.
    pub fn connection_state(&self) -> Option<ConnectionState> {
        ConnectionState::from_code(self.connection)
    }

    /// Each drive's power state (`None`: not known).
    pub fn drive_power(&self) -> PerAxis<Option<DrivePower>> {
        let [a, b] = self.drive_status.map(DrivePower::from_code);
        PerAxis::new(a, b)
    }

    /// The running protocol's phase (`None`: none runs).
    pub fn live_phase(&self) -> Option<LivePhase> {
        LivePhase::from_code(self.phase)
    }
}

impl Default for LiveState {
    fn default() -> Self {
        Self {
            cycle: 0,
            t_s: 0.0,
            torque_a_nm: f64::NAN,
            torque_b_nm: f64::NAN,
            angle_a_deg: f64::NAN,
            angle_b_deg: f64::NAN,
            angle_s_deg: f64::NAN,
            lumbar_deg: f64::NAN,
            command_torque_a_nm: f64::NAN,
            command_angle_a_deg: f64::NAN,
            limit_torque_a_nm: f64::NAN,
            limit_torque_b_nm: f64::NAN,
            warning_torque_a_nm: f64::NAN,
            warning_fraction: f64::NAN,
            max_velocity_a_deg_s: f64::NAN,
            max_velocity_b_deg_s: f64::NAN,
            angle_min_a_deg: f64::NAN,
            angle_max_a_deg: f64::NAN,
            subject_length_b_deg: f64::NAN,
            neutral_a_deg: f64::NAN,
            rom_flexion_a_deg: f64::NAN,
            rom_extension_a_deg: f64::NAN,
            elapsed_s: 0.0,
            remaining_s: f64::NAN,
            overruns: 0,
            incomplete_cycles: 0,
            heartbeat_age_ms: [u32::MAX; 4],
            nmt_state: [NMT_UNKNOWN; 4],
            repetition: 0,
            repetitions_total: 0,
            operator_watchdog_cycles: 0,
            simulated: 0,
            timing: 0,
            safety: 0,
            connection: 0,
            drive_status: [crate::DRIVE_UNKNOWN; 2],
            phase: crate::PHASE_NONE,
            protocol_running: 0,
            rom_test_running: 0,
            paused: 0,
            trip_cause: Text::default(),
            start_blocked: Text::default(),
            protocol: Text::default(),
            next_note: Text::default(),
            bus: Text::default(),
            trials_ended: 0,
            last_trial: Text::default(),
            trials_dir: Text::default(),
            last_outcome: Text::default(),
            last_completed: 0,
        }
    }
}

type S = ipc_threadsafe::Service;

fn open(
    node: &Node<S>,
    instance: &Instance,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, LiveState, ()>,
    IpcError,
> {
    node.service_builder(&service_name(instance, "state")?)
        .publish_subscribe::<LiveState>()
        .max_publishers(1)
        .max_subscribers(8)
        .subscriber_max_buffer_size(64)
        .history_size(1)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| ipc_err("state service", e))
}

/// The controller's side.
pub struct StatePublisher {
    publisher: Publisher<S, LiveState, ()>,
    _node: Node<S>,
}

impl StatePublisher {
    /// Create the state service of `instance`.
    pub fn create(instance: &Instance) -> Result<Self, IpcError> {
        let node = node("tbm-state", instance)?;
        let publisher = open(&node, instance)?
            .publisher_builder()
            .create()
            .map_err(|e| ipc_err("state publisher (is another tbm running?)", e))?;
        Ok(Self {
            publisher,
            _node: node,
        })
    }

    /// Publish one cycle's state (a copy into shared memory; never blocks).
    pub fn publish(&self, state: &LiveState) {
        if let Err(e) = self.publisher.send_copy(*state) {
            tracing::debug!(error = ?e, "state not published");
        }
    }
}

/// A monitor's side.
pub struct StateSubscriber {
    subscriber: Subscriber<S, LiveState, ()>,
    _node: Node<S>,
}

impl StateSubscriber {
    /// Attach to the state service of `instance`.
    pub fn attach(instance: &Instance) -> Result<Self, IpcError> {
        let node = node("tbm-monitor", instance)?;
        let subscriber = open(&node, instance)?
            .subscriber_builder()
            .create()
            .map_err(|e| ipc_err("state subscriber", e))?;
        Ok(Self {
            subscriber,
            _node: node,
        })
    }

    /// Every state received since the last call, oldest first, handed to `f`; returns how many.
    pub fn drain(&self, mut f: impl FnMut(&LiveState)) -> Result<usize, IpcError> {
        let mut n = 0;
        while let Some(s) = self
            .subscriber
            .receive()
            .map_err(|e| ipc_err("state receive", e))?
        {
            f(s.payload());
            n += 1;
        }
        Ok(n)
    }
}
