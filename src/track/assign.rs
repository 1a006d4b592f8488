//! Global-nearest-neighbour assignment of one sensor batch's plots to
//! tracks: the gated pairs are split into independent clusters (connected
//! components of the plot-track graph) and each cluster is solved optimally
//! with `lsap`. Pure combinatorics on costs; must not know filters.

/// A gated, permitted plot-track pairing and its cost (lower is better).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Edge {
    pub plot: usize,
    pub track: usize,
    pub cost: f64,
}

/// A cost no real pairing reaches: marks a forbidden cell of the matrix.
const FORBIDDEN: f64 = 1e12;

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// For each of `n_plots` plots, the index into `edges` of its assigned
/// pairing, or `None`. Each plot and each track appear in at most one
/// assignment; the total cost is minimal, leaving a plot unassigned costs
/// `miss_cost` (edges costing more are never chosen). Deterministic: the
/// result depends only on the inputs' order.
pub(super) fn assign(
    n_plots: usize,
    n_tracks: usize,
    edges: &[Edge],
    miss_cost: f64,
) -> Vec<Option<usize>> {
    let mut result = vec![None; n_plots];
    if edges.is_empty() {
        return result;
    }
    // Most sensor batches hold one plot: its optimum is its cheapest edge
    // when that is unique (a tie goes through the general solver, so the
    // tie-break stays the solver's).
    let plot0 = edges[0].plot;
    if edges.iter().all(|e| e.plot == plot0) {
        let mut best = 0;
        let mut tie = false;
        for (k, e) in edges.iter().enumerate().skip(1) {
            if e.cost < edges[best].cost {
                best = k;
                tie = false;
            } else if e.cost == edges[best].cost {
                tie = true;
            }
        }
        tie |= edges.iter().any(|e| e.cost.is_nan());
        if !tie {
            if edges[best].cost < miss_cost {
                result[plot0] = Some(best);
            }
            return result;
        }
    }
    let n = n_plots + n_tracks;
    let mut parent: Vec<usize> = (0..n).collect();
    for e in edges {
        let (a, b) = (
            find(&mut parent, e.plot),
            find(&mut parent, n_plots + e.track),
        );
        if a != b {
            // The smaller index becomes the root: independent of edge order.
            let (lo, hi) = if a < b { (a, b) } else { (b, a) };
            parent[hi] = lo;
        }
    }
    // Edges grouped by cluster root, clusters in order of their root.
    let mut by_root: Vec<(usize, usize)> = edges
        .iter()
        .enumerate()
        .map(|(k, e)| (find(&mut parent, e.plot), k))
        .collect();
    by_root.sort_unstable();
    let mut start = 0;
    while start < by_root.len() {
        let root = by_root[start].0;
        let mut end = start;
        while end < by_root.len() && by_root[end].0 == root {
            end += 1;
        }
        let cluster: Vec<usize> = by_root[start..end].iter().map(|&(_, k)| k).collect();
        solve_cluster(edges, &cluster, miss_cost, &mut result);
        start = end;
    }
    result
}

fn solve_cluster(edges: &[Edge], cluster: &[usize], miss_cost: f64, result: &mut [Option<usize>]) {
    if cluster.len() == 1 {
        let k = cluster[0];
        if edges[k].cost < miss_cost {
            result[edges[k].plot] = Some(k);
        }
        return;
    }
    let mut plots: Vec<usize> = cluster.iter().map(|&k| edges[k].plot).collect();
    plots.sort_unstable();
    plots.dedup();
    let mut tracks: Vec<usize> = cluster.iter().map(|&k| edges[k].track).collect();
    tracks.sort_unstable();
    tracks.dedup();
    let (np, nt) = (plots.len(), tracks.len());
    // Columns: the tracks, then one "unassigned" column per plot.
    let nc = nt + np;
    let mut cost = vec![FORBIDDEN; np * nc];
    let mut edge_at = vec![usize::MAX; np * nt];
    for &k in cluster {
        let e = &edges[k];
        let r = plots.binary_search(&e.plot).expect("plot of cluster");
        let c = tracks.binary_search(&e.track).expect("track of cluster");
        // Duplicate pairs keep the cheaper (then the first) edge.
        if e.cost < cost[r * nc + c] {
            cost[r * nc + c] = e.cost;
            edge_at[r * nt + c] = k;
        }
    }
    for r in 0..np {
        cost[r * nc + nt + r] = miss_cost;
    }
    match lsap::solve(np, nc, &cost, false) {
        Ok((rows, cols)) => {
            for (r, c) in rows.into_iter().zip(cols) {
                if c < nt && cost[r * nc + c] < miss_cost {
                    result[plots[r]] = Some(edge_at[r * nt + c]);
                }
            }
        }
        Err(_) => {
            // Cannot happen with finite costs and a miss column per row;
            // fall back to greedy cheapest-first so no plot is lost.
            let mut order: Vec<usize> = cluster.to_vec();
            order.sort_by(|&a, &b| edges[a].cost.total_cmp(&edges[b].cost).then(a.cmp(&b)));
            let mut used_t = vec![false; nt];
            for k in order {
                let e = &edges[k];
                let c = tracks.binary_search(&e.track).expect("track of cluster");
                if result[e.plot].is_none() && !used_t[c] && e.cost < miss_cost {
                    result[e.plot] = Some(k);
                    used_t[c] = true;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn e(plot: usize, track: usize, cost: f64) -> Edge {
        Edge { plot, track, cost }
    }

    #[test]
    fn global_beats_greedy() {
        // Greedy would give plot 0 track 0 (cost 1) and leave plot 1 with
        // track 1 at cost 10; optimal is 0-1 (2) + 1-0 (3).
        let edges = [e(0, 0, 1.0), e(0, 1, 2.0), e(1, 0, 3.0), e(1, 1, 10.0)];
        let a = assign(2, 2, &edges, 13.8);
        assert_eq!(a, vec![Some(1), Some(2)]);
    }

    #[test]
    fn more_plots_than_tracks_leaves_one_out() {
        let edges = [e(0, 0, 5.0), e(1, 0, 1.0), e(2, 0, 3.0)];
        assert_eq!(assign(3, 1, &edges, 13.8), vec![None, Some(1), None]);
    }

    #[test]
    fn independent_clusters() {
        let edges = [e(0, 0, 1.0), e(1, 1, 2.0), e(2, 1, 1.0)];
        assert_eq!(
            assign(4, 2, &edges, 13.8),
            vec![Some(0), None, Some(2), None]
        );
    }

    fn brute(n_plots: usize, n_tracks: usize, edges: &[Edge], miss: f64) -> f64 {
        // Minimal total cost over every partial matching, by recursion.
        fn rec(i: usize, n: usize, used: &mut Vec<bool>, edges: &[Edge], miss: f64) -> f64 {
            if i == n {
                return 0.0;
            }
            let mut best = miss + rec(i + 1, n, used, edges, miss);
            for e in edges.iter().filter(|e| e.plot == i) {
                if !used[e.track] && e.cost < miss {
                    used[e.track] = true;
                    best = best.min(e.cost + rec(i + 1, n, used, edges, miss));
                    used[e.track] = false;
                }
            }
            best
        }
        rec(0, n_plots, &mut vec![false; n_tracks], edges, miss)
    }

    /// The general path (clusters and lsap) on its own.
    fn general(n_plots: usize, edges: &[Edge], miss: f64) -> Vec<Option<usize>> {
        let mut result = vec![None; n_plots];
        let all: Vec<usize> = (0..edges.len()).collect();
        solve_cluster(edges, &all, miss, &mut result);
        result
    }

    proptest! {
        /// The one-plot shortcut gives what the solver gives, ties and
        /// duplicate pairs included (costs on a coarse grid to make ties).
        #[test]
        fn one_plot_shortcut_matches_solver(
            raw in proptest::collection::vec((0usize..4, 0u32..8), 1..8)
        ) {
            let edges: Vec<Edge> = raw
                .into_iter()
                .map(|(t, c)| e(0, t, f64::from(c) * 2.5))
                .collect();
            let miss = 13.8;
            let fast = assign(1, 4, &edges, miss);
            let slow = general(1, &edges, miss);
            // Same plot outcome and, when assigned, the same track at the
            // same cost (equal-cost duplicates may differ only in index).
            prop_assert_eq!(fast[0].is_some(), slow[0].is_some());
            if let (Some(a), Some(b)) = (fast[0], slow[0]) {
                prop_assert_eq!(edges[a].cost, edges[b].cost);
                prop_assert_eq!(edges[a].track, edges[b].track);
            }
        }

        #[test]
        fn matches_brute_force(
            raw in proptest::collection::vec((0usize..4, 0usize..4, 0.0f64..20.0), 0..12)
        ) {
            let mut seen = std::collections::BTreeSet::new();
            let edges: Vec<Edge> = raw
                .into_iter()
                .filter(|(p, t, _)| seen.insert((*p, *t)))
                .map(|(p, t, c)| e(p, t, c))
                .collect();
            let miss = 13.8;
            let a = assign(4, 4, &edges, miss);
            let mut total = 0.0;
            let mut used = [false; 4];
            for (p, k) in a.iter().enumerate() {
                match k {
                    Some(k) => {
                        prop_assert_eq!(edges[*k].plot, p);
                        prop_assert!(!used[edges[*k].track]);
                        used[edges[*k].track] = true;
                        total += edges[*k].cost;
                    }
                    None => total += miss,
                }
            }
            let best = brute(4, 4, &edges, miss);
            prop_assert!((total - best).abs() < 1e-9, "got {} best {}", total, best);
        }
    }
}
