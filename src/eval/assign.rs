//! Gated optimal assignment of tracks to truth targets for one epoch:
//! candidate pairs within the cutoff found through a grid, split into
//! independent clusters, each solved exactly (lsap). Knows nothing of files.

use std::collections::BTreeMap;

/// A point to be matched: planar position (m) in any locally metric frame,
/// used only to find candidates; the exact distance comes from `dist`.
#[derive(Debug, Clone, Copy)]
pub struct Candidate {
    pub x: f64,
    pub y: f64,
}

/// Returns the assigned (truth index, track index, distance) with distance
/// below `cutoff`, minimising sum of min(d, c)^2 (GOSPA with p = 2, alpha = 2).
/// `search_radius` bounds the planar distance between matchable candidates.
pub fn assign(
    truths: &[Candidate],
    tracks: &[Candidate],
    search_radius: f64,
    cutoff: f64,
    dist: impl Fn(usize, usize) -> f64,
) -> Vec<(usize, usize, f64)> {
    if truths.is_empty() || tracks.is_empty() {
        return Vec::new();
    }
    let cell = search_radius.max(1.0);
    let key = |c: &Candidate| ((c.x / cell).floor() as i64, (c.y / cell).floor() as i64);
    let mut grid: BTreeMap<(i64, i64), Vec<usize>> = BTreeMap::new();
    for (j, t) in tracks.iter().enumerate() {
        grid.entry(key(t)).or_default().push(j);
    }
    // Union-find over truths (0..n) and tracks (n..n+m).
    let n = truths.len();
    let mut parent: Vec<usize> = (0..n + tracks.len()).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    let mut pairs: Vec<(usize, usize, f64)> = Vec::new();
    for (i, tr) in truths.iter().enumerate() {
        let (kx, ky) = key(tr);
        for dx in -1..=1 {
            for dy in -1..=1 {
                if let Some(js) = grid.get(&(kx + dx, ky + dy)) {
                    for &j in js {
                        let d = dist(i, j);
                        if d < cutoff {
                            pairs.push((i, j, d));
                            let (a, b) = (find(&mut parent, i), find(&mut parent, n + j));
                            if a != b {
                                parent[a.max(b)] = a.min(b);
                            }
                        }
                    }
                }
            }
        }
    }
    let mut clusters: BTreeMap<usize, Vec<(usize, usize, f64)>> = BTreeMap::new();
    for p in pairs {
        let root = find(&mut parent, p.0);
        clusters.entry(root).or_default().push(p);
    }
    let mut out = Vec::new();
    for (_, cl) in clusters {
        let mut rows: Vec<usize> = cl.iter().map(|p| p.0).collect();
        let mut cols: Vec<usize> = cl.iter().map(|p| p.1).collect();
        rows.sort_unstable();
        rows.dedup();
        cols.sort_unstable();
        cols.dedup();
        if rows.len() == 1 && cols.len() == 1 {
            out.push(cl[0]);
            continue;
        }
        let c2 = cutoff * cutoff;
        let mut cost = vec![c2; rows.len() * cols.len()];
        for &(i, j, d) in &cl {
            let r = rows.binary_search(&i).unwrap_or(0);
            let c = cols.binary_search(&j).unwrap_or(0);
            cost[r * cols.len() + c] = d * d;
        }
        if let Ok((ri, ci)) = lsap::solve(rows.len(), cols.len(), &cost, false) {
            for (r, c) in ri.into_iter().zip(ci) {
                let v = cost[r * cols.len() + c];
                if v < c2 {
                    out.push((rows[r], cols[c], v.sqrt()));
                }
            }
        }
    }
    out.sort_by_key(|p| (p.0, p.1));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts(v: &[(f64, f64)]) -> Vec<Candidate> {
        v.iter().map(|&(x, y)| Candidate { x, y }).collect()
    }

    #[test]
    fn optimal_not_greedy() {
        // Greedy would pair truth 0 with track 0 (distance 1) and leave truth 1
        // with track 1 at 3; the optimum crosses: 2 + 2 -> 8 < 1 + 9.
        let truths = pts(&[(0.0, 0.0), (3.0, 0.0)]);
        let tracks = pts(&[(1.0, 0.0), (-2.0, 0.0)]);
        let d = |i: usize, j: usize| {
            let (a, b) = (truths[i], tracks[j]);
            ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt()
        };
        let r = assign(&truths, &tracks, 10.0, 100.0, d);
        assert_eq!(r, vec![(0, 1, 2.0), (1, 0, 2.0)]);
    }

    #[test]
    fn cutoff_leaves_far_pairs_unassigned() {
        let truths = pts(&[(0.0, 0.0), (1000.0, 0.0)]);
        let tracks = pts(&[(5.0, 0.0), (5000.0, 0.0)]);
        let d = |i: usize, j: usize| (truths[i].x - tracks[j].x).abs();
        let r = assign(&truths, &tracks, 100.0, 50.0, d);
        assert_eq!(r, vec![(0, 0, 5.0)]);
    }
}
