//! Splitting a cyclic trial into *branches*: the samples of one flexion or one extension
//! half-cycle, identified by the `cycle` and `phase` columns (DESIGN.md). A branch is a maximal run
//! of consecutive samples with the same cycle number and phase `flexion` or `extension`; what is
//! fitted of it is its constant-velocity core ([`constant_velocity_rows`]).

use std::ops::Range;

use super::trial::Phase;

/// Flexion or extension half-cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BranchKind {
    /// Flexing: the angle increases.
    Flexion,
    /// Extending: the angle decreases.
    Extension,
}

/// One branch: which cycle, which half, and which rows of the trial.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Branch {
    /// Cycle number.
    pub cycle: u32,
    /// Flexion or extension.
    pub kind: BranchKind,
    /// Sample indices (rows of the trial, header excluded).
    pub rows: Range<usize>,
}

/// The branches of a trial in time order (only the first `min(cycle.len(), phase.len())` samples).
pub fn split_branches(cycle: &[u32], phase: &[Phase]) -> Vec<Branch> {
    let n = cycle.len().min(phase.len());
    let kind_of = |p: Phase| match p {
        Phase::Flexion => Some(BranchKind::Flexion),
        Phase::Extension => Some(BranchKind::Extension),
        _ => None,
    };
    let mut out = Vec::new();
    let mut i = 0;
    while i < n {
        let Some(kind) = kind_of(phase[i]) else {
            i += 1;
            continue;
        };
        let mut j = i + 1;
        while j < n && cycle[j] == cycle[i] && phase[j] == phase[i] {
            j += 1;
        }
        out.push(Branch {
            cycle: cycle[i],
            kind,
            rows: i..j,
        });
        i = j;
    }
    out
}

/// How far from the branch's constant velocity a sample of its core may be, as a share of that
/// velocity (CHOICE: 5 %; at 10 deg/s and the cyclic protocol's 100 deg/s^3 jerk bound the
/// acceleration left at the band's edge is 10 deg/s^2, about 0.6 N m of inertial torque on the
/// simulated machine, against 20 deg/s^2 at the start of the jerk phase).
pub const CONSTANT_VELOCITY_SHARE: f64 = 0.05;

/// Half the span of the central difference that estimates the velocity, samples (0.08 s at
/// 50 Hz: the 0.01 deg bus step and the encoder noise give about 0.1 deg/s rms).
const VELOCITY_HALF_SPAN: usize = 2;

/// The rows of `rows` at constant velocity of `angle_deg` (sampled at `t_s`): from the first
/// sample whose velocity is within [`CONSTANT_VELOCITY_SHARE`] of the branch's constant velocity
/// to the last one. Sect. 2.3.1: "impact of the moment of inertia was eliminated by measuring and
/// analyzing data solely during conditions of constant angular velocity", so the jerk-limited
/// start and stop of a stroke, where the machine's and the trunk's inertia add to the torque,
/// are left out. The constant velocity is the median over the branch's middle third. `rows`
/// comes back unchanged when it is too short to tell (under 5 samples), when the angle or time
/// is not finite there, or when the branch does not move.
pub fn constant_velocity_rows(angle_deg: &[f64], t_s: &[f64], rows: Range<usize>) -> Range<usize> {
    let end = rows.end.min(angle_deg.len()).min(t_s.len());
    let rows = rows.start.min(end)..end;
    let n = rows.len();
    if n < 5 {
        return rows;
    }
    let velocity = |i: usize| {
        let (a, b) = (
            i.saturating_sub(VELOCITY_HALF_SPAN).max(rows.start),
            (i + VELOCITY_HALF_SPAN).min(rows.end - 1),
        );
        (angle_deg[b] - angle_deg[a]) / (t_s[b] - t_s[a])
    };
    let v: Vec<f64> = rows.clone().map(velocity).collect();
    let mut middle: Vec<f64> = v[n / 3..n - n / 3].to_vec();
    if middle.iter().any(|x| !x.is_finite()) {
        return rows;
    }
    middle.sort_by(f64::total_cmp);
    let plateau = middle[middle.len() / 2];
    if plateau.abs() < 1e-9 {
        return rows;
    }
    let steady = |x: &f64| (x - plateau).abs() <= CONSTANT_VELOCITY_SHARE * plateau.abs();
    match (v.iter().position(steady), v.iter().rposition(steady)) {
        (Some(first), Some(last)) => rows.start + first..rows.start + last + 1,
        _ => rows,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Phase::*;

    /// A stroke as the cyclic protocol moves it: 0.5 s of constant acceleration to 10 deg/s,
    /// 2 s at 10 deg/s, 0.5 s of deceleration, at 50 Hz with the bus's 0.01 deg resolution.
    #[test]
    fn the_core_of_a_stroke_is_its_constant_velocity() {
        let dt = 0.02;
        let t: Vec<f64> = (0..151).map(|k| k as f64 * dt).collect();
        let angle = |t: f64| -> f64 {
            let (a, v) = (20.0, 10.0);
            let x = if t < 0.5 {
                0.5 * a * t * t
            } else if t < 2.5 {
                2.5 + v * (t - 0.5)
            } else {
                let u = t - 2.5;
                22.5 + v * u - 0.5 * a * u * u
            };
            (x * 100.0).round() / 100.0
        };
        let phi: Vec<f64> = t.iter().map(|&t| angle(t)).collect();
        let core = constant_velocity_rows(&phi, &t, 0..151);
        // 9.5 deg/s is reached at 0.475 s; the central difference over +-0.04 s sees it a
        // sample or two either side.
        assert!((23..=26).contains(&core.start), "{core:?}");
        assert!((125..=128).contains(&core.end), "{core:?}");
        // An extension (negative velocity) the same, but for the rounding of one sample.
        let back: Vec<f64> = phi.iter().map(|x| 25.0 - x).collect();
        let back_core = constant_velocity_rows(&back, &t, 0..151);
        assert!(
            back_core.start.abs_diff(core.start) <= 1,
            "{back_core:?} {core:?}"
        );
        assert!(
            back_core.end.abs_diff(core.end) <= 1,
            "{back_core:?} {core:?}"
        );
        // Evenly spaced samples keep every row; rows beyond the data are dropped.
        let even: Vec<f64> = (0..40).map(|k| k as f64 * 0.2).collect();
        assert_eq!(constant_velocity_rows(&even, &t, 0..40), 0..40);
        assert_eq!(constant_velocity_rows(&even, &t, 10..90), 10..40);
        // Too short, standing still or not finite: unchanged.
        assert_eq!(constant_velocity_rows(&phi, &t, 0..4), 0..4);
        assert_eq!(constant_velocity_rows(&[1.0; 20], &t, 0..20), 0..20);
        let mut gap = phi.clone();
        gap[75] = f64::NAN;
        assert_eq!(constant_velocity_rows(&gap, &t, 0..151), 0..151);
    }

    #[test]
    fn splits_by_cycle_and_phase() {
        let phase = [
            Idle, Flexion, Flexion, Extension, Extension, Flexion, Extension, Stop,
        ];
        let cycle = [0, 1, 1, 1, 1, 2, 2, 2];
        let b = split_branches(&cycle, &phase);
        let got: Vec<(u32, BranchKind, Range<usize>)> =
            b.into_iter().map(|b| (b.cycle, b.kind, b.rows)).collect();
        assert_eq!(
            got,
            vec![
                (1, BranchKind::Flexion, 1..3),
                (1, BranchKind::Extension, 3..5),
                (2, BranchKind::Flexion, 5..6),
                (2, BranchKind::Extension, 6..7),
            ]
        );
        assert!(split_branches(&[], &[]).is_empty());
        assert!(split_branches(&[1, 1], &[Hold, Ramp]).is_empty());
    }

    #[test]
    fn a_cycle_change_inside_a_phase_starts_a_new_branch() {
        let b = split_branches(&[1, 1, 2, 2], &[Flexion; 4]);
        assert_eq!(b.len(), 2);
        assert_eq!((b[1].cycle, b[1].rows.clone()), (2, 2..4));
    }
}
