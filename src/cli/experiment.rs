//! `radalign experiment --scenario FILE --out DIR`: simulates the scenario
//! with its biases and with every bias zeroed (same traffic and seed),
//! ingests both, replays each with the centralized tracker without and with
//! bias control and with the track-fusion baseline, evaluates every run
//! against the truth, compares the bias estimates with the truth and with
//! the Cramer-Rao bound (both the online control's and the whole-night
//! registration's), and writes DIR/experiment.json and
//! DIR/experiment.md. Library calls only; the work lives in `sim`,
//! `ingest`, `track`, `bias`, `registration`, `fusion` and `eval`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use radalign::eval::crlb::{scenario_bounds, CrlbConfig, Detection, SensorBound};
use radalign::eval::load::TruthSample;
use radalign::eval::{evaluate_files, EvalConfig, EvalReport};
use radalign::ingest::{ingest, IngestOptions};
use radalign::model::Sensor;
use radalign::pipeline::{run_replay, Architecture, BiasOptions, ReplayOptions};
use radalign::registration::RegistrationJson;
use radalign::sim::radar::{gaussian_radius, in_coverage};
use radalign::sim::scenario::SensorSpec;
use radalign::sim::{self, Scenario};
use radalign::store::{StoreReader, TimeRange};

use super::config::ReplayConfig;
use serde::Serialize;

#[derive(clap::Args)]
pub(crate) struct Args {
    /// Scenario file (the simulator's format).
    #[arg(long)]
    pub scenario: PathBuf,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Simulate this long instead of the scenario's duration (s).
    #[arg(long)]
    pub duration_s: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Arch {
    CentralNoControl,
    CentralControl,
    TrackFusion,
}

impl Arch {
    fn name(self) -> &'static str {
        match self {
            Arch::CentralNoControl => "centralized",
            Arch::CentralControl => "centralized_bias_control",
            Arch::TrackFusion => "track_fusion",
        }
    }
}

/// One bias parameter's comparison over the sensors that have an estimate.
#[derive(Debug, Clone, Serialize)]
struct ParamError {
    /// RMS over sensors of (estimate - truth).
    rms_error: Option<f64>,
    /// RMS over the same sensors of the Cramer-Rao sigma.
    rms_crlb: Option<f64>,
    /// rms_error / rms_crlb: 1 is the limit; the estimator's efficiency.
    ratio: Option<f64>,
    sensors: usize,
}

#[derive(Debug, Clone, Serialize)]
struct SensorBiasRow {
    id: String,
    truth: [f64; 4],
    estimate: [Option<f64>; 4],
    error: [Option<f64>; 4],
    crlb_sigma: [Option<f64>; 4],
}

#[derive(Debug, Clone, Serialize)]
struct BiasComparison {
    /// Order of the arrays: range offset (m), range gain (ppm), azimuth
    /// bias (deg), time offset (ms, zero-sum within the estimator's group).
    params: [&'static str; 4],
    range_offset_m: ParamError,
    range_gain_ppm: ParamError,
    azimuth_bias_deg: ParamError,
    time_offset_ms: ParamError,
    sensors: Vec<SensorBiasRow>,
}

#[derive(Debug, Clone, Serialize)]
struct VariantResult {
    variant: String,
    architecture: &'static str,
    biases: bool,
    reference: bool,
    run_dir: String,
    metrics: EvalReport,
    bias: Option<BiasComparison>,
    /// The whole-night registration's estimates of the same run.
    registration: Option<BiasComparison>,
}

#[derive(Debug, Clone, Serialize)]
struct Experiment {
    format: &'static str,
    scenario: String,
    seed: u64,
    duration_s: f64,
    sensors: usize,
    crlb: Vec<SensorBound>,
    variants: Vec<VariantResult>,
}

fn zero_biases(s: &Scenario) -> Scenario {
    let mut z = s.clone();
    for sp in &mut z.sensors {
        sp.range_offset_m = 0.0;
        sp.range_gain_ppm = 0.0;
        sp.azimuth_bias_deg = 0.0;
        sp.time_offset_ms = 0.0;
        sp.bias_steps.clear();
    }
    z
}

fn mkdir(p: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(p).with_context(|| format!("creating {}", p.display()))
}

fn rms(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt())
}

/// One estimator's estimates of a sensor: range offset, gain, azimuth
/// bias, time offset (contract units) and the clock group.
struct EstimateRow {
    id: String,
    values: [Option<f64>; 4],
    group: String,
}

fn online_rows(b: &radalign::bias::BiasJson) -> Vec<EstimateRow> {
    b.sensors
        .iter()
        .map(|e| EstimateRow {
            id: e.id.clone(),
            values: [
                e.values.range_offset_m,
                e.values.range_gain_ppm,
                e.values.azimuth_bias_deg,
                e.values.time_offset_ms,
            ],
            group: e.group.clone().unwrap_or_default(),
        })
        .collect()
}

fn registration_rows(r: &RegistrationJson) -> Vec<EstimateRow> {
    r.sensors
        .iter()
        .map(|e| EstimateRow {
            id: e.id.clone(),
            values: [
                e.values.range_offset_m,
                e.values.range_gain_ppm,
                e.values.azimuth_bias_deg,
                e.values.time_offset_ms,
            ],
            group: e.group.clone().unwrap_or_default(),
        })
        .collect()
}

fn compare_biases(
    scenario: &Scenario,
    sensors: &[Sensor],
    est: &[EstimateRow],
    crlb: &[SensorBound],
) -> BiasComparison {
    let spec = |id: &str| scenario.sensors.iter().find(|s| s.id == id);
    // Truth clocks made zero-sum within each estimator group, the gauge in
    // which the estimates are reported.
    let mut group_mean = std::collections::BTreeMap::<String, (f64, usize)>::new();
    for e in est {
        if let (Some(_), Some(sp)) = (e.values[3], spec(&e.id)) {
            let g = group_mean.entry(e.group.clone()).or_insert((0.0, 0));
            g.0 += sp.time_offset_ms;
            g.1 += 1;
        }
    }
    let mut rows = Vec::new();
    let mut errs: [Vec<f64>; 4] = Default::default();
    let mut bnds: [Vec<f64>; 4] = Default::default();
    for s in sensors {
        let Some(e) = est.iter().find(|e| e.id == s.id) else {
            continue;
        };
        let sp = spec(&s.id);
        let t_clock = sp.map_or(0.0, |sp| {
            let (sum, n) = group_mean.get(&e.group).copied().unwrap_or((0.0, 0));
            sp.time_offset_ms - if n > 0 { sum / n as f64 } else { 0.0 }
        });
        let truth = [
            sp.map_or(0.0, |p| p.range_offset_m),
            sp.map_or(0.0, |p| p.range_gain_ppm),
            sp.map_or(0.0, |p| p.azimuth_bias_deg),
            t_clock,
        ];
        let estimate = e.values;
        let b = crlb.iter().find(|b| b.id == s.id);
        let crlb_sigma = [
            b.and_then(|b| b.range_offset_sigma_m),
            b.and_then(|b| b.range_gain_sigma_ppm),
            b.and_then(|b| b.azimuth_bias_sigma_deg),
            b.and_then(|b| b.time_offset_sigma_ms),
        ];
        let mut error = [None; 4];
        for q in 0..4 {
            error[q] = estimate[q].map(|x| x - truth[q]);
            if let (Some(er), Some(sg)) = (error[q], crlb_sigma[q]) {
                errs[q].push(er);
                bnds[q].push(sg);
            }
        }
        rows.push(SensorBiasRow {
            id: s.id.clone(),
            truth,
            estimate,
            error,
            crlb_sigma,
        });
    }
    let pe = |q: usize| {
        let (a, b) = (rms(&errs[q]), rms(&bnds[q]));
        ParamError {
            rms_error: a,
            rms_crlb: b,
            ratio: a.zip(b).and_then(|(a, b)| (b > 0.0).then(|| a / b)),
            sensors: errs[q].len(),
        }
    };
    BiasComparison {
        params: [
            "range_offset_m",
            "range_gain_ppm",
            "azimuth_bias_deg",
            "time_offset_ms",
        ],
        range_offset_m: pe(0),
        range_gain_ppm: pe(1),
        azimuth_bias_deg: pe(2),
        time_offset_ms: pe(3),
        sensors: rows,
    }
}

/// Replays `store` with one variant into `run_dir` (the same pipeline as
/// `radalign replay`); returns the bias estimates when bias control ran.
fn run_variant(
    store: &StoreReader,
    config: &ReplayConfig,
    arch: Arch,
    run_dir: &Path,
) -> anyhow::Result<Option<(radalign::bias::BiasJson, RegistrationJson)>> {
    let opts = ReplayOptions {
        config: config.clone(),
        range: TimeRange::default(),
        architecture: match arch {
            Arch::TrackFusion => Architecture::TrackFusion,
            _ => Architecture::Centralized,
        },
        bias: (arch == Arch::CentralControl).then(|| BiasOptions {
            feedback: true,
            ..BiasOptions::default()
        }),
        // The evaluation reads every track update.
        tables: radalign::pipeline::Tables::Full,
        threads: radalign::pipeline::DEFAULT_THREADS,
        progress: radalign::util::ProgressMode::Off,
    };
    let outcome = run_replay(store, run_dir, &opts)?;
    Ok(outcome.bias.zip(outcome.registration))
}

fn fmt(x: Option<f64>, prec: usize) -> String {
    x.map_or("n/a".into(), |v| format!("{v:.prec$}"))
}

fn markdown(e: &Experiment) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "# Experiment: {} (seed {}, {:.0} s, {} sensors)\n\n",
        e.scenario, e.seed, e.duration_s, e.sensors
    ));
    s.push_str("| variant | biases | pos RMSE m | vel RMSE m/s | maneuver latency s (median) | held by one track | false tracks | GOSPA m | time to confirm s (median) | geometric height RMSE m | group size right (groups / single) | split latency s (median) |\n");
    s.push_str(
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n",
    );
    for v in &e.variants {
        let m = &v.metrics;
        s.push_str(&format!(
            "| {}{} | {} | {} | {} | {} | {:.3} | {} | {:.1} | {} | {} | {} / {} | {} |\n",
            v.architecture,
            if v.reference { " (reference)" } else { "" },
            if v.biases { "yes" } else { "no" },
            fmt(m.position_rmse_m, 1),
            fmt(m.velocity_rmse_mps, 2),
            fmt(m.maneuvers.median_latency_s, 1),
            m.continuity.held_by_one_fraction,
            m.false_tracks,
            m.gospa.mean_m,
            fmt(m.initiation.median_time_to_confirm_s, 1),
            fmt(m.height.get("geometric").map(|h| h.rmse_m), 0),
            fmt(m.groups.group_right_fraction, 3),
            fmt(m.groups.single_right_fraction, 3),
            fmt(m.groups.median_split_latency_s, 0),
        ));
    }
    let tables = e.variants.iter().flat_map(|v| {
        [
            v.bias.as_ref().map(|b| (v, "online bias control", b)),
            v.registration
                .as_ref()
                .map(|b| (v, "whole-night registration", b)),
        ]
        .into_iter()
        .flatten()
    });
    for (v, estimator, b) in tables {
        s.push_str(&format!(
            "\n## Bias estimates: {}, {estimator} ({} biases)\n\n",
            v.architecture,
            if v.biases { "with" } else { "without" }
        ));
        s.push_str("| parameter | RMS error | RMS CRLB sigma | error / CRLB | sensors |\n");
        s.push_str("| --- | ---: | ---: | ---: | ---: |\n");
        for (name, p, prec) in [
            ("range offset (m)", &b.range_offset_m, 1),
            ("range gain (ppm)", &b.range_gain_ppm, 1),
            ("azimuth bias (deg)", &b.azimuth_bias_deg, 4),
            ("time offset (ms, zero-sum)", &b.time_offset_ms, 1),
        ] {
            s.push_str(&format!(
                "| {name} | {} | {} | {} | {} |\n",
                fmt(p.rms_error, prec),
                fmt(p.rms_crlb, prec),
                fmt(p.ratio, 2),
                p.sensors
            ));
        }
    }
    s
}

pub(crate) fn run(args: Args) -> anyhow::Result<i32> {
    let text = std::fs::read_to_string(&args.scenario)
        .with_context(|| format!("reading scenario {}", args.scenario.display()))?;
    let scenario = Scenario::from_json(&text)
        .with_context(|| format!("scenario {}", args.scenario.display()))?;
    mkdir(&args.out)?;
    let config = ReplayConfig::default();
    let mut variants = Vec::new();
    let mut crlb_out = Vec::new();
    let mut n_sensors = 0;
    for (label, biased, sc) in [
        ("bias_free", false, zero_biases(&scenario)),
        ("biased", true, scenario.clone()),
    ] {
        let base = args.out.join(label);
        let sim_dir = base.join("sim");
        mkdir(&sim_dir)?;
        let ss = sim::simulate(&sc, &sim_dir, args.duration_s)
            .with_context(|| format!("simulating {label}"))?;
        eprintln!("experiment: {label}: simulated {} plots", ss.plots);
        let store_dir = base.join("store");
        if store_dir.exists() {
            std::fs::remove_dir_all(&store_dir)
                .with_context(|| format!("clearing {}", store_dir.display()))?;
        }
        ingest(
            &[sim_dir.join(sim::RECORDING_FILE)],
            &store_dir,
            &IngestOptions::default(),
        )
        .with_context(|| format!("ingesting {label}"))?;
        let store = StoreReader::open(&store_dir)?;
        let sensors = store.sensors().to_vec();
        n_sensors = sensors.len();
        let truth_path = sim_dir.join(sim::TRUTH_TRACKS_FILE);
        let geometry = radalign::track::tracker::Geometry::new(&sensors, &config.tracker);
        let centre = radalign::track::tracker::plane_centre(&sensors);
        let truth = radalign::eval::load::load_truth(&truth_path)?;
        let specs: Vec<&SensorSpec> = sensors
            .iter()
            .map(|s| {
                sc.sensors
                    .iter()
                    .find(|spec| spec.id == s.id)
                    .with_context(|| format!("sensor {} of the store is not in the scenario", s.id))
            })
            .collect::<anyhow::Result<_>>()?;
        let detect =
            |i: usize, t: &TruthSample, slant_m: f64| scenario_detection(specs[i], t, slant_m);
        let crlb = scenario_bounds(
            &truth,
            &sensors,
            &geometry.plane,
            &CrlbConfig::default(),
            &detect,
        );
        let eval_cfg = EvalConfig {
            plane_centre_deg: Some(centre),
            formation_splits: radalign::eval::load::load_formation_splits(
                &sim_dir.join(sim::TRUTH_FILE),
            )?,
            ..EvalConfig::default()
        };
        for arch in [
            Arch::CentralNoControl,
            Arch::CentralControl,
            Arch::TrackFusion,
        ] {
            let run_dir = base.join(arch.name());
            let est = run_variant(&store, &config, arch, &run_dir)
                .with_context(|| format!("{label}/{}", arch.name()))?;
            let metrics = evaluate_files(&run_dir.join("tracks.parquet"), &truth_path, &eval_cfg)?;
            let text = serde_json::to_string_pretty(&metrics)? + "\n";
            radalign::util::write_atomic(&run_dir.join("eval.json"), text.as_bytes())?;
            eprintln!("experiment: {label}/{} done", arch.name());
            variants.push(VariantResult {
                variant: format!("{label}/{}", arch.name()),
                architecture: arch.name(),
                biases: biased,
                reference: !biased && arch == Arch::CentralNoControl,
                run_dir: format!("{label}/{}", arch.name()),
                metrics,
                bias: est
                    .as_ref()
                    .map(|(e, _)| compare_biases(&sc, &sensors, &online_rows(e), &crlb)),
                registration: est
                    .as_ref()
                    .map(|(_, r)| compare_biases(&sc, &sensors, &registration_rows(r), &crlb)),
            });
        }
        // The geometry and noise are the same with and without biases; the
        // biased run's bound is the one the estimates are judged against.
        crlb_out = crlb;
    }
    let exp = Experiment {
        format: "radalign.experiment/1",
        scenario: scenario.name.clone().unwrap_or_else(|| {
            args.scenario
                .file_stem()
                .map_or("scenario".into(), |s| s.to_string_lossy().into_owned())
        }),
        seed: scenario.seed,
        duration_s: args.duration_s.unwrap_or(scenario.duration_s),
        sensors: n_sensors,
        crlb: crlb_out,
        variants,
    };
    let json = serde_json::to_string_pretty(&exp)? + "\n";
    radalign::util::write_atomic(&args.out.join("experiment.json"), json.as_bytes())?;
    let md = markdown(&exp);
    radalign::util::write_atomic(&args.out.join("experiment.md"), md.as_bytes())?;
    super::out(&md)?;
    Ok(0)
}

/// The simulator's own detection model for the bound: its coverage (range
/// limits, radio horizon and lowest elevation on the 4/3 Earth), which
/// targets a sensor can see at all and its detection probabilities, so the
/// bound counts the plots the scenario can produce and no others.
fn scenario_detection(spec: &SensorSpec, t: &TruthSample, slant_m: f64) -> Detection {
    use radalign::model::SensorKind;
    let covered = in_coverage(
        slant_m,
        spec.alt_m,
        t.alt_m,
        gaussian_radius(spec.lat_deg),
        spec.min_range_m,
        spec.max_range_m,
        spec.min_elevation_deg,
    );
    // A target without transponder has no Mode C for any sensor; only a
    // 3-D radar's elevation measures its height.
    let height_unknown = !t.transponder && spec.dimension < 3;
    let (expected, mode_c) = match (spec.kind, t.transponder) {
        _ if !covered => (0.0, false),
        (SensorKind::Psr, _) => (spec.pd, false),
        (SensorKind::Ssr | SensorKind::Mssr, true) => (spec.pd, true),
        (SensorKind::Ssr | SensorKind::Mssr, false) => (0.0, false),
        // A combined head's plot: either channel detects; it is counted with
        // Mode C (the secondary channel's probability is the larger one).
        (SensorKind::Cmb, true) => (1.0 - (1.0 - spec.pd) * (1.0 - spec.pd_primary), true),
        (SensorKind::Cmb, false) => (spec.pd_primary, false),
    };
    Detection {
        expected,
        mode_c,
        height_unknown,
    }
}
