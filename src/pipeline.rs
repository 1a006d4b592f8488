//! One replay, wired: the store's plots (decoded on a thread of their
//! own), the tracker or the track-fusion baseline, the bias control (on its
//! thread) with the whole-night registration beside it, the Parquet sinks
//! and the run folder's files, from typed options. `replay`, `audit` and
//! `experiment` all run a replay through [`run_replay`]; they only map
//! their arguments to [`ReplayOptions`]. Owns the order of the stages and
//! the configuration record of `run.json`; the stages' logic and the files'
//! formats stay with their modules.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::bias::pipelined::{Lagged, Pipelined};
use crate::bias::prior::BiasPrior;
use crate::bias::{BiasConfig, BiasControl, BiasError, BiasJson};
use crate::model::{NoFeedback, Sensor, SensorIdx};
use crate::registration::{
    self, Collector, RegistrationConfig, RegistrationFileError, RegistrationJson, WithRegistration,
};
use crate::run_folder;
use crate::store::isolated::IsolatedRun;
use crate::store::prefetch::Prefetched;
use crate::store::{StoreError, StoreReader, TimeRange};
use crate::track::{
    replay, write_run_json, ParquetSink, ReplaySummary, RunInfo, TrackError, TrackerConfig,
};

/// The replay's configuration (the `--config` file): `{"tracker": {...},
/// "bias": {...}, "registration": {...}}`, every section and field optional
/// (omitted ones take their defaults, `radalign config --defaults`);
/// unknown fields are refused.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct ReplayConfig {
    /// The tracker and the replay (gates, filters, lifecycle, read-ahead).
    #[serde(deserialize_with = "known_fields_only")]
    pub tracker: TrackerConfig,
    /// The online bias control (Konle's low-pass statistics and feedback).
    #[serde(deserialize_with = "known_fields_only")]
    pub bias: BiasConfig,
    /// The whole-night registration.
    pub registration: RegistrationConfig,
    /// Which stored plots the replay leaves out.
    pub input: InputConfig,
}

/// Deserializes a section whose fields are flattened from nested Rust
/// structs, refusing the fields its defaults do not have
/// (`util::unknown_member`).
fn known_fields_only<'de, D, T>(d: D) -> Result<T, D::Error>
where
    D: serde::Deserializer<'de>,
    T: Serialize + serde::de::DeserializeOwned + Default,
{
    use serde::de::Error;
    let value = serde_json::Value::deserialize(d)?;
    let known = serde_json::to_value(T::default()).map_err(D::Error::custom)?;
    if let Some(unknown) = crate::util::unknown_member(&value, &known) {
        let expected: Vec<&str> = known
            .as_object()
            .map(|m| m.keys().map(String::as_str).collect())
            .unwrap_or_default();
        return Err(D::Error::custom(format!(
            "unknown field `{unknown}`, expected one of {}",
            expected.join(", ")
        )));
    }
    T::deserialize(value).map_err(D::Error::custom)
}

/// Plots far from the rest of their sensor's data (`store::isolated`) are
/// left out of the replay, counted and named in run.json's warnings: a
/// single plot a day late would let every decaying statistic fade before
/// the night ends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct InputConfig {
    /// A sensor's plots more than this apart (s) are separate runs.
    pub isolation_gap_s: f64,
    /// A run of at most this many plots that is not its sensor's largest
    /// is isolated (0: nothing is).
    pub isolation_max_plots: u64,
}

impl Default for InputConfig {
    fn default() -> Self {
        InputConfig {
            isolation_gap_s: 1800.0,
            isolation_max_plots: 100,
        }
    }
}

impl ReplayConfig {
    /// Every section's range checks.
    pub fn validate(&self) -> Result<(), PipelineError> {
        self.tracker
            .validate()
            .map_err(|e| PipelineError::Config(e.to_string()))?;
        self.bias
            .validate()
            .map_err(|e| PipelineError::Config(e.to_string()))?;
        self.registration
            .validate()
            .map_err(PipelineError::Config)?;
        let g = self.input.isolation_gap_s;
        if !(g.is_finite() && g > 0.0) {
            return Err(PipelineError::Config(format!(
                "input.isolation_gap_s is {g}, must be a finite number > 0"
            )));
        }
        Ok(())
    }
}

/// How the plots are tracked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Architecture {
    /// One tracker on every sensor's plots (with or without bias control).
    Centralized,
    /// One tracker per sensor, source tracks fused by covariance
    /// intersection; no bias control.
    TrackFusion,
}

impl Architecture {
    /// The name `run.json` and `replay --architecture` use.
    pub fn name(self) -> &'static str {
        match self {
            Architecture::Centralized => "centralized",
            Architecture::TrackFusion => "track-fusion",
        }
    }
}

/// The bias control of a centralized replay.
#[derive(Debug, Clone, Default)]
pub struct BiasOptions {
    /// Feed the corrections back into the plots (off: estimate only).
    pub feedback: bool,
    /// Sensor id whose clock is the time reference.
    pub time_reference: Option<String>,
    /// Warm start from an earlier run's bias.json.
    pub prior: Option<BiasPrior>,
}

/// Which rows the replay's tables (tracks, associations, residuals) hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Tables {
    /// The rows of the run's last `run_folder::TAIL_TABLES_S`: what the
    /// report reads (a run no longer than that gets every row).
    #[default]
    Tail,
    /// Every row (`--tables`): evaluation, diffs of whole nights.
    Full,
}

/// The replay's stage threads unless asked otherwise: the build machine's
/// two cores.
pub const DEFAULT_THREADS: usize = 2;

/// Everything a replay runs with.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    pub config: ReplayConfig,
    pub range: TimeRange,
    pub architecture: Architecture,
    /// `None`: no bias control (no bias files, no corrections).
    pub bias: Option<BiasOptions>,
    pub tables: Tables,
    /// Threads of the replay's stages: 1 decodes the store and runs the
    /// bias control on the tracker's thread, 2 or more each on its own
    /// (the Parquet tables are encoded on threads of their own either
    /// way). Every output is the same bytes for any count.
    pub threads: usize,
    /// Progress of the plots replayed, on stderr.
    pub progress: crate::util::ProgressMode,
}

/// What a replay produced beside its files.
#[derive(Debug)]
pub struct ReplayOutcome {
    pub summary: ReplaySummary,
    /// The online control's final estimates (bias.json), with bias control.
    pub bias: Option<BiasJson>,
    /// The whole-night registration (registration.json), with bias control
    /// and the registration enabled.
    pub registration: Option<RegistrationJson>,
    /// Source updates and system tracks of a track-fusion replay.
    pub fusion: Option<(u64, u64)>,
}

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("{0}")]
    Options(String),
    #[error("{0}")]
    Config(String),
    #[error("run folder {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Track(#[from] TrackError),
    #[error(transparent)]
    Bias(#[from] BiasError),
    #[error(transparent)]
    Registration(#[from] RegistrationFileError),
    #[error(transparent)]
    Sink(#[from] crate::track::SinkError),
    #[error(transparent)]
    RunFile(#[from] crate::run_folder::FileError),
    #[error("run.json: {0}")]
    Json(#[from] serde_json::Error),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> PipelineError + '_ {
    move |source| PipelineError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Replays `store` into the run folder `out` (created if missing): the
/// Parquet tables, with bias control bias.json and its tables and
/// registration.json, and run.json last.
pub fn run_replay(
    store: &StoreReader,
    out: &Path,
    opts: &ReplayOptions,
) -> Result<ReplayOutcome, PipelineError> {
    let config = &opts.config;
    config.validate()?;
    let sensors = store.sensors().to_vec();
    let ids: Vec<String> = sensors.iter().map(|s| s.id.clone()).collect();
    let opts = &with_described_reference(opts, &sensors)?;
    if opts.architecture == Architecture::TrackFusion && opts.bias.is_some() {
        return Err(PipelineError::Options(
            "track fusion has no bias control: replay it with bias control off".into(),
        ));
    }
    // The bias control refuses an unknown reference; the registration
    // states its clocks in the same gauge.
    let reference: Option<SensorIdx> = opts
        .bias
        .as_ref()
        .and_then(|b| b.time_reference.as_ref())
        .and_then(|r| ids.iter().position(|i| i == r))
        .map(|i| i as SensorIdx);
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    clear_run_files(out)?;
    let isolation = crate::store::isolated::isolated_runs(
        store,
        opts.range,
        (config.input.isolation_gap_s * 1e9) as i64,
        config.input.isolation_max_plots,
    )?;
    let isolated = isolation.runs;
    let warnings = input_warnings(store, &isolated)?;
    let isolated_plots: u64 = isolated.iter().map(|r| r.plots).sum();
    // The parts overlapping the range bound the plots to come.
    let expected: u64 = store
        .manifest()
        .parts
        .iter()
        .filter(|p| opts.range.overlaps(p.min_time_ns, p.max_time_ns))
        .map(|p| p.rows)
        .sum();
    let mut progress =
        crate::util::ProgressReporter::new("replay", "plots", expected, opts.progress);
    let plots = store
        .plots(opts.range)?
        .inspect(move |_| progress.tick())
        .filter(move |p| match p {
            Ok(p) => !isolated.iter().any(|r| r.contains(p.sensor, p.time_ns)),
            Err(_) => true,
        });
    let tables_from_ns = match opts.tables {
        Tables::Full => None,
        Tables::Tail => isolation.kept_ns.and_then(tail_start_ns),
    };
    let mut sink = ParquetSink::create(
        out,
        ids.clone(),
        config.tracker.stream.row_group_rows,
        tables_from_ns,
    )?;
    if opts.architecture == Architecture::TrackFusion {
        drop(plots);
        let info = RunInfo {
            store_manifest_sha256: store.manifest_sha256(),
            config: serde_json::json!({"tracker": config.tracker, "architecture": "track-fusion"}),
            bias_control: false,
            input: input_record(store, isolated_plots)?,
            warnings,
            tables_from_ns,
        };
        return replay_track_fusion(store, out, opts, &sensors, &mut sink, &info);
    }
    let bias = bias_control(opts, &sensors)?;
    let threaded = opts.threads > 1;
    // The bias control runs on its own thread unless it applies
    // track-specific corrections or the replay has one thread; inline it
    // keeps the same one-tick schedule (same results, `bias::pipelined`).
    let pipelined = threaded
        && !(config.bias.feedback.track_correction_gain > 0.0
            && opts.bias.as_ref().is_some_and(|b| b.feedback));
    // The store is decoded on a thread of its own with two threads (same
    // stream, see `store::prefetch`).
    let plots: Box<dyn Iterator<Item = _>> = if threaded {
        Box::new(Prefetched::new(plots))
    } else {
        Box::new(plots)
    };
    let (summary, bias) = match bias {
        None => (
            replay(plots, &sensors, &config.tracker, &mut NoFeedback, &mut sink),
            None,
        ),
        Some(b) if pipelined => {
            let mut p = Pipelined::new(b, sensors.len());
            let s = replay(plots, &sensors, &config.tracker, &mut p, &mut sink);
            (s, Some(p.into_inner()))
        }
        Some(b) => {
            let mut b = Lagged::new(b, sensors.len());
            let s = replay(plots, &sensors, &config.tracker, &mut b, &mut sink);
            (s, Some(b.into_inner()))
        }
    };
    let summary = summary?;
    let mut outcome = ReplayOutcome {
        summary,
        bias: None,
        registration: None,
        fusion: None,
    };
    if let Some(b) = bias {
        finish_bias(b, out, &ids, reference, &opts.config, &mut outcome)?;
    }
    let info = RunInfo {
        store_manifest_sha256: store.manifest_sha256(),
        config: config_record(opts)?,
        bias_control: opts.bias.is_some(),
        input: input_record(store, isolated_plots)?,
        warnings,
        tables_from_ns,
    };
    crate::run_folder::write_run_sensors(out, &sensors)?;
    write_run_json(out, &info, &sensors, &outcome.summary)?;
    Ok(outcome)
}

/// Where the default tables start: `TAIL_TABLES_S` before the last plot
/// replayed (isolated plots left out), or `None` when that is not after
/// the first (the tail is the whole run).
fn tail_start_ns((first, last): (i64, i64)) -> Option<i64> {
    let from = last.saturating_sub((run_folder::TAIL_TABLES_S * 1e9) as i64);
    (from > first).then_some(from)
}

/// The track-fusion baseline: one replay per sensor, fused; no bias
/// control.
fn replay_track_fusion(
    store: &StoreReader,
    out: &Path,
    opts: &ReplayOptions,
    sensors: &[Sensor],
    sink: &mut ParquetSink,
    info: &RunInfo,
) -> Result<ReplayOutcome, PipelineError> {
    let config = &opts.config;
    let range = opts.range;
    let fs = crate::fusion::fuse(
        |_| {
            store
                .plots(range)
                .map_err(|e| TrackError::Input(Box::new(e)))
        },
        sensors,
        &config.tracker,
        &crate::fusion::FusionConfig::default(),
        sink,
    )?;
    let summary = crate::fusion::combined_summary(&fs);
    crate::run_folder::write_run_sensors(out, sensors)?;
    write_run_json(out, info, sensors, &summary)?;
    Ok(ReplayOutcome {
        summary,
        bias: None,
        registration: None,
        fusion: Some((fs.source_updates, fs.system_tracks)),
    })
}

/// The bias control (warm-started from its prior) with the whole-night
/// registration's collector beside it, when the replay has bias control.
fn bias_control(
    opts: &ReplayOptions,
    sensors: &[Sensor],
) -> Result<Option<WithRegistration<BiasControl>>, PipelineError> {
    let config = &opts.config;
    Ok(match &opts.bias {
        None => None,
        Some(b) => {
            let control = BiasControl::new(
                sensors,
                config.bias.clone(),
                b.feedback,
                b.time_reference.clone(),
            )?;
            let control = match &b.prior {
                Some(p) => control.with_prior(p)?,
                None => control,
            };
            // The whole-night registration sees the same observations
            // beside the control (on its thread when it is pipelined).
            let collector = Collector::new(sensors, config.registration.clone());
            Some(WithRegistration::new(control, collector))
        }
    })
}

/// The bias control's final estimates and the registration's, written
/// into the run folder and kept in the outcome.
fn finish_bias(
    bias: WithRegistration<BiasControl>,
    out: &Path,
    ids: &[String],
    reference: Option<SensorIdx>,
    config: &ReplayConfig,
    outcome: &mut ReplayOutcome,
) -> Result<(), PipelineError> {
    let WithRegistration { inner, collector } = bias;
    let result = inner.finish();
    result.write_run_files(out)?;
    if config.registration.enabled {
        let reg = registration::estimate(
            collector,
            &result.json.groups,
            ids,
            reference,
            &config.registration,
        );
        reg.write(out)?;
        outcome.registration = Some(reg);
    }
    outcome.bias = Some(result.json);
    Ok(())
}

/// What the morning reader must know about the input: every file's
/// warnings from ingest (a truncated file, corrupt chunks; named by file
/// name, never by absolute path), each run of plots left out as isolated,
/// and what was quarantined, by file and reason.
fn input_warnings(
    store: &StoreReader,
    isolated: &[IsolatedRun],
) -> Result<Vec<String>, StoreError> {
    /// Reasons listed one by one; the rest are summed in one line.
    const LISTED: usize = 10;
    let mut out = Vec::new();
    for f in &store.manifest().files {
        let name = crate::util::file_name_of(Path::new(&f.file));
        for w in &f.warnings {
            out.push(format!("{name}: {w}"));
        }
    }
    let sensors = store.sensors();
    for r in isolated {
        out.push(format!(
            "sensor {}: {} plot(s) from {} to {} left out, isolated from the sensor's other data",
            sensors[r.sensor as usize].id,
            r.plots,
            crate::util::format_utc_ns(r.first_ns),
            crate::util::format_utc_ns(r.last_ns),
        ));
    }
    let q = crate::store::quarantine::quarantine_counts(store)?;
    for c in q.iter().take(LISTED) {
        out.push(format!(
            "{}: {} {}(s) quarantined ({} plot(s)): {}",
            c.file, c.items, c.kind, c.plots, c.reason
        ));
    }
    if q.len() > LISTED {
        let rest = &q[LISTED..];
        out.push(format!(
            "{} more quarantine reason(s): {} item(s), {} plot(s)",
            rest.len(),
            rest.iter().map(|c| c.items).sum::<u64>(),
            rest.iter().map(|c| c.plots).sum::<u64>()
        ));
    }
    Ok(out)
}

/// The store's input counts with the plots the replay left out.
fn input_record(
    store: &StoreReader,
    isolated_plots: u64,
) -> Result<run_folder::RunInput, serde_json::Error> {
    let mut v = serde_json::to_value(store.input_counts())?;
    if isolated_plots > 0 {
        v["isolated_plots"] = isolated_plots.into();
    }
    serde_json::from_value(v)
}

/// Every file a replay writes into its run folder.
pub const RUN_FOLDER_FILES: [&str; 9] = [
    run_folder::RUN_FILE,
    run_folder::BIAS_FILE,
    run_folder::REGISTRATION_FILE,
    run_folder::TRACKS_FILE,
    run_folder::ASSOCIATIONS_FILE,
    run_folder::RESIDUALS_FILE,
    run_folder::BIAS_HISTORY_FILE,
    run_folder::RESIDUAL_CELLS_FILE,
    run_folder::SENSORS_FILE,
];

/// The first entry of a run folder that no replay wrote (a foreign file,
/// any folder or symbolic link), if any: such a folder is not radalign's
/// to clear. A run file's temporary name (`<file>.<pid>.tmp`) is a
/// replay's.
pub fn foreign_run_entry(dir: &Path) -> std::io::Result<Option<PathBuf>> {
    let entries = crate::util::sorted_dir_entries(dir)?;
    for e in entries {
        let name = e.file_name().to_string_lossy().into_owned();
        let base = crate::util::temp_target(&name).unwrap_or(&name);
        if !(e.file_type()?.is_file() && RUN_FOLDER_FILES.contains(&base)) {
            return Ok(Some(e.path()));
        }
    }
    Ok(None)
}

/// Removes the run folder's own files and a killed replay's temporary
/// ones, so that nothing of an earlier run survives beside this one's
/// (bias.json after a `--no-bias` replay, say). Other entries stay.
fn clear_run_files(out: &Path) -> Result<(), PipelineError> {
    let rd = std::fs::read_dir(out).map_err(io_err(out))?;
    for e in rd {
        let e = e.map_err(io_err(out))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let own = RUN_FOLDER_FILES.contains(&name.as_str())
            || crate::util::temp_target(&name).is_some_and(|b| RUN_FOLDER_FILES.contains(&b));
        if own && e.file_type().map_err(io_err(&e.path()))?.is_file() {
            let p = e.path();
            std::fs::remove_file(&p).map_err(io_err(&p))?;
        }
    }
    Ok(())
}

/// The time reference in force: the one the options name, else the sensor
/// whose description marks it (two marked and none named is an error:
/// which clock is right is the operator's call).
fn with_described_reference(
    opts: &ReplayOptions,
    sensors: &[Sensor],
) -> Result<ReplayOptions, PipelineError> {
    let mut opts = opts.clone();
    if let Some(b) = opts.bias.as_mut() {
        if b.time_reference.is_none() {
            let marked: Vec<&str> = sensors
                .iter()
                .filter(|s| s.time_reference)
                .map(|s| s.id.as_str())
                .collect();
            match marked.as_slice() {
                [] => {}
                [one] => b.time_reference = Some(one.to_string()),
                many => {
                    return Err(PipelineError::Options(format!(
                        "sensors {} are all described as time reference; name one with --time-reference",
                        many.join(", ")
                    )))
                }
            }
        }
    }
    Ok(opts)
}

/// run.json's `config`: the configuration in force and the bias options.
fn config_record(opts: &ReplayOptions) -> Result<serde_json::Value, serde_json::Error> {
    let mut record = serde_json::to_value(&opts.config)?;
    match &opts.bias {
        None => record["bias"] = serde_json::Value::Null,
        Some(b) => {
            record["bias_feedback"] = serde_json::Value::Bool(b.feedback);
            record["time_reference"] = serde_json::to_value(&b.time_reference)?;
            // Only with a prior, so that runs without one keep their bytes.
            if let Some(p) = &b.prior {
                record["bias_prior"] = serde_json::json!({"file": p.file_name, "sha256": p.sha256});
            }
        }
    }
    Ok(record)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_sections_are_flat_and_strict() {
        let c: ReplayConfig =
            serde_json::from_str(r#"{"bias": {"beta": 0.3, "min_cells": 4}}"#).unwrap();
        assert_eq!(c.bias.feedback.beta, 0.3);
        assert_eq!(c.bias.fit.min_cells, 4);
        assert_eq!(c.tracker, TrackerConfig::default());
        let c: ReplayConfig = serde_json::from_str(r#"{"tracker": {"confirm_m": 2}}"#).unwrap();
        assert_eq!(c.tracker.lifecycle.confirm_m, 2);
        // The serialized config names every field flat, as the file does.
        let v = serde_json::to_value(ReplayConfig::default()).unwrap();
        assert!(v["bias"]["weak_link_ratio"].is_number());
        assert!(v["bias"].get("graph").is_none());
        for bad in [
            r#"{"bias": {"betta": 0.3}}"#,
            r#"{"bias": {"feedback": {"beta": 0.3}}}"#,
            r#"{"tracker": {"confirm": 2}}"#,
            r#"{"tracker": {"lifecycle": {"confirm_m": 2}}}"#,
        ] {
            let e = serde_json::from_str::<ReplayConfig>(bad)
                .unwrap_err()
                .to_string();
            assert!(e.contains("unknown field"), "{e}");
        }
    }
}
