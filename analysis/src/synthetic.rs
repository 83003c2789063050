//! Synthetic data from eq. (2) with known parameters and seeded noise: branches and whole cyclic
//! trials as `samples.csv` text, for tests, benchmarks and the cross-check against Octave.
//! Deterministic: the same seed gives the same numbers on every machine.

use super::eq2::Eq2Params;
use super::trial::COLUMNS;

/// A small seeded generator (xorshift64*), uniform and Gaussian.
#[derive(Debug, Clone)]
pub struct Noise(u64);

impl Noise {
    /// A generator from `seed` (0 is replaced by a fixed non-zero seed).
    pub fn new(seed: u64) -> Self {
        Self(if seed == 0 {
            0x9e37_79b9_7f4a_7c15
        } else {
            seed
        })
    }

    /// Uniform in `[0, 1)`.
    pub fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let x = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d);
        (x >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal (Box-Muller).
    pub fn gaussian(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// `n` samples of `p` at angles evenly spaced from `phi_from_deg` to `phi_to_deg`, plus Gaussian
/// noise of standard deviation `noise_nm`. Returns `(phi_deg, torque_nm)`.
pub fn branch(
    p: &Eq2Params,
    phi_from_deg: f64,
    phi_to_deg: f64,
    n: usize,
    noise_nm: f64,
    noise: &mut Noise,
) -> (Vec<f64>, Vec<f64>) {
    let step = if n > 1 {
        (phi_to_deg - phi_from_deg) / (n - 1) as f64
    } else {
        0.0
    };
    let phi: Vec<f64> = (0..n).map(|i| phi_from_deg + step * i as f64).collect();
    let m = phi
        .iter()
        .map(|&x| p.eval(x) + noise_nm * noise.gaussian())
        .collect();
    (phi, m)
}

/// A cyclic trial as `samples.csv` text: 1 s idle, then `cycles` flexion branches (`flex`, angle
/// rising from `lo_deg` to `hi_deg`) each followed by an extension branch (`ext`, falling back), at
/// 50 Hz with `samples_per_branch` samples each, torque noise `noise_nm`. The angle is given as the
/// lumbar angle and, shifted by -40 deg, as `phi_A`; 1 s of the stop phase ends it.
pub fn cyclic_trial_csv(
    cycles: u32,
    flex: &Eq2Params,
    ext: &Eq2Params,
    (lo_deg, hi_deg): (f64, f64),
    samples_per_branch: usize,
    noise_nm: f64,
    seed: u64,
) -> String {
    let mut noise = Noise::new(seed);
    let mut out = COLUMNS.join(",");
    out.push('\n');
    let mut row = 0usize;
    let mut push = |cycle: u32, phase: &str, phi: f64, m: f64, out: &mut String| {
        out.push_str(&format!(
            "{:.2},{cycle},{phase},{m:.4},0.0,{:.4},0,0,{phi:.4},armed\n",
            row as f64 * 0.02,
            phi - 40.0
        ));
        row += 1;
    };
    for _ in 0..50 {
        push(0, "idle", lo_deg, flex.eval(lo_deg), &mut out);
    }
    for c in 1..=cycles {
        let (phi, m) = branch(
            flex,
            lo_deg,
            hi_deg,
            samples_per_branch,
            noise_nm,
            &mut noise,
        );
        for (x, y) in phi.iter().zip(&m) {
            push(c, "flexion", *x, *y, &mut out);
        }
        let (phi, m) = branch(
            ext,
            hi_deg,
            lo_deg,
            samples_per_branch,
            noise_nm,
            &mut noise,
        );
        for (x, y) in phi.iter().zip(&m) {
            push(c, "extension", *x, *y, &mut out);
        }
    }
    // The protocol's end: the stop phase at rest (a record ending inside a branch is cut short).
    for _ in 0..50 {
        push(cycles, "stop", lo_deg, ext.eval(lo_deg), &mut out);
    }
    out
}

/// An example flexion characteristic: convex (`nu = 2.2`), turning point at -15 deg, on
/// -35 .. 5 deg (the tests', the bench's and the cross-checks' truth).
pub const EXAMPLE_FLEXION: Eq2Params = Eq2Params {
    c: 0.02,
    phi_tp_deg: -15.0,
    nu: 2.2,
    k_tp: 0.15,
    m_tp_nm: 2.0,
};

/// The extension branch to [`EXAMPLE_FLEXION`]: continuous with it at -35 and 5 deg (a real
/// loop is closed) and below it in between, as the paper's hysteresis.
pub const EXAMPLE_EXTENSION: Eq2Params = Eq2Params {
    c: 0.067_786,
    phi_tp_deg: -20.0,
    nu: 1.8,
    k_tp: 0.1,
    m_tp_nm: -5.190_8,
};

/// The 20-cycle trial of the analysis bench and of the end-to-end cross-check against Octave:
/// 2 × 200 samples per cycle (40 deg at 10 deg/s, 50 Hz) after 1 s idle, a convex characteristic
/// (`nu = 2.2`), the extension branch 1 N m below the flexion branch at the turning point, torque
/// noise 0.1 N m.
pub fn bench_trial_csv() -> String {
    let ext = Eq2Params {
        m_tp_nm: 1.0,
        ..EXAMPLE_FLEXION
    };
    cyclic_trial_csv(20, &EXAMPLE_FLEXION, &ext, (-35.0, 5.0), 200, 0.1, 9)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_deterministic_and_roughly_standard() {
        let mut a = Noise::new(7);
        let mut b = Noise::new(7);
        let xs: Vec<f64> = (0..20_000).map(|_| a.gaussian()).collect();
        assert!(
            xs.iter()
                .zip((0..20_000).map(|_| b.gaussian()))
                .all(|(x, y)| *x == y)
        );
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
    }

    #[test]
    fn a_trial_reads_back_with_its_branches() {
        let p = Eq2Params {
            c: 0.02,
            phi_tp_deg: -15.0,
            nu: 2.0,
            k_tp: 0.1,
            m_tp_nm: 1.0,
        };
        let text = cyclic_trial_csv(3, &p, &p, (-30.0, 0.0), 100, 0.1, 1);
        let s = super::super::trial::read_samples(text.as_bytes()).unwrap();
        assert_eq!(s.len(), 50 + 3 * 200 + 50);
        let b = super::super::branches::split_branches(&s.cycle, &s.phase);
        assert_eq!(b.len(), 6);
    }
}
