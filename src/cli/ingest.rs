//! `radalign ingest`: MCAP recordings and ASTERIX files (raw, pcap,
//! pcapng, MCAP `radalign.Asterix`) into the Parquet plot store. Parses
//! arguments, calls `radalign::ingest::ingest`, prints the summary. No
//! pipeline logic lives here.

use anyhow::Context;
use radalign::ingest::asterix::store_input::{AsterixIngestOptions, InputFormat};
use radalign::ingest::asterix::{parse_edition_arg, SacSicMap, UtcDate};
use radalign::ingest::{ingest, IngestOptions, IngestSummary};
use std::io::IsTerminal;
use std::path::PathBuf;

/// The ASTERIX options, shared with `audit`.
#[derive(clap::Args, Clone, Default)]
pub(crate) struct AsterixArgs {
    /// How inputs are told apart: `auto` (pcap/pcapng captures, *.ast and
    /// *.asterix files, and MCAP files with a radalign.Asterix channel are
    /// ASTERIX; other MCAP files JSON plots), `mcap` or `asterix` (every
    /// input).
    #[arg(long, default_value = "auto", value_name = "auto|mcap|asterix")]
    pub input_format: String,
    /// ASTERIX: JSON list `[{"id": "R1", "sac": 25, "sic": 1}, ...]`
    /// mapping SAC/SIC to the sensor ids of --sensors (which gives sites
    /// and noise).
    #[arg(long, value_name = "FILE")]
    pub asterix_map: Option<PathBuf>,
    /// ASTERIX: UTC date of the first record, for raw files (no capture
    /// timestamps); captures and MCAP take the day from their timestamps.
    #[arg(long, value_name = "YYYY-MM-DD")]
    pub date: Option<String>,
    /// ASTERIX: edition the feed is in, e.g. `048=1.31`, `034=1.29`
    /// (repeatable); editions radalign does not implement are refused.
    #[arg(long, value_name = "CAT=EDITION")]
    pub asterix_edition: Vec<String>,
}

impl AsterixArgs {
    /// Checks and loads everything before any input is read.
    pub(crate) fn options(&self) -> anyhow::Result<AsterixIngestOptions> {
        let input_format: InputFormat = self
            .input_format
            .parse()
            .map_err(|e: String| anyhow::anyhow!("--input-format: {e}"))?;
        let map = match &self.asterix_map {
            Some(p) => Some(SacSicMap::from_file(p)?),
            None => None,
        };
        let date = match &self.date {
            Some(d) => Some(d.parse::<UtcDate>().with_context(|| "--date".to_string())?),
            None => None,
        };
        let editions = self
            .asterix_edition
            .iter()
            .map(|e| parse_edition_arg(e).with_context(|| format!("--asterix-edition {e}")))
            .collect::<anyhow::Result<Vec<_>>>()?;
        Ok(AsterixIngestOptions {
            input_format,
            map,
            date,
            editions,
        })
    }
}

#[derive(clap::Args)]
pub(crate) struct Args {
    /// MCAP or ASTERIX files, or folders searched for *.mcap, *.ast,
    /// *.asterix, *.pcap and *.pcapng.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Store directory (created if missing).
    #[arg(long)]
    pub store: PathBuf,
    /// JSON list of sensor descriptions; wins over the recordings.
    #[arg(long)]
    pub sensors: Option<PathBuf>,
    #[command(flatten)]
    pub asterix: AsterixArgs,
    /// Print the summary as JSON on stdout instead of the one-line summary.
    #[arg(long)]
    pub json: bool,
}

pub(crate) fn run(args: Args) -> anyhow::Result<i32> {
    let json = args.json;
    let (code, summary) = run_summary(args, Output::Normal)?;
    if json {
        super::out(&format!("{}\n", serde_json::to_string_pretty(&summary)?))?;
    } else {
        super::out(&format!("{}\n", summary.line()))?;
    }
    Ok(code)
}

/// What `run_summary` prints on stderr.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Output {
    /// Progress bar on a terminal, warnings and counts.
    Normal,
    /// Warnings only (`audit --quiet` / `--json`).
    Quiet,
}

/// The ingest without its stdout summary: the exit status (0, or
/// `PARTIAL`) and the summary, for `run` and `audit` to print as asked.
pub(crate) fn run_summary(args: Args, output: Output) -> anyhow::Result<(i32, IngestSummary)> {
    let opts = IngestOptions {
        sensors_file: args.sensors,
        progress: output == Output::Normal && std::io::stderr().is_terminal(),
        asterix: args.asterix.options()?,
        ..IngestOptions::default()
    };
    let summary = ingest(&args.inputs, &args.store, &opts)?;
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
    if summary.rejected_files() > 0 {
        eprintln!(
            "radalign: {} input file(s) not read; the others were ingested (exit {PARTIAL})",
            summary.rejected_files()
        );
        return Ok((PARTIAL, summary));
    }
    Ok((0, summary))
}

/// Exit status of `ingest` and `audit` when some input files could not be
/// read at all but the others were used (and, for `audit`, reported).
pub(crate) const PARTIAL: i32 = 3;
