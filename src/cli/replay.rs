//! `radalign replay --store DIR --out RUN [--config FILE] [--from T] [--to T]
//! [--bias-prior BIAS.json]`:
//! replays a store through the tracker into a run folder (tracks,
//! associations, residuals Parquet, then run.json). Argument handling and
//! wiring only; the work is `radalign::track`.

use std::path::PathBuf;

use anyhow::Context;
use radalign::bias::pipelined::Pipelined;
use radalign::bias::BiasControl;
use radalign::model::NoFeedback;
use radalign::registration::{self, Collector, WithRegistration};
use radalign::store::prefetch::Prefetched;
use radalign::store::{StoreReader, TimeRange};
use radalign::track::{replay, write_run_json, ParquetSink, RunInfo};

pub use super::config::ReplayConfig;

#[derive(clap::Args)]
pub struct Args {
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
}

/// A time argument: integer ns since the epoch, or UTC
/// `YYYY-MM-DDTHH:MM:SS[.f]Z`.
pub fn parse_time(s: &str) -> Result<i64, String> {
    if let Ok(ns) = s.parse::<i64>() {
        return Ok(ns);
    }
    radalign::util::parse_utc_ns(s)
        .ok_or_else(|| format!("{s:?} is neither ns since the epoch nor YYYY-MM-DDTHH:MM:SS[.f]Z"))
}

pub fn run(args: Args) -> anyhow::Result<i32> {
    let config = ReplayConfig::load(args.config.as_deref())?;
    let store = StoreReader::open(&args.store)
        .with_context(|| format!("opening store {}", args.store.display()))?;
    let sensors = store.sensors().to_vec();
    // Checked before anything is written: a bad prior leaves no run folder.
    if args.bias_prior.is_some() && args.architecture == "track-fusion" {
        anyhow::bail!(
            "--bias-prior needs the centralized architecture (track fusion has no bias control)"
        );
    }
    let prior = match &args.bias_prior {
        Some(path) if !args.no_bias => {
            let ids: Vec<String> = sensors.iter().map(|s| s.id.clone()).collect();
            let prior = radalign::bias::prior::load(path, &ids)?;
            for w in &prior.warnings {
                eprintln!("warning: {w}");
            }
            Some(prior)
        }
        _ => None,
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating run folder {}", args.out.display()))?;
    let plots = store
        .plots(TimeRange {
            from_ns: args.from,
            to_ns: args.to,
        })
        .with_context(|| format!("reading plots of {}", args.store.display()))?;
    let ids = sensors.iter().map(|s| s.id.clone()).collect();
    let mut sink = ParquetSink::create(&args.out, ids, config.tracker.row_group_rows)
        .with_context(|| format!("run folder {}", args.out.display()))?;
    if args.architecture == "track-fusion" {
        let range = TimeRange {
            from_ns: args.from,
            to_ns: args.to,
        };
        drop(plots);
        let fs = radalign::fusion::fuse(
            |_| {
                store
                    .plots(range)
                    .map_err(|e| radalign::track::TrackError::Input(Box::new(e)))
            },
            &sensors,
            &config.tracker,
            &radalign::fusion::FusionConfig::default(),
            &mut sink,
        )
        .with_context(|| format!("track fusion of {}", args.store.display()))?;
        let summary = radalign::fusion::combined_summary(&fs);
        let info = RunInfo {
            store_manifest_sha256: store.manifest_sha256(),
            config: serde_json::json!({"tracker": config.tracker, "architecture": "track-fusion"}),
            bias_control: false,
            input: serde_json::to_value(store.input_counts())?,
        };
        write_run_json(&args.out, &info, &sensors, &summary)
            .with_context(|| format!("writing run.json in {}", args.out.display()))?;
        eprintln!(
            "replay (track fusion): {} source updates, {} system tracks",
            fs.source_updates, fs.system_tracks
        );
        return Ok(0);
    }
    let bias = if args.no_bias {
        None
    } else {
        let control = BiasControl::new(
            &sensors,
            config.bias.clone(),
            !args.no_feedback,
            args.time_reference.clone(),
        )
        .context("bias control")?;
        let control = match &prior {
            Some(p) => control.with_prior(p).context("bias control")?,
            None => control,
        };
        // The whole-night registration sees the same observations beside
        // the control (on its thread when it is pipelined).
        let collector = Collector::new(&sensors, config.registration.clone());
        Some(WithRegistration::new(control, collector))
    };
    // The bias control runs on its own thread (same results, see
    // `bias::pipelined`) unless it applies track-specific corrections.
    let track_corrections = config.bias.track_correction_gain > 0.0 && !args.no_feedback;
    // The store is decoded on a thread of its own (same stream, see
    // `store::prefetch`).
    let plots = Prefetched::new(plots);
    let (summary, bias) = match bias {
        None => (
            replay(plots, &sensors, &config.tracker, &mut NoFeedback, &mut sink),
            None,
        ),
        Some(b) => match Pipelined::new(b, sensors.len(), track_corrections) {
            Ok(mut p) => {
                let s = replay(plots, &sensors, &config.tracker, &mut p, &mut sink);
                (s, Some(p.into_inner()))
            }
            Err(mut b) => {
                let s = replay(plots, &sensors, &config.tracker, &mut b, &mut sink);
                (s, Some(b))
            }
        },
    };
    let summary = summary.with_context(|| format!("replaying {}", args.store.display()))?;
    let reg_path = args.out.join(registration::REGISTRATION_FILE);
    // A registration.json of an earlier run in this folder must not survive
    // a run that writes none.
    match std::fs::remove_file(&reg_path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e).with_context(|| format!("removing {}", reg_path.display())),
    }
    if let Some(WithRegistration { inner, collector }) = bias {
        let result = inner.finish();
        result
            .write_run_files(&args.out)
            .with_context(|| format!("writing bias files in {}", args.out.display()))?;
        if config.registration.enabled {
            let ids: Vec<String> = sensors.iter().map(|s| s.id.clone()).collect();
            let reference = args
                .time_reference
                .as_ref()
                .and_then(|r| ids.iter().position(|i| i == r))
                .map(|i| i as radalign::model::SensorIdx);
            let reg = registration::estimate(
                collector,
                &result.json.groups,
                &ids,
                reference,
                &config.registration,
            );
            reg.write(&args.out)
                .with_context(|| format!("writing registration in {}", args.out.display()))?;
        }
    }
    let mut config_json = serde_json::to_value(&config)?;
    if args.no_bias {
        config_json["bias"] = serde_json::Value::Null;
    } else {
        config_json["bias_feedback"] = serde_json::Value::Bool(!args.no_feedback);
        config_json["time_reference"] = serde_json::to_value(&args.time_reference)?;
        // Only with the option, so that runs without it keep their bytes.
        if let Some(p) = &prior {
            config_json["bias_prior"] =
                serde_json::json!({"file": p.file_name, "sha256": p.sha256});
        }
    }
    let info = RunInfo {
        store_manifest_sha256: store.manifest_sha256(),
        config: config_json,
        bias_control: !args.no_bias,
        input: serde_json::to_value(store.input_counts())?,
    };
    write_run_json(&args.out, &info, &sensors, &summary)
        .with_context(|| format!("writing run.json in {}", args.out.display()))?;
    eprintln!(
        "replay: {} plots, {} tracks ({} confirmed), associated fraction {:.3}",
        summary.counts.plots,
        summary.counts.tracks,
        summary.counts.confirmed_tracks,
        summary.associated_fraction()
    );
    Ok(0)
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
