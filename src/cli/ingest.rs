//! `radalign ingest`: MCAP recordings into the Parquet plot store. Parses
//! arguments, calls `radalign::ingest::ingest`, prints the summary. No
//! pipeline logic lives here.

use radalign::ingest::{ingest, IngestOptions};
use std::io::IsTerminal;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// MCAP files, or folders searched for *.mcap.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Store directory (created if missing).
    #[arg(long)]
    pub store: PathBuf,
    /// JSON list of sensor descriptions; wins over the recordings.
    #[arg(long)]
    pub sensors: Option<PathBuf>,
    /// Print the summary as JSON on stdout instead of the one-line summary.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<i32> {
    let opts = IngestOptions {
        sensors_file: args.sensors,
        progress: std::io::stderr().is_terminal(),
        ..IngestOptions::default()
    };
    let summary = ingest(&args.inputs, &args.store, &opts)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!("{}", summary.line());
    }
    for f in &summary.files {
        for w in &f.warnings {
            eprintln!("radalign: warning: {}: {w}", f.file);
        }
    }
    if summary.quarantine_rows > 0 {
        eprintln!(
            "radalign: {} item(s) quarantined (see the store's quarantine/ folder)",
            summary.quarantine_rows
        );
    }
    Ok(0)
}
