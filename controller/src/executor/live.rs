//! Filling the published [`LiveState`] from a cycle.

use protocols::{
    DriveStatus, Phase, Sample,
    protocol::{Protocol, SubjectSetup},
};

use crate::{control::Connection, rt::CycleInfo};
use ipc::{ConnectionState, DrivePower, LivePhase, LiveState, Text};
use protocols::AxisSetpoint;
use safety::{Axis, CycleOutput, DriveCommand, Limits, SafetyState};

fn nan(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

fn status(s: Option<DriveStatus>) -> u8 {
    match s {
        Some(DriveStatus::Disabled) => DrivePower::Disabled.code(),
        Some(DriveStatus::Enabled) => DrivePower::Enabled.code(),
        Some(DriveStatus::QuickStop) => DrivePower::QuickStop.code(),
        Some(DriveStatus::Fault) => DrivePower::Fault.code(),
        None => ipc::DRIVE_UNKNOWN,
    }
}

/// The limits shown with the values.
pub(super) fn limits_into(live: &mut LiveState, limits: &Limits) {
    live.limit_torque_a_nm = limits.axis_a.torque_limit_nm;
    live.limit_torque_b_nm = limits.axis_b.torque_limit_nm;
    live.warning_torque_a_nm = limits.axis_a.torque_limit_nm * limits.warning_fraction;
    live.warning_fraction = limits.warning_fraction;
    live.max_velocity_a_deg_s = limits.axis_a.max_velocity_deg_s;
    live.max_velocity_b_deg_s = limits.axis_b.max_velocity_deg_s;
    live.angle_min_a_deg = limits.axis_a.angle_min_deg;
    live.angle_max_a_deg = limits.axis_a.angle_max_deg;
    live.operator_watchdog_cycles = limits.operator_watchdog_cycles;
}

/// The subject's set-up as the controller holds it, for the UI to show (one truth).
pub(super) fn subject_into(live: &mut LiveState, subject: &SubjectSetup, rom_test_running: bool) {
    live.neutral_a_deg = subject.neutral_angle_a_deg.unwrap_or(f64::NAN);
    live.rom_flexion_a_deg = subject.rom_flexion_angle_a_deg.unwrap_or(f64::NAN);
    live.rom_extension_a_deg = subject.rom_extension_angle_a_deg.unwrap_or(f64::NAN);
    live.subject_length_b_deg = subject.length_b_deg;
    live.rom_test_running = u8::from(rom_test_running);
}

/// One cycle into the live state (no allocation: fixed-size text).
pub(super) fn update(
    live: &mut LiveState,
    s: &Sample,
    info: &CycleInfo,
    out: &CycleOutput,
    protocol: Option<&dyn Protocol>,
    paused: bool,
) {
    live.paused = u8::from(paused && protocol.is_some());
    live.cycle = s.cycle;
    live.t_s = s.t_s;
    live.torque_a_nm = nan(s.torque_a_nm);
    live.torque_b_nm = nan(s.torque_b_nm);
    live.angle_a_deg = nan(s.angle_a_deg);
    live.angle_b_deg = nan(s.angle_b_deg);
    live.angle_s_deg = nan(s.angle_s_deg);
    live.lumbar_deg = nan(s.lumbar_deg);
    // Only the target drive A follows (a quick stop or a disabled drive follows none).
    let (torque_nm, angle_deg) = match out.commands[Axis::A] {
        DriveCommand::Follow(AxisSetpoint::Torque { torque_nm }) => (torque_nm, f64::NAN),
        DriveCommand::Follow(
            AxisSetpoint::Position { angle_deg, .. } | AxisSetpoint::Profile { angle_deg, .. },
        ) => (f64::NAN, angle_deg),
        _ => (f64::NAN, f64::NAN),
    };
    live.command_torque_a_nm = torque_nm;
    live.command_angle_a_deg = angle_deg;
    live.drive_status = [status(s.drive_a.status), status(s.drive_b.status)];
    live.heartbeat_age_ms = info
        .heartbeat_age
        .map(|_, a| {
            a.map_or(u32::MAX, |d| {
                u32::try_from(d.as_millis()).unwrap_or(u32::MAX - 1)
            })
        })
        .into_array();
    live.nmt_state = info
        .nmt_state
        .map(|_, n| n.map_or(ipc::NMT_UNKNOWN, |n| n.to_byte()))
        .into_array();
    live.connection = match info.connection {
        Connection::Booting => ConnectionState::Booting,
        Connection::Configuring => ConnectionState::Configuring,
        Connection::Ready => ConnectionState::Ready,
        Connection::Failed => ConnectionState::Failed,
    }
    .code();
    if !info.complete && info.connection == Connection::Ready {
        live.incomplete_cycles += 1;
    }
    if info.missed_cycles > 0 {
        live.overruns += 1;
    }
    live.safety = out.state.level().code();
    // In the operator's words (events.jsonl keeps the JSON form); the UI shows the cycle.
    if let Some(t) = out.new_trip {
        live.trip_cause = Text::display(&t.cause);
    }
    if !live.is_tripped() {
        live.trip_cause = Text::default();
    } else if live.trip_cause.as_str().is_empty()
        && let SafetyState::Tripped { primary, .. } = out.state
    {
        // Tripped before any trip event of this run was seen (the start interlock).
        live.trip_cause = Text::display(&primary);
    }
    match protocol {
        Some(p) => {
            let g = p.progress();
            live.protocol_running = 1;
            live.phase = match g.phase {
                Phase::Idle => LivePhase::Idle,
                Phase::Hold => LivePhase::Hold,
                Phase::Flexion => LivePhase::Flexion,
                Phase::Extension => LivePhase::Extension,
                Phase::Ramp => LivePhase::Ramp,
                Phase::Stop => LivePhase::Stop,
            }
            .code();
            live.repetition = g.cycle;
            live.repetitions_total = g.cycles_total;
            live.elapsed_s = g.elapsed_s;
            live.remaining_s = g.remaining_s.unwrap_or(f64::NAN);
        }
        None => {
            live.protocol_running = 0;
            live.phase = ipc::PHASE_NONE;
        }
    }
}
