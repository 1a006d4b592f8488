//! `radalign evaluate`: truth metrics of a replay run. The manoeuvre flag's
//! threshold is the tracker's (from `run.json`), the sensors' coverage the
//! simulator's (from the `truth.json` next to the truth tracks).

use std::path::PathBuf;

use anyhow::Context;
use radalign::eval::{coverage, evaluate_files, EvalConfig};

#[derive(clap::Args)]
pub(crate) struct Args {
    /// Run folder written by `radalign replay`.
    #[arg(long)]
    run: PathBuf,
    /// The simulator's truth_tracks.parquet.
    #[arg(long)]
    truth: PathBuf,
    /// Write the JSON here (atomically) instead of standard output.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Evaluation epoch spacing (s).
    #[arg(long, default_value_t = 5.0)]
    epoch_s: f64,
    /// GOSPA cut-off and assignment gate (m).
    #[arg(long, default_value_t = 2000.0)]
    cutoff_m: f64,
    /// The simulator's truth.json (sensors, for coverage and the plot noise
    /// bound); default: truth.json next to --truth, if there.
    #[arg(long)]
    truth_json: Option<PathBuf>,
    /// Add the per-target breakdown (sensors covering it, tracks holding
    /// it, its RMSE against the best sensor's plot noise).
    #[arg(long)]
    per_target: bool,
}

pub(crate) fn run(args: Args) -> anyhow::Result<i32> {
    let run = radalign::run_folder::read_run_json(&args.run)?;
    // A truth metric over the run's tail alone would pass for the night's.
    run.require_full_tables(&args.run, "evaluate")?;
    let centre = run.system_plane.map(|p| (p.lat_deg, p.lon_deg));
    let defaults = EvalConfig::default();
    // The manoeuvre flag is the tracker's: its threshold from the run.
    let maneuver_threshold = run
        .config
        .pointer("/tracker/maneuver_threshold")
        .and_then(|v| v.as_f64())
        .unwrap_or(defaults.maneuver_threshold);
    let truth_json = match args.truth_json {
        Some(p) => Some(p),
        None => args
            .truth
            .parent()
            .map(|d| d.join(radalign::sim::TRUTH_FILE))
            .filter(|p| p.exists()),
    };
    let sensors = match &truth_json {
        Some(p) => coverage::load_sensors(p)?,
        None => Vec::new(),
    };
    let formation_splits = match &truth_json {
        Some(p) => radalign::eval::load::load_formation_splits(p)?,
        None => Vec::new(),
    };
    let config = EvalConfig {
        epoch_s: args.epoch_s,
        cutoff_m: args.cutoff_m,
        plane_centre_deg: centre,
        maneuver_threshold,
        sensors,
        per_target: args.per_target,
        formation_splits,
        ..defaults
    };
    let report = evaluate_files(&args.run.join("tracks.parquet"), &args.truth, &config)?;
    let mut json = serde_json::to_string_pretty(&report)?;
    json.push('\n');
    match args.out {
        Some(path) => radalign::util::write_atomic(&path, json.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?,
        None => super::out(&json)?,
    }
    Ok(0)
}
