//! `radalign evaluate`: truth metrics of a replay run.

use std::path::PathBuf;

use anyhow::Context;
use radalign::eval::{evaluate_files, EvalConfig};

#[derive(clap::Args)]
pub struct Args {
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
}

pub fn run(args: Args) -> anyhow::Result<i32> {
    let run_json = args.run.join("run.json");
    let text = std::fs::read_to_string(&run_json)
        .with_context(|| format!("cannot read {}", run_json.display()))?;
    let run: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("{} is not valid JSON", run_json.display()))?;
    let centre = run
        .get("system_plane")
        .and_then(|p| Some((p.get("lat_deg")?.as_f64()?, p.get("lon_deg")?.as_f64()?)));
    let config = EvalConfig {
        epoch_s: args.epoch_s,
        cutoff_m: args.cutoff_m,
        plane_centre_deg: centre,
        ..EvalConfig::default()
    };
    let report = evaluate_files(&args.run.join("tracks.parquet"), &args.truth, &config)?;
    let mut json = serde_json::to_string_pretty(&report)?;
    json.push('\n');
    match args.out {
        Some(path) => radalign::util::write_atomic(&path, json.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?,
        None => print!("{json}"),
    }
    Ok(0)
}
