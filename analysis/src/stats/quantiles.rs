//! Median and quartiles (sect. 2.4.2: data are reported as median and quartiles).
//!
//! Quantiles use Octave's default `quantile` method 5: piecewise linear through the points
//! `((k - 0.5) / n, x_(k))`, clamped to the extremes.

/// Median of the finite values of `x`; `None` if there are none. NaNs are ignored.
pub fn median(x: &[f64]) -> Option<f64> {
    quantile(x, 0.5)
}

/// Lower quartile, median and upper quartile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quartiles {
    /// 25 % quantile.
    pub q1: f64,
    /// Median.
    pub median: f64,
    /// 75 % quantile.
    pub q3: f64,
}

/// Quartiles of the finite values of `x` (Octave method 5); `None` if there are none.
pub fn quartiles(x: &[f64]) -> Option<Quartiles> {
    let s = sorted_finite(x);
    Some(Quartiles {
        q1: quantile_sorted(&s, 0.25)?,
        median: quantile_sorted(&s, 0.5)?,
        q3: quantile_sorted(&s, 0.75)?,
    })
}

/// Quantile `prob ∈ [0, 1]` of the finite values of `x` (Octave method 5).
pub fn quantile(x: &[f64], prob: f64) -> Option<f64> {
    quantile_sorted(&sorted_finite(x), prob)
}

fn sorted_finite(x: &[f64]) -> Vec<f64> {
    let mut s: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    s.sort_by(f64::total_cmp);
    s
}

fn quantile_sorted(s: &[f64], prob: f64) -> Option<f64> {
    let n = s.len();
    if n == 0 || !(0.0..=1.0).contains(&prob) {
        return None;
    }
    let pos = prob * n as f64 + 0.5; // 1-based position
    if pos <= 1.0 {
        return Some(s[0]);
    }
    if pos >= n as f64 {
        return Some(s[n - 1]);
    }
    let k = pos.floor() as usize;
    let frac = pos - k as f64;
    Some(s[k - 1] + frac * (s[k] - s[k - 1]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn octave_method_5() {
        // Octave: quantile([1 2 3 4], [0.25 0.5 0.75]) = 1.5 2.5 3.5
        let q = quartiles(&[4.0, 1.0, 3.0, 2.0]).unwrap();
        assert_eq!((q.q1, q.median, q.q3), (1.5, 2.5, 3.5));
        // Octave: quantile([1 2 3 4 5], [0.25 0.5 0.75]) = 1.75 3 4.25
        let q = quartiles(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        assert_eq!((q.q1, q.median, q.q3), (1.75, 3.0, 4.25));
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[f64::NAN, 2.0]), Some(2.0));
    }
}
