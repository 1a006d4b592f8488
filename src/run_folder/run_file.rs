//! `run.json` (format `radalign.run/1`): what a replay ran with and what
//! it did, in one typed form for its writer and its readers. Must hold no
//! wall-clock time or absolute path, so equal inputs give equal bytes.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::{read_versioned, write_json, FileError, RUN_FILE, SENSORS_FILE};
use crate::model::Sensor;

pub const RUN_FORMAT: &str = "radalign.run/1";
pub const RUN_FORMAT_PREFIX: &str = "radalign.run/";
pub const RUN_VERSION: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunTool {
    pub name: String,
    pub version: String,
}

impl RunTool {
    /// This build of radalign.
    pub fn this() -> Self {
        RunTool {
            name: "radalign".into(),
            version: env!("CARGO_PKG_VERSION").into(),
        }
    }
}

/// The store's input counts. `extra` holds the further counts a store
/// reports (plot messages, isolated plots, ...), carried to the report as
/// they are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInput {
    pub messages: u64,
    pub plots: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duplicates: Option<u64>,
    pub quarantined: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skipped: Option<u64>,
    #[serde(flatten)]
    pub extra: BTreeMap<String, Value>,
}

/// What the tracker did. `extra` holds further counts (merged and deleted
/// tracks, out-of-order plots, batches), carried to the report as they are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunTracking {
    pub plots: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub associated_plots: Option<u64>,
    pub tracks: u64,
    pub confirmed_tracks: u64,
    pub associated_fraction: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outcomes: Option<BTreeMap<String, u64>>,
    #[serde(flatten)]
    pub extra: BTreeMap<String, Value>,
}

/// The non-negative integer members of a free-form count object; other
/// members (nested objects, strings) are not counts and are left out.
pub fn counts_of(extra: &BTreeMap<String, Value>) -> BTreeMap<String, u64> {
    extra
        .iter()
        .filter_map(|(k, v)| Some((k.clone(), v.as_u64()?)))
        .collect()
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSensor {
    pub id: String,
    pub plots: u64,
    pub associated_plots: u64,
}

/// The tangent point of the system plane the replay tracked on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SystemPlaneCentre {
    pub lat_deg: f64,
    pub lon_deg: f64,
}

/// run.json. Readers accept unknown fields: the format version, not the
/// field list, marks incompatible change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunJson {
    pub format: String,
    #[serde(default)]
    pub run_id: Option<String>,
    pub tool: RunTool,
    #[serde(default)]
    pub store_manifest_sha256: Option<String>,
    /// Path of the plot store the replay read (relative to the run folder
    /// or absolute); where a report finds sensors.json when the folder has
    /// no copy. Not written by this version.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub store: Option<String>,
    /// The configuration in force (`{"tracker": ..., ...}`), free-form:
    /// its schema is the configuration's (`schemas/config.schema.json`).
    #[serde(default)]
    pub config: Value,
    #[serde(default)]
    pub bias_control: Option<bool>,
    pub input: RunInput,
    #[serde(default)]
    pub warnings: Vec<String>,
    pub tracking: RunTracking,
    pub sensors: Vec<RunSensor>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub system_plane: Option<SystemPlaneCentre>,
    #[serde(default)]
    pub time_range_ns: Option<[i64; 2]>,
    /// Set when the replay tables (tracks, associations, residuals) hold
    /// only the rows from this time (ns) on: the default, the last
    /// `TAIL_TABLES_S` of the run. Absent: every row (`--tables`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tables_from_ns: Option<i64>,
}

impl RunJson {
    /// An error naming `purpose` unless the run folder holds the full
    /// replay tables.
    pub fn require_full_tables(&self, run_dir: &Path, purpose: &str) -> Result<(), FileError> {
        match self.tables_from_ns {
            None => Ok(()),
            Some(from) => Err(FileError::invalid(
                &run_dir.join(RUN_FILE).display().to_string(),
                format!(
                    "the run's tables hold only the rows from {} on (the default tail); \
                     {purpose} needs every row: replay with --tables",
                    crate::util::format_utc_ns(from)
                ),
            )),
        }
    }
}

/// A run's identity: the store it read, the configuration and the tool
/// version (the same inputs give the same id; replays are deterministic).
/// Every file published from the run carries it.
pub fn run_id(store_manifest_sha256: &str, config: &Value, bias_control: bool) -> String {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    h.update(env!("CARGO_PKG_VERSION").as_bytes());
    h.update([0]);
    h.update(store_manifest_sha256.as_bytes());
    h.update([0]);
    h.update(config.to_string().as_bytes());
    h.update([bias_control as u8]);
    crate::util::hex(&h.finalize()[..8])
}

/// Writes `dir/run.json` atomically. Members are written in sorted order
/// at every level (the order readers and the run id have always seen).
pub fn write_run_json(dir: &Path, run: &RunJson) -> Result<(), FileError> {
    let path = dir.join(RUN_FILE);
    let sorted = serde_json::to_value(run).map_err(|e| FileError::write(&path, e))?;
    write_json(&path, &sorted)
}

/// Reads and checks `run_dir/run.json`.
pub fn read_run_json(run_dir: &Path) -> Result<RunJson, FileError> {
    let path = run_dir.join(RUN_FILE);
    let run: RunJson = read_versioned(&path, RUN_FORMAT_PREFIX, RUN_VERSION, |_| Ok(()))?;
    let file = path.display().to_string();
    let f = run.tracking.associated_fraction;
    if !f.is_finite() || !(0.0..=1.0).contains(&f) {
        return Err(FileError::invalid(
            &file,
            format!("tracking.associated_fraction {f} is not in [0, 1]"),
        ));
    }
    let mut seen = BTreeMap::new();
    for s in &run.sensors {
        crate::model::validate_sensor_id(&s.id)
            .map_err(|e| FileError::invalid(&file, e.to_string()))?;
        if seen.insert(s.id.as_str(), ()).is_some() {
            return Err(FileError::invalid(
                &file,
                format!("sensor {:?} listed twice", s.id),
            ));
        }
        if s.associated_plots > s.plots {
            return Err(FileError::invalid(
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

/// Writes `dir/sensors.json` (the store's descriptions) atomically.
pub fn write_run_sensors(dir: &Path, sensors: &[Sensor]) -> Result<(), FileError> {
    write_json(&dir.join(SENSORS_FILE), &sensors)
}

/// Where a run's sensor descriptions are: its own copy, else the store
/// run.json names.
pub fn sensors_path_from_run(run_dir: &Path) -> Result<Option<PathBuf>, FileError> {
    let own = run_dir.join(SENSORS_FILE);
    if own.is_file() {
        return Ok(Some(own));
    }
    let run = read_run_json(run_dir)?;
    Ok(run.store.map(|s| {
        let p = PathBuf::from(s);
        let p = if p.is_absolute() { p } else { run_dir.join(p) };
        p.join(SENSORS_FILE)
    }))
}

/// A sensors.json: a list of `model::Sensor`, each validated, ids unique.
pub fn load_sensors(path: &Path) -> Result<Vec<Sensor>, FileError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| FileError::io(path, e))?;
    let mut sensors: Vec<Sensor> =
        serde_json::from_slice(&bytes).map_err(|e| FileError::parse(&file, e.to_string()))?;
    for s in &sensors {
        s.validate()
            .map_err(|e| FileError::invalid(&file, format!("sensor {:?}: {e}", s.id)))?;
    }
    sensors.sort_by(|a, b| a.id.cmp(&b.id));
    for w in sensors.windows(2) {
        if w[0].id == w[1].id {
            return Err(FileError::invalid(
                &file,
                format!("sensor {:?} listed twice", w[0].id),
            ));
        }
    }
    Ok(sensors)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_format_is_its_prefix_and_version() {
        assert_eq!(RUN_FORMAT, format!("{RUN_FORMAT_PREFIX}{RUN_VERSION}"));
    }

    #[test]
    fn a_written_run_json_reads_back_equal() {
        let dir = tempfile::tempdir().unwrap();
        let run = RunJson {
            format: RUN_FORMAT.into(),
            run_id: Some("0123456789abcdef".into()),
            tool: RunTool::this(),
            store_manifest_sha256: Some("ab".into()),
            store: None,
            config: serde_json::json!({"tracker": {"confirm_m": 3}}),
            bias_control: Some(true),
            input: RunInput {
                messages: 10,
                plots: 8,
                duplicates: Some(1),
                quarantined: 1,
                skipped: Some(0),
                extra: [("isolated_plots".to_string(), Value::from(2))].into(),
            },
            warnings: vec!["w".into()],
            tracking: RunTracking {
                plots: 8,
                associated_plots: Some(6),
                tracks: 2,
                confirmed_tracks: 1,
                associated_fraction: 0.75,
                outcomes: Some([("new_track".to_string(), 2)].into()),
                extra: [("merged_tracks".to_string(), Value::from(0))].into(),
            },
            sensors: vec![RunSensor {
                id: "R1".into(),
                plots: 8,
                associated_plots: 6,
            }],
            system_plane: Some(SystemPlaneCentre {
                lat_deg: 50.0,
                lon_deg: 8.5,
            }),
            time_range_ns: Some([1, 2]),
            tables_from_ns: Some(1_700_000_000_000_000_000),
        };
        write_run_json(dir.path(), &run).unwrap();
        assert_eq!(read_run_json(dir.path()).unwrap(), run);
        // Sorted members at every level.
        let text = std::fs::read_to_string(dir.path().join(RUN_FILE)).unwrap();
        let keys: Vec<&str> = text
            .lines()
            .filter(|l| l.starts_with("  \"") && !l.starts_with("   "))
            .map(|l| l.trim().split('"').nth(1).unwrap())
            .collect();
        let mut sorted = keys.clone();
        sorted.sort();
        assert_eq!(keys, sorted);
    }
}
