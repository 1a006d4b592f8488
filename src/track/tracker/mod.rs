//! The centralized tracker: system tracks (IMM + altitude filter) updated by
//! every sensor's corrected plots, batch by batch; gating, GNN association
//! with code evidence, M-of-N initiation, deletion by missed expected
//! detections, duplicate merging. It talks to the outside only through
//! `Outputs` (sink + bias feedback). Must not read stores or files, nor
//! order the input (that is `replay`).

use std::cell::RefCell;
use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};

use super::assign::{assign, Edge};
use super::config::TrackerConfig;
use super::filter::{
    gate_distance, AltFilter, HeightSource, Imm, ImmParams, Linearized, Prediction,
};
use super::grid::Grid;
use super::sink::{AssociationRow, Outcome, ReplaySink, ResidualRow, SinkError, TrackRow};
use super::table::IdTable;
use crate::geo::{local_earth_radius, SensorGeometry, SystemPlane};
use crate::model::{
    BiasFeedback, CorrectionSigma, Observation, Plot, ReportedPlot, Sensor, SensorIdx,
};

mod gating;
mod group;
mod height;
mod identity;
mod initiation;
mod lifecycle;
#[cfg(test)]
mod test_support;
mod update;

/// One sensor as the tracker uses it.
#[derive(Debug, Clone)]
pub struct SensorInfo {
    pub geom: SensorGeometry,
    pub sigma_range_m: f64,
    pub sigma_azimuth_rad: f64,
    pub scan_period_s: f64,
    pub max_range_m: Option<f64>,
    pub alt_m: f64,
    pub earth_radius_m: f64,
    /// Plots of this sensor closer than this to a batch's first plot join
    /// the batch.
    pub batch_window_ns: i64,
}

/// The system plane and every sensor in it.
#[derive(Debug, Clone)]
pub struct Geometry {
    pub plane: SystemPlane,
    pub sensors: Vec<SensorInfo>,
}

/// Centre (lat, lon deg) of the system plane: the centroid of the sensor
/// sites (arithmetic mean of latitudes and of longitudes: networks do not
/// straddle the antimeridian).
pub fn plane_centre(sensors: &[Sensor]) -> (f64, f64) {
    let n = sensors.len().max(1) as f64;
    let lat = sensors.iter().map(|s| s.lat_deg).sum::<f64>() / n;
    let lon = sensors.iter().map(|s| s.lon_deg).sum::<f64>() / n;
    (lat, lon)
}

impl Geometry {
    /// The system plane is centred on the centroid of the sensor sites
    /// (arithmetic mean of latitudes and of longitudes: networks do not
    /// straddle the antimeridian).
    pub fn new(sensors: &[Sensor], cfg: &TrackerConfig) -> Self {
        let (lat, lon) = plane_centre(sensors);
        let plane = SystemPlane::new(lat, lon);
        let infos = sensors
            .iter()
            .map(|s| {
                let window_s = (s.scan_period_s * cfg.stream.batch_window_scan_fraction)
                    .min(cfg.stream.batch_window_max_s);
                SensorInfo {
                    geom: SensorGeometry::of_sensor(s, &plane),
                    sigma_range_m: s.sigma_range_m,
                    sigma_azimuth_rad: s.sigma_azimuth_deg.to_radians(),
                    scan_period_s: s.scan_period_s,
                    max_range_m: s.max_range_m,
                    alt_m: s.alt_m,
                    earth_radius_m: local_earth_radius(s.lat_deg),
                    batch_window_ns: (window_s * 1e9) as i64,
                }
            })
            .collect();
        Geometry {
            plane,
            sensors: infos,
        }
    }
}

/// A plot after the bias control's correction, as the tracker sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CorrectedPlot {
    /// The plot as stored (reported values, original time).
    pub plot: Plot,
    /// Corrected time (ns), range (m), azimuth (rad, [0, 2 pi)).
    pub time_ns: i64,
    pub range_m: f64,
    pub azimuth_rad: f64,
    /// Noise after inflation (m, rad).
    pub sigma_range_m: f64,
    pub sigma_azimuth_rad: f64,
    /// The correction's remaining uncertainty (`PlotCorrection::sigma`):
    /// `None` for a sensor not yet corrected.
    pub correction_sigma: Option<CorrectionSigma>,
}

impl CorrectedPlot {
    /// The plot's associations.parquet row (at its corrected time).
    fn association(
        &self,
        track_id: Option<u64>,
        outcome: Outcome,
        distance2: Option<f64>,
    ) -> AssociationRow {
        AssociationRow {
            plot_id: self.plot.plot_id,
            sensor: self.plot.sensor,
            time_ns: self.time_ns,
            track_id,
            outcome,
            distance2,
        }
    }
}

/// Per-sensor and overall counts of the plots' final outcomes.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Counts {
    pub plots: u64,
    /// Plots that ended with a track (associated, initiated, conflict with
    /// a confirmed track).
    pub associated_plots: u64,
    pub per_sensor_plots: Vec<u64>,
    pub per_sensor_associated: Vec<u64>,
    /// Final outcome counts, indexed like `OUTCOMES`.
    pub outcomes: [u64; 5],
    pub tracks: u64,
    pub confirmed_tracks: u64,
    pub merged_tracks: u64,
    pub deleted_tracks: u64,
}

/// The outcomes in the order of `Counts::outcomes`.
pub const OUTCOMES: [Outcome; 5] = [
    Outcome::Associated,
    Outcome::Initiated,
    Outcome::GatedOut,
    Outcome::Clutter,
    Outcome::Conflict,
];

fn outcome_index(o: Outcome) -> usize {
    OUTCOMES
        .iter()
        .position(|&x| x == o)
        .expect("listed outcome")
}

/// Where the tracker's results go.
pub struct Outputs<'a> {
    pub sink: &'a mut dyn ReplaySink,
    pub feedback: &'a mut dyn BiasFeedback,
}

#[derive(Debug, Clone)]
struct Track {
    imm: Imm,
    /// Combined estimate of `imm` and the square roots of the largest
    /// eigenvalues of its position and velocity covariance blocks: a cheap
    /// conservative pre-gate before the full IMM prediction.
    xc: Vector4<f64>,
    sig_pos: f64,
    sig_vel: f64,
    alt: AltFilter,
    /// Time of the last altitude (Mode C) update.
    alt_time_ns: i64,
    /// Time of the last update by any sensor.
    time_ns: i64,
    confirmed: bool,
    /// Whether any of its plots carried a code or Mode C (primary-only
    /// tracks, the ones clutter makes, need more hits).
    secondary: bool,
    hits: u32,
    /// Missed expected detections accumulated before the last update.
    missed_before: u32,
    /// Batches in a row, since its last update, in which a plot inside its
    /// gate went to another confirmed track and none came to it: more
    /// tracks than plots there (`delete_redundant_batches`).
    starved: u32,
    /// (sensor, time of its last detection), sorted by sensor.
    sensors: Vec<(SensorIdx, i64)>,
    mode3a: Option<u16>,
    mode_s: Option<u32>,
    /// The earliest maintenance tick at which it could be deleted (its
    /// entry in `Tracker::checks`; older entries of it are stale).
    check_ns: i64,
    /// A tentative track's rows wait here until it is confirmed (then they
    /// are written) or deleted (then its plots were clutter).
    pending_assoc: Vec<AssociationRow>,
    pending_resid: Vec<ResidualRow>,
    /// The 2-D plots of a track without a measured height, once two
    /// sensors see it (`height`).
    heights: Option<Box<height::HeightWindow>>,
    /// Detections per scan and the aircraft they say the track holds.
    group: group::GroupCounter,
    /// The group track this one split off, while it is tentative.
    split_from: Option<u64>,
}

/// What the once-a-second duplicate check needs of a confirmed track, kept
/// apart from `Track` so that the check walks a few kB, not every track.
#[derive(Debug, Clone)]
struct ConfirmedSummary {
    xc: Vector4<f64>,
    sig_pos: f64,
    sig_vel: f64,
    time_ns: i64,
    mode3a: Option<u16>,
    mode_s: Option<u32>,
    /// Older track this one duplicates, and on how many checks in a row.
    dup: Option<(u64, u32)>,
}

impl ConfirmedSummary {
    fn of(tr: &Track, dup: Option<(u64, u32)>) -> Self {
        ConfirmedSummary {
            xc: tr.xc,
            sig_pos: tr.sig_pos,
            sig_vel: tr.sig_vel,
            time_ns: tr.time_ns,
            mode3a: tr.mode3a,
            mode_s: tr.mode_s,
            dup,
        }
    }
}

/// The last few plot projections (sensor, range, azimuth, height ->
/// plane position, Jacobian, height derivative), keyed by the exact input
/// bits: a plot is projected for the index query, then again at the same
/// height for its update, its new track or its identity check, and the
/// ellipsoid iteration was a fifth of the tracker's time.
#[derive(Debug, Default)]
struct ProjectionMemo {
    entries: [Option<([u64; 4], Projection)>; PROJECTION_MEMO],
    next: usize,
}

type Projection = (Vector2<f64>, Matrix2<f64>, Vector2<f64>);

/// Plots per batch are ~1; a few entries cover the larger batches.
const PROJECTION_MEMO: usize = 8;

/// A plot-track pairing evaluated at the plot time.
#[derive(Debug, Clone)]
struct PairEval {
    pred: Prediction,
    lin: Linearized,
    d2: f64,
    alt_m: f64,
    predicted_range_m: f64,
    predicted_azimuth_rad: f64,
}

/// `process_batch`'s working vectors, reused from batch to batch.
#[derive(Debug, Default)]
struct BatchScratch {
    /// Track ids of the assignment's columns, in first-seen order.
    cols: Vec<u64>,
    edges: Vec<Edge>,
    /// The evaluation behind each edge (same index).
    evals: Vec<PairEval>,
    /// The nearest gated confirmed track of each plot: (d2, id).
    best_confirmed: Vec<Option<(f64, u64)>>,
    conflict: Vec<bool>,
}

impl BatchScratch {
    fn clear(&mut self, n_plots: usize) {
        self.cols.clear();
        self.edges.clear();
        self.evals.clear();
        self.best_confirmed.clear();
        self.best_confirmed.resize(n_plots, None);
        self.conflict.clear();
        self.conflict.resize(n_plots, false);
    }
}

/// How the tracker schedules its deletion checks and index rebuilds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Maintenance {
    /// Each track checked when its deletion could be due, the spatial
    /// index rebuilt every 4 s.
    #[default]
    Scheduled,
    /// Every live track checked at every tick and the index rebuilt every
    /// second: the same results at a higher cost, the reference the
    /// scheduled maintenance is verified against.
    Exhaustive,
}

/// The tracker state: live tracks in id (= creation) order.
pub struct Tracker {
    cfg: TrackerConfig,
    maintenance: Maintenance,
    params: ImmParams,
    pub geo: Geometry,
    tracks: IdTable<Track>,
    next_id: u64,
    grid: Grid,
    /// Confirmed tracks only, for the duplicate check (rebuilt with it).
    merge_grid: Grid,
    /// Scratch list of live ids.
    ids: Vec<u64>,
    proj_memo: RefCell<ProjectionMemo>,
    /// The confirmed tracks' summaries, in id order.
    confirmed: BTreeMap<u64, ConfirmedSummary>,
    /// (tick, track id): when each track's deletion must next be checked.
    checks: BinaryHeap<Reverse<(i64, u64)>>,
    /// A batch that starts before an index rebuild may run this long past it.
    batch_slack_s: f64,
    /// When the spatial index is next rebuilt (ns; `i64::MIN`: at the next
    /// maintenance).
    next_index_ns: i64,
    pub counts: Counts,
    cands: Vec<u64>,
    scratch: BatchScratch,
    /// Systematic range (m) and azimuth (rad) allowance of the gate.
    gate_sys: [f64; 2],
    /// Live tracks whose group size is 2 or more, in id order.
    group_tracks: std::collections::BTreeSet<u64>,
}

/// `Track::check_ns` of a track started or updated since the last
/// maintenance: checked at the next one, whatever its time (a batch that
/// straddles a tick puts plots after it).
const CHECK_NEXT_TICK: i64 = i64::MIN;

/// Seconds between rebuilds of the spatial index.
const INDEX_REBUILD_S: f64 = 4.0;

fn wrap_pi(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
}

/// Largest eigenvalue of a symmetric 2x2 matrix.
fn lambda_max(m: &Matrix2<f64>) -> f64 {
    let (a, b, d) = (m[(0, 0)], 0.5 * (m[(0, 1)] + m[(1, 0)]), m[(1, 1)]);
    let h = 0.5 * (a + d);
    let g = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    (h + g).max(0.0)
}

fn pos_cov(p: &Matrix4<f64>) -> Matrix2<f64> {
    p.fixed_view::<2, 2>(0, 0).into_owned()
}

fn vel_cov(p: &Matrix4<f64>) -> Matrix2<f64> {
    p.fixed_view::<2, 2>(2, 2).into_owned()
}

/// (combined state, position sigma bound, velocity sigma bound).
fn summary_of(imm: &Imm) -> (Vector4<f64>, f64, f64) {
    let (x, p) = imm.combined();
    (
        x,
        lambda_max(&pos_cov(&p)).sqrt(),
        lambda_max(&vel_cov(&p)).sqrt(),
    )
}

/// Speed (m/s) of a combined state (x, y, vx, vy).
fn speed_of(xc: &Vector4<f64>) -> f64 {
    (xc[2] * xc[2] + xc[3] * xc[3]).sqrt()
}

/// A combined state's position `dt_s` ahead on a straight line.
fn line_at(xc: &Vector4<f64>, dt_s: f64) -> Vector2<f64> {
    Vector2::new(xc[0] + xc[2] * dt_s, xc[1] + xc[3] * dt_s)
}

/// Bound on the position sigma (m) of a prediction `dt_s` ahead of a state
/// whose position and velocity sigma bounds are `sig_pos`, `sig_vel`: the
/// association pre-gate's bound (sqrt of the largest eigenvalue is
/// subadditive), plus the manoeuvre noise's growth.
fn sigma_bound(sig_pos: f64, sig_vel: f64, q_maneuver: f64, dt_s: f64) -> f64 {
    sig_pos + sig_vel * dt_s + (q_maneuver * dt_s * dt_s * dt_s / 3.0).sqrt()
}

/// Scan periods since the last update, less half a scan: its floor (when
/// positive) is the number of misses a sensor counts (`Tracker::misses`).
fn miss_phase(now_ns: i64, updated_ns: i64, scan_s: f64) -> f64 {
    (now_ns - updated_ns) as f64 * 1e-9 / scan_s - 0.5
}

/// Whether a sensor last seeing the track at `last_ns` has missed more
/// than `k` scans of `scan_s` by `now_ns`: then it no longer expects it.
fn lapsed(now_ns: i64, last_ns: i64, scan_s: f64, k: f64) -> bool {
    (now_ns - last_ns) as f64 * 1e-9 > (k + 0.5) * scan_s
}

/// Speed of the combined estimate (m/s).
fn xc_speed(imm: &Imm) -> f64 {
    speed_of(&imm.combined().0)
}

/// Whether a plot carries transponder data (codes or Mode C).
fn has_secondary(p: &Plot) -> bool {
    p.mode_s.is_some() || p.mode3a.is_some() || p.height_m.is_some()
}

/// Codes that cannot belong to one aircraft. Mode S decides when both
/// carry it (a squawk may change, an address does not); otherwise Mode 3/A.
fn codes_conflict(tr: &Track, p: &Plot) -> bool {
    codes_differ((tr.mode_s, tr.mode3a), (p.mode_s, p.mode3a))
}

/// Codes of two tracks that cannot belong to one aircraft.
fn codes_conflict_tracks(a: &Track, b: &Track) -> bool {
    codes_differ((a.mode_s, a.mode3a), (b.mode_s, b.mode3a))
}

/// (Mode S, Mode 3/A) pairs that cannot belong to one aircraft.
fn codes_differ(a: (Option<u32>, Option<u16>), b: (Option<u32>, Option<u16>)) -> bool {
    match (a.0, b.0) {
        (Some(x), Some(y)) => x != y,
        _ => matches!((a.1, b.1), (Some(x), Some(y)) if x != y),
    }
}

impl Tracker {
    /// The same tracker with another maintenance schedule.
    pub(crate) fn with_maintenance(self, maintenance: Maintenance) -> Self {
        Tracker {
            maintenance,
            ..self
        }
    }

    pub fn new(sensors: &[Sensor], cfg: &TrackerConfig) -> Self {
        let geo = Geometry::new(sensors, cfg);
        let n = sensors.len();
        Tracker {
            params: ImmParams::from_config(cfg),
            cfg: cfg.clone(),
            maintenance: Maintenance::Scheduled,
            geo,
            tracks: IdTable::new(),
            next_id: 1,
            grid: Grid::new(cfg.gate.grid_cell_m),
            merge_grid: Grid::new(cfg.gate.grid_cell_m),
            ids: Vec::new(),
            proj_memo: RefCell::new(ProjectionMemo::default()),
            confirmed: BTreeMap::new(),
            checks: BinaryHeap::new(),
            batch_slack_s: cfg.stream.batch_window_max_s,
            next_index_ns: i64::MIN,
            counts: Counts {
                per_sensor_plots: vec![0; n],
                per_sensor_associated: vec![0; n],
                ..Default::default()
            },
            cands: Vec::new(),
            scratch: BatchScratch::default(),
            gate_sys: [
                cfg.gate.gate_systematic_range_m,
                cfg.gate.gate_systematic_azimuth_deg.to_radians(),
            ],
            group_tracks: std::collections::BTreeSet::new(),
        }
    }

    /// Number of live tracks.
    pub fn live_tracks(&self) -> usize {
        self.tracks.len()
    }

    /// Associates one batch of plots of one sensor (time-ordered, already
    /// corrected) and updates, initiates or rejects each.
    pub fn process_batch(
        &mut self,
        batch: &[CorrectedPlot],
        out: &mut Outputs<'_>,
    ) -> Result<(), SinkError> {
        let gate = self.cfg.gate.gate_chi2;
        let gate_tentative = self.cfg.gate.gate_chi2_tentative.min(gate);
        let sqrt_gate = gate.sqrt();
        // Buffers kept between batches: a batch is usually one plot, and
        // fresh vectors per batch showed as malloc/free in the profile.
        let mut sc = std::mem::take(&mut self.scratch);
        sc.clear(batch.len());
        let BatchScratch {
            cols,
            edges,
            evals,
            best_confirmed,
            conflict,
        } = &mut sc;
        let mut cands = std::mem::take(&mut self.cands);
        for (i, cp) in batch.iter().enumerate() {
            let info = &self.geo.sensors[cp.plot.sensor as usize];
            let (alt0, sig_h) = match cp.plot.height_m {
                Some(h) => (h, self.cfg.altitude.mode_c_sigma_m),
                None => (
                    self.cfg.altitude.default_altitude_m,
                    self.cfg.altitude.default_altitude_sigma_m,
                ),
            };
            let alt0 = Self::feasible_alt(info, cp.range_m, alt0);
            let (xy0, _, _) = self.project(cp.plot.sensor, cp.range_m, cp.azimuth_rad, alt0);
            let k = Self::drange_dheight(info, cp.range_m, alt0).abs();
            let plot_sigma = (cp.sigma_range_m + k * sig_h).max(cp.range_m * cp.sigma_azimuth_rad)
                + self.systematic_extent_m(cp);
            let extent = sqrt_gate * plot_sigma + k * sig_h;
            self.grid.query(xy0[0], xy0[1], extent, &mut cands);
            for &id in &cands {
                let Some(tr) = self.tracks.get(&id) else {
                    continue;
                };
                // Conservative pre-gate: the predicted position's distance
                // from the plot against a bound of the gate's extent
                // (sqrt of the largest eigenvalue is subadditive).
                let dt = ((cp.time_ns - tr.time_ns) as f64 * 1e-9).max(0.0);
                let d = line_at(&tr.xc, dt) - xy0;
                let reach = sqrt_gate
                    * (sigma_bound(tr.sig_pos, tr.sig_vel, self.cfg.gate.q_maneuver, dt)
                        + plot_sigma)
                    + k * sig_h
                    + 50.0;
                if d[0] * d[0] + d[1] * d[1] > reach * reach {
                    continue;
                }
                let ev = self.evaluate(tr, cp);
                if ev.d2 > if tr.confirmed { gate } else { gate_tentative } {
                    continue;
                }
                if codes_conflict(tr, &cp.plot) {
                    conflict[i] = true;
                    continue;
                }
                let mut cost = ev.d2;
                if matches!((tr.mode_s, cp.plot.mode_s), (Some(a), Some(b)) if a == b) {
                    cost -= self.cfg.gate.mode_s_bonus;
                }
                if matches!((tr.mode3a, cp.plot.mode3a), (Some(a), Some(b)) if a == b) {
                    cost -= self.cfg.gate.mode3a_bonus;
                }
                if tr.confirmed {
                    let b = best_confirmed[i].get_or_insert((ev.d2, id));
                    if (ev.d2, id) < *b {
                        *b = (ev.d2, id);
                    }
                }
                let col = match cols.iter().position(|&c| c == id) {
                    Some(c) => c,
                    None => {
                        cols.push(id);
                        cols.len() - 1
                    }
                };
                edges.push(Edge {
                    plot: i,
                    track: col,
                    cost,
                });
                evals.push(ev);
            }
        }
        self.cands = cands;
        let assignment = assign(batch.len(), cols.len(), edges, gate);
        self.mark_starved(&assignment, cols, edges);
        for (i, cp) in batch.iter().enumerate() {
            self.count_plot(cp.plot.sensor);
            match assignment[i] {
                Some(k) => {
                    let id = cols[edges[k].track];
                    if !self.apply_update(id, cp, &evals[k], out)? {
                        self.initiate(cp, Outcome::Initiated, out)?;
                    }
                }
                None => match best_confirmed[i] {
                    Some((d2, id)) => {
                        // A second plot in a confirmed track's gate: one
                        // more detection of it (a group, or a split plot).
                        self.count_detection(id, cp);
                        self.emit_untracked(cp, Outcome::GatedOut, Some(d2), out)?
                    }
                    None => {
                        let o = if conflict[i] {
                            Outcome::Conflict
                        } else {
                            Outcome::Initiated
                        };
                        self.initiate(cp, o, out)?;
                    }
                },
            }
        }
        self.scratch = sc;
        Ok(())
    }
}
