//! The bias control's three files (format `radalign.bias/1`): bias.json,
//! bias_history.parquet and residual_cells.parquet, one typed form each
//! for the writer (the bias control) and the readers (the report, the
//! warm-start prior, the experiment). Signs follow CONTRACT section 2:
//! every estimate is the sensor's systematic error, what maintenance must
//! subtract.

use std::path::Path;
use std::sync::Arc;

use arrow_array::{
    ArrayRef, Float64Array, RecordBatch, StringArray, TimestampNanosecondArray, UInt64Array,
};
use arrow_schema::{DataType, Field, Schema, TimeUnit};
use serde::{Deserialize, Serialize};

use super::columns::{for_each_batch, Batch, Column};
use super::{
    read_versioned, write_json, FileError, BIAS_FILE, BIAS_HISTORY_FILE, RESIDUAL_CELLS_FILE,
};
use crate::model::BiasValues;

pub const BIAS_FORMAT: &str = "radalign.bias/1";
/// `BIAS_FORMAT` as readers check it: the prefix, then a version they
/// accept up to.
pub const BIAS_FORMAT_PREFIX: &str = "radalign.bias/";
pub const BIAS_VERSION: u32 = 1;

/// bias.json `sensors[]`. Its members are strict (an unknown one is
/// refused by `read_bias_json`, since serde cannot combine flattening with
/// `deny_unknown_fields`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SensorEstimate {
    pub id: String,
    /// The four contract estimates with their standard errors.
    #[serde(flatten)]
    pub values: BiasValues,
    /// Mode C height error of the targets this sensor sees (barometric
    /// minus true height, m; a nuisance of the range fit, never applied):
    /// mostly the regional pressure field near the site, common to every
    /// sensor there. Null where the data do not separate it.
    #[serde(default)]
    pub height_offset_m: Option<f64>,
    #[serde(default)]
    pub height_offset_sigma_m: Option<f64>,
    /// The overlap group; null for a sensor in none.
    pub group: Option<String>,
    pub correctable: bool,
    #[serde(default)]
    pub samples: Option<u64>,
    #[serde(default)]
    pub weight: Option<f64>,
    #[serde(default)]
    pub reason: Option<String>,
}

/// bias.json `groups[]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroupOut {
    pub id: String,
    pub sensors: Vec<String>,
    pub algebraic_connectivity: Option<f64>,
    pub loosely_coupled: bool,
    pub weak_links: Vec<[String; 2]>,
}

/// bias.json `pairs[]`: `time_difference_ms` is the measured
/// `time_offset(a) - time_offset(b)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PairOut {
    pub a: String,
    pub b: String,
    pub weight: f64,
    pub common_tracks: u64,
    pub time_difference_ms: Option<f64>,
}

/// bias.json as a whole.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BiasJson {
    pub format: String,
    pub sensors: Vec<SensorEstimate>,
    pub groups: Vec<GroupOut>,
    pub pairs: Vec<PairOut>,
    #[serde(default)]
    pub time_reference: Option<String>,
}

impl BiasJson {
    pub fn sensor(&self, id: &str) -> Option<&SensorEstimate> {
        self.sensors.iter().find(|s| s.id == id)
    }
}

/// One estimate update of one sensor (bias_history.parquet). `S` names
/// the sensor: its index while the control runs, its id once read.
#[derive(Debug, Clone, PartialEq)]
pub struct HistoryRow<S = String> {
    pub time_ns: i64,
    pub sensor: S,
    /// The online estimates at that time, with the standard errors of the
    /// short-memory fit behind each.
    pub values: BiasValues,
}

/// Mean residual of one sensor in one coverage cell
/// (residual_cells.parquet); `S` as for `HistoryRow`.
#[derive(Debug, Clone, PartialEq)]
pub struct ResidualCell<S = String> {
    pub sensor: S,
    pub range_min_m: f64,
    pub range_max_m: f64,
    pub azimuth_min_deg: f64,
    pub azimuth_max_deg: f64,
    pub count: u64,
    pub mean_range_residual_m: f64,
    pub mean_azimuth_residual_deg: f64,
}

/// Writes `run_dir/bias.json` atomically.
pub fn write_bias_json(run_dir: &Path, json: &BiasJson) -> Result<(), FileError> {
    write_json(&run_dir.join(BIAS_FILE), json)
}

/// Reads `run_dir/bias.json`, its format checked first.
pub fn read_bias_json(run_dir: &Path) -> Result<BiasJson, FileError> {
    read_versioned(
        &run_dir.join(BIAS_FILE),
        BIAS_FORMAT_PREFIX,
        BIAS_VERSION,
        check_bias_members,
    )
}

/// What serde cannot refuse in a bias.json document: unknown members of a
/// sensor (whose estimates are a flattened type). Every reader of the
/// file runs it before deserializing.
pub fn check_bias_members(doc: &serde_json::Value) -> Result<(), String> {
    let template = serde_json::to_value(SensorEstimate::default()).map_err(|e| e.to_string())?;
    let sensors = doc.get("sensors").and_then(|s| s.as_array());
    for (k, s) in sensors.into_iter().flatten().enumerate() {
        if let Some(m) = crate::util::unknown_member(s, &template) {
            return Err(format!("sensors[{k}]: unknown field `{m}`"));
        }
    }
    Ok(())
}

/// The sensor id of row `r`, which must be one `known` names.
fn known_sensor<'a>(
    b: &Batch<'a>,
    sensor: &Column<'a>,
    r: usize,
    known: &dyn Fn(&str) -> bool,
) -> Result<&'a str, FileError> {
    let id = sensor.str(r)?;
    if known(id) {
        Ok(id)
    } else {
        Err(FileError::parquet(
            b.file,
            format!("row {}: unknown sensor {id:?}", b.first_row + r),
        ))
    }
}

fn write_table(path: &Path, schema: Schema, cols: Vec<ArrayRef>) -> Result<(), FileError> {
    let batch =
        RecordBatch::try_new(Arc::new(schema), cols).map_err(|e| FileError::write(path, e))?;
    crate::util::write_atomic_with(path, |w| crate::util::write_small_parquet(w, &batch))
        .map_err(|e| FileError::write(path, e))
}

/// Writes `run_dir/bias_history.parquet` atomically; `id` names a row's
/// sensor.
pub fn write_history<'a, S>(
    run_dir: &Path,
    rows: &[HistoryRow<S>],
    id: impl Fn(&S) -> &'a str,
) -> Result<(), FileError> {
    let h = rows;
    let schema = Schema::new(vec![
        Field::new(
            "time_ns",
            DataType::Timestamp(TimeUnit::Nanosecond, Some("UTC".into())),
            false,
        ),
        Field::new("sensor", DataType::Utf8, false),
        Field::new("range_offset_m", DataType::Float64, true),
        Field::new("range_gain_ppm", DataType::Float64, true),
        Field::new("azimuth_bias_deg", DataType::Float64, true),
        Field::new("time_offset_ms", DataType::Float64, true),
        Field::new("range_offset_sigma_m", DataType::Float64, true),
        Field::new("range_gain_sigma_ppm", DataType::Float64, true),
        Field::new("azimuth_bias_sigma_deg", DataType::Float64, true),
        Field::new("time_offset_sigma_ms", DataType::Float64, true),
    ]);
    let f = |g: fn(&HistoryRow<S>) -> Option<f64>| -> ArrayRef {
        Arc::new(Float64Array::from_iter(h.iter().map(g)))
    };
    let cols: Vec<ArrayRef> = vec![
        Arc::new(
            TimestampNanosecondArray::from_iter_values(h.iter().map(|r| r.time_ns))
                .with_timezone("UTC"),
        ),
        Arc::new(StringArray::from_iter_values(
            h.iter().map(|r| id(&r.sensor)),
        )),
        f(|r| r.values.range_offset_m),
        f(|r| r.values.range_gain_ppm),
        f(|r| r.values.azimuth_bias_deg),
        f(|r| r.values.time_offset_ms),
        f(|r| r.values.range_offset_sigma_m),
        f(|r| r.values.range_gain_sigma_ppm),
        f(|r| r.values.azimuth_bias_sigma_deg),
        f(|r| r.values.time_offset_sigma_ms),
    ];
    write_table(&run_dir.join(BIAS_HISTORY_FILE), schema, cols)
}

/// Writes `run_dir/residual_cells.parquet` atomically; `id` names a
/// cell's sensor.
pub fn write_cells<'a, S>(
    run_dir: &Path,
    cells: &[ResidualCell<S>],
    id: impl Fn(&S) -> &'a str,
) -> Result<(), FileError> {
    let c = cells;
    let schema = Schema::new(vec![
        Field::new("sensor", DataType::Utf8, false),
        Field::new("range_min_m", DataType::Float64, false),
        Field::new("range_max_m", DataType::Float64, false),
        Field::new("azimuth_min_deg", DataType::Float64, false),
        Field::new("azimuth_max_deg", DataType::Float64, false),
        Field::new("count", DataType::UInt64, false),
        Field::new("mean_range_residual_m", DataType::Float64, false),
        Field::new("mean_azimuth_residual_deg", DataType::Float64, false),
    ]);
    let f = |g: fn(&ResidualCell<S>) -> f64| -> ArrayRef {
        Arc::new(Float64Array::from_iter_values(c.iter().map(g)))
    };
    let cols: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from_iter_values(
            c.iter().map(|r| id(&r.sensor)),
        )),
        f(|r| r.range_min_m),
        f(|r| r.range_max_m),
        f(|r| r.azimuth_min_deg),
        f(|r| r.azimuth_max_deg),
        Arc::new(UInt64Array::from_iter_values(c.iter().map(|r| r.count))),
        f(|r| r.mean_range_residual_m),
        f(|r| r.mean_azimuth_residual_deg),
    ];
    write_table(&run_dir.join(RESIDUAL_CELLS_FILE), schema, cols)
}

/// bias_history.parquet, sorted by (sensor, time); every sensor must be in
/// `known`.
pub fn read_history(
    path: &Path,
    known: &dyn Fn(&str) -> bool,
) -> Result<Vec<HistoryRow>, FileError> {
    let mut rows = Vec::new();
    for_each_batch(path, |b| {
        let time = b.col("time_ns")?;
        let sensor = b.col("sensor")?;
        let ro = b.col("range_offset_m")?;
        let rg = b.col("range_gain_ppm")?;
        let az = b.col("azimuth_bias_deg")?;
        let to = b.col("time_offset_ms")?;
        let ros = b.col("range_offset_sigma_m")?;
        let rgs = b.col("range_gain_sigma_ppm")?;
        let azs = b.col("azimuth_bias_sigma_deg")?;
        let tos = b.col("time_offset_sigma_ms")?;
        for r in 0..b.rows() {
            let id = known_sensor(b, &sensor, r, known)?;
            rows.push(HistoryRow {
                time_ns: time.time_ns(r)?,
                sensor: id.to_string(),
                values: BiasValues {
                    range_offset_m: ro.opt_f64(r)?,
                    range_offset_sigma_m: ros.opt_f64(r)?,
                    range_gain_ppm: rg.opt_f64(r)?,
                    range_gain_sigma_ppm: rgs.opt_f64(r)?,
                    azimuth_bias_deg: az.opt_f64(r)?,
                    azimuth_bias_sigma_deg: azs.opt_f64(r)?,
                    time_offset_ms: to.opt_f64(r)?,
                    time_offset_sigma_ms: tos.opt_f64(r)?,
                },
            });
        }
        Ok(())
    })?;
    // Stable sort: rows of equal (sensor, time) keep file order.
    rows.sort_by(|a, b| (&a.sensor, a.time_ns).cmp(&(&b.sensor, b.time_ns)));
    Ok(rows)
}

/// residual_cells.parquet, sorted by (sensor, range, azimuth).
pub fn read_cells(
    path: &Path,
    known: &dyn Fn(&str) -> bool,
) -> Result<Vec<ResidualCell>, FileError> {
    let mut cells = Vec::new();
    for_each_batch(path, |b| {
        let sensor = b.col("sensor")?;
        let rmin = b.col("range_min_m")?;
        let rmax = b.col("range_max_m")?;
        let amin = b.col("azimuth_min_deg")?;
        let amax = b.col("azimuth_max_deg")?;
        let count = b.col("count")?;
        let mr = b.col("mean_range_residual_m")?;
        let ma = b.col("mean_azimuth_residual_deg")?;
        for r in 0..b.rows() {
            let row = b.first_row + r;
            let id = known_sensor(b, &sensor, r, known)?;
            let c = ResidualCell {
                sensor: id.to_string(),
                range_min_m: rmin.f64(r)?,
                range_max_m: rmax.f64(r)?,
                azimuth_min_deg: amin.f64(r)?,
                azimuth_max_deg: amax.f64(r)?,
                count: count.u64(r)?,
                mean_range_residual_m: mr.f64(r)?,
                mean_azimuth_residual_deg: ma.f64(r)?,
            };
            let ok = c.range_min_m >= 0.0
                && c.range_min_m < c.range_max_m
                && c.azimuth_min_deg >= 0.0
                && c.azimuth_min_deg < c.azimuth_max_deg
                && c.azimuth_max_deg <= 360.0;
            if !ok {
                return Err(FileError::parquet(
                    b.file,
                    format!(
                        "row {row}: cell range [{}, {}) m x azimuth [{}, {}) deg is not a valid cell",
                        c.range_min_m, c.range_max_m, c.azimuth_min_deg, c.azimuth_max_deg
                    ),
                ));
            }
            cells.push(c);
        }
        Ok(())
    })?;
    cells.sort_by(|a, b| {
        a.sensor
            .cmp(&b.sensor)
            .then(a.range_min_m.total_cmp(&b.range_min_m))
            .then(a.azimuth_min_deg.total_cmp(&b.azimuth_min_deg))
    });
    Ok(cells)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_format_is_its_prefix_and_version() {
        assert_eq!(BIAS_FORMAT, format!("{BIAS_FORMAT_PREFIX}{BIAS_VERSION}"));
    }

    #[test]
    fn written_tables_read_back_equal() {
        let dir = tempfile::tempdir().unwrap();
        let ids = ["R1".to_string(), "R2".to_string()];
        let rows: Vec<HistoryRow<u16>> = (0..4)
            .map(|i| HistoryRow {
                time_ns: 1_000 * i as i64,
                sensor: (i % 2) as u16,
                values: BiasValues {
                    range_offset_m: Some(i as f64),
                    range_offset_sigma_m: Some(0.5),
                    azimuth_bias_deg: Some(0.01),
                    azimuth_bias_sigma_deg: Some(0.001),
                    ..BiasValues::default()
                },
            })
            .collect();
        write_history(dir.path(), &rows, |&s| ids[s as usize].as_str()).unwrap();
        let back = read_history(&dir.path().join(BIAS_HISTORY_FILE), &|_| true).unwrap();
        assert_eq!(back.len(), 4);
        assert_eq!(back[0].sensor, "R1");
        assert_eq!(back[2].sensor, "R2");
        assert_eq!(back[3].values.range_offset_m, Some(3.0));
        let cells = vec![ResidualCell {
            sensor: 1u16,
            range_min_m: 0.0,
            range_max_m: 10_000.0,
            azimuth_min_deg: 0.0,
            azimuth_max_deg: 10.0,
            count: 7,
            mean_range_residual_m: 1.5,
            mean_azimuth_residual_deg: -0.01,
        }];
        write_cells(dir.path(), &cells, |&s| ids[s as usize].as_str()).unwrap();
        let back = read_cells(&dir.path().join(RESIDUAL_CELLS_FILE), &|_| true).unwrap();
        assert_eq!(back[0].sensor, "R2");
        assert_eq!(back[0].count, 7);
        let e = read_cells(&dir.path().join(RESIDUAL_CELLS_FILE), &|_| false).unwrap_err();
        assert!(e.to_string().contains("unknown sensor \"R2\""), "{e}");
    }
}
