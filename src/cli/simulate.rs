//! `radalign simulate`: runs a scenario file through the simulator and
//! writes DIR/recording.mcap, DIR/truth.json, DIR/truth_tracks.parquet.
//! Argument handling only; the simulation lives in `radalign::sim`.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use radalign::sim::{self, Scenario};

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file (JSON, schemas/scenario.schema.json).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Simulate this many seconds instead of the scenario's duration.
    #[arg(long)]
    pub duration_s: Option<f64>,
}

pub fn run(args: Args) -> anyhow::Result<i32> {
    let text = std::fs::read_to_string(&args.scenario)
        .with_context(|| format!("reading scenario {}", args.scenario.display()))?;
    let scenario = Scenario::from_json(&text)
        .with_context(|| format!("scenario {}", args.scenario.display()))?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let clock = Instant::now();
    let s = sim::simulate(&scenario, &args.out, args.duration_s)?;
    let wall = clock.elapsed().as_secs_f64();
    eprintln!(
        "simulate: {:.0} s simulated, {} target plots + {} clutter in {} messages, \
         {} aircraft, {} truth rows; {:.1} s wall, {:.0} plots/s",
        s.duration_s,
        s.plots,
        s.clutter,
        s.messages,
        s.targets,
        s.truth_rows,
        wall,
        (s.plots + s.clutter) as f64 / wall.max(1e-9)
    );
    Ok(0)
}
