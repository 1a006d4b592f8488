//! Replay throughput on a GIADS-like load: 20 radars on a 4x5 grid about
//! 180 km apart, 3000 aircraft on straight legs (a tenth turning), some
//! PSR clutter. Prints plots/s with a null sink and with the Parquet sink,
//! and the process's peak RSS. Run: `cargo bench --bench replay`
//! (env RADALIGN_BENCH_SECONDS, default 300, sets the simulated span).

#[path = "../tests/track_support/mod.rs"]
mod track_support;

use std::time::Instant;

use radalign::model::{NoFeedback, SensorKind};
use radalign::track::{replay, NullSink, ParquetSink, TrackerConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use track_support::*;

fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| {
                l.split_whitespace()
                    .nth(1)
                    .and_then(|v| v.parse::<f64>().ok())
            })
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn main() {
    let seconds: f64 = std::env::var("RADALIGN_BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(300.0);
    let mut sensors = Vec::new();
    for i in 0..4 {
        for j in 0..5 {
            let kind = if (i + j) % 3 == 0 {
                SensorKind::Cmb
            } else {
                SensorKind::Mssr
            };
            let scan = [4.0, 5.0, 6.0, 8.0, 10.0][(i * 5 + j) % 5];
            sensors.push(sensor(
                &format!("R{:02}", i * 5 + j),
                47.0 + 1.6 * i as f64,
                4.0 + 2.5 * j as f64,
                kind,
                scan,
            ));
        }
    }
    let plane = plane_for(&sensors);
    let _ = plane;
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let mut targets = Vec::new();
    for k in 0..3000u32 {
        let x = rng.random_range(-450_000.0..450_000.0);
        let y = rng.random_range(-350_000.0..350_000.0);
        let mut t = Target::straight(
            (x, y),
            rng.random_range(0.0..360.0),
            rng.random_range(120.0..260.0),
            seconds,
        );
        t.alt_m = rng.random_range(1000.0..12000.0);
        t.mode_s = Some(0x100000 + k);
        t.mode3a = Some((k % 4096) as u16);
        if k % 10 == 0 {
            t.turn = Some((60.0, 120.0, 1.5f64.to_radians()));
        }
        targets.push(t);
    }
    let opt = GenOptions {
        duration_s: seconds,
        pd: 0.95,
        clutter_per_scan: 20,
        seed: 7,
        time_offset_ms: Vec::new(),
    };
    let t0 = Instant::now();
    let sc = generate(sensors, targets, &opt);
    let n = sc.plots.len();
    eprintln!(
        "generated {n} plots over {seconds} s in {:.1} s; peak RSS so far {:.0} MB",
        t0.elapsed().as_secs_f64(),
        peak_rss_mb()
    );
    let cfg = TrackerConfig::default();

    let t0 = Instant::now();
    let s = replay(
        sc.plot_stream(),
        &sc.sensors,
        &cfg,
        &mut NoFeedback,
        &mut NullSink,
    )
    .unwrap();
    let dt = t0.elapsed().as_secs_f64();
    println!(
        "replay (null sink): {n} plots in {dt:.2} s = {:.0} plots/s; tracks {} confirmed {} associated {:.3}",
        n as f64 / dt,
        s.counts.tracks,
        s.counts.confirmed_tracks,
        s.associated_fraction()
    );
    println!(
        "  outcomes [associated, initiated, gated_out, clutter, conflict] {:?}; merged {} deleted {}; {} clutter plots",
        s.counts.outcomes,
        s.counts.merged_tracks,
        s.counts.deleted_tracks,
        sc.plots.iter().filter(|g| g.target.is_none()).count()
    );

    let dir = tempfile::tempdir().unwrap();
    let ids = sc.sensors.iter().map(|s| s.id.clone()).collect();
    let mut sink = ParquetSink::create(dir.path(), ids, cfg.stream.row_group_rows, None).unwrap();
    let t0 = Instant::now();
    replay(
        sc.plot_stream(),
        &sc.sensors,
        &cfg,
        &mut NoFeedback,
        &mut sink,
    )
    .unwrap();
    let dt = t0.elapsed().as_secs_f64();
    let bytes: u64 = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum();
    println!(
        "replay (parquet sink): {n} plots in {dt:.2} s = {:.0} plots/s; {:.1} MB written",
        n as f64 / dt,
        bytes as f64 / 1e6
    );
    println!(
        "peak RSS {:.0} MB (includes the generated plots)",
        peak_rss_mb()
    );
}
