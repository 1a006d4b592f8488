//! `radalign trend REPORT... --out DIR [--tolerances FILE]`: each sensor's
//! estimates across nights (report.json files, folders holding one, or
//! folders of nightly output folders), written as trend.parquet,
//! trend.html and trend.md, with one line per flagged change on stdout.
//! Exit 0 when nothing is flagged, 1 when something is, 2 on error.
//! Argument handling only.

use std::path::PathBuf;

use radalign::report::diff::Tolerances;
use radalign::report::trend;

#[derive(clap::Args)]
pub(crate) struct Args {
    /// report.json files, folders holding one, or folders whose immediate
    /// subfolders hold one (subfolders without one are skipped).
    #[arg(required = true)]
    pub reports: Vec<PathBuf>,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// JSON object overriding default tolerances: range_offset_m,
    /// range_gain_ppm, azimuth_bias_deg, time_offset_ms,
    /// significance_sigmas (0 for the tolerance alone).
    #[arg(long)]
    pub tolerances: Option<PathBuf>,
}

pub(crate) fn run(args: Args) -> anyhow::Result<i32> {
    let tol = match &args.tolerances {
        Some(p) => Tolerances::load(p)?,
        None => Tolerances::default(),
    };
    let nights = trend::load_nights(&args.reports)?;
    let t = trend::build(&nights, &tol);
    trend::write_outputs(&t, &args.out)?;
    let mut lines = String::new();
    for f in &t.flags {
        lines.push_str(&trend::flag_line(&t, f));
        lines.push('\n');
    }
    super::out(&lines)?;
    Ok(if t.flags.is_empty() { 0 } else { 1 })
}
