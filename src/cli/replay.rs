//! `radalign replay --store DIR --out RUN [--config FILE] [--from T] [--to T]
//! [--bias-prior BIAS.json] [--tables]`:
//! replays a store through the tracker into a run folder (tracks,
//! associations, residuals Parquet of the run's tail or, with `--tables`,
//! of all of it, then run.json). Maps the arguments to
//! `pipeline::ReplayOptions`; the wiring is `radalign::pipeline`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use radalign::bias::prior::BiasPrior;
use radalign::pipeline::{
    run_replay, Architecture, BiasOptions, ReplayOptions, ReplayOutcome, Tables,
};
use radalign::store::{StoreReader, TimeRange};
use radalign::util::ProgressMode;

#[derive(clap::Args)]
pub(crate) struct Args {
    /// Store folder written by `radalign ingest`.
    #[arg(long)]
    pub store: PathBuf,
    /// Run folder to write (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// JSON configuration `{"tracker": {...}}`; omitted fields take their
    /// defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Replay plots from this time on: ns since the epoch, or UTC
    /// `YYYY-MM-DDTHH:MM:SS[.f]Z`.
    #[arg(long, value_parser = parse_time)]
    pub from: Option<i64>,
    /// Replay plots before this time (same forms as --from).
    #[arg(long, value_parser = parse_time)]
    pub to: Option<i64>,
    /// Replay without bias control (no bias files, no corrections).
    #[arg(long)]
    pub no_bias: bool,
    /// Estimate biases but do not feed the corrections back to the plots.
    /// (`--no-bias-control` is the issue tracker's name for the same.)
    #[arg(long, alias = "no-bias-control", conflicts_with = "no_bias")]
    pub no_feedback: bool,
    /// Sensor id whose clock is the time reference (else the time offsets
    /// have zero sum per group).
    #[arg(long, conflicts_with = "no_bias")]
    pub time_reference: Option<String>,
    /// Warm start: a bias.json of an earlier replay (e.g. last night's
    /// RUN/bias.json); its estimates are in force from the first plot and
    /// the data take over at the rate of the bias memory `tau_s`.
    #[arg(long, conflicts_with = "no_bias")]
    pub bias_prior: Option<PathBuf>,
    /// `centralized` (one tracker on all plots) or `track-fusion` (one
    /// tracker per sensor, source tracks fused by covariance intersection;
    /// no bias control).
    #[arg(long, default_value = "centralized", value_parser = ["centralized", "track-fusion"])]
    pub architecture: String,
    /// No progress and no summary line on stderr (warnings and errors
    /// still).
    #[arg(long)]
    pub quiet: bool,
    /// Print the run's summary (run.json) on stdout; no progress.
    #[arg(long)]
    pub json: bool,
    /// Write every row of the tracks, associations and residuals tables
    /// (about ten times the store for a night). Without it they hold the
    /// run's last 10 minutes, what the report reads.
    #[arg(long)]
    pub tables: bool,
    /// Threads of the replay's stages: 1 runs the store decoding and the
    /// bias control on the tracker's thread. Outputs are the same bytes for
    /// any count.
    #[arg(long, default_value_t = radalign::pipeline::DEFAULT_THREADS as u16,
          value_parser = clap::value_parser!(u16).range(1..))]
    pub threads: u16,
}

/// The table scope of a `--tables` switch.
pub(crate) fn tables(full: bool) -> Tables {
    if full {
        Tables::Full
    } else {
        Tables::Tail
    }
}

/// A time argument: integer ns since the epoch, or UTC
/// `YYYY-MM-DDTHH:MM:SS[.f]Z`.
pub(crate) fn parse_time(s: &str) -> Result<i64, String> {
    if let Ok(ns) = s.parse::<i64>() {
        return Ok(ns);
    }
    radalign::util::parse_utc_ns(s)
        .ok_or_else(|| format!("{s:?} is neither ns since the epoch nor YYYY-MM-DDTHH:MM:SS[.f]Z"))
}

pub(crate) fn run(args: Args) -> anyhow::Result<i32> {
    if let (Some(f), Some(t)) = (args.from, args.to) {
        if f >= t {
            anyhow::bail!("--from must be before --to (an empty time range replays nothing)");
        }
    }
    let config = super::config::load(args.config.as_deref())?;
    let store = open_store(&args.store)?;
    let architecture = match args.architecture.as_str() {
        "track-fusion" => Architecture::TrackFusion,
        _ => Architecture::Centralized,
    };
    // Checked before anything is written: a bad prior leaves no run folder.
    if args.bias_prior.is_some() && architecture == Architecture::TrackFusion {
        anyhow::bail!(
            "--bias-prior needs the centralized architecture (track fusion has no bias control)"
        );
    }
    let bias = if args.no_bias || architecture == Architecture::TrackFusion {
        None
    } else {
        Some(BiasOptions {
            feedback: !args.no_feedback,
            time_reference: args.time_reference.clone(),
            prior: match &args.bias_prior {
                Some(p) => Some(load_prior(p, &store)?),
                None => None,
            },
        })
    };
    let opts = ReplayOptions {
        config,
        range: TimeRange {
            from_ns: args.from,
            to_ns: args.to,
        },
        architecture,
        bias,
        tables: tables(args.tables),
        threads: usize::from(args.threads),
        progress: if args.quiet || args.json {
            ProgressMode::Off
        } else {
            ProgressMode::Auto
        },
    };
    replay_into(&store, &args.store, &args.out, &opts, args.quiet)?;
    if args.json {
        let run = std::fs::read_to_string(args.out.join("run.json"))
            .with_context(|| format!("reading {}", args.out.join("run.json").display()))?;
        super::out(&run)?;
    }
    Ok(0)
}

/// Opens a plot store, naming it in the error.
pub(crate) fn open_store(dir: &Path) -> anyhow::Result<StoreReader> {
    StoreReader::open(dir).with_context(|| format!("opening store {}", dir.display()))
}

/// Loads a warm-start bias.json for the store's sensors, printing its
/// warnings.
pub(crate) fn load_prior(path: &Path, store: &StoreReader) -> anyhow::Result<BiasPrior> {
    let ids: Vec<String> = store.sensors().iter().map(|s| s.id.clone()).collect();
    let prior = radalign::bias::prior::load(path, &ids)?;
    warn_prior(&prior);
    Ok(prior)
}

fn warn_prior(prior: &BiasPrior) {
    for w in &prior.warnings {
        eprintln!("warning: {w}");
    }
}

/// `load_prior` on bytes read earlier from `path`.
pub(crate) fn parse_prior(
    path: &Path,
    bytes: &[u8],
    store: &StoreReader,
) -> anyhow::Result<BiasPrior> {
    let ids: Vec<String> = store.sensors().iter().map(|s| s.id.clone()).collect();
    let prior = radalign::bias::prior::parse_file(path, bytes, &ids)?;
    warn_prior(&prior);
    Ok(prior)
}

/// Runs the replay pipeline into `out` and prints its one-line summary.
pub(crate) fn replay_into(
    store: &StoreReader,
    store_dir: &Path,
    out: &Path,
    opts: &ReplayOptions,
    quiet: bool,
) -> anyhow::Result<ReplayOutcome> {
    let outcome = run_replay(store, out, opts)
        .with_context(|| format!("replaying {} into {}", store_dir.display(), out.display()))?;
    if quiet {
        return Ok(outcome);
    }
    let s = &outcome.summary;
    match outcome.fusion {
        Some((updates, tracks)) => {
            eprintln!("replay (track fusion): {updates} source updates, {tracks} system tracks")
        }
        None => eprintln!(
            "replay: {} plots, {} tracks ({} confirmed), associated fraction {:.3}",
            s.counts.plots,
            s.counts.tracks,
            s.counts.confirmed_tracks,
            s.associated_fraction()
        ),
    }
    Ok(outcome)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_arguments() {
        assert_eq!(parse_time("123").unwrap(), 123);
        assert_eq!(parse_time("1970-01-01T00:00:00Z").unwrap(), 0);
        assert_eq!(
            parse_time("2023-11-14T22:13:20Z").unwrap(),
            1_700_000_000_000_000_000
        );
        assert_eq!(
            parse_time("2023-11-14T22:13:20.5Z").unwrap(),
            1_700_000_000_500_000_000
        );
        assert!(parse_time("2023-11-14 22:13:20").is_err());
        assert!(parse_time("2023-13-14T22:13:20Z").is_err());
    }
}
