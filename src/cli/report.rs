//! `radalign report --run RUN --out DIR [--sensors FILE] [apply rule]`:
//! turns a finished run folder into report.json, report.html, report.md,
//! corrections.json and corrections.csv. Argument handling only; the work
//! is `radalign::report`.

use std::path::PathBuf;

use anyhow::Context;
use radalign::report::corrections::ApplyRule;
use radalign::report::{self, ReportOptions};
use radalign::run_folder as run;

/// The rule that decides, per parameter, whether a correction is to be
/// applied (defaults: `radalign::report::corrections::ApplyRule`).
#[derive(clap::Args, Clone)]
pub(crate) struct ApplyArgs {
    /// Hold a sensor whose bias-control weight is below this.
    #[arg(long, default_value_t = ApplyRule::default().min_weight)]
    pub min_weight: f64,
    /// Apply an estimate only beyond this many standard errors.
    #[arg(long, default_value_t = ApplyRule::default().significance_sigmas)]
    pub significance: f64,
    /// Smallest range offset worth entering (m; default one 1/256 NM).
    #[arg(long, default_value_t = ApplyRule::default().min_range_offset_m)]
    pub min_range_offset_m: f64,
    /// Smallest range gain worth entering (ppm).
    #[arg(long, default_value_t = ApplyRule::default().min_range_gain_ppm)]
    pub min_range_gain_ppm: f64,
    /// Smallest azimuth bias worth entering (deg; default one 14-bit ACP).
    #[arg(long, default_value_t = ApplyRule::default().min_azimuth_bias_deg)]
    pub min_azimuth_bias_deg: f64,
    /// Smallest clock offset worth entering (ms; clocks only with a time
    /// reference).
    #[arg(long, default_value_t = ApplyRule::default().min_time_offset_ms)]
    pub min_time_offset_ms: f64,
}

impl ApplyArgs {
    pub(crate) fn rule(&self) -> ApplyRule {
        ApplyRule {
            significance_sigmas: self.significance,
            min_range_offset_m: self.min_range_offset_m,
            min_range_gain_ppm: self.min_range_gain_ppm,
            min_azimuth_bias_deg: self.min_azimuth_bias_deg,
            min_time_offset_ms: self.min_time_offset_ms,
            min_weight: self.min_weight,
        }
    }
}

#[derive(clap::Args)]
pub(crate) struct Args {
    /// The run folder written by `radalign replay`.
    #[arg(long)]
    pub run: PathBuf,
    /// Where the reports go (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Sensor descriptions: a JSON list of radalign.Sensor, or a plot store
    /// folder holding sensors.json. Default: the run folder's own copy.
    #[arg(long)]
    pub sensors: Option<PathBuf>,
    /// A replay of the same store without bias control over the run's
    /// last minutes (`replay --no-bias --from ...`; `audit` writes one to
    /// DIR/run_nobias): the report then shows the tracks and plots of the
    /// busiest area without and with bias control (Konle's Figure 3-1).
    #[arg(long)]
    pub comparison_run: Option<PathBuf>,
    #[command(flatten)]
    pub apply: ApplyArgs,
    /// No summary line on stderr.
    #[arg(long)]
    pub quiet: bool,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// What a report run published, for `--json` (here and in `audit`).
#[derive(Debug, Clone, serde::Serialize)]
pub(crate) struct ReportSummary {
    pub run_id: Option<String>,
    pub sensors: usize,
    /// Sensors with at least one parameter to apply.
    pub sensors_to_correct: usize,
    pub parameters_to_apply: u32,
    pub warnings: Vec<String>,
    pub files: Vec<String>,
}

pub(crate) fn run(args: Args) -> anyhow::Result<i32> {
    let (quiet, json) = (args.quiet, args.json);
    let out = args.out.clone();
    let s = run_summary(args)?;
    if !quiet {
        eprintln!(
            "radalign report: {} sensors, {} with corrections to apply ({} parameters); wrote {}",
            s.sensors,
            s.sensors_to_correct,
            s.parameters_to_apply,
            out.display()
        );
    }
    if json {
        super::out(&format!("{}\n", serde_json::to_string_pretty(&s)?))?;
    }
    Ok(0)
}

/// The report files written, and what they say in numbers.
pub(crate) fn run_summary(args: Args) -> anyhow::Result<ReportSummary> {
    let sensors_path = match args.sensors {
        Some(p) if p.is_dir() => p.join("sensors.json"),
        Some(p) => p,
        None => run::sensors_path_from_run(&args.run)?.with_context(|| {
            format!(
                "{} holds no sensors.json and its run.json records no store path; pass --sensors FILE",
                args.run.display()
            )
        })?,
    };
    let sensors = run::load_sensors(&sensors_path)?;
    let mut data = report::build_report(&args.run, &sensors)?;
    if let Some(without) = &args.comparison_run {
        data = data.with_picture(&args.run, without, &sensors)?;
    }
    let opts = ReportOptions {
        rule: args.apply.rule(),
    };
    report::write_reports(&data, &args.out, &opts)?;
    let corr = report::corrections::corrections(&data.report, &opts.rule);
    Ok(ReportSummary {
        run_id: data.report.run_id.clone(),
        sensors: data.report.sensors.len(),
        sensors_to_correct: corr.sensors.iter().filter(|c| c.recommended).count(),
        parameters_to_apply: corr.sensors.iter().map(|c| c.apply_count).sum(),
        warnings: data.report.warnings.clone(),
        files: report::PUBLISHED_FILES
            .iter()
            .chain(std::iter::once(&report::OUTPUTS_FILE))
            .map(|f| f.to_string())
            .collect(),
    })
}
