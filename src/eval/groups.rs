//! Group tracking against the truth: whether a track's `group_size` is the
//! number of aircraft it holds, and how long a wingman that splits off a
//! formation waits for a confirmed track of its own. Reads the epoch
//! loop's pairings and the simulator's formation splits; must not load
//! files (the caller passes the splits in `EvalConfig`).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// A wingman leaving its formation (`truth.json`'s `formation_events`,
/// change `split`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FormationSplit {
    pub wingman: u32,
    pub leader: u32,
    pub time_ns: i64,
}

/// The group figures of an evaluation.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GroupFigures {
    /// Confirmed-track epochs holding exactly one aircraft, and the share
    /// of them whose `group_size` is 1.
    pub single_epochs: usize,
    pub single_right_fraction: Option<f64>,
    /// Confirmed-track epochs holding two or more, and the share whose
    /// `group_size` is that count.
    pub group_epochs: usize,
    pub group_right_fraction: Option<f64>,
    /// Splits in the truth, those after which the wingman was held by a
    /// confirmed track other than its leader's, and of those the ones it
    /// already had at the split (the pair was never one track).
    pub splits: usize,
    pub splits_resolved: usize,
    pub splits_already_separate: usize,
    /// From the split to the first epoch with the wingman on a track of
    /// its own, over the resolved splits that were one track at the split.
    pub median_split_latency_s: Option<f64>,
    pub p90_split_latency_s: Option<f64>,
}

/// Epoch counts of right group sizes.
#[derive(Debug, Default)]
pub(super) struct GroupSums {
    single: (usize, usize),
    group: (usize, usize),
}

impl GroupSums {
    /// One epoch: each confirmed track's reported size against the number
    /// of aircraft it holds, which is its assigned target plus the
    /// unassigned targets nearest to it within `cutoff` (the members no
    /// track of their own holds). `nearest[i]` is target i's nearest track
    /// and distance; `assigned[i]` its track in the assignment.
    pub(super) fn add_epoch(
        &mut self,
        sizes: &[u16],
        assigned: &[Option<usize>],
        nearest: &[Option<(usize, f64)>],
        cutoff: f64,
    ) {
        let mut held = vec![0usize; sizes.len()];
        for (a, n) in assigned.iter().zip(nearest) {
            match (a, n) {
                (Some(j), _) => held[*j] += 1,
                (None, Some((j, d))) if *d < cutoff => held[*j] += 1,
                _ => {}
            }
        }
        for (&size, &h) in sizes.iter().zip(&held) {
            let slot = match h {
                0 => continue,
                1 => &mut self.single,
                _ => &mut self.group,
            };
            slot.0 += 1;
            if usize::from(size) == h {
                slot.1 += 1;
            }
        }
    }
}

fn fraction((n, right): (usize, usize)) -> Option<f64> {
    (n > 0).then(|| right as f64 / n as f64)
}

/// The `q` quantile of sorted values (nearest rank); `None` when empty.
pub(super) fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    (!sorted.is_empty()).then(|| sorted[((sorted.len() - 1) as f64 * q).round() as usize])
}

/// The figures from the epoch sums and each target's (epoch, track)
/// assignments.
pub(super) fn figures(
    sums: &GroupSums,
    splits: &[FormationSplit],
    assigned_at: &BTreeMap<u32, Vec<(i64, u64)>>,
    epoch_ns: i64,
) -> GroupFigures {
    let empty = Vec::new();
    let mut latencies = Vec::new();
    let (mut resolved, mut separate) = (0, 0);
    for s in splits {
        let wing = assigned_at.get(&s.wingman).unwrap_or(&empty);
        let lead: BTreeMap<i64, u64> = assigned_at
            .get(&s.leader)
            .unwrap_or(&empty)
            .iter()
            .copied()
            .collect();
        let own = wing
            .iter()
            .find(|&&(t, trk)| t >= s.time_ns && lead.get(&t) != Some(&trk));
        let Some(&(t, _)) = own else {
            continue;
        };
        resolved += 1;
        // Held apart at the last epoch before the split: never one track.
        let before = wing
            .iter()
            .rev()
            .find(|&&(te, _)| te < s.time_ns)
            .filter(|&&(te, _)| te >= s.time_ns - epoch_ns);
        let apart_before = before.is_some_and(|&(te, trk)| lead.get(&te) != Some(&trk));
        if apart_before {
            separate += 1;
        } else {
            latencies.push((t - s.time_ns) as f64 / 1e9);
        }
    }
    latencies.sort_by(f64::total_cmp);
    GroupFigures {
        single_epochs: sums.single.0,
        single_right_fraction: fraction(sums.single),
        group_epochs: sums.group.0,
        group_right_fraction: fraction(sums.group),
        splits: splits.len(),
        splits_resolved: resolved,
        splits_already_separate: separate,
        median_split_latency_s: quantile(&latencies, 0.5),
        p90_split_latency_s: quantile(&latencies, 0.9),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_track_holding_an_untracked_neighbour_is_a_group_of_two() {
        let mut g = GroupSums::default();
        // Targets 0 and 1 fly together; only track 0 exists and holds 0.
        // Target 2 is alone on track 1; target 3 is far from everything.
        let assigned = [Some(0), None, Some(1), None];
        let nearest = [
            Some((0, 10.0)),
            Some((0, 900.0)),
            Some((1, 5.0)),
            Some((1, 9000.0)),
        ];
        g.add_epoch(&[2, 2], &assigned, &nearest, 2000.0);
        g.add_epoch(&[1, 1], &assigned, &nearest, 2000.0);
        let f = figures(&g, &[], &BTreeMap::new(), 5 * 1_000_000_000);
        assert_eq!((f.group_epochs, f.single_epochs), (2, 2));
        assert_eq!(f.group_right_fraction, Some(0.5));
        assert_eq!(f.single_right_fraction, Some(0.5));
    }

    #[test]
    fn split_latency_runs_from_the_split_to_the_wingmans_own_track() {
        let s = 1_000_000_000i64;
        let split = FormationSplit {
            wingman: 2,
            leader: 1,
            time_ns: 100 * s,
        };
        let mut at = BTreeMap::new();
        at.insert(1, (90..130).step_by(5).map(|t| (t * s, 7u64)).collect());
        // One track (7) held both until 115 s, then 9 takes the wingman.
        let wing: Vec<(i64, u64)> = (90..130)
            .step_by(5)
            .map(|t| (t * s, if t < 115 { 7 } else { 9 }))
            .collect();
        at.insert(2, wing);
        let f = figures(&GroupSums::default(), &[split], &at, 5 * s);
        assert_eq!(
            (f.splits, f.splits_resolved, f.splits_already_separate),
            (1, 1, 0)
        );
        assert_eq!(f.median_split_latency_s, Some(15.0));
        // Held apart before the split: already separate, no latency.
        at.insert(2, (90..130).step_by(5).map(|t| (t * s, 9u64)).collect());
        let f = figures(&GroupSums::default(), &[split], &at, 5 * s);
        assert_eq!((f.splits_resolved, f.splits_already_separate), (1, 1));
        assert_eq!(f.median_split_latency_s, None);
    }
}
