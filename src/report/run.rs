//! Reading a run folder (docs/run-format.md): run.json, bias.json,
//! bias_history.parquet, residual_cells.parquet, and the store's
//! sensors.json. Every input is checked (format version, finite numbers,
//! known sensor ids, no duplicates) and errors name the file. Owns the
//! input-side serde structs; must not write anything.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::columns::for_each_batch;
use super::model::check_format;
use super::ReportError;
use crate::model::Sensor;

pub const RUN_FORMAT_PREFIX: &str = "radalign.run/";
pub const RUN_VERSION: u32 = 1;
pub use crate::bias::result::{BIAS_FORMAT_PREFIX, BIAS_VERSION};

#[derive(Debug, Clone, Deserialize)]
pub struct RunTool {
    pub name: String,
    pub version: String,
}

#[derive(Debug, Clone, Deserialize)]
pub struct RunInput {
    pub messages: u64,
    pub plots: u64,
    #[serde(default)]
    pub duplicates: Option<u64>,
    pub quarantined: u64,
    #[serde(default)]
    pub skipped: Option<u64>,
    #[serde(flatten)]
    pub extra: BTreeMap<String, serde_json::Value>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct RunTracking {
    pub plots: u64,
    #[serde(default)]
    pub associated_plots: Option<u64>,
    pub tracks: u64,
    pub confirmed_tracks: u64,
    pub associated_fraction: f64,
    #[serde(default)]
    pub outcomes: Option<BTreeMap<String, u64>>,
    #[serde(flatten)]
    pub extra: BTreeMap<String, serde_json::Value>,
}

/// The non-negative integer members of a free-form count object; other
/// members (nested objects, strings) are not counts and are left out.
pub fn counts_of(extra: &BTreeMap<String, serde_json::Value>) -> BTreeMap<String, u64> {
    extra
        .iter()
        .filter_map(|(k, v)| Some((k.clone(), v.as_u64()?)))
        .collect()
}

#[derive(Debug, Clone, Deserialize)]
pub struct RunSensor {
    pub id: String,
    pub plots: u64,
    pub associated_plots: u64,
}

/// run.json as the replay writes it. Unknown fields are accepted: the
/// format version, not the field list, marks incompatible change.
#[derive(Debug, Clone, Deserialize)]
pub struct RunJson {
    pub format: String,
    pub tool: RunTool,
    #[serde(default)]
    pub store_manifest_sha256: Option<String>,
    /// Path of the plot store the replay read (relative to the run folder
    /// or absolute); where the report finds sensors.json by default.
    #[serde(default)]
    pub store: Option<String>,
    #[serde(default)]
    pub bias_control: Option<bool>,
    pub input: RunInput,
    pub tracking: RunTracking,
    pub sensors: Vec<RunSensor>,
    #[serde(default)]
    pub time_range_ns: Option<[i64; 2]>,
    #[serde(default)]
    pub warnings: Vec<String>,
    #[serde(default)]
    pub run_id: Option<String>,
}

// Not `BiasValues` flattened: serde cannot combine flatten with
// deny_unknown_fields.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BiasSensor {
    pub id: String,
    pub range_offset_m: Option<f64>,
    pub range_offset_sigma_m: Option<f64>,
    pub range_gain_ppm: Option<f64>,
    pub range_gain_sigma_ppm: Option<f64>,
    pub azimuth_bias_deg: Option<f64>,
    pub azimuth_bias_sigma_deg: Option<f64>,
    pub time_offset_ms: Option<f64>,
    pub time_offset_sigma_ms: Option<f64>,
    /// The Mode C height error nuisance (bias.json only, not reported).
    #[serde(default)]
    pub height_offset_m: Option<f64>,
    #[serde(default)]
    pub height_offset_sigma_m: Option<f64>,
    pub group: Option<String>,
    pub correctable: bool,
    #[serde(default)]
    pub samples: Option<u64>,
    #[serde(default)]
    pub weight: Option<f64>,
    #[serde(default)]
    pub reason: Option<String>,
}

impl BiasSensor {
    /// The four estimates with their sigmas.
    pub fn values(&self) -> crate::model::BiasValues {
        crate::model::BiasValues {
            range_offset_m: self.range_offset_m,
            range_offset_sigma_m: self.range_offset_sigma_m,
            range_gain_ppm: self.range_gain_ppm,
            range_gain_sigma_ppm: self.range_gain_sigma_ppm,
            azimuth_bias_deg: self.azimuth_bias_deg,
            azimuth_bias_sigma_deg: self.azimuth_bias_sigma_deg,
            time_offset_ms: self.time_offset_ms,
            time_offset_sigma_ms: self.time_offset_sigma_ms,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BiasGroup {
    pub id: String,
    pub sensors: Vec<String>,
    pub algebraic_connectivity: Option<f64>,
    pub loosely_coupled: bool,
    pub weak_links: Vec<[String; 2]>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BiasPair {
    pub a: String,
    pub b: String,
    pub weight: f64,
    pub common_tracks: u64,
    pub time_difference_ms: Option<f64>,
}

/// bias.json as the bias control writes it.
#[derive(Debug, Clone, Deserialize)]
pub struct BiasJson {
    pub format: String,
    pub sensors: Vec<BiasSensor>,
    pub groups: Vec<BiasGroup>,
    pub pairs: Vec<BiasPair>,
    #[serde(default)]
    pub time_reference: Option<String>,
}

/// One estimate update of one sensor (bias_history.parquet).
#[derive(Debug, Clone, PartialEq)]
pub struct HistoryRow {
    pub time_ns: i64,
    pub sensor: String,
    pub range_offset_m: Option<f64>,
    pub range_gain_ppm: Option<f64>,
    pub azimuth_bias_deg: Option<f64>,
    pub time_offset_ms: Option<f64>,
    pub range_offset_sigma_m: Option<f64>,
    pub range_gain_sigma_ppm: Option<f64>,
    pub azimuth_bias_sigma_deg: Option<f64>,
    pub time_offset_sigma_ms: Option<f64>,
}

/// Mean residual of one sensor in one coverage cell (residual_cells.parquet).
#[derive(Debug, Clone, PartialEq)]
pub struct ResidualCell {
    pub sensor: String,
    pub range_min_m: f64,
    pub range_max_m: f64,
    pub azimuth_min_deg: f64,
    pub azimuth_max_deg: f64,
    pub count: u64,
    pub mean_range_residual_m: f64,
    pub mean_azimuth_residual_deg: f64,
}

fn read(path: &Path) -> Result<Vec<u8>, ReportError> {
    std::fs::read(path).map_err(|e| ReportError::io(path, e))
}

/// Parses a JSON document whose "format" is checked before its fields, so
/// a newer version is refused as such.
fn parse_versioned<T: for<'de> Deserialize<'de>>(
    path: &Path,
    prefix: &str,
    version: u32,
) -> Result<T, ReportError> {
    let file = path.display().to_string();
    let bytes = read(path)?;
    let value: serde_json::Value =
        serde_json::from_slice(&bytes).map_err(|e| ReportError::parse(&file, e.to_string()))?;
    let format = value
        .get("format")
        .and_then(|f| f.as_str())
        .ok_or_else(|| ReportError::invalid(&file, "no \"format\" string".to_string()))?;
    check_format(&file, format, prefix, version)?;
    serde_json::from_value(value).map_err(|e| ReportError::parse(&file, e.to_string()))
}

pub fn read_run_json(run_dir: &Path) -> Result<RunJson, ReportError> {
    let path = run_dir.join("run.json");
    let run: RunJson = parse_versioned(&path, RUN_FORMAT_PREFIX, RUN_VERSION)?;
    let file = path.display().to_string();
    let f = run.tracking.associated_fraction;
    if !f.is_finite() || !(0.0..=1.0).contains(&f) {
        return Err(ReportError::invalid(
            &file,
            format!("tracking.associated_fraction {f} is not in [0, 1]"),
        ));
    }
    let mut seen = BTreeMap::new();
    for s in &run.sensors {
        crate::model::validate_sensor_id(&s.id)
            .map_err(|e| ReportError::invalid(&file, e.to_string()))?;
        if seen.insert(s.id.as_str(), ()).is_some() {
            return Err(ReportError::invalid(
                &file,
                format!("sensor {:?} listed twice", s.id),
            ));
        }
        if s.associated_plots > s.plots {
            return Err(ReportError::invalid(
                &file,
                format!(
                    "sensor {}: associated_plots {} exceeds plots {}",
                    s.id, s.associated_plots, s.plots
                ),
            ));
        }
    }
    Ok(run)
}

pub fn read_bias_json(run_dir: &Path) -> Result<BiasJson, ReportError> {
    parse_versioned(&run_dir.join("bias.json"), BIAS_FORMAT_PREFIX, BIAS_VERSION)
}

/// Where the store's sensors.json is, if run.json records the store.
pub use crate::track::run::RUN_SENSORS_FILE;

/// Where a run's sensor descriptions are: its own copy, else the store
/// run.json names.
pub fn sensors_path_from_run(run_dir: &Path) -> Result<Option<PathBuf>, ReportError> {
    let own = run_dir.join(RUN_SENSORS_FILE);
    if own.is_file() {
        return Ok(Some(own));
    }
    let run = read_run_json(run_dir)?;
    Ok(run.store.map(|s| {
        let p = PathBuf::from(s);
        let p = if p.is_absolute() { p } else { run_dir.join(p) };
        p.join("sensors.json")
    }))
}

/// A sensors.json: a list of `model::Sensor`, each validated, ids unique.
pub fn load_sensors(path: &Path) -> Result<Vec<Sensor>, ReportError> {
    let file = path.display().to_string();
    let bytes = read(path)?;
    let mut sensors: Vec<Sensor> =
        serde_json::from_slice(&bytes).map_err(|e| ReportError::parse(&file, e.to_string()))?;
    for s in &sensors {
        s.validate()
            .map_err(|e| ReportError::invalid(&file, format!("sensor {:?}: {e}", s.id)))?;
    }
    sensors.sort_by(|a, b| a.id.cmp(&b.id));
    for w in sensors.windows(2) {
        if w[0].id == w[1].id {
            return Err(ReportError::invalid(
                &file,
                format!("sensor {:?} listed twice", w[0].id),
            ));
        }
    }
    Ok(sensors)
}

/// bias_history.parquet, sorted by (sensor, time); every sensor must be in
/// `known`.
pub fn read_history(
    path: &Path,
    known: &dyn Fn(&str) -> bool,
) -> Result<Vec<HistoryRow>, ReportError> {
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
            let id = sensor.str(r)?;
            if !known(id) {
                return Err(ReportError::parquet(
                    b.file,
                    format!("row {}: unknown sensor {id:?}", b.first_row + r),
                ));
            }
            rows.push(HistoryRow {
                time_ns: time.time_ns(r)?,
                sensor: id.to_string(),
                range_offset_m: ro.opt_f64(r)?,
                range_gain_ppm: rg.opt_f64(r)?,
                azimuth_bias_deg: az.opt_f64(r)?,
                time_offset_ms: to.opt_f64(r)?,
                range_offset_sigma_m: ros.opt_f64(r)?,
                range_gain_sigma_ppm: rgs.opt_f64(r)?,
                azimuth_bias_sigma_deg: azs.opt_f64(r)?,
                time_offset_sigma_ms: tos.opt_f64(r)?,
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
) -> Result<Vec<ResidualCell>, ReportError> {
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
            let id = sensor.str(r)?;
            if !known(id) {
                return Err(ReportError::parquet(
                    b.file,
                    format!("row {row}: unknown sensor {id:?}"),
                ));
            }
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
                return Err(ReportError::parquet(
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
