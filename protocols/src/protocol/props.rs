//! Property tests over random valid parameters, subjects and samples (good, stale, NaN, jumping
//! time): no panic, no NaN in a setpoint, no torque over the peak, no velocity over the bound.

use proptest::prelude::*;

use super::curve::MotorBMode;
use super::cyclic::CyclicFlexionParams;
use super::hold::StaticHoldParams;
use super::idle::IdleParams;
use super::length_setup::LengthSetupParams;
use super::limits::{MAX_VELOCITY_B_DEG_S, TORQUE_LIMIT_A_NM};
use super::ramp::TorqueRampParams;
use super::spec::ProtocolSpec;
use super::subject::SubjectSetup;
use super::{Protocol, StepInput};
use crate::sample::{SAMPLE_PERIOD_S, Sample};
use crate::setpoint::{AxisSetpoint, Setpoint};

/// A tiny deterministic generator for the per-step noise (xorshift64*).
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn value(&mut self, good: f64) -> Option<f64> {
        match self.next() % 8 {
            0 => None,
            1 => Some(f64::NAN),
            2 => Some(f64::INFINITY),
            3 => Some((self.unit() - 0.5) * 2e3),
            _ => Some(good),
        }
    }
}

fn curve() -> impl Strategy<Value = MotorBMode> {
    prop_oneof![
        Just(MotorBMode::Hold {}),
        (-1.0f64..1.0, -1.0f64..1.0).prop_map(|(k0, k1)| MotorBMode::Curve {
            points: vec![
                [-20.0, 0.0],
                [0.0, 20.0 * k0],
                [20.0, 20.0 * k0 + 10.0 * k1]
            ],
        }),
    ]
}

fn spec() -> impl Strategy<Value = ProtocolSpec> {
    prop_oneof![
        (0.1f64..20.0).prop_map(|d| ProtocolSpec::Idle(IdleParams {
            duration_s: Some(d)
        })),
        (0.5f64..10.0, 0.01f64..1.0).prop_map(|(v, tol)| ProtocolSpec::LengthSetup(
            LengthSetupParams {
                velocity_deg_s: v,
                tolerance_deg: tol,
                timeout_s: 20.0,
            }
        )),
        (
            proptest::option::of(-55.0f64..-15.0),
            0.1f64..5.0,
            1u32..4,
            0.0f64..3.0,
            0.5f64..30.0,
            1.0f64..200.0,
            5.0f64..2000.0,
            curve()
        )
            .prop_map(
                |(angle, hold, n, rest, v, a, j, b)| ProtocolSpec::StaticHold(StaticHoldParams {
                    angle_a_deg: angle,
                    hold_s: hold,
                    repetitions: n,
                    rest_s: rest,
                    approach_velocity_deg_s: v,
                    accel_max_deg_s2: a,
                    jerk_max_deg_s3: j,
                    motor_b: b,
                })
            ),
        (
            0.5f64..30.0,
            1.0f64..100.0,
            1u32..4,
            1.0f64..200.0,
            5.0f64..2000.0,
            curve()
        )
            .prop_map(|(v, pct, n, a, j, b)| ProtocolSpec::CyclicFlexion(
                CyclicFlexionParams {
                    velocity_deg_s: v,
                    amplitude_pct: pct,
                    repetitions: n,
                    accel_max_deg_s2: a,
                    jerk_max_deg_s3: j,
                    motor_b: b,
                }
            )),
        (
            0.0f64..3.0,
            0.5f64..80.0,
            0.5f64..80.0,
            0.5f64..80.0,
            curve()
        )
            .prop_map(|(s, r, peak, rel, b)| {
                ProtocolSpec::TorqueRamp(TorqueRampParams {
                    settle_s: s,
                    rate_nm_s: r,
                    peak_nm: peak,
                    release_rate_nm_s: rel,
                    motor_b: b,
                })
            }),
    ]
}

fn subject() -> impl Strategy<Value = SubjectSetup> {
    (-70.0f64..-30.0, 2.0f64..80.0, 0.0f64..20.0, -10.0f64..10.0).prop_map(|(n, rom, ext, b)| {
        SubjectSetup {
            neutral_angle_a_deg: Some(n),
            rom_flexion_angle_a_deg: Some(n + rom),
            rom_extension_angle_a_deg: Some(n - ext),
            length_b_deg: b,
        }
    })
}

/// The bounds a setpoint of `spec` must keep.
fn bounds(spec: &ProtocolSpec) -> (f64, f64) {
    match spec {
        ProtocolSpec::CyclicFlexion(p) => (0.0, p.velocity_deg_s),
        ProtocolSpec::StaticHold(p) => (0.0, p.approach_velocity_deg_s),
        ProtocolSpec::TorqueRamp(p) => (p.peak_nm, 0.0),
        _ => (0.0, 0.0),
    }
}

fn check(sp: &Setpoint, peak_nm: f64, velocity_deg_s: f64) -> Result<(), TestCaseError> {
    let tol = 1e-9;
    match sp.a {
        AxisSetpoint::Torque { torque_nm } => {
            prop_assert!(torque_nm.is_finite(), "{sp:?}");
            prop_assert!(
                torque_nm.abs() <= peak_nm + tol && torque_nm.abs() <= TORQUE_LIMIT_A_NM,
                "{sp:?}"
            );
        }
        AxisSetpoint::Position {
            angle_deg,
            velocity_deg_s: v,
        } => {
            prop_assert!(angle_deg.is_finite() && v.is_finite(), "{sp:?}");
            prop_assert!(
                v.abs() <= velocity_deg_s * (1.0 + tol) + tol,
                "{sp:?} over {velocity_deg_s}"
            );
        }
        AxisSetpoint::Profile { .. } => prop_assert!(false, "A never in PP: {sp:?}"),
        AxisSetpoint::Disabled => {}
    }
    match sp.b {
        AxisSetpoint::Torque { .. } => prop_assert!(false, "B never in CST: {sp:?}"),
        AxisSetpoint::Position {
            angle_deg,
            velocity_deg_s: v,
        }
        | AxisSetpoint::Profile {
            angle_deg,
            velocity_deg_s: v,
        } => {
            prop_assert!(angle_deg.is_finite() && v.is_finite(), "{sp:?}");
            prop_assert!(v.abs() <= MAX_VELOCITY_B_DEG_S * (1.0 + tol), "{sp:?}");
        }
        AxisSetpoint::Disabled => {}
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Samples of every kind (fresh, stale, NaN, inf, wild, time jumping or NaN): the protocol
    /// never panics and every setpoint keeps its bounds.
    #[test]
    fn any_samples_keep_setpoints_bounded(spec in spec(), subject in subject(), seed in 1u64.., steps in 1usize..3000) {
        let Ok(mut p) = spec.build(&subject) else { return Err(TestCaseError::reject("subject")) };
        let (peak, v) = bounds(&spec);
        let mut noise = Noise(seed);
        let (mut a, mut b) = (subject.neutral_angle_a_deg.unwrap_or(0.0), 0.0);
        for cycle in 0..steps as u64 {
            let good_t = cycle as f64 * SAMPLE_PERIOD_S;
            let t_s = match noise.next() % 50 {
                0 => f64::NAN,
                1 => 1e12,
                2 => -5.0,
                _ => good_t,
            };
            let mut s = Sample {
                cycle,
                t_s,
                torque_a_nm: noise.value(0.0),
                angle_a_deg: noise.value(a),
                angle_b_deg: noise.value(b),
                ..Sample::default()
            };
            s.drive_b.position_deg = noise.value(b);
            let input = StepInput { sample: &s, warning: noise.next().is_multiple_of(20), stop_requested: noise.next().is_multiple_of(1000), paused: noise.next().is_multiple_of(3) };
            let sp = p.step(&input);
            check(&sp, peak, v)?;
            if let AxisSetpoint::Position { angle_deg, .. } = sp.a { a = angle_deg; }
            if let AxisSetpoint::Position { angle_deg, .. } | AxisSetpoint::Profile { angle_deg, .. } = sp.b { b = angle_deg; }
            let pr = p.progress();
            prop_assert!(pr.elapsed_s.is_finite() && pr.remaining_s.is_none_or(f64::is_finite), "{pr:?}");
        }
    }

    /// In lock-step, every protocol runs to completion within its bounds; the commanded angle of
    /// A moves no faster than the configured velocity.
    #[test]
    fn lockstep_runs_finish_within_bounds(spec in spec(), subject in subject(), warn_seed in 1u64..) {
        let Ok(mut p) = spec.build(&subject) else { return Err(TestCaseError::reject("subject")) };
        let (peak, v) = bounds(&spec);
        let mut noise = Noise(warn_seed);
        let (mut a, mut b) = (subject.neutral_angle_a_deg.unwrap_or(0.0), 0.0);
        let mut prev_a: Option<f64> = None;
        let mut steps = 0;
        while !p.is_finished() {
            prop_assert!(steps < 200_000, "no end: {:?}", p.progress());
            let mut s = Sample {
                cycle: steps,
                t_s: steps as f64 * SAMPLE_PERIOD_S,
                angle_a_deg: Some(a),
                angle_b_deg: Some(b),
                ..Sample::default()
            };
            s.drive_b.position_deg = Some(b);
            let sp = p.step(&StepInput { sample: &s, warning: noise.next().is_multiple_of(100), stop_requested: false, paused: false });
            check(&sp, peak, v)?;
            if let AxisSetpoint::Position { angle_deg, .. } = sp.a {
                if let Some(prev) = prev_a {
                    let rate = (angle_deg - prev) / SAMPLE_PERIOD_S;
                    prop_assert!(rate.abs() <= v * (1.0 + 1e-6) + 1e-6, "rate {rate} over {v}");
                }
                prev_a = Some(angle_deg);
                a = angle_deg;
            }
            match sp.b {
                AxisSetpoint::Position { angle_deg, .. } => b = angle_deg,
                AxisSetpoint::Profile { angle_deg, velocity_deg_s } => {
                    let max = velocity_deg_s * SAMPLE_PERIOD_S;
                    b += (angle_deg - b).clamp(-max, max);
                }
                _ => {}
            }
            steps += 1;
        }
        prop_assert!(p.progress().remaining_s == Some(0.0) || matches!(spec, ProtocolSpec::Idle(_)), "{:?}", p.progress());
    }
}

/// All-stale and all-NaN samples, step after step: every protocol keeps to safe, finite setpoints
/// and a CSP protocol never starts moving.
#[test]
fn stale_and_nan_samples_are_safe() {
    let subject = super::harness::subject();
    let nan = Sample {
        t_s: f64::NAN,
        torque_a_nm: Some(f64::NAN),
        torque_b_nm: Some(f64::NAN),
        angle_a_deg: Some(f64::NAN),
        angle_b_deg: Some(f64::NAN),
        angle_s_deg: Some(f64::NAN),
        lumbar_deg: Some(f64::NAN),
        ..Sample::default()
    };
    for spec in ProtocolSpec::all_defaults() {
        for base in [Sample::default(), nan] {
            let mut p = spec.build(&subject).unwrap();
            let (peak, v) = bounds(&spec);
            for cycle in 0..2000 {
                let s = Sample { cycle, ..base };
                let sp = p.step(&StepInput {
                    sample: &s,
                    warning: cycle % 7 == 0,
                    stop_requested: false,
                    paused: false,
                });
                check(&sp, peak, v).unwrap();
                if matches!(
                    spec,
                    ProtocolSpec::CyclicFlexion(_) | ProtocolSpec::StaticHold(_)
                ) {
                    assert_eq!(
                        sp.a,
                        AxisSetpoint::Torque { torque_nm: 0.0 },
                        "{}",
                        spec.name()
                    );
                }
            }
            let s = Sample {
                cycle: 2000,
                ..base
            };
            let sp = p.step(&StepInput {
                sample: &s,
                warning: false,
                stop_requested: true,
                paused: false,
            });
            check(&sp, peak, v).unwrap();
            assert!(p.is_finished(), "{}", spec.name());
            assert_eq!(sp.phase, crate::setpoint::Phase::Stop, "{}", spec.name());
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// Cyclic flexion in lock-step with random warnings: the commanded angle stays between neutral
    /// and the amplitude, and its finite-difference acceleration and jerk keep their bounds.
    #[test]
    fn cyclic_trajectory_is_bounded_and_smooth(
        v in 0.5f64..30.0,
        pct in 1.0f64..100.0,
        a_max in 1.0f64..200.0,
        j_max in 5.0f64..2000.0,
        subject in subject(),
        warn_seed in 1u64..,
        warn_every in 20u64..400,
    ) {
        let params = CyclicFlexionParams {
            velocity_deg_s: v,
            amplitude_pct: pct,
            repetitions: 3,
            accel_max_deg_s2: a_max,
            jerk_max_deg_s3: j_max,
            motor_b: MotorBMode::Hold {},
        };
        let mut p = super::cyclic::CyclicFlexion::new(&params, &subject).unwrap();
        let neutral = subject.neutral_angle_a_deg.unwrap();
        let flexion = p.flexion_angle_deg();
        let mut noise = Noise(warn_seed);
        let mut angles: Vec<f64> = Vec::new();
        let mut a = neutral;
        for cycle in 0..200_000u64 {
            if p.is_finished() {
                break;
            }
            let s = Sample { cycle, t_s: cycle as f64 * SAMPLE_PERIOD_S, angle_a_deg: Some(a), ..Sample::default() };
            let warning = noise.next().is_multiple_of(warn_every);
            let sp = p.step(&StepInput { sample: &s, warning, stop_requested: false, paused: false });
            if let AxisSetpoint::Position { angle_deg, .. } = sp.a {
                a = angle_deg;
                angles.push(a);
            }
        }
        prop_assert!(p.is_finished());
        let (lo, hi) = (neutral.min(flexion) - 1e-9, neutral.max(flexion) + 1e-9);
        prop_assert!(angles.iter().all(|x| (lo..=hi).contains(x)), "outside {lo}..{hi}");
        let dt = SAMPLE_PERIOD_S;
        for w in angles.windows(4) {
            let acc = (w[2] - 2.0 * w[1] + w[0]) / (dt * dt);
            let jerk = (w[3] - 3.0 * w[2] + 3.0 * w[1] - w[0]) / (dt * dt * dt);
            prop_assert!(acc.abs() <= a_max * (1.0 + 1e-6) + 1e-6, "acceleration {acc} over {a_max}");
            prop_assert!(jerk.abs() <= j_max * (1.0 + 1e-6) + 1e-3, "jerk {jerk} over {j_max}");
        }
    }
}
