//! Data collection inside the replay (Konle step 1): per (track, sensor)
//! low-passed deviation states, the per-sensor coverage cells of the
//! normalised polar residuals and the per-pair time-difference statistics
//! aggregated over tracks.
//!
//! Everything is stored in a *correction-invariant* form: the correction
//! that was applied to a plot is added back before a deviation is filtered,
//! and the coefficients that map any later correction into the same
//! quantity are filtered alongside. Re-referencing the statistics to the
//! corrections now in force is then exact and linear, so the feedback loop
//! never integrates stale residuals (that is what keeps it free of
//! oscillation). Knows nothing of the solver, the fit or files.

use super::lowpass::{decay, LowPass};
use crate::model::{Observation, PlotCorrection, SensorIdx};
use crate::util::IntHasher;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::hash::BuildHasherDefault;

/// Number of parameters per sensor: range offset (m), range gain (ppm),
/// azimuth bias (rad), Mode C height error (m, a nuisance: estimated, never
/// applied to plots), minus the clock offset (s). A sensor's biases move
/// its plots in the plane by `sum_k P_k coef_k` with the coefficient vectors
/// `u_r`, `1e-6 r u_r`, `r u_c`, `d(xy)/d(height)`, `v`.
pub(super) const NPAR: usize = 5;
/// The spatial parameters are the first `NSPATIAL`.
pub(super) const NSPATIAL: usize = 4;
/// Index of the Mode C height nuisance.
pub(super) const HEIGHT: usize = 3;
/// Index of (minus) the clock offset.
pub(super) const TIME: usize = 4;
/// Layout of the per (track, sensor) time filter: the along-track time
/// deviation, the coefficients of the spatial parameters, the along-track
/// shift of one sigma of an unknown height (s).
const TH: usize = 1 + NSPATIAL;
const TN: usize = TH + 1;
/// Layout of the per (track, sensor) deviation filter: deviation (2), the
/// coefficient vectors (2 each), the covariance (3), the plane shift of one
/// sigma of an unknown height (2).
const ZCOV: usize = 2 + 2 * NPAR;
const ZH: usize = ZCOV + 3;
const ZN: usize = ZH + 2;

/// A sensor's correction as the parameter vector of the coefficients.
pub(super) fn param_vector(
    dr: f64,
    gain_ppm: f64,
    az_rad: f64,
    height_m: f64,
    time_s: f64,
) -> [f64; NPAR] {
    [dr, gain_ppm, az_rad, height_m, -time_s]
}

/// What a correction in force did to a plot (the height nuisance is never
/// applied: the tracker uses Mode C as reported).
pub(super) fn applied_vector(c: &PlotCorrection) -> [f64; NPAR] {
    param_vector(
        c.range_offset_m,
        c.range_gain_ppm,
        c.azimuth_bias_rad,
        0.0,
        c.time_offset_ns as f64 * 1e-9,
    )
}

/// Which observations the collector uses and how it bins them (a section
/// of `BiasConfig`, flattened into its `bias` object).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct CollectRules {
    /// Memory of the per (track, sensor) deviation filters, s (default 30:
    /// a few scans of every sensor, short enough that the track has not
    /// turned much).
    pub tau_track_s: f64,
    /// Range bin of the coverage cells, m (default 20000).
    pub range_bin_m: f64,
    /// Azimuth bin of the coverage cells, deg (default 15).
    pub azimuth_bin_deg: f64,
    /// Height band of the coverage cells, m above the site (default 3000).
    pub height_bin_m: f64,
    /// Another sensor's state on a track older than this is not used as a
    /// reference, s (default 30).
    pub max_state_age_s: f64,
    /// Minimum decayed sample count of a partner state (default 1.5).
    pub min_state_count: f64,
    /// Slower targets give no time statistics, m/s (default 30).
    pub min_speed_mps: f64,
    /// Minimum sin^2 of the angle between track velocity and line of sight
    /// for a time sample; the weight is multiplied by it (radial legs
    /// confuse a clock error with a range offset). Default 0.05.
    pub min_geometry: f64,
    /// Leave manoeuvring observations out of the spatial statistics too
    /// (default true; they are always out of the time statistics).
    pub spatial_skip_maneuvering: bool,
    /// Use tentative tracks' observations (default false).
    pub use_tentative: bool,
}

impl Default for CollectRules {
    fn default() -> Self {
        CollectRules {
            tau_track_s: 30.0,
            range_bin_m: 20_000.0,
            azimuth_bin_deg: 15.0,
            height_bin_m: 3000.0,
            max_state_age_s: 30.0,
            min_state_count: 1.5,
            min_speed_mps: 30.0,
            min_geometry: 0.05,
            spatial_skip_maneuvering: true,
            use_tentative: false,
        }
    }
}

/// One sensor's state on one track.
#[derive(Debug, Clone, Default)]
pub(crate) struct SensorTrackState {
    /// Sample-count low-pass of `[z(2), u_r(2), 1e-6 r u_r(2), r u_c(2),
    /// dxy/dh(2), v(2), cov_xx, cov_xy, cov_yy, height sigma shift(2)]`
    /// where z = predicted - plot with the applied correction added back.
    pub z: LowPass<ZN>,
    /// Information-weighted low-pass of `[dt_raw, a_dr, a_gain, a_az, a_h,
    /// dt_height_sigma]`: the along-track time deviation, the coefficients
    /// that map spatial corrections into it, and an unknown height's shift.
    pub dt: LowPass<TN>,
    /// Track-specific residual after the corrections in force (plot minus
    /// the other sensors' mean, radial and cross-range, m), and the
    /// per-sample noise variance of each component (m^2): the residual's
    /// own variance is about that over the decayed count.
    pub resid: LowPass<4>,
    /// Number of partner sensors in the last residual sample.
    pub partners: usize,
    /// Plane rotation from the sensor's local north to plane north here.
    pub phi: f64,
}

/// The sensors' states on one track, in ascending sensor order (the order
/// the partner sums are taken in). A track sees a handful of sensors: a
/// sorted pair of short arrays beats a map's node walk on every plot.
#[derive(Debug, Clone, Default)]
pub(crate) struct SensorStates {
    ids: Vec<SensorIdx>,
    states: Vec<SensorTrackState>,
}

impl SensorStates {
    pub(crate) fn get(&self, s: SensorIdx) -> Option<&SensorTrackState> {
        self.ids.binary_search(&s).ok().map(|k| &self.states[k])
    }

    /// Position of sensor `s`, inserted with a default state if new.
    fn slot(&mut self, s: SensorIdx) -> usize {
        match self.ids.binary_search(&s) {
            Ok(k) => k,
            Err(k) => {
                self.ids.insert(k, s);
                self.states.insert(k, SensorTrackState::default());
                k
            }
        }
    }

    /// (sensor, state) in ascending sensor order.
    pub(crate) fn iter(&self) -> impl Iterator<Item = (SensorIdx, &SensorTrackState)> + '_ {
        self.ids.iter().copied().zip(&self.states)
    }
}

#[derive(Debug, Clone, Default)]
pub(crate) struct TrackState {
    pub sensors: SensorStates,
    /// Sensor pairs (lo < hi) that have had a time sample on this track,
    /// sorted.
    pairs_seen: Vec<(SensorIdx, SensorIdx)>,
    pub last_ns: i64,
}

impl TrackState {
    /// Records the pair; true the first time.
    fn first_pair(&mut self, key: (SensorIdx, SensorIdx)) -> bool {
        match self.pairs_seen.binary_search(&key) {
            Ok(_) => false,
            Err(k) => {
                self.pairs_seen.insert(k, key);
                true
            }
        }
    }
}

/// Per partner sensor sums of one cell component, in ascending sensor
/// order (the order `current_mean` adds them in, as the map it replaces
/// did): one sorted array, so the per-observation decay and the per-update
/// means walk one contiguous block.
#[derive(Debug, Clone, Default)]
pub(crate) struct CrossSums {
    entries: Vec<(SensorIdx, [f64; NPAR])>,
}

impl CrossSums {
    /// (partner, sums) in ascending partner order.
    pub(crate) fn iter(&self) -> impl Iterator<Item = (SensorIdx, &[f64; NPAR])> + '_ {
        self.entries.iter().map(|(j, v)| (*j, v))
    }

    pub(crate) fn keys(&self) -> impl Iterator<Item = SensorIdx> + '_ {
        self.entries.iter().map(|e| e.0)
    }

    pub(crate) fn get(&self, j: SensorIdx) -> Option<&[f64; NPAR]> {
        self.entries
            .binary_search_by_key(&j, |e| e.0)
            .ok()
            .map(|k| &self.entries[k].1)
    }

    /// The sums of partner `j`, searched from position `from` on (callers
    /// add partners in ascending order), inserted as zeros if new; and the
    /// position to search the next partner from.
    fn slot_from(&mut self, j: SensorIdx, from: usize) -> (&mut [f64; NPAR], usize) {
        let k = from + self.entries[from..].partition_point(|e| e.0 < j);
        if k == self.entries.len() || self.entries[k].0 != j {
            self.entries.insert(k, (j, [0.0; NPAR]));
        }
        (&mut self.entries[k].1, k + 1)
    }

    fn scale(&mut self, e: f64) {
        for (_, c) in &mut self.entries {
            c.iter_mut().for_each(|x| *x *= e);
        }
    }
}

/// Decaying weighted sums of one residual component (radial or cross) in a
/// cell: weight, weighted raw residual, weighted own coefficients, weighted
/// partner coefficients per partner sensor, weighted range.
#[derive(Debug, Clone, Default)]
pub(crate) struct CompAcc {
    pub w: f64,
    pub y: f64,
    pub wr: f64,
    pub own: [f64; NPAR],
    pub cross: CrossSums,
}

impl CompAcc {
    fn scale(&mut self, e: f64) {
        self.w *= e;
        self.y *= e;
        self.wr *= e;
        self.own.iter_mut().for_each(|x| *x *= e);
        self.cross.scale(e);
    }

    /// Weighted mean of the residual re-referenced to the parameter vectors
    /// `params` (indexed by sensor), for sensor `own`.
    pub(crate) fn current_mean(&self, own: SensorIdx, params: &[[f64; NPAR]]) -> f64 {
        if self.w.is_nan() || self.w <= 0.0 {
            return 0.0;
        }
        let p = &params[own as usize];
        let mut s = self.y - dot(&self.own, p);
        for (j, c) in self.cross.iter() {
            s += dot(c, &params[j as usize]);
        }
        s / self.w
    }

    /// Regressors of the sensor's own bias parameters (cell means).
    pub(crate) fn regressors(&self) -> [f64; NPAR] {
        let mut r = self.own;
        if self.w > 0.0 {
            r.iter_mut().for_each(|x| *x /= self.w);
        }
        r
    }

    pub(crate) fn mean_range(&self) -> f64 {
        if self.w > 0.0 {
            self.wr / self.w
        } else {
            0.0
        }
    }
}

/// One coverage cell of one sensor.
#[derive(Debug, Clone, Default)]
pub(crate) struct Cell {
    pub radial: CompAcc,
    pub cross: CompAcc,
    /// Decayed sample count.
    pub n: f64,
    /// Samples ever added.
    pub count: u64,
    pub last_ns: i64,
}

impl Cell {
    fn decay_to(&mut self, t_ns: i64, tau_s: f64) {
        if self.count > 0 {
            let e = decay(self.last_ns, t_ns, tau_s);
            if e < 1.0 {
                self.radial.scale(e);
                self.cross.scale(e);
                self.n *= e;
            }
        }
        self.last_ns = self.last_ns.max(t_ns);
    }

    /// One plot's sample of both components, after decaying the cell to
    /// the plot's time so old and new samples are summed at one epoch.
    #[inline]
    fn add_sample(&mut self, t_ns: i64, tau_s: f64, comps: &[CompSample; 2]) {
        self.decay_to(t_ns, tau_s);
        self.n += 1.0;
        self.count += 1;
        self.radial.add(&comps[0]);
        self.cross.add(&comps[1]);
    }

    /// Adds `other` decayed to `t_ns` into this cell (itself decayed to
    /// `t_ns`): the sums are linear, so a merged cell is exact.
    pub(crate) fn merge_at(&mut self, other: &Cell, t_ns: i64, tau_s: f64) {
        self.decay_to(t_ns, tau_s);
        let e = other.decay_at(t_ns, tau_s);
        let mut o = other.clone();
        o.radial.scale(e);
        o.cross.scale(e);
        for (dst, src) in [(&mut self.radial, &o.radial), (&mut self.cross, &o.cross)] {
            dst.add_sums(src.w, src.y, src.wr, &src.own, src.cross.iter());
        }
        self.n += other.n * e;
        self.count += other.count;
    }

    /// The decay factor a fit at `t_ns` applies to this cell's weights.
    pub(crate) fn decay_at(&self, t_ns: i64, tau_s: f64) -> f64 {
        decay(self.last_ns, t_ns, tau_s)
    }
}

/// Cell key: (range bin, azimuth bin, height band). The height band (0:
/// no barometric height; k >= 1: height above the site in
/// `[(k - 1) h_bin, k h_bin)`) gives the fit the flight-level diversity at
/// one range that separates a Mode C height error (radial deviation
/// growing like tan(elevation)) from a range offset.
pub(super) type CellKey = (u32, u32, u32);

/// Hasher of cell keys (three small integers from our own arithmetic, not
/// adversarial input). Maps hashed with it are never iterated.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct KeyHasher(u64);

impl std::hash::Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u32(u32::from(b));
        }
    }
    fn write_u32(&mut self, v: u32) {
        self.0 = (self.0.rotate_left(21) ^ u64::from(v)).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
}

/// One sensor's cells by key, iterated in ascending key order (as the
/// `BTreeMap` it replaces: the fit's row order depends on it). Cells live
/// in a slab in insertion order, found through a hash index; `order` holds
/// the slab positions sorted by key. A plot's cell is found without a tree
/// walk, and new cells (rare after the first minutes) shift only indices.
#[derive(Debug, Clone, Default)]
pub(crate) struct CellMap {
    cells: Vec<Cell>,
    keys: Vec<CellKey>,
    order: Vec<u32>,
    index: HashMap<CellKey, u32, BuildHasherDefault<KeyHasher>>,
}

impl CellMap {
    /// The cell of `key`, created empty if new.
    pub(crate) fn entry_or_default(&mut self, key: CellKey) -> &mut Cell {
        let slot = match self.index.get(&key) {
            Some(&k) => k as usize,
            None => {
                let k = self.cells.len();
                let at = self.order.partition_point(|&o| self.keys[o as usize] < key);
                self.cells.push(Cell::default());
                self.keys.push(key);
                self.order.insert(at, k as u32);
                self.index.insert(key, k as u32);
                k
            }
        };
        &mut self.cells[slot]
    }

    #[cfg(test)]
    pub(crate) fn get(&self, key: &CellKey) -> Option<&Cell> {
        self.index.get(key).map(|&k| &self.cells[k as usize])
    }

    /// (key, cell) in ascending key order.
    pub(crate) fn iter(&self) -> impl Iterator<Item = (&CellKey, &Cell)> + '_ {
        self.order
            .iter()
            .map(|&k| (&self.keys[k as usize], &self.cells[k as usize]))
    }

    /// Cells in ascending key order.
    pub(crate) fn values(&self) -> impl Iterator<Item = &Cell> + '_ {
        self.order.iter().map(|&k| &self.cells[k as usize])
    }

    #[cfg(test)]
    pub(crate) fn len(&self) -> usize {
        self.cells.len()
    }
}

/// Time-difference statistic of a sensor pair (lo < hi): decaying sums of
/// the weight, the weighted difference `dt_lo - dt_hi` and the weighted
/// spatial coefficients of both sensors.
#[derive(Debug, Clone, Default)]
pub(crate) struct PairAcc {
    pub w: f64,
    pub wd: f64,
    pub a_lo: [f64; NSPATIAL],
    pub a_hi: [f64; NSPATIAL],
    pub common_tracks: u64,
    pub samples: u64,
    pub last_ns: i64,
}

impl PairAcc {
    fn decay_to(&mut self, t_ns: i64, tau_s: f64) {
        if self.samples > 0 {
            let e = decay(self.last_ns, t_ns, tau_s);
            if e < 1.0 {
                self.w *= e;
                self.wd *= e;
                self.a_lo.iter_mut().for_each(|x| *x *= e);
                self.a_hi.iter_mut().for_each(|x| *x *= e);
            }
        }
        self.last_ns = self.last_ns.max(t_ns);
    }

    /// One time-difference sample, after decaying the sums to its time so
    /// they are summed at one epoch; `first` counts the track as common.
    #[inline]
    fn add(&mut self, t_ns: i64, tau_s: f64, p: &PairSample, first: bool) {
        self.decay_to(t_ns, tau_s);
        self.w += p.wp;
        self.wd += p.wp * p.d;
        for k in 0..NSPATIAL {
            self.a_lo[k] += p.wp * p.a_lo[k];
            self.a_hi[k] += p.wp * p.a_hi[k];
        }
        self.samples += 1;
        if first {
            self.common_tracks += 1;
        }
    }

    pub(crate) fn weight_at(&self, t_ns: i64, tau_s: f64) -> f64 {
        self.w * decay(self.last_ns, t_ns, tau_s)
    }

    /// `t_lo - t_hi` re-referenced to the spatial corrections `params`.
    pub(crate) fn current_difference(
        &self,
        lo: SensorIdx,
        hi: SensorIdx,
        params: &[[f64; NPAR]],
    ) -> f64 {
        if self.w.is_nan() || self.w <= 0.0 {
            return 0.0;
        }
        let pl = &params[lo as usize];
        let ph = &params[hi as usize];
        let s = self.wd + dot_spatial(&self.a_lo, pl) - dot_spatial(&self.a_hi, ph);
        s / self.w
    }
}

/// One residual component's contribution of one sample to a cell
/// (`cross` in ascending partner order).
#[derive(Debug, Clone, Default)]
struct CompSample {
    pub w: f64,
    pub y: f64,
    pub wr: f64,
    pub own: [f64; NPAR],
    pub cross: Vec<(SensorIdx, [f64; NPAR])>,
}

impl CompAcc {
    fn add(&mut self, c: &CompSample) {
        let cross = c.cross.iter().map(|(j, v)| (*j, v));
        self.add_sums(c.w, c.y, c.wr, &c.own, cross);
    }

    /// Adds sums term by term; `cross` in ascending partner order (each
    /// partner's slot is searched from the previous one's).
    fn add_sums<'a>(
        &mut self,
        w: f64,
        y: f64,
        wr: f64,
        own: &[f64; NPAR],
        cross: impl Iterator<Item = (SensorIdx, &'a [f64; NPAR])>,
    ) {
        self.w += w;
        self.y += y;
        self.wr += wr;
        for k in 0..NPAR {
            self.own[k] += own[k];
        }
        let mut from = 0;
        for (j, v) in cross {
            let (e, next) = self.cross.slot_from(j, from);
            for k in 0..NPAR {
                e[k] += v[k];
            }
            from = next;
        }
    }
}

/// Cells and pair statistics with one memory time.
#[derive(Debug, Clone)]
pub(crate) struct Memory {
    pub tau_s: f64,
    pub cells: Vec<CellMap>,
    pub pairs: BTreeMap<(SensorIdx, SensorIdx), PairAcc>,
}

impl Memory {
    fn new(n: usize, tau_s: f64) -> Self {
        Memory {
            tau_s,
            cells: vec![CellMap::default(); n],
            pairs: BTreeMap::new(),
        }
    }

    /// The decayed spatial sample count of a sensor at `t_ns`.
    pub(crate) fn spatial_weight(&self, sensor: usize, t_ns: i64) -> f64 {
        self.cells[sensor]
            .values()
            .map(|c| c.n * c.decay_at(t_ns, self.tau_s))
            .sum()
    }
}

/// Per-sensor counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct SensorCounts {
    pub observations: u64,
    pub spatial_samples: u64,
    pub time_samples: u64,
    /// Observations refused (non-finite fields, degenerate covariance).
    pub rejected: u64,
    /// Observations of tentative tracks, skipped by configuration.
    pub tentative: u64,
    /// Observations of tracks holding a group of aircraft (left out).
    pub group: u64,
}

/// Buffers `observe` reuses, so an observation allocates nothing once
/// they have grown: (partner, decayed weight, state) of the spatial and the
/// time partners, and the two components' samples.
#[derive(Debug, Clone, Default)]
struct Scratch {
    partners: Vec<Partner>,
    time_partners: Vec<TimePartner>,
    comps: [CompSample; 2],
}

/// Track states by track id. Hashed, never iterated in any order that
/// reaches an output (only `retain` walks it, and its effect does not
/// depend on the order).
pub(super) type TrackStates = HashMap<u64, TrackState, BuildHasherDefault<IntHasher>>;

/// All collected statistics.
#[derive(Debug, Clone)]
pub(crate) struct Collector {
    pub rules: CollectRules,
    pub n_sensors: usize,
    pub tracks: TrackStates,
    /// Statistics with the loop's memory `tau_s`.
    pub short: Memory,
    /// The same with the long memory of the final estimates.
    pub long: Memory,
    pub counts: Vec<SensorCounts>,
    /// Observations naming a sensor index outside the table.
    pub unknown_sensor: u64,
    scratch: Scratch,
}

fn dot(a: &[f64; NPAR], b: &[f64; NPAR]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
fn dot_spatial(a: &[f64; NSPATIAL], b: &[f64; NPAR]) -> f64 {
    (0..NSPATIAL).map(|k| a[k] * b[k]).sum()
}
fn dot2(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}
/// Counter-clockwise rotation of an (east, north) vector by the angle whose
/// sine and cosine are `(s, c)`.
fn rot_sc((s, c): (f64, f64), v: [f64; 2]) -> [f64; 2] {
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}
#[cfg(test)]
fn rot(phi: f64, v: [f64; 2]) -> [f64; 2] {
    rot_sc(phi.sin_cos(), v)
}
fn quad(cov: &[f64; 4], u: [f64; 2]) -> f64 {
    u[0] * (cov[0] * u[0] + cov[1] * u[1]) + u[1] * (cov[2] * u[0] + cov[3] * u[1])
}

fn finite_obs(o: &Observation) -> bool {
    let v = [
        o.plot_range_m,
        o.plot_azimuth_rad,
        o.predicted_range_m,
        o.predicted_azimuth_rad,
        o.dx[0],
        o.dx[1],
        o.track_xy[0],
        o.track_xy[1],
        o.velocity[0],
        o.velocity[1],
        o.dxy_dheight[0],
        o.dxy_dheight[1],
    ];
    v.iter().chain(o.cov.iter()).all(|x| x.is_finite())
        && o.plot_range_m > 0.0
        && o.cov[0] > 0.0
        && o.cov[3] > 0.0
        && o.cov[0] * o.cov[3] - o.cov[1] * o.cov[2] > 0.0
}

impl Collector {
    /// `tau_s` and `tau_long_s`: the memories of the short and long
    /// statistics.
    pub(crate) fn new(n_sensors: usize, rules: CollectRules, tau_s: f64, tau_long_s: f64) -> Self {
        Collector {
            rules,
            n_sensors,
            tracks: TrackStates::default(),
            short: Memory::new(n_sensors, tau_s),
            long: Memory::new(n_sensors, tau_long_s),
            counts: vec![SensorCounts::default(); n_sensors],
            unknown_sensor: 0,
            scratch: Scratch::default(),
        }
    }

    /// One associated plot. `applied` is the correction the replay applied
    /// to this plot; `params` the current estimates of every sensor (for
    /// the track-specific residual).
    pub(crate) fn observe(
        &mut self,
        o: &Observation,
        applied: &PlotCorrection,
        params: &[[f64; NPAR]],
    ) {
        let Some(si) = self.admit(o) else {
            return;
        };
        let s = o.sensor;
        let t = o.time_ns;
        let rules = self.rules;
        let scratch = &mut self.scratch;
        let track = self.tracks.entry(o.track_id).or_default();
        track.last_ns = track.last_ns.max(t);
        let prev_phi = track.sensors.get(s).map(|st| st.phi);
        let geo = PlotFrame::new(o, applied, prev_phi);

        // The own state is updated first and compared, filtered, with the
        // partners' filtered states: both then lag the track by about the
        // same time, so a slowly varying track error cancels. `own` stays
        // valid: no sensor is inserted on the track after this.
        let own = track.sensors.slot(s);
        let filt = OwnFiltered::update(&mut track.sensors.states[own], o, &geo, rules.tau_track_s);
        let ctx = PlotCtx {
            o,
            rules: &rules,
            own,
            max_age_ns: (rules.max_state_age_s * 1e9) as i64,
            geo,
            filt,
        };

        collect_partners(&mut scratch.partners, &track.sensors, &ctx);
        let skip_spatial = o.maneuvering && rules.spatial_skip_maneuvering;
        if !scratch.partners.is_empty() && !skip_spatial {
            let st = &mut track.sensors.states[own];
            spatial_step([&mut self.short, &mut self.long], st, scratch, &ctx, params);
            self.counts[si].spatial_samples += 1;
        }
        let mems = [&mut self.short, &mut self.long];
        if time_step(mems, track, &mut scratch.time_partners, &ctx) {
            self.counts[si].time_samples += 1;
        }
    }

    /// Counts the observation, then turns away what must not reach the
    /// statistics (unknown sensors, tentative tracks unless configured,
    /// non-finite or degenerate values) with its own counter, so every
    /// plot is accounted for. The sensor's index if admitted.
    #[inline]
    fn admit(&mut self, o: &Observation) -> Option<usize> {
        let s = o.sensor;
        if s as usize >= self.n_sensors {
            self.unknown_sensor += 1;
            return None;
        }
        let si = s as usize;
        self.counts[si].observations += 1;
        if !o.confirmed && !self.rules.use_tentative {
            self.counts[si].tentative += 1;
            return None;
        }
        if o.group {
            self.counts[si].group += 1;
            return None;
        }
        if !finite_obs(o) {
            self.counts[si].rejected += 1;
            return None;
        }
        Some(si)
    }

    pub(crate) fn track_ended(&mut self, track_id: u64) {
        self.tracks.remove(&track_id);
    }

    /// Drops track states not updated since `before_ns` (tracks whose end
    /// the replay never reported).
    pub(crate) fn prune(&mut self, before_ns: i64) {
        self.tracks.retain(|_, t| t.last_ns >= before_ns);
    }

    /// The decayed spatial sample count of a sensor at `t_ns`.
    pub(crate) fn spatial_weight(&self, sensor: usize, t_ns: i64) -> f64 {
        self.short.spatial_weight(sensor, t_ns)
    }
}

/// A partner's fresh spatial state on the track: (sensor, decayed weight,
/// filtered state).
type Partner = (SensorIdx, f64, [f64; ZN]);
/// A partner's time state: (sensor, decayed weight, filtered state).
type TimePartner = (SensorIdx, f64, [f64; TN]);

/// One plot's directions in the plane, its bias coefficients and its
/// correction-invariant deviation: worked out once, read by both the
/// spatial and the time statistics.
struct PlotFrame {
    phi: f64,
    ur: [f64; 2],
    uc: [f64; 2],
    coefs: [[f64; 2]; NPAR],
    z: [f64; 2],
}

impl PlotFrame {
    #[inline]
    fn new(o: &Observation, applied: &PlotCorrection, prev_phi: Option<f64>) -> Self {
        let a = o.plot_azimuth_rad;
        // The local radial / cross directions turned into the plane, since
        // the deviations and coefficients are all plane vectors.
        let ur_loc = [a.sin(), a.cos()];
        let uc_loc = [a.cos(), -a.sin()];
        let phi = plane_rotation(o, prev_phi);
        let sc = phi.sin_cos();
        let ur = rot_sc(sc, ur_loc);
        let uc = rot_sc(sc, uc_loc);
        let coefs = bias_coefficients(o, ur, uc);
        let z = invariant_deviation(o.dx, applied, &coefs);
        PlotFrame {
            phi,
            ur,
            uc,
            coefs,
            z,
        }
    }
}

/// The rotation into the plane from this very observation: dx and the
/// polar deviation describe the same two points. Where either is too short
/// or they disagree in length, the angle is not trustworthy and the
/// sensor's last one on the track holds.
#[inline]
fn plane_rotation(o: &Observation, prev_phi: Option<f64>) -> f64 {
    let r = o.plot_range_m;
    let a = o.plot_azimuth_rad;
    // Exact plot-to-prediction vector in the sensor's local frame (not
    // the linearised polar difference, which is off by d^2 / r).
    let pa_ = o.predicted_azimuth_rad;
    let pr_ = o.predicted_range_m;
    let e_loc = [pr_ * pa_.sin() - r * a.sin(), pr_ * pa_.cos() - r * a.cos()];
    let ne = dot2(e_loc, e_loc).sqrt();
    let nd = dot2(o.dx, o.dx).sqrt();
    if ne > 1e-3 && nd > 1e-3 && (nd / ne - 1.0).abs() < 0.2 {
        let cr = e_loc[0] * o.dx[1] - e_loc[1] * o.dx[0];
        cr.atan2(dot2(e_loc, o.dx))
    } else {
        prev_phi.unwrap_or(0.0)
    }
}

/// How each bias parameter moves this plot in the plane (`NPAR` doc),
/// filtered alongside the deviation so later corrections map exactly. The
/// height coefficient is already in the plane (the tracker's exact
/// derivative of the projection).
#[inline]
fn bias_coefficients(o: &Observation, ur: [f64; 2], uc: [f64; 2]) -> [[f64; 2]; NPAR] {
    let r = o.plot_range_m;
    [
        ur,
        [1e-6 * r * ur[0], 1e-6 * r * ur[1]],
        [r * uc[0], r * uc[1]],
        o.dxy_dheight,
        o.velocity,
    ]
}

/// The deviation with the applied correction added back, so that what is
/// filtered does not depend on the corrections in force when it was seen.
#[inline]
fn invariant_deviation(
    dx: [f64; 2],
    applied: &PlotCorrection,
    coefs: &[[f64; 2]; NPAR],
) -> [f64; 2] {
    let pa = applied_vector(applied);
    let mut z = dx;
    for k in 0..NPAR {
        z[0] -= pa[k] * coefs[k][0];
        z[1] -= pa[k] * coefs[k][1];
    }
    z
}

/// The own (track, sensor) state right after this plot, unpacked once for
/// the comparison with the partners: filtered deviation, filtered
/// coefficients and the decayed sample count.
struct OwnFiltered {
    z: [f64; 2],
    coefs: [[f64; 2]; NPAR],
    /// Plane shift of one sigma of the track's unknown height.
    h_sigma: [f64; 2],
    n: f64,
}

impl OwnFiltered {
    #[inline]
    fn update(st: &mut SensorTrackState, o: &Observation, geo: &PlotFrame, tau_s: f64) -> Self {
        let mut zs = [0.0; ZN];
        zs[0] = geo.z[0];
        zs[1] = geo.z[1];
        for k in 0..NPAR {
            zs[2 + 2 * k] = geo.coefs[k][0];
            zs[3 + 2 * k] = geo.coefs[k][1];
        }
        zs[ZCOV] = o.cov[0];
        zs[ZCOV + 1] = 0.5 * (o.cov[1] + o.cov[2]);
        zs[ZCOV + 2] = o.cov[3];
        zs[ZH] = o.dxy_height_sigma[0];
        zs[ZH + 1] = o.dxy_height_sigma[1];
        st.z.add(o.time_ns, &zs, 1.0, tau_s);
        st.phi = geo.phi;
        let own_z = st.z.x;
        OwnFiltered {
            z: [own_z[0], own_z[1]],
            coefs: std::array::from_fn(|k| [own_z[2 + 2 * k], own_z[3 + 2 * k]]),
            h_sigma: [own_z[ZH], own_z[ZH + 1]],
            n: st.z.g,
        }
    }
}

/// What the spatial and time steps of one plot share, in one place so the
/// steps take it by reference.
struct PlotCtx<'a> {
    o: &'a Observation,
    rules: &'a CollectRules,
    /// Position of the observing sensor's state on the track.
    own: usize,
    max_age_ns: i64,
    geo: PlotFrame,
    filt: OwnFiltered,
}

/// The other sensors' fresh states on this track, into the reused buffer.
/// The decayed weight is taken once (it was tested, then taken again).
#[inline]
fn collect_partners(partners: &mut Vec<Partner>, sensors: &SensorStates, ctx: &PlotCtx<'_>) {
    let (s, t, rules) = (ctx.o.sensor, ctx.o.time_ns, ctx.rules);
    partners.clear();
    partners.extend(sensors.iter().filter_map(|(j, st)| {
        let fresh = j != s && st.z.g > 0.0 && t - st.z.last_ns <= ctx.max_age_ns;
        if !fresh {
            return None;
        }
        let g = st.z.weight_at(t, rules.tau_track_s);
        (g >= rules.min_state_count).then_some((j, g, st.z.x))
    }));
}

/// The spatial sample of one plot: the partners' weighted mean minus the
/// own filtered deviation goes into the plot's coverage cell in both
/// memories, and, re-referenced to the current estimates, into the
/// track-specific residual.
fn spatial_step(
    mems: [&mut Memory; 2],
    st: &mut SensorTrackState,
    scratch: &mut Scratch,
    ctx: &PlotCtx<'_>,
    params: &[[f64; NPAR]],
) {
    let o = ctx.o;
    let (si, t, r) = (o.sensor as usize, o.time_ns, o.plot_range_m);
    let (ur, uc) = (ctx.geo.ur, ctx.geo.uc);
    let partners = &scratch.partners[..];
    let gsum: f64 = partners.iter().map(|p| p.1).sum();
    let m_o = partner_mean(partners, gsum);
    let z_f = ctx.filt.z;
    let y_raw = [m_o[0] - z_f[0], m_o[1] - z_f[1]];
    let key = cell_key(r, o.plot_azimuth_rad, o.dxy_dheight, ctx.rules);
    let mut y_cur = own_corrected(y_raw, params, si, &ctx.filt.coefs);
    let [c_rad, c_cross] = &mut scratch.comps;
    for (u, cs) in [(ur, c_rad), (uc, c_cross)] {
        component_sample(cs, u, partners, gsum, y_raw, ctx);
    }
    for mem in mems {
        let cell = mem.cells[si].entry_or_default(key);
        cell.add_sample(t, mem.tau_s, &scratch.comps);
    }
    add_partner_corrections(&mut y_cur, partners, gsum, params);
    st.partners = partners.len();
    let (vr, vc) = (
        sample_variance(&o.cov, ur, partners, gsum),
        sample_variance(&o.cov, uc, partners, gsum),
    );
    st.resid.add(
        t,
        &[dot2(ur, y_cur), dot2(uc, y_cur), vr, vc],
        1.0,
        ctx.rules.tau_track_s,
    );
}

/// The partners' mean filtered deviation, weighted by their decayed counts
/// so a barely filled state counts little.
#[inline]
fn partner_mean(partners: &[Partner], gsum: f64) -> [f64; 2] {
    let mut m_o = [0.0; 2];
    for (_, g, x) in partners {
        m_o[0] += g / gsum * x[0];
        m_o[1] += g / gsum * x[1];
    }
    m_o
}

/// The coverage cell of a plot: range bin, azimuth bin and height band
/// (`CellKey`), so the fit sees the geometry that separates the biases.
#[inline]
fn cell_key(r: f64, a: f64, dxy_dheight: [f64; 2], rules: &CollectRules) -> CellKey {
    let rb = (r / rules.range_bin_m).floor().clamp(0.0, u32::MAX as f64) as u32;
    let az = a.rem_euclid(std::f64::consts::TAU).to_degrees();
    let nb = (360.0 / rules.azimuth_bin_deg).ceil().max(1.0);
    // tan(elevation) r is about the height above the site.
    let hs = dot2(dxy_dheight, dxy_dheight).sqrt() * r;
    let hb = if hs > 0.0 {
        1 + (hs / rules.height_bin_m).floor().clamp(0.0, 1e6) as u32
    } else {
        0
    };
    (
        rb,
        (az / rules.azimuth_bin_deg).floor().clamp(0.0, nb - 1.0) as u32,
        hb,
    )
}

/// The raw residual with the own sensor's current estimates taken out:
/// the first half of re-referencing the track-specific residual (the
/// partners' half follows in `add_partner_corrections`).
#[inline]
fn own_corrected(
    y_raw: [f64; 2],
    params: &[[f64; NPAR]],
    si: usize,
    coefs_f: &[[f64; 2]; NPAR],
) -> [f64; 2] {
    let mut y_cur = y_raw;
    for k in 0..NPAR {
        let pi = params[si][k];
        y_cur[0] -= pi * coefs_f[k][0];
        y_cur[1] -= pi * coefs_f[k][1];
    }
    y_cur
}

/// The covariance a partner's state filtered, as the full 2x2 `quad` takes.
#[inline]
fn filtered_cov(x: &[f64; ZN]) -> [f64; 4] {
    [x[ZCOV], x[ZCOV + 1], x[ZCOV + 1], x[ZCOV + 2]]
}

/// One component's (direction `u`) contribution of the plot to its cell,
/// in the correction-invariant form: raw residual, own and partner
/// coefficients, all weighted by the sample's information.
#[inline]
fn component_sample(
    cs: &mut CompSample,
    u: [f64; 2],
    partners: &[Partner],
    gsum: f64,
    y_raw: [f64; 2],
    ctx: &PlotCtx<'_>,
) {
    let own_n = ctx.filt.n;
    // Variance of the filtered difference (own filter plus the partners'
    // mean), and consecutive samples share most of it: an AR(1) of about
    // own_n samples, so each sample carries 1 / (2 own_n) of the
    // information.
    let mut var = quad(&ctx.o.cov, u) / own_n.max(1.0);
    for (_, g, x) in partners {
        let f = g / gsum;
        let cj = filtered_cov(x);
        var += f * f * quad(&cj, u) / g.max(1.0);
    }
    var += height_variance(u, partners, gsum, ctx.filt.h_sigma);
    let w = 1.0 / (var * (2.0 * own_n - 1.0).max(1.0));
    cs.w = w;
    cs.y = w * dot2(u, y_raw);
    cs.wr = w * ctx.o.plot_range_m;
    for k in 0..NPAR {
        cs.own[k] = w * dot2(u, ctx.filt.coefs[k]);
    }
    cs.cross.clear();
    for (j, g, x) in partners {
        let f = g / gsum;
        let mut c = [0.0; NPAR];
        for k in 0..NPAR {
            let ck = [x[2 + 2 * k], x[3 + 2 * k]];
            c[k] = w * f * dot2(u, ck);
        }
        cs.cross.push((*j, c));
    }
}

/// The variance of one residual component that an unknown height leaves
/// in it: one height error moves the own plot and every partner's, each
/// along its own radial, so the residual (partners' mean minus own) moves
/// by the difference of those shifts, the same for every plot of the
/// track. It is systematic, so it is not divided by the sample count: a
/// track whose height nobody measured says little about range, and what it
/// says about the cross-range direction is kept where the shifts cancel.
/// Zero (exactly: outputs do not move) when the height is known.
#[inline]
fn height_variance(u: [f64; 2], partners: &[Partner], gsum: f64, own: [f64; 2]) -> f64 {
    let mut e = [-own[0], -own[1]];
    for (_, g, x) in partners {
        let f = g / gsum;
        e[0] += f * x[ZH];
        e[1] += f * x[ZH + 1];
    }
    let d = dot2(u, e);
    d * d
}

/// The partners' current estimates put back into the residual, so the
/// track-specific residual is the one left after every correction in
/// force.
#[inline]
fn add_partner_corrections(
    y_cur: &mut [f64; 2],
    partners: &[Partner],
    gsum: f64,
    params: &[[f64; NPAR]],
) {
    for (j, g, x) in partners {
        let f = g / gsum;
        let pj = &params[*j as usize];
        for k in 0..NPAR {
            y_cur[0] += f * pj[k] * x[2 + 2 * k];
            y_cur[1] += f * pj[k] * x[3 + 2 * k];
        }
    }
}

/// Per-sample noise variance of one residual component (own plot plus the
/// partners' weighted mean): the residual's own variance is about that
/// over the decayed count.
#[inline]
fn sample_variance(cov: &[f64; 4], u: [f64; 2], partners: &[Partner], gsum: f64) -> f64 {
    let mut v = quad(cov, u);
    for (_, g, x) in partners {
        let f = g / gsum;
        let cj = filtered_cov(x);
        v += f * f * quad(&cj, u);
    }
    v
}

/// The time sample of one plot: its along-track deviation is filtered in
/// the own state and differenced with every partner's filtered one into
/// the pair statistics of both memories. True if the plot gave a sample.
fn time_step(
    mut mems: [&mut Memory; 2],
    track: &mut TrackState,
    time_partners: &mut Vec<TimePartner>,
    ctx: &PlotCtx<'_>,
) -> bool {
    let Some(w) = time_weight(ctx.o, ctx.geo.ur, ctx.rules) else {
        return false;
    };
    let (s, t) = (ctx.o.sensor, ctx.o.time_ns);
    let sample = time_sample(ctx.o.velocity, &ctx.geo, ctx.o.dxy_height_sigma);
    let (own_dt, own_dt_g) = {
        let st = &mut track.sensors.states[ctx.own];
        st.dt.add(t, &sample, w, ctx.rules.tau_track_s);
        (st.dt.x, st.dt.g)
    };
    collect_time_partners(time_partners, &track.sensors, ctx);
    for &(j, gj, xj) in time_partners.iter() {
        if gj.is_nan() || gj <= 0.0 {
            continue;
        }
        let g_own = own_dt_g.max(w);
        let (lo, hi) = if s < j { (s, j) } else { (j, s) };
        let ps = PairSample::new(s == lo, &own_dt, g_own, &xj, gj, ctx.filt.n);
        let first = track.first_pair((lo, hi));
        for mem in mems.iter_mut() {
            let pair = mem.pairs.entry((lo, hi)).or_default();
            pair.add(t, mem.tau_s, &ps, first);
        }
    }
    true
}

/// The information weight of the along-track deviation, or none where the
/// clock offset is not observable: in a manoeuvre, too slow, or on a
/// radial leg (where along-track and range are the same direction).
#[inline]
fn time_weight(o: &Observation, ur: [f64; 2], rules: &CollectRules) -> Option<f64> {
    let v = o.velocity;
    let v2 = dot2(v, v);
    let speed = v2.sqrt();
    if !o.maneuvering && speed >= rules.min_speed_mps {
        let vhat = [v[0] / speed, v[1] / speed];
        let geom = 1.0 - dot2(vhat, ur).powi(2);
        let var = quad(&o.cov, v) / (v2 * v2);
        if geom >= rules.min_geometry && var > 0.0 {
            return Some(geom / var);
        }
    }
    None
}

/// The along-track time deviation and the coefficients that map the
/// spatial corrections into it, kept apart so the time statistics stay
/// correction-invariant too.
#[inline]
fn time_sample(v: [f64; 2], geo: &PlotFrame, h_sigma: [f64; 2]) -> [f64; TN] {
    let v2 = dot2(v, v);
    let dt_raw = dot2(geo.z, v) / v2;
    let mut sample = [dt_raw; TN];
    for k in 0..NSPATIAL {
        sample[1 + k] = dot2(geo.coefs[k], v) / v2;
    }
    sample[TH] = dot2(h_sigma, v) / v2;
    sample
}

/// The other sensors' fresh time states on this track, into the reused
/// buffer.
#[inline]
fn collect_time_partners(out: &mut Vec<TimePartner>, sensors: &SensorStates, ctx: &PlotCtx<'_>) {
    let (s, t, max_age_ns) = (ctx.o.sensor, ctx.o.time_ns, ctx.max_age_ns);
    out.clear();
    out.extend(
        sensors
            .iter()
            .filter(|&(j, st)| j != s && st.dt.g > 0.0 && t - st.dt.last_ns <= max_age_ns)
            .map(|(j, st)| (j, st.dt.weight_at(t, ctx.rules.tau_track_s), st.dt.x)),
    );
}

/// One pair's time-difference sample, oriented lo < hi as `PairAcc` keeps
/// it.
struct PairSample {
    wp: f64,
    d: f64,
    a_lo: [f64; NSPATIAL],
    a_hi: [f64; NSPATIAL],
}

impl PairSample {
    #[inline]
    fn new(
        own_is_lo: bool,
        own_dt: &[f64; TN],
        g_own: f64,
        xj: &[f64; TN],
        gj: f64,
        own_n: f64,
    ) -> Self {
        // Variance of the difference of the two filtered values, spread
        // over the ~2 n correlated samples; an unknown height's shift is
        // common to the track's samples (`height_variance`), zero when the
        // height is known.
        let eh = own_dt[TH] - xj[TH];
        let wp = 1.0 / ((1.0 / g_own + 1.0 / gj + eh * eh) * (2.0 * own_n - 1.0).max(1.0));
        let a_own: [f64; NSPATIAL] = std::array::from_fn(|k| own_dt[1 + k]);
        let a_j: [f64; NSPATIAL] = std::array::from_fn(|k| xj[1 + k]);
        let (d, a_lo, a_hi) = if own_is_lo {
            (own_dt[0] - xj[0], a_own, a_j)
        } else {
            (xj[0] - own_dt[0], a_j, a_own)
        };
        PairSample { wp, d, a_lo, a_hi }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn rules() -> CollectRules {
        CollectRules {
            tau_track_s: 30.0,
            range_bin_m: 20_000.0,
            azimuth_bin_deg: 15.0,
            height_bin_m: 3000.0,
            max_state_age_s: 30.0,
            min_state_count: 1.0,
            min_speed_mps: 30.0,
            min_geometry: 0.05,
            spatial_skip_maneuvering: true,
            use_tentative: false,
        }
    }

    fn obs(sensor: SensorIdx, t_s: f64, r: f64, az_deg: f64, dx: [f64; 2]) -> Observation {
        let a = az_deg.to_radians();
        // Flat plane, sensor at the origin: the prediction is plot + dx.
        let plot = [r * a.sin(), r * a.cos()];
        let pred = [plot[0] + dx[0], plot[1] + dx[1]];
        Observation {
            track_id: 7,
            sensor,
            time_ns: (t_s * 1e9) as i64,
            plot_range_m: r,
            plot_azimuth_rad: a,
            predicted_range_m: (pred[0] * pred[0] + pred[1] * pred[1]).sqrt(),
            predicted_azimuth_rad: pred[0].atan2(pred[1]).rem_euclid(std::f64::consts::TAU),
            dx,
            cov: [2500.0, 0.0, 0.0, 2500.0],
            track_xy: pred,
            velocity: [200.0, 0.0],
            dxy_dheight: [0.0, 0.0],
            dxy_height_sigma: [0.0; 2],
            maneuvering: false,
            group: false,
            confirmed: true,
            reported: Default::default(),
        }
    }

    #[test]
    fn rotation_is_recovered() {
        let p = vec![[0.0; NPAR]; 2];
        for phi0 in [0.0f64, 0.03, -0.05] {
            let mut c = Collector::new(2, rules(), 300.0, 3600.0);
            let mut o = obs(0, 0.0, 50_000.0, 30.0, [40.0, -10.0]);
            // The plane is the local frame turned by phi0 (convergence).
            o.dx = rot(phi0, o.dx);
            c.observe(&o, &PlotCorrection::NONE, &p);
            let st = &c.tracks[&7].sensors.get(0).unwrap();
            assert!((st.phi - phi0).abs() < 1e-9, "{} vs {phi0}", st.phi);
        }
    }

    #[test]
    fn applied_correction_is_added_back() {
        // The same plot observed with and without a correction in force
        // must give the same invariant state.
        let p = vec![[0.0; NPAR]; 2];
        let corr = PlotCorrection {
            range_offset_m: 100.0,
            ..PlotCorrection::NONE
        };
        let a = 30f64.to_radians();
        let ur = [a.sin(), a.cos()];
        // With the correction the plot sits 100 m closer, so dx grows by
        // 100 m along the line of sight.
        let mut c1 = Collector::new(2, rules(), 300.0, 3600.0);
        c1.observe(
            &obs(0, 0.0, 50_000.0, 30.0, [10.0, 5.0]),
            &PlotCorrection::NONE,
            &p,
        );
        let mut c2 = Collector::new(2, rules(), 300.0, 3600.0);
        c2.observe(
            &obs(
                0,
                0.0,
                50_000.0 - 100.0,
                30.0,
                [10.0 + 100.0 * ur[0], 5.0 + 100.0 * ur[1]],
            ),
            &corr,
            &p,
        );
        let z1 = c1.tracks[&7].sensors.get(0).unwrap().z.x;
        let z2 = c2.tracks[&7].sensors.get(0).unwrap().z.x;
        assert!((z1[0] - z2[0]).abs() < 1e-6 && (z1[1] - z2[1]).abs() < 1e-6);
    }

    proptest::proptest! {
        /// The cell map finds, creates and iterates cells exactly as the
        /// BTreeMap it replaced: same cells, ascending key order.
        #[test]
        fn cell_map_behaves_like_btreemap(
            keys in proptest::collection::vec((0u32..6, 0u32..6, 0u32..3), 0..200)
        ) {
            let mut m = CellMap::default();
            let mut b: BTreeMap<CellKey, u64> = BTreeMap::new();
            for k in keys {
                m.entry_or_default(k).count += 1;
                *b.entry(k).or_default() += 1;
            }
            let got: Vec<(CellKey, u64)> = m.iter().map(|(k, c)| (*k, c.count)).collect();
            let want: Vec<(CellKey, u64)> = b.iter().map(|(k, c)| (*k, *c)).collect();
            proptest::prop_assert_eq!(got, want);
            proptest::prop_assert_eq!(m.len(), b.len());
            for (k, c) in &b {
                proptest::prop_assert_eq!(m.get(k).map(|x| x.count), Some(*c));
            }
        }

        /// Partner sums: the same entries, values and order as per-key
        /// map entries given the same ascending-partner samples.
        #[test]
        fn cross_sums_behave_like_btreemap(
            samples in proptest::collection::vec(
                proptest::collection::btree_map(0u16..12, -5.0f64..5.0, 0..6), 0..40)
        ) {
            let mut acc = CompAcc::default();
            let mut b: BTreeMap<SensorIdx, [f64; NPAR]> = BTreeMap::new();
            for smp in samples {
                let c = CompSample {
                    cross: smp.iter().map(|(&j, &v)| (j, [v; NPAR])).collect(),
                    ..CompSample::default()
                };
                acc.add(&c);
                acc.scale(0.9);
                for (j, v) in &c.cross {
                    let e = b.entry(*j).or_insert([0.0; NPAR]);
                    for k in 0..NPAR {
                        e[k] += v[k];
                    }
                }
                for e in b.values_mut() {
                    e.iter_mut().for_each(|x| *x *= 0.9);
                }
            }
            let got: Vec<(SensorIdx, [f64; NPAR])> = acc.cross.iter().map(|(j, v)| (j, *v)).collect();
            let want: Vec<(SensorIdx, [f64; NPAR])> = b.into_iter().collect();
            proptest::prop_assert_eq!(got, want);
        }
    }

    #[test]
    fn bad_observations_are_counted() {
        let mut c = Collector::new(1, rules(), 300.0, 3600.0);
        let p = vec![[0.0; NPAR]; 1];
        let mut o = obs(0, 0.0, 50_000.0, 30.0, [1.0, 1.0]);
        o.dx[0] = f64::NAN;
        c.observe(&o, &PlotCorrection::NONE, &p);
        o.sensor = 5;
        c.observe(&o, &PlotCorrection::NONE, &p);
        let mut t = obs(0, 0.0, 50_000.0, 30.0, [1.0, 1.0]);
        t.confirmed = false;
        c.observe(&t, &PlotCorrection::NONE, &p);
        assert_eq!(c.counts[0].rejected, 1);
        assert_eq!(c.counts[0].tentative, 1);
        assert_eq!(c.unknown_sensor, 1);
        assert!(c.tracks.is_empty());
    }

    /// The long memory's summed weights (radial, cross) of sensor 0 after
    /// 20 scans of two sensors seeing track 7 along different radials, each
    /// plot shifted by one sigma of an unknown height along its radial
    /// (`shift` m).
    fn weights_with_height_shift(shift: f64) -> (f64, f64) {
        let mut c = Collector::new(2, rules(), 300.0, 3600.0);
        let p = vec![[0.0; NPAR]; 2];
        for k in 0..20 {
            for (s, az) in [(0, 30.0f64), (1, 120.0)] {
                let mut o = obs(s, 4.0 * k as f64 + s as f64, 50_000.0, az, [5.0, -3.0]);
                let a = az.to_radians();
                o.dxy_height_sigma = [shift * a.sin(), shift * a.cos()];
                c.observe(&o, &PlotCorrection::NONE, &p);
            }
        }
        c.long.cells[0].values().fold((0.0, 0.0), |(r, x), cell| {
            (r + cell.radial.w, x + cell.cross.w)
        })
    }

    /// A height nobody measured moves both sensors' plots of a track by
    /// the same height error: the range information it leaves is that of
    /// its sigma (480 m here), not of the plots' noise.
    #[test]
    fn an_unknown_height_is_systematic_per_track() {
        let (r0, c0) = weights_with_height_shift(0.0);
        let (r1, c1) = weights_with_height_shift(480.0);
        assert!(r0 > 0.0 && c0 > 0.0);
        assert!(r1 < 1e-2 * r0, "radial {r1} vs {r0}");
        assert!(
            c1 < 1e-2 * c0,
            "cross {c1} vs {c0}: the partner's radial is this cross"
        );
    }
}
