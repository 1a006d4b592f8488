//! The time-offset solve: `min sum_e w_e (t_a - t_b - d_e)^2` per group,
//! rank-revealing (dense symmetric eigen-decomposition for small groups; a
//! sparse grounded `L D L^T` with a pivot check for large ones, falling
//! back to the eigen path when a pivot vanishes), zero sum per group or a
//! pinned reference sensor, standard errors from the Laplacian's
//! pseudo-inverse scaled by the residual variance of the fit (for large
//! groups from the selected inverse of the grounded factor, `L^+ = P X0 P`
//! with `P = I - 1 1^T / m`), effective resistances and edge leverages.
//! Knows nothing of sensors or clocks beyond node indices.

use super::graph::{self, Edge};
use super::linalg;
use faer::Mat;

/// Effective resistance between two local indices.
type Resistance = Box<dyn Fn(usize, usize) -> f64>;

/// The groups and, per node, `(offset, sigma)` when its group was solved.
pub type NetworkSolution = (Vec<graph::Group>, Vec<Option<(f64, f64)>>);

/// One pair statistic: `d ~ t_a - t_b` with weight `w` (inverse variance).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairMeasurement {
    pub a: usize,
    pub b: usize,
    pub w: f64,
    pub d: f64,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SolveError {
    #[error("pair ({a}, {b}) has a non-finite or non-positive weight or value")]
    BadMeasurement { a: usize, b: usize },
    #[error("node {0} is out of range")]
    BadNode(usize),
    #[error("the eigen-decomposition did not converge")]
    NoConvergence,
}

/// The solution of one group.
#[derive(Debug, Clone, PartialEq)]
pub struct GroupSolution {
    /// Node indices, sorted; the vectors below follow this order.
    pub members: Vec<usize>,
    pub offsets: Vec<f64>,
    /// Standard errors: of each offset under the zero-sum constraint, or of
    /// its difference to the reference.
    pub sigmas: Vec<f64>,
    /// Weighted residual sum of squares over degrees of freedom (1 when
    /// there are none).
    pub residual_variance: f64,
    pub dof: usize,
    pub rank: usize,
    /// (index into the measurement slice, leverage w_e R_e) for the edges in
    /// the group: R_e is the effective resistance (e_a - e_b)^T L^+ (e_a -
    /// e_b); a leverage of 1 is a bridge (no redundancy).
    pub leverage: Vec<(usize, f64)>,
}

fn check(n: usize, meas: &[PairMeasurement]) -> Result<(), SolveError> {
    for m in meas {
        if m.a >= n || m.b >= n || m.a == m.b {
            return Err(SolveError::BadNode(m.a.max(m.b)));
        }
        if !m.w.is_finite() || m.w <= 0.0 || !m.d.is_finite() {
            return Err(SolveError::BadMeasurement { a: m.a, b: m.b });
        }
    }
    Ok(())
}

/// Solves one group (the members must be connected through `meas` for the
/// zero-sum or reference offsets to mean anything; a disconnected set gets
/// the minimum-norm solution, zero-sum per component). `reference` is a
/// node index inside `members`. Groups larger than `dense_max` use the
/// sparse grounded factor.
pub fn solve_group(
    members: &[usize],
    meas: &[PairMeasurement],
    reference: Option<usize>,
    dense_max: usize,
) -> Result<GroupSolution, SolveError> {
    let mut members = members.to_vec();
    members.sort_unstable();
    members.dedup();
    let m = members.len();
    let local = local_index(&members);
    let (idx, edges) = group_edges(&local, meas);
    let b = normal_rhs(m, &local, &idx, meas);
    let ref_local = reference.filter(|&r| inside(&local, r)).map(|r| local[r]);
    let PseudoInverse {
        mut t,
        pdiag,
        reff,
        rank,
    } = match grounded_factor(m, &edges, ref_local, dense_max) {
        Some((g, f)) => sparse_pseudo_inverse(m, g, &f, &b),
        None => dense_pseudo_inverse(m, &edges, &b)?,
    };
    centre(&mut t, ref_local, chol_used(m, dense_max, rank));
    let (s2, dof) = residual_variance(&t, &idx, &edges, meas, rank);
    let sigmas = offset_sigmas(m, ref_local, &pdiag, &*reff, s2);
    let leverage = idx
        .iter()
        .zip(&edges)
        .map(|(&k, e)| (k, e.w * reff(e.a, e.b)))
        .collect();
    Ok(GroupSolution {
        members,
        offsets: t,
        sigmas,
        residual_variance: s2,
        dof,
        rank,
        leverage,
    })
}

/// What the standard errors need from L^+ (its diagonal, and the effective
/// resistance of each edge), with the solution `L^+ b` and the numerical
/// rank of `L`.
struct PseudoInverse {
    t: Vec<f64>,
    pdiag: Vec<f64>,
    reff: Resistance,
    rank: usize,
}

/// Local index of every node up to the largest member, `usize::MAX` for a
/// node outside the group, so that edges can be renumbered in one lookup.
fn local_index(members: &[usize]) -> Vec<usize> {
    let nmax = members.last().map_or(0, |&x| x + 1);
    let mut local = vec![usize::MAX; nmax];
    for (i, &u) in members.iter().enumerate() {
        local[u] = i;
    }
    local
}

/// Whether node `u` is a member, for nodes beyond the largest member too.
#[inline]
fn inside(local: &[usize], u: usize) -> bool {
    u < local.len() && local[u] != usize::MAX
}

/// The measurements with both ends in the group: their indices into
/// `meas`, and the same in that order as edges between local indices.
fn group_edges(local: &[usize], meas: &[PairMeasurement]) -> (Vec<usize>, Vec<Edge>) {
    let idx: Vec<usize> = (0..meas.len())
        .filter(|&k| inside(local, meas[k].a) && inside(local, meas[k].b))
        .collect();
    let edges: Vec<Edge> = idx
        .iter()
        .map(|&k| Edge {
            a: local[meas[k].a],
            b: local[meas[k].b],
            w: meas[k].w,
        })
        .collect();
    (idx, edges)
}

/// The right-hand side `b` of the normal equations `L t = b`: per local
/// node the weighted differences it starts minus those it ends.
fn normal_rhs(m: usize, local: &[usize], idx: &[usize], meas: &[PairMeasurement]) -> Vec<f64> {
    let mut b = vec![0.0; m];
    for &k in idx {
        let e = &meas[k];
        b[local[e.a]] += e.w * e.d;
        b[local[e.b]] -= e.w * e.d;
    }
    b
}

/// The sparse grounded factor and its ground (the reference, else node 0)
/// for a group above `dense_max`; `None` for the dense path, also when a
/// pivot vanishes.
fn grounded_factor(
    m: usize,
    edges: &[Edge],
    ref_local: Option<usize>,
    dense_max: usize,
) -> Option<(usize, linalg::SparseLdl)> {
    if m > dense_max && m > 1 {
        let g = ref_local.unwrap_or(0);
        graph::grounded_ldl(m, edges, g).map(|f| (g, f))
    } else {
        None
    }
}

/// The large-group path: the grounded solve and, from the selected
/// inverse, L^+ on the entries the standard errors need.
fn sparse_pseudo_inverse(m: usize, g: usize, f: &linalg::SparseLdl, b: &[f64]) -> PseudoInverse {
    // Reduced index of node i: i below the ground, i - 1 above.
    let red = move |i: usize| {
        if i < g {
            Some(i)
        } else if i == g {
            None
        } else {
            Some(i - 1)
        }
    };
    let rb: Vec<f64> = (0..m).filter(|&i| i != g).map(|i| b[i]).collect();
    let x = f.solve(&rb);
    let t: Vec<f64> = (0..m).map(|i| red(i).map_or(0.0, |r| x[r])).collect();
    // X0 = the grounded inverse padded by zeros at the ground, known
    // on the factor's pattern (its diagonal and every edge) by the
    // selected inversion; L^+ = P X0 P with P = I - 1 1^T / m, whose
    // diagonal needs X0's row sums X0 1 (one more solve) too.
    let z = f.selected_inverse();
    let ones = vec![1.0; m - 1];
    let r1 = f.solve(&ones);
    let x0_row: Vec<f64> = (0..m).map(|i| red(i).map_or(0.0, |r| r1[r])).collect();
    let tot: f64 = x0_row.iter().sum();
    let mf = m as f64;
    let pdiag = (0..m)
        .map(|i| {
            let x0 = red(i).map_or(0.0, |r| z.diag(r));
            x0 - 2.0 * x0_row[i] / mf + tot / (mf * mf)
        })
        .collect();
    let reff = move |i: usize, j: usize| -> f64 {
        // (e_i - e_j)^T X0 (e_i - e_j), grounding-invariant; the
        // pair is an edge or involves the ground, so every entry is
        // on the pattern.
        match (red(i), red(j)) {
            (None, None) => 0.0,
            (Some(a), None) | (None, Some(a)) => z.diag(a),
            (Some(a), Some(c)) => {
                let x = z.get(a, c).expect("an edge is on the factor's pattern");
                z.diag(a) + z.diag(c) - 2.0 * x
            }
        }
    };
    PseudoInverse {
        t,
        pdiag,
        reff: Box::new(reff),
        rank: m - 1,
    }
}

/// The small-group (and fallback) path: the whole L^+ from the dense
/// eigen-decomposition, rank-revealing, so a disconnected set gets the
/// minimum-norm solution.
fn dense_pseudo_inverse(m: usize, edges: &[Edge], b: &[f64]) -> Result<PseudoInverse, SolveError> {
    let nodes: Vec<usize> = (0..m).collect();
    let l = graph::laplacian(&nodes, edges, &|_| true);
    let (vals, u) = linalg::sym_eigen(&l).ok_or(SolveError::NoConvergence)?;
    let lmax = vals.iter().cloned().fold(0.0, f64::max);
    let tol = (m.max(1) as f64) * f64::EPSILON * lmax.max(f64::MIN_POSITIVE) * 16.0;
    let keep: Vec<usize> = (0..m).filter(|&k| vals[k] > tol).collect();
    let pinv = Mat::from_fn(m, m, |i, j| {
        keep.iter().map(|&k| u[(i, k)] * u[(j, k)] / vals[k]).sum()
    });
    let t: Vec<f64> = (0..m)
        .map(|i| (0..m).map(|j| pinv[(i, j)] * b[j]).sum())
        .collect();
    let pdiag = (0..m).map(|i| pinv[(i, i)]).collect();
    let rank = keep.len();
    let reff =
        move |i: usize, j: usize| -> f64 { pinv[(i, i)] + pinv[(j, j)] - 2.0 * pinv[(i, j)] };
    Ok(PseudoInverse {
        t,
        pdiag,
        reff: Box::new(reff),
        rank,
    })
}

/// Pins the offsets to the reference, or centres a grounded solution.
fn centre(t: &mut [f64], ref_local: Option<usize>, grounded: bool) {
    // The minimum-norm solution is already zero-sum per component; the
    // sparse one is grounded: centre it (only valid connected, which the
    // pivot check ensured).
    if let Some(r) = ref_local {
        let tr = t[r];
        t.iter_mut().for_each(|x| *x -= tr);
    } else if grounded {
        let mean = t.iter().sum::<f64>() / t.len() as f64;
        t.iter_mut().for_each(|x| *x -= mean);
    }
}

/// The residual variance `s2` that scales the standard errors (1 without
/// degrees of freedom), and the degrees of freedom.
fn residual_variance(
    t: &[f64],
    idx: &[usize],
    edges: &[Edge],
    meas: &[PairMeasurement],
    rank: usize,
) -> (f64, usize) {
    let wrss: f64 = idx
        .iter()
        .zip(edges)
        .map(|(&k, e)| e.w * (t[e.a] - t[e.b] - meas[k].d).powi(2))
        .sum();
    let dof = edges.len().saturating_sub(rank);
    let s2 = if dof > 0 { wrss / dof as f64 } else { 1.0 };
    (s2, dof)
}

/// Standard error of each offset: of its difference to the reference, or
/// under the zero-sum constraint.
fn offset_sigmas(
    m: usize,
    ref_local: Option<usize>,
    pdiag: &[f64],
    reff: &dyn Fn(usize, usize) -> f64,
    s2: f64,
) -> Vec<f64> {
    (0..m)
        .map(|i| match ref_local {
            Some(r) if r == i => 0.0,
            Some(r) => (reff(i, r).max(0.0) * s2).sqrt(),
            None => (pdiag[i].max(0.0) * s2).sqrt(),
        })
        .collect()
}

/// Whether the sparse grounded factor served a group, which leaves its
/// solution grounded rather than zero-sum.
fn chol_used(m: usize, dense_max: usize, rank: usize) -> bool {
    m > dense_max && m > 1 && rank + 1 == m
}

/// The production path of the clock solve: split the overlap graph into
/// groups (components, weak bridges, Fiedler cuts; `graph::split_groups`)
/// and solve each group of two or more independently. Returns the groups
/// (edge indices refer to `meas`) and per node `(offset, sigma)` or `None`.
pub fn solve_network(
    n: usize,
    meas: &[PairMeasurement],
    reference: Option<usize>,
    rules: &graph::SplitRules,
    dense_max: usize,
) -> Result<NetworkSolution, SolveError> {
    check(n, meas)?;
    let edges: Vec<Edge> = meas
        .iter()
        .map(|m| Edge {
            a: m.a.min(m.b),
            b: m.a.max(m.b),
            w: m.w,
        })
        .collect();
    let groups = graph::split_groups(n, &edges, rules);
    let mut out = vec![None; n];
    for g in &groups {
        if g.members.len() < 2 {
            continue;
        }
        let r = reference.filter(|r| g.members.contains(r));
        let sol = solve_group(&g.members, meas, r, dense_max)?;
        for (i, &u) in sol.members.iter().enumerate() {
            if sol.offsets[i].is_finite() && sol.sigmas[i].is_finite() {
                out[u] = Some((sol.offsets[i], sol.sigmas[i]));
            }
        }
    }
    Ok((groups, out))
}

/// Solves every connected component of the measurement graph on `n` nodes
/// independently. Nodes without any measurement get `None`.
pub fn solve_components(
    n: usize,
    meas: &[PairMeasurement],
    reference: Option<usize>,
    dense_max: usize,
) -> Result<Vec<Option<(f64, f64)>>, SolveError> {
    check(n, meas)?;
    let edges: Vec<Edge> = meas
        .iter()
        .map(|m| Edge {
            a: m.a.min(m.b),
            b: m.a.max(m.b),
            w: m.w,
        })
        .collect();
    let mut out = vec![None; n];
    for comp in graph::components(n, &edges) {
        if comp.len() < 2 {
            continue;
        }
        let r = reference.filter(|r| comp.contains(r));
        let sol = solve_group(&comp, meas, r, dense_max)?;
        for (i, &u) in sol.members.iter().enumerate() {
            out[u] = Some((sol.offsets[i], sol.sigmas[i]));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn pm(a: usize, b: usize, w: f64, d: f64) -> PairMeasurement {
        PairMeasurement { a, b, w, d }
    }

    #[test]
    fn consistent_triangle_is_exact() {
        // True offsets 0.3, -0.1, -0.2 (zero sum).
        let t = [0.3, -0.1, -0.2];
        let meas = vec![
            pm(0, 1, 2.0, t[0] - t[1]),
            pm(1, 2, 1.0, t[1] - t[2]),
            pm(0, 2, 3.0, t[0] - t[2]),
        ];
        for dense_max in [0, 100] {
            let s = solve_group(&[0, 1, 2], &meas, None, dense_max).unwrap();
            for i in 0..3 {
                assert!((s.offsets[i] - t[i]).abs() < 1e-12);
            }
            let r = solve_group(&[0, 1, 2], &meas, Some(1), dense_max).unwrap();
            for i in 0..3 {
                assert!((r.offsets[i] - (t[i] - t[1])).abs() < 1e-12);
            }
            assert_eq!(r.sigmas[1], 0.0);
        }
    }

    #[test]
    fn tree_leverage_is_one() {
        let meas = vec![pm(0, 1, 2.0, 0.1), pm(1, 2, 5.0, 0.2), pm(1, 3, 0.5, -0.3)];
        let s = solve_group(&[0, 1, 2, 3], &meas, None, 100).unwrap();
        assert_eq!(s.dof, 0);
        for (_, lev) in &s.leverage {
            assert!((lev - 1.0).abs() < 1e-9);
        }
        // Cycle: leverages sum to n - 1 and each is < 1.
        let meas = vec![pm(0, 1, 1.0, 0.1), pm(1, 2, 1.0, 0.2), pm(0, 2, 1.0, 0.25)];
        let s = solve_group(&[0, 1, 2], &meas, None, 100).unwrap();
        let sum: f64 = s.leverage.iter().map(|x| x.1).sum();
        assert!((sum - 2.0).abs() < 1e-9);
        assert!(s.leverage.iter().all(|x| x.1 < 1.0));
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(solve_components(2, &[pm(0, 1, f64::NAN, 0.0)], None, 10).is_err());
        assert!(solve_components(2, &[pm(0, 5, 1.0, 0.0)], None, 10).is_err());
    }

    /// Random multigraph with several components, isolated nodes and
    /// weights over four orders of magnitude.
    fn graph_strategy() -> impl Strategy<Value = (usize, Vec<PairMeasurement>)> {
        (2usize..24).prop_flat_map(|n| {
            let m = prop::collection::vec((0..n, 0..n, -3.0f64..1.0, -2.0f64..2.0), 0..(3 * n));
            (Just(n), m).prop_map(|(n, raw)| {
                let meas = raw
                    .into_iter()
                    .filter(|(a, b, _, _)| a != b)
                    .map(|(a, b, lw, d)| pm(a, b, 10f64.powf(lw), d))
                    .collect();
                (n, meas)
            })
        })
    }

    fn dense_reference(n: usize, meas: &[PairMeasurement]) -> Vec<f64> {
        let mut l = Mat::<f64>::zeros(n, n);
        let mut b = Mat::<f64>::zeros(n, 1);
        for e in meas {
            l[(e.a, e.a)] += e.w;
            l[(e.b, e.b)] += e.w;
            l[(e.a, e.b)] -= e.w;
            l[(e.b, e.a)] -= e.w;
            b[(e.a, 0)] += e.w * e.d;
            b[(e.b, 0)] -= e.w * e.d;
        }
        let (p, _) = linalg::pinv_svd(&l, 1e-11).unwrap();
        (0..n)
            .map(|i| (0..n).map(|j| p[(i, j)] * b[(j, 0)]).sum())
            .collect()
    }

    /// A network of several parts: dense clusters (weights 1..10 times a
    /// per-cluster scale over four orders of magnitude), joined in a chain
    /// by light bridges of one or more edges (1e-4..1e-2 of the cluster
    /// weight: far below `weak_link_ratio`, so no verdict sits on a
    /// threshold), some chains broken (separate components), plus isolated
    /// sensors and light pendant sensors (singular parts: single-node
    /// groups). Returns (n, measurements).
    fn network_strategy() -> impl Strategy<Value = (usize, Vec<PairMeasurement>)> {
        let cluster = (
            1usize..6,
            -2.0f64..2.0,
            prop::collection::vec((0.0f64..1.0, -2.0f64..2.0), 15),
        );
        let bridge = (
            any::<bool>(),
            1usize..4,
            prop::collection::vec((-4.0f64..-2.0, -2.0f64..2.0, 0usize..100, 0usize..100), 3),
        );
        (
            prop::collection::vec((cluster, bridge), 1..5),
            0usize..3,
            prop::collection::vec((-4.0f64..-2.0, -2.0f64..2.0, 0usize..100), 0..3),
        )
            .prop_map(|(parts, isolated, pendants)| {
                let mut meas = Vec::new();
                let mut start = Vec::new();
                let mut n = 0;
                for ((size, lscale, ws), _) in &parts {
                    start.push((n, *size, 10f64.powf(*lscale)));
                    let mut k = 0;
                    for a in 0..*size {
                        for b in a + 1..*size {
                            let (lw, d) = ws[k % ws.len()];
                            k += 1;
                            meas.push(pm(n + a, n + b, 10f64.powf(*lscale) * (1.0 + 9.0 * lw), d));
                        }
                    }
                    n += size;
                }
                for (p, (_, (linked, count, bs))) in parts.iter().enumerate().skip(1) {
                    if !linked {
                        continue;
                    }
                    let (s0, m0, w0) = start[p - 1];
                    let (s1, m1, w1) = start[p];
                    for &(lr, d, i, j) in bs.iter().take(*count) {
                        meas.push(pm(s0 + i % m0, s1 + j % m1, w0.min(w1) * 10f64.powf(lr), d));
                    }
                }
                for &(lr, d, i) in &pendants {
                    let (s0, m0, w0) = start[i % start.len()];
                    meas.push(pm(s0 + i % m0, n, w0 * 10f64.powf(lr), d));
                    n += 1;
                }
                (n + isolated, meas)
            })
    }

    /// A seeded Fisher-Yates permutation of 0..n.
    fn permutation(n: usize, seed: u64) -> Vec<usize> {
        let mut perm: Vec<usize> = (0..n).collect();
        let mut s = seed;
        for i in (1..n).rev() {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            perm.swap(i, (s >> 33) as usize % (i + 1));
        }
        perm
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn agrees_with_dense_pseudo_inverse((n, meas) in graph_strategy(), dense_max in prop::sample::select(vec![0usize, 4, 1000])) {
            let got = solve_components(n, &meas, None, dense_max).unwrap();
            let want = dense_reference(n, &meas);
            let scale = meas.iter().map(|m| m.d.abs()).fold(1.0, f64::max);
            for i in 0..n {
                let g = got[i].map_or(0.0, |x| x.0);
                prop_assert!((g - want[i]).abs() < 1e-6 * scale, "node {i}: {g} vs {}", want[i]);
            }
            // Zero sum per component.
            let edges: Vec<Edge> = meas.iter().map(|m| Edge { a: m.a.min(m.b), b: m.a.max(m.b), w: m.w }).collect();
            for comp in graph::components(n, &edges) {
                let s: f64 = comp.iter().map(|&u| got[u].map_or(0.0, |x| x.0)).sum();
                prop_assert!(s.abs() < 1e-7 * scale * comp.len() as f64);
            }
        }

        #[test]
        fn cholesky_path_matches_eigen_path((n, meas) in graph_strategy(), with_ref in any::<bool>()) {
            let edges: Vec<Edge> = meas.iter().map(|m| Edge { a: m.a.min(m.b), b: m.a.max(m.b), w: m.w }).collect();
            for comp in graph::components(n, &edges) {
                if comp.len() < 2 {
                    continue;
                }
                let r = with_ref.then_some(comp[comp.len() / 2]);
                let a = solve_group(&comp, &meas, r, 0).unwrap();
                let b = solve_group(&comp, &meas, r, 10_000).unwrap();
                let scale = meas.iter().map(|m| m.d.abs()).fold(1.0, f64::max);
                for i in 0..comp.len() {
                    prop_assert!((a.offsets[i] - b.offsets[i]).abs() < 1e-6 * scale);
                    prop_assert!((a.sigmas[i] - b.sigmas[i]).abs() < 1e-6 * (1.0 + b.sigmas[i]));
                }
                for (x, y) in a.leverage.iter().zip(&b.leverage) {
                    prop_assert_eq!(x.0, y.0);
                    prop_assert!((x.1 - y.1).abs() < 1e-6, "leverage {} vs {}", x.1, y.1);
                    prop_assert!(y.1 > 0.0 && y.1 <= 1.0 + 1e-9);
                }
            }
        }

        #[test]
        fn independent_of_sensor_order((n, meas) in graph_strategy(), seed in 0u64..1000) {
            // Relabel nodes by a permutation and reverse the measurement order.
            let mut perm: Vec<usize> = (0..n).collect();
            let mut s = seed;
            for i in (1..n).rev() {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                perm.swap(i, (s >> 33) as usize % (i + 1));
            }
            let mut pmeas: Vec<PairMeasurement> = meas.iter().map(|m| pm(perm[m.b], perm[m.a], m.w, -m.d)).collect();
            pmeas.reverse();
            let a = solve_components(n, &meas, None, 1000).unwrap();
            let b = solve_components(n, &pmeas, None, 1000).unwrap();
            for i in 0..n {
                match (a[i], b[perm[i]]) {
                    (None, None) => {}
                    (Some(x), Some(y)) => {
                        prop_assert!((x.0 - y.0).abs() < 1e-7 * (1.0 + x.0.abs()));
                        prop_assert!((x.1 - y.1).abs() < 1e-6 * (1.0 + x.1.abs()));
                    }
                    _ => prop_assert!(false, "support differs at {i}"),
                }
            }
        }

    }

    proptest! {
        // Cheap (small graphs): many cases, to catch rare ties.
        #![proptest_config(ProptestConfig::with_cases(1024))]

        #[test]
        fn network_split_independent_of_sensor_order(
            (n, meas) in network_strategy(),
            seed in any::<u64>(),
            ref_pick in prop::option::of(0usize..1000),
            dense_max in prop::sample::select(vec![0usize, 1000]),
        ) {
            // Sensor i becomes perm[i]; the measurements come in reverse
            // order with their ends swapped (d negated).
            let perm = permutation(n, seed);
            let mut pmeas: Vec<PairMeasurement> = meas.iter().map(|m| pm(perm[m.b], perm[m.a], m.w, -m.d)).collect();
            pmeas.reverse();
            let reference = ref_pick.map(|r| r % n);
            let rules = graph::SplitRules { weak_link_ratio: 0.1, min_relative_connectivity: 0.2 };
            let (ga, sa) = solve_network(n, &meas, reference, &rules, dense_max).unwrap();
            let (gb, sb) = solve_network(n, &pmeas, reference.map(|r| perm[r]), &rules, dense_max).unwrap();
            // Groups keyed by their member set in original ids.
            // (members, loosely coupled, weak links, lambda2, total weight).
            type Summary = (Vec<usize>, bool, Vec<(usize, usize)>, f64, f64);
            let pair = |a: usize, b: usize| (a.min(b), a.max(b));
            let summary = |groups: &[graph::Group], ms: &[PairMeasurement], back: &dyn Fn(usize) -> usize| {
                let mut out: Vec<Summary> = groups
                    .iter()
                    .map(|g| {
                        let mut members: Vec<usize> = g.members.iter().map(|&u| back(u)).collect();
                        members.sort_unstable();
                        let mut weak: Vec<(usize, usize)> = g.weak_links.iter().map(|&k| pair(back(ms[k].a), back(ms[k].b))).collect();
                        weak.sort_unstable();
                        let total: f64 = ms
                            .iter()
                            .filter(|m| g.members.contains(&m.a) && g.members.contains(&m.b))
                            .map(|m| m.w)
                            .sum();
                        (members, g.loosely_coupled(), weak, g.algebraic_connectivity, total)
                    })
                    .collect();
                out.sort_by(|x, y| x.0.cmp(&y.0));
                out
            };
            let mut inv = vec![0; n];
            perm.iter().enumerate().for_each(|(i, &p)| inv[p] = i);
            let a = summary(&ga, &meas, &|u| u);
            let b = summary(&gb, &pmeas, &|u| inv[u]);
            prop_assert_eq!(a.len(), b.len(), "groups {:?} vs {:?}", &a, &b);
            for (x, y) in a.iter().zip(&b) {
                prop_assert_eq!(&x.0, &y.0, "groups {:?} vs {:?}", &a, &b);
                prop_assert_eq!(x.1, y.1);
                // Parallel edges map to the same unordered pair: compared
                // as multisets.
                prop_assert_eq!(&x.2, &y.2);
                // An eigenvalue's round-off is a few eps times the matrix
                // norm, at most twice the group's total weight.
                let tol = 64.0 * x.0.len() as f64 * f64::EPSILON * 2.0 * x.4;
                prop_assert!((x.3 - y.3).abs() <= tol, "lambda2 {} vs {}", x.3, y.3);
            }
            // Offsets and sigmas: the round-off of a solve is a few eps
            // times the group's condition number lambda_max / lambda2, and
            // lambda_max <= 2 * total weight. Light sensors may outnumber
            // heavy ones and set the median strength, so a group can keep
            // links 1e4 lighter than others: the condition number, not a
            // fixed 1e-9, sets the tolerance.
            let mut tol = vec![0.0; n];
            for x in &a {
                let kappa = if x.3 > 0.0 { (2.0 * x.4 / x.3).max(1.0) } else { 1.0 };
                let t = 64.0 * x.0.len() as f64 * f64::EPSILON * kappa;
                x.0.iter().for_each(|&u| tol[u] = t);
            }
            let scale = meas.iter().map(|m| m.d.abs()).fold(1.0, f64::max);
            for i in 0..n {
                match (sa[i], sb[perm[i]]) {
                    (None, None) => {}
                    (Some(x), Some(y)) => {
                        prop_assert!((x.0 - y.0).abs() <= tol[i] * scale, "offset of {i}: {} vs {}, tol {}", x.0, y.0, tol[i]);
                        prop_assert!((x.1 - y.1).abs() <= tol[i] * (scale + x.1.abs()), "sigma of {i}: {} vs {}, tol {}", x.1, y.1, tol[i]);
                    }
                    _ => prop_assert!(false, "support differs at {i}"),
                }
            }
        }
    }
}
