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
use super::filter::{gate_distance, AltFilter, Imm, ImmParams, Linearized, Prediction};
use super::grid::Grid;
use super::sink::{AssociationRow, Outcome, ReplaySink, ResidualRow, SinkError, TrackRow};
use super::table::IdTable;
use crate::geo::{local_earth_radius, SensorGeometry, SystemPlane};
use crate::model::{BiasFeedback, Observation, Plot, ReportedPlot, Sensor, SensorIdx};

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
                let window_s =
                    (s.scan_period_s * cfg.batch_window_scan_fraction).min(cfg.batch_window_max_s);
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
    best_confirmed: Vec<Option<f64>>,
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

/// The tracker state: live tracks in id (= creation) order.
pub struct Tracker {
    cfg: TrackerConfig,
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
    pub fn new(sensors: &[Sensor], cfg: &TrackerConfig) -> Self {
        let geo = Geometry::new(sensors, cfg);
        let n = sensors.len();
        Tracker {
            params: ImmParams::from_config(cfg),
            cfg: cfg.clone(),
            geo,
            tracks: IdTable::new(),
            next_id: 1,
            grid: Grid::new(cfg.grid_cell_m),
            merge_grid: Grid::new(cfg.grid_cell_m),
            ids: Vec::new(),
            proj_memo: RefCell::new(ProjectionMemo::default()),
            confirmed: BTreeMap::new(),
            checks: BinaryHeap::new(),
            batch_slack_s: cfg.batch_window_max_s,
            next_index_ns: i64::MIN,
            counts: Counts {
                per_sensor_plots: vec![0; n],
                per_sensor_associated: vec![0; n],
                ..Default::default()
            },
            cands: Vec::new(),
            scratch: BatchScratch::default(),
            gate_sys: [
                cfg.gate_systematic_range_m,
                cfg.gate_systematic_azimuth_deg.to_radians(),
            ],
        }
    }

    /// Number of live tracks.
    pub fn live_tracks(&self) -> usize {
        self.tracks.len()
    }

    /// Slant-range sensitivity to target height, for the measurement noise
    /// of an uncertain height: d(slant)/d(h) = (h - h_site - r^2 / 2R) / r.
    fn drange_dheight(info: &SensorInfo, range_m: f64, alt_m: f64) -> f64 {
        let drop = range_m * range_m / (2.0 * info.earth_radius_m);
        ((alt_m - info.alt_m - drop) / range_m).clamp(-1.0, 1.0)
    }

    /// A height the plot's slant range can reach: a PSR plot close to the
    /// sensor cannot be at the default cruise altitude (nor a Mode C height
    /// above the slant range), and the polar-to-plane conversion needs a
    /// real ground range.
    fn feasible_alt(info: &SensorInfo, range_m: f64, alt_m: f64) -> f64 {
        let reach = 0.9 * range_m;
        alt_m.clamp(info.alt_m - reach, info.alt_m + reach)
    }

    fn meas_cov(info: &SensorInfo, cp: &CorrectedPlot, alt_m: f64, var_h: f64) -> Matrix2<f64> {
        let k = Self::drange_dheight(info, cp.range_m, alt_m);
        Matrix2::new(
            cp.sigma_range_m * cp.sigma_range_m + k * k * var_h,
            0.0,
            0.0,
            cp.sigma_azimuth_rad * cp.sigma_azimuth_rad,
        )
    }

    /// `plane_from_polar_with_height` of a plot of `sensor`, memoised.
    fn project(&self, sensor: SensorIdx, range_m: f64, azimuth_rad: f64, alt_m: f64) -> Projection {
        let key = [
            sensor as u64,
            range_m.to_bits(),
            azimuth_rad.to_bits(),
            alt_m.to_bits(),
        ];
        let mut memo = self.proj_memo.borrow_mut();
        if let Some((_, p)) = memo.entries.iter().flatten().find(|(k, _)| *k == key) {
            return *p;
        }
        let p = self.geo.sensors[sensor as usize]
            .geom
            .plane_from_polar_with_height(range_m, azimuth_rad, alt_m);
        let slot = memo.next;
        memo.entries[slot] = Some((key, p));
        memo.next = (slot + 1) % PROJECTION_MEMO;
        p
    }

    fn evaluate(&self, tr: &Track, cp: &CorrectedPlot) -> PairEval {
        let info = &self.geo.sensors[cp.plot.sensor as usize];
        let dt_s = (cp.time_ns - tr.time_ns) as f64 * 1e-9;
        let pred = tr.imm.predict(dt_s, &self.params);
        let (alt_m, var_h) = match cp.plot.height_m {
            Some(h) => (h, self.cfg.mode_c_sigma_m * self.cfg.mode_c_sigma_m),
            None => {
                let adt = (cp.time_ns - tr.alt_time_ns) as f64 * 1e-9;
                let (x, p) = tr.alt.predict(adt, self.cfg.q_altitude);
                // A height-less track seen by this sensor alone lives in
                // that sensor's projection at the default height: the
                // height error is common to its plots, not noise.
                let own =
                    !tr.alt.measured && tr.sensors.len() == 1 && tr.sensors[0].0 == cp.plot.sensor;
                (x[0], if own { 0.0 } else { p[(0, 0)] })
            }
        };
        let alt_m = Self::feasible_alt(info, cp.range_m, alt_m);
        let xy = Vector2::new(pred.xc[0], pred.xc[1]);
        let (polar, h) = info.geom.polar_from_plane(&xy, alt_m);
        let nu = Vector2::new(
            cp.range_m - polar.range_m,
            wrap_pi(cp.azimuth_rad - polar.azimuth_rad),
        );
        let lin = Linearized {
            nu,
            h,
            r: Self::meas_cov(info, cp, alt_m, var_h),
        };
        // The gate allows for the sensors' uncorrected systematic errors
        // (the filter update does not: they are not noise).
        let gate_lin = Linearized {
            r: lin.r
                + Matrix2::new(
                    self.gate_sys[0] * self.gate_sys[0],
                    0.0,
                    0.0,
                    self.gate_sys[1] * self.gate_sys[1],
                ),
            ..lin
        };
        let d2 = gate_distance(&pred, &gate_lin).map_or(f64::INFINITY, |(d2, _)| d2);
        PairEval {
            pred,
            lin,
            d2,
            alt_m,
            predicted_range_m: polar.range_m,
            predicted_azimuth_rad: polar.azimuth_rad,
        }
    }

    /// Associates one batch of plots of one sensor (time-ordered, already
    /// corrected) and updates, initiates or rejects each.
    pub fn process_batch(
        &mut self,
        batch: &[CorrectedPlot],
        out: &mut Outputs<'_>,
    ) -> Result<(), SinkError> {
        let gate = self.cfg.gate_chi2;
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
                Some(h) => (h, self.cfg.mode_c_sigma_m),
                None => (
                    self.cfg.default_altitude_m,
                    self.cfg.default_altitude_sigma_m,
                ),
            };
            let alt0 = Self::feasible_alt(info, cp.range_m, alt0);
            let (xy0, _, _) = self.project(cp.plot.sensor, cp.range_m, cp.azimuth_rad, alt0);
            let k = Self::drange_dheight(info, cp.range_m, alt0).abs();
            let extent = sqrt_gate
                * (cp.sigma_range_m + k * sig_h).max(cp.range_m * cp.sigma_azimuth_rad)
                + k * sig_h;
            self.grid.query(xy0[0], xy0[1], extent, &mut cands);
            let plot_sigma = (cp.sigma_range_m + k * sig_h).max(cp.range_m * cp.sigma_azimuth_rad);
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
                    * (sigma_bound(tr.sig_pos, tr.sig_vel, self.cfg.q_maneuver, dt) + plot_sigma)
                    + k * sig_h
                    + 50.0;
                if d[0] * d[0] + d[1] * d[1] > reach * reach {
                    continue;
                }
                let ev = self.evaluate(tr, cp);
                if ev.d2 > gate {
                    continue;
                }
                if codes_conflict(tr, &cp.plot) {
                    conflict[i] = true;
                    continue;
                }
                let mut cost = ev.d2;
                if matches!((tr.mode_s, cp.plot.mode_s), (Some(a), Some(b)) if a == b) {
                    cost -= self.cfg.mode_s_bonus;
                }
                if matches!((tr.mode3a, cp.plot.mode3a), (Some(a), Some(b)) if a == b) {
                    cost -= self.cfg.mode3a_bonus;
                }
                if tr.confirmed {
                    let b = best_confirmed[i].get_or_insert(ev.d2);
                    *b = b.min(ev.d2);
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
                    Some(d2) => self.emit_untracked(cp, Outcome::GatedOut, Some(d2), out)?,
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

    fn count_plot(&mut self, s: SensorIdx) {
        self.counts.plots += 1;
        self.counts.per_sensor_plots[s as usize] += 1;
    }

    fn emit_assoc(&mut self, row: AssociationRow, out: &mut Outputs<'_>) -> Result<(), SinkError> {
        self.counts.outcomes[outcome_index(row.outcome)] += 1;
        if row.track_id.is_some() {
            self.counts.associated_plots += 1;
            self.counts.per_sensor_associated[row.sensor as usize] += 1;
        }
        out.sink.association(&row)
    }

    /// A plot that goes to no track: its row, with the distance to the
    /// nearest gated track where there is one.
    fn emit_untracked(
        &mut self,
        cp: &CorrectedPlot,
        outcome: Outcome,
        distance2: Option<f64>,
        out: &mut Outputs<'_>,
    ) -> Result<(), SinkError> {
        self.emit_assoc(
            AssociationRow {
                plot_id: cp.plot.plot_id,
                sensor: cp.plot.sensor,
                time_ns: cp.time_ns,
                track_id: None,
                outcome,
                distance2,
            },
            out,
        )
    }

    /// Missed expected detections since the track's last update, summed over
    /// the sensors that should still see it, and whether any should. A
    /// sensor counts a miss once 1.5 of its scan periods have passed without
    /// a detection, then one per further scan; a sensor that has missed
    /// more than `delete_misses` scans since its own last detection, or
    /// whose declared range the track has left, is no longer expected.
    fn misses(&self, tr: &Track, now_ns: i64, xy: &Vector2<f64>) -> (u32, bool) {
        let k = self.cfg.delete_misses as f64;
        let mut total = 0u32;
        let mut any = false;
        for &(s, last) in &tr.sensors {
            let info = &self.geo.sensors[s as usize];
            let scan = info.scan_period_s;
            if lapsed(now_ns, last, scan, k) {
                continue;
            }
            if let Some(maxr) = info.max_range_m {
                if (xy - info.geom.site_xy).norm() > maxr {
                    continue;
                }
            }
            any = true;
            let m = miss_phase(now_ns, tr.time_ns, scan).floor();
            total += m.max(0.0) as u32;
        }
        (total, any)
    }

    /// Updates track `id` with its assigned plot; false if the filter could
    /// not take it (the caller then starts a new track from the plot).
    fn apply_update(
        &mut self,
        id: u64,
        cp: &CorrectedPlot,
        ev: &PairEval,
        out: &mut Outputs<'_>,
    ) -> Result<bool, SinkError> {
        let lin = match out.feedback.track_correction(id, cp.plot.sensor) {
            Some([dr, dc]) => Linearized {
                nu: ev.lin.nu - Vector2::new(dr, dc / cp.range_m),
                ..ev.lin
            },
            None => ev.lin,
        };
        let Some(imm) = Imm::update(&ev.pred, &lin) else {
            return Ok(false);
        };
        let cfg = &self.cfg;
        let pred_xy = Vector2::new(ev.pred.xc[0], ev.pred.xc[1]);
        let (prev_misses, _) = {
            let tr = &self.tracks[&id];
            self.misses(tr, cp.time_ns, &pred_xy)
        };
        let (plot_xy, jp, dxy_dh) =
            self.project(cp.plot.sensor, cp.range_m, cp.azimuth_rad, ev.alt_m);
        let s_dev = pos_cov(&ev.pred.pc) + jp * ev.lin.r * jp.transpose();
        let dx = pred_xy - plot_xy;
        let maneuvering = imm.mu[1] > cfg.maneuver_threshold;
        let (m_multi, m_primary) = (cfg.confirm_m_multi_sensor, cfg.confirm_m_primary);
        let m_need = cfg.confirm_m;
        let max_speed = cfg.max_speed_mps;
        let (q_alt, sig_c) = (cfg.q_altitude, cfg.mode_c_sigma_m);

        let tr = self.tracks.get_mut(&id).expect("assigned track is live");
        (tr.xc, tr.sig_pos, tr.sig_vel) = summary_of(&imm);
        tr.imm = imm;
        if let Some(h) = cp.plot.height_m {
            let adt = (cp.time_ns - tr.alt_time_ns) as f64 * 1e-9;
            tr.alt.update(adt, q_alt, h, sig_c);
            tr.alt_time_ns = cp.time_ns;
        }
        if cp.plot.mode_s.is_some() {
            tr.mode_s = cp.plot.mode_s;
        }
        if cp.plot.mode3a.is_some() {
            tr.mode3a = cp.plot.mode3a;
        }
        tr.missed_before += prev_misses;
        tr.hits += 1;
        tr.time_ns = tr.time_ns.max(cp.time_ns);
        // Checked again at the next maintenance (one entry however many
        // updates come before it).
        if tr.check_ns != CHECK_NEXT_TICK {
            tr.check_ns = CHECK_NEXT_TICK;
            self.checks.push(Reverse((CHECK_NEXT_TICK, id)));
        }
        match tr
            .sensors
            .binary_search_by_key(&cp.plot.sensor, |&(s, _)| s)
        {
            Ok(k) => tr.sensors[k].1 = cp.time_ns,
            Err(k) => tr.sensors.insert(k, (cp.plot.sensor, cp.time_ns)),
        }
        tr.secondary |= has_secondary(&cp.plot);
        let would_confirm = !tr.confirmed
            && if tr.secondary {
                tr.hits >= m_need || (tr.hits >= m_multi && tr.sensors.len() >= 2)
            } else {
                tr.hits >= m_primary
            }
            // Clutter strung together often moves faster than aircraft.
            && xc_speed(&tr.imm) <= max_speed;
        // A tentative track on top of a confirmed one that could be the same
        // aircraft is its shadow (plots gated out of the confirmed track at a
        // manoeuvre's onset, say): it stays tentative, and dies unless the
        // confirmed track does.
        let newly_confirmed = would_confirm && !self.shadows_confirmed(id, cp.time_ns);
        let tr = self.tracks.get_mut(&id).expect("assigned track is live");
        if newly_confirmed {
            tr.confirmed = true;
        }
        let confirmed = tr.confirmed;
        if confirmed {
            let dup = self.confirmed.get(&id).and_then(|c| c.dup);
            let tr = &self.tracks[&id];
            self.confirmed.insert(id, ConfirmedSummary::of(tr, dup));
        }
        let tr = &self.tracks[&id];
        let (xc, _) = tr.imm.combined();
        let baro = if tr.alt.measured {
            dxy_dh
        } else {
            Vector2::zeros()
        };

        out.feedback.observe(&Observation {
            track_id: id,
            sensor: cp.plot.sensor,
            time_ns: cp.time_ns,
            plot_range_m: cp.range_m,
            plot_azimuth_rad: cp.azimuth_rad,
            predicted_range_m: ev.predicted_range_m,
            predicted_azimuth_rad: ev.predicted_azimuth_rad,
            dx: [dx[0], dx[1]],
            cov: [s_dev[(0, 0)], s_dev[(0, 1)], s_dev[(1, 0)], s_dev[(1, 1)]],
            track_xy: [xc[0], xc[1]],
            velocity: [xc[2], xc[3]],
            dxy_dheight: [baro[0], baro[1]],
            maneuvering,
            confirmed,
            reported: ReportedPlot {
                time_ns: cp.plot.time_ns,
                range_m: cp.plot.range_m,
                azimuth_rad: cp.plot.azimuth_deg.to_radians(),
                mode_c_m: cp.plot.height_m,
                alt_m: ev.alt_m,
                alt_measured: cp.plot.height_m.is_some() || tr.alt.measured,
            },
        });
        let row = self.track_row(id, cp);
        out.sink.track(&row)?;
        let assoc = AssociationRow {
            plot_id: cp.plot.plot_id,
            sensor: cp.plot.sensor,
            time_ns: cp.time_ns,
            track_id: Some(id),
            outcome: Outcome::Associated,
            distance2: Some(ev.d2),
        };
        let resid = ResidualRow {
            plot_id: cp.plot.plot_id,
            track_id: id,
            sensor: cp.plot.sensor,
            time_ns: cp.time_ns,
            dx_m: dx[0],
            dy_m: dx[1],
            d_range_m: -ev.lin.nu[0],
            d_azimuth_deg: (-ev.lin.nu[1]).to_degrees(),
            s_xx: s_dev[(0, 0)],
            s_xy: s_dev[(0, 1)],
            s_yy: s_dev[(1, 1)],
            range_m: cp.range_m,
            azimuth_deg: cp.azimuth_rad.to_degrees(),
            maneuvering,
        };
        if newly_confirmed {
            self.counts.confirmed_tracks += 1;
            self.flush_pending(id, None, out)?;
        }
        if confirmed {
            self.emit_assoc(assoc, out)?;
            out.sink.residual(&resid)?;
        } else {
            let tr = self.tracks.get_mut(&id).expect("live");
            tr.pending_assoc.push(assoc);
            tr.pending_resid.push(resid);
        }
        // Its entry from before the update stays until the rebuild: a
        // superset, which the pre-gate filters.
        self.index_until_rebuild(id, cp.time_ns);
        Ok(true)
    }

    /// Whether tentative track `id` duplicates a live confirmed track at
    /// `now_ns`: codes that do not conflict and a position difference
    /// within the association gate (`gate_chi2`, on the sum of both
    /// position covariances and the gate's systematic range allowance in
    /// each axis: a confirmed track lagging in a turn is what lets the
    /// shadow start).
    fn shadows_confirmed(&mut self, id: u64, now_ns: i64) -> bool {
        let Some(a) = self.tracks.get(&id) else {
            return false;
        };
        let (xa, pa) = a.imm.combined();
        let pa = pos_cov(&pa);
        let r = (self.cfg.gate_chi2 * lambda_max(&pa)).sqrt() * 2.0 + 2000.0;
        let mut cands = std::mem::take(&mut self.cands);
        self.grid.query(xa[0], xa[1], r, &mut cands);
        let found = cands.iter().any(|&b_id| {
            let Some(b) = self.tracks.get(&b_id) else {
                return false;
            };
            if b_id == id || !b.confirmed || codes_conflict_tracks(a, b) {
                return false;
            }
            let dt = (now_ns - b.time_ns) as f64 * 1e-9;
            let pred = b.imm.predict(dt, &self.params);
            let d = Vector2::new(xa[0] - pred.xc[0], xa[1] - pred.xc[1]);
            let slack = Matrix2::identity() * (self.gate_sys[0] * self.gate_sys[0]);
            match (pa + pos_cov(&pred.pc) + slack).try_inverse() {
                Some(inv) => (d.transpose() * inv * d)[(0, 0)] < self.cfg.gate_chi2,
                None => false,
            }
        });
        self.cands = cands;
        found
    }

    /// A live confirmed track carrying the plot's identity (its Mode S
    /// address; or, when the plot has none, its Mode 3/A code without a
    /// Mode S conflict) whose prediction lies within `identity_gate_m` of
    /// the plot; returns the normalised distance squared to the nearest
    /// (distance over the gate, squared), for the association row.
    fn identity_match(&mut self, cp: &CorrectedPlot) -> Option<f64> {
        let p = &cp.plot;
        if p.mode_s.is_none() && p.mode3a.is_none() {
            return None;
        }
        let info = &self.geo.sensors[p.sensor as usize];
        let alt = p.height_m.unwrap_or(self.cfg.default_altitude_m);
        let alt = Self::feasible_alt(info, cp.range_m, alt);
        let (xy, _, _) = self.project(p.sensor, cp.range_m, cp.azimuth_rad, alt);
        if !(xy[0].is_finite() && xy[1].is_finite()) {
            return None;
        }
        let gate = self.cfg.identity_gate_m;
        let mut cands = std::mem::take(&mut self.cands);
        self.grid.query(xy[0], xy[1], gate, &mut cands);
        let mut best: Option<f64> = None;
        for &id in &cands {
            let Some(tr) = self.tracks.get(&id) else {
                continue;
            };
            let same = match (tr.mode_s, p.mode_s) {
                (Some(a), Some(b)) => a == b,
                (_, Some(_)) => false,
                (_, None) => matches!((tr.mode3a, p.mode3a), (Some(a), Some(b)) if a == b),
            };
            if !tr.confirmed || !same {
                continue;
            }
            let dt = ((cp.time_ns - tr.time_ns) as f64 * 1e-9).max(0.0);
            let d = (line_at(&tr.xc, dt) - xy).norm();
            if d <= gate {
                let d2 = (d / gate).powi(2);
                best = Some(best.map_or(d2, |b: f64| b.min(d2)));
            }
        }
        self.cands = cands;
        best
    }

    /// Writes a track's held-back rows: as they are (`as_clutter` None) or
    /// as clutter without a track (residuals dropped).
    fn flush_pending(
        &mut self,
        id: u64,
        as_clutter: Option<()>,
        out: &mut Outputs<'_>,
    ) -> Result<(), SinkError> {
        let (assoc, resid) = match self.tracks.get_mut(&id) {
            Some(tr) => (
                std::mem::take(&mut tr.pending_assoc),
                std::mem::take(&mut tr.pending_resid),
            ),
            None => return Ok(()),
        };
        for mut a in assoc {
            if as_clutter.is_some() {
                a.track_id = None;
                // A code conflict stays one: it says more than "clutter".
                if a.outcome != Outcome::Conflict {
                    a.outcome = Outcome::Clutter;
                }
            }
            self.emit_assoc(a, out)?;
        }
        if as_clutter.is_none() {
            for r in &resid {
                out.sink.residual(r)?;
            }
        }
        Ok(())
    }

    fn track_row(&self, id: u64, cp: &CorrectedPlot) -> TrackRow {
        let tr = &self.tracks[&id];
        let (xc, pc) = tr.imm.combined();
        let adt = (cp.time_ns - tr.alt_time_ns) as f64 * 1e-9;
        let (alt, _) = tr.alt.predict(adt, self.cfg.q_altitude);
        let (lat, lon) = self
            .geo
            .plane
            .geodetic_from_plane(&Vector2::new(xc[0], xc[1]));
        TrackRow {
            track_id: id,
            time_ns: cp.time_ns,
            x_m: xc[0],
            y_m: xc[1],
            vx_mps: xc[2],
            vy_mps: xc[3],
            alt_m: alt[0],
            alt_rate_mps: alt[1],
            p_xx: pc[(0, 0)],
            p_xy: pc[(0, 1)],
            p_yy: pc[(1, 1)],
            p_vxvx: pc[(2, 2)],
            p_vyvy: pc[(3, 3)],
            mode_cv: tr.imm.mu[0],
            mode_turn: tr.imm.mu[1],
            sensor: cp.plot.sensor,
            plot_id: cp.plot.plot_id,
            confirmed: tr.confirmed,
            lat_deg: lat,
            lon_deg: lon,
            mode3a: tr.mode3a,
            mode_s: tr.mode_s,
        }
    }

    /// Starts a tentative track from one plot.
    fn initiate(
        &mut self,
        cp: &CorrectedPlot,
        outcome: Outcome,
        out: &mut Outputs<'_>,
    ) -> Result<(), SinkError> {
        if outcome == Outcome::Initiated {
            if let Some(d) = self.identity_match(cp) {
                // The plot of a confirmed track's aircraft that fell outside
                // its gate (a manoeuvre's onset, a near-overhead pass): a new
                // track would only shadow it and take its plots.
                return self.emit_untracked(cp, Outcome::GatedOut, Some(d), out);
            }
        }
        let cfg = &self.cfg;
        let info = &self.geo.sensors[cp.plot.sensor as usize];
        let (alt, alt_m, var_h) = match cp.plot.height_m {
            Some(h) => {
                let mut a =
                    AltFilter::unknown(cfg.default_altitude_m, cfg.default_altitude_sigma_m);
                a.update(0.0, cfg.q_altitude, h, cfg.mode_c_sigma_m);
                (a, h, cfg.mode_c_sigma_m * cfg.mode_c_sigma_m)
            }
            // Projected at the default height; the height uncertainty
            // enters when another sensor's plot is compared (`evaluate`).
            None => (
                AltFilter::unknown(cfg.default_altitude_m, cfg.default_altitude_sigma_m),
                cfg.default_altitude_m,
                0.0,
            ),
        };
        let alt_m = Self::feasible_alt(info, cp.range_m, alt_m);
        let (xy, j, _) = self.project(cp.plot.sensor, cp.range_m, cp.azimuth_rad, alt_m);
        let r = Self::meas_cov(info, cp, alt_m, var_h);
        let pp = j * r * j.transpose();
        let sigma = lambda_max(&pp).sqrt();
        if !(xy[0].is_finite() && xy[1].is_finite() && sigma <= cfg.max_position_sigma_m) {
            // Too vague to start anything (a primary plot right over the
            // sensor, say): it stays clutter.
            return self.emit_untracked(
                cp,
                if outcome == Outcome::Conflict {
                    Outcome::Conflict
                } else {
                    Outcome::Clutter
                },
                None,
                out,
            );
        }
        let mut p = Matrix4::zeros();
        p.fixed_view_mut::<2, 2>(0, 0).copy_from(&pp);
        let sv = cfg.init_velocity_sigma_mps * cfg.init_velocity_sigma_mps;
        p[(2, 2)] = sv;
        p[(3, 3)] = sv;
        let imm = Imm::new(
            Vector4::new(xy[0], xy[1], 0.0, 0.0),
            p,
            [0.5, 0.5],
            &self.params,
        );
        let id = self.next_id;
        self.next_id += 1;
        let confirmed = if has_secondary(&cp.plot) {
            cfg.confirm_m <= 1
        } else {
            cfg.confirm_m_primary <= 1
        };
        let (xc, sig_pos, sig_vel) = summary_of(&imm);
        self.tracks.insert(
            id,
            Track {
                imm,
                xc,
                sig_pos,
                sig_vel,
                alt,
                alt_time_ns: cp.time_ns,
                time_ns: cp.time_ns,
                confirmed,
                secondary: has_secondary(&cp.plot),
                hits: 1,
                missed_before: 0,
                sensors: vec![(cp.plot.sensor, cp.time_ns)],
                mode3a: cp.plot.mode3a,
                mode_s: cp.plot.mode_s,
                check_ns: CHECK_NEXT_TICK,
                pending_assoc: Vec::new(),
                pending_resid: Vec::new(),
            },
        );
        self.index_until_rebuild(id, cp.time_ns);
        self.checks.push(Reverse((CHECK_NEXT_TICK, id)));
        self.counts.tracks += 1;
        if confirmed {
            self.counts.confirmed_tracks += 1;
            let summary = ConfirmedSummary::of(&self.tracks[&id], None);
            self.confirmed.insert(id, summary);
        }
        let row = self.track_row(id, cp);
        out.sink.track(&row)?;
        let assoc = AssociationRow {
            plot_id: cp.plot.plot_id,
            sensor: cp.plot.sensor,
            time_ns: cp.time_ns,
            track_id: Some(id),
            outcome,
            distance2: None,
        };
        if confirmed {
            self.emit_assoc(assoc, out)?;
        } else {
            self.tracks
                .get_mut(&id)
                .expect("live")
                .pending_assoc
                .push(assoc);
        }
        Ok(())
    }

    /// `sigma_bound` of `tr`'s prediction `dt_s` ahead.
    fn sigma_bound(&self, tr: &Track, dt_s: f64) -> f64 {
        sigma_bound(tr.sig_pos, tr.sig_vel, self.cfg.q_maneuver, dt_s)
    }

    /// Registers `tr` in the spatial index for plots up to `horizon_s`
    /// after `from_ns`: a disc that covers the association pre-gate's track
    /// part (centre on the straight-line extrapolation, radius from
    /// `sigma_bound`) at every time in that window; the plot's own extent
    /// is added at query time. A plot the pre-gate passes therefore always
    /// finds the track, without predicting it.
    fn index_track(&mut self, id: u64, from_ns: i64, horizon_s: f64) {
        let Some(tr) = self.tracks.get(&id) else {
            return;
        };
        let dt0 = ((from_ns - tr.time_ns) as f64 * 1e-9).max(0.0);
        let mid = dt0 + 0.5 * horizon_s;
        let end = dt0 + horizon_s;
        let r = 0.5 * speed_of(&tr.xc) * horizon_s
            + self.cfg.gate_chi2.sqrt() * self.sigma_bound(tr, end)
            // The pre-gate's fixed allowance and a metre for rounding.
            + 51.0;
        let c = line_at(&tr.xc, mid);
        self.grid.insert_disc(id, c[0], c[1], r);
    }

    /// Indexes a track just started or updated at `t_ns` until the next
    /// rebuild of the index.
    fn index_until_rebuild(&mut self, id: u64, t_ns: i64) {
        let left = if self.next_index_ns == i64::MIN {
            // Before the first maintenance, which comes within a second of
            // the first plot.
            1.0
        } else {
            self.next_index_ns.saturating_sub(t_ns).max(0) as f64 * 1e-9
        };
        self.index_track(id, t_ns, left + self.batch_slack_s);
    }

    /// A lower bound of the first maintenance tick after `now_ns` at which
    /// `tr`, not updated meanwhile, could be deleted: every deletion
    /// condition is a step function of time (coasting limit, each sensor's
    /// expiry and miss count) except coverage, which can change no sooner
    /// than the straight line reaches a sensor's range limit, and vagueness,
    /// whose sigma bound grows monotonically. Event times are taken a
    /// millisecond early against rounding; a check that finds nothing just
    /// schedules the next.
    fn next_check(&self, tr: &Track, now_ns: i64, xy: &Vector2<f64>, over_bound: bool) -> i64 {
        const EARLY_NS: f64 = 1e6;
        let soon = now_ns.saturating_add(1);
        if over_bound {
            // Vague unless the exact prediction says otherwise: every tick.
            return soon;
        }
        let t0 = tr.time_ns as f64;
        let max_coast = self.cfg.max_coast_s;
        let mut next = t0 + max_coast * 1e9;
        let k = self.cfg.delete_misses as f64;
        let speed = speed_of(&tr.xc);
        for &(s, last) in &tr.sensors {
            let info = &self.geo.sensors[s as usize];
            let scan = info.scan_period_s;
            let expiry = last as f64 + (k + 0.5) * scan * 1e9;
            if lapsed(now_ns, last, scan, k) {
                continue; // for good (without an update)
            }
            next = next.min(expiry);
            if let Some(maxr) = info.max_range_m {
                let d = (xy - info.geom.site_xy).norm();
                if speed > 0.0 {
                    next = next.min(now_ns as f64 + (d - maxr).abs() / speed * 1e9);
                }
            }
            let step = (miss_phase(now_ns, tr.time_ns, scan).floor() + 1.0).max(1.0);
            next = next.min(t0 + (step + 0.5) * scan * 1e9);
        }
        // Vagueness: the first dt at which the bound passes the limit.
        let limit = self.cfg.max_position_sigma_m;
        if self.sigma_bound(tr, max_coast) > limit {
            let (mut lo, mut hi) = (((now_ns - tr.time_ns) as f64 * 1e-9).max(0.0), max_coast);
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                if self.sigma_bound(tr, mid) > limit {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            next = next.min(t0 + lo * 1e9);
        }
        let next = next - EARLY_NS;
        if next.is_finite() && next > now_ns as f64 {
            (next as i64).max(soon)
        } else {
            soon
        }
    }

    /// Once a second of plot time: deletes tracks that missed too many
    /// expected detections (or coasted too long), rebuilds the spatial index
    /// for the next second, and merges duplicates.
    ///
    /// Nothing here needs a full IMM prediction of every track (which was
    /// most of the replay's filter arithmetic: ~6 k live tracks predicted
    /// every second against ~1 k plots): coverage is judged at the
    /// straight-line extrapolation, vagueness through the pre-gate's sigma
    /// bound (predicting only when the bound exceeds the limit), the index
    /// from that bound, and duplicates are predicted only for pairs close
    /// enough to be one.
    pub fn maintain(&mut self, now_ns: i64, out: &mut Outputs<'_>) -> Result<(), SinkError> {
        let max_coast_ns = (self.cfg.max_coast_s * 1e9) as i64;
        let max_sigma = self.cfg.max_position_sigma_m;
        // Only the tracks whose deletion could be due (see `next_check`),
        // in id order as a pass over all of them would take them.
        let mut due = std::mem::take(&mut self.ids);
        due.clear();
        if self.cfg.reference_maintenance {
            due.extend(self.tracks.keys().copied());
        }
        while let Some(&Reverse((t, id))) = self.checks.peek() {
            if t > now_ns {
                break;
            }
            self.checks.pop();
            if self.tracks.get(&id).is_some_and(|tr| tr.check_ns == t) {
                due.push(id);
            }
        }
        due.sort_unstable();
        due.dedup();
        let mut doomed = Vec::new();
        for &id in &due {
            let tr = &self.tracks[&id];
            let dt = ((now_ns - tr.time_ns) as f64 * 1e-9).max(0.0);
            let xy = line_at(&tr.xc, dt);
            let (m, any) = self.misses(tr, now_ns, &xy);
            let bound = self.sigma_bound(tr, dt);
            // A NaN bound also takes the exact path.
            let vague = (bound > max_sigma || bound.is_nan()) && {
                let p = tr.imm.predict(dt, &self.params);
                let sp = lambda_max(&pos_cov(&p.pc)).sqrt();
                sp.is_nan() || sp > max_sigma
            };
            let dead = now_ns - tr.time_ns > max_coast_ns
                || vague
                || !any
                || if tr.confirmed {
                    m >= self.cfg.delete_misses
                } else {
                    let n = if tr.secondary {
                        self.cfg.confirm_n
                    } else {
                        self.cfg.confirm_n_primary
                    };
                    tr.hits + tr.missed_before + m >= n
                };
            if dead {
                doomed.push(id);
            } else {
                let next = self.next_check(tr, now_ns, &xy, bound > max_sigma);
                self.tracks.get_mut(&id).expect("live").check_ns = next;
                self.checks.push(Reverse((next, id)));
            }
        }
        self.ids = due;
        for id in doomed {
            self.delete(id, false, out)?;
        }
        if now_ns >= self.next_index_ns {
            // Every INDEX_REBUILD_S: entries then cover that long, and a
            // track started or updated in between adds its own entry
            // (`index_until_rebuild`). Rebuilding every second was a tenth
            // of the replay's time.
            let every_s = if self.cfg.reference_maintenance {
                1.0
            } else {
                INDEX_REBUILD_S
            };
            self.next_index_ns = now_ns + (every_s * 1e9) as i64;
            self.grid.clear();
            let mut ids = std::mem::take(&mut self.ids);
            ids.clear();
            ids.extend(self.tracks.keys().copied());
            let horizon = every_s + self.batch_slack_s;
            for &id in &ids {
                self.index_track(id, now_ns, horizon);
            }
            self.ids = ids;
        }
        self.merge_duplicates(now_ns, out)
    }

    /// Marks confirmed tracks whose predictions at `now_ns` are within
    /// `merge_chi2` of an older confirmed track (codes not conflicting), and
    /// merges those that were so on `merge_checks` checks in a row. Pairs
    /// are found through an index of the confirmed tracks' straight-line
    /// positions, each with a reach that bounds how far its prediction can
    /// be from there and still pass: the marginal position distance never
    /// exceeds the joint one, so |d_pos| < sqrt(chi2) (sigma_a + sigma_b),
    /// and the IMM mean departs from the straight line by at most
    /// speed x turn rate x dt^2 / 2 (turn rates up to `MERGE_TURN_RATE`).
    fn merge_duplicates(&mut self, now_ns: i64, out: &mut Outputs<'_>) -> Result<(), SinkError> {
        /// rad/s: 6 deg/s, twice a standard-rate turn.
        const MERGE_TURN_RATE: f64 = 0.105;
        let chi = self.cfg.merge_chi2.sqrt();
        // Confirmed tracks in id order: (id, straight-line position, reach).
        let mut conf: Vec<(u64, Vector2<f64>, f64)> = Vec::new();
        let q = self.cfg.q_maneuver;
        for (&id, c) in &self.confirmed {
            let dt = ((now_ns - c.time_ns) as f64 * 1e-9).max(0.0);
            let reach = chi * sigma_bound(c.sig_pos, c.sig_vel, q, dt)
                + 0.5 * speed_of(&c.xc) * MERGE_TURN_RATE * dt * dt
                + 100.0;
            conf.push((id, line_at(&c.xc, dt), reach));
        }
        self.merge_grid.clear();
        for &(id, xy, r) in &conf {
            self.merge_grid.insert_disc(id, xy[0], xy[1], r);
        }
        // Exact predictions, made once per track and only for close pairs.
        let mut predicted: Vec<Option<(Vector4<f64>, Matrix4<f64>)>> = vec![None; conf.len()];
        let params = self.params;
        let predict = |tr: &Track| {
            let p = tr.imm.predict((now_ns - tr.time_ns) as f64 * 1e-9, &params);
            (p.xc, p.pc)
        };
        let mut found: BTreeMap<u64, u64> = BTreeMap::new(); // younger -> older
        let mut cands = std::mem::take(&mut self.cands);
        for (ia, &(a_id, pa_lin, ra)) in conf.iter().enumerate() {
            let a = &self.confirmed[&a_id];
            self.merge_grid.query(pa_lin[0], pa_lin[1], ra, &mut cands);
            for &b_id in cands.iter().filter(|&&b| b > a_id) {
                if found.contains_key(&b_id) {
                    continue;
                }
                let b = &self.confirmed[&b_id];
                if codes_differ((a.mode_s, a.mode3a), (b.mode_s, b.mode3a)) {
                    continue;
                }
                let ib = conf
                    .binary_search_by_key(&b_id, |c| c.0)
                    .expect("indexed tracks are confirmed and live");
                let (_, pb_lin, rb) = conf[ib];
                if (pa_lin - pb_lin).norm() >= ra + rb {
                    continue;
                }
                let (xa, pa) = *predicted[ia].get_or_insert_with(|| predict(&self.tracks[&a_id]));
                let (xb, pb) = *predicted[ib].get_or_insert_with(|| predict(&self.tracks[&b_id]));
                let d = xa - xb;
                let Some(inv) = (pa + pb).try_inverse() else {
                    continue;
                };
                let d2 = (d.transpose() * inv * d)[(0, 0)];
                if d2 < self.cfg.merge_chi2 {
                    found.insert(b_id, a_id);
                }
            }
        }
        self.cands = cands;
        let mut merged = Vec::new();
        // Only confirmed tracks are ever found (or marked) as duplicates.
        for (&id, tr) in self.confirmed.iter_mut() {
            match found.get(&id) {
                Some(&older) => {
                    let n = match tr.dup {
                        Some((o, n)) if o == older => n + 1,
                        _ => 1,
                    };
                    tr.dup = Some((older, n));
                    if n >= self.cfg.merge_checks {
                        merged.push(id);
                    }
                }
                None => tr.dup = None,
            }
        }
        for id in merged {
            self.delete(id, true, out)?;
        }
        Ok(())
    }

    fn delete(&mut self, id: u64, merged: bool, out: &mut Outputs<'_>) -> Result<(), SinkError> {
        let confirmed = match self.tracks.get(&id) {
            Some(t) => t.confirmed,
            None => return Ok(()),
        };
        self.flush_pending(id, if confirmed { None } else { Some(()) }, out)?;
        self.tracks.remove(&id);
        self.confirmed.remove(&id);
        if merged {
            self.counts.merged_tracks += 1;
        } else {
            self.counts.deleted_tracks += 1;
        }
        out.feedback.track_ended(id);
        Ok(())
    }

    /// End of the data: every live track ends; a tentative track's rows are
    /// written as they are (unresolved, not proven clutter).
    pub fn finish(&mut self, out: &mut Outputs<'_>) -> Result<(), SinkError> {
        let ids: Vec<u64> = self.tracks.keys().copied().collect();
        for id in ids {
            self.flush_pending(id, None, out)?;
            self.tracks.remove(&id);
            self.confirmed.remove(&id);
            out.feedback.track_ended(id);
        }
        Ok(())
    }
}
