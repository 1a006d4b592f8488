//! Test fixtures: the Parquet files of the hand-made run folders under
//! tests/fixtures/run_*/ (their JSON files are written by hand), generated
//! from closed-form, deterministic series so they can be regenerated with
//! `RADALIGN_REGEN_FIXTURES=1 cargo test --lib report::testdata`. Test-only.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{
    ArrayRef, Float64Array, RecordBatch, StringArray, TimestampNanosecondArray, UInt64Array,
};
use arrow_schema::{Field, Schema};
use parquet::arrow::ArrowWriter;

/// The committed fixture folder `name` (run_basic, run_changed).
pub(crate) fn fixture_dir(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

pub(crate) fn write_batch(path: &Path, columns: Vec<(&str, ArrayRef)>) {
    let fields: Vec<Field> = columns
        .iter()
        .map(|(n, a)| Field::new(*n, a.data_type().clone(), true))
        .collect();
    let schema = Arc::new(Schema::new(fields));
    let batch = RecordBatch::try_new(
        schema.clone(),
        columns.into_iter().map(|(_, a)| a).collect(),
    )
    .unwrap();
    let f = File::create(path).unwrap();
    let mut w = ArrowWriter::try_new(f, schema, None).unwrap();
    w.write(&batch).unwrap();
    w.close().unwrap();
}

const T0: i64 = 1_796_460_000_000_000_000;
const SENSORS: [&str; 5] = ["R1", "R2", "R3", "R4", "R5"];

/// Final estimates per sensor (range m, gain ppm, azimuth deg, time ms),
/// None where bias.json has null.
fn finals(variant: &str) -> [[Option<f64>; 4]; 5] {
    let changed = variant == "run_changed";
    [
        [
            Some(85.3),
            Some(112.0),
            Some(0.072),
            Some(if changed { 10.9 } else { 12.4 }),
        ],
        [
            Some(if changed { -51.0 } else { -42.7 }),
            Some(-35.0),
            Some(-0.118),
            Some(if changed { -32.1 } else { -30.6 }),
        ],
        [
            Some(150.2),
            Some(if changed { 262.0 } else { 260.5 }),
            Some(0.205),
            Some(if changed { 16.7 } else { 18.2 }),
        ],
        [
            Some(63.0),
            Some(40.1),
            Some(-0.051),
            if changed { Some(4.5) } else { None },
        ],
        [None, None, None, None],
    ]
}

/// Estimates start at zero and settle exponentially with a small, damped
/// wobble, one update every five minutes for four hours.
pub(crate) fn write_history(path: &Path, variant: &str) {
    let (mut t, mut s) = (Vec::new(), Vec::new());
    let mut cols: [Vec<Option<f64>>; 4] = Default::default();
    let mut sigmas: [Vec<Option<f64>>; 4] = Default::default();
    let finals = finals(variant);
    let scales = [6.0, 25.0, 0.01, 4.0];
    for (i, id) in SENSORS.iter().enumerate() {
        let tau = 20.0 + 15.0 * i as f64;
        for k in 1..=48 {
            let minutes = 5.0 * k as f64;
            t.push(T0 + (minutes * 60e9) as i64);
            s.push(id.to_string());
            let settle = (-minutes / tau).exp();
            for (j, col) in cols.iter_mut().enumerate() {
                col.push(finals[i][j].map(|f| {
                    let wobble =
                        scales[j] * (minutes / 17.0 + i as f64 + j as f64).sin() * settle.sqrt();
                    f * (1.0 - settle) + wobble
                }));
                // Standard errors shrink as the run goes on.
                sigmas[j].push(finals[i][j].map(|_| scales[j] * (0.2 + settle)));
            }
        }
    }
    let [ro, rg, az, to] = cols;
    let [ros, rgs, azs, tos] = sigmas;
    write_batch(
        path,
        vec![
            (
                "time_ns",
                Arc::new(TimestampNanosecondArray::from(t).with_timezone("UTC")) as ArrayRef,
            ),
            ("sensor", Arc::new(StringArray::from(s))),
            ("range_offset_m", Arc::new(Float64Array::from(ro))),
            ("range_gain_ppm", Arc::new(Float64Array::from(rg))),
            ("azimuth_bias_deg", Arc::new(Float64Array::from(az))),
            ("time_offset_ms", Arc::new(Float64Array::from(to))),
            ("range_offset_sigma_m", Arc::new(Float64Array::from(ros))),
            ("range_gain_sigma_ppm", Arc::new(Float64Array::from(rgs))),
            ("azimuth_bias_sigma_deg", Arc::new(Float64Array::from(azs))),
            ("time_offset_sigma_ms", Arc::new(Float64Array::from(tos))),
        ],
    );
}

/// Coverage cells of 20 km x 15 deg out to each sensor's range, with a few
/// blind sectors; R3 keeps an azimuth-periodic range residual (a leftover
/// the bias model does not capture), the others near-zero noise. R5 has
/// only a handful of cells.
pub(crate) fn write_cells(path: &Path, variant: &str) {
    let max_km = [240.0, 220.0, 240.0, 200.0, 100.0];
    let mut cols: (Vec<String>, [Vec<f64>; 6], Vec<u64>) = Default::default();
    let damp = if variant == "run_changed" { 0.5 } else { 1.0 };
    for (i, id) in SENSORS.iter().enumerate() {
        let mut r = 20.0;
        while r < max_km[i] {
            for k in 0..24 {
                let a = 15.0 * k as f64;
                let blind = (i == 1 && (60.0..120.0).contains(&a))
                    || (i == 3 && a >= 180.0 && r > 120.0)
                    || (i == 4 && (k % 3 != 0 || r > 60.0));
                if blind {
                    continue;
                }
                let mid = (a + 7.5).to_radians();
                let h = ((i * 131 + k * 17 + r as usize * 7) % 97) as f64 / 97.0 - 0.5;
                let mr = if i == 2 {
                    damp * 14.0 * (2.0 * mid).sin() + 3.0 * h
                } else {
                    4.0 * h + 0.02 * r * mid.cos()
                };
                let ma = if i == 2 {
                    damp * 0.012 * mid.cos() + 0.004 * h
                } else {
                    0.006 * h
                };
                cols.0.push(id.to_string());
                cols.1[0].push(r * 1000.0);
                cols.1[1].push((r + 20.0) * 1000.0);
                cols.1[2].push(a);
                cols.1[3].push(a + 15.0);
                cols.1[4].push(mr);
                cols.1[5].push(ma);
                cols.2.push(if i == 4 {
                    1 + (k % 3) as u64
                } else {
                    20 + ((k * 37 + i * 11 + r as usize) % 400) as u64
                });
            }
            r += 20.0;
        }
    }
    let (s, [r0, r1, a0, a1, mr, ma], n) = cols;
    write_batch(
        path,
        vec![
            ("sensor", Arc::new(StringArray::from(s)) as ArrayRef),
            ("range_min_m", Arc::new(Float64Array::from(r0))),
            ("range_max_m", Arc::new(Float64Array::from(r1))),
            ("azimuth_min_deg", Arc::new(Float64Array::from(a0))),
            ("azimuth_max_deg", Arc::new(Float64Array::from(a1))),
            ("count", Arc::new(UInt64Array::from(n))),
            ("mean_range_residual_m", Arc::new(Float64Array::from(mr))),
            (
                "mean_azimuth_residual_deg",
                Arc::new(Float64Array::from(ma)),
            ),
        ],
    );
}

/// plot_id, sensor, time_ns, track_id, outcome, distance2.
type AssocColumns = (
    Vec<u64>,
    Vec<String>,
    Vec<i64>,
    Vec<Option<u64>>,
    Vec<String>,
    Vec<Option<f64>>,
);

/// 400 plots of 40 tracks (ten plots each) in time order, plot ids from a
/// hash so the file is not sorted by plot_id. In run_changed the tracks are
/// renumbered (+1000), ten plots move to another track, five change
/// outcome, and plots 398..399 are replaced by two new ones.
pub(crate) fn write_associations(path: &Path, variant: &str) {
    let changed = variant == "run_changed";
    let mut cols: AssocColumns = Default::default();
    for p in 0..400u64 {
        let id = if changed && p >= 398 { p + 10_000 } else { p };
        let mut h = crate::util::Fnv64::new();
        h.write(&id.to_le_bytes());
        let track = p / 10;
        let (mut tid, mut outcome) = (
            Some(track + 1),
            if p % 10 == 0 {
                "initiated"
            } else {
                "associated"
            },
        );
        if p % 50 == 7 {
            tid = None;
            outcome = "gated_out";
        }
        if changed {
            tid = tid.map(|t| t + 1000);
            if p % 40 == 3 {
                // moved to the neighbouring track
                tid = Some((track + 1) % 40 + 1 + 1000);
            }
            if p % 80 == 5 {
                tid = None;
                outcome = "clutter";
            }
        }
        cols.0.push(h.finish());
        cols.1.push(SENSORS[(p % 5) as usize].to_string());
        cols.2.push(T0 + p as i64 * 1_000_000_000);
        cols.3.push(tid);
        cols.4.push(outcome.to_string());
        cols.5.push(tid.map(|_| (p % 13) as f64 * 0.5));
    }
    let (pid, s, t, tid, o, d2) = cols;
    write_batch(
        path,
        vec![
            ("plot_id", Arc::new(UInt64Array::from(pid)) as ArrayRef),
            ("sensor", Arc::new(StringArray::from(s))),
            // As the replay writes it (docs/run-format.md).
            (
                "time_ns",
                Arc::new(arrow_array::TimestampNanosecondArray::from(t).with_timezone("UTC")),
            ),
            ("track_id", Arc::new(UInt64Array::from(tid))),
            ("outcome", Arc::new(StringArray::from(o))),
            ("distance2", Arc::new(Float64Array::from(d2))),
        ],
    );
}

pub(crate) const PARQUET_FILES: [&str; 3] = [
    "bias_history.parquet",
    "residual_cells.parquet",
    "associations.parquet",
];

pub(crate) fn write_parquet(dir: &Path, variant: &str) {
    write_history(&dir.join(PARQUET_FILES[0]), variant);
    write_cells(&dir.join(PARQUET_FILES[1]), variant);
    write_associations(&dir.join(PARQUET_FILES[2]), variant);
}

/// A copy of fixture `name` in `dir` (JSON copied, Parquet regenerated).
pub(crate) fn make_run(dir: &Path, name: &str) {
    let src = fixture_dir(name);
    for f in ["run.json", "bias.json"] {
        std::fs::copy(src.join(f), dir.join(f)).unwrap();
    }
    write_parquet(dir, name);
}

pub(crate) fn sensors() -> Vec<crate::model::Sensor> {
    crate::run_folder::load_sensors(&fixture_dir("run_basic").join("store/sensors.json")).unwrap()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn committed_fixtures_are_current() {
        let regen = std::env::var_os("RADALIGN_REGEN_FIXTURES").is_some();
        for name in ["run_basic", "run_changed"] {
            let tmp = tempfile::tempdir().unwrap();
            write_parquet(tmp.path(), name);
            for f in PARQUET_FILES {
                let fresh = std::fs::read(tmp.path().join(f)).unwrap();
                let committed = fixture_dir(name).join(f);
                if regen {
                    std::fs::write(&committed, &fresh).unwrap();
                } else {
                    let old = std::fs::read(&committed).unwrap_or_default();
                    assert!(
                        old == fresh,
                        "{} is stale: rerun with RADALIGN_REGEN_FIXTURES=1",
                        committed.display()
                    );
                }
            }
        }
    }
}
