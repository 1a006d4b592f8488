//! Clock-offset solve on a 1,000-sensor sparse overlap graph (4-8
//! neighbours each, a few weakly attached clusters and pendant sensors):
//! graph split (components, Tarjan, Fiedler) plus the per-group solve with
//! standard errors, the path `BiasControl` runs at every update.

use criterion::{criterion_group, criterion_main, Criterion};
use radalign::bias::graph::SplitRules;
use radalign::bias::solver::{solve_network, PairMeasurement};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub fn network(n: usize, seed: u64) -> Vec<PairMeasurement> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // Sensors on a jittered grid; each links to its nearest 4-8 others.
    let side = (n as f64).sqrt().ceil() as usize;
    let pos: Vec<[f64; 2]> = (0..n)
        .map(|i| {
            [
                (i % side) as f64 + rng.random_range(-0.3..0.3),
                (i / side) as f64 + rng.random_range(-0.3..0.3),
            ]
        })
        .collect();
    let truth: Vec<f64> = (0..n).map(|_| rng.random_range(-0.5..0.5)).collect();
    let mut meas = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    for i in 0..n {
        let k = rng.random_range(4..=8);
        let mut near: Vec<(f64, usize)> = (0..n)
            .filter(|&j| j != i)
            .map(|j| {
                (
                    (pos[i][0] - pos[j][0]).powi(2) + (pos[i][1] - pos[j][1]).powi(2),
                    j,
                )
            })
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        for &(_, j) in near.iter().take(k / 2 + 1) {
            let key = (i.min(j), i.max(j));
            if seen.insert(key) {
                let w = rng.random_range(50.0..500.0);
                let d = truth[key.0] - truth[key.1] + rng.random_range(-0.01..0.01);
                meas.push(PairMeasurement {
                    a: key.0,
                    b: key.1,
                    w,
                    d,
                });
            }
        }
    }
    // A few weak links: cut a cluster of ten off the grid and re-attach it
    // through one light edge, and hang three sensors on light edges.
    let cluster: Vec<usize> = (0..10).map(|k| n - 1 - k).collect();
    meas.retain(|m| cluster.contains(&m.a) == cluster.contains(&m.b));
    meas.push(PairMeasurement {
        a: n / 2,
        b: n - 1,
        w: 0.5,
        d: truth[n / 2] - truth[n - 1],
    });
    for p in [3usize, 300, 600] {
        meas.retain(|m| m.a != p && m.b != p);
        meas.push(PairMeasurement {
            a: p,
            b: p + 1,
            w: 0.3,
            d: truth[p] - truth[p + 1],
        });
        meas.push(PairMeasurement {
            a: p,
            b: p + side,
            w: 0.3,
            d: truth[p] - truth[p + side],
        });
    }
    meas
}

fn bench(c: &mut Criterion) {
    let n = 1000;
    let meas = network(n, 42);
    let rules = SplitRules {
        weak_link_ratio: 0.1,
        min_relative_connectivity: 0.05,
    };
    let t0 = std::time::Instant::now();
    let (groups, sol) = solve_network(n, &meas, None, &rules, 160).unwrap();
    eprintln!("one solve: {:?}", t0.elapsed());
    let edges: Vec<radalign::bias::graph::Edge> = meas
        .iter()
        .map(|m| radalign::bias::graph::Edge {
            a: m.a,
            b: m.b,
            w: m.w,
        })
        .collect();
    let t1 = std::time::Instant::now();
    let g = radalign::bias::graph::split_groups(n, &edges, &rules);
    eprintln!("split alone: {:?}", t1.elapsed());
    let big = g.iter().max_by_key(|g| g.members.len()).unwrap();
    let t2 = std::time::Instant::now();
    radalign::bias::solver::solve_group(&big.members, &meas, None, 160).unwrap();
    eprintln!("largest group solve alone: {:?}", t2.elapsed());
    eprintln!(
        "{} edges, {} groups (largest {}), {} loosely coupled, {} solved",
        meas.len(),
        groups.len(),
        groups.iter().map(|g| g.members.len()).max().unwrap_or(0),
        groups.iter().filter(|g| g.loosely_coupled()).count(),
        sol.iter().filter(|s| s.is_some()).count()
    );
    c.bench_function("solve_network_1000", |b| {
        b.iter(|| solve_network(n, &meas, None, &rules, 160).unwrap())
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
