//! Track-to-track fusion baseline (the decentralized architecture): one
//! single-source tracker per sensor (the same `track` filters, fed that
//! sensor's plots only, no bias feedback), whose confirmed source tracks
//! are associated to system tracks (Mahalanobis position gate, codes as
//! evidence) and fused by covariance intersection (`ci`), which stays
//! consistent whatever the unknown cross-correlation between a source track
//! and the system track it already fed. Writes its system-track updates
//! through any `track::ReplaySink` (so `tracks.parquet` has the centralized
//! replay's columns). Must not touch the tracker's internals or the store.

pub mod ci;

use std::collections::BTreeMap;

use nalgebra::{Matrix4, Vector2, Vector4};

use crate::model::{NoFeedback, Plot, Sensor};
use crate::track::{
    replay, MemorySink, ReplaySink, ReplaySummary, TrackError, TrackRow, TrackerConfig,
};
use ci::{covariance_intersection, Estimate};

/// Fusion constants.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct FusionConfig {
    /// Chi-square gate on the position difference (2 dof). Default 13.82
    /// (99.9 %).
    pub gate_chi2: f64,
    /// White-acceleration spectral density of the system-track prediction
    /// (m^2/s^3). Default 1.
    pub q: f64,
    /// A system track not updated for this long is dropped (s). Default 30.
    pub max_age_s: f64,
}

impl Default for FusionConfig {
    fn default() -> Self {
        FusionConfig {
            gate_chi2: 13.82,
            q: 1.0,
            max_age_s: 30.0,
        }
    }
}

struct SystemTrack {
    id: u64,
    time_ns: i64,
    est: Estimate<4>,
    /// The last source update's height, `None` when that source track had
    /// no measured height.
    alt_m: Option<f64>,
    alt_rate_mps: Option<f64>,
    alt_sigma_m: Option<f64>,
    alt_source: &'static str,
    mode3a: Option<u16>,
    mode_s: Option<u32>,
    /// Time of the last update from each sensor.
    last_by_sensor: Vec<Option<i64>>,
}

fn source_estimate(r: &TrackRow) -> Estimate<4> {
    let mut p = Matrix4::zeros();
    p[(0, 0)] = r.p_xx;
    p[(0, 1)] = r.p_xy;
    p[(1, 0)] = r.p_xy;
    p[(1, 1)] = r.p_yy;
    p[(2, 2)] = r.p_vxvx;
    p[(3, 3)] = r.p_vyvy;
    Estimate {
        x: Vector4::new(r.x_m, r.y_m, r.vx_mps, r.vy_mps),
        p,
    }
}

fn predict(t: &SystemTrack, time_ns: i64, q: f64) -> Estimate<4> {
    let dt = ((time_ns - t.time_ns) as f64 * 1e-9).max(0.0);
    let (f, qm) = crate::track::filter::cv_transition(dt, q);
    Estimate {
        x: f * t.est.x,
        p: f * t.est.p * f.transpose() + qm,
    }
}

/// Codes that contradict each other (both known and different).
fn conflicts(t: &SystemTrack, r: &TrackRow) -> bool {
    matches!((t.mode_s, r.mode_s), (Some(a), Some(b)) if a != b)
        || matches!((t.mode3a, r.mode3a), (Some(a), Some(b)) if a != b)
}

/// What a fusion run did.
#[derive(Debug, Clone)]
pub struct FusionSummary {
    /// Per-sensor single-source replays, in sensor order.
    pub sources: Vec<ReplaySummary>,
    pub source_updates: u64,
    pub system_tracks: u64,
    /// Source updates that fell back to the source estimate because CI
    /// failed (a covariance not positive definite).
    pub ci_failures: u64,
}

/// Runs the track-fusion architecture. `plots_of(i)` returns sensor `i`'s
/// plots (stored order); each sensor is tracked alone with `config` and no
/// bias feedback; the fused system-track updates go to `sink` (finished at
/// the end) in time order.
pub fn fuse<E, I>(
    plots_of: impl FnMut(usize) -> Result<I, TrackError>,
    sensors: &[Sensor],
    config: &TrackerConfig,
    fcfg: &FusionConfig,
    sink: &mut dyn ReplaySink,
) -> Result<FusionSummary, TrackError>
where
    I: Iterator<Item = Result<Plot, E>>,
    E: std::error::Error + Send + Sync + 'static,
{
    let geometry = crate::track::tracker::Geometry::new(sensors, config);
    let (rows, sources) = source_tracks(plots_of, sensors, config)?;
    let max_age_ns = (fcfg.max_age_s * 1e9) as i64;
    let mut tracks: Vec<SystemTrack> = Vec::new();
    let mut link: BTreeMap<(u16, u64), u64> = BTreeMap::new();
    let mut next_id = 1u64;
    let mut ci_failures = 0u64;
    for r in &rows {
        tracks.retain(|t| r.time_ns - t.time_ns <= max_age_ns);
        let src = source_estimate(r);
        let key = (r.sensor, r.track_id);
        let linked = link
            .get(&key)
            .and_then(|id| tracks.iter().position(|t| t.id == *id));
        let busy_ns = (sensors[r.sensor as usize].scan_period_s * 1.5e9) as i64;
        let idx = linked.or_else(|| best_free_track(&tracks, r, &src, busy_ns, fcfg));
        let k = match idx {
            Some(k) => {
                if !fuse_into(&mut tracks[k], r, src, fcfg) {
                    ci_failures += 1;
                }
                k
            }
            None => {
                tracks.push(SystemTrack {
                    id: next_id,
                    time_ns: r.time_ns,
                    est: src,
                    alt_m: r.alt_m,
                    alt_rate_mps: r.alt_rate_mps,
                    alt_sigma_m: r.alt_sigma_m,
                    alt_source: r.alt_source,
                    mode3a: r.mode3a,
                    mode_s: r.mode_s,
                    last_by_sensor: vec![None; sensors.len()],
                });
                next_id += 1;
                tracks.len() - 1
            }
        };
        tracks[k].last_by_sensor[r.sensor as usize] = Some(r.time_ns);
        let t = &tracks[k];
        link.insert(key, t.id);
        sink.track(&system_row(t, r, &geometry))?;
    }
    sink.finish()?;
    Ok(FusionSummary {
        sources,
        source_updates: rows.len() as u64,
        system_tracks: next_id - 1,
        ci_failures,
    })
}

/// Every sensor's own replay: its confirmed source track rows in time
/// order (source track ids are per replay, so rows are keyed by sensor and
/// id), and each replay's summary.
fn source_tracks<E, I>(
    mut plots_of: impl FnMut(usize) -> Result<I, TrackError>,
    sensors: &[Sensor],
    config: &TrackerConfig,
) -> Result<(Vec<TrackRow>, Vec<ReplaySummary>), TrackError>
where
    I: Iterator<Item = Result<Plot, E>>,
    E: std::error::Error + Send + Sync + 'static,
{
    let mut rows: Vec<TrackRow> = Vec::new();
    let mut sources = Vec::with_capacity(sensors.len());
    for i in 0..sensors.len() {
        let plots = plots_of(i)?.filter(|p| p.as_ref().map_or(true, |p| p.sensor as usize == i));
        let mut mem = MemorySink::default();
        let summary = replay(plots, sensors, config, &mut NoFeedback, &mut mem)?;
        rows.extend(mem.tracks.into_iter().filter(|r| r.confirmed));
        sources.push(summary);
    }
    rows.sort_by_key(|r| (r.time_ns, r.sensor, r.track_id, r.plot_id));
    Ok((rows, sources))
}

/// The gated, code-compatible system track for a new source track that no
/// other live source track of its sensor feeds (fed by it within
/// `busy_ns`); a matching Mode S / Mode 3/A code wins over distance.
fn best_free_track(
    tracks: &[SystemTrack],
    r: &TrackRow,
    src: &Estimate<4>,
    busy_ns: i64,
    fcfg: &FusionConfig,
) -> Option<usize> {
    let mut best: Option<((bool, f64), usize)> = None;
    for (k, t) in tracks.iter().enumerate() {
        if conflicts(t, r) {
            continue;
        }
        if t.last_by_sensor[r.sensor as usize].is_some_and(|l| r.time_ns - l < busy_ns) {
            continue;
        }
        let code_match = matches!((t.mode_s, r.mode_s), (Some(a), Some(b)) if a == b)
            || matches!((t.mode3a, r.mode3a), (Some(a), Some(b)) if a == b);
        let pr = predict(t, r.time_ns, fcfg.q);
        let d = Vector2::new(src.x[0] - pr.x[0], src.x[1] - pr.x[1]);
        let s = pr.p.fixed_view::<2, 2>(0, 0) + src.p.fixed_view::<2, 2>(0, 0);
        let Some(ch) = s.cholesky() else { continue };
        let d2 = d.dot(&ch.solve(&d));
        let rank = (!code_match, d2);
        if d2 <= fcfg.gate_chi2 && best.is_none_or(|(b, _)| rank < b) {
            best = Some((rank, k));
        }
    }
    best.map(|(_, k)| k)
}

/// Fuses the source estimate into the system track by covariance
/// intersection (the source alone where that fails: false).
fn fuse_into(t: &mut SystemTrack, r: &TrackRow, src: Estimate<4>, fcfg: &FusionConfig) -> bool {
    let pr = predict(t, r.time_ns, fcfg.q);
    let (fused, ok) = match covariance_intersection(&pr, &src) {
        Some((f, _)) => (f, true),
        None => (src, false),
    };
    t.est = fused;
    t.time_ns = r.time_ns;
    t.alt_m = r.alt_m;
    t.alt_rate_mps = r.alt_rate_mps;
    t.alt_sigma_m = r.alt_sigma_m;
    t.alt_source = r.alt_source;
    t.mode3a = t.mode3a.or(r.mode3a);
    t.mode_s = t.mode_s.or(r.mode_s);
    ok
}

/// The system track's row after source row `r`.
fn system_row(
    t: &SystemTrack,
    r: &TrackRow,
    geometry: &crate::track::tracker::Geometry,
) -> TrackRow {
    let (lat, lon) = geometry
        .plane
        .geodetic_from_plane(&Vector2::new(t.est.x[0], t.est.x[1]));
    TrackRow {
        track_id: t.id,
        time_ns: r.time_ns,
        x_m: t.est.x[0],
        y_m: t.est.x[1],
        vx_mps: t.est.x[2],
        vy_mps: t.est.x[3],
        alt_m: t.alt_m,
        alt_rate_mps: t.alt_rate_mps,
        alt_sigma_m: t.alt_sigma_m,
        alt_source: t.alt_source,
        p_xx: t.est.p[(0, 0)],
        p_xy: t.est.p[(0, 1)],
        p_yy: t.est.p[(1, 1)],
        p_vxvx: t.est.p[(2, 2)],
        p_vyvy: t.est.p[(3, 3)],
        mode_cv: r.mode_cv,
        mode_turn: r.mode_turn,
        sensor: r.sensor,
        plot_id: r.plot_id,
        confirmed: true,
        lat_deg: lat,
        lon_deg: lon,
        mode3a: t.mode3a,
        mode_s: t.mode_s,
        group_size: r.group_size,
    }
}

/// One `ReplaySummary` for `run.json`: the plot counts of all source
/// replays summed (each plot went through exactly one of them), the track
/// counts replaced by the system tracks (all confirmed), the time range the
/// union of the sources'.
pub fn combined_summary(fs: &FusionSummary) -> ReplaySummary {
    let n = fs.sources.len();
    let mut c = crate::track::Counts {
        per_sensor_plots: vec![0; n],
        per_sensor_associated: vec![0; n],
        ..Default::default()
    };
    let mut range: Option<(i64, i64)> = None;
    let (mut ooo, mut batches) = (0, 0);
    for s in &fs.sources {
        let sc = &s.counts;
        c.plots += sc.plots;
        c.associated_plots += sc.associated_plots;
        for i in 0..n.min(sc.per_sensor_plots.len()) {
            c.per_sensor_plots[i] += sc.per_sensor_plots[i];
            c.per_sensor_associated[i] += sc.per_sensor_associated[i];
        }
        for (o, v) in c.outcomes.iter_mut().zip(sc.outcomes) {
            *o += v;
        }
        if let Some((a, b)) = s.time_range_ns {
            range = Some(range.map_or((a, b), |(x, y)| (x.min(a), y.max(b))));
        }
        ooo += s.out_of_order;
        batches += s.batches;
    }
    c.tracks = fs.system_tracks;
    c.confirmed_tracks = fs.system_tracks;
    ReplaySummary {
        counts: c,
        time_range_ns: range,
        out_of_order: ooo,
        batches,
    }
}
