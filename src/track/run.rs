//! `run.json`: what a replay ran with and what it did (docs/run-format.md).
//! Written last, atomically, from the replay summary. Must hold no
//! wall-clock time or absolute path, so equal inputs give equal bytes.

use std::path::Path;

use serde_json::{json, Value};

use super::replay::ReplaySummary;
use super::tracker::OUTCOMES;
use crate::model::Sensor;

pub const RUN_FILE: &str = "run.json";
/// The sensor descriptions a replay copies into its run folder, so that
/// the folder alone makes its report.
pub const RUN_SENSORS_FILE: &str = "sensors.json";

/// Writes `dir/sensors.json` (the store's descriptions) atomically.
pub fn write_run_sensors(dir: &Path, sensors: &[Sensor]) -> std::io::Result<()> {
    let mut bytes = serde_json::to_vec_pretty(sensors).map_err(std::io::Error::other)?;
    bytes.push(b'\n');
    crate::util::write_atomic(&dir.join(RUN_SENSORS_FILE), &bytes)
}

/// What the caller knows about the run beyond the replay itself.
#[derive(Debug, Clone, PartialEq)]
pub struct RunInfo {
    pub store_manifest_sha256: String,
    /// The configuration in force (`{"tracker": ..., ...}`).
    pub config: Value,
    pub bias_control: bool,
    /// The store's input counts (messages, plots, duplicates, ...).
    pub input: Value,
    /// What went wrong with the input (truncated files, plots left out).
    pub warnings: Vec<String>,
}

/// A run's identity: the store it read, the configuration and the tool
/// version (the same inputs give the same id; replays are deterministic).
/// Every file published from the run carries it.
pub fn run_id(info: &RunInfo) -> String {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    h.update(env!("CARGO_PKG_VERSION").as_bytes());
    h.update([0]);
    h.update(info.store_manifest_sha256.as_bytes());
    h.update([0]);
    h.update(info.config.to_string().as_bytes());
    h.update([info.bias_control as u8]);
    crate::util::hex(&h.finalize()[..8])
}

/// The `run.json` document.
pub fn run_json(info: &RunInfo, sensors: &[Sensor], summary: &ReplaySummary) -> Value {
    let c = &summary.counts;
    let centre = super::tracker::plane_centre(sensors);
    let outcomes: serde_json::Map<String, Value> = OUTCOMES
        .iter()
        .zip(c.outcomes.iter())
        .map(|(o, n)| (o.as_str().to_string(), json!(n)))
        .collect();
    let per_sensor: Vec<Value> = sensors
        .iter()
        .enumerate()
        .map(|(i, s)| {
            json!({
                "id": s.id,
                "plots": c.per_sensor_plots.get(i).copied().unwrap_or(0),
                "associated_plots": c.per_sensor_associated.get(i).copied().unwrap_or(0),
            })
        })
        .collect();
    json!({
        "format": "radalign.run/1",
        "run_id": run_id(info),
        "tool": {"name": "radalign", "version": env!("CARGO_PKG_VERSION")},
        "store_manifest_sha256": info.store_manifest_sha256,
        "config": info.config,
        "bias_control": info.bias_control,
        "input": info.input,
        "warnings": info.warnings,
        "tracking": {
            "plots": c.plots,
            "associated_plots": c.associated_plots,
            "tracks": c.tracks,
            "confirmed_tracks": c.confirmed_tracks,
            "associated_fraction": summary.associated_fraction(),
            "outcomes": outcomes,
            "merged_tracks": c.merged_tracks,
            "deleted_tracks": c.deleted_tracks,
            "out_of_order_plots": summary.out_of_order,
            "batches": summary.batches,
        },
        "sensors": per_sensor,
        "system_plane": {"lat_deg": centre.0, "lon_deg": centre.1},
        "time_range_ns": summary.time_range_ns.map(|(a, b)| json!([a, b])).unwrap_or(Value::Null),
    })
}

/// Writes `dir/run.json` atomically.
pub fn write_run_json(
    dir: &Path,
    info: &RunInfo,
    sensors: &[Sensor],
    summary: &ReplaySummary,
) -> std::io::Result<()> {
    let mut bytes = serde_json::to_vec_pretty(&run_json(info, sensors, summary))
        .map_err(std::io::Error::other)?;
    bytes.push(b'\n');
    crate::util::write_atomic(&dir.join(RUN_FILE), &bytes)
}
