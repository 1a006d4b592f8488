//! Ground truth output: `truth_tracks.parquet` (per target and second,
//! written in row groups as the simulation runs) and the `truth.json`
//! document (injected biases with CONTRACT.md signs, sites, antenna phases,
//! counts). Must not simulate anything.

use std::collections::BTreeMap;
use std::io::Write;
use std::sync::Arc;

use arrow_array::{
    ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, UInt16Array, UInt32Array,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, Encoding, ZstdLevel};
use parquet::file::properties::WriterProperties;
use parquet::schema::types::ColumnPath;
use serde::Serialize;

use super::radar::{BiasState, Counts};
use super::scenario::{BiasStep, Scenario};
use super::traffic::{Aircraft, FormationEvent};
use crate::model::SensorKind;

pub(super) const TRUTH_FORMAT: &str = "radalign.truth/1";

/// One truth sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct TruthRow {
    pub target_id: u32,
    pub time_ns: i64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
    pub vel: [f64; 3],
    pub mode3a: Option<u16>,
    pub mode_s: Option<u32>,
    pub turning: bool,
}

impl TruthRow {
    pub(super) fn of(a: &Aircraft, time_ns: i64) -> TruthRow {
        TruthRow {
            target_id: a.id,
            time_ns,
            lat_deg: a.state.pos.lat_deg,
            lon_deg: a.state.pos.lon_deg,
            alt_m: a.state.pos.alt_m,
            vel: a.vel_enu,
            mode3a: a.mode3a,
            mode_s: a.mode_s,
            turning: a.turning(),
        }
    }
}

pub(super) fn truth_schema() -> Arc<Schema> {
    let f = |n: &str, t: DataType, null: bool| Field::new(n, t, null);
    Arc::new(Schema::new(vec![
        f("target_id", DataType::UInt32, false),
        f("time_ns", DataType::Int64, false),
        f("lat_deg", DataType::Float64, false),
        f("lon_deg", DataType::Float64, false),
        f("alt_m", DataType::Float64, false),
        f("vel_east_mps", DataType::Float64, false),
        f("vel_north_mps", DataType::Float64, false),
        f("vel_up_mps", DataType::Float64, false),
        f("mode3a", DataType::UInt16, true),
        f("mode_s", DataType::UInt32, true),
        f("turning", DataType::Boolean, false),
    ]))
}

const FLOAT_COLUMNS: [&str; 6] = [
    "lat_deg",
    "lon_deg",
    "alt_m",
    "vel_east_mps",
    "vel_north_mps",
    "vel_up_mps",
];

/// Streams truth rows into row groups; each group is sorted by (target,
/// time) so every column is a smooth series and compresses well.
pub(super) struct TruthWriter<W: Write + Send> {
    w: ArrowWriter<W>,
    schema: Arc<Schema>,
    rows: Vec<TruthRow>,
    group: usize,
    pub written: u64,
}

impl<W: Write + Send> TruthWriter<W> {
    pub(super) fn new(out: W, group: usize, zstd_level: u32) -> parquet::errors::Result<Self> {
        let mut props = WriterProperties::builder()
            .set_compression(Compression::ZSTD(ZstdLevel::try_new(
                zstd_level.clamp(1, 22) as i32,
            )?))
            .set_max_row_group_row_count(Some(group))
            .set_created_by("radalign-sim/1 (parquet-rs)".to_string());
        for c in FLOAT_COLUMNS {
            props = props
                .set_column_dictionary_enabled(ColumnPath::from(c), false)
                .set_column_encoding(ColumnPath::from(c), Encoding::BYTE_STREAM_SPLIT);
        }
        let schema = truth_schema();
        let w = ArrowWriter::try_new(out, schema.clone(), Some(props.build()))?;
        Ok(TruthWriter {
            w,
            schema,
            rows: Vec::with_capacity(group),
            group,
            written: 0,
        })
    }

    pub(super) fn push(&mut self, row: TruthRow) -> parquet::errors::Result<()> {
        self.rows.push(row);
        if self.rows.len() >= self.group {
            self.flush_group()?;
        }
        Ok(())
    }

    fn flush_group(&mut self) -> parquet::errors::Result<()> {
        if self.rows.is_empty() {
            return Ok(());
        }
        let mut rows = std::mem::take(&mut self.rows);
        rows.sort_by_key(|r| (r.target_id, r.time_ns));
        let col = |f: &dyn Fn(&TruthRow) -> f64| -> ArrayRef {
            Arc::new(Float64Array::from_iter_values(rows.iter().map(f)))
        };
        let cols: Vec<ArrayRef> = vec![
            Arc::new(UInt32Array::from_iter_values(
                rows.iter().map(|r| r.target_id),
            )),
            Arc::new(Int64Array::from_iter_values(rows.iter().map(|r| r.time_ns))),
            col(&|r| r.lat_deg),
            col(&|r| r.lon_deg),
            col(&|r| r.alt_m),
            col(&|r| r.vel[0]),
            col(&|r| r.vel[1]),
            col(&|r| r.vel[2]),
            Arc::new(UInt16Array::from(
                rows.iter().map(|r| r.mode3a).collect::<Vec<_>>(),
            )),
            Arc::new(UInt32Array::from(
                rows.iter().map(|r| r.mode_s).collect::<Vec<_>>(),
            )),
            Arc::new(BooleanArray::from(
                rows.iter().map(|r| r.turning).collect::<Vec<_>>(),
            )),
        ];
        let batch = RecordBatch::try_new(self.schema.clone(), cols)?;
        self.w.write(&batch)?;
        self.w.flush()?;
        self.written += rows.len() as u64;
        rows.clear();
        self.rows = rows;
        Ok(())
    }

    pub(super) fn finish(mut self) -> parquet::errors::Result<u64> {
        self.flush_group()?;
        self.w.close()?;
        Ok(self.written)
    }
}

/// One sensor in truth.json.
#[derive(Debug, Clone, Serialize)]
pub(super) struct TruthSensor {
    pub id: String,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
    pub kind: SensorKind,
    pub dimension: u8,
    pub range_offset_m: f64,
    pub range_gain_ppm: f64,
    pub azimuth_bias_deg: f64,
    pub time_offset_ms: f64,
    pub latency_ms: f64,
    pub bias_steps: Vec<BiasStep>,
    /// Bias in force after every step, for convenience: `[at_s, state]`.
    pub bias_schedule: Vec<(f64, BiasState)>,
    pub scan_period_s: f64,
    /// Antenna azimuth (deg, clockwise from north) at the scenario start;
    /// the beam turns clockwise at 360 / scan_period_s deg/s of true time.
    pub antenna_azimuth_at_start_deg: f64,
    /// Radius of the sphere the coverage model uses (Gaussian mean radius
    /// at the site; 4/3 of it for refraction).
    pub coverage_earth_radius_m: f64,
    pub max_range_m: f64,
    pub min_range_m: f64,
    pub min_elevation_deg: f64,
    pub pd: f64,
    pub pd_primary: f64,
    pub clutter_per_scan: f64,
    pub counts: Counts,
}

#[derive(Debug, Clone, Serialize)]
pub(super) struct TruthCounts {
    pub plots: u64,
    pub clutter: u64,
    pub messages: u64,
    pub targets: u64,
    pub truth_rows: u64,
    pub per_sensor: BTreeMap<String, Counts>,
}

/// The truth.json document.
#[derive(Debug, Clone, Serialize)]
pub(super) struct TruthDoc {
    pub format: &'static str,
    pub scenario: Scenario,
    pub duration_s: f64,
    pub start_time_ns: i64,
    pub end_time_ns: i64,
    pub sensors: Vec<TruthSensor>,
    pub counts: TruthCounts,
    /// Formation changes (scenarios with formations), in time order.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub formation_events: Vec<FormationEvent>,
}
