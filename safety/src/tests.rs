//! Scenario and property tests of the supervisor: each safety claim of the module doc has a
//! test here (or beside its code in limits.rs / filter.rs / cause.rs) that fails if it breaks.
//! Lock-step: durations are counted in cycles, nothing sleeps or reads a clock.

// Many steps only set the scene; their output is not what the test looks at.
#![allow(unused_must_use)]
#![allow(clippy::missing_docs_in_private_items, reason = "test helpers")]

use protocols::sample::SAMPLE_PERIOD_S;
use protocols::{AxisSetpoint, DriveFeedback, DriveStatus, NodeState, Phase, Sample, Setpoint};

use super::*;

// ------------------------------------------------------------------------------ helpers

/// `limits` without the gauge plausibility bound, for tests whose samples jump from one cycle
/// to the next as no machine can (the bound has its own tests).
fn jumpy(limits: Limits) -> Limits {
    Limits {
        torque_step_max_nm: f64::MAX,
        ..limits
    }
}

/// A sample with every field fresh and every value well inside the default limits.
fn good(cycle: u64) -> Sample {
    let drive = |pos: f64| DriveFeedback {
        status: Some(DriveStatus::Disabled),
        torque_actual_nm: Some(0.0),
        position_deg: Some(pos),
        velocity_deg_s: Some(0.0),
        heartbeat_ok: true,
        emcy_code: None,
        nmt: Some(NodeState::Operational),
        boot_ups: 1,
    };
    Sample {
        cycle,
        t_s: cycle as f64 * SAMPLE_PERIOD_S,
        torque_a_nm: Some(0.0),
        torque_b_nm: Some(0.0),
        angle_a_deg: Some(-50.0),
        angle_b_deg: Some(0.0),
        angle_s_deg: Some(10.0),
        lumbar_deg: None,
        estop_pressed: Some(false),
        drive_a: drive(-50.0),
        drive_b: drive(0.0),
        sensor_heartbeat_ok: true,
        foreign_cob_id: None,
        pdo_copies: Default::default(),
    }
}

/// Idle for A (zero torque), hold B where it is.
fn idle() -> Setpoint {
    Setpoint {
        a: AxisSetpoint::Torque { torque_nm: 0.0 },
        b: AxisSetpoint::Position {
            angle_deg: 0.0,
            velocity_deg_s: 0.0,
        },
        phase: Phase::Idle,
        ..Setpoint::default()
    }
}

/// Both drives off.
fn disabled() -> Setpoint {
    Setpoint {
        a: AxisSetpoint::Disabled,
        b: AxisSetpoint::Disabled,
        ..idle()
    }
}

/// The loop's flags of one cycle.
#[derive(Debug, Clone, Copy)]
struct Flags {
    missed_cycles: u32,
    operator_stop: bool,
    ui_alive_cycles_ago: Option<u32>,
    recorder_full: bool,
    recorder_fault: Option<RecorderFault>,
    bus_fault: Option<BusFault>,
    protocol_running: bool,
}

impl Default for Flags {
    fn default() -> Self {
        Flags {
            missed_cycles: 0,
            operator_stop: false,
            ui_alive_cycles_ago: Some(0),
            recorder_full: false,
            recorder_fault: None,
            bus_fault: None,
            protocol_running: false,
        }
    }
}

fn input<'a>(sample: &'a Sample, proposed: &'a Setpoint, f: Flags) -> CycleInput<'a> {
    CycleInput {
        sample,
        proposed,
        missed_cycles: f.missed_cycles,
        operator_stop: f.operator_stop,
        ui_alive_cycles_ago: f.ui_alive_cycles_ago,
        recorder_full: f.recorder_full,
        recorder_fault: f.recorder_fault,
        bus_fault: f.bus_fault,
        protocol_running: f.protocol_running,
    }
}

/// A supervisor driven in lock-step, cycle numbers counted for the test.
struct Rig {
    sup: Supervisor,
    next_cycle: u64,
    last: Sample,
    /// The last cycle's commands: an obedient drive reports enabled while it follows.
    commands: PerAxis<DriveCommand>,
}

impl Rig {
    /// Armed: one good cycle, then the start interlock acknowledged.
    fn new(limits: Limits) -> Rig {
        Rig::with_base(limits, |_| {})
    }

    /// Armed on a good sample changed by `base` (e.g. another start angle).
    fn with_base(limits: Limits, base: impl Fn(&mut Sample)) -> Rig {
        let mut rig = Rig {
            sup: Supervisor::new(limits).unwrap(),
            next_cycle: 1,
            last: good(0),
            commands: PerAxis::both(DriveCommand::Disable),
        };
        let out = rig.step(base);
        assert!(matches!(out.state, SafetyState::Tripped { .. }));
        rig.sup.acknowledge(&rig.last).unwrap();
        assert_eq!(rig.sup.state(), SafetyState::Armed);
        rig
    }

    /// Armed with the default limits, but without the gauge plausibility bound: most tests
    /// jump a reading from one cycle to the next as no machine can (the bound has its own
    /// tests, on [`Rig::armed_plausible`]).
    fn armed() -> Rig {
        Rig::new(jumpy(Limits::default()))
    }

    /// Armed with the default limits, the gauge plausibility bound included.
    fn armed_plausible() -> Rig {
        Rig::new(Limits::default())
    }

    /// One cycle with a good sample changed by `f`, the idle setpoint and default flags.
    fn step(&mut self, f: impl FnOnce(&mut Sample)) -> CycleOutput {
        self.step_full(f, &idle(), Flags::default())
    }

    fn step_full(
        &mut self,
        f: impl FnOnce(&mut Sample),
        p: &Setpoint,
        flags: Flags,
    ) -> CycleOutput {
        let mut s = good(self.next_cycle);
        for (d, c) in [&mut s.drive_a, &mut s.drive_b]
            .into_iter()
            .zip(self.commands.values())
        {
            d.status = Some(if c.is_follow() {
                DriveStatus::Enabled
            } else {
                DriveStatus::Disabled
            });
        }
        f(&mut s);
        self.next_cycle += 1;
        self.last = s;
        let out = self.sup.cycle(&input(&s, p, flags));
        self.commands = out.commands;
        out
    }

    fn step_flags(&mut self, flags: Flags) -> CycleOutput {
        self.step_full(|_| {}, &idle(), flags)
    }
}

fn primary_kind(out: &CycleOutput) -> Option<CauseKind> {
    match out.state {
        SafetyState::Tripped { primary, .. } => Some(primary.kind()),
        _ => None,
    }
}

fn causes(out: &CycleOutput) -> CauseSet {
    match out.state {
        SafetyState::Tripped { causes, .. } => causes,
        _ => CauseSet::EMPTY,
    }
}

const QUICK_STOP: PerAxis<DriveCommand> = PerAxis::both(DriveCommand::QuickStop);

fn no_follow(out: &CycleOutput) -> bool {
    out.commands.values().all(|c| !c.is_follow())
}

// ------------------------------------------------------------------------------ torque limit

#[test]
fn starts_tripped_by_the_restart_interlock() {
    let mut sup = Supervisor::new(Limits::default()).unwrap();
    let s = good(1);
    let torque = Setpoint {
        a: AxisSetpoint::Torque { torque_nm: 10.0 },
        ..idle()
    };
    let out = sup.cycle(&input(&s, &torque, Flags::default()));
    assert_eq!(primary_kind(&out), Some(CauseKind::StartInterlock));
    assert!(no_follow(&out));
    sup.acknowledge(&s).unwrap();
    let out = sup.cycle(&input(&good(2), &torque, Flags::default()));
    assert_eq!(out.state, SafetyState::Armed);
    assert_eq!(
        out.commands[Axis::A],
        DriveCommand::Follow(AxisSetpoint::Torque { torque_nm: 10.0 })
    );
}

#[test]
fn torque_a_trips_on_the_first_sample_over_80_not_at_80() {
    let mut rig = Rig::armed();
    for t in [0.0, 40.0, 79.9, 80.0, -80.0, 80.0] {
        let out = rig.step(|s| {
            s.torque_a_nm = Some(t);
            s.drive_a.torque_actual_nm = Some(t);
        });
        assert!(
            !matches!(out.state, SafetyState::Tripped { .. }),
            "tripped at {t} N m"
        );
        assert!(out.commands[Axis::A].is_follow(), "at {t} N m");
    }
    let out = rig.step(|s| {
        s.torque_a_nm = Some(80.0001);
        s.drive_a.torque_actual_nm = Some(80.0001);
    });
    let trip = out
        .new_trip
        .expect("tripped on the first sample over the limit");
    assert_eq!(
        trip.cause,
        TripCause::TorqueOverLimit {
            axis: Axis::A,
            torque_nm: 80.0001,
            limit_nm: 80.0
        }
    );
    assert_eq!(trip.cycle, rig.last.cycle);
    assert_eq!(
        trip.sample, rig.last,
        "latched with the sample that caused it"
    );
    assert_eq!(primary_kind(&out), Some(CauseKind::TorqueAOverLimit));
}

#[test]
fn negative_torque_over_the_limit_trips_too() {
    let mut rig = Rig::armed();
    let out = rig.step(|s| {
        s.torque_a_nm = Some(-80.0001);
        s.drive_a.torque_actual_nm = Some(-80.0001);
    });
    assert_eq!(primary_kind(&out), Some(CauseKind::TorqueAOverLimit));
}

#[test]
fn torque_is_removed_in_the_tripping_cycle() {
    let mut rig = Rig::armed();
    let push = Setpoint {
        a: AxisSetpoint::Torque { torque_nm: 79.0 },
        ..idle()
    };
    let out = rig.step_full(|s| s.torque_a_nm = Some(80.5), &push, Flags::default());
    assert!(out.new_trip.is_some());
    assert_eq!(
        out.commands, QUICK_STOP,
        "the output of the tripping cycle is quick stop"
    );
}

#[test]
fn a_trip_is_latched_across_good_samples() {
    let mut rig = Rig::armed();
    let out = rig.step(|s| s.torque_a_nm = Some(90.0));
    assert!(out.new_trip.is_some());
    for _ in 0..100 {
        let out = rig.step(|_| {});
        assert_eq!(primary_kind(&out), Some(CauseKind::TorqueAOverLimit));
        assert!(out.new_trip.is_none());
        assert!(no_follow(&out));
    }
}

#[test]
fn quick_stop_then_disable_when_the_drive_reports_disabled() {
    let mut rig = Rig::armed();
    let out = rig.step(|s| s.torque_a_nm = Some(90.0));
    assert_eq!(out.commands, QUICK_STOP);
    // Drive A still braking (quick stop active), B already disabled.
    let out = rig.step(|s| {
        s.drive_a.status = Some(DriveStatus::QuickStop);
        s.drive_b.status = Some(DriveStatus::Disabled);
    });
    assert_eq!(
        out.commands,
        PerAxis::new(DriveCommand::QuickStop, DriveCommand::Disable)
    );
    let out = rig.step(|s| s.drive_a.status = Some(DriveStatus::Disabled));
    assert_eq!(out.commands, PerAxis::both(DriveCommand::Disable));
    // Stays disabled whatever the drives report.
    let out = rig.step(|_| {});
    assert_eq!(out.commands, PerAxis::both(DriveCommand::Disable));
}

#[test]
fn quick_stop_gives_up_after_n_cycles_and_disables() {
    let limits = Limits {
        quick_stop_max_cycles: 3,
        ..Limits::default()
    };
    let mut rig = Rig::new(limits);
    let out = rig.step(|s| s.estop_pressed = Some(true));
    assert_eq!(out.commands, QUICK_STOP);
    // The drives keep reporting Enabled: quick stop is sent 3 times in all, then disable.
    let enabled = |s: &mut Sample| {
        s.drive_a.status = Some(DriveStatus::Enabled);
        s.drive_b.status = Some(DriveStatus::Enabled);
    };
    assert_eq!(rig.step(enabled).commands, QUICK_STOP);
    assert_eq!(rig.step(enabled).commands, QUICK_STOP);
    assert_eq!(
        rig.step(enabled).commands,
        PerAxis::both(DriveCommand::Disable)
    );
}

// ------------------------------------------------------------------------------ acknowledge

#[test]
fn acknowledge_refused_while_the_cause_remains_then_accepted() {
    let mut rig = Rig::armed();
    rig.step(|s| s.torque_a_nm = Some(85.0));
    let out = rig.step(|s| s.torque_a_nm = Some(85.0));
    assert!(no_follow(&out));
    let err = rig.sup.acknowledge(&rig.last).unwrap_err();
    let AckRefused::CausesRemain(remaining) = err else {
        panic!("{err:?}")
    };
    assert!(remaining.contains(CauseKind::TorqueAOverLimit));
    assert!(err.to_string().contains("Torque A over its limit"), "{err}");
    assert!(rig.sup.is_tripped());
    rig.step(|_| {});
    rig.sup.acknowledge(&rig.last).unwrap();
    let out = rig.step(|_| {});
    assert_eq!(out.state, SafetyState::Armed);
    assert!(out.commands[Axis::A].is_follow());
}

#[test]
fn acknowledge_lists_every_remaining_cause() {
    let mut rig = Rig::armed();
    rig.step(|s| {
        s.torque_a_nm = Some(85.0);
        s.angle_s_deg = None;
    });
    let mut current = good(99);
    current.torque_a_nm = Some(85.0);
    current.angle_s_deg = None;
    let err = rig.sup.acknowledge(&current).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("Torque A over its limit") && msg.contains("Angle S missing"),
        "{msg}"
    );
    // Only the angle remains stale: refused, naming it alone.
    current.torque_a_nm = Some(0.0);
    let err = rig.sup.acknowledge(&current).unwrap_err();
    assert_eq!(
        err,
        AckRefused::CausesRemain({
            let mut s = CauseSet::EMPTY;
            s.insert(CauseKind::StaleAngleS);
            s
        })
    );
    rig.sup.acknowledge(&good(100)).unwrap();
}

#[test]
fn acknowledge_refused_when_not_tripped_or_protocol_running() {
    let mut rig = Rig::armed();
    assert_eq!(rig.sup.acknowledge(&good(5)), Err(AckRefused::NotTripped));
    let running = Flags {
        protocol_running: true,
        operator_stop: true,
        ..Flags::default()
    };
    rig.step_flags(running);
    rig.step_flags(Flags {
        protocol_running: true,
        ..Flags::default()
    });
    assert_eq!(
        rig.sup.acknowledge(&rig.last),
        Err(AckRefused::ProtocolRunning)
    );
    rig.step_flags(Flags::default());
    rig.sup.acknowledge(&rig.last).unwrap();
}

#[test]
fn event_causes_are_gone_once_no_longer_present() {
    // EMCY: present in the current sample refuses, absent accepts.
    let mut rig = Rig::armed();
    rig.step(|s| s.drive_a.emcy_code = Some(0x8130));
    let mut current = good(50);
    current.drive_a.emcy_code = Some(0x8130);
    assert!(rig.sup.acknowledge(&current).is_err());
    rig.sup.acknowledge(&good(51)).unwrap();

    // Operator stop and overrun: judged by the last cycle's flags.
    let mut rig = Rig::armed();
    rig.step_flags(Flags {
        operator_stop: true,
        missed_cycles: 3,
        ..Flags::default()
    });
    let err = rig.sup.acknowledge(&rig.last).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("The operator's stop") && msg.contains("More missed cycles than tolerated"),
        "{msg}"
    );
    rig.step_flags(Flags::default());
    rig.sup.acknowledge(&rig.last).unwrap();
}

#[test]
fn every_cause_seen_while_tripped_is_kept_and_the_first_is_primary() {
    let mut rig = Rig::armed();
    let out = rig.step(|s| s.torque_a_nm = Some(81.0));
    assert_eq!(out.new_causes.len(), 1);
    let out = rig.step(|s| s.angle_s_deg = None);
    assert!(out.new_trip.is_none(), "not a new trip, a further cause");
    assert!(out.new_causes.contains(CauseKind::StaleAngleS));
    let out = rig.step(|s| s.estop_pressed = Some(true));
    let all = causes(&out);
    assert_eq!(all.len(), 3);
    for k in [
        CauseKind::TorqueAOverLimit,
        CauseKind::StaleAngleS,
        CauseKind::EstopPressed,
    ] {
        assert!(all.contains(k), "{k}");
    }
    assert_eq!(primary_kind(&out), Some(CauseKind::TorqueAOverLimit));
    let stale = rig.sup.trip(CauseKind::StaleAngleS).unwrap();
    assert_eq!(stale.sample.angle_s_deg, None);
    assert_eq!(stale.cycle + 1, rig.last.cycle);
}

#[test]
fn torque_a_is_primary_when_several_causes_appear_together() {
    let mut rig = Rig::armed();
    let out = rig.step_full(
        |s| {
            s.angle_s_deg = None;
            s.torque_a_nm = Some(100.0);
        },
        &idle(),
        Flags {
            recorder_full: true,
            ..Flags::default()
        },
    );
    assert_eq!(primary_kind(&out), Some(CauseKind::TorqueAOverLimit));
    // Torque disagreement A is there too, but not for longer than its duration yet.
    assert_eq!(out.new_causes.len(), 3, "{}", out.new_causes);
}

// ------------------------------------------------------------------------------ each cause

/// Arm, run `warm` once (must not trip), then `trip` (must trip with `kind` as primary and
/// quick stop in that very cycle).
fn assert_trips(
    limits: Limits,
    warm: impl Fn(&mut Sample),
    trip: impl Fn(&mut Sample),
    flags: Flags,
    proposed: &Setpoint,
    kind: CauseKind,
) -> TripCause {
    let mut rig = Rig::with_base(jumpy(limits), &warm);
    let out = rig.step_full(&warm, proposed, Flags::default());
    assert!(!rig.sup.is_tripped(), "warm-up tripped: {:?}", out.state);
    let out = rig.step_full(&trip, proposed, flags);
    assert_eq!(primary_kind(&out), Some(kind), "{:?}", out.state);
    assert_eq!(out.commands, QUICK_STOP);
    out.new_trip.unwrap().cause
}

/// Like [`assert_trips`] but the second cycle must not trip.
fn assert_no_trip(
    limits: Limits,
    warm: impl Fn(&mut Sample),
    next: impl Fn(&mut Sample),
    flags: Flags,
) {
    let mut rig = Rig::with_base(jumpy(limits), &warm);
    rig.step(&warm);
    let out = rig.step_full(&next, &idle(), flags);
    assert!(!rig.sup.is_tripped(), "tripped: {:?}", out.state);
}

fn none(_: &mut Sample) {}

#[test]
fn torque_b_over_its_own_limit() {
    let at = |s: &mut Sample| s.torque_b_nm = Some(40.0);
    assert_no_trip(Limits::default(), none, at, Flags::default());
    let over = |s: &mut Sample| s.torque_b_nm = Some(-40.0001);
    let c = assert_trips(
        Limits::default(),
        none,
        over,
        Flags::default(),
        &idle(),
        CauseKind::TorqueBOverLimit,
    );
    assert_eq!(
        c,
        TripCause::TorqueOverLimit {
            axis: Axis::B,
            torque_nm: -40.0001,
            limit_nm: 40.0
        }
    );
}

#[test]
fn velocity_from_the_angle_sensor() {
    // 30 deg/s trip bound = 0.6 deg per cycle.
    let moved = |d: f64| {
        move |s: &mut Sample| {
            s.angle_a_deg = Some(-50.0 + d);
            s.drive_a.position_deg = Some(-50.0 + d);
        }
    };
    assert_no_trip(Limits::default(), none, moved(0.59), Flags::default());
    let c = assert_trips(
        Limits::default(),
        none,
        moved(0.61),
        Flags::default(),
        &idle(),
        CauseKind::VelocityAOverLimit,
    );
    let TripCause::VelocityOverLimit {
        source,
        velocity_deg_s,
        ..
    } = c
    else {
        panic!("{c:?}")
    };
    assert_eq!(source, cause::VelocitySource::AngleSensor);
    assert!((velocity_deg_s - 30.5).abs() < 1e-6);
    let moved_b = |s: &mut Sample| {
        s.angle_b_deg = Some(-0.31);
        s.drive_b.position_deg = Some(-0.31);
    };
    assert_trips(
        Limits::default(),
        none,
        moved_b,
        Flags::default(),
        &idle(),
        CauseKind::VelocityBOverLimit,
    );
}

#[test]
fn velocity_from_the_drive() {
    let v = |s: &mut Sample| s.drive_a.velocity_deg_s = Some(-30.5);
    let c = assert_trips(
        Limits::default(),
        none,
        v,
        Flags::default(),
        &idle(),
        CauseKind::VelocityAOverLimit,
    );
    assert!(matches!(
        c,
        TripCause::VelocityOverLimit {
            source: cause::VelocitySource::Drive,
            ..
        }
    ));
    let v = |s: &mut Sample| s.drive_b.velocity_deg_s = Some(15.5);
    assert_trips(
        Limits::default(),
        none,
        v,
        Flags::default(),
        &idle(),
        CauseKind::VelocityBOverLimit,
    );
    let ok = |s: &mut Sample| s.drive_a.velocity_deg_s = Some(30.0);
    assert_no_trip(Limits::default(), none, ok, Flags::default());
}

#[test]
fn angle_past_the_machine_range() {
    let at = |a: f64| {
        move |s: &mut Sample| {
            s.angle_a_deg = Some(a);
            s.drive_a.position_deg = Some(a);
        }
    };
    assert_no_trip(Limits::default(), at(-119.9), at(-120.0), Flags::default());
    assert_trips(
        Limits::default(),
        at(-119.9),
        at(-120.01),
        Flags::default(),
        &idle(),
        CauseKind::AngleAOutOfRange,
    );
    let b = |a: f64| {
        move |s: &mut Sample| {
            s.angle_b_deg = Some(a);
            s.drive_b.position_deg = Some(a);
        }
    };
    let b_max = Limits::default().axis_b.angle_max_deg;
    assert_trips(
        Limits::default(),
        b(b_max - 0.1),
        b(b_max + 0.01),
        Flags::default(),
        &idle(),
        CauseKind::AngleBOutOfRange,
    );
}

fn with_rom() -> Limits {
    Limits::default().with_rom(RomBounds {
        min_deg: -70.0,
        max_deg: -20.0,
        margin_deg: 3.0,
    })
}

#[test]
fn subject_rom_plus_margin() {
    let at = |a: f64| {
        move |s: &mut Sample| {
            s.angle_a_deg = Some(a);
            s.drive_a.position_deg = Some(a);
        }
    };
    assert_no_trip(with_rom(), at(-72.9), at(-73.0), Flags::default());
    let c = assert_trips(
        with_rom(),
        at(-72.9),
        at(-73.01),
        Flags::default(),
        &idle(),
        CauseKind::RomExceeded,
    );
    assert_eq!(
        c,
        TripCause::RomExceeded {
            angle_deg: -73.01,
            min_deg: -73.0,
            max_deg: -17.0
        }
    );
    assert_trips(
        with_rom(),
        at(-17.1),
        at(-16.99),
        Flags::default(),
        &idle(),
        CauseKind::RomExceeded,
    );
}

#[test]
fn each_stale_field_trips_on_its_first_missing_cycle() {
    type Change = fn(&mut Sample);
    let cases: [(Change, CauseKind); 8] = [
        (|s| s.torque_a_nm = None, CauseKind::StaleTorqueA),
        (|s| s.torque_b_nm = None, CauseKind::StaleTorqueB),
        (|s| s.angle_a_deg = None, CauseKind::StaleAngleA),
        (|s| s.angle_b_deg = None, CauseKind::StaleAngleB),
        (|s| s.angle_s_deg = None, CauseKind::StaleAngleS),
        (|s| s.estop_pressed = None, CauseKind::StaleEstop),
        (|s| s.drive_a.status = None, CauseKind::StaleDriveAStatus),
        (|s| s.drive_b.status = None, CauseKind::StaleDriveBStatus),
    ];
    for (stale, kind) in cases {
        let c = assert_trips(
            Limits::default(),
            none,
            stale,
            Flags::default(),
            &idle(),
            kind,
        );
        assert!(matches!(c, TripCause::Stale { cycles: 1, .. }), "{c:?}");
    }
}

#[test]
fn a_non_finite_reading_counts_as_stale() {
    for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let bad = move |s: &mut Sample| s.torque_a_nm = Some(v);
        assert_trips(
            Limits::default(),
            none,
            bad,
            Flags::default(),
            &idle(),
            CauseKind::StaleTorqueA,
        );
        let bad = move |s: &mut Sample| s.angle_s_deg = Some(v);
        assert_trips(
            Limits::default(),
            none,
            bad,
            Flags::default(),
            &idle(),
            CauseKind::StaleAngleS,
        );
    }
}

#[test]
fn stale_tolerance_is_counted_in_consecutive_cycles() {
    let limits = Limits {
        stale: limits_stale(2),
        ..Limits::default()
    };
    let mut rig = Rig::new(limits);
    let missing = |s: &mut Sample| s.angle_s_deg = None;
    rig.step(missing);
    rig.step(missing);
    rig.step(|_| {}); // fresh again: count restarts
    rig.step(missing);
    rig.step(missing);
    assert!(!rig.sup.is_tripped());
    let out = rig.step(missing);
    assert_eq!(primary_kind(&out), Some(CauseKind::StaleAngleS));
    assert_eq!(
        out.new_trip.unwrap().cause,
        TripCause::Stale {
            field: Field::AngleS,
            cycles: 3
        }
    );
}

fn limits_stale(n: u32) -> super::limits::StaleTolerance {
    super::limits::StaleTolerance {
        torque_a: n,
        torque_b: n,
        angle_a: n,
        angle_b: n,
        angle_s: n,
        estop: n,
        drive_status: n,
    }
}

#[test]
fn lost_drive_heartbeat() {
    let a = |s: &mut Sample| s.drive_a.heartbeat_ok = false;
    assert_trips(
        Limits::default(),
        none,
        a,
        Flags::default(),
        &idle(),
        CauseKind::HeartbeatLostA,
    );
    let b = |s: &mut Sample| s.drive_b.heartbeat_ok = false;
    assert_trips(
        Limits::default(),
        none,
        b,
        Flags::default(),
        &idle(),
        CauseKind::HeartbeatLostB,
    );
    // With a tolerance of 1 cycle, the second lost cycle trips.
    let mut rig = Rig::new(Limits {
        heartbeat_loss_cycles: 1,
        ..Limits::default()
    });
    rig.step(a);
    assert!(!rig.sup.is_tripped());
    assert_eq!(primary_kind(&rig.step(a)), Some(CauseKind::HeartbeatLostA));
}

/// The sensor node's heartbeat is a trip cause like a drive's, with the same tolerance.
#[test]
fn lost_sensor_heartbeat() {
    let lost = |s: &mut Sample| s.sensor_heartbeat_ok = false;
    assert_trips(
        Limits::default(),
        none,
        lost,
        Flags::default(),
        &idle(),
        CauseKind::HeartbeatLostSensor,
    );
    let mut rig = Rig::new(Limits {
        heartbeat_loss_cycles: 1,
        ..Limits::default()
    });
    rig.step(lost);
    assert!(!rig.sup.is_tripped());
    assert_eq!(
        primary_kind(&rig.step(lost)),
        Some(CauseKind::HeartbeatLostSensor)
    );
}

#[test]
fn emcy_from_either_drive() {
    let a = |s: &mut Sample| s.drive_a.emcy_code = Some(0x8130);
    let c = assert_trips(
        Limits::default(),
        none,
        a,
        Flags::default(),
        &idle(),
        CauseKind::EmcyA,
    );
    assert_eq!(
        c,
        TripCause::Emcy {
            axis: Axis::A,
            code: 0x8130
        }
    );
    let b = |s: &mut Sample| s.drive_b.emcy_code = Some(0x2310);
    assert_trips(
        Limits::default(),
        none,
        b,
        Flags::default(),
        &idle(),
        CauseKind::EmcyB,
    );
}

#[test]
fn drive_fault_when_it_should_be_enabled() {
    let fault_a = |s: &mut Sample| s.drive_a.status = Some(DriveStatus::Fault);
    assert_trips(
        Limits::default(),
        none,
        fault_a,
        Flags::default(),
        &idle(),
        CauseKind::DriveFaultA,
    );
    let fault_b = |s: &mut Sample| s.drive_b.status = Some(DriveStatus::Fault);
    assert_trips(
        Limits::default(),
        none,
        fault_b,
        Flags::default(),
        &idle(),
        CauseKind::DriveFaultB,
    );
    // Asked to be disabled: a fault is no trip (but still blocks an acknowledge).
    let mut rig = Rig::armed();
    let off = Setpoint {
        a: AxisSetpoint::Disabled,
        ..idle()
    };
    let out = rig.step_full(fault_a, &off, Flags::default());
    assert!(!rig.sup.is_tripped(), "{:?}", out.state);
    assert_eq!(out.commands[Axis::A], DriveCommand::Disable);
}

#[test]
fn torque_disagreement_counted_in_cycles() {
    // Default: 10 N m for more than 5 cycles.
    let disagree = |s: &mut Sample| {
        s.torque_a_nm = Some(20.0);
        s.drive_a.torque_actual_nm = Some(9.9);
    };
    let mut rig = Rig::armed();
    for _ in 0..5 {
        rig.step(disagree);
    }
    rig.step(|_| {}); // agree: count restarts
    for _ in 0..5 {
        rig.step(disagree);
    }
    assert!(!rig.sup.is_tripped(), "5 cycles are not longer than 5");
    let out = rig.step(disagree);
    assert_eq!(
        out.new_trip.unwrap().cause,
        TripCause::TorqueDisagreement {
            axis: Axis::A,
            gauge_nm: 20.0,
            drive_nm: 9.9,
            cycles: 6
        }
    );
    assert_eq!(out.commands, QUICK_STOP);
    // Exactly at the threshold is agreement.
    let mut rig = Rig::armed();
    for _ in 0..20 {
        rig.step(|s| {
            s.torque_b_nm = Some(10.0);
            s.drive_b.torque_actual_nm = Some(0.0);
        });
    }
    assert!(!rig.sup.is_tripped());
    let mut rig = Rig::new(Limits {
        torque_disagreement_cycles: 0,
        ..Limits::default()
    });
    let out = rig.step(|s| s.drive_b.torque_actual_nm = Some(10.01));
    assert_eq!(primary_kind(&out), Some(CauseKind::TorqueDisagreementB));
}

#[test]
fn angle_disagreement_counted_in_cycles() {
    let disagree = |s: &mut Sample| s.drive_a.position_deg = Some(-52.5);
    let mut rig = Rig::armed();
    for _ in 0..5 {
        rig.step(disagree);
    }
    assert!(!rig.sup.is_tripped());
    let out = rig.step(disagree);
    assert_eq!(
        out.new_trip.unwrap().cause,
        TripCause::AngleDisagreement {
            sensor_deg: -50.0,
            drive_deg: -52.5,
            cycles: 6
        }
    );
}

#[test]
fn loop_overrun_beyond_one_cycle() {
    assert_no_trip(
        Limits::default(),
        none,
        none,
        Flags {
            missed_cycles: 1,
            ..Flags::default()
        },
    );
    let c = assert_trips(
        Limits::default(),
        none,
        none,
        Flags {
            missed_cycles: 2,
            ..Flags::default()
        },
        &idle(),
        CauseKind::LoopOverrun,
    );
    assert_eq!(c, TripCause::LoopOverrun { missed_cycles: 2 });
}

#[test]
fn operator_stop_estop_and_recorder_full() {
    let stop = Flags {
        operator_stop: true,
        ..Flags::default()
    };
    assert_trips(
        Limits::default(),
        none,
        none,
        stop,
        &idle(),
        CauseKind::OperatorStop,
    );
    let e = |s: &mut Sample| s.estop_pressed = Some(true);
    assert_trips(
        Limits::default(),
        none,
        e,
        Flags::default(),
        &idle(),
        CauseKind::EstopPressed,
    );
    let full = Flags {
        recorder_full: true,
        ..Flags::default()
    };
    assert_trips(
        Limits::default(),
        none,
        none,
        full,
        &idle(),
        CauseKind::RecorderFull,
    );
}

#[test]
fn operator_presence_watchdog_while_a_protocol_runs() {
    let running = |ago| Flags {
        protocol_running: true,
        ui_alive_cycles_ago: ago,
        ..Flags::default()
    };
    // Default watchdog 50 cycles.
    assert_no_trip(Limits::default(), none, none, running(Some(50)));
    let c = assert_trips(
        Limits::default(),
        none,
        none,
        running(Some(51)),
        &idle(),
        CauseKind::OperatorAbsent,
    );
    assert_eq!(
        c,
        TripCause::OperatorAbsent {
            cycles_ago: Some(51)
        }
    );
    assert_trips(
        Limits::default(),
        none,
        none,
        running(None),
        &idle(),
        CauseKind::OperatorAbsent,
    );
    // No protocol: no watchdog.
    let idle_flags = Flags {
        ui_alive_cycles_ago: None,
        ..Flags::default()
    };
    assert_no_trip(Limits::default(), none, none, idle_flags);
}

#[test]
fn invalid_setpoint_trips_with_the_safe_command() {
    for (p, kind) in [
        (
            Setpoint {
                a: AxisSetpoint::Torque {
                    torque_nm: f64::NAN,
                },
                ..idle()
            },
            CauseKind::InvalidSetpointA,
        ),
        (
            Setpoint {
                b: AxisSetpoint::Position {
                    angle_deg: 0.0,
                    velocity_deg_s: f64::INFINITY,
                },
                ..idle()
            },
            CauseKind::InvalidSetpointB,
        ),
    ] {
        let mut rig = Rig::armed();
        let out = rig.step_full(|_| {}, &p, Flags::default());
        assert_eq!(primary_kind(&out), Some(kind));
        assert_eq!(out.commands, QUICK_STOP);
        // The refused setpoint is gone once acknowledged.
        rig.sup.acknowledge(&rig.last).unwrap();
    }
}

#[test]
fn sensor_velocity_uses_the_cycle_numbers_across_a_missed_cycle() {
    // 1.0 deg over 2 cycles (one missed) is 25 deg/s: under the 30 deg/s bound. Taken as one
    // cycle it would be 50 deg/s.
    let mut rig = Rig::armed();
    let one_missed = Flags {
        missed_cycles: 1,
        ..Flags::default()
    };
    let out = rig.step_full(
        |s| {
            s.cycle += 1;
            s.angle_a_deg = Some(-49.0);
            s.drive_a.position_deg = Some(-49.0);
        },
        &idle(),
        one_missed,
    );
    assert!(!rig.sup.is_tripped(), "{:?}", out.state);
    // The same step in one cycle trips.
    let out = rig.step(|s| {
        s.cycle += 1;
        s.angle_a_deg = Some(-48.0);
        s.drive_a.position_deg = Some(-48.0);
    });
    assert_eq!(primary_kind(&out), Some(CauseKind::VelocityAOverLimit));
}

#[test]
fn trips_serialize_for_events_jsonl() {
    let mut rig = Rig::armed();
    let out = rig.step(|s| s.torque_a_nm = Some(80.5));
    let trip = out.new_trip.unwrap();
    let json = serde_json::to_string(&trip).unwrap();
    assert!(json.contains(r#""cause":"torque_over_limit""#), "{json}");
    assert!(json.contains(r#""axis":"a""#), "{json}");
    assert!(json.contains(r#""torque_nm":80.5"#), "{json}");
    assert!(
        json.contains(&format!(r#""cycle":{}"#, rig.last.cycle)),
        "{json}"
    );
    assert_eq!(
        serde_json::to_string(&out.new_causes).unwrap(),
        r#"["torque_a_over_limit"]"#
    );
    assert_eq!(out.state.as_str(), "tripped");
    assert_eq!(SafetyState::Armed.as_str(), "armed");
    assert_eq!(SafetyState::Warning.as_str(), "warning");
}

// ------------------------------------------------------------------------------ warning band

#[test]
fn warning_band_holds_torque_and_is_reported() {
    let mut rig = Rig::armed();
    let push = Setpoint {
        a: AxisSetpoint::Torque { torque_nm: 79.0 },
        ..idle()
    };
    let out = rig.step_full(|s| s.torque_a_nm = Some(71.9), &push, Flags::default());
    assert_eq!(out.state, SafetyState::Armed);
    assert!(!out.warning);
    assert_eq!(
        out.commands[Axis::A],
        DriveCommand::Follow(AxisSetpoint::Torque { torque_nm: 79.0 })
    );
    let out = rig.step_full(|s| s.torque_a_nm = Some(72.0), &push, Flags::default());
    assert_eq!(out.state, SafetyState::Warning);
    assert!(out.warning);
    assert_eq!(
        out.commands[Axis::A],
        DriveCommand::Follow(AxisSetpoint::Torque { torque_nm: 72.0 })
    );
    // Backing off is allowed.
    let back = Setpoint {
        a: AxisSetpoint::Torque { torque_nm: 50.0 },
        ..idle()
    };
    let out = rig.step_full(|s| s.torque_a_nm = Some(75.0), &back, Flags::default());
    assert_eq!(
        out.commands[Axis::A],
        DriveCommand::Follow(AxisSetpoint::Torque { torque_nm: 50.0 })
    );
    // B's band is its own.
    let out = rig.step(|s| s.torque_b_nm = Some(36.0));
    assert_eq!(out.state, SafetyState::Warning);
}

// ------------------------------------------------------------------------------ command side

#[test]
fn no_setpoint_beyond_the_limits_leaves() {
    let mut rig = Rig::new(with_rom());
    let wild = Setpoint {
        a: AxisSetpoint::Torque { torque_nm: 1e9 },
        b: AxisSetpoint::Profile {
            angle_deg: 1e9,
            velocity_deg_s: 1e9,
        },
        ..idle()
    };
    let out = rig.step_full(|_| {}, &wild, Flags::default());
    assert_eq!(
        out.commands[Axis::A],
        DriveCommand::Follow(AxisSetpoint::Torque { torque_nm: 80.0 })
    );
    assert_eq!(
        out.commands[Axis::B],
        DriveCommand::Follow(AxisSetpoint::Profile {
            angle_deg: Limits::default().axis_b.angle_max_deg,
            velocity_deg_s: 10.0
        })
    );
    // Position A towards 0 deg: clamped to the ROM (-20), approached at 20 deg/s at most.
    let far = Setpoint {
        a: AxisSetpoint::Position {
            angle_deg: 0.0,
            velocity_deg_s: 500.0,
        },
        ..idle()
    };
    let mut last = -50.0;
    for _ in 0..200 {
        let out = rig.step_full(|_| {}, &far, Flags::default());
        let DriveCommand::Follow(AxisSetpoint::Position {
            angle_deg,
            velocity_deg_s,
        }) = out.commands[Axis::A]
        else {
            panic!("{:?}", out.commands[Axis::A]);
        };
        assert!(angle_deg - last <= 0.4 + 1e-9, "step {}", angle_deg - last);
        assert!(angle_deg <= -20.0);
        assert!(velocity_deg_s <= 20.0);
        last = angle_deg;
    }
    assert_eq!(last, -20.0);
}

// ------------------------------------------------------------------------------ limits frozen

#[test]
fn limits_cannot_change_while_a_protocol_runs() {
    let mut rig = Rig::armed();
    rig.step_flags(Flags {
        protocol_running: true,
        ..Flags::default()
    });
    let lower = Limits {
        axis_a: super::limits::AxisLimits {
            torque_limit_nm: 60.0,
            ..Limits::default().axis_a
        },
        ..Limits::default()
    };
    assert_eq!(
        rig.sup.set_limits(lower),
        Err(SetLimitsRefused::ProtocolRunning)
    );
    assert_eq!(
        rig.sup.set_limits(with_rom()),
        Err(SetLimitsRefused::ProtocolRunning)
    );
    let rom = RomBounds {
        min_deg: -70.0,
        max_deg: -20.0,
        margin_deg: 3.0,
    };
    assert_eq!(
        rig.sup.set_rom(rom, false),
        Err(SetLimitsRefused::ProtocolRunning)
    );
    assert_eq!(rig.sup.limits(), &jumpy(Limits::default()));
    // Beside idle (the table in the investigator's hands) the captured ROM is taken at once.
    rig.sup.set_rom(rom, true).unwrap();
    assert_eq!(rig.sup.limits().rom, Some(rom));
    // A new ROM test lifts it, beside idle only.
    assert_eq!(
        rig.sup.clear_rom(false),
        Err(SetLimitsRefused::ProtocolRunning)
    );
    rig.sup.clear_rom(true).unwrap();
    assert_eq!(rig.sup.limits().rom, None);
    assert_eq!(
        rig.sup.set_limits(lower),
        Err(SetLimitsRefused::ProtocolRunning)
    );
    rig.step_flags(Flags::default());
    rig.sup.set_limits(lower).unwrap();
    assert_eq!(rig.sup.limits().axis_a.torque_limit_nm, 60.0);
    // The new limit is enforced from the next cycle.
    let out = rig.step(|s| s.torque_a_nm = Some(60.5));
    assert_eq!(primary_kind(&out), Some(CauseKind::TorqueAOverLimit));
}

#[test]
fn invalid_limits_refused_by_the_supervisor() {
    let over = Limits {
        axis_a: super::limits::AxisLimits {
            torque_limit_nm: 81.0,
            ..Limits::default().axis_a
        },
        ..Limits::default()
    };
    assert!(Supervisor::new(over).is_err());
    let mut rig = Rig::armed();
    assert!(matches!(
        rig.sup.set_limits(over),
        Err(SetLimitsRefused::Invalid(_))
    ));
    let nan = Limits {
        warning_fraction: f64::NAN,
        ..Limits::default()
    };
    assert!(matches!(
        rig.sup.set_limits(nan),
        Err(SetLimitsRefused::Invalid(_))
    ));
    assert_eq!(rig.sup.limits(), &jumpy(Limits::default()));
}

// ------------------------------------------------------------------------------ no allocation

#[allow(unsafe_code)]
mod alloc_count {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    thread_local! {
        static COUNT: Cell<usize> = const { Cell::new(0) };
    }

    /// Counts allocations of the current thread; passes everything to `System`.
    pub(super) struct Counting;

    // SAFETY: defers to `System`, only counting.
    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            COUNT.with(|c| c.set(c.get() + 1));
            // SAFETY: the caller's contract is passed on unchanged.
            unsafe { System.alloc(layout) }
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            // SAFETY: the caller's contract is passed on unchanged.
            unsafe { System.dealloc(ptr, layout) }
        }
    }

    pub(super) fn count() -> usize {
        COUNT.with(Cell::get)
    }
}

#[allow(unsafe_code)]
#[global_allocator]
static ALLOC: alloc_count::Counting = alloc_count::Counting;

#[test]
fn the_cycle_does_not_allocate() {
    let mut rig = Rig::new(with_rom());
    let moving = Setpoint {
        a: AxisSetpoint::Position {
            angle_deg: -30.0,
            velocity_deg_s: 10.0,
        },
        ..idle()
    };
    let samples: Vec<Sample> = (100..400).map(good).collect();
    let mut tripping = good(400);
    tripping.torque_a_nm = Some(99.0);
    tripping.angle_s_deg = None;
    let before = alloc_count::count();
    for s in &samples {
        let _ = rig.sup.cycle(&input(s, &moving, Flags::default()));
    }
    let out = rig.sup.cycle(&input(&tripping, &moving, Flags::default()));
    let refused = rig.sup.acknowledge(&tripping);
    let _ = rig
        .sup
        .cycle(&input(&samples[0], &moving, Flags::default()));
    let after = alloc_count::count();
    assert!(out.new_trip.is_some() && refused.is_err());
    assert_eq!(after, before, "allocations in the steady-state cycle");
}

// ------------------------------------------------------------------------------ property test

mod property {
    use proptest::prelude::*;

    use super::*;

    fn wild() -> impl Strategy<Value = f64> {
        prop_oneof![
            20 => -200.0..200.0f64,
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
            1 => Just(f64::NEG_INFINITY),
            1 => Just(-1e300f64),
            1 => Just(1e300f64),
        ]
    }

    fn reading(v: impl Strategy<Value = f64>) -> impl Strategy<Value = Option<f64>> {
        prop::option::weighted(0.97, prop_oneof![30 => v, 1 => wild()])
    }

    fn status() -> impl Strategy<Value = Option<DriveStatus>> {
        prop::option::weighted(
            0.98,
            prop_oneof![
                30 => Just(DriveStatus::Enabled),
                1 => Just(DriveStatus::Disabled),
                1 => Just(DriveStatus::QuickStop),
                1 => Just(DriveStatus::Fault),
            ],
        )
    }

    fn axis_setpoint() -> impl Strategy<Value = AxisSetpoint> {
        prop_oneof![
            1 => Just(AxisSetpoint::Disabled),
            4 => wild().prop_map(|torque_nm| AxisSetpoint::Torque { torque_nm }),
            4 => (wild(), wild())
                .prop_map(|(angle_deg, velocity_deg_s)| AxisSetpoint::Position { angle_deg, velocity_deg_s }),
            2 => (wild(), wild())
                .prop_map(|(angle_deg, velocity_deg_s)| AxisSetpoint::Profile { angle_deg, velocity_deg_s }),
        ]
    }

    /// One cycle's random inputs; angles are random walks so that many cycles are clean.
    #[derive(Debug, Clone)]
    struct Step {
        torque: [Option<f64>; 2],
        drive_torque_delta: [Option<f64>; 2],
        angle_step: [f64; 2],
        angle_glitch: [Option<Option<f64>>; 2],
        position_delta: [Option<f64>; 2],
        velocity: [Option<f64>; 2],
        angle_s: Option<f64>,
        estop: Option<bool>,
        status: [Option<DriveStatus>; 2],
        heartbeat: [bool; 2],
        emcy: [Option<u16>; 2],
        flags: Flags,
        proposed: Setpoint,
        ack: bool,
        /// Most cycles are clean (plausible, in-range readings, finite proposals), so that the
        /// armed path is exercised; the rest use the wild values above.
        wild: bool,
        clean_torque: [f64; 2],
    }

    prop_compose! {
        fn measurements()(
            torque in [reading(-90.0..90.0f64), reading(-45.0..45.0f64)],
            drive_torque_delta in [reading(-12.0..12.0f64), reading(-12.0..12.0f64)],
            angle_step in [-0.8..0.8f64, -0.4..0.4f64],
            angle_glitch in [
                prop::option::weighted(0.03, reading(-130.0..10.0f64)),
                prop::option::weighted(0.03, reading(-100.0..100.0f64)),
            ],
            position_delta in [reading(-2.5..2.5f64), reading(-2.5..2.5f64)],
            velocity in [reading(-35.0..35.0f64), reading(-20.0..20.0f64)],
            angle_s in reading(-30.0..30.0f64),
        ) -> ([Option<f64>; 2], [Option<f64>; 2], [f64; 2], [Option<Option<f64>>; 2], [Option<f64>; 2], [Option<f64>; 2], Option<f64>) {
            (torque, drive_torque_delta, angle_step, angle_glitch, position_delta, velocity, angle_s)
        }
    }

    prop_compose! {
        fn events()(
            estop in prop::option::weighted(0.99, prop::bool::weighted(0.01)),
            status in [status(), status()],
            heartbeat in [prop::bool::weighted(0.99), prop::bool::weighted(0.99)],
            emcy in [prop::option::weighted(0.01, any::<u16>()), prop::option::weighted(0.01, any::<u16>())],
            missed_cycles in prop_oneof![20 => Just(0u32), 1 => 0..5u32, 1 => Just(u32::MAX)],
            operator_stop in prop::bool::weighted(0.01),
            ui_alive_cycles_ago in prop::option::weighted(0.98, prop_oneof![20 => 0..10u32, 1 => any::<u32>()]),
            recorder_full in prop::bool::weighted(0.01),
            protocol_running in prop::bool::weighted(0.5),
        ) -> (Option<bool>, [Option<DriveStatus>; 2], [bool; 2], [Option<u16>; 2], Flags) {
            (estop, status, heartbeat, emcy, Flags { missed_cycles, operator_stop, ui_alive_cycles_ago, recorder_full, recorder_fault: None, bus_fault: None, protocol_running })
        }
    }

    prop_compose! {
        fn step()(
            m in measurements(),
            e in events(),
            a in axis_setpoint(),
            b in axis_setpoint(),
            ack in prop::bool::weighted(0.3),
            wild in prop::bool::weighted(0.05),
            clean_torque in [-81.0..81.0f64, -40.5..40.5f64],
        ) -> Step {
            let (torque, drive_torque_delta, angle_step, angle_glitch, position_delta, velocity, angle_s) = m;
            let (estop, status, heartbeat, emcy, flags) = e;
            let proposed = Setpoint { a, b, ..Setpoint::default() };
            Step { torque, drive_torque_delta, angle_step, angle_glitch, position_delta, velocity, angle_s, estop, status, heartbeat, emcy, flags, proposed, ack, wild, clean_torque }
        }
    }

    /// A clean version of `st`: plausible readings, no events, finite proposals.
    fn clean(st: &Step) -> Step {
        let finite_or = |v: Option<f64>, lo: f64, hi: f64| usable(v).unwrap_or(0.0).clamp(lo, hi);
        let mut c = st.clone();
        for ax in 0..2 {
            c.torque[ax] = Some(st.clean_torque[ax]);
            c.drive_torque_delta[ax] = Some(finite_or(st.drive_torque_delta[ax], -5.0, 5.0));
            c.angle_glitch[ax] = None;
            c.position_delta[ax] = Some(finite_or(st.position_delta[ax], -1.5, 1.5));
            c.status[ax] = Some(DriveStatus::Enabled);
            c.heartbeat[ax] = true;
            c.emcy[ax] = None;
        }
        c.velocity = [
            Some(finite_or(st.velocity[0], -25.0, 25.0)),
            Some(finite_or(st.velocity[1], -12.0, 12.0)),
        ];
        c.angle_s = Some(finite_or(st.angle_s, -30.0, 30.0));
        c.estop = Some(false);
        c.flags = Flags {
            missed_cycles: 0,
            operator_stop: false,
            ui_alive_cycles_ago: Some(st.flags.ui_alive_cycles_ago.unwrap_or(0).min(10)),
            recorder_full: false,
            recorder_fault: None,
            bus_fault: None,
            protocol_running: st.flags.protocol_running,
        };
        let fix = |sp: AxisSetpoint| {
            let f = |v: f64| if v.is_finite() { v } else { 0.0 };
            match sp {
                AxisSetpoint::Disabled => sp,
                AxisSetpoint::Torque { torque_nm } => AxisSetpoint::Torque {
                    torque_nm: f(torque_nm),
                },
                AxisSetpoint::Position {
                    angle_deg,
                    velocity_deg_s,
                } => AxisSetpoint::Position {
                    angle_deg: f(angle_deg),
                    velocity_deg_s: f(velocity_deg_s),
                },
                AxisSetpoint::Profile {
                    angle_deg,
                    velocity_deg_s,
                } => AxisSetpoint::Profile {
                    angle_deg: f(angle_deg),
                    velocity_deg_s: f(velocity_deg_s),
                },
            }
        };
        c.proposed.a = fix(st.proposed.a);
        c.proposed.b = fix(st.proposed.b);
        c
    }

    fn limits() -> impl Strategy<Value = Limits> {
        let lowered = (5.0..=80.0f64, 5.0..=40.0f64, 0.5..=1.0f64).prop_map(|(a, b, w)| {
            let mut l = with_rom();
            l.axis_a.torque_limit_nm = a;
            l.axis_b.torque_limit_nm = b;
            l.warning_fraction = w;
            l
        });
        prop_oneof![Just(Limits::default()), Just(with_rom()), lowered]
    }

    fn usable(v: Option<f64>) -> Option<f64> {
        v.filter(|x| x.is_finite())
    }

    /// Distance of `x` outside [lo, hi].
    fn outside(x: f64, (lo, hi): (f64, f64)) -> f64 {
        (lo - x).max(x - hi).max(0.0)
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

        /// No output command ever exceeds the limits, the supervisor never panics, and once
        /// tripped it never emits Follow until an acknowledge is accepted.
        #[test]
        fn commands_stay_within_limits_and_trips_latch(
            limits in limits(),
            steps in prop::collection::vec(step(), 1..300),
        ) {
            let mut sup = Supervisor::new(limits).unwrap();
            let mut latched = true; // the restart interlock
            let mut angle = [-50.0f64, 0.0];
            let mut prev_position: [Option<f64>; 2] = [None; 2];
            let mut followed = 0usize;
            let mut armed_follows = 0usize;
            for (i, st) in steps.iter().enumerate() {
                let st = &if st.wild { st.clone() } else { clean(st) };
                let mut s = good(i as u64 + 1);
                let scale = if st.wild { 1.0 } else { 0.6 };
                for (a, step) in angle.iter_mut().zip(st.angle_step) {
                    *a = (*a + scale * step).clamp(-125.0, 95.0);
                }
                let sensor = |ax: usize| st.angle_glitch[ax].unwrap_or(Some(angle[ax]));
                let plus = |v: Option<f64>, d: Option<f64>| v.zip(d).map(|(v, d)| v + d);
                s.torque_a_nm = st.torque[0];
                s.torque_b_nm = st.torque[1];
                s.angle_a_deg = sensor(0);
                s.angle_b_deg = sensor(1);
                s.angle_s_deg = st.angle_s;
                s.estop_pressed = st.estop;
                for (ax, d) in [&mut s.drive_a, &mut s.drive_b].into_iter().enumerate() {
                    d.status = st.status[ax];
                    d.torque_actual_nm = plus(st.torque[ax], st.drive_torque_delta[ax]);
                    d.position_deg = plus(Some(angle[ax]), st.position_delta[ax]);
                    d.velocity_deg_s = st.velocity[ax];
                    d.heartbeat_ok = st.heartbeat[ax];
                    d.emcy_code = st.emcy[ax];
                }
                let out = sup.cycle(&input(&s, &st.proposed, st.flags));

                if out.new_trip.is_some() {
                    latched = true;
                    prop_assert_eq!(out.commands, QUICK_STOP);
                }
                prop_assert_eq!(latched, matches!(out.state, SafetyState::Tripped { .. }));
                if latched {
                    prop_assert!(no_follow(&out), "Follow while tripped: {:?}", out);
                }
                let over_a = usable(s.torque_a_nm).is_some_and(|t| t.abs() > limits.axis_a.torque_limit_nm);
                let over_b = usable(s.torque_b_nm).is_some_and(|t| t.abs() > limits.axis_b.torque_limit_nm);
                if over_a || over_b {
                    prop_assert!(no_follow(&out), "Follow with a torque over the limit");
                }

                for axis in Axis::BOTH {
                    let ax = axis.index();
                    let al = limits.axis(axis);
                    let rom = if axis == Axis::A { limits.rom.as_ref() } else { None };
                    let allowed = al.allowed_deg(rom);
                    let step = al.max_velocity_deg_s * SAMPLE_PERIOD_S;
                    let measured_torque = usable(if axis == Axis::A { s.torque_a_nm } else { s.torque_b_nm });
                    let mut position = None;
                    match out.commands[axis] {
                        DriveCommand::Follow(sp) => {
                            followed += 1;
                            armed_follows += usize::from(!latched);
                            match sp {
                                AxisSetpoint::Disabled => prop_assert!(false, "Follow(Disabled)"),
                                AxisSetpoint::Torque { torque_nm } => {
                                    prop_assert!(torque_nm.is_finite());
                                    prop_assert!(torque_nm.abs() <= al.torque_limit_nm);
                                    if let Some(m) = measured_torque
                                        && m.abs() >= limits.warning_fraction * al.torque_limit_nm
                                    {
                                        prop_assert!(torque_nm.abs() <= m.abs(), "{} > measured {}", torque_nm, m);
                                    }
                                }
                                AxisSetpoint::Position { angle_deg, velocity_deg_s } => {
                                    prop_assert!(angle_deg.is_finite() && velocity_deg_s.is_finite());
                                    prop_assert!(velocity_deg_s.abs() <= al.max_velocity_deg_s);
                                    let d = if ax == 0 { &s.drive_a } else { &s.drive_b };
                                    let reference = prev_position[ax]
                                        .or(usable(d.position_deg))
                                        .or(usable(if ax == 0 { s.angle_a_deg } else { s.angle_b_deg }));
                                    let reference = reference.expect("a position follow has a reference");
                                    prop_assert!((angle_deg - reference).abs() <= step + 1e-9);
                                    prop_assert!(outside(angle_deg, allowed) <= outside(reference, allowed) + 1e-9);
                                    position = Some(angle_deg);
                                }
                                AxisSetpoint::Profile { angle_deg, velocity_deg_s } => {
                                    prop_assert!(outside(angle_deg, allowed) == 0.0);
                                    prop_assert!((0.0..=al.max_velocity_deg_s).contains(&velocity_deg_s));
                                }
                            }
                        }
                        DriveCommand::QuickStop | DriveCommand::Disable => {}
                    }
                    prev_position[ax] = position;
                }

                if st.ack {
                    match sup.acknowledge(&s) {
                        Ok(()) => {
                            prop_assert!(latched, "acknowledge accepted while not tripped");
                            latched = false;
                            prev_position = [None; 2];
                        }
                        Err(AckRefused::CausesRemain(c)) => prop_assert!(!c.is_empty()),
                        Err(_) => {}
                    }
                }
            }
            // Every Follow seen came while armed (restating the latch claim as a count).
            prop_assert_eq!(followed, armed_follows);
        }
    }
}

#[test]
fn rom_from_the_operators_extremes_bounds_an_unknown_side_by_the_machine() {
    let axis = Limits::default().axis_a;
    assert_eq!(RomBounds::from_extremes(None, None, &axis), None);
    let both = RomBounds::from_extremes(Some(-30.0), Some(-60.0), &axis).unwrap();
    assert_eq!((both.min_deg, both.max_deg), (-60.0, -30.0));
    assert_eq!(both.margin_deg, crate::ROM_MARGIN_DEG_DEFAULT);
    let one = RomBounds::from_extremes(Some(-30.0), None, &axis).unwrap();
    let other_side = if protocols::protocol::limits::FLEXION_SIGN > 0.0 {
        axis.angle_min_deg
    } else {
        axis.angle_max_deg
    };
    assert!(one.min_deg == other_side.min(-30.0) && one.max_deg == other_side.max(-30.0));
    // The result passes the limits' own validation.
    assert!(Limits::default().with_rom(one).validate().is_ok());
}

// ------------------------------------------------------------------------------ NMT, drive state, recorder

#[test]
fn a_drive_that_leaves_operational_trips_and_is_reset() {
    let mut rig = Rig::armed();
    let torque = Setpoint {
        a: AxisSetpoint::Torque { torque_nm: 5.0 },
        ..idle()
    };
    rig.step_full(|_| {}, &torque, Flags::default());
    let out = rig.step_full(|_| {}, &torque, Flags::default());
    assert_eq!(out.state, SafetyState::Armed);
    // NMT stop of drive A: its TPDOs stop, its heartbeat says Stopped.
    let stopped = |s: &mut Sample| {
        s.drive_a.nmt = Some(NodeState::Stopped);
        s.drive_a.status = None;
    };
    let out = rig.step_full(stopped, &torque, Flags::default());
    assert_eq!(primary_kind(&out), Some(CauseKind::DriveNotOperationalA));
    assert!(no_follow(&out));
    // It was last seen enabled and cannot receive the quick stop: reset at once, heartbeat off.
    assert_eq!(out.ladder.reset_node, PerAxis::new(true, false));
    assert!(out.ladder.silence_heartbeat);
    // The drive boots (reset node) and comes back disabled: the heartbeat returns.
    let out = rig.step(|s| {
        s.drive_a.nmt = Some(NodeState::BootUp);
        s.drive_a.boot_ups = 2;
        s.drive_a.status = None;
    });
    assert_eq!(out.ladder, LadderActions::default());
    assert!(
        rig.sup.acknowledge(&rig.last).is_err(),
        "still pre-operational"
    );
}

#[test]
fn a_drive_enabled_while_commanded_off_trips_after_its_tolerance() {
    let mut rig = Rig::armed();
    let enabled = |s: &mut Sample| s.drive_b.status = Some(DriveStatus::Enabled);
    for _ in 0..DRIVE_MISMATCH_TOLERANCE_CYCLES {
        let out = rig.step_full(enabled, &disabled(), Flags::default());
        assert_eq!(out.state, SafetyState::Armed);
    }
    let out = rig.step_full(enabled, &disabled(), Flags::default());
    assert_eq!(primary_kind(&out), Some(CauseKind::DriveStateMismatchB));
    // The ladder resets it when it goes on ignoring the stop.
    let mut resets = 0;
    for _ in 0..=CONFIRM_CYCLES {
        resets += usize::from(rig.step(enabled).ladder.reset_node[Axis::B]);
    }
    assert_eq!(resets, 1);
}

#[test]
fn a_recorder_fault_trips_and_holds_until_it_is_gone() {
    let mut rig = Rig::armed();
    let full = Flags {
        recorder_fault: Some(RecorderFault::DiskFull),
        ..Flags::default()
    };
    let out = rig.step_flags(full);
    assert_eq!(primary_kind(&out), Some(CauseKind::RecorderFault));
    assert!(no_follow(&out));
    assert!(rig.sup.acknowledge(&rig.last).is_err());
    rig.step_flags(Flags::default());
    rig.sup.acknowledge(&rig.last).unwrap();
}

#[test]
fn a_foreign_frame_on_an_own_cob_id_trips_in_its_cycle_and_clears_when_gone() {
    let mut rig = Rig::armed();
    let out = rig.step(|s| s.foreign_cob_id = Some(0x201));
    assert_eq!(primary_kind(&out), Some(CauseKind::ForeignMaster));
    assert!(no_follow(&out));
    assert!(rig.sup.acknowledge(&rig.last).is_err());
    rig.step(|_| {});
    rig.sup.acknowledge(&rig.last).unwrap();
}

#[test]
fn duplicated_tpdos_trip_on_the_third_consecutive_cycle_and_the_count_restarts_without() {
    let mut rig = Rig::armed();
    let dup = |s: &mut Sample| {
        s.pdo_copies.duplicates = 7;
        s.pdo_copies.duplicate_cob_id = Some(0x18A);
    };
    rig.step(dup);
    rig.step(dup);
    rig.step(|_| {}); // a clean cycle: the count restarts
    rig.step(dup);
    rig.step(dup);
    assert!(!rig.sup.is_tripped());
    let out = rig.step(dup);
    assert_eq!(primary_kind(&out), Some(CauseKind::PdoDuplicate));
    assert_eq!(
        out.new_trip.unwrap().cause,
        TripCause::PdoDuplicate {
            cob_id: 0x18A,
            cycles: 3
        }
    );
    assert!(no_follow(&out));
}

#[test]
fn a_double_reception_is_tolerated_a_third_frame_of_one_tpdo_after_one_sync_trips_at_once() {
    let mut rig = Rig::armed();
    let out = rig.step(|s| {
        s.pdo_copies.duplicates = 1;
        s.pdo_copies.most_of_one = super::supervisor::PDO_FRAMES_PER_SYNC_MAX;
        s.pdo_copies.duplicate_cob_id = Some(0x18A);
    });
    assert!(out.new_trip.is_none());
    rig.step(|_| {});
    let out = rig.step(|s| {
        s.pdo_copies.duplicates = 2;
        s.pdo_copies.most_of_one = super::supervisor::PDO_FRAMES_PER_SYNC_MAX + 1;
        s.pdo_copies.duplicate_cob_id = Some(0x18A);
    });
    assert_eq!(primary_kind(&out), Some(CauseKind::PdoDuplicate));
    assert!(no_follow(&out));
}

#[test]
fn late_tpdos_alone_do_not_trip() {
    let mut rig = Rig::armed();
    for _ in 0..10 {
        rig.step(|s| s.pdo_copies.late = 7);
    }
    assert!(!rig.sup.is_tripped());
}

#[test]
fn a_gauge_step_beyond_the_plausibility_bound_trips_in_its_cycle() {
    let mut rig = Rig::armed_plausible();
    // Up to 30 N m and back to 10.5 N m within the bound: no trip.
    rig.step(|s| s.torque_a_nm = Some(15.0));
    rig.step(|s| s.torque_a_nm = Some(30.0));
    rig.step(|s| s.torque_a_nm = Some(10.5));
    assert!(!rig.sup.is_tripped());
    rig.step(|s| s.torque_a_nm = Some(30.0));
    let out = rig.step(|s| s.torque_a_nm = Some(0.0));
    assert_eq!(primary_kind(&out), Some(CauseKind::TorqueStepA));
    assert_eq!(
        out.new_trip.unwrap().cause,
        TripCause::TorqueStep {
            axis: Axis::A,
            from_nm: 30.0,
            to_nm: 0.0,
            max_nm: super::limits::TORQUE_STEP_MAX_NM_DEFAULT,
        }
    );
}

#[test]
fn a_gauge_step_across_a_missing_cycle_is_not_judged() {
    let mut rig = Rig::armed_plausible();
    rig.step(|s| s.torque_b_nm = Some(15.0));
    rig.step(|s| s.torque_b_nm = Some(30.0));
    rig.next_cycle += 1; // one cycle missed by the loop
    let out = rig.step(|s| s.torque_b_nm = Some(0.0));
    assert!(!causes(&out).contains(CauseKind::TorqueStepB));
}

#[test]
fn a_conflicting_tpdo_copy_trips_in_its_cycle() {
    let mut rig = Rig::armed();
    let out = rig.step(|s| {
        s.pdo_copies.duplicates = 1;
        s.pdo_copies.conflicts = 1;
        s.pdo_copies.duplicate_cob_id = Some(0x183);
        s.torque_a_nm = None; // the assembler empties the conflicting TPDO's fields
    });
    assert_eq!(primary_kind(&out), Some(CauseKind::PdoDuplicate));
    assert!(no_follow(&out));
}

#[test]
fn a_bus_fault_trips_in_its_cycle_and_clears_when_gone() {
    let mut rig = Rig::armed();
    for fault in [BusFault::BusOff, BusFault::TxQueueFull, BusFault::PeerGone] {
        let out = rig.step_flags(Flags {
            bus_fault: Some(fault),
            ..Flags::default()
        });
        if out.new_trip.is_some() {
            assert_eq!(primary_kind(&out), Some(CauseKind::BusFault));
            assert!(no_follow(&out));
        }
        assert!(rig.sup.is_tripped());
        assert!(
            rig.sup.acknowledge(&rig.last).is_err(),
            "{fault:?} still present"
        );
    }
    rig.step_flags(Flags::default());
    rig.sup.acknowledge(&rig.last).unwrap();
}
