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
        min_relative_connectivity: 0.2,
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
    let mut sizes: Vec<(usize, usize)> = groups
        .iter()
        .map(|g| (g.members.len(), g.members[0]))
        .collect();
    sizes.sort_unstable();
    eprintln!("group (size, first sensor): {sizes:?}");
    for g in groups
        .iter()
        .filter(|g| g.members.len() > 1 && g.members.len() < 20)
    {
        let inner: Vec<(usize, usize, f64)> = meas
            .iter()
            .filter(|m| g.members.contains(&m.a) && g.members.contains(&m.b))
            .map(|m| (m.a, m.b, m.w.round()))
            .collect();
        let weak: Vec<(usize, usize, f64)> = g
            .weak_links
            .iter()
            .map(|&k| (meas[k].a, meas[k].b, meas[k].w.round()))
            .collect();
        eprintln!("  {:?}: edges {inner:?}, weak links {weak:?}", g.members);
    }
    c.bench_function("solve_network_1000", |b| {
        b.iter(|| solve_network(n, &meas, None, &rules, 160).unwrap())
    });
}

/// Throughput of `BiasControl::observe` (plus the ticks) on a GIADS-like
/// load: 20 sensors, 3000 tracks, each seen by 3 sensors.
fn bench_observe(c: &mut Criterion) {
    use radalign::bias::{BiasConfig, BiasControl};
    use radalign::model::{BiasFeedback, Observation, Sensor, SensorKind};
    let sensors: Vec<Sensor> = (0..20)
        .map(|i| Sensor {
            id: format!("R{i:02}"),
            name: None,
            lat_deg: 50.0,
            lon_deg: 8.0,
            alt_m: 0.0,
            kind: SensorKind::Mssr,
            sigma_range_m: 50.0,
            sigma_azimuth_deg: 0.05,
            scan_period_s: 5.0,
            max_range_m: None,
            dimension: 2,
            time_reference: false,
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let n_obs = 200_000;
    let obs: Vec<Observation> = (0..n_obs)
        .map(|k| {
            let track = (k % 3000) as u64;
            let sensor = ((track as usize * 7 + (k / 3000) % 3) % 20) as u16;
            let r: f64 = rng.random_range(20_000.0..250_000.0);
            let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let dx = [
                rng.random_range(-100.0..100.0),
                rng.random_range(-100.0..100.0),
            ];
            let plot = [r * a.sin(), r * a.cos()];
            let pred = [plot[0] + dx[0], plot[1] + dx[1]];
            Observation {
                track_id: track,
                sensor,
                time_ns: (k as i64) * 1_666_667,
                plot_range_m: r,
                plot_azimuth_rad: a,
                predicted_range_m: (pred[0] * pred[0] + pred[1] * pred[1]).sqrt(),
                predicted_azimuth_rad: pred[0].atan2(pred[1]).rem_euclid(std::f64::consts::TAU),
                dx,
                cov: [2500.0, 100.0, 100.0, 9000.0],
                track_xy: pred,
                velocity: [150.0, 120.0],
                dxy_dheight: [0.0, 0.0],
                dxy_height_sigma: [0.0; 2],
                maneuvering: false,
                group: false,
                confirmed: true,
                reported: Default::default(),
            }
        })
        .collect();
    let mut g = c.benchmark_group("observe");
    g.throughput(criterion::Throughput::Elements(n_obs as u64));
    g.bench_function("observe_200k", |b| {
        b.iter(|| {
            let mut ctl = BiasControl::new(&sensors, BiasConfig::default(), true, None).unwrap();
            for o in &obs {
                if o.time_ns % 1_000_000_000 < 1_666_667 {
                    ctl.tick(o.time_ns);
                }
                ctl.observe(o);
            }
            ctl
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench, bench_observe
}
criterion_main!(benches);
