//! What a protocol would command, against the limits in force: [`check_demands`]. A protocol
//! that asks for more than the limits allow is refused before it starts (and, in the UI, as its
//! value is typed) rather than run clamped: the command filter would hold a 25 deg/s cycle to
//! the 20 deg/s limit, and the trial would record another velocity than its file says.

use protocols::protocol::ProtocolSpec;

use crate::limits::Limits;

/// The bounds a protocol's own values are checked against (from [`Limits`], or from the
/// controller's published limits in the UI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DemandBounds {
    /// Axis A's commanded velocity bound, deg/s.
    pub max_velocity_a_deg_s: f64,
    /// Axis B's commanded velocity bound, deg/s.
    pub max_velocity_b_deg_s: f64,
    /// Axis A's torque limit, N m.
    pub torque_limit_a_nm: f64,
}

impl From<&Limits> for DemandBounds {
    fn from(l: &Limits) -> Self {
        DemandBounds {
            max_velocity_a_deg_s: l.axis_a.max_velocity_deg_s,
            max_velocity_b_deg_s: l.axis_b.max_velocity_deg_s,
            torque_limit_a_nm: l.axis_a.torque_limit_nm,
        }
    }
}

/// Which bound a protocol value exceeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DemandKind {
    /// A velocity of axis A above its bound.
    VelocityA,
    /// A velocity of axis B above its bound.
    VelocityB,
    /// A torque of axis A at or above its limit.
    TorqueA,
}

impl DemandKind {
    /// The bound in the Limits screen's words, with its unit.
    fn words(self) -> (&'static str, &'static str) {
        match self {
            Self::VelocityA => ("max velocity A", "deg/s"),
            Self::VelocityB => ("max velocity B", "deg/s"),
            Self::TorqueA => ("torque limit A", "N m"),
        }
    }
}

/// A protocol value beyond the limits in force.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "`{key}` = {value}: beyond the {} of {limit} {}; lower it, or change the limit on the Limits screen",
    .kind.words().0,
    .kind.words().1
)]
pub struct BeyondLimits {
    /// The protocol's key (as in its file and the protocol form).
    pub key: &'static str,
    /// The protocol's value.
    pub value: f64,
    /// The bound it exceeds.
    pub limit: f64,
    /// Which bound.
    pub kind: DemandKind,
}

/// Check what `spec` would command against `bounds`: every velocity at most its axis' bound, a
/// torque ramp's peak below the torque limit (a peak at the limit would trip the ramp).
pub fn check_demands(spec: &ProtocolSpec, bounds: &DemandBounds) -> Result<(), BeyondLimits> {
    // A NaN value or bound is refused, never passed.
    let over = |key, value: f64, limit: f64, kind| {
        if value.is_nan() || limit.is_nan() || value > limit {
            Err(BeyondLimits {
                key,
                value,
                limit,
                kind,
            })
        } else {
            Ok(())
        }
    };
    match spec {
        ProtocolSpec::Idle(_) => Ok(()),
        ProtocolSpec::LengthSetup(p) => over(
            "length_setup.velocity_deg_s",
            p.velocity_deg_s,
            bounds.max_velocity_b_deg_s,
            DemandKind::VelocityB,
        ),
        ProtocolSpec::StaticHold(p) => over(
            "static_hold.approach_velocity_deg_s",
            p.approach_velocity_deg_s,
            bounds.max_velocity_a_deg_s,
            DemandKind::VelocityA,
        ),
        ProtocolSpec::CyclicFlexion(p) => over(
            "cyclic_flexion.velocity_deg_s",
            p.velocity_deg_s,
            bounds.max_velocity_a_deg_s,
            DemandKind::VelocityA,
        ),
        ProtocolSpec::TorqueRamp(p) => {
            let limit = bounds.torque_limit_a_nm;
            if p.peak_nm.is_nan() || limit.is_nan() || p.peak_nm >= limit {
                Err(BeyondLimits {
                    key: "torque_ramp.peak_nm",
                    value: p.peak_nm,
                    limit: bounds.torque_limit_a_nm,
                    kind: DemandKind::TorqueA,
                })
            } else {
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocols::protocol::CyclicFlexionParams;

    #[test]
    fn the_paper_defaults_fit_the_default_limits() {
        let bounds = DemandBounds::from(&Limits::default());
        for spec in ProtocolSpec::all_defaults() {
            assert_eq!(check_demands(&spec, &bounds), Ok(()), "{}", spec.name());
        }
    }

    #[test]
    fn a_velocity_above_the_limit_is_refused_with_the_key_and_the_bound() {
        let bounds = DemandBounds::from(&Limits::default());
        let spec = ProtocolSpec::CyclicFlexion(CyclicFlexionParams {
            velocity_deg_s: 25.0,
            ..Default::default()
        });
        let e = check_demands(&spec, &bounds).unwrap_err();
        assert_eq!(e.kind, DemandKind::VelocityA);
        assert_eq!(
            e.to_string(),
            "`cyclic_flexion.velocity_deg_s` = 25: beyond the max velocity A of 20 deg/s; lower \
             it, or change the limit on the Limits screen"
        );
        let at_limit = ProtocolSpec::CyclicFlexion(CyclicFlexionParams {
            velocity_deg_s: bounds.max_velocity_a_deg_s,
            ..Default::default()
        });
        assert_eq!(check_demands(&at_limit, &bounds), Ok(()));
    }

    #[test]
    fn an_unknown_bound_refuses_rather_than_passes() {
        let bounds = DemandBounds {
            max_velocity_a_deg_s: f64::NAN,
            ..DemandBounds::from(&Limits::default())
        };
        let spec = ProtocolSpec::CyclicFlexion(CyclicFlexionParams::default());
        assert!(check_demands(&spec, &bounds).is_err());
    }

    #[test]
    fn a_ramp_to_the_torque_limit_is_refused() {
        let limits = Limits::default();
        let bounds = DemandBounds::from(&limits);
        let ProtocolSpec::TorqueRamp(mut p) = ProtocolSpec::all_defaults()[4].clone() else {
            panic!("the fifth default is the torque ramp");
        };
        p.peak_nm = limits.axis_a.torque_limit_nm;
        let e = check_demands(&ProtocolSpec::TorqueRamp(p), &bounds).unwrap_err();
        assert_eq!(e.kind, DemandKind::TorqueA);
        assert_eq!(e.key, "torque_ramp.peak_nm");
    }
}
