//! The sensor overlap graph: connected components, bridges and articulation
//! points (Tarjan), the algebraic connectivity and Fiedler vector of a
//! weighted Laplacian (dense eigen, or Lanczos on the sparse grounded
//! factor), and the splitting of a component into loosely coupled
//! sub-configurations (a sensor or cluster whose links to the rest weigh
//! little against the group's median sensor strength, found among the
//! pieces left without light edges and along the Fiedler vector). Pure
//! graph code: knows nothing of sensors, times or files.

use super::linalg;
use faer::Mat;
use serde::{Deserialize, Serialize};

/// An undirected weighted edge between nodes `a < b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edge {
    pub a: usize,
    pub b: usize,
    pub w: f64,
}

/// Groups above this size get their Fiedler pair from Lanczos on the
/// sparse grounded factor instead of a dense eigen-decomposition.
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
/// eigenvector (sign fixed: first non-negligible entry positive), for `m`
/// nodes and `edges` in local indices. Dense eigen for groups of at most
/// `dense_max` nodes, else Lanczos on the pseudo-inverse through the sparse
/// grounded factor (the Fiedler pair is the pseudo-inverse's dominant
/// pair), falling back to the dense eigen if that fails. `None` for a
/// single node.
pub fn fiedler(m: usize, edges: &[Edge], dense_max: usize) -> Option<(f64, Vec<f64>)> {
    if m < 2 {
        return None;
    }
    let dense = |edges: &[Edge]| -> Option<(f64, Vec<f64>)> {
        let nodes: Vec<usize> = (0..m).collect();
        let l = laplacian(&nodes, edges, &|_| true);
        let (vals, u) = linalg::sym_eigen(&l)?;
        Some((vals[1].max(0.0), (0..m).map(|i| u[(i, 1)]).collect()))
    };
    let (lambda, mut v) = if m <= dense_max {
        dense(edges)?
    } else {
        match lanczos_fiedler(m, edges) {
            Some(r) => r,
            None => dense(edges)?,
        }
    };
    if let Some(&first) = v.iter().find(|x| x.abs() > 1e-9) {
        if first < 0.0 {
            v.iter_mut().for_each(|x| *x = -*x);
        }
    }
    Some((lambda, v))
}

/// Relative pivot below which a grounded Laplacian counts as singular (the
/// group is not connected in floating point): the caller then takes the
/// rank-revealing dense path.
pub const GROUNDED_PIVOT_TOL: f64 = 1e-13;

/// Sparse `L D L^T` of the Laplacian of `m` nodes over `edges` (local
/// indices) without row and column `g` (grounded at `g`); reduced index of
/// node `i` is `i` below `g`, `i - 1` above. `None` when a pivot is tiny.
pub fn grounded_ldl(m: usize, edges: &[Edge], g: usize) -> Option<linalg::SparseLdl> {
    let red = |i: usize| if i < g { i } else { i - 1 };
    let mut diag = vec![0.0; m - 1];
    let mut off = Vec::with_capacity(edges.len());
    for e in edges {
        if e.a != g {
            diag[red(e.a)] += e.w;
        }
        if e.b != g {
            diag[red(e.b)] += e.w;
        }
        if e.a != g && e.b != g && e.a != e.b {
            off.push((red(e.a), red(e.b), -e.w));
        }
    }
    linalg::SparseLdl::factor(&diag, &off, GROUNDED_PIVOT_TOL)
}

fn lanczos_fiedler(n: usize, edges: &[Edge]) -> Option<(f64, Vec<f64>)> {
    let f = grounded_ldl(n, edges, 0)?;
    // y = L^+ x for x orthogonal to 1: solve grounded, then centre.
    let apply = |x: &[f64]| -> Vec<f64> {
        let b = f.solve(&x[1..]);
        let mut y: Vec<f64> = std::iter::once(0.0).chain(b).collect();
        let mean = y.iter().sum::<f64>() / n as f64;
        y.iter_mut().for_each(|v| *v -= mean);
        y
    };
    let k_max = (n - 1).min(80);
    // Deterministic pseudo-random vectors (SplitMix64): no symmetry of the
    // graph can make them orthogonal to the Fiedler vector, as a regular
    // sequence can; orthogonal to 1 and to `q`, normalised.
    let mut state = 0x9E37_79B9_7F4A_7C15u64 ^ n as u64;
    let mut fresh = |q: &[Vec<f64>]| -> Option<Vec<f64>> {
        let mut x: Vec<f64> = (0..n)
            .map(|_| {
                state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
                let mut z = state;
                z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
                z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
                z ^= z >> 31;
                (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            })
            .collect();
        orthogonalise(&mut x, q);
        let nx = norm(&x);
        (nx > 1e-8).then(|| x.iter().map(|v| v / nx).collect())
    };
    let mut q: Vec<Vec<f64>> = vec![fresh(&[])?];
    let mut alpha = Vec::new();
    let mut beta: Vec<f64> = Vec::new();
    let mut prev_theta = f64::NAN;
    for k in 0..k_max {
        let mut w = apply(&q[k]);
        let a = dot(&w, &q[k]);
        alpha.push(a);
        orthogonalise(&mut w, &q);
        let b = norm(&w);
        let m = alpha.len();
        let full = m + 1 == n;
        // An invariant subspace: its Ritz values are exact but it may miss
        // the Fiedler vector; go on with a fresh direction (beta = 0).
        let breakdown = b <= 1e-12 * a.abs();
        if full || m % 4 == 0 || k + 1 == k_max {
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
            let converged = !breakdown
                && ((theta - prev_theta).abs() <= 1e-11 * theta.abs()
                    || b * u[(m - 1, m - 1)].abs() <= 1e-9 * theta.abs());
            prev_theta = theta;
            if full || converged {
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
        }
        if breakdown {
            beta.push(0.0);
            q.push(fresh(&q)?);
        } else {
            beta.push(b);
            q.push(w.iter().map(|x| x / b).collect());
        }
    }
    // Not converged within k_max steps: the caller uses the dense eigen.
    None
}

/// Removes from `w` its components along 1 and along the orthonormal `q`,
/// twice (full re-orthogonalisation keeps the Ritz values clean; the
/// operator is L^+ only on the complement of 1).
fn orthogonalise(w: &mut [f64], q: &[Vec<f64>]) {
    let n = w.len() as f64;
    for _ in 0..2 {
        let mean = w.iter().sum::<f64>() / n;
        w.iter_mut().for_each(|v| *v -= mean);
        for qi in q {
            let c = dot(w, qi);
            w.iter_mut().zip(qi).for_each(|(wv, qv)| *wv -= c * qv);
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// Settings of the weak-link detection. Both are fractions of the group's
/// median sensor strength (a sensor's strength is the sum of its pair
/// weights in the group: the information that fixes its clock relative to
/// the others, its offset's variance being about 1 / strength). Absolute
/// pair weights grow with the number of common plots, so only such
/// relative measures can tell a small overlap zone from a large one. A
/// section of `BiasConfig`, flattened into its `bias` object.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct SplitRules {
    /// A part of a group (a sensor or a cluster) whose links to the rest
    /// weigh less than this fraction of the median strength is loosely
    /// coupled and split off: its common clock offset relative to the rest
    /// would be known more than `1 / sqrt(ratio)` times worse than a
    /// typical sensor's offset (default 0.1: 3.2 times).
    pub weak_link_ratio: f64,
    /// The Fiedler sweep cut is searched only when the algebraic
    /// connectivity is below this fraction of the median strength. A weak
    /// cut (weight `c < ratio * s`) bounds `lambda2 <= c m / (|S| |S'|) <=
    /// 2 c`, so any value `>= 2 * weak_link_ratio` misses none; smaller
    /// values only skip the sweep on well-knit groups (default 0.2).
    pub min_relative_connectivity: f64,
}

impl Default for SplitRules {
    fn default() -> Self {
        SplitRules {
            weak_link_ratio: 0.1,
            min_relative_connectivity: 0.2,
        }
    }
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
    /// Split off its connected component's core (the component's largest
    /// group, which keeps the name of the well-connected one).
    pub split_off: bool,
}

impl Group {
    /// Hangs on the rest of its component by weak links only (CONTRACT
    /// section 4: the group it was split from names the same links but is
    /// not loosely coupled).
    pub fn loosely_coupled(&self) -> bool {
        self.split_off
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
/// loosely coupled parts (a sensor or cluster whose links to the rest weigh
/// less than `weak_link_ratio` times the group's median sensor strength),
/// found among the pieces left when the edges lighter than that are
/// removed and along the Fiedler vector, recursively. Groups come ordered
/// by their smallest node; every node is in exactly one group.
pub fn split_groups(n: usize, edges: &[Edge], rules: &SplitRules) -> Vec<Group> {
    let adj = adjacency(n, edges);
    let mut cut = vec![false; edges.len()];
    let mut done: Vec<(Vec<usize>, f64)> = Vec::new();
    let mut todo: Vec<Vec<usize>> = vec![(0..n).collect()];
    let mut local = vec![usize::MAX; n];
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
        match split_piece(&members, edges, &adj, &mut cut, &mut local, rules) {
            Some(l2) => done.push((members, l2)),
            None => todo.push(members),
        }
    }
    let mut groups = groups_of(done, n, edges, &cut);
    groups.sort_by_key(|g| g.members[0]);
    mark_split_off(&mut groups, n, &adj);
    groups
}

/// One connected piece of the graph under examination: its uncut edges
/// (indices into the graph's edges, sorted), the same between local node
/// indices, its median sensor strength and the weak-link threshold.
struct Piece {
    inner: Vec<usize>,
    ledges: Vec<Edge>,
    s_med: f64,
    thr: f64,
}

/// Cuts the weak links of one connected piece (`members`, sorted): `None`
/// when it cut some, so the piece falls apart and is looked at again;
/// else the piece is a group, with its algebraic connectivity. `local` is
/// all `usize::MAX` on entry and on return.
fn split_piece(
    members: &[usize],
    edges: &[Edge],
    adj: &[Vec<(usize, usize)>],
    cut: &mut [bool],
    local: &mut [usize],
    rules: &SplitRules,
) -> Option<f64> {
    let m = members.len();
    members.iter().enumerate().for_each(|(i, &u)| local[u] = i);
    let piece = Piece::new(members, edges, adj, cut, local, rules);
    let split = piece.cut_at_spanning_levels(m, cut);
    // Else the best ratio cut along the Fiedler vector (a cluster held
    // by several light edges that are, piece by piece, not weak).
    let lambda2 = if split {
        None
    } else {
        piece.cut_along_fiedler(m, rules, cut)
    };
    members.iter().for_each(|&u| local[u] = usize::MAX);
    lambda2
}

impl Piece {
    /// The piece's uncut edges and strengths; `local` holds the members'
    /// local indices.
    fn new(
        members: &[usize],
        edges: &[Edge],
        adj: &[Vec<(usize, usize)>],
        cut: &[bool],
        local: &[usize],
        rules: &SplitRules,
    ) -> Piece {
        let m = members.len();
        let mut inner: Vec<usize> = members
            .iter()
            .flat_map(|&u| adj[u].iter().map(|&(_, k)| k))
            .filter(|&k| {
                !cut[k] && local[edges[k].a] != usize::MAX && local[edges[k].b] != usize::MAX
            })
            .collect();
        inner.sort_unstable();
        inner.dedup();
        let ledges: Vec<Edge> = inner
            .iter()
            .map(|&k| Edge {
                a: local[edges[k].a],
                b: local[edges[k].b],
                w: edges[k].w,
            })
            .collect();
        let mut strength = vec![0.0; m];
        for e in &ledges {
            strength[e.a] += e.w;
            strength[e.b] += e.w;
        }
        let s_med = median(strength);
        let thr = rules.weak_link_ratio * s_med;
        Piece {
            inner,
            ledges,
            s_med,
            thr,
        }
    }

    /// Cuts the edges leaving every part of the partition `side` (values
    /// in 0..parts) that is linked to the rest by less than `thr`.
    fn cut_weak(&self, side: &[usize], parts: usize, cut: &mut [bool]) -> bool {
        let mut c = vec![0.0; parts];
        for e in &self.ledges {
            let (p, q) = (side[e.a], side[e.b]);
            if p != q {
                c[p] += e.w;
                c[q] += e.w;
            }
        }
        let mut any = false;
        for (&k, e) in self.inner.iter().zip(&self.ledges) {
            let (p, q) = (side[e.a], side[e.b]);
            if p != q && (c[p] < self.thr || c[q] < self.thr) {
                cut[k] = true;
                any = true;
            }
        }
        any
    }

    /// The first candidates: the pieces left without the edges up to a
    /// level t, for the levels t (below the threshold) at which the group
    /// falls apart, lightest first: the maximum spanning tree's edges. A
    /// part linked by less than the threshold is linked by such edges
    /// only; taking the lightest level first keeps a weakly attached
    /// cluster whole, its inner links judged later against its own
    /// strengths. True if it cut.
    fn cut_at_spanning_levels(&self, m: usize, cut: &mut [bool]) -> bool {
        for t in spanning_levels(m, &self.ledges, self.thr) {
            let side = pieces_above(m, &self.ledges, t);
            let parts = side.iter().max().map_or(0, |&p| p + 1);
            if parts > 1 && self.cut_weak(&side, parts, cut) {
                return true;
            }
        }
        false
    }

    /// The sweep cut along the Fiedler vector when the algebraic
    /// connectivity is low: `None` if it cut, else the algebraic
    /// connectivity (0 when the eigen-solve gave none).
    fn cut_along_fiedler(&self, m: usize, rules: &SplitRules, cut: &mut [bool]) -> Option<f64> {
        match fiedler(m, &self.ledges, DENSE_EIGEN_MAX) {
            None => Some(0.0),
            Some((l2, _)) if l2 >= rules.min_relative_connectivity * self.s_med => Some(l2),
            Some((l2, v)) => {
                (!self.cut_weak(&sweep_cut(m, &self.ledges, &v), 2, cut)).then_some(l2)
            }
        }
    }
}

/// The finished pieces as groups (unsorted), each naming the cut links
/// that touch it.
fn groups_of(done: Vec<(Vec<usize>, f64)>, n: usize, edges: &[Edge], cut: &[bool]) -> Vec<Group> {
    done.into_iter()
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
                split_off: false,
            }
        })
        .collect()
}

/// Per connected component the core is its one largest group; every
/// other group of the component was split off. Where two groups tie for
/// the most members there is no core that does not depend on the
/// sensors' labels, and all of them are split off.
fn mark_split_off(groups: &mut [Group], n: usize, adj: &[Vec<(usize, usize)>]) {
    let all: Vec<usize> = (0..n).collect();
    let comps = components_of(&all, adj, &|_| true);
    let mut comp_of = vec![0usize; n];
    for (c, nodes) in comps.iter().enumerate() {
        nodes.iter().for_each(|&u| comp_of[u] = c);
    }
    // Per component: (largest size, its group if unique).
    let mut core: Vec<(usize, Option<usize>)> = vec![(0, None); comps.len()];
    for (gi, g) in groups.iter().enumerate() {
        let c = &mut core[comp_of[g.members[0]]];
        let m = g.members.len();
        if m > c.0 {
            *c = (m, Some(gi));
        } else if m == c.0 {
            c.1 = None;
        }
    }
    for gi in 0..groups.len() {
        let c = comp_of[groups[gi].members[0]];
        groups[gi].split_off = core[c].1 != Some(gi);
    }
}

/// The weights below `thr` of a maximum spanning forest's edges (Kruskal,
/// heaviest first, ties by index), ascending and deduplicated: the levels
/// at which removing the edges up to the level splits the graph further.
fn spanning_levels(m: usize, ledges: &[Edge], thr: f64) -> Vec<f64> {
    let mut order: Vec<usize> = (0..ledges.len()).collect();
    order.sort_by(|&i, &j| ledges[j].w.total_cmp(&ledges[i].w).then(i.cmp(&j)));
    let mut dsu = Dsu::new(m);
    let mut levels: Vec<f64> = order
        .into_iter()
        .filter(|&k| dsu.union(ledges[k].a, ledges[k].b) && ledges[k].w < thr)
        .map(|k| ledges[k].w)
        .collect();
    levels.sort_by(f64::total_cmp);
    levels.dedup();
    levels
}

/// Piece index of every node over the edges heavier than `t`, pieces
/// numbered by their smallest node.
fn pieces_above(m: usize, ledges: &[Edge], t: f64) -> Vec<usize> {
    let mut dsu = Dsu::new(m);
    for e in ledges.iter().filter(|e| e.w > t) {
        dsu.union(e.a, e.b);
    }
    let mut id = vec![usize::MAX; m];
    let mut next = 0;
    (0..m)
        .map(|i| {
            let r = dsu.find(i);
            if id[r] == usize::MAX {
                id[r] = next;
                next += 1;
            }
            id[r]
        })
        .collect()
}

/// Union-find with path halving.
struct Dsu(Vec<usize>);

impl Dsu {
    fn new(n: usize) -> Dsu {
        Dsu((0..n).collect())
    }
    fn find(&mut self, mut x: usize) -> usize {
        while self.0[x] != x {
            self.0[x] = self.0[self.0[x]];
            x = self.0[x];
        }
        x
    }
    /// Joins the sets of `a` and `b`; false if they were one already.
    fn union(&mut self, a: usize, b: usize) -> bool {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra == rb {
            return false;
        }
        self.0[ra.max(rb)] = ra.min(rb);
        true
    }
}

/// The prefix of the nodes sorted by the Fiedler vector `v` with the
/// minimum ratio cut `cut * m / (|S| |S'|)`, the quantity lambda2 relaxes
/// (conductance would never cut off a pendant sensor); `side[i]` is 1 in
/// the prefix, 0 outside.
fn sweep_cut(m: usize, ledges: &[Edge], v: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&i, &j| v[i].total_cmp(&v[j]).then(i.cmp(&j)));
    let mut ladj = vec![Vec::new(); m];
    for e in ledges {
        ladj[e.a].push((e.b, e.w));
        ladj[e.b].push((e.a, e.w));
    }
    let mut in_s = vec![false; m];
    let mut cut_w = 0.0;
    let mut best = (f64::INFINITY, 0usize);
    for (p, &i) in order.iter().enumerate().take(m - 1) {
        in_s[i] = true;
        for &(j, w) in &ladj[i] {
            if in_s[j] {
                cut_w -= w;
            } else {
                cut_w += w;
            }
        }
        let size = (p + 1) as f64;
        let phi = cut_w * m as f64 / (size * (m as f64 - size));
        if phi < best.0 {
            best = (phi, p);
        }
    }
    let mut side = vec![0; m];
    order.iter().take(best.1 + 1).for_each(|&i| side[i] = 1);
    side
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
            min_relative_connectivity: 0.2,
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
        assert_eq!(g[0].weak_links, vec![3, 4]);
        assert!(!g[0].loosely_coupled() && g[1].loosely_coupled());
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
        let (lam, v) = fiedler(n, &edges, DENSE_EIGEN_MAX).unwrap();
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

    /// The pair weights of the committed sample's audit (report.json):
    /// five well-overlapping radars and R6 with a small overlap zone. R6's
    /// links (146 + 16 + 179) are each of the order of a light edge but
    /// sum to 4 % of the median sensor strength (8200).
    fn sample_like() -> Vec<Edge> {
        vec![
            e(0, 1, 3242.0),
            e(0, 2, 1715.0),
            e(0, 3, 3725.0),
            e(0, 4, 3450.0),
            e(0, 5, 146.0),
            e(1, 2, 1996.0),
            e(1, 3, 1833.0),
            e(1, 4, 2410.0),
            e(2, 3, 1518.0),
            e(2, 4, 883.0),
            e(2, 5, 16.0),
            e(3, 4, 1197.0),
            e(3, 5, 179.0),
        ]
    }

    #[test]
    fn small_overlap_radar_is_loosely_coupled() {
        let g = split_groups(6, &sample_like(), &rules());
        assert_eq!(g.len(), 2, "{g:?}");
        assert_eq!(g[0].members, vec![0, 1, 2, 3, 4]);
        assert_eq!(g[1].members, vec![5]);
        assert_eq!(g[1].weak_links, vec![4, 10, 12]);
        assert!(!g[0].loosely_coupled() && g[1].loosely_coupled());
        // Five times R6's overlap (a radar seeing a fifth of a typical
        // pair's common traffic with each of its neighbours) is no weak link.
        let mut edges = sample_like();
        for k in [4, 10, 12] {
            edges[k].w *= 5.0;
        }
        let g = split_groups(6, &edges, &rules());
        assert_eq!(g.len(), 1);
        assert!(!g[0].loosely_coupled());
        // Weights scale with the recording length: the verdict does not.
        let mut edges = sample_like();
        edges.iter_mut().for_each(|e| e.w *= 37.0);
        assert_eq!(split_groups(6, &edges, &rules()).len(), 2);
    }

    #[test]
    fn weak_cluster_on_several_light_edges() {
        // Two triangles of weight 10 joined by three edges of 0.5: each edge
        // is light, the cut (1.5) is below 0.1 * 20.
        let mut edges = vec![];
        for (a, b) in [(0, 1), (1, 2), (0, 2), (3, 4), (4, 5), (3, 5)] {
            edges.push(e(a, b, 10.0));
        }
        for (a, b) in [(0, 3), (1, 4), (2, 5)] {
            edges.push(e(a, b, 0.5));
        }
        let g = split_groups(6, &edges, &rules());
        assert_eq!(g.len(), 2);
        assert_eq!(g[0].weak_links, vec![6, 7, 8]);
        // Joined by three edges of 1.5 (each light, 4.5 in all): no split.
        for k in 6..9 {
            edges[k].w = 1.5;
        }
        assert_eq!(split_groups(6, &edges, &rules()).len(), 1);
    }

    #[test]
    fn weakly_attached_cluster_stays_whole() {
        // K9 of weight 100 (strength 800), and a cluster of two triangles
        // (weight 10) joined by an edge of 3, hanging on the K9 by 0.5. The
        // cluster's inner link is light against the K9 (0.1 * 800) but not
        // against the cluster's own strengths (~20): one cluster group.
        let mut edges = vec![];
        for a in 0..9 {
            for b in a + 1..9 {
                edges.push(e(a, b, 100.0));
            }
        }
        for (a, b) in [(9, 10), (10, 11), (9, 11), (12, 13), (13, 14), (12, 14)] {
            edges.push(e(a, b, 10.0));
        }
        edges.push(e(11, 12, 3.0));
        edges.push(e(0, 9, 0.5));
        let g = split_groups(15, &edges, &rules());
        assert_eq!(g.len(), 2, "{g:?}");
        assert_eq!(g[1].members, (9..15).collect::<Vec<_>>());
        assert_eq!(g[1].weak_links, vec![edges.len() - 1]);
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
        fn fiedler_matches_dense_eigen(n in 3usize..40, raw in prop::collection::vec((0usize..40, 0usize..40, -2.0f64..1.0), 0..80)) {
            // A ring keeps the graph connected; random chords over three
            // orders of magnitude of weight.
            let mut edges: Vec<Edge> = (0..n).map(|i| e(i.min((i + 1) % n), i.max((i + 1) % n), 1.0)).collect();
            edges.extend(raw.into_iter().map(|(a, b, lw)| (a % n, b % n, lw)).filter(|(a, b, _)| a != b).map(|(a, b, lw)| e(a.min(b), a.max(b), 10f64.powf(lw))));
            let nodes: Vec<usize> = (0..n).collect();
            let l = laplacian(&nodes, &edges, &|_| true);
            let (vals, _) = linalg::sym_eigen(&l).unwrap();
            let (lam, v) = fiedler(n, &edges, 0).unwrap();
            prop_assert!((lam - vals[1]).abs() < 1e-8 * vals[n - 1], "{} vs {}", lam, vals[1]);
            // The vector is an eigenvector of lambda2: residual against the
            // gap to the next eigenvalue.
            let lv: Vec<f64> = (0..n).map(|i| (0..n).map(|j| l[(i, j)] * v[j]).sum()).collect();
            let res: f64 = lv.iter().zip(&v).map(|(a, b)| (a - lam * b).powi(2)).sum::<f64>().sqrt();
            prop_assert!(res < 1e-4 * vals[n - 1], "residual {}", res);
            prop_assert!(v.iter().sum::<f64>().abs() < 1e-8);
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

        #[test]
        fn lanczos_groups_independent_of_sensor_order(
            big in (DENSE_EIGEN_MAX + 5)..(DENSE_EIGEN_MAX + 30),
            ws in prop::collection::vec(0.0f64..1.0, 64),
            seed in any::<u64>(),
        ) {
            // A ring with chords above the dense limit (its Fiedler pair
            // comes from Lanczos, whose start vector follows node indices),
            // a triangle held by two light edges and a light pendant.
            let w = |k: usize| 1.0 + 9.0 * ws[k % ws.len()];
            let mut raw = vec![];
            for i in 0..big {
                raw.push((i, (i + 1) % big, w(i)));
                if i % 7 == 0 {
                    raw.push((i, (i + big / 3) % big, w(i + 1)));
                }
            }
            let (t, p) = (big, big + 3);
            raw.extend([(t, t + 1, w(3)), (t + 1, t + 2, w(5)), (t, t + 2, w(7))]);
            raw.extend([(4, t, 1e-3 * w(9)), (big / 2, t + 1, 1e-3 * w(11)), (9, p, 2e-3)]);
            let n = p + 1;
            let mut perm: Vec<usize> = (0..n).collect();
            let mut s = seed;
            for i in (1..n).rev() {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                perm.swap(i, (s >> 33) as usize % (i + 1));
            }
            let mk = |f: &dyn Fn(usize) -> usize| -> Vec<Edge> {
                raw.iter().map(|&(a, b, w)| e(f(a).min(f(b)), f(a).max(f(b)), w)).collect()
            };
            let ea = mk(&|u| u);
            let eb = mk(&|u| perm[u]);
            let mut inv = vec![0; n];
            perm.iter().enumerate().for_each(|(i, &q)| inv[q] = i);
            // (members, weak links, lambda2).
            type Summary = (Vec<usize>, Vec<(usize, usize)>, f64);
            let summary = |g: Vec<Group>, edges: &[Edge], back: &dyn Fn(usize) -> usize| {
                let mut out: Vec<Summary> = g
                    .into_iter()
                    .map(|g| {
                        let mut m: Vec<usize> = g.members.iter().map(|&u| back(u)).collect();
                        m.sort_unstable();
                        let mut wl: Vec<(usize, usize)> = g
                            .weak_links
                            .iter()
                            .map(|&k| {
                                let (a, b) = (back(edges[k].a), back(edges[k].b));
                                (a.min(b), a.max(b))
                            })
                            .collect();
                        wl.sort_unstable();
                        (m, wl, g.algebraic_connectivity)
                    })
                    .collect();
                out.sort_by(|x, y| x.0.cmp(&y.0));
                out
            };
            let a = summary(split_groups(n, &ea, &rules()), &ea, &|u| u);
            let b = summary(split_groups(n, &eb, &rules()), &eb, &|u| inv[u]);
            prop_assert_eq!(a.len(), 3);
            prop_assert_eq!(a.len(), b.len());
            for (x, y) in a.iter().zip(&b) {
                prop_assert_eq!(&x.0, &y.0);
                prop_assert_eq!(&x.1, &y.1);
                // Lanczos stops when 1 / lambda2 moves by less than 1e-11
                // relative over four steps.
                prop_assert!((x.2 - y.2).abs() <= 1e-9 * x.2, "lambda2 {} vs {}", x.2, y.2);
            }
        }
    }
}
