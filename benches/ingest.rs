//! Ingest throughput: plots/s from a zstd MCAP of single-plot JSON
//! messages (20 sensors), written with the fixture writer. A plain bench
//! binary (harness = false): `cargo bench --bench ingest`.
//!
//! Environment: `RADALIGN_BENCH_PLOTS` (default 2 000 000),
//! `RADALIGN_BENCH_OUT=FILE` writes the fixture there and stops,
//! `RADALIGN_BENCH_INPUT=FILE` ingests that file once (for a peak-RSS run
//! under `/usr/bin/time -v`). Besides wall time it reports the process's
//! CPU time (user + system, from /proc/self/stat): on a shared machine
//! plots per CPU-second is the figure that does not depend on the load.

use radalign::ingest::{ingest, IngestOptions};
use radalign::model::PlotMsg;
use radalign_testkit::{sensor, Fixture, FixtureOptions};
use std::io::BufWriter;
use std::time::Instant;

const T0: i64 = 1_767_225_600_000_000_000;

fn write_fixture<W: std::io::Write + std::io::Seek>(out: W, plots: usize) -> W {
    let mut f = Fixture::new(
        out,
        FixtureOptions {
            chunk_size: Some(1 << 20),
            ..FixtureOptions::default()
        },
    );
    let ids: Vec<String> = (0..20).map(|i| format!("R{i:02}")).collect();
    for (i, id) in ids.iter().enumerate() {
        f.sensor(
            &sensor(id, 45.0 + i as f64 * 0.3, 5.0 + i as f64 * 0.2),
            T0 as u64,
        );
    }
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    // About 4 ms between plots in reception order: 10^8 plots span ~4.6 days.
    for i in 0..plots {
        let s = (next() % 20) as usize;
        let t = T0 + i as i64 * 4_000_000 + (next() % 2_000_000_000) as i64;
        let p = PlotMsg {
            sensor: Some(ids[s].clone()),
            time_ns: t,
            range_m: 1000.0 + (next() % 400_000_000) as f64 / 1000.0,
            azimuth_deg: (next() % 360_000_000) as f64 / 1_000_000.0,
            height_m: Some((next() % 12_000) as f64),
            elevation_deg: None,
            mode3a: Some(format!("{:04o}", next() % 4096)),
            mode_s: Some(format!("{:06X}", next() % 0x100_0000)),
        };
        f.plot(&p, (t + 500_000_000) as u64);
    }
    f.finish()
}

/// User + system CPU seconds of this process so far (Linux; 0 elsewhere).
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return 0.0;
    };
    // Fields after the parenthesised command name; utime and stime are the
    // 14th and 15th fields, in clock ticks (100 per second on Linux).
    let rest = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

/// Peak resident set size so far, MB (VmHWM).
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
        .map_or(0.0, |kb| kb / 1024.0)
}

fn main() {
    // `cargo bench` passes `--bench`; ignore arguments.
    let plots: usize = std::env::var("RADALIGN_BENCH_PLOTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2_000_000);
    if let Ok(out) = std::env::var("RADALIGN_BENCH_OUT") {
        let f = std::fs::File::create(&out).expect("create fixture");
        let t = Instant::now();
        write_fixture(BufWriter::new(f), plots);
        eprintln!(
            "wrote {plots} plots to {out} in {:.1} s",
            t.elapsed().as_secs_f64()
        );
        return;
    }
    if let Ok(input) = std::env::var("RADALIGN_BENCH_INPUT") {
        let dir = tempfile::tempdir_in(".").expect("temp dir");
        let (t, c) = (Instant::now(), cpu_seconds());
        let s = ingest(
            &[input.into()],
            &dir.path().join("store"),
            &IngestOptions::default(),
        )
        .expect("ingest");
        let (dt, dc) = (t.elapsed().as_secs_f64(), cpu_seconds() - c);
        println!(
            "ingest: {} plots stored in {dt:.1} s wall, {dc:.1} s CPU ({:.2} M plots/s wall, {:.2} M plots per CPU-s), peak RSS {:.0} MB",
            s.counts.stored,
            s.counts.stored as f64 / dt / 1e6,
            s.counts.stored as f64 / dc / 1e6,
            peak_rss_mb()
        );
        return;
    }
    let dir = tempfile::tempdir().expect("temp dir");
    let input = dir.path().join("bench.mcap");
    let t = Instant::now();
    write_fixture(
        BufWriter::new(std::fs::File::create(&input).expect("create")),
        plots,
    );
    let size = std::fs::metadata(&input).expect("size").len();
    eprintln!(
        "fixture: {plots} plots, {:.1} MB zstd, written in {:.1} s",
        size as f64 / 1e6,
        t.elapsed().as_secs_f64()
    );
    let mut rates = Vec::new();
    for run in 0..3 {
        let store = dir.path().join(format!("store{run}"));
        let (t, c) = (Instant::now(), cpu_seconds());
        let s = ingest(
            std::slice::from_ref(&input),
            &store,
            &IngestOptions::default(),
        )
        .expect("ingest");
        let (dt, dc) = (t.elapsed().as_secs_f64(), cpu_seconds() - c);
        assert_eq!(s.counts.stored as usize, plots);
        let rate = plots as f64 / dt;
        eprintln!(
            "run {run}: {dt:.2} s wall, {dc:.2} s CPU: {:.2} M plots/s, {:.2} M plots per CPU-s",
            rate / 1e6,
            plots as f64 / dc / 1e6
        );
        rates.push((rate, plots as f64 / dc));
        std::fs::remove_dir_all(&store).expect("clean");
    }
    rates.sort_by(|a, b| a.0.total_cmp(&b.0));
    println!(
        "ingest: median {:.2} M plots/s wall ({:.2} M plots per CPU-s) over 3 runs ({plots} plots, {} threads, peak RSS {:.0} MB)",
        rates[1].0 / 1e6,
        rates[1].1 / 1e6,
        rayon::current_num_threads(),
        peak_rss_mb()
    );
}
