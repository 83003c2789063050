use super::*;

fn hold_b(p: &Plant) -> DriveCommand {
    DriveCommand {
        mode: DriveMode::Position {
            angle_deg: p.outputs().angle_b_deg,
        },
        max_torque_nm: 80.0,
    }
}

fn torque_a(t: f64) -> DriveCommand {
    DriveCommand {
        mode: DriveMode::Torque { torque_nm: t },
        max_torque_nm: 80.0,
    }
}

/// Settle 0.5 s, then a short ramp, at sub-step `h`.
fn short_trial(h: f64) -> PlantOutputs {
    let mut p = PlantParams::default();
    p.integrator.max_substep_s = h;
    let mut plant = Plant::new(p).expect("default plant");
    let b = hold_b(&plant);
    for i in 0..100 {
        let t = i as f64 * 0.02;
        let tq = if t > 0.5 { 10.0 * (t - 0.5) } else { 0.0 };
        plant.step(&DriveCommands { a: torque_a(tq), b }, 0.02);
    }
    *plant.outputs()
}

#[test]
fn initial_condition_is_the_neutral_posture() {
    let plant = Plant::new(PlantParams::default()).expect("default plant");
    let o = plant.outputs();
    assert!((o.lumbar_angle_deg - (-25.6)).abs() < 1e-9);
    assert!((o.l45_angle_deg - (-7.0)).abs() < 1e-9);
    assert!((o.angle_a_deg - (-50.0)).abs() < 1e-9);
    assert!((o.angle_as_deg - 10.0).abs() < 1e-9);
    assert!(
        o.l45_torque_ivd_nm.abs() < 1e-9,
        "IVD torque zero in neutral"
    );
    for g in o.l45_ligaments {
        assert!(
            g.force_n.abs() < 1e-9 && g.strain.abs() < 1e-9,
            "ligaments just slack: {g:?}"
        );
    }
    for d in plant.facet_distances_m() {
        assert!((d - 2e-3).abs() < 1e-12, "facets just slack");
    }
}

/// Both drives hold their position for 2 s with the given stimulation from 0.5 s on.
fn hold_with(muscles: Option<(MuscleSet, f64)>) -> (PlantOutputs, Plant) {
    let mut plant = Plant::new(PlantParams::default()).expect("default plant");
    let hold = |p: &Plant| DriveCommands {
        a: DriveCommand {
            mode: DriveMode::Position {
                angle_deg: p.outputs().angle_a_deg,
            },
            max_torque_nm: 80.0,
        },
        b: hold_b(p),
    };
    let cmd = hold(&plant);
    for i in 0..100 {
        if i == 25
            && let Some((set, u)) = muscles
        {
            plant.set_stimulation(set, u);
        }
        plant.step(&cmd, 0.02);
    }
    (*plant.outputs(), plant)
}

/// The stimulation input: active extensors pull the lumbar spine into lordosis and push the
/// held machine (M_A rises, the MTU share of the L4/5 torque resists flexion more); active
/// ventral muscles do the opposite.
#[test]
fn stimulation_of_the_dorsal_or_ventral_muscles() {
    let (rest, _) = hold_with(None);
    let (dorsal, plant) = hold_with(Some((MuscleSet::Dorsal, 0.3)));
    let (ventral, _) = hold_with(Some((MuscleSet::Ventral, 0.3)));
    assert!(rest.torque_a_nm.abs() < 3.0, "rest {}", rest.torque_a_nm);
    assert!(dorsal.torque_a_nm > 10.0, "dorsal {}", dorsal.torque_a_nm);
    assert!(dorsal.l45_torque_mtu_nm > rest.l45_torque_mtu_nm + 10.0);
    assert!(
        dorsal.lumbar_angle_deg < rest.lumbar_angle_deg - 1.0,
        "more lordosis"
    );
    assert!(ventral.l45_torque_mtu_nm < rest.l45_torque_mtu_nm - 1.0);
    assert_eq!(plant.stimulation(MuscleSet::Dorsal), 0.3);
    assert_eq!(plant.stimulation(MuscleSet::Ventral), 0.02, "untouched");
    assert!(plant.active_state(MuscleSet::Dorsal) > 0.5);
    assert!(plant.active_state(MuscleSet::Ventral) < 0.05);
}

#[test]
fn deterministic_to_the_bit() {
    let a = short_trial(2.5e-4);
    let b = short_trial(2.5e-4);
    assert_eq!(a.lumbar_angle_deg.to_bits(), b.lumbar_angle_deg.to_bits());
    assert_eq!(a.l45_torque_nm.to_bits(), b.l45_torque_nm.to_bits());
    assert_eq!(a.torque_a_nm.to_bits(), b.torque_a_nm.to_bits());
}

#[test]
fn integrator_converges_with_smaller_substeps() {
    let coarse = short_trial(2.5e-4);
    let fine = short_trial(1.25e-4);
    assert!(
        (coarse.lumbar_angle_deg - fine.lumbar_angle_deg).abs() < 0.05,
        "{coarse:?} vs {fine:?}"
    );
    assert!((coarse.angle_as_deg - fine.angle_as_deg).abs() < 0.05);
    assert!((coarse.l45_ivd_compression_n - fine.l45_ivd_compression_n).abs() < 2.0);
}

#[test]
fn torque_mode_saturates_at_the_limit() {
    let mut plant = Plant::new(PlantParams::default()).expect("default plant");
    let b = hold_b(&plant);
    let a = DriveCommand {
        mode: DriveMode::Torque { torque_nm: 500.0 },
        max_torque_nm: 20.0,
    };
    let o = *plant.step(&DriveCommands { a, b }, 0.02);
    assert_eq!(o.motor_torque_a_nm, 20.0);
    let a = DriveCommand {
        mode: DriveMode::Torque {
            torque_nm: f64::NAN,
        },
        max_torque_nm: 20.0,
    };
    let o = *plant.step(&DriveCommands { a, b }, 0.02);
    assert_eq!(
        o.motor_torque_a_nm, 0.0,
        "a non-finite target gives no torque"
    );
    let a = DriveCommand {
        mode: DriveMode::Torque { torque_nm: 10.0 },
        max_torque_nm: f64::NAN,
    };
    let o = *plant.step(&DriveCommands { a, b }, 0.02);
    assert_eq!(
        o.motor_torque_a_nm, 0.0,
        "a non-finite limit gives no torque"
    );
    let a = DriveCommand {
        mode: DriveMode::Position {
            angle_deg: f64::INFINITY,
        },
        max_torque_nm: 80.0,
    };
    let o = *plant.step(&DriveCommands { a, b }, 0.02);
    assert!(o.motor_torque_a_nm.is_finite() && o.lumbar_angle_deg.is_finite());
}

#[test]
fn free_drives_give_no_torque() {
    let mut plant = Plant::new(PlantParams::default()).expect("default plant");
    let free = DriveCommands {
        a: DriveCommand::FREE,
        b: DriveCommand::FREE,
    };
    for _ in 0..10 {
        let o = plant.step(&free, 0.02);
        assert_eq!(o.motor_torque_a_nm, 0.0);
        assert_eq!(o.motor_torque_b_nm, 0.0);
    }
}

/// Idle (drive A at zero torque, B holding): the investigator's hands move the table tens
/// of degrees both ways, the gauge on the shaft does not see their push, and hands off the
/// subject takes the table back towards where it rests.
#[test]
fn the_investigators_hands_move_the_table_in_idle() {
    let mut plant = Plant::new(PlantParams::default()).expect("default plant");
    let start = plant.settle(2.0).angle_a_deg;
    let idle = DriveCommands {
        a: DriveCommand {
            mode: DriveMode::Torque { torque_nm: 0.0 },
            max_torque_nm: 80.0,
        },
        b: hold_b(&plant),
    };
    // The gauge, on the motor shaft, reads only the drive's own inertia torque.
    let run = |plant: &mut Plant, hand: Hand, s: f64| {
        plant.set_hand(hand);
        for _ in 0..(s / 0.02) as usize {
            plant.step(&idle, 0.02);
        }
        (
            plant.outputs().angle_a_deg,
            plant.outputs().torque_a_nm.abs(),
        )
    };
    let (flexed, gauge) = run(
        &mut plant,
        Hand::Guide {
            angle_a_deg: start + 45.0,
        },
        6.0,
    );
    assert!(
        flexed - start > 20.0,
        "flexed only to {flexed} from {start}"
    );
    assert!(gauge < 0.2, "the gauge saw the hands at rest: {gauge} N m");
    let (extended, _) = run(
        &mut plant,
        Hand::Guide {
            angle_a_deg: start - 20.0,
        },
        6.0,
    );
    assert!(
        start - extended > 5.0,
        "extended only to {extended} from {start}"
    );
    let (pushed, _) = run(&mut plant, Hand::Torque { torque_nm: 15.0 }, 6.0);
    assert!(pushed - start > 10.0, "15 N m pushed only to {pushed}");
    let (released, _) = run(&mut plant, Hand::Off, 6.0);
    assert!(
        (released - start).abs() < (pushed - start).abs() / 2.0,
        "released at {released}, rest {start}, pushed {pushed}"
    );
    assert_eq!(
        Hand::Torque { torque_nm: 1e9 }.torque_nm(0.0, 0.0, 0.0, 0.0),
        HAND_MAX_TORQUE_NM
    );
    assert_eq!(
        Hand::Torque {
            torque_nm: f64::NAN
        }
        .torque_nm(0.0, 0.0, 0.0, 0.0),
        0.0
    );
}

#[test]
fn position_mode_moves_to_and_holds_the_target() {
    let mut plant = Plant::new(PlantParams::default()).expect("default plant");
    let b = hold_b(&plant);
    let a = DriveCommand {
        mode: DriveMode::Position { angle_deg: -45.0 },
        max_torque_nm: 80.0,
    };
    for _ in 0..150 {
        plant.step(&DriveCommands { a, b }, 0.02);
    }
    let o = plant.outputs();
    assert!((o.angle_a_deg - (-45.0)).abs() < 0.2, "{o:?}");
    assert!(
        o.torque_a_nm > 0.5,
        "holding a flexed posture needs torque: {o:?}"
    );
}

#[test]
fn velocity_mode_tracks_the_target() {
    let mut plant = Plant::new(PlantParams::default()).expect("default plant");
    let b = hold_b(&plant);
    let a = DriveCommand {
        mode: DriveMode::Velocity {
            velocity_deg_s: 5.0,
        },
        max_torque_nm: 80.0,
    };
    for _ in 0..50 {
        plant.step(&DriveCommands { a, b }, 0.02);
    }
    let o = plant.outputs();
    assert!((o.velocity_a_deg_s - 5.0).abs() < 0.5, "{o:?}");
}

#[test]
fn cyclic_flexion_at_10_deg_s_is_stable_and_reversible() {
    let mut plant = Plant::new(PlantParams::default()).expect("default plant");
    let b = hold_b(&plant);
    let speed = |v: f64| DriveCommand {
        mode: DriveMode::Velocity { velocity_deg_s: v },
        max_torque_nm: 80.0,
    };
    let phi0 = plant.outputs().lumbar_angle_deg;
    let mut max_phi = f64::NEG_INFINITY;
    let mut max_torque: f64 = 0.0;
    for i in 0..400 {
        let v = if i < 200 { 10.0 } else { -10.0 };
        let o = *plant.step(&DriveCommands { a: speed(v), b }, 0.02);
        assert!(
            o.lumbar_angle_deg.is_finite() && o.torque_a_nm.is_finite(),
            "{o:?}"
        );
        max_phi = max_phi.max(o.lumbar_angle_deg);
        max_torque = max_torque.max(o.torque_a_nm.abs());
    }
    let o = plant.outputs();
    assert!(
        max_phi - phi0 > 10.0,
        "40 deg of lever flex the lumbar spine: {max_phi}"
    );
    assert!(
        max_torque < 80.0,
        "torque stays under the limit: {max_torque}"
    );
    assert!(
        (o.angle_a_deg - (-50.0)).abs() < 1.0,
        "back at the start: {o:?}"
    );
    assert!(
        (o.lumbar_angle_deg - phi0).abs() < 3.0,
        "lumbar angle returns: {o:?}"
    );
}

#[test]
fn extension_torque_extends_through_the_belt() {
    let mut plant = Plant::new(PlantParams::default()).expect("default plant");
    let b = hold_b(&plant);
    let phi0 = plant.outputs().lumbar_angle_deg;
    for _ in 0..150 {
        plant.step(
            &DriveCommands {
                a: torque_a(-10.0),
                b,
            },
            0.02,
        );
    }
    let o = plant.outputs();
    assert!(
        o.lumbar_angle_deg.is_finite() && o.lumbar_angle_deg < phi0 - 1.0,
        "{o:?}"
    );
    assert!(o.l45_torque_nm < 0.0, "extension is resisted: {o:?}");
}

#[test]
fn full_machine_torque_is_stable_for_every_subject() {
    for name in crate::physics::SUBJECTS {
        let mut plant = Plant::new(PlantParams::subject(name).expect("known")).expect("builds");
        let b = hold_b(&plant);
        let mut worst: f64 = 0.0;
        for i in 0..250 {
            let tq = (20.0 * i as f64 * 0.02).min(80.0);
            let o = *plant.step(&DriveCommands { a: torque_a(tq), b }, 0.02);
            assert!(o.lumbar_angle_deg.is_finite(), "{name}: {o:?}");
            worst = worst.max(o.l45_ivd_compression_n);
        }
        let o = plant.outputs();
        assert!(
            o.lumbar_angle_deg < 20.0 && worst < 5000.0,
            "{name}: {o:?} compression {worst}"
        );
        // Abuse: full extension torque as a step. Nothing limits extension like bone would
        // (the model is the paper's flexion model), but it must stay finite.
        let mut plant = Plant::new(PlantParams::subject(name).expect("known")).expect("builds");
        for _ in 0..150 {
            let o = *plant.step(
                &DriveCommands {
                    a: torque_a(-80.0),
                    b,
                },
                0.02,
            );
            assert!(
                o.lumbar_angle_deg.is_finite() && o.angle_a_deg.is_finite(),
                "{name}: {o:?}"
            );
        }
    }
}

#[test]
fn every_subject_settles_without_blowing_up() {
    for name in crate::physics::SUBJECTS {
        let p = PlantParams::subject(name).expect("known subject");
        let mut plant = Plant::new(p).expect("subject builds");
        let b = hold_b(&plant);
        for _ in 0..50 {
            plant.step(
                &DriveCommands {
                    a: torque_a(0.0),
                    b,
                },
                0.02,
            );
        }
        let o = plant.outputs();
        assert!(
            o.lumbar_angle_deg.is_finite() && (-30.0..-20.0).contains(&o.lumbar_angle_deg),
            "{name}: {o:?}"
        );
    }
}

/// Driven hard into extension (-60 N m on axis A, the subject on the table), the lever comes
/// to rest on the lower end stop's buffer, a few degrees into it, instead of swinging on;
/// inside the range the stops do nothing.
#[test]
fn axis_a_comes_to_rest_on_its_end_stop() {
    let p = PlantParams::default();
    let [lo, _] = p.machine.end_stop_a_deg;
    let mut plant = Plant::new(p).expect("default plant");
    assert_eq!(plant.end_stop_torque_a(), 0.0, "inside the range");
    let b = hold_b(&plant);
    let mut lowest = f64::INFINITY;
    for _ in 0..200 {
        let o = plant.step(
            &DriveCommands {
                a: torque_a(-60.0),
                b,
            },
            0.02,
        );
        lowest = lowest.min(o.angle_a_deg);
    }
    let o = plant.outputs();
    assert!(
        lowest < lo,
        "the lever reached the stop: lowest {lowest} deg"
    );
    assert!(
        lowest > lo - 5.0,
        "the buffer holds it: lowest {lowest} deg"
    );
    assert!(o.velocity_a_deg_s.abs() < 1.0, "at rest: {o:?}");
    // At rest the buffer carries (part of, with the subject) the drive's torque.
    let held = plant.end_stop_torque_a();
    assert!(
        held > 0.0 && held <= 60.0 + 1e-6,
        "the buffer pushes back: {held} N m"
    );
}

#[test]
fn bad_periods_are_ignored() {
    let mut plant = Plant::new(PlantParams::default()).expect("default plant");
    let free = DriveCommands {
        a: DriveCommand::FREE,
        b: DriveCommand::FREE,
    };
    let t0 = plant.time_s();
    plant.step(&free, f64::NAN);
    plant.step(&free, -1.0);
    assert_eq!(plant.time_s(), t0);
}

/// The rehearsal's submaximal contraction (sect. 2.2) against the held machine: a clear torque,
/// well below the stimulation's saturation and the 80 N m limit.
#[test]
fn the_submaximal_effort_pushes_the_held_machine_below_saturation() {
    let (sub, _) = hold_with(Some((
        MuscleSet::Dorsal,
        crate::nodes::machine::SUBMAXIMAL_EFFORT_U,
    )));
    let (full, _) = hold_with(Some((MuscleSet::Dorsal, 1.0)));
    assert!(
        (12.0..40.0).contains(&sub.torque_a_nm),
        "submaximal {}",
        sub.torque_a_nm
    );
    assert!(
        sub.torque_a_nm < 0.9 * full.torque_a_nm,
        "submaximal {} vs full {}",
        sub.torque_a_nm,
        full.torque_a_nm
    );
}
