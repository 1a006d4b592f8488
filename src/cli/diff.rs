//! `radalign diff OLD NEW [--tolerances FILE] [--format md|json]`: compares
//! two reports (report.json files, folders holding one, or run folders).
//! Exit 0 when everything is within tolerance, 1 when anything is beyond
//! it, 2 on error (unreadable file, incompatible format). Default
//! tolerances: 5 m, 20 ppm, 0.005 deg, 5 ms per estimate (and 3 sigma of
//! the two standard errors combined); 0.01 in the
//! associated fraction; 5 % in track counts; 1 % of common plots changing
//! association (run folders only). Argument handling only.

use std::path::PathBuf;

use radalign::report::diff::{self, Tolerances};

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Format {
    Md,
    Json,
}

#[derive(clap::Args)]
pub(crate) struct Args {
    /// The old report.json, report folder or run folder.
    pub old: PathBuf,
    /// The new report.json, report folder or run folder.
    pub new: PathBuf,
    /// JSON object overriding default tolerances: range_offset_m,
    /// range_gain_ppm, azimuth_bias_deg, time_offset_ms,
    /// associated_fraction, tracks_relative, changed_associations_fraction,
    /// significance_sigmas (an estimate's change must also exceed this many
    /// standard errors of the two combined; 0: the tolerance alone).
    #[arg(long)]
    pub tolerances: Option<PathBuf>,
    /// Output on stdout.
    #[arg(long, value_enum, default_value_t = Format::Md)]
    pub format: Format,
}

pub(crate) fn run(args: Args) -> anyhow::Result<i32> {
    let tol = match &args.tolerances {
        Some(p) => Tolerances::load(p)?,
        None => Tolerances::default(),
    };
    let old = diff::load_side(&args.old)?;
    let new = diff::load_side(&args.new)?;
    let d = diff::diff(&old, &new, &tol)?;
    let text = match args.format {
        Format::Md => diff::to_markdown(&d),
        Format::Json => serde_json::to_string_pretty(&d)? + "\n",
    };
    super::out(&text)?;
    Ok(if d.within_tolerance { 0 } else { 1 })
}
