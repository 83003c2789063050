//! One `samples.csv` row: the sample, its labels and the supervisor's state.

use std::fmt::Write as _;

use protocols::{Phase, Sample};

/// The first columns of `samples.csv` (one list, shared with the reader in `protocols`).
/// `cycle` is the protocol's repetition index (what the analysis splits branches by); the loop's
/// SYNC count follows as `loop_cycle`.
pub use analysis::trial::COLUMNS;

/// Most `sim_` columns a trial can carry.
pub const MAX_EXTRA: usize = 16;

/// One cycle's row. `Copy` and fixed-size so the loop hands it over without allocating.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// The cycle's sample.
    pub sample: Sample,
    /// Phase label.
    pub phase: Phase,
    /// Repetition index (the `cycle` column).
    pub repetition: u32,
    /// `armed`, `warning` or `tripped`.
    pub safety: &'static str,
    /// Values of the extra columns named when the recorder was created (`None` = empty).
    pub extra: [Option<f64>; MAX_EXTRA],
}

impl Row {
    /// A row without extra columns.
    pub fn new(sample: Sample, phase: Phase, repetition: u32, safety: &'static str) -> Self {
        Self {
            sample,
            phase,
            repetition,
            safety,
            extra: [None; MAX_EXTRA],
        }
    }
}

/// The header line for `extra` column names (without newline).
pub(super) fn header(extra: &[String]) -> String {
    let mut h = COLUMNS.join(",");
    h.push_str(",loop_cycle");
    for name in extra {
        h.push(',');
        h.push_str(name);
    }
    h
}

/// Decimals written: 0.1 mN m and 0.1 mdeg, finer than any sensor of the machine.
const DECIMALS: usize = 4;

/// `x` with at most [`DECIMALS`] decimals, trailing zeros dropped (`-53.23`, not
/// `-53.230000000000004`).
fn num(out: &mut String, x: f64) {
    let start = out.len();
    let _ = write!(out, "{x:.DECIMALS$}");
    if out[start..].contains('.') {
        while out.ends_with('0') {
            out.pop();
        }
        if out.ends_with('.') {
            out.pop();
        }
    }
    if &out[start..] == "-0" {
        out.truncate(start);
        out.push('0');
    }
}

fn opt(out: &mut String, v: Option<f64>) {
    out.push(',');
    if let Some(x) = v.filter(|x| x.is_finite()) {
        num(out, x);
    }
}

/// Append the row as a CSV line (with newline) to `out`.
pub(super) fn format(out: &mut String, row: &Row, n_extra: usize) {
    let s = &row.sample;
    num(out, s.t_s);
    let _ = write!(out, ",{},{}", row.repetition, row.phase.as_str());
    for v in [
        s.torque_a_nm,
        s.torque_b_nm,
        s.angle_a_deg,
        s.angle_b_deg,
        s.angle_s_deg,
        s.lumbar_deg,
    ] {
        opt(out, v);
    }
    let _ = write!(out, ",{},{}", row.safety, s.cycle);
    for v in row.extra.iter().take(n_extra) {
        opt(out, *v);
    }
    out.push('\n');
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_short() {
        let mut s = String::new();
        for x in [
            -53.230000000000004,
            0.1 + 0.2,
            2.0,
            -0.00001,
            1e-9,
            80.00004,
        ] {
            num(&mut s, x);
            s.push(' ');
        }
        assert_eq!(s, "-53.23 0.3 2 0 0 80 ");
    }

    #[test]
    fn row_matches_the_header_and_the_analysis_reader() {
        let sample = Sample {
            cycle: 7,
            t_s: 0.14,
            torque_a_nm: Some(1.5),
            angle_a_deg: Some(-50.25),
            angle_s_deg: Some(f64::NAN),
            ..Default::default()
        };
        let mut row = Row::new(sample, Phase::Flexion, 3, "armed");
        row.extra[0] = Some(42.0);
        let mut text = header(&["sim_ivd_l45_n".into()]);
        text.push('\n');
        format(&mut text, &row, 1);
        assert_eq!(
            text,
            "t_s,cycle,phase,torque_a_nm,torque_b_nm,angle_a_deg,angle_b_deg,angle_s_deg,lumbar_deg,safety,loop_cycle,sim_ivd_l45_n\n\
             0.14,3,flexion,1.5,,-50.25,,,,armed,7,42\n"
        );
        let parsed = analysis::trial::read_samples(text.as_bytes()).unwrap();
        assert_eq!(parsed.torque_a_nm.len(), 1);
    }
}
