//! `radalign audit INPUT... --out DIR`: the nightly job in one command
//! (CONTRACT section 3): ingest into `DIR/store`, replay with bias control
//! into `DIR/run`, report into `DIR`. Only sequencing lives here; each stage
//! is the same code as its own subcommand. ASTERIX inputs take the same
//! options as `ingest` (`--asterix-map`, `--date`, `--asterix-edition`,
//! `--input-format`).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::Context;

use radalign::pipeline::{Architecture, BiasOptions, ReplayOptions};
use radalign::store::TimeRange;

use super::{ingest, replay, report};

#[derive(clap::Args)]
pub struct Args {
    /// MCAP recordings or ASTERIX files (as `ingest` takes them), or
    /// folders searched for *.mcap, *.ast, *.asterix, *.pcap, *.pcapng.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Output folder: report.json, report.html, report.md, corrections.json,
    /// corrections.csv, plus the work folders `store/` and `run/`.
    #[arg(long)]
    pub out: PathBuf,
    /// JSON list of sensor descriptions; wins over the recordings.
    #[arg(long)]
    pub sensors: Option<PathBuf>,
    #[command(flatten)]
    pub asterix: ingest::AsterixArgs,
    /// Replay configuration `{"tracker": {...}, "bias": {...}}`.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Sensor whose clock is the time reference (else zero sum per group).
    #[arg(long)]
    pub time_reference: Option<String>,
    /// Estimate the biases but feed no corrections back into the replay
    /// (open loop, for comparison).
    #[arg(long)]
    pub no_bias_control: bool,
    #[command(flatten)]
    pub apply: report::ApplyArgs,
    /// Warm start of the bias control from an earlier bias.json (e.g. last
    /// night's DIR/run/bias.json), passed to `replay --bias-prior`.
    #[arg(long)]
    pub bias_prior: Option<PathBuf>,
    /// Replay twice: first cold into `DIR/run_pass1`, then into `DIR/run`
    /// warm-started from the first pass's bias.json (twice the replay
    /// time; removes the start-up error of the statistics).
    #[arg(long, conflicts_with = "bias_prior")]
    pub two_pass: bool,
}

/// The work folders are radalign's own: a fresh audit starts them anew so
/// that the report speaks of exactly the inputs given now.
fn fresh_dir(path: &Path) -> anyhow::Result<()> {
    if path.exists() {
        std::fs::remove_dir_all(path)
            .with_context(|| format!("cannot clear work folder {}", path.display()))?;
    }
    Ok(())
}

fn stage(n: usize, name: &str) {
    if std::io::stderr().is_terminal() {
        eprintln!("audit: [{n}/3] {name}");
    }
}

pub fn run(args: Args) -> anyhow::Result<i32> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let store = args.out.join("store");
    let run_dir = args.out.join("run");
    let pass1_dir = args.out.join("run_pass1");
    fresh_dir(&store)?;
    fresh_dir(&run_dir)?;
    if args.two_pass {
        fresh_dir(&pass1_dir)?;
    }

    stage(1, "ingest");
    let code = ingest::run(ingest::Args {
        inputs: args.inputs,
        store: store.clone(),
        sensors: args.sensors,
        asterix: args.asterix,
        json: false,
    })?;
    if code != 0 {
        return Ok(code);
    }

    stage(2, "replay");
    let config = super::config::load(args.config.as_deref())?;
    let store_reader = replay::open_store(&store)?;
    let replay_into = |out: &Path, prior: Option<&Path>| -> anyhow::Result<()> {
        let opts = ReplayOptions {
            config: config.clone(),
            range: TimeRange::default(),
            architecture: Architecture::Centralized,
            bias: Some(BiasOptions {
                feedback: !args.no_bias_control,
                time_reference: args.time_reference.clone(),
                prior: prior
                    .map(|p| replay::load_prior(p, &store_reader))
                    .transpose()?,
            }),
        };
        replay::replay_into(&store_reader, &store, out, &opts)?;
        Ok(())
    };
    if args.two_pass {
        replay_into(&pass1_dir, None)?;
        replay_into(&run_dir, Some(&pass1_dir.join("bias.json")))?;
    } else {
        replay_into(&run_dir, args.bias_prior.as_deref())?;
    }

    stage(3, "report");
    report::run(report::Args {
        run: run_dir,
        out: args.out,
        sensors: Some(store),
        apply: args.apply,
    })
}
