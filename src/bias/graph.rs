//! The sensor overlap graph: connected components, bridges and articulation
//! points (Tarjan), the algebraic connectivity and Fiedler vector of a
//! weighted Laplacian, and the splitting of a component into loosely coupled
//! sub-configurations (light links that hold parts together, small
//! algebraic connectivity relative to the typical edge weight with a weak
//! Fiedler cut). Pure graph code: knows nothing of sensors,
//! times or files.

use super::linalg;
use faer::Mat;

/// An undirected weighted edge between nodes `a < b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edge {
    pub a: usize,
    pub b: usize,
    pub w: f64,
}

/// Groups above this size get their Fiedler pair from Lanczos on the
/// grounded Cholesky factor instead of a dense eigen-decomposition.
pub const DENSE_EIGEN_MAX: usize = 160;

/// Adjacency lists: for each node, (neighbour, edge index), in edge order.
pub fn adjacency(n: usize, edges: &[Edge]) -> Vec<Vec<(usize, usize)>> {
    let mut adj = vec![Vec::new(); n];
    for (k, e) in edges.iter().enumerate() {
        adj[e.a].push((e.b, k));
        adj[e.b].push((e.a, k));
    }
    adj
}

/// Connected components over the edges for which `keep(edge index)` holds,
/// restricted to `nodes`. Each component sorted; components ordered by their
/// smallest node.
pub fn components_of(
    nodes: &[usize],
    adj: &[Vec<(usize, usize)>],
    keep: &dyn Fn(usize) -> bool,
) -> Vec<Vec<usize>> {
    let n = adj.len();
    let mut inset = vec![false; n];
    for &u in nodes {
        inset[u] = true;
    }
    let mut seen = vec![false; n];
    let mut sorted = nodes.to_vec();
    sorted.sort_unstable();
    let mut out = Vec::new();
    for &s in &sorted {
        if seen[s] {
            continue;
        }
        seen[s] = true;
        let mut comp = vec![s];
        let mut stack = vec![s];
        while let Some(u) = stack.pop() {
            for &(v, k) in &adj[u] {
                if inset[v] && !seen[v] && keep(k) {
                    seen[v] = true;
                    comp.push(v);
                    stack.push(v);
                }
            }
        }
        comp.sort_unstable();
        out.push(comp);
    }
    out
}

/// All connected components of the graph.
pub fn components(n: usize, edges: &[Edge]) -> Vec<Vec<usize>> {
    let adj = adjacency(n, edges);
    let nodes: Vec<usize> = (0..n).collect();
    components_of(&nodes, &adj, &|_| true)
}

/// Bridges and articulation points by Tarjan's low-link DFS (iterative, so
/// deep graphs do not overflow the stack), over edges where `keep` holds,
/// within `nodes`. Parallel edges are handled by edge index. Returns (sorted
/// bridge edge indices, sorted articulation points).
pub fn bridges_and_cuts(
    nodes: &[usize],
    adj: &[Vec<(usize, usize)>],
    keep: &dyn Fn(usize) -> bool,
) -> (Vec<usize>, Vec<usize>) {
    let n = adj.len();
    let mut inset = vec![false; n];
    for &u in nodes {
        inset[u] = true;
    }
    let mut disc = vec![usize::MAX; n];
    let mut low = vec![0usize; n];
    let mut timer = 0;
    let mut bridges = Vec::new();
    let mut is_cut = vec![false; n];
    let mut sorted = nodes.to_vec();
    sorted.sort_unstable();
    for &root in &sorted {
        if disc[root] != usize::MAX {
            continue;
        }
        // Frame: (node, parent edge, next adjacency position).
        let mut stack: Vec<(usize, usize, usize)> = vec![(root, usize::MAX, 0)];
        disc[root] = timer;
        low[root] = timer;
        timer += 1;
        let mut root_children = 0;
        while let Some(&mut (u, pe, ref mut pos)) = stack.last_mut() {
            if *pos < adj[u].len() {
                let (v, k) = adj[u][*pos];
                *pos += 1;
                if !inset[v] || !keep(k) || k == pe {
                    continue;
                }
                if disc[v] == usize::MAX {
                    disc[v] = timer;
                    low[v] = timer;
                    timer += 1;
                    if u == root {
                        root_children += 1;
                    }
                    stack.push((v, k, 0));
                } else {
                    low[u] = low[u].min(disc[v]);
                }
            } else {
                stack.pop();
                if let Some(&(p, _, _)) = stack.last() {
                    low[p] = low[p].min(low[u]);
                    if low[u] > disc[p] {
                        bridges.push(pe);
                    }
                    if p != root && low[u] >= disc[p] {
                        is_cut[p] = true;
                    }
                }
            }
        }
        if root_children > 1 {
            is_cut[root] = true;
        }
    }
    bridges.sort_unstable();
    let cuts = (0..n).filter(|&u| is_cut[u]).collect();
    (bridges, cuts)
}

/// Dense weighted Laplacian of the subgraph induced by `nodes` (in that
/// order) over the edges where `keep` holds.
pub fn laplacian(nodes: &[usize], edges: &[Edge], keep: &dyn Fn(usize) -> bool) -> Mat<f64> {
    let m = nodes.len();
    let mut pos = std::collections::BTreeMap::new();
    for (i, &u) in nodes.iter().enumerate() {
        pos.insert(u, i);
    }
    let mut l = Mat::<f64>::zeros(m, m);
    for (k, e) in edges.iter().enumerate() {
        if !keep(k) {
            continue;
        }
        if let (Some(&i), Some(&j)) = (pos.get(&e.a), pos.get(&e.b)) {
            l[(i, i)] += e.w;
            l[(j, j)] += e.w;
            l[(i, j)] -= e.w;
            l[(j, i)] -= e.w;
        }
    }
    l
}

/// Second smallest eigenvalue of a connected group's Laplacian and its
/// eigenvector (sign fixed: first non-negligible entry positive). Dense
/// eigen for small groups, else Lanczos on the pseudo-inverse through the
/// grounded Cholesky factor (the Fiedler pair is the pseudo-inverse's
/// dominant pair). `None` for a single node.
pub fn fiedler(l: &Mat<f64>) -> Option<(f64, Vec<f64>)> {
    let n = l.nrows();
    if n < 2 {
        return None;
    }
    let (lambda, mut v) = if n <= DENSE_EIGEN_MAX {
        let (vals, u) = linalg::sym_eigen(l)?;
        (
            vals[1].max(0.0),
            (0..n).map(|i| u[(i, 1)]).collect::<Vec<_>>(),
        )
    } else {
        match lanczos_fiedler(l) {
            Some(r) => r,
            None => {
                let (vals, u) = linalg::sym_eigen(l)?;
                (vals[1].max(0.0), (0..n).map(|i| u[(i, 1)]).collect())
            }
        }
    };
    if let Some(&first) = v.iter().find(|x| x.abs() > 1e-9) {
        if first < 0.0 {
            v.iter_mut().for_each(|x| *x = -*x);
        }
    }
    Some((lambda, v))
}

/// Grounded factor: Cholesky of `l` without its row and column `g`.
pub fn grounded_cholesky(l: &Mat<f64>, g: usize) -> Option<Mat<f64>> {
    let n = l.nrows();
    let idx: Vec<usize> = (0..n).filter(|&i| i != g).collect();
    let red = Mat::from_fn(n - 1, n - 1, |i, j| l[(idx[i], idx[j])]);
    let f = linalg::cholesky(&red)?;
    // A pivot tiny against the diagonal scale means the group is not
    // connected in floating point: let the caller use the rank-revealing path.
    let dmax = (0..n - 1).map(|i| red[(i, i)]).fold(0.0, f64::max);
    let ok = (0..n - 1).all(|i| f[(i, i)] * f[(i, i)] > 1e-13 * dmax);
    ok.then_some(f)
}

fn lanczos_fiedler(l: &Mat<f64>) -> Option<(f64, Vec<f64>)> {
    let n = l.nrows();
    let f = grounded_cholesky(l, 0)?;
    // y = L^+ x for x orthogonal to 1: solve grounded, then centre.
    let apply = |x: &[f64]| -> Vec<f64> {
        let mut b = Mat::from_fn(n - 1, 1, |i, _| x[i + 1]);
        linalg::cholesky_solve(&f, &mut b);
        let mut y: Vec<f64> = std::iter::once(0.0)
            .chain((0..n - 1).map(|i| b[(i, 0)]))
            .collect();
        let mean = y.iter().sum::<f64>() / n as f64;
        y.iter_mut().for_each(|v| *v -= mean);
        y
    };
    let k_max = (n - 1).min(80);
    let mut q: Vec<Vec<f64>> = Vec::new();
    // Deterministic start vector with no special symmetry.
    let mut x: Vec<f64> = (0..n)
        .map(|i| ((i as f64 * 0.618_033_988_75).fract() - 0.5) + 1e-3 * i as f64)
        .collect();
    let mean = x.iter().sum::<f64>() / n as f64;
    x.iter_mut().for_each(|v| *v -= mean);
    let nx = norm(&x);
    x.iter_mut().for_each(|v| *v /= nx);
    let mut alpha = Vec::new();
    let mut beta: Vec<f64> = Vec::new();
    let mut prev_theta = f64::NAN;
    q.push(x);
    for k in 0..k_max {
        let mut w = apply(&q[k]);
        let a = dot(&w, &q[k]);
        alpha.push(a);
        // Full re-orthogonalisation (twice) keeps the Ritz values clean.
        for _ in 0..2 {
            for qi in &q {
                let c = dot(&w, qi);
                w.iter_mut().zip(qi).for_each(|(wv, qv)| *wv -= c * qv);
            }
        }
        let b = norm(&w);
        let m = alpha.len();
        // The Ritz pair of the tridiagonal is checked every few steps only.
        if m % 4 != 0 && b > 1e-14 * a.abs() && k + 1 < k_max {
            beta.push(b);
            q.push(w.iter().map(|x| x / b).collect());
            continue;
        }
        let t = Mat::from_fn(m, m, |i, j| {
            if i == j {
                alpha[i]
            } else if i + 1 == j {
                beta[i]
            } else if j + 1 == i {
                beta[j]
            } else {
                0.0
            }
        });
        let (vals, u) = linalg::sym_eigen(&t)?;
        let theta = vals[m - 1];
        let converged = (theta - prev_theta).abs() <= 1e-11 * theta.abs()
            || b * u[(m - 1, m - 1)].abs() <= 1e-9 * theta.abs();
        prev_theta = theta;
        if converged || b <= 1e-14 * theta.abs() || k + 1 == k_max {
            if theta.is_nan() || theta <= 0.0 {
                return None;
            }
            let mut v = vec![0.0; n];
            for (j, qj) in q.iter().enumerate() {
                let c = u[(j, m - 1)];
                v.iter_mut().zip(qj).for_each(|(vv, qv)| *vv += c * qv);
            }
            let nv = norm(&v);
            v.iter_mut().for_each(|x| *x /= nv);
            return Some((1.0 / theta, v));
        }
        beta.push(b);
        q.push(w.iter().map(|x| x / b).collect());
    }
    None
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// Settings of the weak-link detection.
#[derive(Debug, Clone, Copy)]
pub struct SplitRules {
    /// An edge lighter than this fraction of the group's median edge weight
    /// is light; light edges whose removal splits the group are weak links.
    pub weak_link_ratio: f64,
    /// A group whose algebraic connectivity is below this fraction of its
    /// median edge weight is cut along its Fiedler vector (best ratio cut)
    /// when that cut weighs less than one median edge.
    pub min_relative_connectivity: f64,
}

/// One sub-configuration the time solver handles on its own.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// Node indices, sorted.
    pub members: Vec<usize>,
    /// Algebraic connectivity of the group's own Laplacian (0 for a single
    /// node).
    pub algebraic_connectivity: f64,
    /// Weak links cut to form this group (edge indices, sorted).
    pub weak_links: Vec<usize>,
}

impl Group {
    pub fn loosely_coupled(&self) -> bool {
        !self.weak_links.is_empty()
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len();
    if m % 2 == 1 {
        v[m / 2]
    } else {
        0.5 * (v[m / 2 - 1] + v[m / 2])
    }
}

/// Splits the graph into groups: connected components, then within each the
/// weak bridges and low-connectivity Fiedler cuts, recursively. Groups come
/// ordered by their smallest node; every node is in exactly one group.
pub fn split_groups(n: usize, edges: &[Edge], rules: &SplitRules) -> Vec<Group> {
    let adj = adjacency(n, edges);
    let mut cut = vec![false; edges.len()];
    let mut done: Vec<(Vec<usize>, f64)> = Vec::new();
    let mut todo: Vec<Vec<usize>> = vec![(0..n).collect()];
    while let Some(nodes) = todo.pop() {
        let comps = {
            let cut_ref = &cut;
            components_of(&nodes, &adj, &|k| !cut_ref[k])
        };
        if comps.len() > 1 {
            todo.extend(comps.into_iter().rev());
            continue;
        }
        let members = comps.into_iter().next().unwrap_or_default();
        if members.len() < 2 {
            done.push((members, 0.0));
            continue;
        }
        let mut inset = vec![false; n];
        members.iter().for_each(|&u| inset[u] = true);
        let inner: Vec<usize> = (0..edges.len())
            .filter(|&k| !cut[k] && inset[edges[k].a] && inset[edges[k].b])
            .collect();
        let typical = median(inner.iter().map(|&k| edges[k].w).collect());
        // Light links: without the edges lighter than weak_link_ratio times
        // the typical edge, does the group fall apart? Then the light edges
        // between the pieces are weak links (this covers light bridges and
        // sensors or clusters hanging on several light edges).
        let light = |k: usize| edges[k].w < rules.weak_link_ratio * typical;
        let pieces = {
            let cut_ref = &cut;
            components_of(&members, &adj, &|k| !cut_ref[k] && !light(k))
        };
        if pieces.len() > 1 {
            let mut piece = vec![usize::MAX; n];
            for (p, c) in pieces.iter().enumerate() {
                c.iter().for_each(|&u| piece[u] = p);
            }
            for &k in &inner {
                if piece[edges[k].a] != piece[edges[k].b] {
                    cut[k] = true;
                }
            }
            todo.push(members);
            continue;
        }
        let l = {
            let cut_ref = &cut;
            laplacian(&members, edges, &|k| !cut_ref[k])
        };
        let Some((lambda2, v)) = fiedler(&l) else {
            done.push((members, 0.0));
            continue;
        };
        if lambda2 >= rules.min_relative_connectivity * typical {
            done.push((members, lambda2));
            continue;
        }
        // Small algebraic connectivity: look for the cut along the Fiedler
        // vector; it is a weak link only if less than one typical edge's
        // weight holds the two sides together (a big mesh has a small
        // lambda2 too, but no weak cut).
        // Sweep cut along the Fiedler vector: the prefix of minimum ratio
        // cut `cut * m / (|S| |S'|)`, the quantity lambda2 relaxes
        // (conductance would never cut off a pendant sensor).
        let m = members.len();
        let mut order: Vec<usize> = (0..m).collect();
        order.sort_by(|&i, &j| v[i].total_cmp(&v[j]).then(i.cmp(&j)));
        let mut local = vec![usize::MAX; n];
        members.iter().enumerate().for_each(|(i, &u)| local[u] = i);
        let mut in_s = vec![false; m];
        let mut cut_w = 0.0;
        let mut best = (f64::INFINITY, 0usize);
        for (p, &i) in order.iter().enumerate().take(m - 1) {
            in_s[i] = true;
            for &(vn, k) in &adj[members[i]] {
                if cut[k] || local[vn] == usize::MAX || !inset[vn] {
                    continue;
                }
                let j = local[vn];
                if in_s[j] {
                    cut_w -= edges[k].w;
                } else {
                    cut_w += edges[k].w;
                }
            }
            let size = (p + 1) as f64;
            let phi = cut_w * m as f64 / (size * (m as f64 - size));
            if phi < best.0 {
                best = (phi, p);
            }
        }
        let best_cut = {
            let mut s = vec![false; m];
            order.iter().take(best.1 + 1).for_each(|&i| s[i] = true);
            inner
                .iter()
                .filter(|&&k| s[local[edges[k].a]] != s[local[edges[k].b]])
                .map(|&k| edges[k].w)
                .sum::<f64>()
        };
        if best_cut >= typical {
            done.push((members, lambda2));
            continue;
        }
        let side: Vec<bool> = {
            let mut s = vec![false; m];
            order.iter().take(best.1 + 1).for_each(|&i| s[i] = true);
            s
        };
        for &k in &inner {
            let (i, j) = (local[edges[k].a], local[edges[k].b]);
            if side[i] != side[j] {
                cut[k] = true;
            }
        }
        todo.push(members);
    }
    let mut groups: Vec<Group> = done
        .into_iter()
        .map(|(members, lambda)| {
            let mut inset = vec![false; n];
            members.iter().for_each(|&u| inset[u] = true);
            let weak_links = (0..edges.len())
                .filter(|&k| cut[k] && (inset[edges[k].a] || inset[edges[k].b]))
                .collect();
            Group {
                members,
                algebraic_connectivity: lambda,
                weak_links,
            }
        })
        .collect();
    groups.sort_by_key(|g| g.members[0]);
    groups
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn e(a: usize, b: usize, w: f64) -> Edge {
        Edge { a, b, w }
    }

    fn rules() -> SplitRules {
        SplitRules {
            weak_link_ratio: 0.1,
            min_relative_connectivity: 0.05,
        }
    }

    #[test]
    fn two_components_and_isolated() {
        let edges = vec![e(0, 1, 1.0), e(1, 2, 1.0), e(0, 2, 1.0), e(3, 4, 2.0)];
        let c = components(6, &edges);
        assert_eq!(c, vec![vec![0, 1, 2], vec![3, 4], vec![5]]);
        let g = split_groups(6, &edges, &rules());
        assert_eq!(g.len(), 3);
        assert!(g.iter().all(|g| !g.loosely_coupled()));
        assert!((g[0].algebraic_connectivity - 3.0).abs() < 1e-9);
        assert!((g[1].algebraic_connectivity - 4.0).abs() < 1e-9);
    }

    #[test]
    fn weak_pendant_is_split_off() {
        // Triangle 0-1-2 (weight 10) with sensor 3 hanging on two light edges:
        // no bridge, but the algebraic connectivity is small.
        let edges = vec![
            e(0, 1, 10.0),
            e(1, 2, 10.0),
            e(0, 2, 10.0),
            e(2, 3, 0.1),
            e(1, 3, 0.1),
        ];
        let g = split_groups(4, &edges, &rules());
        assert_eq!(g.len(), 2);
        assert_eq!(g[0].members, vec![0, 1, 2]);
        assert_eq!(g[1].members, vec![3]);
        assert_eq!(g[1].weak_links, vec![3, 4]);
        assert!(g[0].loosely_coupled() && g[1].loosely_coupled());
    }

    #[test]
    fn light_bridge_between_clusters() {
        let mut edges = vec![];
        for (a, b) in [(0, 1), (1, 2), (0, 2), (3, 4), (4, 5), (3, 5)] {
            edges.push(e(a, b, 5.0));
        }
        edges.push(e(2, 3, 0.2));
        let g = split_groups(6, &edges, &rules());
        assert_eq!(g.len(), 2);
        assert_eq!(g[0].weak_links, vec![6]);
        // A heavy bridge is not weak.
        edges[6].w = 5.0;
        let g = split_groups(6, &edges, &rules());
        assert_eq!(g.len(), 1);
    }

    #[test]
    fn big_mesh_is_not_loosely_coupled() {
        // A 20 x 20 grid has lambda2 ~ 0.025 w, far below 0.05 w, but no
        // weak cut; a sensor on two light edges is still found.
        let side = 20;
        let mut edges = vec![];
        for i in 0..side * side {
            if i % side + 1 < side {
                edges.push(e(i, i + 1, 1.0));
            }
            if i + side < side * side {
                edges.push(e(i, i + side, 1.0));
            }
        }
        let n = side * side;
        let g = split_groups(n, &edges, &rules());
        assert_eq!(g.len(), 1);
        assert!(!g[0].loosely_coupled());
        assert!(g[0].algebraic_connectivity < 0.05);
        edges.push(e(5, n, 0.03));
        edges.push(e(17, n, 0.03));
        let g = split_groups(n + 1, &edges, &rules());
        assert_eq!(g.len(), 2);
        assert_eq!(g[1].members, vec![n]);
        assert_eq!(g[1].weak_links.len(), 2);
    }

    #[test]
    fn lanczos_matches_dense() {
        // A ring with chords, bigger than the dense limit.
        let n = DENSE_EIGEN_MAX + 40;
        let mut edges = vec![];
        for i in 0..n {
            edges.push(e(
                i.min((i + 1) % n),
                i.max((i + 1) % n),
                1.0 + (i % 7) as f64,
            ));
            if i % 5 == 0 {
                let j = (i + n / 3) % n;
                edges.push(e(i.min(j), i.max(j), 0.5));
            }
        }
        let nodes: Vec<usize> = (0..n).collect();
        let l = laplacian(&nodes, &edges, &|_| true);
        let (lam, v) = fiedler(&l).unwrap();
        let (vals, _) = linalg::sym_eigen(&l).unwrap();
        assert!(
            (lam - vals[1]).abs() < 1e-8 * vals[1].max(1.0),
            "{lam} vs {}",
            vals[1]
        );
        // Rayleigh quotient check of the vector.
        let lv: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| l[(i, j)] * v[j]).sum())
            .collect();
        let rq = dot(&lv, &v) / dot(&v, &v);
        assert!((rq - vals[1]).abs() < 1e-6 * vals[1].max(1.0));
    }

    fn brute_bridges(n: usize, edges: &[Edge]) -> Vec<usize> {
        let base = components(n, edges).len();
        (0..edges.len())
            .filter(|&k| {
                let rest: Vec<Edge> = edges
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != k)
                    .map(|(_, e)| *e)
                    .collect();
                components(n, &rest).len() > base
            })
            .collect()
    }

    fn brute_cuts(n: usize, edges: &[Edge]) -> Vec<usize> {
        let base = components(n, edges).len();
        (0..n)
            .filter(|&u| {
                let has_edge = edges.iter().any(|e| e.a == u || e.b == u);
                if !has_edge {
                    return false;
                }
                let rest: Vec<Edge> = edges
                    .iter()
                    .filter(|e| e.a != u && e.b != u)
                    .copied()
                    .collect();
                // Removing u removes one node; count components among the others.
                let nodes: Vec<usize> = (0..n).filter(|&v| v != u).collect();
                let adj = adjacency(n, &rest);
                components_of(&nodes, &adj, &|_| true).len() > base
            })
            .collect()
    }

    proptest! {
        #[test]
        fn bridges_match_brute_force(n in 2usize..12, raw in prop::collection::vec((0usize..12, 0usize..12), 0..20)) {
            let edges: Vec<Edge> = raw
                .into_iter()
                .map(|(a, b)| (a % n, b % n))
                .filter(|(a, b)| a != b)
                .map(|(a, b)| e(a.min(b), a.max(b), 1.0))
                .collect();
            let adj = adjacency(n, &edges);
            let nodes: Vec<usize> = (0..n).collect();
            let (br, cuts) = bridges_and_cuts(&nodes, &adj, &|_| true);
            prop_assert_eq!(br, brute_bridges(n, &edges));
            prop_assert_eq!(cuts, brute_cuts(n, &edges));
        }

        #[test]
        fn groups_partition_nodes(n in 1usize..14, raw in prop::collection::vec((0usize..14, 0usize..14, 0.01f64..10.0), 0..30)) {
            let edges: Vec<Edge> = raw
                .into_iter()
                .map(|(a, b, w)| (a % n, b % n, w))
                .filter(|(a, b, _)| a != b)
                .map(|(a, b, w)| e(a.min(b), a.max(b), w))
                .collect();
            let g = split_groups(n, &edges, &rules());
            let mut all: Vec<usize> = g.iter().flat_map(|g| g.members.clone()).collect();
            all.sort_unstable();
            prop_assert_eq!(all, (0..n).collect::<Vec<_>>());
            // Groups refine the components.
            let comps = components(n, &edges);
            for grp in &g {
                prop_assert!(comps.iter().any(|c| grp.members.iter().all(|m| c.contains(m))));
            }
        }
    }
}
