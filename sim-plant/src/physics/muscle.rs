//! The Haeufle et al. (2014) muscle-tendon unit: CE (Hill), PEE, SEE, SDE, with Hatze activation
//! as revised by Rockenfeller and Günther (2018). Formulas per `shared/reference/muscle-model.md`.
//!
//! The CE length is advanced by backward Euler on the force balance
//! `F_SEE + F_SDE = F_CE + F_PEE` (Newton, warm-started): the passive CE can carry almost no force,
//! so the SEE-SDE pair makes this state very stiff (time constants of tens of microseconds).

use super::params::MuscleParams;

/// Newton tolerance on the CE length, m.
const NEWTON_TOL_M: f64 = 1e-9;

/// x^nu with fast paths for the exponents the model uses.
#[inline]
pub(crate) fn powr(x: f64, nu: f64) -> f64 {
    if nu == 4.0 {
        let x2 = x * x;
        x2 * x2
    } else if nu == 2.0 {
        x * x
    } else if nu == 3.0 {
        x * x * x
    } else if nu == 2.5 {
        x * x * x.sqrt()
    } else if nu == 1.5 {
        x * x.sqrt()
    } else {
        x.powf(nu)
    }
}

/// Precomputed constants and the state of one MTU.
#[derive(Debug, Clone)]
pub(crate) struct Mtu {
    fmax: f64,
    l_opt: f64,
    l_see0: f64,
    l_pee0: f64,
    k_pee: f64,
    nu_pee: f64,
    l_nll: f64,
    nu_see: f64,
    k_nl: f64,
    k_l: f64,
    df_see0: f64,
    d_max: f64,
    r_sde: f64,
    dw_asc: f64,
    nu_asc: f64,
    dw_des: f64,
    nu_des: f64,
    a_rel0: f64,
    b_rel0: f64,
    f_e: f64,
    s_e: f64,
    // Hatze
    m: f64,
    c_eta: f64,
    k: f64,
    q0: f64,
    nu_q: f64,
    u: f64,
    /// CE length, m (state).
    pub l_ce: f64,
    /// Hatze gamma (normalised Ca concentration), state.
    pub gamma: f64,
    /// Last CE velocity, m/s (warm start).
    v_ce: f64,
    /// Step of the cached activation decay factor, s.
    decay_h: f64,
    /// exp(-m h) for `decay_h`.
    decay: f64,
}

/// Forces of one MTU at a state.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct MtuForces {
    /// The MTU's pulling force (F_SEE + F_SDE), N.
    pub force_n: f64,
}

impl Mtu {
    /// An MTU whose CE and PEE are just non-slack at the neutral MTU length (sect. 2.5.6, 2.5.11).
    pub fn new(p: &MuscleParams, fmax_n: f64, l_mtu_neutral: f64, see_fraction: f64) -> Self {
        let l_see0 = see_fraction * l_mtu_neutral;
        let l_ce0 = l_mtu_neutral - l_see0;
        let l_opt = p.lopt_factor * l_ce0;
        let l_pee0 = p.l_pee0 * l_opt;
        let k_pee = p.f_pee * fmax_n / powr(l_opt * (p.dw_des + 1.0 - p.l_pee0), p.nu_pee);
        let df_see0 = p.df_see0_rel * fmax_n;
        // 0.0425 / 0.017 is 2.5 up to rounding: snap to halves so the fast power path applies.
        let nu_raw = p.du_see_nll / p.du_see_l;
        let nu_half = (2.0 * nu_raw).round() / 2.0;
        let nu_see = if (nu_raw - nu_half).abs() < 1e-9 {
            nu_half
        } else {
            nu_raw
        };
        let k_nl = df_see0 / powr(p.du_see_nll * l_see0, nu_see);
        let k_l = df_see0 / (p.du_see_l * l_see0);
        let d_max = p.d_sde * fmax_n * p.a_rel0 / (l_opt * p.b_rel0);
        Self {
            fmax: fmax_n,
            l_opt,
            l_see0,
            l_pee0,
            k_pee,
            nu_pee: p.nu_pee,
            l_nll: (1.0 + p.du_see_nll) * l_see0,
            nu_see,
            k_nl,
            k_l,
            df_see0,
            d_max,
            r_sde: p.r_sde,
            dw_asc: p.dw_asc,
            nu_asc: p.nu_asc,
            dw_des: p.dw_des,
            nu_des: p.nu_des,
            a_rel0: p.a_rel0,
            b_rel0: p.b_rel0,
            f_e: p.f_e,
            s_e: p.s_e,
            m: p.hatze_m_per_s,
            c_eta: p.hatze_c * p.hatze_eta,
            k: p.hatze_k,
            q0: p.hatze_q0,
            nu_q: p.hatze_nu,
            u: p.stimulation,
            l_ce: l_ce0,
            gamma: p.initial_activation,
            v_ce: 0.0,
            decay_h: 0.0,
            decay: 1.0,
        }
    }

    /// Set the neural stimulation u (0..=1; clamped, a non-finite value is ignored): the input of
    /// the Hatze activation dynamics, which the active state follows with time constant 1/m.
    pub fn set_stimulation(&mut self, u: f64) {
        if u.is_finite() {
            self.u = u.clamp(0.0, 1.0);
        }
    }

    /// The stimulation u.
    pub fn stimulation(&self) -> f64 {
        self.u
    }

    /// The active state q at the current CE length (0..1).
    pub fn active_state(&self) -> f64 {
        self.q(self.l_ce)
    }

    fn f_isom(&self, l_ce: f64) -> f64 {
        let x = l_ce / self.l_opt - 1.0;
        let (dw, nu) = if x >= 0.0 {
            (self.dw_des, self.nu_des)
        } else {
            (self.dw_asc, self.nu_asc)
        };
        (-powr((x / dw).abs(), nu)).exp()
    }

    /// PEE force and stiffness.
    fn pee(&self, l_ce: f64) -> (f64, f64) {
        let d = l_ce - self.l_pee0;
        if d <= 0.0 {
            return (0.0, 0.0);
        }
        let f = self.k_pee * powr(d, self.nu_pee);
        (f, self.nu_pee * f / d)
    }

    /// SEE force and stiffness at SEE length `l_see`.
    fn see(&self, l_see: f64) -> (f64, f64) {
        let d = l_see - self.l_see0;
        if d <= 0.0 {
            (0.0, 0.0)
        } else if l_see < self.l_nll {
            let f = self.k_nl * powr(d, self.nu_see);
            (f, self.nu_see * f / d)
        } else {
            (self.df_see0 + self.k_l * (l_see - self.l_nll), self.k_l)
        }
    }

    /// SEE elastic energy at SEE length `l_see`, J.
    fn see_energy(&self, l_see: f64) -> f64 {
        let d = l_see - self.l_see0;
        if d <= 0.0 {
            0.0
        } else if l_see < self.l_nll {
            self.k_nl * powr(d, self.nu_see + 1.0) / (self.nu_see + 1.0)
        } else {
            let dn = self.l_nll - self.l_see0;
            let e_toe = self.k_nl * powr(dn, self.nu_see + 1.0) / (self.nu_see + 1.0);
            let x = l_see - self.l_nll;
            e_toe + self.df_see0 * x + 0.5 * self.k_l * x * x
        }
    }

    /// Active state q (Hatze, Rockenfeller & Günther 2018 eq. A3).
    fn q(&self, l_ce: f64) -> f64 {
        let l_rel = (l_ce / self.l_opt).clamp(0.1, self.k - 0.1);
        let rho = self.c_eta * (self.k - 1.0) / (self.k - l_rel) * l_rel;
        let x = powr(rho * self.gamma, self.nu_q);
        (self.q0 + x) / (1.0 + x)
    }

    /// CE force and d F_CE / d v_CE.
    fn ce(&self, q: f64, f_isom: f64, l_ce: f64, v: f64) -> (f64, f64) {
        let l_arel = if l_ce < self.l_opt { 1.0 } else { f_isom };
        let a_rel = self.a_rel0 * l_arel * 0.25 * (1.0 + 3.0 * q);
        let b_rel = self.b_rel0 * (3.0 + 4.0 * q) / 7.0;
        let qf = q * f_isom;
        let (a, b) = if v <= 0.0 {
            (a_rel, b_rel)
        } else {
            let a_e = -self.f_e * qf;
            let b_e = b_rel * qf * (1.0 - self.f_e) / ((qf + a_rel) * self.s_e);
            (a_e, b_e)
        };
        let den = 1.0 - v / (self.l_opt * b);
        let f = self.fmax * ((qf + a) / den - a);
        let dfdv = self.fmax * (qf + a) / (self.l_opt * b) / (den * den);
        (f, dfdv)
    }

    /// Advance the CE length and activation by `h` at MTU length/velocity; return the force.
    pub fn step(&mut self, l_mtu: f64, v_mtu: f64, h: f64, dissipative: bool) -> MtuForces {
        if !dissipative {
            // CE locked: the MTU is the conservative SEE spring.
            let (f, _) = self.see(l_mtu - self.l_ce);
            return MtuForces { force_n: f };
        }
        // Activation: d gamma/dt = m (u - gamma), exact for constant u.
        if h != self.decay_h {
            self.decay_h = h;
            self.decay = (-self.m * h).exp();
        }
        self.gamma = self.u + (self.gamma - self.u) * self.decay;
        let l_old = self.l_ce;
        let mut l = l_old + h * self.v_ce;
        let l_min = 0.3 * self.l_opt;
        let l_max = l_mtu - 0.5 * self.l_see0;
        l = l.clamp(l_min, l_max.max(l_min));
        let q = self.q(l_old);
        // Filament overlap at the step's start: it only scales the tiny resting CE force.
        let f_isom = self.f_isom(l_old);
        let mut force = 0.0;
        for _ in 0..4 {
            let v = (l - l_old) / h;
            let (f_see, k_see) = self.see(l_mtu - l);
            let (f_pee, k_pee) = self.pee(l);
            let (f_ce, dfdv) = self.ce(q, f_isom, l, v);
            let c_sde = self.d_max
                * ((1.0 - self.r_sde) * (f_ce + f_pee) / self.fmax + self.r_sde).max(self.r_sde);
            let f_sde = c_sde * (v_mtu - v);
            let r = f_see + f_sde - f_ce - f_pee;
            let dr = -k_see - k_pee - (dfdv + c_sde) / h;
            let dl = -r / dr;
            let l_new = (l + dl).clamp(l_min, l_max.max(l_min));
            // Force at the new length to first order (r is linear in l to this order).
            force = f_see + f_sde - (k_see + c_sde / h) * (l_new - l);
            let done = (l_new - l).abs() < NEWTON_TOL_M;
            l = l_new;
            if done {
                break;
            }
        }
        self.v_ce = (l - l_old) / h;
        self.l_ce = l;
        MtuForces {
            force_n: force.max(0.0),
        }
    }

    /// Force at the current state without advancing it (for outputs), N.
    pub fn force_now(&self, l_mtu: f64, v_mtu: f64, dissipative: bool) -> f64 {
        let (f_see, _) = self.see(l_mtu - self.l_ce);
        if !dissipative {
            return f_see;
        }
        let (f_pee, _) = self.pee(self.l_ce);
        let q = self.q(self.l_ce);
        let (f_ce, _) = self.ce(q, self.f_isom(self.l_ce), self.l_ce, self.v_ce);
        let c_sde = self.d_max
            * ((1.0 - self.r_sde) * (f_ce + f_pee) / self.fmax + self.r_sde).max(self.r_sde);
        (f_see + c_sde * (v_mtu - self.v_ce)).max(0.0)
    }

    /// Elastic energy stored in the SEE (the CE is locked when dissipation is off), J.
    pub fn energy_j(&self, l_mtu: f64) -> f64 {
        self.see_energy(l_mtu - self.l_ce)
    }

    /// Optimal CE length, m.
    #[cfg(test)]
    pub fn l_opt(&self) -> f64 {
        self.l_opt
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neutral_mtu_is_nearly_force_free() {
        let p = MuscleParams::default();
        let mut m = Mtu::new(&p, 500.0, 0.15, 0.3);
        let mut f = 0.0;
        for _ in 0..5000 {
            f = m.step(0.15, 0.0, 1e-4, true).force_n;
        }
        // Only the tiny resting active force remains (q ~ 0.007).
        assert!(f > 0.0 && f < 0.02 * 500.0, "f = {f}");
        assert!((m.l_ce / m.l_opt() - 1.0 / 1.05).abs() < 0.02);
    }

    #[test]
    fn stretched_mtu_pulls_and_is_monotone() {
        let p = MuscleParams::default();
        let mut last = 0.0;
        for stretch in [0.0, 0.01, 0.02, 0.03, 0.04] {
            let mut m = Mtu::new(&p, 500.0, 0.15, 0.3);
            let mut f = 0.0;
            for _ in 0..20000 {
                f = m.step(0.15 + stretch, 0.0, 1e-4, true).force_n;
            }
            assert!(f >= last, "stretch {stretch}: {f} < {last}");
            last = f;
        }
        assert!(last > 5.0);
    }

    /// Force after `secs` at a constant MTU velocity from `l0`, stimulation `u`.
    fn run(m: &mut Mtu, u: f64, l0: f64, v: f64, secs: f64) -> (f64, f64) {
        m.set_stimulation(u);
        let h = 1e-4;
        let mut l = l0;
        let mut f = 0.0;
        for _ in 0..(secs / h).round() as usize {
            l += v * h;
            f = m.step(l, v, h, true).force_n;
        }
        (f, l)
    }

    /// Full stimulation of an MTU held near the CE's optimal length: the active state follows
    /// the stimulation (Hatze, 1/m = 90 ms, steep in q) and the force reaches F_max times the force-length
    /// factor; the resting stimulation of the paper gives almost nothing.
    #[test]
    fn stimulation_activates_to_the_isometric_force() {
        let p = MuscleParams::default();
        let fmax = 500.0;
        // l_SEE0 = 0.045 m, l_opt = 0.11025 m; the SEE stretches ~2.7 mm at F_max.
        let l_mtu = 0.158;
        let mut rest = Mtu::new(&p, fmax, 0.15, 0.3);
        let (f_rest, _) = run(&mut rest, 0.02, l_mtu, 0.0, 1.0);
        let mut m = Mtu::new(&p, fmax, 0.15, 0.3);
        let (f_early, _) = run(&mut m, 1.0, l_mtu, 0.0, 0.005);
        let (f, _) = run(&mut m, 1.0, l_mtu, 0.0, 1.0);
        assert!(f_rest < 0.05 * fmax, "resting {f_rest} N");
        assert!(f > 0.85 * fmax && f <= fmax, "isometric {f} N");
        assert!(
            f_early < 0.8 * f,
            "activation takes time: {f_early} N after 5 ms"
        );
        assert!(m.active_state() > 0.95, "q = {}", m.active_state());
        assert_eq!(m.stimulation(), 1.0);
        m.set_stimulation(7.0);
        assert_eq!(m.stimulation(), 1.0, "clamped to 0..=1");
    }

    /// Hill's force-velocity relation: an active MTU pulls less while shortening and more while
    /// being stretched (the eccentric branch, up to F_e times isometric).
    #[test]
    fn active_force_follows_the_velocity() {
        let p = MuscleParams::default();
        let fmax = 500.0;
        let l_mtu = 0.158;
        let settle = |v: f64| {
            let mut m = Mtu::new(&p, fmax, 0.15, 0.3);
            run(&mut m, 1.0, l_mtu - v * 0.6, 0.0, 0.6);
            run(&mut m, 1.0, l_mtu - v * 0.6, v, 0.6).0
        };
        let iso = settle(0.0);
        let short = settle(-0.03);
        let long = settle(0.03);
        assert!(
            short < 0.9 * iso,
            "shortening {short} N vs isometric {iso} N"
        );
        assert!(
            long > 1.1 * iso,
            "lengthening {long} N vs isometric {iso} N"
        );
        assert!(
            long < p.f_e * fmax,
            "eccentric force bounded by F_e F_max: {long} N"
        );
    }
}
