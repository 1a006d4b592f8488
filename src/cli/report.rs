//! `radalign report --run RUN --out DIR [--sensors FILE] [--min-weight W]`:
//! turns a finished run folder into report.json, report.html, report.md,
//! corrections.json and corrections.csv. Argument handling only; the work
//! is `radalign::report`.

use std::path::PathBuf;

use anyhow::Context;
use radalign::report::{self, run, ReportOptions};

#[derive(clap::Args)]
pub struct Args {
    /// The run folder written by `radalign replay`.
    #[arg(long)]
    pub run: PathBuf,
    /// Where the reports go (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Sensor descriptions: a JSON list of radalign.Sensor, or a plot store
    /// folder holding sensors.json. Default: the store run.json records.
    #[arg(long)]
    pub sensors: Option<PathBuf>,
    /// Recommend a correctable sensor's corrections only when its
    /// bias-control weight is at least this.
    #[arg(long, default_value_t = report::corrections::DEFAULT_MIN_WEIGHT)]
    pub min_weight: f64,
}

pub fn run(args: Args) -> anyhow::Result<i32> {
    let sensors_path = match args.sensors {
        Some(p) if p.is_dir() => p.join("sensors.json"),
        Some(p) => p,
        None => run::sensors_path_from_run(&args.run)?.with_context(|| {
            format!(
                "{} records no store path; pass --sensors FILE",
                args.run.join("run.json").display()
            )
        })?,
    };
    let sensors = run::load_sensors(&sensors_path)?;
    let data = report::build_report(&args.run, &sensors)?;
    let opts = ReportOptions {
        min_weight: args.min_weight,
    };
    report::write_reports(&data, &args.out, &opts)?;
    let corr = report::corrections::corrections(&data.report, opts.min_weight);
    let rec = corr.sensors.iter().filter(|c| c.recommended).count();
    eprintln!(
        "radalign report: {} sensors, {rec} with corrections to apply; wrote {}",
        data.report.sensors.len(),
        args.out.display()
    );
    Ok(0)
}
