//! `radalign audit INPUT... --out DIR`: the nightly job in one command
//! (CONTRACT section 3): ingest into `DIR/store`, replay with bias control
//! into `DIR/run`, report into `DIR`. Only sequencing lives here; each stage
//! is the same code as its own subcommand. ASTERIX inputs take the same
//! options as `ingest` (`--asterix-map`, `--date`, `--asterix-edition`,
//! `--input-format`).

use std::path::{Path, PathBuf};

use anyhow::Context;

use radalign::bias::prior::BiasPrior;
use radalign::pipeline::{Architecture, BiasOptions, ReplayOptions};
use radalign::store::TimeRange;
use radalign::util::ProgressMode;

use super::{ingest, replay, report};

#[derive(clap::Args)]
pub(crate) struct Args {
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
    /// Leave out the comparison replay without bias control over the
    /// night's last minutes (and with it the report's Figure 3-1).
    #[arg(long)]
    pub no_comparison: bool,
    /// Replay twice: first cold into `DIR/run_pass1`, then into `DIR/run`
    /// warm-started from the first pass's bias.json (twice the replay
    /// time; removes the start-up error of the statistics).
    #[arg(long, conflicts_with = "bias_prior")]
    pub two_pass: bool,
    /// Only warnings and errors on stderr: no stage lines, progress or
    /// summaries.
    #[arg(long)]
    pub quiet: bool,
    /// One JSON summary on stdout at the end (exit status, run id, input
    /// counts, tracking, recommendations, warnings); stderr as `--quiet`.
    #[arg(long)]
    pub json: bool,
    /// Write the night's full tracks, associations and residuals tables
    /// into DIR/run (else the run's last 10 minutes, what the report reads).
    #[arg(long)]
    pub tables: bool,
}

/// `--json`'s summary.
#[derive(serde::Serialize)]
struct AuditSummary {
    status: i32,
    ingest: radalign::ingest::IngestSummary,
    tracking: serde_json::Value,
    report: report::ReportSummary,
}

/// The lock an audit holds on its `--out` folder for its whole run.
const AUDIT_LOCK: &str = ".radalign-audit.lock";

/// A work folder and what tells whether radalign wrote all of it.
struct WorkDir<'a> {
    path: &'a Path,
    foreign: fn(&Path) -> std::io::Result<Option<PathBuf>>,
}

/// The work folders are radalign's own: a fresh audit starts them anew so
/// that the report speaks of exactly the inputs given now. A folder that
/// holds anything radalign did not write (a user's file, a symbolic link)
/// is refused, never cleared.
fn fresh_dir(w: &WorkDir) -> anyhow::Result<()> {
    let md = match std::fs::symlink_metadata(w.path) {
        Ok(md) => md,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(e).with_context(|| format!("cannot inspect {}", w.path.display())),
    };
    if !md.is_dir() {
        anyhow::bail!(
            "work folder {} is not a folder radalign made; move it away or choose another --out",
            w.path.display()
        );
    }
    let foreign = (w.foreign)(w.path)
        .with_context(|| format!("cannot inspect work folder {}", w.path.display()))?;
    if let Some(f) = foreign {
        anyhow::bail!(
            "work folder {} holds {}, which radalign did not write: nothing cleared; move it away or choose another --out",
            w.path.display(),
            f.display()
        );
    }
    std::fs::remove_dir_all(w.path)
        .with_context(|| format!("cannot clear work folder {}", w.path.display()))
}

/// An input or the bias prior inside a work folder would be cleared
/// before it is read.
fn refuse_inside(file: &Path, what: &str, dirs: &[&WorkDir]) -> anyhow::Result<()> {
    let Ok(f) = file.canonicalize() else {
        return Ok(());
    };
    for w in dirs {
        if let Ok(d) = w.path.canonicalize() {
            if f.starts_with(&d) {
                anyhow::bail!(
                    "{what} {} lies inside the work folder {}, which the audit clears: move it or choose another --out",
                    file.display(),
                    w.path.display()
                );
            }
        }
    }
    Ok(())
}

/// A stage line on stderr with its UTC start time, also in a cron log.
fn stage(quiet: bool, n: usize, name: &str) {
    if quiet {
        return;
    }
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0);
    eprintln!(
        "audit: [{n}/3] {name} ({})",
        radalign::util::format_utc_ns(now)
    );
}

pub(crate) fn run(args: Args) -> anyhow::Result<i32> {
    let quiet = args.quiet || args.json;
    let progress = if quiet {
        ProgressMode::Off
    } else {
        ProgressMode::Auto
    };
    // Refused before any work: a bad configuration found after the ingest
    // would have cost the night's ingest, and last night's report.
    let config = super::config::load(args.config.as_deref())?;
    // Whether the sensor exists is known only once the recordings are
    // ingested (they describe their sensors); its spelling is known now.
    if let Some(r) = &args.time_reference {
        radalign::model::validate_sensor_id(r)
            .map_err(|e| anyhow::anyhow!("--time-reference {r:?}: {e}"))?;
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let _lock = lock_out(&args.out)?;
    let layout = Layout::of(&args.out);
    let comparison = !(args.no_comparison || args.no_bias_control);
    let prior_bytes = prepare_out(&args, &layout, comparison)?;

    stage(quiet, 1, "ingest");
    let (ingest_code, ingested) = ingest_night(&args, &layout.store, quiet)?;
    if ingest_code != 0 && ingest_code != ingest::PARTIAL {
        return Ok(ingest_code);
    }

    stage(quiet, 2, "replay");
    let store_reader = replay::open_store(&layout.store)?;
    let night = Night {
        store_reader: &store_reader,
        store: &layout.store,
        config: &config,
        progress,
        quiet,
        feedback: !args.no_bias_control,
        time_reference: args.time_reference.clone(),
        tables: replay::tables(args.tables),
    };
    let prior = match (&args.bias_prior, &prior_bytes) {
        (Some(p), Some(bytes)) => Some((p.as_path(), bytes.as_slice())),
        _ => None,
    };
    let pass1 = args.two_pass.then_some(layout.pass1.as_path());
    replay_night(&night, &layout.run, pass1, prior)?;
    if comparison {
        replay_comparison(
            &store_reader,
            &layout.store,
            &layout.run,
            &layout.nobias,
            &config,
            quiet,
        )?;
    }

    stage(quiet, 3, "report");
    let summary = report_night(&args, &layout, comparison, quiet)?;
    // A report of what could be used, but not of everything given.
    let status = ingest_code;
    if args.json {
        print_summary(status, ingested, &layout.run, summary)?;
    }
    Ok(status)
}

/// The audit's work folders inside `--out`.
struct Layout {
    store: PathBuf,
    run: PathBuf,
    pass1: PathBuf,
    nobias: PathBuf,
}

impl Layout {
    fn of(out: &Path) -> Self {
        Layout {
            store: out.join("store"),
            run: out.join("run"),
            pass1: out.join("run_pass1"),
            nobias: out.join("run_nobias"),
        }
    }

    /// Store, run, first-pass run and comparison run, in that order.
    fn work_dirs(&self) -> [WorkDir<'_>; 4] {
        let run = |path| WorkDir {
            path,
            foreign: radalign::pipeline::foreign_run_entry,
        };
        [
            WorkDir {
                path: &self.store,
                foreign: radalign::store::layout::foreign_entry,
            },
            run(&self.run),
            run(&self.pass1),
            run(&self.nobias),
        ]
    }
}

/// Checks the inputs against the work folders, reads the bias prior, then
/// withdraws last night's report and clears the work folders this audit
/// writes. Returns the prior's bytes.
fn prepare_out(args: &Args, layout: &Layout, comparison: bool) -> anyhow::Result<Option<Vec<u8>>> {
    let work = layout.work_dirs();
    let work_refs: Vec<&WorkDir> = work.iter().collect();
    for input in &args.inputs {
        refuse_inside(input, "input", &work_refs)?;
    }
    if let Some(s) = &args.sensors {
        refuse_inside(s, "sensors file", &work_refs)?;
    }
    // Last night's bias.json may lie in the run folder about to be
    // cleared: it is read now and parsed once the store names the sensors.
    let prior_bytes = match &args.bias_prior {
        Some(p) => Some(
            std::fs::read(p)
                .with_context(|| format!("cannot read the bias prior {}", p.display()))?,
        ),
        None => None,
    };
    // Last night's report files go before anything else is cleared: a
    // failed audit leaves nothing that looks current.
    radalign::report::withdraw_outputs(&args.out)?;
    fresh_dir(&work[0])?;
    fresh_dir(&work[1])?;
    if args.two_pass {
        fresh_dir(&work[2])?;
    }
    if comparison {
        fresh_dir(&work[3])?;
    }
    Ok(prior_bytes)
}

/// Stage 1: the recordings into the store, with its summary line.
fn ingest_night(
    args: &Args,
    store: &Path,
    quiet: bool,
) -> anyhow::Result<(i32, radalign::ingest::IngestSummary)> {
    let (code, ingested) = ingest::run_summary(
        ingest::Args {
            inputs: args.inputs.clone(),
            store: store.to_path_buf(),
            sensors: args.sensors.clone(),
            asterix: args.asterix.clone(),
            json: false,
        },
        if quiet {
            ingest::Output::Quiet
        } else {
            ingest::Output::Normal
        },
    )?;
    if !quiet {
        super::out(&format!("{}\n", ingested.line()))?;
    }
    Ok((code, ingested))
}

/// Stage 3: the report of the night's run, with its summary line.
fn report_night(
    args: &Args,
    layout: &Layout,
    comparison: bool,
    quiet: bool,
) -> anyhow::Result<report::ReportSummary> {
    let summary = report::run_summary(report::Args {
        run: layout.run.clone(),
        out: args.out.clone(),
        sensors: Some(layout.store.clone()),
        comparison_run: comparison.then(|| layout.nobias.clone()),
        apply: args.apply.clone(),
        quiet,
        json: false,
    })?;
    if !quiet {
        eprintln!(
            "radalign report: {} sensors, {} with corrections to apply ({} parameters); wrote {}",
            summary.sensors,
            summary.sensors_to_correct,
            summary.parameters_to_apply,
            args.out.display()
        );
    }
    Ok(summary)
}

/// One audit at a time per --out folder.
fn lock_out(out: &Path) -> anyhow::Result<radalign::util::PidLock> {
    radalign::util::PidLock::acquire(&out.join(AUDIT_LOCK)).map_err(|e| match e {
        radalign::util::LockError::Held { path, pid } => anyhow::anyhow!(
            "{}: another audit (pid {pid}) is writing into this --out folder",
            path.display()
        ),
        radalign::util::LockError::Io { path, source } => {
            anyhow::Error::new(source).context(format!("cannot lock {}", path.display()))
        }
    })
}

/// What every replay of the night shares.
struct Night<'a> {
    store_reader: &'a radalign::store::StoreReader,
    store: &'a Path,
    config: &'a radalign::pipeline::ReplayConfig,
    progress: ProgressMode,
    quiet: bool,
    feedback: bool,
    time_reference: Option<String>,
    tables: radalign::pipeline::Tables,
}

/// The night's replay with bias control into `run_dir`: warm-started from
/// --bias-prior, or from a cold first pass into `pass1_dir` (--two-pass).
fn replay_night(
    night: &Night<'_>,
    run_dir: &Path,
    pass1_dir: Option<&Path>,
    prior: Option<(&Path, &[u8])>,
) -> anyhow::Result<()> {
    let replay_into = |out: &Path, prior: Option<BiasPrior>| -> anyhow::Result<()> {
        let opts = ReplayOptions {
            config: night.config.clone(),
            range: TimeRange::default(),
            architecture: Architecture::Centralized,
            bias: Some(BiasOptions {
                feedback: night.feedback,
                time_reference: night.time_reference.clone(),
                prior,
            }),
            tables: night.tables,
            threads: radalign::pipeline::DEFAULT_THREADS,
            progress: night.progress,
        };
        replay::replay_into(night.store_reader, night.store, out, &opts, night.quiet)?;
        Ok(())
    };
    if let Some(pass1_dir) = pass1_dir {
        replay_into(pass1_dir, None)?;
        let first = replay::load_prior(
            &pass1_dir.join(radalign::run_folder::BIAS_FILE),
            night.store_reader,
        )?;
        replay_into(run_dir, Some(first))?;
    } else {
        let prior = match prior {
            Some((p, bytes)) => Some(replay::parse_prior(p, bytes, night.store_reader)?),
            None => None,
        };
        replay_into(run_dir, prior)?;
    }
    Ok(())
}

/// `--json`: one summary of the whole audit on stdout.
fn print_summary(
    status: i32,
    ingested: radalign::ingest::IngestSummary,
    run_dir: &Path,
    report: report::ReportSummary,
) -> anyhow::Result<()> {
    let run = radalign::run_folder::read_run_json(run_dir)?;
    let s = AuditSummary {
        status,
        ingest: ingested,
        tracking: serde_json::to_value(&run.tracking)?,
        report,
    };
    super::out(&format!("{}\n", serde_json::to_string_pretty(&s)?))?;
    Ok(())
}

/// The night's last minutes replayed without bias control into `out`:
/// the left half of the report's Figure 3-1 (`report --comparison-run`).
fn replay_comparison(
    store_reader: &radalign::store::StoreReader,
    store: &Path,
    run_dir: &Path,
    out: &Path,
    config: &radalign::pipeline::ReplayConfig,
    quiet: bool,
) -> anyhow::Result<()> {
    let run = radalign::run_folder::read_run_json(run_dir)?;
    let Some([t0, t1]) = run.time_range_ns else {
        return Ok(());
    };
    let window_ns = (radalign::report::picture::COMPARISON_WINDOW_S * 1e9) as i64;
    let opts = ReplayOptions {
        config: config.clone(),
        range: TimeRange {
            from_ns: Some(t0.max(t1 - window_ns)),
            to_ns: Some(t1),
        },
        architecture: Architecture::Centralized,
        bias: None,
        // A window of `TAIL_TABLES_S`: its tail is all of it.
        tables: radalign::pipeline::Tables::Tail,
        threads: radalign::pipeline::DEFAULT_THREADS,
        progress: if quiet {
            ProgressMode::Off
        } else {
            ProgressMode::Auto
        },
    };
    replay::replay_into(store_reader, store, out, &opts, quiet)?;
    Ok(())
}
