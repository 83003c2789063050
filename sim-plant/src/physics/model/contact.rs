//! Contacts and friction (sect. 2.5.10, appendix): point-plane elements with eq. (3) normal
//! damping and an elasto-plastic stick-slip anchor.

use super::*;

#[derive(Debug, Clone, Copy)]
pub(super) struct Stick {
    pub(super) sticking: bool,
    pub(super) anchor: V2,
}

#[derive(Debug, Clone)]
pub(super) struct Normal {
    pub(super) pt_frame: Frame,
    pub(super) pt_local: V2,
    pub(super) pl_frame: Frame,
    pub(super) pl_point: V2,
    pub(super) pl_normal: V2,
    pub(super) stick: Stick,
}

#[derive(Debug, Clone)]
pub(super) struct Support {
    pub(super) body: usize,
    pub(super) local: V2,
    pub(super) surface: Frame,
    pub(super) normal_n: f64,
    pub(super) stick: Stick,
}

impl Plant {
    pub(super) fn reset_anchors(&mut self) {
        self.kinematics();
        for i in 0..self.normals.len() {
            let c = &self.normals[i];
            let (pw, _) = self.point(c.pt_frame, c.pt_local);
            let a = self.to_frame(c.pl_frame, pw);
            self.normals[i].stick = Stick {
                sticking: true,
                anchor: a,
            };
        }
        for i in 0..self.supports.len() {
            let c = &self.supports[i];
            let (pw, _) = self.point(Frame::Body(c.body), c.local);
            let a = self.to_frame(c.surface, pw);
            self.supports[i].stick = Stick {
                sticking: true,
                anchor: a,
            };
        }
    }
}

/// 1-D stick-slip: returns (tangential force on the point, (sticking, spring displacement)).
#[inline]
pub(super) fn friction_1d(
    s: f64,
    v: f64,
    n: f64,
    cp: &crate::physics::params::ContactParams,
    sticking: bool,
) -> (f64, (bool, f64)) {
    if n <= 0.0 {
        return (0.0, (true, 0.0));
    }
    let k = cp.stick_k_n_per_m;
    let c = cp.stick_damping_s_per_m * n;
    let mut stick = sticking;
    let mut s = s;
    if stick && (k * s + c * v).abs() > cp.mu_static * n {
        stick = false;
    }
    if !stick {
        if v.abs() < cp.v_crit_m_per_s && (k * s).abs() <= cp.mu_static * n {
            stick = true;
        } else if (k * s).abs() > cp.mu_kinetic * n {
            s = s.signum() * cp.mu_kinetic * n / k;
        }
    }
    let f = if stick { -k * s - c * v } else { -k * s };
    (f, (stick, s))
}

/// 2-D stick-slip for an out-of-plane support: (force on the point, sticking, spring displacement).
#[inline]
pub(super) fn friction_2d(
    s: V2,
    v: V2,
    n: f64,
    cp: &crate::physics::params::ContactParams,
    sticking: bool,
) -> (V2, bool, V2) {
    let k = cp.stick_k_n_per_m;
    let c = cp.stick_damping_s_per_m * n;
    let mut stick = sticking;
    let mut s = s;
    let fs = k * s.norm();
    if stick && (s * k + v * c).norm() > cp.mu_static * n {
        stick = false;
    }
    if !stick {
        if v.norm() < cp.v_crit_m_per_s && fs <= cp.mu_static * n {
            stick = true;
        } else if fs > cp.mu_kinetic * n {
            s *= cp.mu_kinetic * n / fs;
        }
    }
    let f = if stick { -(s * k + v * c) } else { -s * k };
    (f, stick, s)
}
