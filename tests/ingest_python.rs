//! The store opens as it is in DuckDB / pyarrow: ingests a fixture and runs
//! tests/python/check_store.py on it. Fails when neither module is
//! installed, unless RADALIGN_SKIP_PYTHON=1.

use radalign::ingest::{ingest, IngestOptions};
use radalign_testkit::{plot, sensor, Fixture, FixtureOptions};
mod common;
use common::python_check;

const T0: i64 = 1_767_225_600_000_000_000;

#[test]
fn duckdb_or_pyarrow_reads_the_store() {
    if std::env::var("RADALIGN_SKIP_PYTHON").as_deref() == Ok("1") {
        eprintln!("RADALIGN_SKIP_PYTHON=1: skipped");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let mut f = Fixture::in_memory(FixtureOptions::default());
    for id in ["R1", "R2", "007"] {
        f.sensor(&sensor(id, 50.0, 8.0), T0 as u64);
    }
    let mut n = 0u64;
    for i in 0..3000i64 {
        // Two dates, three sensors (one with a numeric-looking id).
        let t = T0 + 86_400_000_000_000 - 1_500_000_000 + i * 1_000_000;
        let id = ["R1", "R2", "007"][(i % 3) as usize];
        let mut p = plot(Some(id), t, 1000.0 + i as f64, (i % 360) as f64);
        if i % 7 == 0 {
            p.height_m = None;
            p.mode3a = None;
        }
        f.plot(&p, t as u64);
        n += 1;
    }
    f.raw_plot(b"{broken", T0 as u64);
    let input = dir.path().join("rec.mcap");
    std::fs::write(&input, f.into_bytes()).unwrap();
    let store = dir.path().join("store");
    let s = ingest(
        &[input],
        &store,
        &IngestOptions {
            part_rows: 700,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(s.counts.stored, n);
    let n = n.to_string();
    python_check(
        "check_store.py",
        &[store.as_os_str(), n.as_ref()],
        "install duckdb or pyarrow (pip install duckdb)",
    );
}
