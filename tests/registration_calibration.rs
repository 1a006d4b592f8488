//! Calibration of the reported standard errors of all four parameters:
//! over 10 seeds each of two shortened presets (acceptance.json and
//! edge.json, cut so that one audit takes about 10-15 s in the dev
//! profile), the normalised errors z = (estimate - truth) / sigma of range
//! offset, gain, azimuth bias and relative clock must have an RMS in
//! 0.8..1.25 per parameter, and no |z| may exceed 4.
//!
//! Clocks are relative: estimate and truth are both centred over the
//! sensor's report group (the report's zero-sum convention). The n centred
//! errors of a group have n - 1 degrees of freedom, so their z are scaled
//! by sqrt(n / (n - 1)).
//!
//! The audits of different seeds run two at a time. The test prints the
//! per-parameter summary, the worst cases and the wall times to stderr
//! (`cargo test --test registration_calibration -- --nocapture`).

use std::collections::VecDeque;
use std::sync::Mutex;
use std::time::Instant;

use serde_json::Value;

mod registration_support;
use registration_support::*;

const SEEDS: [u64; 10] = [201, 202, 203, 204, 205, 206, 207, 208, 209, 210];

/// The shortened presets: (preset, duration s, aircraft).
const VARIANTS: [(&str, u32, u32); 2] = [("acceptance.json", 1200, 150), ("edge.json", 1200, 200)];

struct Outcome {
    preset: &'static str,
    seed: u64,
    sensors: usize,
    rows: Vec<Row>,
    timing: Timing,
}

#[test]
fn all_four_standard_errors_are_calibrated() {
    let dir = tempfile::tempdir().unwrap();
    let jobs: Mutex<VecDeque<(&'static str, u32, u32, u64)>> = Mutex::new(
        VARIANTS
            .iter()
            .flat_map(|&(p, d, a)| SEEDS.iter().map(move |&s| (p, d, a, s)))
            .collect(),
    );
    let results: Mutex<Vec<Outcome>> = Mutex::new(Vec::new());
    let t0 = Instant::now();
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| loop {
                let Some((p, dur, aircraft, seed)) = jobs.lock().unwrap().pop_front() else {
                    break;
                };
                let d = dir.path().join(format!("{p}-{seed}"));
                let scen = variant(p, &d, |sc| {
                    sc["seed"] = Value::from(seed);
                    sc["duration_s"] = Value::from(dur);
                    sc["traffic"]["aircraft"] = Value::from(aircraft);
                });
                let (report, truth, timing) = simulate_and_audit(&scen, &d);
                let rows = rows(&report, &truth, false);
                let n = sensors(&report).len();
                let _ = std::fs::remove_dir_all(&d);
                results.lock().unwrap().push(Outcome {
                    preset: p,
                    seed,
                    sensors: n,
                    rows,
                    timing,
                });
            });
        }
    });
    let total = t0.elapsed().as_secs_f64();
    let mut results = results.into_inner().unwrap();
    results.sort_by_key(|o| (o.preset, o.seed));

    eprintln!("\nwall times (s, two runs at a time):");
    for o in &results {
        eprintln!(
            "  {:<16} seed {}: simulate {:5.1}, audit {:5.1}",
            o.preset, o.seed, o.timing.simulate_s, o.timing.audit_s
        );
    }
    eprintln!("  total {total:.1}");

    let mut fails = Vec::new();
    eprintln!(
        "\n{:<11} {:>4} {:>5} {:>7} {:>7} {:>7}  worst",
        "parameter", "n", "of", "RMS z", "mean z", "max|z|"
    );
    for p in PARAMS {
        // (z, preset, seed, sensor)
        let mut zs: Vec<(f64, &str, u64, &str)> = Vec::new();
        let mut possible = 0usize;
        let mut missing_sigma = 0usize;
        for o in &results {
            possible += o.sensors;
            for r in o.rows.iter().filter(|r| r.param.key == p.key) {
                let mut z = r.z();
                if z.is_nan() {
                    missing_sigma += 1;
                    continue;
                }
                if p.key == CLOCK.key {
                    let n = r.group_n as f64;
                    z *= (n / (n - 1.0)).sqrt();
                }
                zs.push((z, o.preset, o.seed, &r.sensor));
            }
        }
        let n = zs.len();
        let rms = (zs.iter().map(|z| z.0 * z.0).sum::<f64>() / n.max(1) as f64).sqrt();
        let mean = zs.iter().map(|z| z.0).sum::<f64>() / n.max(1) as f64;
        let worst = zs
            .iter()
            .copied()
            .max_by(|a, b| a.0.abs().total_cmp(&b.0.abs()));
        eprintln!(
            "{:<11} {:>4} {:>5} {:>7.3} {:>7.3} {:>7.2}  {}",
            p.short,
            n,
            possible,
            rms,
            mean,
            worst.map_or(f64::NAN, |w| w.0.abs()),
            worst.map_or(String::new(), |w| format!("{} seed {} {}", w.1, w.2, w.3)),
        );
        for (pr, _, _) in VARIANTS {
            let sub: Vec<f64> = zs.iter().filter(|z| z.1 == pr).map(|z| z.0).collect();
            let m = sub.len().max(1) as f64;
            eprintln!(
                "  {pr:<16} n {:>3}  RMS {:.3}",
                sub.len(),
                (sub.iter().map(|z| z * z).sum::<f64>() / m).sqrt()
            );
        }
        if missing_sigma > 0 {
            fails.push(format!(
                "{}: {missing_sigma} estimates without a sigma",
                p.key
            ));
        }
        if (n as f64) < 0.8 * possible as f64 {
            fails.push(format!(
                "{}: only {n} of {possible} estimates to calibrate",
                p.key
            ));
        }
        if !(0.8..=1.25).contains(&rms) {
            fails.push(format!("{}: RMS of z {rms:.3} outside 0.8..1.25", p.key));
        }
        for (z, pr, seed, s) in &zs {
            if z.abs() > 4.0 {
                fails.push(format!("{}: z {z:.2} at {pr} seed {seed} {s}", p.key));
            }
        }
    }
    assert!(fails.is_empty(), "calibration: {fails:#?}");
}
