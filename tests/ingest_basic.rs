//! End-to-end ingest of well-formed recordings: round trip through the
//! store, global order, counting, containers (zstd, lz4, none, no chunks,
//! no summary), re-ingest and duplicates, determinism.

use radalign::ingest::{ingest, FileStatus, IngestOptions};
use radalign::model::{plot_from_msg, PlotBatchMsg, PlotMsg};
use radalign::store::{StoreReader, TimeRange};
use radalign_testkit::{plot, sensor, Fixture, FixtureOptions};
use std::path::{Path, PathBuf};

const T0: i64 = 1_767_225_600_000_000_000; // 2026-01-01T00:00:00Z

/// A recording of three sensors: single plots for R1 and R3, batches for
/// R2, in reception order (not sorted by time), crossing midnight.
fn recording(opts: FixtureOptions, n: usize, seed: u64) -> (Vec<u8>, Vec<(String, PlotMsg)>) {
    let mut f = Fixture::in_memory(opts);
    for (i, id) in ["R1", "R2", "R3"].iter().enumerate() {
        f.sensor(&sensor(id, 50.0 + i as f64, 8.0), T0 as u64);
    }
    let mut all = Vec::new();
    let mut x = seed;
    let mut next = || {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        x >> 11
    };
    let mut i = 0;
    while i < n {
        // Around midnight of 2026-01-02 so that two date partitions exist.
        let t = T0 + 86_400_000_000_000 - 30_000_000_000 + (next() % 60_000_000_000) as i64;
        let r = 1000.0 + (next() % 200_000) as f64 * 0.5;
        let a = (next() % 36_000) as f64 * 0.01;
        match next() % 3 {
            0 => {
                let p = plot(Some("R1"), t, r, a);
                f.plot(&p, t as u64 + 1_000_000);
                all.push(("R1".to_string(), p));
                i += 1;
            }
            1 => {
                let mut p = plot(Some("R3"), t, r, a);
                p.height_m = None;
                p.mode3a = None;
                f.plot(&p, t as u64 + 1_000_000);
                all.push(("R3".to_string(), p));
                i += 1;
            }
            _ => {
                let k = 1 + (next() % 5) as usize;
                let plots: Vec<PlotMsg> = (0..k)
                    .map(|j| plot(None, t + j as i64 * 1000, r + j as f64, a))
                    .collect();
                for p in &plots {
                    all.push(("R2".to_string(), p.clone()));
                }
                i += k;
                f.batch(
                    &PlotBatchMsg {
                        sensor: "R2".into(),
                        plots,
                    },
                    t as u64,
                );
            }
        }
        if next() % 500 == 0 {
            f.other("foxglove.Log", b"{\"msg\":\"hi\"}", t as u64);
        }
    }
    (f.into_bytes(), all)
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// All plots of the store, in stream order.
fn read_all(store: &Path) -> Vec<radalign::model::Plot> {
    let r = StoreReader::open(store).unwrap();
    r.plots(TimeRange::ALL)
        .unwrap()
        .map(|p| p.unwrap())
        .collect()
}

/// The expected stream: validated plots, deduplicated, in (time, sensor, id) order.
fn expected(all: &[(String, PlotMsg)]) -> Vec<radalign::model::Plot> {
    let ids = ["R1", "R2", "R3"];
    let mut v: Vec<_> = all
        .iter()
        .map(|(s, p)| {
            let idx = ids.iter().position(|x| x == s).unwrap() as u16;
            plot_from_msg(p, s, idx).unwrap()
        })
        .collect();
    v.sort_by(|a, b| {
        (
            a.time_ns,
            a.sensor,
            a.plot_id,
            a.range_m.to_bits(),
            a.azimuth_deg.to_bits(),
        )
            .cmp(&(
                b.time_ns,
                b.sensor,
                b.plot_id,
                b.range_m.to_bits(),
                b.azimuth_deg.to_bits(),
            ))
    });
    v.dedup_by(|a, b| {
        a.sensor == b.sensor
            && a.time_ns == b.time_ns
            && a.range_m == b.range_m
            && a.azimuth_deg == b.azimuth_deg
    });
    v
}

#[test]
fn round_trip_every_container() {
    use mcap::Compression;
    let variants = [
        ("zstd", Some(Compression::Zstd), Some(16 * 1024), true),
        ("lz4", Some(Compression::Lz4), Some(16 * 1024), true),
        ("plain", None, Some(16 * 1024), true),
        ("nosummary", Some(Compression::Zstd), Some(16 * 1024), false),
        ("unchunked", None, None, false),
    ];
    for (name, compression, chunk_size, summary) in variants {
        let dir = tempfile::tempdir().unwrap();
        let (bytes, all) = recording(
            FixtureOptions {
                compression,
                chunk_size,
                summary,
            },
            3000,
            7,
        );
        let input = write(dir.path(), "rec.mcap", &bytes);
        let store = dir.path().join("store");
        let opts = IngestOptions {
            spill_plots: 700, // several sorted runs
            part_rows: 400,   // several parts per partition
            ..IngestOptions::default()
        };
        let s = ingest(&[input], &store, &opts).unwrap();
        let c = s.counts;
        assert!(c.balanced(), "{name}: {c:?}");
        assert_eq!(c.plots as usize, all.len(), "{name}");
        assert_eq!(c.quarantined, 0, "{name}: {c:?}");
        assert_eq!(c.sensor_messages, 3, "{name}");
        assert!(c.skipped > 0, "{name}");
        assert!(
            s.files[0].warnings.is_empty(),
            "{name}: {:?}",
            s.files[0].warnings
        );
        let want = expected(&all);
        assert_eq!(c.stored as usize, want.len(), "{name}");
        assert_eq!(c.duplicates as usize, all.len() - want.len(), "{name}");
        let got = read_all(&store);
        assert_eq!(got.len(), want.len(), "{name}");
        assert!(
            got == want,
            "{name}: stream differs from the expected order"
        );
        let r = StoreReader::open(&store).unwrap();
        assert_eq!(
            r.sensors()
                .iter()
                .map(|s| s.id.as_str())
                .collect::<Vec<_>>(),
            ["R1", "R2", "R3"]
        );
        assert_eq!(r.input_counts(), c);
        let dates: std::collections::BTreeSet<_> =
            r.manifest().parts.iter().map(|p| p.date.clone()).collect();
        assert_eq!(
            dates.into_iter().collect::<Vec<_>>(),
            ["2026-01-01", "2026-01-02"]
        );
    }
}

#[test]
fn time_range_and_projection() {
    let dir = tempfile::tempdir().unwrap();
    let (bytes, all) = recording(FixtureOptions::default(), 2000, 11);
    let input = write(dir.path(), "rec.mcap", &bytes);
    let store = dir.path().join("store");
    ingest(
        &[input],
        &store,
        &IngestOptions {
            part_rows: 300,
            ..Default::default()
        },
    )
    .unwrap();
    let want = expected(&all);
    let from = want[want.len() / 4].time_ns;
    let to = want[3 * want.len() / 4].time_ns;
    let r = StoreReader::open(&store).unwrap();
    let got: Vec<_> = r
        .plots(TimeRange {
            from_ns: Some(from),
            to_ns: Some(to),
        })
        .unwrap()
        .map(|p| p.unwrap())
        .collect();
    let w: Vec<_> = want
        .iter()
        .filter(|p| p.time_ns >= from && p.time_ns < to)
        .copied()
        .collect();
    assert_eq!(got, w);
    let cols = radalign::store::PlotColumns {
        height: false,
        elevation: false,
        codes: true,
    };
    let got: Vec<_> = r
        .plots_projected(TimeRange::ALL, cols)
        .unwrap()
        .map(|p| p.unwrap())
        .collect();
    assert_eq!(got.len(), want.len());
    assert!(got.iter().all(|p| p.height_m.is_none()));
    assert!(got
        .iter()
        .zip(&want)
        .all(|(a, b)| a.mode_s == b.mode_s && a.time_ns == b.time_ns));
}

#[test]
fn reingest_changes_nothing_and_overlap_is_deduplicated() {
    let dir = tempfile::tempdir().unwrap();
    let (bytes, all) = recording(FixtureOptions::default(), 2000, 3);
    let a = write(dir.path(), "a.mcap", &bytes);
    let store = dir.path().join("store");
    let s1 = ingest(std::slice::from_ref(&a), &store, &IngestOptions::default()).unwrap();
    let snapshot = |p: &Path| {
        let mut v = Vec::new();
        for e in walk(p) {
            v.push((e.clone(), std::fs::read(&e).unwrap()));
        }
        v
    };
    let before = snapshot(&store);
    let s2 = ingest(std::slice::from_ref(&a), &store, &IngestOptions::default()).unwrap();
    assert_eq!(s2.files[0].status, FileStatus::AlreadyIngested);
    assert_eq!(s2.counts.messages, 0);
    assert_eq!(snapshot(&store), before, "re-ingest modified the store");

    // A second recording overlapping the first: half of its plots are the
    // first's (same sensor, time, range, azimuth), half are new.
    let mut f = Fixture::in_memory(FixtureOptions::default());
    let mut new = 0;
    for (k, (s, p)) in all.iter().enumerate().filter(|(_, (s, _))| s != "R2") {
        if k % 2 == 0 {
            f.plot(p, p.time_ns as u64);
        } else {
            let mut q = p.clone();
            q.range_m += 0.25;
            f.plot(&q, q.time_ns as u64);
            new += 1;
        }
        let _ = s;
    }
    let b = write(dir.path(), "b.mcap", &f.into_bytes());
    let s3 = ingest(&[b], &store, &IngestOptions::default()).unwrap();
    let c = s3.counts;
    assert!(c.balanced());
    assert_eq!(c.stored, new, "{c:?}");
    assert_eq!(c.duplicates, c.plots - new);
    assert_eq!(s3.store_plots, s1.counts.stored + new);
    assert_eq!(read_all(&store).len() as u64, s3.store_plots);
}

#[test]
fn output_is_deterministic() {
    // Same input path (the parts record it), two stores, different batch
    // and spill sizes: the parts must be byte-identical.
    let dir = tempfile::tempdir().unwrap();
    let (bytes, _) = recording(FixtureOptions::default(), 3000, 5);
    let input = write(dir.path(), "rec.mcap", &bytes);
    let run = |k: usize, opts: IngestOptions| {
        let store = dir.path().join(format!("store{k}"));
        ingest(std::slice::from_ref(&input), &store, &opts).unwrap();
        walk(&store)
            .into_iter()
            .filter(|p| p.extension().is_some_and(|e| e == "parquet" || e == "json"))
            .map(|p| {
                (
                    p.strip_prefix(&store).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                )
            })
            .collect::<Vec<_>>()
    };
    let a = run(
        0,
        IngestOptions {
            spill_plots: 500,
            batch_bytes: 20_000,
            ..Default::default()
        },
    );
    let b = run(1, IngestOptions::default());
    assert!(a.len() > 3);
    assert_eq!(a, b);
}

fn walk(p: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(p) {
        let mut es: Vec<_> = rd.map(|e| e.unwrap().path()).collect();
        es.sort();
        for e in es {
            if e.is_dir() {
                out.extend(walk(&e));
            } else {
                out.push(e);
            }
        }
    }
    out
}

#[test]
fn lock_and_debris() {
    let dir = tempfile::tempdir().unwrap();
    let (bytes, _) = recording(FixtureOptions::default(), 500, 9);
    let a = write(dir.path(), "a.mcap", &bytes);
    let store = dir.path().join("store");
    std::fs::create_dir_all(&store).unwrap();
    // A live ingest (this process) holds the lock: refused, nothing written.
    std::fs::write(store.join(".ingest.lock"), std::process::id().to_string()).unwrap();
    let e = ingest(std::slice::from_ref(&a), &store, &IngestOptions::default()).unwrap_err();
    assert!(e.to_string().contains("locked"), "{e}");
    assert!(!store.join("manifest.json").exists());
    // A dead process's lock is taken over.
    std::fs::write(store.join(".ingest.lock"), "4000000000").unwrap();
    let s1 = ingest(&[a], &store, &IngestOptions::default()).unwrap();
    assert!(!store.join(".ingest.lock").exists());
    // Debris of an interrupted run: an unlisted part, a temp part, a scratch
    // folder, a temp manifest. The reader ignores them; the next ingest
    // removes them.
    let part_dir = store.join("plots/date=2026-01-02/sensor=R1");
    std::fs::copy(
        walk(&part_dir).into_iter().next().unwrap(),
        part_dir.join("part-00077.parquet"),
    )
    .unwrap();
    std::fs::write(part_dir.join("part-00078.parquet.123.tmp"), b"x").unwrap();
    std::fs::create_dir_all(store.join(".ingest-scratch-123")).unwrap();
    std::fs::write(store.join("manifest.json.123.tmp"), b"{").unwrap();
    assert_eq!(read_all(&store).len() as u64, s1.store_plots);
    let (bytes, _) = recording(FixtureOptions::default(), 300, 10);
    let b = write(dir.path(), "b.mcap", &bytes);
    ingest(&[b], &store, &IngestOptions::default()).unwrap();
    assert!(!part_dir.join("part-00077.parquet").exists());
    assert!(!part_dir.join("part-00078.parquet.123.tmp").exists());
    assert!(!store.join(".ingest-scratch-123").exists());
    assert!(!store.join("manifest.json.123.tmp").exists());
}
