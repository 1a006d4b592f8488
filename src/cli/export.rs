//! `radalign export --run RUN --format mcap|geojson --out FILE`: a run
//! folder as a file for a viewer (Foxglove) or a GIS (QGIS). Argument
//! handling only; the work is `radalign::report::export` (docs/export.md).

use std::path::PathBuf;

use radalign::report::export::{self, ExportFormat};

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub(crate) enum Format {
    /// Foxglove JSON-schema channels: every confirmed track update as a
    /// foxglove.LocationFix, sites, coverage and paths as foxglove.GeoJSON.
    Mcap,
    /// One RFC 7946 FeatureCollection: sites, coverage circles, thinned
    /// track paths.
    Geojson,
}

#[derive(clap::Args)]
pub(crate) struct Args {
    /// The run folder written by `radalign replay` (or `audit`'s DIR/run).
    #[arg(long)]
    pub run: PathBuf,
    #[arg(long, value_enum)]
    pub format: Format,
    /// The file to write (replaced atomically; not inside the run folder).
    #[arg(long)]
    pub out: PathBuf,
}

pub(crate) fn run(args: Args) -> anyhow::Result<i32> {
    let format = match args.format {
        Format::Mcap => ExportFormat::Mcap,
        Format::Geojson => ExportFormat::GeoJson,
    };
    let s = export::export(&args.run, format, &args.out)?;
    eprintln!(
        "radalign export: {} confirmed updates of {} tracks ({} path points), {} sites, {} coverage circles; wrote {}",
        s.confirmed_updates,
        s.tracks,
        s.path_points,
        s.sites,
        s.coverage,
        args.out.display()
    );
    Ok(0)
}
