//! The replay's part of `run.json` (format and file: `run_folder`): the
//! document built from the replay summary and what the caller knows about
//! the run.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::Value;

use super::replay::ReplaySummary;
use super::tracker::OUTCOMES;
use crate::model::Sensor;
use crate::run_folder::{
    self, FileError, RunInput, RunJson, RunSensor, RunTool, RunTracking, SystemPlaneCentre,
    RUN_FORMAT,
};

/// What the caller knows about the run beyond the replay itself.
#[derive(Debug, Clone, PartialEq)]
pub struct RunInfo {
    pub store_manifest_sha256: String,
    /// The configuration in force (`{"tracker": ..., ...}`).
    pub config: Value,
    pub bias_control: bool,
    /// The store's input counts (messages, plots, duplicates, ...).
    pub input: RunInput,
    /// What went wrong with the input (truncated files, plots left out).
    pub warnings: Vec<String>,
    /// The time the tables' rows start at, when they hold only the run's
    /// tail (`RunJson::tables_from_ns`).
    pub tables_from_ns: Option<i64>,
}

impl RunInfo {
    /// The run's identity (`run_folder::run_id`).
    pub fn run_id(&self) -> String {
        run_folder::run_id(&self.store_manifest_sha256, &self.config, self.bias_control)
    }
}

/// The `run.json` document.
pub(super) fn run_json(info: &RunInfo, sensors: &[Sensor], summary: &ReplaySummary) -> RunJson {
    let c = &summary.counts;
    let centre = super::tracker::plane_centre(sensors);
    let outcomes: BTreeMap<String, u64> = OUTCOMES
        .iter()
        .zip(c.outcomes.iter())
        .map(|(o, &n)| (o.as_str().to_string(), n))
        .collect();
    let sensors = sensors
        .iter()
        .enumerate()
        .map(|(i, s)| RunSensor {
            id: s.id.clone(),
            plots: c.per_sensor_plots.get(i).copied().unwrap_or(0),
            associated_plots: c.per_sensor_associated.get(i).copied().unwrap_or(0),
        })
        .collect();
    let extra: BTreeMap<String, Value> = [
        ("merged_tracks", Value::from(c.merged_tracks)),
        ("deleted_tracks", Value::from(c.deleted_tracks)),
        ("out_of_order_plots", Value::from(summary.out_of_order)),
        ("batches", Value::from(summary.batches)),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    RunJson {
        format: RUN_FORMAT.to_string(),
        run_id: Some(info.run_id()),
        tool: RunTool::this(),
        store_manifest_sha256: Some(info.store_manifest_sha256.clone()),
        store: None,
        config: info.config.clone(),
        bias_control: Some(info.bias_control),
        input: info.input.clone(),
        warnings: info.warnings.clone(),
        tracking: RunTracking {
            plots: c.plots,
            associated_plots: Some(c.associated_plots),
            tracks: c.tracks,
            confirmed_tracks: c.confirmed_tracks,
            associated_fraction: summary.associated_fraction(),
            outcomes: Some(outcomes),
            extra,
        },
        sensors,
        system_plane: Some(SystemPlaneCentre {
            lat_deg: centre.0,
            lon_deg: centre.1,
        }),
        time_range_ns: summary.time_range_ns.map(|(a, b)| [a, b]),
        tables_from_ns: info.tables_from_ns,
    }
}

/// Writes `dir/run.json` atomically.
pub fn write_run_json(
    dir: &Path,
    info: &RunInfo,
    sensors: &[Sensor],
    summary: &ReplaySummary,
) -> Result<(), FileError> {
    run_folder::write_run_json(dir, &run_json(info, sensors, summary))
}
