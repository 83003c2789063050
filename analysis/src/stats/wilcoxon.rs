//! Wilcoxon signed-rank test for paired samples, two-sided: the paper's "U test for paired samples"
//! (sect. 2.4.2), e.g. a figure on flexion against the same figure on extension.
//!
//! Zero differences are dropped (Wilcoxon's convention, as R). Exact null distribution when no
//! zeros or ties occur and fewer than [`EXACT_MAX_N`] pairs remain; otherwise the normal
//! approximation with tie correction and a continuity correction of 0.5.

use super::normal::two_sided_p;
use super::ranks::mid_ranks;
use super::{PMethod, StatsError, TestResult, check_finite};

/// Fewer pairs than this (without zeros or ties) get the exact p-value.
pub const EXACT_MAX_N: usize = 50;

/// Two-sided signed-rank test of the pairs `(x[i], y[i])`; the statistic is `V`, the sum of the
/// ranks of the positive differences `x - y`.
pub fn wilcoxon_signed_rank(x: &[f64], y: &[f64]) -> Result<TestResult, StatsError> {
    if x.len() != y.len() {
        return Err(StatsError::LengthMismatch(x.len(), y.len()));
    }
    check_finite(x)?;
    check_finite(y)?;
    let d: Vec<f64> = x
        .iter()
        .zip(y)
        .map(|(a, b)| a - b)
        .filter(|v| *v != 0.0)
        .collect();
    let zeros = x.len() - d.len();
    let n = d.len();
    if n == 0 {
        return Err(StatsError::Empty);
    }
    let abs_d: Vec<f64> = d.iter().map(|v| v.abs()).collect();
    let (ranks, tie_term) = mid_ranks(&abs_d);
    let v: f64 = ranks
        .iter()
        .zip(&d)
        .filter(|(_, di)| **di > 0.0)
        .map(|(r, _)| r)
        .sum();
    let nf = n as f64;
    let (p, method) = if zeros == 0 && tie_term == 0.0 && n < EXACT_MAX_N {
        (exact_p(v.round() as usize, n), PMethod::Exact)
    } else {
        let mean = nf * (nf + 1.0) / 4.0;
        let var = nf * (nf + 1.0) * (2.0 * nf + 1.0) / 24.0 - tie_term / 48.0;
        let dv = v - mean;
        let sign = if dv > 0.0 {
            1.0
        } else if dv < 0.0 {
            -1.0
        } else {
            0.0
        };
        let p = if var > 0.0 {
            two_sided_p((dv - 0.5 * sign) / var.sqrt())
        } else {
            1.0
        };
        (p, PMethod::Normal)
    };
    Ok(TestResult {
        statistic: v,
        p_two_sided: p,
        method,
        n_used: n,
    })
}

/// Counts of each rank sum `0..=n(n+1)/2` over the `2^n` sign assignments.
fn v_counts(n: usize) -> Vec<u64> {
    let max = n * (n + 1) / 2;
    let mut c = vec![0u64; max + 1];
    c[0] = 1;
    for k in 1..=n {
        for s in (k..=max).rev() {
            c[s] += c[s - k];
        }
    }
    c
}

fn exact_p(v: usize, n: usize) -> f64 {
    let c = v_counts(n);
    let v = v.min(c.len() - 1);
    let total = (1u64 << n) as f64;
    let lower: u64 = c[..=v].iter().sum();
    let upper: u64 = c[v..].iter().sum();
    (2.0 * lower.min(upper) as f64 / total).min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[allow(clippy::approx_constant)] // 3.14 is a measurement in R's example, not pi
    fn matches_r_wilcox_test_paired() {
        // R: x <- c(1.83,0.50,1.62,2.48,1.68,1.88,1.55,3.06,1.30)
        //    y <- c(0.878,0.647,0.598,2.05,1.06,1.29,1.06,3.14,1.29)
        //    wilcox.test(x, y, paired = TRUE) -> V = 40, p-value = 0.03906
        let x = [1.83, 0.50, 1.62, 2.48, 1.68, 1.88, 1.55, 3.06, 1.30];
        let y = [0.878, 0.647, 0.598, 2.05, 1.06, 1.29, 1.06, 3.14, 1.29];
        let r = wilcoxon_signed_rank(&x, &y).unwrap();
        assert_eq!(r.statistic, 40.0);
        assert_eq!(r.method, PMethod::Exact);
        assert!((r.p_two_sided - 0.039_06).abs() < 1e-5, "{}", r.p_two_sided);
    }

    #[test]
    fn normal_approximation_with_ties_and_zeros() {
        let x = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];
        let y = [1.0, 1.0, 1.0, 2.0, 2.0, 3.0, 3.0];
        // d = 0,1,2,2,3,3,4 -> zero dropped, ties -> normal. V = 21 (all positive), n = 6.
        let r = wilcoxon_signed_rank(&x, &y).unwrap();
        assert_eq!(r.method, PMethod::Normal);
        assert_eq!(r.n_used, 6);
        assert_eq!(r.statistic, 21.0);
        // mean 10.5, var = 6*7*13/24 - (6+6)/48 = 22.75 - 0.25 = 22.5
        let z: f64 = (21.0 - 10.5 - 0.5) / 22.5f64.sqrt();
        assert!((r.p_two_sided - two_sided_p(z)).abs() < 1e-12);
        assert!((r.p_two_sided - 0.03501).abs() < 1e-4, "{}", r.p_two_sided);
    }

    #[test]
    fn degenerate_inputs() {
        assert_eq!(
            wilcoxon_signed_rank(&[1.0], &[1.0, 2.0]),
            Err(StatsError::LengthMismatch(1, 2))
        );
        assert_eq!(wilcoxon_signed_rank(&[1.0], &[1.0]), Err(StatsError::Empty));
    }
}
