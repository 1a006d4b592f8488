//! Entry points for the cargo-fuzz targets under `fuzz/` (and the corpus
//! replay test in `tests/fuzz_corpus.rs`): each takes arbitrary bytes, runs
//! one reader of untrusted input as radalign runs it, and panics only when
//! an invariant breaks (a panic inside the reader is a finding as well).
//! It owns no format; it calls the readers' own code and must not change
//! what they accept.

use crate::model::{Plot, Sensor, SensorKind};
use std::io::Cursor;

/// A decoded plot must satisfy the contract's value ranges.
fn check_plot(p: &Plot) {
    use crate::model::{ELEVATION_RANGE_DEG, HEIGHT_RANGE_M, MODE3A_LIMIT, MODE_S_LIMIT};
    assert!(p.range_m.is_finite() && p.range_m > 0.0, "{p:?}");
    assert!((0.0..360.0).contains(&p.azimuth_deg), "{p:?}");
    assert!(
        p.height_m.is_none_or(|h| HEIGHT_RANGE_M.contains(&h)),
        "{p:?}"
    );
    assert!(
        p.elevation_deg
            .is_none_or(|e| ELEVATION_RANGE_DEG.contains(&e)),
        "{p:?}"
    );
    assert!(p.mode3a.is_none_or(|c| c < MODE3A_LIMIT), "{p:?}");
    assert!(p.mode_s.is_none_or(|a| a < MODE_S_LIMIT), "{p:?}");
}

/// An MCAP file through ingest's reader: the linear pass in bounded
/// batches, every chunk decoded, channels resolved, every message decoded;
/// then the summary section and each chunk it indexes. Limits are small so
/// the fuzzer reaches them.
pub fn mcap_file(data: &[u8]) {
    use crate::ingest::source::{self, OuterReader, Unit};
    let limit = 1 << 16;
    let mut outer = OuterReader::new(Cursor::new(data), limit);
    let mut channels = crate::ingest::decode::Channels::default();
    let mut next_index = 0u64;
    loop {
        let Ok(units) = outer.next_batch(1 << 14) else {
            return;
        };
        if units.is_empty() {
            break;
        }
        for u in units {
            let recs = match u {
                Unit::Loose(r) => r,
                Unit::Chunk { body, .. } => match source::decode_chunk(&body, limit) {
                    Ok(r) => r,
                    Err(_) => continue,
                },
            };
            assert!(recs.data.len() <= limit.max(data.len()));
            let mut bad = Vec::new();
            let before = next_index;
            let msgs = channels.resolve(&recs, &mut next_index, &mut bad);
            assert_eq!(next_index - before, msgs.len() as u64);
            for m in msgs {
                let body = recs.get(m.span).1;
                decoded_plots(crate::ingest::decode::decode(&m.kind, body, m.log_time));
            }
        }
    }
    assert!(outer.end.is_some());
    let mut f = Cursor::new(data);
    if let Ok(Some(r)) = source::read_summary(&mut f, limit) {
        assert!(r.chunks.windows(2).all(|w| w[0] <= w[1]));
        for &(offset, length) in &r.chunks {
            if let Ok(body) = source::read_chunk_at(&mut f, offset, length, limit) {
                assert_eq!(body.len() as u64 + 9, length);
                let _ = source::decode_chunk(&body, limit);
            }
        }
    }
}

fn decoded_plots(d: crate::ingest::decode::Decoded) {
    use crate::ingest::decode::Decoded;
    match d {
        Decoded::Plots { plots, .. } => {
            for p in plots.into_iter().flatten() {
                check_plot(&p);
            }
        }
        Decoded::Sensor(s) => assert!(s.validate().is_ok()),
        Decoded::Skipped | Decoded::Bad(_) | Decoded::Streamed { .. } => {}
    }
}

/// A message payload decoded as each of radalign's JSON schemas: a plot, a
/// batch (its one-pass counting and collecting decodes must agree) and a
/// sensor.
pub fn plot_json(data: &[u8]) {
    use crate::ingest::decode::{self, Kind};
    // The 22-byte message header the decoder skips.
    let mut body = vec![0u8; 22];
    body.extend_from_slice(data);
    for kind in [Kind::Plot, Kind::Batch, Kind::Sensor] {
        decoded_plots(decode::decode(&Ok(kind), &body, 0));
    }
    let mut counted = 0usize;
    let a = decode::decode_batch(data, 0, &mut |_| counted += 1);
    let mut kept = Vec::new();
    let b = decode::decode_batch(data, 0, &mut |p| kept.push(p));
    assert_eq!(a.is_ok(), b.is_ok());
    if a.is_ok() {
        assert_eq!(counted, kept.len());
    }
}

/// Bytes as a plot part of a one-sensor store, read by the store reader
/// with every column: any plot it yields satisfies the contract's ranges
/// and the committed time span, and damage is an error, never a panic.
pub fn store_part(data: &[u8]) {
    store_part_plots(data);
}

/// `store_part`, returning the number of plots read (for the seed test).
pub fn store_part_plots(data: &[u8]) -> usize {
    use crate::store::manifest::{Manifest, PartEntry};
    use crate::store::{layout, StoreReader, TimeRange};
    let Ok(dir) = tempfile_dir() else { return 0 };
    let rel = layout::part_rel_path("2026-01-01", "R1", 0);
    let path = layout::resolve(&dir, &rel);
    let _ = std::fs::create_dir_all(path.parent().expect("part in a folder"));
    if std::fs::write(&path, data).is_err() {
        return 0;
    }
    // The row count as the part claims it, so that reading goes past the
    // manifest check into the columns.
    let rows = std::fs::File::open(&path)
        .ok()
        .and_then(|f| {
            parquet::file::metadata::ParquetMetaDataReader::new()
                .parse_and_finish(&f)
                .ok()
        })
        .map_or(1, |m| m.file_metadata().num_rows().max(1) as u64);
    let (lo, hi) = (1_767_225_600_000_000_000i64, 1_767_312_000_000_000_000i64);
    let manifest = Manifest {
        sensors: vec![fuzz_sensor()],
        parts: vec![PartEntry {
            path: rel,
            date: "2026-01-01".into(),
            sensor: "R1".into(),
            rows,
            min_time_ns: lo,
            max_time_ns: hi,
            sha256: None,
        }],
        ..Manifest::default()
    };
    let reader = StoreReader::from_manifest(&dir, manifest);
    let mut n = 0;
    if let Ok(stream) = reader.plots(TimeRange::ALL) {
        for p in stream {
            match p {
                Ok(p) => {
                    check_plot(&p);
                    assert!((lo..=hi).contains(&p.time_ns));
                    n += 1;
                }
                Err(_) => break,
            }
        }
    }
    let _ = std::fs::remove_file(&path);
    n
}

/// A bias prior (`--bias-prior`) for a two-sensor store.
pub fn bias_prior(data: &[u8]) {
    let ids = ["R1".to_string(), "R2".to_string()];
    if let Ok(p) = crate::bias::prior::parse(data, "fuzz.json", &ids) {
        assert_eq!(p.sensors.len(), ids.len());
        for s in p.sensors.iter().flatten() {
            for (v, sigma) in s.params.iter().flatten() {
                assert!(v.is_finite() && sigma.is_finite() && *sigma > 0.0, "{s:?}");
            }
        }
    }
}

fn fuzz_sensor() -> Sensor {
    Sensor {
        id: "R1".into(),
        name: None,
        lat_deg: 50.0,
        lon_deg: 8.0,
        alt_m: 100.0,
        kind: SensorKind::Mssr,
        sigma_range_m: 30.0,
        sigma_azimuth_deg: 0.05,
        scan_period_s: 4.0,
        max_range_m: None,
        dimension: 2,
        time_reference: false,
    }
}

/// One scratch folder per process (fuzzers call the target millions of
/// times; the folder is reused).
fn tempfile_dir() -> std::io::Result<std::path::PathBuf> {
    static DIR: std::sync::OnceLock<Option<std::path::PathBuf>> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("radalign-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&d).ok().map(|()| d)
    })
    .clone()
    .ok_or_else(|| std::io::Error::other("no scratch folder"))
}

#[cfg(test)]
mod tests {
    use crate::store::parts::{PartWriter, PlotRow};

    /// A part whose values break the contract (written by hand: ingest
    /// never writes one) is refused by the reader, not yielded: codes over
    /// their bit widths, heights and elevations out of range.
    #[test]
    fn the_store_reader_refuses_values_outside_the_contract() {
        let dir = tempfile::tempdir().unwrap();
        let good = PlotRow {
            time_ns: 1_767_225_600_000_000_001,
            range_m: 5e4,
            azimuth_deg: 10.0,
            height_m: Some(3000.0),
            elevation_deg: Some(1.0),
            mode3a: Some(0o7777),
            mode_s: Some(0xFF_FFFF),
            plot_id: 1,
            source_file: "x.mcap",
            message_index: 0,
            plot_index: 0,
        };
        let part = |row: &PlotRow| {
            let path = dir.path().join("p.parquet");
            let mut w = PartWriter::create(&path).unwrap();
            w.push(row).unwrap();
            let (pending, ..) = w.finish().unwrap();
            pending.commit().unwrap();
            std::fs::read(&path).unwrap()
        };
        assert_eq!(super::store_part_plots(&part(&good)), 1);
        for bad in [
            PlotRow {
                mode3a: Some(0o10000),
                ..good
            },
            PlotRow {
                mode_s: Some(1 << 24),
                ..good
            },
            PlotRow {
                height_m: Some(40_000.0),
                ..good
            },
            PlotRow {
                elevation_deg: Some(91.0),
                ..good
            },
        ] {
            assert_eq!(super::store_part_plots(&part(&bad)), 0, "{:?}", bad.mode_s);
        }
    }
}
