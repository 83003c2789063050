//! Splitting a cyclic trial into *branches*: the samples of one flexion or one extension
//! half-cycle, identified by the `cycle` and `phase` columns (DESIGN.md). A branch is a maximal run
//! of consecutive samples with the same cycle number and phase `flexion` or `extension`.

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

#[cfg(test)]
mod tests {
    use super::*;
    use Phase::*;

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
