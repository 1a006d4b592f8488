//! The replay's run tables as an analyst opens them (docs/run-format.md,
//! "Types of the three replay tables"): a replay of one transponder target
//! and one primary-only target, read back with radalign's typed reader and
//! with DuckDB / pyarrow (tests/python/check_run_tables.py; fails when
//! neither module is installed, unless RADALIGN_SKIP_PYTHON=1).

mod common;
mod track_support;

use std::collections::BTreeMap;

use common::python_check;
use radalign::model::NoFeedback;
use radalign::run_folder::for_each_batch;
use radalign::track::{replay, ParquetSink, TrackerConfig};
use track_support::*;

#[test]
fn heights_codes_and_times_as_an_analyst_reads_them() {
    let mut a = Target::straight((20_000.0, 10_000.0), 45.0, 200.0, 300.0);
    a.mode_s = Some(0x3C4A5F);
    a.mode3a = Some(0o1234);
    // No transponder: no Mode C, no codes, on every sensor.
    let b = Target::straight((-30_000.0, -20_000.0), 120.0, 180.0, 300.0);
    let mut sc = generate(
        three_sensors(),
        vec![a, b],
        &GenOptions {
            duration_s: 300.0,
            ..Default::default()
        },
    );
    for g in sc.plots.iter_mut().filter(|g| g.target == Some(1)) {
        g.plot.height_m = None;
        g.plot.mode3a = None;
        g.plot.mode_s = None;
    }
    let dir = tempfile::tempdir().unwrap();
    let cfg = TrackerConfig::default();
    let ids = sc.sensors.iter().map(|s| s.id.clone()).collect();
    let mut sink = ParquetSink::create(dir.path(), ids, 200, None).unwrap();
    replay(
        sc.plot_stream(),
        &sc.sensors,
        &cfg,
        &mut NoFeedback,
        &mut sink,
    )
    .unwrap();

    // Per track: (updates, updates with a Mode C height, a code seen,
    // updates with a geometric height).
    let mut tracks: BTreeMap<u64, (usize, usize, bool, usize)> = BTreeMap::new();
    let mut times = Vec::new();
    for_each_batch(&dir.path().join("tracks.parquet"), |b| {
        let (id, t, pid) = (b.col("track_id")?, b.col("time_ns")?, b.col("plot_id")?);
        let (alt, rate) = (b.col("alt_m")?, b.col("alt_rate_mps")?);
        let (sigma, source) = (b.col("alt_sigma_m")?, b.col("alt_source")?);
        let (m3, ms) = (b.col("mode3a")?, b.col("mode_s")?);
        for r in 0..b.rows() {
            pid.u64(r)?;
            times.push(t.time_ns(r)?);
            let h = alt.opt_f64(r)?;
            let s = sigma.opt_f64(r)?;
            assert_eq!(h.is_some(), rate.opt_f64(r)?.is_some(), "row {r}");
            assert_eq!(h.is_some(), s.is_some(), "row {r}");
            let src = source.str(r)?;
            assert_eq!(h.is_none(), src == "none", "row {r}: {src}");
            let e = tracks.entry(id.u64(r)?).or_default();
            e.0 += 1;
            match (h, s, src) {
                (Some(h), _, "mode_c") => {
                    assert!(
                        (h - 9000.0).abs() < 100.0,
                        "height {h}: Mode C, not a default"
                    );
                    e.1 += 1;
                }
                // Three 2-D radars see the target without transponder: its
                // height from their slant ranges, within its own sigma.
                (Some(h), Some(s), "geometric") => {
                    assert!(
                        (h - 9000.0).abs() < 4.0 * s && s < 1000.0,
                        "height {h} +- {s}"
                    );
                    e.3 += 1;
                }
                (None, None, "none") => {}
                other => panic!("row {r}: {other:?}"),
            }
            match (m3.opt_mode3a(r)?, ms.opt_mode_s(r)?) {
                (Some(0o1234), Some(0x3C4A5F)) => e.2 = true,
                (None, None) => {}
                other => panic!("codes {other:?}"),
            }
        }
        Ok::<(), radalign::run_folder::FileError>(())
    })
    .unwrap();
    assert!(
        times.iter().all(|&t| t >= T0_NS),
        "times are ns since the epoch"
    );
    let with_code = tracks.values().filter(|t| t.2 && t.1 > 0).count();
    let geometric = tracks
        .values()
        .filter(|t| t.0 > 10 && t.1 == 0 && !t.2 && t.3 > 0)
        .count();
    assert!(with_code >= 1 && geometric >= 1, "{tracks:?}");

    if std::env::var("RADALIGN_SKIP_PYTHON").as_deref() == Ok("1") {
        eprintln!("RADALIGN_SKIP_PYTHON=1: DuckDB / pyarrow check skipped");
        return;
    }
    let first = sc.plots.iter().map(|g| g.plot.time_ns).min().unwrap();
    let first = first.to_string();
    python_check(
        "check_run_tables.py",
        &[dir.path().as_os_str(), first.as_ref()],
        "install duckdb or pyarrow (pip install duckdb)",
    );
}
