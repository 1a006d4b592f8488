//! The `radalign` command line: parses arguments and hands each subcommand
//! to its module under `cli/`. No pipeline logic lives here.

mod cli;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "radalign", version, about = "Multi-radar bias audit")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The nightly audit: ingest, replay with bias control and report in one go.
    ///
    /// Exit status: 0 done; 3 partial (some input files could not be read at
    /// all, the report covers the others and names them); 2 error (nothing
    /// published).
    Audit(cli::audit::Args),
    /// Generate a recording and its ground truth from a scenario file.
    Simulate(cli::simulate::Args),
    /// Ingest MCAP plot recordings and ASTERIX files (raw, pcap, pcapng, MCAP) into a Parquet plot store.
    Ingest(cli::ingest::Args),
    /// Replay a plot store through the centralized tracker into a run folder.
    Replay(cli::replay::Args),
    /// Write report.json, report.html, report.md and corrections from a run folder.
    Report(cli::report::Args),
    /// A run folder as an MCAP for Foxglove's Map panel or a GeoJSON for QGIS.
    Export(cli::export::Args),
    /// Compare two reports or run folders against tolerances (exit 0 within, 1 beyond, 2 error).
    Diff(cli::diff::Args),
    /// Each sensor's estimates across nights' reports, flagging changes beyond tolerance (exit 0 none, 1 flagged, 2 error).
    Trend(cli::trend::Args),
    /// Truth metrics of a replay run against the simulator's truth.
    Evaluate(cli::evaluate::Args),
    /// Print the configuration's defaults or schema, or check a config file.
    Config(cli::config::Args),
    /// Simulate, replay (centralized with/without bias control, track fusion) and evaluate a scenario with and without biases.
    Experiment(cli::experiment::Args),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result: anyhow::Result<i32> = match cli.command {
        Command::Audit(a) => cli::audit::run(a),
        Command::Config(a) => cli::config::run(a),
        Command::Evaluate(a) => cli::evaluate::run(a),
        Command::Experiment(a) => cli::experiment::run(a),
        Command::Export(a) => cli::export::run(a),
        Command::Simulate(a) => cli::simulate::run(a),
        Command::Ingest(a) => cli::ingest::run(a),
        Command::Replay(a) => cli::replay::run(a),
        Command::Report(a) => cli::report::run(a),
        Command::Diff(a) => cli::diff::run(a),
        Command::Trend(a) => cli::trend::run(a),
    };
    match result {
        Ok(code) => std::process::ExitCode::from(code as u8),
        Err(e) if e.downcast_ref::<cli::StdoutClosed>().is_some() => {
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("radalign: error: {}", error_text(&e));
            std::process::ExitCode::from(2)
        }
    }
}

/// The error and its causes, each printed once: library errors already
/// carry their cause in their own message (`{path}: {source}`), so a cause
/// whose text the message so far ends with is not repeated.
fn error_text(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.is_empty() {
            out = text;
        } else if !out.ends_with(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::error_text;

    #[derive(Debug, thiserror::Error)]
    #[error("{path}: {source}")]
    struct Wrapped {
        path: String,
        source: std::io::Error,
    }

    #[test]
    fn a_cause_is_printed_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let e = anyhow::Error::new(Wrapped {
            path: "a.mcap".into(),
            source: io,
        });
        assert_eq!(error_text(&e), "a.mcap: no such file");
        let e = e.context("ingesting");
        assert_eq!(error_text(&e), "ingesting: a.mcap: no such file");
        let plain = anyhow::anyhow!("inner").context("outer");
        assert_eq!(error_text(&plain), "outer: inner");
    }
}
