//! The *command filter* (DESIGN.md layer 2): what a proposed setpoint becomes before it may
//! leave the controller. Pure functions of the setpoint, the limits and this cycle's
//! measurements; nothing here can produce a target beyond the limits.

use protocols::AxisSetpoint;
use protocols::sample::SAMPLE_PERIOD_S;

use super::cause::SetpointFault;
use super::limits::AxisLimits;

/// What the supervisor lets one drive do this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum DriveCommand {
    /// Follow this (filtered) setpoint. Never `AxisSetpoint::Disabled`: that is [`Self::Disable`].
    Follow(AxisSetpoint),
    /// Quick stop (CiA 402 controlword "quick stop"): brake and remove torque.
    QuickStop,
    /// Power stage off (switch on disabled; a fault is reset on the way): no torque at all.
    #[default]
    Disable,
}

impl DriveCommand {
    /// Whether this command lets the drive produce torque on its own target.
    pub fn is_follow(&self) -> bool {
        matches!(self, DriveCommand::Follow(_))
    }
}

/// What the filter knows about one axis this cycle.
#[derive(Debug, Clone, Copy)]
pub struct AxisContext<'a> {
    /// The axis' limits.
    pub limits: &'a AxisLimits,
    /// Position targets are kept in [min, max], deg (machine range, narrowed to the ROM).
    pub allowed_deg: (f64, f64),
    /// Warning band threshold, N m (|torque| at or above it is in the band).
    pub warning_nm: f64,
    /// This cycle's strain-gauge torque, N m (`None`: stale or non-finite).
    pub measured_torque_nm: Option<f64>,
    /// Where the position step is measured from: the previous position target, else the
    /// measured position, deg.
    pub reference_deg: Option<f64>,
}

/// `v` limited to [lo, hi]; never panics (unlike `f64::clamp`), `hi` wins if `lo > hi`.
pub fn clamp(v: f64, lo: f64, hi: f64) -> f64 {
    v.max(lo).min(hi)
}

/// The largest position change a target may make in one cycle, deg.
pub fn max_step_deg(limits: &AxisLimits) -> f64 {
    limits.max_velocity_deg_s * SAMPLE_PERIOD_S
}

/// Filter one axis' proposed setpoint.
///
/// - `Disabled` becomes [`DriveCommand::Disable`].
/// - Torque: clamped to ± the limit; in the warning band |target| may not exceed the measured
///   |torque| (hold or reverse, never push on); without a fresh measurement |target| is kept
///   below the warning threshold.
/// - Position (CSP): the target is clamped to the allowed interval, then moved from the
///   reference by at most `max_velocity × period`; the feed-forward velocity is clamped to
///   ± max velocity. If the reference lies outside the allowed interval, the output lies
///   between the reference and the interval (never further out).
/// - Profile (PP): the target is clamped to the allowed interval, |velocity| to max velocity.
///
/// A NaN or infinite input, or a position target with no reference, is refused.
pub fn filter_axis(
    proposed: &AxisSetpoint,
    ctx: &AxisContext<'_>,
) -> Result<DriveCommand, SetpointFault> {
    let l = ctx.limits;
    let (lo, hi) = ctx.allowed_deg;
    match *proposed {
        AxisSetpoint::Disabled => Ok(DriveCommand::Disable),
        AxisSetpoint::Torque { torque_nm } => {
            if !torque_nm.is_finite() {
                return Err(SetpointFault::NotFinite);
            }
            let cap_nm = match ctx.measured_torque_nm {
                Some(m) if m.abs() >= ctx.warning_nm => m.abs().min(l.torque_limit_nm),
                Some(_) => l.torque_limit_nm,
                None => ctx.warning_nm.min(l.torque_limit_nm),
            };
            let torque_nm = clamp(torque_nm, -cap_nm, cap_nm);
            Ok(DriveCommand::Follow(AxisSetpoint::Torque { torque_nm }))
        }
        AxisSetpoint::Position {
            angle_deg,
            velocity_deg_s,
        } => {
            if !angle_deg.is_finite() || !velocity_deg_s.is_finite() {
                return Err(SetpointFault::NotFinite);
            }
            let reference = ctx
                .reference_deg
                .ok_or(SetpointFault::NoPositionReference)?;
            let target = clamp(angle_deg, lo, hi);
            let step = max_step_deg(l);
            let angle_deg = reference + clamp(target - reference, -step, step);
            let vmax = l.max_velocity_deg_s;
            let velocity_deg_s = clamp(velocity_deg_s, -vmax, vmax);
            Ok(DriveCommand::Follow(AxisSetpoint::Position {
                angle_deg,
                velocity_deg_s,
            }))
        }
        AxisSetpoint::Profile {
            angle_deg,
            velocity_deg_s,
        } => {
            if !angle_deg.is_finite() || !velocity_deg_s.is_finite() {
                return Err(SetpointFault::NotFinite);
            }
            let angle_deg = clamp(angle_deg, lo, hi);
            let velocity_deg_s = velocity_deg_s.abs().min(l.max_velocity_deg_s);
            Ok(DriveCommand::Follow(AxisSetpoint::Profile {
                angle_deg,
                velocity_deg_s,
            }))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::limits::Limits;

    fn ctx(l: &AxisLimits, measured: Option<f64>, reference: Option<f64>) -> AxisContext<'_> {
        AxisContext {
            limits: l,
            allowed_deg: (l.angle_min_deg, l.angle_max_deg),
            warning_nm: 0.9 * l.torque_limit_nm,
            measured_torque_nm: measured,
            reference_deg: reference,
        }
    }

    fn torque(cmd: DriveCommand) -> f64 {
        match cmd {
            DriveCommand::Follow(AxisSetpoint::Torque { torque_nm }) => torque_nm,
            other => panic!("not a torque follow: {other:?}"),
        }
    }

    fn angle(cmd: DriveCommand) -> f64 {
        match cmd {
            DriveCommand::Follow(
                AxisSetpoint::Position { angle_deg, .. } | AxisSetpoint::Profile { angle_deg, .. },
            ) => angle_deg,
            other => panic!("not a position follow: {other:?}"),
        }
    }

    #[test]
    fn torque_clamped_to_the_limit() {
        let l = Limits::default().axis_a;
        let c = ctx(&l, Some(0.0), None);
        let t = |nm| torque(filter_axis(&AxisSetpoint::Torque { torque_nm: nm }, &c).unwrap());
        assert_eq!(t(500.0), 80.0);
        assert_eq!(t(-500.0), -80.0);
        assert_eq!(t(30.0), 30.0);
        assert_eq!(t(f64::MAX), 80.0);
    }

    #[test]
    fn warning_band_does_not_let_torque_grow() {
        let l = Limits::default().axis_a;
        // Measured 75 N m: in the band (>= 72). Asking for more is held at 75; less passes.
        let c = ctx(&l, Some(75.0), None);
        let t = |nm| torque(filter_axis(&AxisSetpoint::Torque { torque_nm: nm }, &c).unwrap());
        assert_eq!(t(79.0), 75.0);
        assert_eq!(t(60.0), 60.0);
        assert_eq!(t(-79.0), -75.0);
        // Below the band the full limit applies.
        let c = ctx(&l, Some(71.0), None);
        assert_eq!(
            torque(filter_axis(&AxisSetpoint::Torque { torque_nm: 79.0 }, &c).unwrap()),
            79.0
        );
        // Without a measurement: no more than the warning threshold.
        let c = ctx(&l, None, None);
        assert_eq!(
            torque(filter_axis(&AxisSetpoint::Torque { torque_nm: 79.0 }, &c).unwrap()),
            72.0
        );
    }

    #[test]
    fn position_clamped_to_range_and_step() {
        let l = Limits::default().axis_a; // 20 deg/s: 0.4 deg per cycle; range -120..0
        let c = ctx(&l, Some(0.0), Some(-50.0));
        let p = |deg| {
            angle(
                filter_axis(
                    &AxisSetpoint::Position {
                        angle_deg: deg,
                        velocity_deg_s: 0.0,
                    },
                    &c,
                )
                .unwrap(),
            )
        };
        assert!((p(-40.0) - (-49.6)).abs() < 1e-9);
        assert!((p(-60.0) - (-50.4)).abs() < 1e-9);
        assert_eq!(p(-50.1), -50.1);
        let c = ctx(&l, Some(0.0), Some(-0.1));
        let p = |deg| {
            angle(
                filter_axis(
                    &AxisSetpoint::Position {
                        angle_deg: deg,
                        velocity_deg_s: 99.0,
                    },
                    &c,
                )
                .unwrap(),
            )
        };
        assert_eq!(p(30.0), 0.0);
    }

    #[test]
    fn position_outside_the_interval_moves_back_not_out() {
        let l = Limits::default().axis_a;
        let c = AxisContext {
            allowed_deg: (-70.0, -20.0),
            ..ctx(&l, Some(0.0), Some(-18.0))
        };
        let out = angle(
            filter_axis(
                &AxisSetpoint::Position {
                    angle_deg: 0.0,
                    velocity_deg_s: 0.0,
                },
                &c,
            )
            .unwrap(),
        );
        assert!((out - (-18.4)).abs() < 1e-9, "{out}");
    }

    #[test]
    fn profile_clamped() {
        let l = Limits::default().axis_b;
        let c = ctx(&l, Some(0.0), None);
        let cmd = filter_axis(
            &AxisSetpoint::Profile {
                angle_deg: 200.0,
                velocity_deg_s: -50.0,
            },
            &c,
        )
        .unwrap();
        assert_eq!(
            cmd,
            DriveCommand::Follow(AxisSetpoint::Profile {
                angle_deg: l.angle_max_deg,
                velocity_deg_s: 10.0
            })
        );
    }

    #[test]
    fn non_finite_refused_and_disabled_disables() {
        let l = Limits::default().axis_a;
        let c = ctx(&l, Some(0.0), Some(-50.0));
        for sp in [
            AxisSetpoint::Torque {
                torque_nm: f64::NAN,
            },
            AxisSetpoint::Torque {
                torque_nm: f64::INFINITY,
            },
            AxisSetpoint::Position {
                angle_deg: f64::NAN,
                velocity_deg_s: 0.0,
            },
            AxisSetpoint::Position {
                angle_deg: 0.0,
                velocity_deg_s: f64::NEG_INFINITY,
            },
            AxisSetpoint::Profile {
                angle_deg: f64::NAN,
                velocity_deg_s: 1.0,
            },
        ] {
            assert_eq!(
                filter_axis(&sp, &c),
                Err(SetpointFault::NotFinite),
                "{sp:?}"
            );
        }
        assert_eq!(
            filter_axis(&AxisSetpoint::Disabled, &c),
            Ok(DriveCommand::Disable)
        );
        let c = ctx(&l, Some(0.0), None);
        assert_eq!(
            filter_axis(
                &AxisSetpoint::Position {
                    angle_deg: -50.0,
                    velocity_deg_s: 0.0
                },
                &c
            ),
            Err(SetpointFault::NoPositionReference)
        );
    }
}
