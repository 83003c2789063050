//! Inverse statics of eq. (1) (sect. 2.3.3): the joint torque `M_L4/5` from the machine torque
//! `M_A`, the machine geometry given by the angle sensors, and the L4/5 joint centre.
//!
//! The machine in the table plane, axis A at the origin: lever A-B at the absolute angle `phi_A`,
//! lever B-S at `phi_B` relative to A-B, the mobile table at `phi_S` relative to B-S; the roll K is
//! a fixed point of the mobile table (given in the table frame, origin S). S is a frictionless
//! hinge and the subject is in static equilibrium, so the force `F` on the subject acts at K along
//! the line K-S, and the machine's statics about A give its size: `M_A = ((K - A) × F)_z`. Then
//! `M_L4/5 = (l_L4/5,F × F)_z` with `l_L4/5,F = K - L4/5` (eq. 1). With L4/5 on axis A,
//! `M_L4/5 = M_A`.

use serde::Deserialize;

/// The machine's fixed dimensions (a TOML file: `ab_m`, `bs_m`, `k_in_table_m = [x, y]`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MachineGeometry {
    /// Length A-B, m.
    pub ab_m: f64,
    /// Length B-S, m.
    pub bs_m: f64,
    /// The roll K in the table frame (origin S, rotated with the table), m; `|K - S|` is 18 cm on
    /// the paper's machine (appendix).
    pub k_in_table_m: [f64; 2],
}

/// Why eq. (1) has no value for a sample.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StaticsError {
    /// An input is NaN or infinite.
    #[error("non-finite torque, angle or joint position")]
    NonFinite,
    /// K coincides with S: the force direction K-S is undefined.
    #[error("K coincides with S")]
    KOnS,
    /// The line K-S passes through A: `M_A` cannot be carried by a force along it.
    #[error("the line K-S passes through axis A (lever arm {lever_m} m)")]
    NoLeverArm {
        /// `((K - A) × u_KS)_z`, m.
        lever_m: f64,
    },
}

/// Smallest lever arm of F about A, m, below which the force is not determined.
pub const MIN_LEVER_M: f64 = 1e-4;

fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

fn unit(angle_rad: f64) -> [f64; 2] {
    [angle_rad.cos(), angle_rad.sin()]
}

impl MachineGeometry {
    /// Positions of S and K (m, A at the origin) for the sensor angles (deg).
    pub fn s_and_k_m(
        &self,
        phi_a_deg: f64,
        phi_b_deg: f64,
        phi_s_deg: f64,
    ) -> ([f64; 2], [f64; 2]) {
        let t0 = phi_a_deg.to_radians();
        let t1 = t0 + phi_b_deg.to_radians();
        let t2 = t1 + phi_s_deg.to_radians();
        let (ab, bs) = (unit(t0), unit(t1));
        let s = [
            self.ab_m * ab[0] + self.bs_m * bs[0],
            self.ab_m * ab[1] + self.bs_m * bs[1],
        ];
        let (sin, cos) = t2.sin_cos();
        let [kx, ky] = self.k_in_table_m;
        let k = [s[0] + cos * kx - sin * ky, s[1] + sin * kx + cos * ky];
        (s, k)
    }

    /// `M_L4/5` (N m) by eq. (1) from `M_A` (N m), the sensor angles (deg) and the L4/5 joint
    /// centre (m, in the machine frame with A at the origin).
    pub fn joint_torque_nm(
        &self,
        torque_a_nm: f64,
        (phi_a_deg, phi_b_deg, phi_s_deg): (f64, f64, f64),
        l45_m: [f64; 2],
    ) -> Result<f64, StaticsError> {
        let inputs = [
            torque_a_nm,
            phi_a_deg,
            phi_b_deg,
            phi_s_deg,
            l45_m[0],
            l45_m[1],
        ];
        if inputs.iter().any(|v| !v.is_finite()) {
            return Err(StaticsError::NonFinite);
        }
        let (s, k) = self.s_and_k_m(phi_a_deg, phi_b_deg, phi_s_deg);
        let ks = [k[0] - s[0], k[1] - s[1]];
        let len = ks[0].hypot(ks[1]);
        if len <= f64::EPSILON {
            return Err(StaticsError::KOnS);
        }
        let u = [ks[0] / len, ks[1] / len];
        let lever_m = cross(k, u);
        if lever_m.abs() < MIN_LEVER_M {
            return Err(StaticsError::NoLeverArm { lever_m });
        }
        let f_n = torque_a_nm / lever_m;
        let l = [k[0] - l45_m[0], k[1] - l45_m[1]];
        Ok(cross(l, [f_n * u[0], f_n * u[1]]))
    }
}

/// `M_L4/5` for every sample of a trial; NaN where eq. (1) has no value (see [`StaticsError`]),
/// so that such samples become missing samples of their branch. `l45_m` is the joint centre at
/// each sample ([`Markers::l45_at`](super::markers::Markers::l45_at)).
pub fn joint_torque_series(
    geometry: &MachineGeometry,
    samples: &super::trial::Samples,
    l45_m: &[[f64; 2]],
) -> Vec<f64> {
    (0..samples.len())
        .map(|i| {
            let Some(l) = l45_m.get(i) else {
                return f64::NAN;
            };
            geometry
                .joint_torque_nm(
                    samples.torque_a_nm[i],
                    (
                        samples.angle_a_deg[i],
                        samples.angle_b_deg[i],
                        samples.angle_s_deg[i],
                    ),
                    *l,
                )
                .unwrap_or(f64::NAN)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: MachineGeometry = MachineGeometry {
        ab_m: 0.30,
        bs_m: 0.55,
        k_in_table_m: [-0.17, -0.06],
    };

    #[test]
    fn l45_on_axis_a_gives_m_a() {
        for angles in [(-50.0, 100.0, -50.0), (-40.0, 95.0, -60.0)] {
            let m = G.joint_torque_nm(12.5, angles, [0.0, 0.0]).unwrap();
            assert!((m - 12.5).abs() < 1e-12, "{m}");
        }
    }

    #[test]
    fn a_hand_computed_case() {
        // All levers along x: A-B-S on the x axis, S at 0.85 m; table turned +90 deg, so K sits
        // at S + (0.06, -0.17) = (0.91, -0.17); u = (0.06, -0.17) / |.|.
        let (s, k) = G.s_and_k_m(0.0, 0.0, 90.0);
        assert!((s[0] - 0.85).abs() < 1e-12 && s[1].abs() < 1e-12);
        assert!((k[0] - 0.91).abs() < 1e-12 && (k[1] + 0.17).abs() < 1e-12);
        let len = 0.06f64.hypot(0.17);
        let u = [0.06 / len, -0.17 / len];
        let f = 10.0 / (0.91 * u[1] + 0.17 * u[0]);
        // L4/5 at (0.5, 0.1): lever (0.41, -0.27).
        let expect = f * (0.41 * u[1] + 0.27 * u[0]);
        let m = G
            .joint_torque_nm(10.0, (0.0, 0.0, 90.0), [0.5, 0.1])
            .unwrap();
        assert!((m - expect).abs() < 1e-12, "{m} vs {expect}");
        // A point on the force's line through K gets no torque.
        let on_line = [k[0] - 2.0 * u[0], k[1] - 2.0 * u[1]];
        assert!(
            G.joint_torque_nm(10.0, (0.0, 0.0, 90.0), on_line)
                .unwrap()
                .abs()
                < 1e-12
        );
    }

    #[test]
    fn degenerate_geometry_and_bad_values_are_errors() {
        assert_eq!(
            G.joint_torque_nm(f64::NAN, (0.0, 0.0, 0.0), [0.0, 0.0]),
            Err(StaticsError::NonFinite)
        );
        let on_s = MachineGeometry {
            k_in_table_m: [0.0, 0.0],
            ..G
        };
        assert_eq!(
            on_s.joint_torque_nm(1.0, (0.0, 0.0, 0.0), [0.0, 0.0]),
            Err(StaticsError::KOnS)
        );
        // Table along x with K on the x axis: the line K-S passes through A.
        let radial = MachineGeometry {
            k_in_table_m: [0.18, 0.0],
            ..G
        };
        assert!(matches!(
            radial.joint_torque_nm(1.0, (0.0, 0.0, 0.0), [0.0, 0.0]),
            Err(StaticsError::NoLeverArm { .. })
        ));
    }

    #[test]
    fn geometry_reads_from_toml() {
        let g: MachineGeometry =
            toml::from_str("ab_m = 0.3\nbs_m = 0.55\nk_in_table_m = [-0.17, -0.06]\n").unwrap();
        assert_eq!(g, G);
        assert!(toml::from_str::<MachineGeometry>("ab_m = 0.3\n").is_err());
    }
}
