//! Scenario simulator with ground truth: turns a scenario file into
//! `recording.mcap` (CONTRACT.md section 1), `truth.json` and
//! `truth_tracks.parquet`. Streams in one-second steps with a bounded
//! reorder buffer, so memory does not grow with the duration. Uses `geo`
//! for all geodesy; must not touch the store, the tracker or the bias
//! estimator.
//!
//! Determinism: every aircraft and every sensor has its own seeded ChaCha
//! stream (derived from the scenario seed and the aircraft id / sensor id),
//! sensors are stepped in parallel but only read shared state, and the
//! output order is a total order on (reception time, sensor, sequence).

pub mod radar;
mod record;
pub mod scenario;
mod traffic;
mod truth;

use std::io;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use radar::{OutMsg, RadarSim, StepCtx};
use record::Recorder;
pub use scenario::Scenario;
use traffic::TrafficSim;
use truth::{TruthCounts, TruthDoc, TruthRow, TruthSensor, TruthWriter};

pub const RECORDING_FILE: &str = "recording.mcap";
pub const TRUTH_FILE: &str = "truth.json";
pub const TRUTH_TRACKS_FILE: &str = "truth_tracks.parquet";

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Scenario(#[from] scenario::ScenarioError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("writing {path}: MCAP: {source}")]
    Mcap {
        path: PathBuf,
        #[source]
        source: mcap::McapError,
    },
    #[error("writing {path}: Parquet: {source}")]
    Parquet {
        path: PathBuf,
        #[source]
        source: parquet::errors::ParquetError,
    },
}

/// What a run produced.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSummary {
    pub duration_s: f64,
    pub plots: u64,
    pub clutter: u64,
    pub messages: u64,
    pub targets: u64,
    pub truth_rows: u64,
    /// Largest number of messages held in the reorder buffer.
    pub max_buffered: usize,
}

/// Runs `scenario` (for `duration_s` instead of its own duration if given)
/// and writes the three output files into `out_dir` (which must exist).
pub fn simulate(
    scenario: &Scenario,
    out_dir: &Path,
    duration_s: Option<f64>,
) -> Result<SimSummary, SimError> {
    scenario.validate()?;
    let dur = duration_s.unwrap_or(scenario.duration_s);
    if !(dur.is_finite() && dur > 0.0 && dur <= 40.0 * 86400.0) {
        return Err(scenario::ScenarioError::Invalid {
            field: "duration_s".into(),
            reason: format!("{dur} must be in (0, 40 days]"),
        }
        .into());
    }
    let start_ns = scenario.start_time_ns()?;
    let mut specs = scenario.sensors.clone();
    specs.sort_by(|a, b| a.id.cmp(&b.id));
    let mut radars: Vec<RadarSim> = specs
        .iter()
        .enumerate()
        .map(|(i, s)| RadarSim::new(s, i as u16, scenario.seed))
        .collect();
    let mcap_path = out_dir.join(RECORDING_FILE);
    let tracks_path = out_dir.join(TRUTH_TRACKS_FILE);
    let mut failure: Option<SimError> = None;
    let mut result: Option<RunOutput> = None;
    let outer = crate::util::write_atomic_with(&mcap_path, |mw| {
        crate::util::write_atomic_with(&tracks_path, |tw| {
            match run(
                scenario,
                &mut radars,
                start_ns,
                dur,
                mw,
                tw,
                &mcap_path,
                &tracks_path,
            ) {
                Ok(r) => {
                    result = Some(r);
                    Ok(())
                }
                Err(e) => {
                    let msg = e.to_string();
                    failure = Some(e);
                    Err(io::Error::other(msg))
                }
            }
        })
    });
    if let Some(e) = failure {
        return Err(e);
    }
    outer.map_err(|source| SimError::Io {
        path: mcap_path.clone(),
        source,
    })?;
    let RunOutput {
        messages,
        targets,
        truth_rows,
        max_buffered,
        formation_events,
    } = result.expect("run reported success without a result");

    let end_ns = start_ns + (dur * 1e9).round() as i64;
    let mut per_sensor = std::collections::BTreeMap::new();
    let mut sensors = Vec::with_capacity(radars.len());
    for r in &radars {
        let s = &r.spec;
        per_sensor.insert(s.id.clone(), r.counts);
        sensors.push(TruthSensor {
            id: s.id.clone(),
            lat_deg: s.lat_deg,
            lon_deg: s.lon_deg,
            alt_m: s.alt_m,
            kind: s.kind,
            dimension: s.dimension,
            range_offset_m: s.range_offset_m,
            range_gain_ppm: s.range_gain_ppm,
            azimuth_bias_deg: s.azimuth_bias_deg,
            time_offset_ms: s.time_offset_ms,
            latency_ms: s.latency_ms,
            bias_steps: s.bias_steps.clone(),
            bias_schedule: r.biases.clone(),
            scan_period_s: s.scan_period_s,
            antenna_azimuth_at_start_deg: r.theta0.to_degrees(),
            coverage_earth_radius_m: radar::gaussian_radius(s.lat_deg),
            max_range_m: s.max_range_m,
            min_range_m: s.min_range_m,
            min_elevation_deg: s.min_elevation_deg,
            pd: s.pd,
            pd_primary: s.pd_primary,
            clutter_per_scan: s.clutter_per_scan,
            counts: r.counts,
        });
    }
    let plots = radars.iter().map(|r| r.counts.plots).sum();
    let clutter = radars.iter().map(|r| r.counts.clutter).sum();
    let doc = TruthDoc {
        format: truth::TRUTH_FORMAT,
        scenario: scenario.clone(),
        duration_s: dur,
        start_time_ns: start_ns,
        end_time_ns: end_ns,
        sensors,
        counts: TruthCounts {
            plots,
            clutter,
            messages,
            targets,
            truth_rows,
            per_sensor,
        },
        formation_events,
    };
    let mut text = serde_json::to_vec_pretty(&doc).expect("truth document serialises");
    text.push(b'\n');
    let truth_path = out_dir.join(TRUTH_FILE);
    crate::util::write_atomic(&truth_path, &text).map_err(|source| SimError::Io {
        path: truth_path,
        source,
    })?;
    Ok(SimSummary {
        duration_s: dur,
        plots,
        clutter,
        messages,
        targets,
        truth_rows,
        max_buffered,
    })
}

/// What the simulation loop hands back besides the files it wrote.
struct RunOutput {
    messages: u64,
    targets: u64,
    truth_rows: u64,
    max_buffered: usize,
    formation_events: Vec<traffic::FormationEvent>,
}

#[allow(clippy::too_many_arguments)]
fn run<M, T>(
    scenario: &Scenario,
    radars: &mut [RadarSim],
    start_ns: i64,
    dur: f64,
    mw: M,
    tw: T,
    mcap_path: &Path,
    tracks_path: &Path,
) -> Result<RunOutput, SimError>
where
    M: io::Write + io::Seek,
    T: io::Write + Send,
{
    let mcap_err = |source| SimError::Mcap {
        path: mcap_path.to_path_buf(),
        source,
    };
    let pq_err = |source| SimError::Parquet {
        path: tracks_path.to_path_buf(),
        source,
    };
    let out = &scenario.output;
    let channels: Vec<(String, bool)> = radars
        .iter()
        .map(|r| {
            (
                r.spec.id.clone(),
                r.spec.messages == scenario::MessageMode::Batch,
            )
        })
        .collect();
    let mut rec = Recorder::new(mw, &channels, out.zstd_level, out.chunk_size).map_err(mcap_err)?;
    let mut truth = TruthWriter::new(tw, out.truth_row_group, out.zstd_level).map_err(pq_err)?;
    for r in radars.iter() {
        let data = serde_json::to_vec(&r.sensor_msg()).expect("sensor serialises");
        rec.write_sensor(start_ns, &data).map_err(mcap_err)?;
    }
    let mut traffic = TrafficSim::new(&scenario.traffic, scenario.seed);
    let steps = dur.ceil() as u32;
    let mut born_from = 0u32;
    for k in 0..steps {
        traffic.prepare_second();
        let t_ns = start_ns + i64::from(k) * 1_000_000_000;
        for a in &traffic.aircraft {
            truth.push(TruthRow::of(a, t_ns)).map_err(pq_err)?;
        }
        let t_hi = f64::from(k + 1).min(dur);
        let ctx = StepCtx {
            start_ns,
            baro: &scenario.baro,
            aircraft: &traffic.aircraft,
            k,
            t_hi,
            born_at_k_from_id: born_from,
        };
        let outs: Vec<Vec<OutMsg>> = radars.par_iter_mut().map(|r| r.step(&ctx)).collect();
        for o in outs {
            rec.queue(o);
        }
        let bound_s = radars
            .iter()
            .map(|r| r.earliest_future_reception_s(t_hi))
            .fold(f64::INFINITY, f64::min);
        rec.release_before(start_ns + (bound_s * 1e9).floor() as i64)
            .map_err(mcap_err)?;
        born_from = traffic.next_id();
        let t_next = t_ns + 1_000_000_000;
        for (a, _) in traffic.advance() {
            truth.push(TruthRow::of(&a, t_next)).map_err(pq_err)?;
        }
    }
    for r in radars.iter_mut() {
        let o = r.finish(start_ns, dur);
        rec.queue(o);
    }
    let t_end = start_ns + i64::from(steps) * 1_000_000_000;
    for a in &traffic.aircraft {
        truth.push(TruthRow::of(a, t_end)).map_err(pq_err)?;
    }
    let targets = u64::from(traffic.next_id() - 1);
    let max_buffered = rec.max_buffered;
    let messages = rec.finish().map_err(mcap_err)?;
    let rows = truth.finish().map_err(pq_err)?;
    Ok(RunOutput {
        messages,
        targets,
        truth_rows: rows,
        max_buffered,
        formation_events: traffic.formation_events,
    })
}
