//! Bad input, one test per case of the issue: truncation, corrupt chunks,
//! malformed and out-of-range messages, undescribed sensors, hostile ids
//! and record lengths. Oracles are independent of the ingest code: the
//! mcap crate's own readers and the fixtures' known contents.

use arrow_array::cast::AsArray;
use arrow_array::types::UInt64Type;
use arrow_array::Array;
use mcap::Compression;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use radalign::ingest::{ingest, IngestOptions};
use radalign::store::{StoreReader, TimeRange};
use radalign_testkit::{plot, sensor, Fixture, FixtureOptions};
use std::path::{Path, PathBuf};

const T0: i64 = 1_767_225_600_000_000_000; // 2026-01-01T00:00:00Z

#[derive(Debug)]
struct QRow {
    message_index: Option<u64>,
    chunk_index: Option<u64>,
    kind: String,
    reason: String,
    plots: u32,
    raw: Vec<u8>,
}

fn quarantine(store: &Path) -> Vec<QRow> {
    let m = StoreReader::open(store).unwrap();
    let mut out = Vec::new();
    for q in &m.manifest().quarantine {
        let f = std::fs::File::open(store.join(&q.path)).unwrap();
        for b in ParquetRecordBatchReaderBuilder::try_new(f)
            .unwrap()
            .build()
            .unwrap()
        {
            let b = b.unwrap();
            let col = |n: &str| b.column(b.schema().index_of(n).unwrap()).clone();
            let (mi, ci, kind, reason, plots, raw) = (
                col("message_index"),
                col("chunk_index"),
                col("kind"),
                col("reason"),
                col("plots"),
                col("raw"),
            );
            for i in 0..b.num_rows() {
                let opt = |a: &arrow_array::ArrayRef| {
                    let a = a.as_primitive::<UInt64Type>();
                    a.is_valid(i).then(|| a.value(i))
                };
                out.push(QRow {
                    message_index: opt(&mi),
                    chunk_index: opt(&ci),
                    kind: kind.as_string::<i32>().value(i).to_string(),
                    reason: reason.as_string::<i32>().value(i).to_string(),
                    plots: plots
                        .as_primitive::<arrow_array::types::UInt32Type>()
                        .value(i),
                    raw: raw.as_binary::<i32>().value(i).to_vec(),
                });
            }
        }
    }
    out
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// `n` single-plot messages of R1 and R2 in small chunks.
fn simple(opts: FixtureOptions, n: usize) -> Vec<u8> {
    let mut f = Fixture::in_memory(opts);
    f.sensor(&sensor("R1", 50.0, 8.0), T0 as u64);
    f.sensor(&sensor("R2", 51.0, 8.0), T0 as u64);
    for i in 0..n {
        let t = T0 + i as i64 * 1_000_000;
        let id = if i % 2 == 0 { "R1" } else { "R2" };
        f.plot(
            &plot(Some(id), t, 10_000.0 + i as f64, (i % 360) as f64),
            t as u64,
        );
    }
    f.into_bytes()
}

fn small_chunks(compression: Option<Compression>) -> FixtureOptions {
    FixtureOptions {
        compression,
        chunk_size: Some(4096),
        summary: true,
    }
}

fn stored(store: &Path) -> usize {
    StoreReader::open(store)
        .unwrap()
        .plots(TimeRange::ALL)
        .unwrap()
        .inspect(|p| assert!(p.is_ok(), "{p:?}"))
        .count()
}

#[test]
fn truncated_recording_keeps_complete_chunks() {
    let full = simple(small_chunks(Some(Compression::Zstd)), 3000);
    let summary = mcap::Summary::read(&full).unwrap().unwrap();
    let chunks = &summary.chunk_indexes;
    assert!(chunks.len() > 6);
    // Cut in the middle of the fifth chunk: no footer, partial last chunk.
    let c = &chunks[4];
    let cut = (c.chunk_start_offset + c.chunk_length / 2) as usize;
    let bytes = &full[..cut];
    // Oracle: the mcap crate's stream yields every complete chunk's messages
    // before it fails.
    let opts = mcap::read::Options::IgnoreEndMagic.into();
    let oracle = mcap::MessageStream::new_with_options(bytes, opts)
        .unwrap()
        .take_while(|m| m.is_ok())
        .count() as u64;
    let in_chunks: u64 = chunks[..4]
        .iter()
        .map(|ci| summary.stream_chunk(&full, ci).unwrap().count() as u64)
        .sum();
    assert_eq!(oracle, in_chunks);

    let dir = tempfile::tempdir().unwrap();
    let input = write(dir.path(), "cut.mcap", bytes);
    let store = dir.path().join("store");
    let s = ingest(&[input], &store, &IngestOptions::default()).unwrap();
    assert_eq!(s.counts.messages, oracle, "{:?}", s.counts);
    assert_eq!(s.counts.stored, oracle - 2); // two sensor messages
    assert!(s.counts.balanced());
    assert!(
        s.files[0].warnings.iter().any(|w| w.contains("truncated")),
        "{:?}",
        s.files[0].warnings
    );
    let m = StoreReader::open(&store).unwrap();
    assert!(m.manifest().files[0]
        .warnings
        .iter()
        .any(|w| w.contains("truncated")));
    assert_eq!(stored(&store) as u64, oracle - 2);

    // Cut exactly after a complete chunk (the footer is missing): still a
    // truncation, every message kept.
    let end = (chunks[5].chunk_start_offset + chunks[5].chunk_length) as usize;
    let input = write(dir.path(), "cut2.mcap", &full[..end]);
    let store2 = dir.path().join("store2");
    let s = ingest(&[input], &store2, &IngestOptions::default()).unwrap();
    assert!(s.files[0].warnings.iter().any(|w| w.contains("truncated")));
    assert!(s.counts.messages >= in_chunks);
}

/// Messages of chunk `k` of `bytes`.
fn chunk_messages(bytes: &[u8], k: usize) -> u64 {
    let s = mcap::Summary::read(bytes).unwrap().unwrap();
    s.stream_chunk(bytes, &s.chunk_indexes[k]).unwrap().count() as u64
}

fn corrupt_one_chunk(compression: Option<Compression>, expect_reason: &str) {
    let mut bytes = simple(small_chunks(compression), 2000);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let k = 2;
    let ci = &summary.chunk_indexes[k];
    let in_chunk = chunk_messages(&bytes, k);
    let total: u64 = (0..summary.chunk_indexes.len())
        .map(|i| chunk_messages(&bytes, i))
        .sum();
    let start = ci.compressed_data_offset().unwrap() as usize;
    let mid = start + ci.compressed_size as usize / 2;
    // In an uncompressed chunk, change a digit: the JSON stays valid, only
    // the CRC can tell.
    if compression.is_none() {
        let pos = (mid..).find(|&i| bytes[i].is_ascii_digit()).unwrap();
        bytes[pos] = if bytes[pos] == b'1' { b'2' } else { b'1' };
    } else {
        for b in &mut bytes[mid..mid + 8] {
            *b ^= 0x5a;
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let input = write(dir.path(), "bad.mcap", &bytes);
    let store = dir.path().join("store");
    let s = ingest(&[input], &store, &IngestOptions::default()).unwrap();
    let c = s.counts;
    assert_eq!(c.quarantined_chunks, 1, "{c:?}");
    assert_eq!(c.messages, total - in_chunk);
    assert_eq!(c.stored, total - in_chunk - 2);
    assert!(c.balanced());
    let q = quarantine(&store);
    assert_eq!(q.len(), 1, "{q:?}");
    assert_eq!(q[0].kind, "chunk");
    assert_eq!(q[0].chunk_index, Some(k as u64));
    assert!(
        q[0].reason.to_lowercase().contains(expect_reason),
        "{}",
        q[0].reason
    );
    // The raw bytes are the head of the chunk record body.
    let body_start = ci.chunk_start_offset as usize + 9;
    assert_eq!(q[0].raw, bytes[body_start..body_start + q[0].raw.len()]);
    assert!(!q[0].raw.is_empty() && q[0].raw.len() <= 4096);
}

#[test]
fn corrupt_zstd_chunk_is_quarantined() {
    corrupt_one_chunk(Some(Compression::Zstd), "");
}

#[test]
fn corrupt_lz4_chunk_is_quarantined() {
    corrupt_one_chunk(Some(Compression::Lz4), "");
}

#[test]
fn crc_mismatch_is_quarantined() {
    corrupt_one_chunk(None, "crc");
}

#[test]
fn bad_messages_are_quarantined_with_reasons() {
    let mut f = Fixture::in_memory(FixtureOptions::default());
    f.sensor(&sensor("R1", 50.0, 8.0), T0 as u64);
    let mut bad_sensor = sensor("R9", 50.0, 8.0);
    bad_sensor.sigma_range_m = -1.0;
    f.sensor(&bad_sensor, T0 as u64);
    let good = |t: i64| plot(Some("R1"), T0 + t, 5000.0, 10.0);
    let lt = T0 as u64;
    let mut cases: Vec<(Vec<u8>, &str, &str)> = Vec::new(); // raw, kind, reason fragment
    cases.push((
        b"{not json".to_vec(),
        "message",
        "invalid radalign.plot json",
    ));
    cases.push((
        br#"{"sensor":"R1","time_ns":1767225600000000000,"azimuth_deg":1.0}"#.to_vec(),
        "message",
        "missing field `range_m`",
    ));
    cases.push((
        br#"{"sensor":"R1","time_ns":1767225600000000000,"range_m":1e999,"azimuth_deg":1.0}"#
            .to_vec(),
        "message",
        "json",
    ));
    cases.push((
        br#"{"sensor":"R1","time_ns":1767225600000000000,"range_m":NaN,"azimuth_deg":1.0}"#
            .to_vec(),
        "message",
        "json",
    ));
    cases.push((
        br#"{"sensor":"../../etc","time_ns":1767225600000000000,"range_m":5.0,"azimuth_deg":1.0}"#
            .to_vec(),
        "message",
        "sensor id",
    ));
    cases.push((
        format!(
            r#"{{"sensor":"{}","time_ns":1767225600000000000,"range_m":5.0,"azimuth_deg":1.0}}"#,
            "x".repeat(33)
        )
        .into_bytes(),
        "message",
        "sensor id",
    ));
    cases.push((
        br#"{"time_ns":1767225600000000000,"range_m":5.0,"azimuth_deg":1.0}"#.to_vec(),
        "message",
        "without a sensor",
    ));
    let mut p = good(1);
    p.range_m = -3.0;
    cases.push((serde_json::to_vec(&p).unwrap(), "plot", "range_m"));
    let mut p = good(2);
    p.azimuth_deg = 360.0;
    cases.push((serde_json::to_vec(&p).unwrap(), "plot", "azimuth_deg"));
    let mut p = good(3);
    p.time_ns = T0 + 3 * 86_400_000_000_000;
    cases.push((serde_json::to_vec(&p).unwrap(), "plot", "log_time"));
    let mut p = good(4);
    p.time_ns = -5;
    cases.push((serde_json::to_vec(&p).unwrap(), "plot", "plausible window"));
    let mut p = good(5);
    p.mode3a = Some("7800".into());
    cases.push((serde_json::to_vec(&p).unwrap(), "plot", "mode3a"));
    let mut p = good(6);
    p.sensor = Some("R7".into()); // never described
    cases.push((serde_json::to_vec(&p).unwrap(), "plot", "not described"));
    for (raw, _, _) in &cases {
        f.raw_plot(raw, lt);
    }
    // Good plots among them, and one other-schema message.
    for t in 10..20 {
        f.plot(&good(t), lt);
    }
    f.other("foxglove.Log", b"{}", lt);
    let dir = tempfile::tempdir().unwrap();
    let input = write(dir.path(), "bad.mcap", &f.into_bytes());
    let store = dir.path().join("store");
    let s = ingest(&[input], &store, &IngestOptions::default()).unwrap();
    let c = s.counts;
    assert!(c.balanced(), "{c:?}");
    assert_eq!(c.messages, 2 + cases.len() as u64 + 10 + 1);
    assert_eq!(c.sensor_messages, 1);
    assert_eq!(c.skipped, 1);
    assert_eq!(c.stored, 10);
    assert_eq!(c.quarantined, cases.len() as u64 + 1, "{c:?}");
    let q = quarantine(&store);
    assert_eq!(q.len(), cases.len() + 1, "{q:#?}");
    // Message 1 is the invalid sensor description.
    let bad_s = q.iter().find(|r| r.message_index == Some(1)).unwrap();
    assert!(bad_s.reason.contains("sigma_range_m"), "{}", bad_s.reason);
    for (k, (raw, kind, frag)) in cases.iter().enumerate() {
        let idx = 2 + k as u64;
        let row = q
            .iter()
            .find(|r| r.message_index == Some(idx))
            .unwrap_or_else(|| panic!("case {k} not quarantined: {q:#?}"));
        assert_eq!(row.kind, *kind, "case {k}: {}", row.reason);
        assert!(
            row.reason.to_lowercase().contains(&frag.to_lowercase()),
            "case {k}: {}",
            row.reason
        );
        assert_eq!(&row.raw, raw, "case {k}");
        assert_eq!(row.plots, u32::from(*kind == "plot"));
    }
    // No path outside the store was created from a hostile id.
    assert!(!dir.path().join("etc").exists());
    let parts = StoreReader::open(&store).unwrap().manifest().parts.clone();
    assert!(parts.iter().all(|p| p.sensor == "R1"));
}

#[test]
fn sensor_described_after_its_plots_and_by_sensors_file() {
    let mut f = Fixture::in_memory(FixtureOptions::default());
    for i in 0..20 {
        f.plot(&plot(Some("R1"), T0 + i, 5000.0, 1.0), T0 as u64);
        f.plot(&plot(Some("R2"), T0 + i, 5000.0, 1.0), T0 as u64);
        f.plot(&plot(Some("R3"), T0 + i, 5000.0, 1.0), T0 as u64);
    }
    f.sensor(&sensor("R1", 50.0, 8.0), T0 as u64); // after its plots
    let dir = tempfile::tempdir().unwrap();
    let input = write(dir.path(), "late.mcap", &f.into_bytes());
    let sensors = dir.path().join("sensors.json");
    let mut r2 = sensor("R2", 52.0, 9.0);
    r2.name = Some("from file".into());
    std::fs::write(&sensors, serde_json::to_vec(&vec![r2.clone()]).unwrap()).unwrap();
    let store = dir.path().join("store");
    let opts = IngestOptions {
        sensors_file: Some(sensors),
        ..Default::default()
    };
    let s = ingest(&[input], &store, &opts).unwrap();
    assert_eq!(s.counts.stored, 40, "{:?}", s.counts);
    assert_eq!(s.counts.quarantined_plots, 20);
    let q = quarantine(&store);
    assert_eq!(q.len(), 20);
    assert!(q
        .iter()
        .all(|r| r.reason.contains("\"R3\"") && r.kind == "plot"));
    // The raw bytes of a late-judged plot are its message.
    let want = serde_json::to_vec(&plot(Some("R3"), T0, 5000.0, 1.0)).unwrap();
    assert!(q.iter().any(|r| r.raw == want));
    let r = StoreReader::open(&store).unwrap();
    assert_eq!(r.sensors().len(), 2);
    assert_eq!(r.sensors()[1], r2);
    let sj: Vec<radalign::model::Sensor> =
        serde_json::from_slice(&std::fs::read(store.join("sensors.json")).unwrap()).unwrap();
    assert_eq!(sj, r.sensors());
}

/// A minimal MCAP byte stream: magic, header, then `records`.
fn handmade(records: &[(u8, Vec<u8>)], footer: bool) -> Vec<u8> {
    let mut v = b"\x89MCAP0\r\n".to_vec();
    let rec = |v: &mut Vec<u8>, op: u8, body: &[u8], len: Option<u64>| {
        v.push(op);
        v.extend_from_slice(&len.unwrap_or(body.len() as u64).to_le_bytes());
        v.extend_from_slice(body);
    };
    let mut header = Vec::new();
    for s in ["", "test"] {
        header.extend_from_slice(&(s.len() as u32).to_le_bytes());
        header.extend_from_slice(s.as_bytes());
    }
    rec(&mut v, 0x01, &header, None);
    for (op, body) in records {
        rec(&mut v, *op, body, None);
    }
    if footer {
        rec(&mut v, 0x02, &[0u8; 20], None);
        v.extend_from_slice(b"\x89MCAP0\r\n");
    }
    v
}

#[test]
fn hostile_record_lengths_do_not_allocate() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    // A top-level record claiming 2^62 bytes.
    let mut v = handmade(&[], false);
    v.push(0x05);
    v.extend_from_slice(&(1u64 << 62).to_le_bytes());
    v.extend_from_slice(&[0u8; 64]);
    let a = write(dir.path(), "huge-record.mcap", &v);

    // An uncompressed chunk (CRC 0: unchecked) whose inner record claims 2^60 bytes.
    let mut inner = vec![0x05];
    inner.extend_from_slice(&(1u64 << 60).to_le_bytes());
    inner.extend_from_slice(&[0u8; 32]);
    let mut chunk = Vec::new();
    chunk.extend_from_slice(&0u64.to_le_bytes());
    chunk.extend_from_slice(&0u64.to_le_bytes());
    chunk.extend_from_slice(&(inner.len() as u64).to_le_bytes());
    chunk.extend_from_slice(&0u32.to_le_bytes());
    chunk.extend_from_slice(&0u32.to_le_bytes()); // compression ""
    chunk.extend_from_slice(&(inner.len() as u64).to_le_bytes());
    chunk.extend_from_slice(&inner);
    let b = write(
        dir.path(),
        "huge-inner.mcap",
        &handmade(&[(0x06, chunk.clone())], true),
    );

    // A zstd chunk declaring a 2^50-byte uncompressed size.
    let mut z = Vec::new();
    z.extend_from_slice(&0u64.to_le_bytes());
    z.extend_from_slice(&0u64.to_le_bytes());
    z.extend_from_slice(&(1u64 << 50).to_le_bytes());
    z.extend_from_slice(&0u32.to_le_bytes());
    z.extend_from_slice(&4u32.to_le_bytes());
    z.extend_from_slice(b"zstd");
    z.extend_from_slice(&16u64.to_le_bytes());
    z.extend_from_slice(&[0x28, 0xb5, 0x2f, 0xfd, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
    let c = write(dir.path(), "huge-zstd.mcap", &handmade(&[(0x06, z)], true));

    let opts = IngestOptions {
        record_length_limit: 1 << 20,
        ..Default::default()
    };
    let s = ingest(&[a, b, c], &store, &opts).unwrap();
    assert!(s.counts.balanced());
    assert_eq!(s.counts.stored, 0);
    assert!(
        s.files[0]
            .warnings
            .iter()
            .any(|w| w.contains("too large") || w.contains("unreadable")),
        "{:?}",
        s.files[0].warnings
    );
    assert_eq!(s.files[1].counts.quarantined_chunks, 1, "{:?}", s.files[1]);
    assert_eq!(s.files[2].counts.quarantined_chunks, 1, "{:?}", s.files[2]);
    let q = quarantine(&store);
    assert!(q.iter().any(|r| r.kind == "chunk"));
}

#[test]
fn not_an_mcap_file_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let input = write(dir.path(), "notes.mcap", b"hello, this is not MCAP at all");
    let store = dir.path().join("store");
    let e = ingest(&[input], &store, &IngestOptions::default()).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("notes.mcap") && msg.contains("not an MCAP"),
        "{msg}"
    );
    let e = ingest(
        &[dir.path().join("missing.mcap")],
        &store,
        &IngestOptions::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("missing.mcap"));
    // The failed run left no manifest behind.
    assert!(!store.join("manifest.json").exists());
}

/// A recording's plots dated one per day over 3000 days (a 63 KB file made
/// thousands of part files): the days outside the recording's span are
/// quarantined with their reason, the span is stored, counts balance; a
/// second recording period in the same file with more than a handful of
/// plots is kept.
#[test]
fn plots_far_outside_the_recording_do_not_fan_out() {
    const DAY: i64 = 86_400_000_000_000;
    let mut f = Fixture::in_memory(FixtureOptions::default());
    f.sensor(&sensor("R1", 50.0, 8.0), T0 as u64);
    let mut at = |t: i64| f.plot(&plot(Some("R1"), t, 5000.0, 10.0), 0);
    // The recording: 500 plots over two days across midnight.
    for i in 0..500 {
        at(T0 - DAY / 2 + i * (DAY / 500));
    }
    // A second period ten days later, 200 plots: kept.
    for i in 0..200 {
        at(T0 + 10 * DAY + i * 1_000_000_000);
    }
    // 3000 strays, one a day from three years before.
    for d in 0..3000 {
        at(T0 - (3000 - d) * DAY - 5 * DAY);
    }
    let bytes = f.into_bytes();
    let dir = tempfile::tempdir().unwrap();
    let input = write(dir.path(), "strays.mcap", &bytes);
    let store = dir.path().join("store");
    let s = ingest(&[input], &store, &IngestOptions::default()).unwrap();
    let c = s.counts;
    assert_eq!(c.plots, 3700);
    assert_eq!(c.stored, 700, "{c:?}");
    assert_eq!(c.quarantined_plots, 3000);
    assert!(c.balanced(), "{c:?}");
    let m = StoreReader::open(&store).unwrap();
    let dates: std::collections::BTreeSet<&str> =
        m.manifest().parts.iter().map(|p| p.date.as_str()).collect();
    assert_eq!(
        dates.into_iter().collect::<Vec<_>>(),
        ["2025-12-31", "2026-01-01", "2026-01-11"]
    );
    let q = quarantine(&store);
    assert_eq!(q.len(), 3000);
    assert!(
        q.iter().all(|r| r.kind == "plot"
            && r.plots == 1
            && r.reason
                .contains("outside its recording's span 2025-12-31 to 2026-01-01")),
        "{:?}",
        q[0]
    );
    let w = &s.files[0].warnings;
    assert!(
        w.iter()
            .any(|w| w.starts_with("3000 plot(s) on 3000 day(s) outside")),
        "{w:?}"
    );
}

/// One record the linear pass cannot read (a chunk whose length field is
/// damaged, a chunk over the record limit) no longer costs the rest of the
/// file: ingest resumes from the summary's chunk index, quarantines that
/// one chunk and reads the others.
#[test]
fn unreadable_record_resumes_from_the_summary_chunk_index() {
    let bytes = simple(small_chunks(Some(Compression::Zstd)), 3000);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let n_chunks = summary.chunk_indexes.len();
    assert!(n_chunks > 6, "{n_chunks} chunks");
    let total: u64 = (0..n_chunks).map(|i| chunk_messages(&bytes, i)).sum();
    let k = 3;
    let in_chunk = chunk_messages(&bytes, k);

    // The length field of chunk k claims 2^40 bytes.
    let mut damaged = bytes.clone();
    let at = summary.chunk_indexes[k].chunk_start_offset as usize + 1;
    damaged[at..at + 8].copy_from_slice(&(1u64 << 40).to_le_bytes());
    let dir = tempfile::tempdir().unwrap();
    let input = write(dir.path(), "damaged-length.mcap", &damaged);
    let store = dir.path().join("store");
    let s = ingest(&[input], &store, &IngestOptions::default()).unwrap();
    let c = s.counts;
    assert_eq!(c.quarantined_chunks, 1, "{c:?}");
    assert_eq!(c.messages, total - in_chunk);
    assert!(c.balanced(), "{c:?}");
    assert_eq!(stored(&store) as u64, total - in_chunk - 2);
    let q = quarantine(&store);
    let chunk_rows: Vec<_> = q.iter().filter(|r| r.kind == "chunk").collect();
    assert_eq!(chunk_rows.len(), 1, "{q:?}");
    assert_eq!(chunk_rows[0].chunk_index, Some(k as u64));
    assert!(chunk_rows[0].reason.contains("indexed length"), "{q:?}");
    let w = &s.files[0].warnings;
    assert!(
        w.iter()
            .any(|w| w.contains("resumed from the summary's chunk index")
                && w.contains(&format!("{} further chunk(s)", n_chunks - k - 1))),
        "{w:?}"
    );

    // A chunk larger than the record limit, in the middle of the file.
    let mut f = Fixture::in_memory(small_chunks(None));
    f.sensor(&sensor("R1", 50.0, 8.0), T0 as u64);
    let one = |i: i64| plot(Some("R1"), T0 + i * 1_000_000, 10_000.0 + i as f64, 1.0);
    for i in 0..500 {
        f.plot(&one(i), (T0 + i) as u64);
    }
    f.flush();
    f.batch(
        &radalign::model::PlotBatchMsg {
            sensor: "R1".into(),
            plots: (500..2500)
                .map(|i| plot(None, T0 + i * 1_000_000, 10_000.0, 2.0))
                .collect(),
        },
        T0 as u64,
    );
    f.flush();
    for i in 2500..3000 {
        f.plot(&one(i), (T0 + i) as u64);
    }
    let bytes = f.into_bytes();
    let input = write(dir.path(), "oversize.mcap", &bytes);
    let store = dir.path().join("store2");
    let opts = IngestOptions {
        record_length_limit: 64 * 1024,
        ..Default::default()
    };
    let s = ingest(&[input], &store, &opts).unwrap();
    let c = s.counts;
    assert_eq!(c.quarantined_chunks, 1, "{c:?}");
    assert_eq!(c.stored, 1000, "{c:?}");
    assert!(c.balanced(), "{c:?}");
    let q = quarantine(&store);
    assert!(
        q.iter()
            .any(|r| r.kind == "chunk" && r.reason.contains("over the limit of 65536")),
        "{q:?}"
    );
}
