//! Loading of the two inputs of the evaluation: the simulator's
//! `truth_tracks.parquet` and the replay's `tracks.parquet`, projected to the
//! columns the metrics need. Reads files only; computes nothing.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::Path;

use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, Int64Type, TimestampNanosecondType, UInt32Type, UInt64Type};
use arrow_array::{Array, RecordBatch};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ProjectionMask;

use super::EvalError;

/// One truth sample of one target (1 Hz in the simulator's output).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    pub time_ns: i64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
    pub vel_east_mps: f64,
    pub vel_north_mps: f64,
    pub turning: bool,
    /// Whether the target replies to secondary radars (has a Mode 3/A code
    /// or a Mode S address).
    pub transponder: bool,
}

/// One track update as the replay wrote it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackSample {
    pub time_ns: i64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Velocity in the system plane (grid east, grid north).
    pub vx_mps: f64,
    pub vy_mps: f64,
    pub mode_turn: f64,
    pub confirmed: bool,
}

fn open(path: &Path, columns: &[&str]) -> Result<Vec<RecordBatch>, EvalError> {
    let err = |reason: String| EvalError::Input {
        file: path.display().to_string(),
        reason,
    };
    let file = File::open(path).map_err(|e| err(e.to_string()))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| err(e.to_string()))?;
    let schema = builder.parquet_schema();
    let mut indices = Vec::with_capacity(columns.len());
    for name in columns {
        let idx = schema
            .columns()
            .iter()
            .position(|c| c.name() == *name)
            .ok_or_else(|| err(format!("missing column {name}")))?;
        indices.push(idx);
    }
    let mask = ProjectionMask::leaves(schema, indices);
    let reader = builder
        .with_projection(mask)
        .with_batch_size(65_536)
        .build()
        .map_err(|e| err(e.to_string()))?;
    reader.map(|b| b.map_err(|e| err(e.to_string()))).collect()
}

fn col<'a>(batch: &'a RecordBatch, name: &str, file: &Path) -> Result<&'a dyn Array, EvalError> {
    batch
        .column_by_name(name)
        .map(|a| a.as_ref())
        .ok_or_else(|| EvalError::Input {
            file: file.display().to_string(),
            reason: format!("missing column {name}"),
        })
}

fn f64s<'a>(b: &'a RecordBatch, n: &str, f: &Path) -> Result<&'a [f64], EvalError> {
    let a = col(b, n, f)?;
    a.as_primitive_opt::<Float64Type>()
        .map(|p| p.values().as_ref())
        .ok_or_else(|| type_err(f, n, "float64"))
}

fn type_err(f: &Path, n: &str, t: &str) -> EvalError {
    EvalError::Input {
        file: f.display().to_string(),
        reason: format!("column {n} is not {t}"),
    }
}

/// The replay tables' `time_ns`: Timestamp(ns) with a time zone
/// (docs/run-format.md), as ns since the Unix epoch.
fn times<'a>(b: &'a RecordBatch, n: &str, f: &Path) -> Result<&'a [i64], EvalError> {
    let a = col(b, n, f)?;
    match a.data_type() {
        arrow_schema::DataType::Timestamp(arrow_schema::TimeUnit::Nanosecond, Some(_)) => a
            .as_primitive_opt::<TimestampNanosecondType>()
            .map(|p| p.values().as_ref())
            .ok_or_else(|| type_err(f, n, "timestamp(ns, UTC)")),
        _ => Err(type_err(f, n, "timestamp(ns, UTC)")),
    }
}

/// Truth samples grouped by target id, each sorted by time.
pub fn load_truth(path: &Path) -> Result<BTreeMap<u32, Vec<TruthSample>>, EvalError> {
    let cols = [
        "target_id",
        "time_ns",
        "lat_deg",
        "lon_deg",
        "alt_m",
        "vel_east_mps",
        "vel_north_mps",
        "turning",
        "mode3a",
        "mode_s",
    ];
    let mut out: BTreeMap<u32, Vec<TruthSample>> = BTreeMap::new();
    for b in open(path, &cols)? {
        let id = col(&b, "target_id", path)?
            .as_primitive_opt::<UInt32Type>()
            .ok_or_else(|| type_err(path, "target_id", "uint32"))?;
        let t = col(&b, "time_ns", path)?
            .as_primitive_opt::<Int64Type>()
            .ok_or_else(|| type_err(path, "time_ns", "int64"))?;
        let turning = col(&b, "turning", path)?
            .as_boolean_opt()
            .ok_or_else(|| type_err(path, "turning", "bool"))?;
        let (lat, lon, alt) = (
            f64s(&b, "lat_deg", path)?,
            f64s(&b, "lon_deg", path)?,
            f64s(&b, "alt_m", path)?,
        );
        let (ve, vn) = (
            f64s(&b, "vel_east_mps", path)?,
            f64s(&b, "vel_north_mps", path)?,
        );
        let (m3a, ms) = (col(&b, "mode3a", path)?, col(&b, "mode_s", path)?);
        for i in 0..b.num_rows() {
            out.entry(id.value(i)).or_default().push(TruthSample {
                time_ns: t.value(i),
                lat_deg: lat[i],
                lon_deg: lon[i],
                alt_m: alt[i],
                vel_east_mps: ve[i],
                vel_north_mps: vn[i],
                turning: turning.value(i),
                transponder: m3a.is_valid(i) || ms.is_valid(i),
            });
        }
    }
    for v in out.values_mut() {
        v.sort_by_key(|s| s.time_ns);
    }
    Ok(out)
}

/// Track updates grouped by track id, each sorted by time.
pub fn load_tracks(path: &Path) -> Result<BTreeMap<u64, Vec<TrackSample>>, EvalError> {
    let cols = [
        "track_id",
        "time_ns",
        "lat_deg",
        "lon_deg",
        "vx_mps",
        "vy_mps",
        "mode_turn",
        "confirmed",
    ];
    let mut out: BTreeMap<u64, Vec<TrackSample>> = BTreeMap::new();
    for b in open(path, &cols)? {
        let id = col(&b, "track_id", path)?
            .as_primitive_opt::<UInt64Type>()
            .ok_or_else(|| type_err(path, "track_id", "uint64"))?;
        let t = times(&b, "time_ns", path)?;
        let confirmed = col(&b, "confirmed", path)?
            .as_boolean_opt()
            .ok_or_else(|| type_err(path, "confirmed", "bool"))?;
        let (lat, lon) = (f64s(&b, "lat_deg", path)?, f64s(&b, "lon_deg", path)?);
        let (vx, vy) = (f64s(&b, "vx_mps", path)?, f64s(&b, "vy_mps", path)?);
        let turn = f64s(&b, "mode_turn", path)?;
        for i in 0..b.num_rows() {
            out.entry(id.value(i)).or_default().push(TrackSample {
                time_ns: t[i],
                lat_deg: lat[i],
                lon_deg: lon[i],
                vx_mps: vx[i],
                vy_mps: vy[i],
                mode_turn: turn[i],
                confirmed: confirmed.value(i),
            });
        }
    }
    for v in out.values_mut() {
        v.sort_by_key(|s| s.time_ns);
    }
    Ok(out)
}
