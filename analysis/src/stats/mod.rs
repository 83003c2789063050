//! Statistics of sect. 2.4.2: median and quartiles, Mann-Whitney U (groups) and the Wilcoxon
//! signed-rank test (the paper's "U test for paired samples", e.g. flexion against extension).

pub mod mann_whitney;
pub mod normal;
pub mod quantiles;
pub mod ranks;
pub mod wilcoxon;

/// How a p-value was computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PMethod {
    /// The exact null distribution (no ties, small samples).
    Exact,
    /// Normal approximation with tie and continuity corrections.
    Normal,
}

/// A two-sided rank test result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TestResult {
    /// The statistic (`U` of the first sample, or `V` = sum of positive ranks).
    pub statistic: f64,
    /// Two-sided p-value.
    pub p_two_sided: f64,
    /// How `p_two_sided` was computed.
    pub method: PMethod,
    /// Observations used (after dropping zero differences for the paired test).
    pub n_used: usize,
}

/// Why a test could not be computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum StatsError {
    /// A sample is empty (or all paired differences are zero).
    #[error("a sample is empty (or every paired difference is zero)")]
    Empty,
    /// A value is NaN or infinite.
    #[error("non-finite value at index {0}")]
    NonFinite(usize),
    /// Paired samples differ in length.
    #[error("paired samples differ in length: {0} and {1}")]
    LengthMismatch(usize, usize),
}

fn check_finite(x: &[f64]) -> Result<(), StatsError> {
    match x.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(StatsError::NonFinite(i)),
        None => Ok(()),
    }
}
