//! The bias control as the replay sees it (Konle step 3): `BiasControl`
//! (its constants are `config::BiasConfig`) implementing
//! `model::BiasFeedback` (collect on `observe`, re-estimate and update the
//! corrections on `tick`), history sampling, and `finish` into a
//! `BiasResult`. Corrections only ever reach the plots the tracker sees,
//! never the stored plots; with `feedback = false` the same estimates are
//! computed but every correction is `PlotCorrection::NONE`.
//!
//! Loop: every `update_interval_s` the pair statistics, re-referenced to
//! the current spatial estimates, go through the graph split and the
//! time-offset solver (their time part is correction-invariant, so the
//! solution *is* the clock estimate); then each sensor's cells,
//! re-referenced to all current estimates, give the remaining spatial bias
//! `delta`, and the estimate moves by `beta * delta` (a damped Jacobi
//! iteration on data that do not depend on the corrections already applied,
//! hence no integrator wind-up and no oscillation). A bias step is followed
//! at the pace the statistics forget the old value: to within a fraction
//! `q` of the step after about `tau_s * ln(1/q)` (`settling_time_s` below).

use super::collect::{Collector, Memory, NPAR, TIME};
use super::config::{BiasConfig, BiasError, MAX_PROPAGATED_SENSORS};
use super::graph::Group;
use super::prior::{BiasPrior, SensorPrior};
use super::result::{BiasResult, HistoryRow};
use super::solver::{self, PairMeasurement};
use super::spatial::{self, SpatialFit};
use crate::model::{
    BiasFeedback, BiasValues, CorrectionSigma, Observation, PlotCorrection, Sensor, SensorIdx,
};

#[derive(Debug, Clone, Default)]
struct TimeState {
    groups: Vec<Group>,
    /// Edges of the overlap graph (pair keys), in the solver's edge order.
    keys: Vec<(SensorIdx, SensorIdx)>,
    /// Per sensor: (offset s, sigma s) when its group could be solved.
    sol: Vec<Option<(f64, f64)>>,
}

/// The bias control of one replay.
#[derive(Debug, Clone)]
pub struct BiasControl {
    ids: Vec<String>,
    cfg: BiasConfig,
    feedback: bool,
    time_reference: Option<SensorIdx>,
    col: Collector,
    /// Current estimates as parameter vectors (range offset m, gain ppm,
    /// azimuth rad, minus clock offset s).
    params: Vec<[f64; NPAR]>,
    /// Whether each estimate has ever been supported by the data.
    known: Vec<[bool; NPAR]>,
    applied: Vec<PlotCorrection>,
    /// Whether each sensor's own correction is in force.
    correcting: Vec<bool>,
    fits: Vec<SpatialFit>,
    time: TimeState,
    history: Vec<HistoryRow>,
    now_ns: Option<i64>,
    next_update_ns: i64,
    next_history_ns: i64,
    updates: u64,
    /// Warm-start estimates per sensor (`with_prior`), empty without.
    prior: Vec<Option<SensorPrior>>,
    /// Plot time the prior refers to: the first tick.
    prior_t0_ns: Option<i64>,
    /// Each sensor's short-memory spatial weight (`Collector::
    /// spatial_weight`) at the time in `weights_at`, taken by the last
    /// short-memory fit; `None` once an observation has changed the cells.
    weights: Vec<f64>,
    weights_at: Option<i64>,
}

fn empty_fit() -> SpatialFit {
    SpatialFit {
        range_offset_m: None,
        range_gain_ppm: None,
        azimuth_bias_rad: None,
        height_offset_m: None,
        cells: 0,
        weight: 0.0,
    }
}

impl BiasControl {
    /// `sensors` in `SensorIdx` order (the store's, sorted by id).
    pub fn new(
        sensors: &[Sensor],
        config: BiasConfig,
        feedback: bool,
        time_reference: Option<String>,
    ) -> Result<Self, BiasError> {
        config.validate()?;
        let n = sensors.len();
        if n > SensorIdx::MAX as usize + 1 {
            return Err(BiasError::TooManySensors(n));
        }
        let ids: Vec<String> = sensors.iter().map(|s| s.id.clone()).collect();
        let time_reference = match time_reference {
            None => None,
            Some(r) => Some(
                ids.iter()
                    .position(|i| *i == r)
                    .ok_or(BiasError::UnknownReference(r))? as SensorIdx,
            ),
        };
        let init = if feedback {
            PlotCorrection {
                noise_inflation: config.correction.noise_inflation,
                ..PlotCorrection::NONE
            }
        } else {
            PlotCorrection::NONE
        };
        Ok(BiasControl {
            col: Collector::new(
                n,
                config.collect,
                config.memory.tau_s,
                config.memory.tau_final_s,
            ),
            ids,
            feedback,
            time_reference,
            params: vec![[0.0; NPAR]; n],
            known: vec![[false; NPAR]; n],
            applied: vec![init; n],
            correcting: vec![false; n],
            fits: vec![empty_fit(); n],
            time: TimeState {
                sol: vec![None; n],
                ..TimeState::default()
            },
            history: Vec::new(),
            now_ns: None,
            next_update_ns: i64::MIN,
            next_history_ns: i64::MIN,
            updates: 0,
            prior: Vec::new(),
            prior_t0_ns: None,
            weights: vec![0.0; n],
            weights_at: None,
            cfg: config,
        })
    }

    /// Warm start: every sensor with a prior starts with its estimates
    /// (range offset, gain, azimuth, clock) in force from the first plot,
    /// as if the statistics already held them. The prior then counts as
    /// one more measurement of each parameter with information
    /// `exp(-(t - t0) / tau_s) / (sigma^2 tau_final_s / tau_s)`: its
    /// standard error is read as that of the long memory (the report's) and
    /// scaled to one short memory's worth of data, and it is forgotten at
    /// the rate the statistics forget old data. A wrong prior is therefore
    /// corrected like a bias step at the start of the recording (within
    /// `settling_time_s`), through the same damped iteration, without
    /// oscillation; the height nuisance is always estimated afresh.
    pub fn with_prior(mut self, prior: &BiasPrior) -> Result<Self, BiasError> {
        let n = self.ids.len();
        if prior.sensors.len() != n {
            return Err(BiasError::PriorSize {
                found: prior.sensors.len(),
                expected: n,
            });
        }
        let lim = self.limits();
        for (i, p) in prior.sensors.iter().enumerate() {
            let Some(p) = p else { continue };
            for k in [0, 1, 2, TIME] {
                if let Some((v, _)) = p.params[k] {
                    self.params[i][k] = v.clamp(-lim[k], lim[k]);
                    self.known[i][k] = true;
                }
            }
        }
        self.prior = prior.sensors.clone();
        for i in 0..n {
            if self.feedback && self.prior[i].is_some() {
                self.correcting[i] = true;
                self.applied[i] = self.estimate_correction(i);
            }
        }
        Ok(self)
    }

    /// Clamps of the applied estimates in parameter units.
    fn limits(&self) -> [f64; NPAR] {
        let mut lim = [0.0; NPAR];
        lim[0] = self.cfg.limits.max_range_offset_m;
        lim[1] = self.cfg.limits.max_range_gain_ppm;
        lim[2] = self.cfg.limits.max_azimuth_bias_deg.to_radians();
        lim[super::collect::HEIGHT] = self.cfg.limits.max_height_offset_m;
        lim[TIME] = self.cfg.limits.max_time_offset_ms * 1e-3;
        lim
    }

    /// The prior of parameter `k` of sensor `i` at plot time `t`: (value,
    /// information 1/sigma^2), see `with_prior`.
    fn prior_at(&self, i: usize, k: usize, t: i64) -> Option<(f64, f64)> {
        let (v, s) = self.prior.get(i)?.as_ref()?.params[k]?;
        let t0 = self.prior_t0_ns.unwrap_or(t);
        let age_s = (t.saturating_sub(t0)).max(0) as f64 * 1e-9;
        let scale = (self.cfg.memory.tau_final_s / self.cfg.memory.tau_s).max(1.0);
        let info = (-age_s / self.cfg.memory.tau_s).exp() / (s * s * scale);
        (info.is_finite() && info > 0.0).then_some((v, info))
    }

    /// Combines a data estimate `est` (standard error `sigma`) with the
    /// prior of parameter `k`: the information-weighted mean and its
    /// standard error; the data alone without a prior.
    fn with_prior_info(&self, i: usize, k: usize, t: i64, est: f64, sigma: f64) -> (f64, f64) {
        match self.prior_at(i, k, t) {
            Some((v, wp)) if sigma.is_finite() && sigma > 0.0 => {
                let wd = 1.0 / (sigma * sigma);
                ((wp * v + wd * est) / (wp + wd), (wp + wd).sqrt().recip())
            }
            _ => (est, sigma),
        }
    }

    pub fn config(&self) -> &BiasConfig {
        &self.cfg
    }

    /// The correction `track_correction` hands the tracker: the fraction
    /// `gain (n - 1) / n` of the track residual (n sensors on the track:
    /// the deviation from the mean of all of them, the issue's
    /// `d_i - d_mean`), only while the sensor's own correction is in force.
    fn track_specific(&self, track_id: u64, sensor: SensorIdx) -> Option<[f64; 2]> {
        let g = self.cfg.feedback.track_correction_gain;
        if !self.feedback || g <= 0.0 || !*self.correcting.get(sensor as usize)? {
            return None;
        }
        let st = self.col.tracks.get(&track_id)?.sensors.get(sensor)?;
        if st.resid.g < self.cfg.feedback.track_correction_min_count || st.partners == 0 {
            return None;
        }
        let n = st.partners as f64 + 1.0;
        let f = g * (n - 1.0) / n;
        // Wiener shrinkage: a residual no larger than its own noise is
        // mostly noise, and subtracting it would only add that noise to
        // every later plot of the track.
        let shrink = |x: f64, var_sample: f64| {
            let var = var_sample / st.resid.g;
            x * x / (x * x + var)
        };
        let x = st.resid.x;
        let c = [f * x[0] * shrink(x[0], x[2]), f * x[1] * shrink(x[1], x[3])];
        c.iter().all(|x| x.is_finite()).then_some(c)
    }

    /// Current estimate of a sensor: (range offset m, gain ppm, azimuth deg,
    /// time offset ms), `None` where not yet supported.
    pub fn current(&self, sensor: SensorIdx) -> [Option<f64>; 4] {
        let i = sensor as usize;
        let p = self.params[i];
        let k = self.known[i];
        [
            k[0].then_some(p[0]),
            k[1].then_some(p[1]),
            k[2].then_some(p[2].to_degrees()),
            k[TIME].then_some(-p[TIME] * 1e3),
        ]
    }

    fn memory(&self, long: bool) -> &Memory {
        if long {
            &self.col.long
        } else {
            &self.col.short
        }
    }

    /// The pair time differences re-referenced to the spatial estimates
    /// `params`, and their pair keys.
    fn pair_measurements(
        &self,
        t: i64,
        long: bool,
        params: &[[f64; NPAR]],
    ) -> (Vec<PairMeasurement>, Vec<(SensorIdx, SensorIdx)>) {
        let mut meas = Vec::new();
        let mut keys = Vec::new();
        let mem = self.memory(long);
        for (&(lo, hi), p) in &mem.pairs {
            let w = p.weight_at(t, mem.tau_s);
            if p.common_tracks < self.cfg.graph.min_common_tracks
                || !(w >= self.cfg.graph.min_pair_weight && w > 0.0 && w.is_finite())
            {
                continue;
            }
            let d = p.current_difference(lo, hi, params);
            if d.is_finite() {
                meas.push(PairMeasurement {
                    a: lo as usize,
                    b: hi as usize,
                    w,
                    d,
                });
                keys.push((lo, hi));
            }
        }
        (meas, keys)
    }

    /// Variance (s^2) each sensor's clock estimate inherits from the
    /// spatial estimates: the along-track time differences are
    /// re-referenced to them, so a range offset error moves every pair of
    /// that sensor the same way, which the pair misfit (and so the
    /// Laplacian's standard error) cannot see. Propagated by re-solving
    /// with each spatial estimate moved by its standard error (independent
    /// errors assumed); only for networks up to `MAX_PROPAGATED_SENSORS`.
    fn time_variance_from_spatial(&self, t: i64, long: bool) -> Option<Vec<f64>> {
        let n = self.ids.len();
        if n > MAX_PROPAGATED_SENSORS {
            return None;
        }
        let reference = self.time_reference.map(|r| r as usize);
        let solve = |params: &[[f64; NPAR]]| {
            let (meas, _) = self.pair_measurements(t, long, params);
            solver::solve_network(
                n,
                &meas,
                reference,
                &self.cfg.graph.split,
                self.cfg.graph.dense_solver_max,
            )
            .ok()
            .map(|(_, sol)| sol)
        };
        let base = solve(&self.params)?;
        let mut var = vec![0.0; n];
        for i in 0..n {
            let f = &self.fits[i];
            let sig = [
                f.range_offset_m,
                f.range_gain_ppm,
                f.azimuth_bias_rad,
                f.height_offset_m,
            ];
            for (k, s) in sig.iter().enumerate() {
                let Some((_, sk)) = s else { continue };
                if !(sk.is_finite() && *sk > 0.0) {
                    continue;
                }
                let mut p = self.params.clone();
                p[i][k] += sk;
                let Some(sol) = solve(&p) else { continue };
                for m in 0..n {
                    if let (Some((a, _)), Some((b, _))) = (base[m], sol[m]) {
                        var[m] += (b - a) * (b - a);
                    }
                }
            }
        }
        Some(var)
    }

    fn solve_time(&mut self, t: i64, long: bool) {
        let n = self.ids.len();
        let (meas, keys) = {
            let params = self.params.clone();
            self.pair_measurements(t, long, &params)
        };
        let reference = self.time_reference.map(|r| r as usize);
        let (groups, sol) = match solver::solve_network(
            n,
            &meas,
            reference,
            &self.cfg.graph.split,
            self.cfg.graph.dense_solver_max,
        ) {
            Ok(x) => x,
            // Measurements are checked finite and positive above, so this
            // is a non-converging eigen-decomposition: keep the last state.
            Err(_) => return,
        };
        let lim = self.cfg.limits.max_time_offset_ms * 1e-3;
        let mut sol = sol;
        for (i, s) in sol.iter_mut().enumerate() {
            if let Some((off, sig)) = s.as_mut() {
                // The prior holds minus the offset, as `params` does.
                let (p, ps) = self.with_prior_info(i, TIME, t, -*off, *sig);
                (*off, *sig) = (-p, ps);
                self.params[i][TIME] = -off.clamp(-lim, lim);
                self.known[i][TIME] = true;
            }
        }
        self.time = TimeState { groups, keys, sol };
    }

    /// One damped Jacobi step of the spatial estimates; returns the largest
    /// step in units of (1 cm, 0.01 ppm, 1e-7 rad).
    fn fit_spatial(&mut self, t: i64, beta: f64, long: bool) -> f64 {
        let n = self.ids.len();
        let mem = self.memory(long);
        let rules = self.cfg.fit;
        let mut fits: Vec<SpatialFit> = Vec::with_capacity(n);
        let mut weights = Vec::with_capacity(n);
        for i in 0..n {
            let (f, w) = spatial::fit_sensor_weighed(
                i as SensorIdx,
                &mem.cells[i],
                &self.params,
                t,
                &rules,
                mem.tau_s,
            );
            fits.push(f);
            weights.push(w);
        }
        if !long {
            self.weights = weights;
            self.weights_at = Some(t);
        }
        // With a prior the step aims at the information-weighted mean of
        // the data's estimate (params + delta) and the prior.
        for (i, f) in fits.iter_mut().enumerate() {
            let slots = [
                &mut f.range_offset_m,
                &mut f.range_gain_ppm,
                &mut f.azimuth_bias_rad,
            ];
            for (k, slot) in slots.into_iter().enumerate() {
                // Without a prior the data's step is kept bit for bit.
                if self.prior_at(i, k, t).is_none() {
                    continue;
                }
                if let Some((d, s)) = slot.as_mut() {
                    let (e, es) = self.with_prior_info(i, k, t, self.params[i][k] + *d, *s);
                    (*d, *s) = (e - self.params[i][k], es);
                }
            }
        }
        let lim = [
            self.cfg.limits.max_range_offset_m,
            self.cfg.limits.max_range_gain_ppm,
            self.cfg.limits.max_azimuth_bias_deg.to_radians(),
            self.cfg.limits.max_height_offset_m,
        ];
        let unit = [0.01, 0.01, 1e-7, 0.01];
        let mut step: f64 = 0.0;
        for (i, f) in fits.iter().enumerate() {
            let deltas = [
                f.range_offset_m,
                f.range_gain_ppm,
                f.azimuth_bias_rad,
                f.height_offset_m,
            ];
            for k in 0..4 {
                if let Some((d, _)) = deltas[k] {
                    let new = (self.params[i][k] + beta * d).clamp(-lim[k], lim[k]);
                    step = step.max((new - self.params[i][k]).abs() / unit[k]);
                    self.params[i][k] = new;
                    self.known[i][k] = true;
                }
            }
        }
        self.fits = fits;
        step
    }

    fn correctable_now(&self, i: usize, t: i64) -> bool {
        let f = &self.fits[i];
        // A sensor with a prior is corrected from the first plot: the prior
        // stands for the statistics not yet collected.
        if self.prior.get(i).is_some_and(Option::is_some) {
            return true;
        }
        let known = |v: Option<(f64, f64)>, max: f64| v.is_some_and(|(_, s)| s <= max);
        // The sigma tests first: the weight walks every cell of the sensor.
        known(
            f.range_offset_m,
            self.cfg.correction.max_correction_sigma_range_m,
        ) && known(
            f.azimuth_bias_rad,
            self.cfg
                .correction
                .max_correction_sigma_azimuth_deg
                .to_radians(),
        ) && f
            .range_gain_ppm
            .is_none_or(|(_, s)| s <= self.cfg.correction.max_correction_sigma_gain_ppm)
            && self.spatial_weight(i, t) >= self.cfg.correction.min_weight
    }

    /// `Collector::spatial_weight`, from the last short-memory fit when it
    /// was taken at `t` on the cells as they are.
    fn spatial_weight(&self, i: usize, t: i64) -> f64 {
        if self.weights_at == Some(t) {
            self.weights[i]
        } else {
            self.col.spatial_weight(i, t)
        }
    }

    /// The correction of the current estimates of sensor `i`.
    fn estimate_correction(&self, i: usize) -> PlotCorrection {
        let p = self.params[i];
        let f = &self.fits[i];
        let se =
            |v: Option<(f64, f64)>| v.map_or(0.0, |(_, s)| if s.is_finite() { s } else { 0.0 });
        let sigma = CorrectionSigma {
            range_offset_m: se(f.range_offset_m),
            range_gain_ppm: se(f.range_gain_ppm),
            azimuth_rad: se(f.azimuth_bias_rad),
            time_s: if self.known[i][TIME] {
                se(self.time.sol[i])
            } else {
                0.0
            },
        };
        PlotCorrection {
            range_offset_m: p[0],
            range_gain_ppm: p[1],
            azimuth_bias_rad: p[2],
            time_offset_ns: if self.known[i][TIME] {
                (-p[TIME] * 1e9).round() as i64
            } else {
                0
            },
            noise_inflation: 1.0,
            sigma: Some(sigma),
        }
    }

    fn refresh_applied(&mut self, t: i64) {
        for i in 0..self.ids.len() {
            let correcting = self.feedback && self.correctable_now(i, t);
            self.correcting[i] = correcting;
            self.applied[i] = if !self.feedback {
                PlotCorrection::NONE
            } else if correcting {
                self.estimate_correction(i)
            } else {
                PlotCorrection {
                    noise_inflation: self.cfg.correction.noise_inflation,
                    ..PlotCorrection::NONE
                }
            };
        }
    }

    fn record_history(&mut self, t: i64) {
        for i in 0..self.ids.len() {
            let c = self.current(i as SensorIdx);
            let f = &self.fits[i];
            // A sigma only beside a value: a fit without a known estimate
            // says nothing about it.
            let sigma = |v: Option<f64>, d: Option<(f64, f64)>, scale: f64| {
                v.and(d).map(|(_, s)| s * scale).filter(|s| s.is_finite())
            };
            self.history.push(HistoryRow {
                time_ns: t,
                sensor: i as SensorIdx,
                values: BiasValues {
                    range_offset_m: c[0],
                    range_offset_sigma_m: sigma(c[0], f.range_offset_m, 1.0),
                    range_gain_ppm: c[1],
                    range_gain_sigma_ppm: sigma(c[1], f.range_gain_ppm, 1.0),
                    azimuth_bias_deg: c[2],
                    azimuth_bias_sigma_deg: sigma(
                        c[2],
                        f.azimuth_bias_rad,
                        180.0 / std::f64::consts::PI,
                    ),
                    time_offset_ms: c[3],
                    time_offset_sigma_ms: sigma(c[3], self.time.sol[i], 1e3),
                },
            });
        }
    }

    fn update(&mut self, t: i64) {
        self.solve_time(t, false);
        self.fit_spatial(t, self.cfg.feedback.beta, false);
        self.refresh_applied(t);
        self.updates += 1;
        let keep_ns = (10.0
            * self
                .cfg
                .collect
                .tau_track_s
                .max(self.cfg.collect.max_state_age_s)
            * 1e9) as i64;
        self.col.prune(t.saturating_sub(keep_ns));
    }

    /// Converges the estimates on the final statistics of one memory.
    fn converge(&mut self, t: i64, long: bool) {
        for _ in 0..self.cfg.feedback.finish_iterations {
            self.solve_time(t, long);
            if self.fit_spatial(t, self.cfg.feedback.beta, long) < 1.0 {
                break;
            }
        }
        self.solve_time(t, long);
        self.fit_spatial(t, 0.0, long);
    }

    /// Whether some sensor's long-memory estimate is inconsistent with its
    /// short-memory one (a bias changed during the recording).
    fn step_detected(short: &BiasControl, long: &BiasControl, k: f64) -> bool {
        let n = short.ids.len();
        (0..n).any(|i| {
            let fs = &short.fits[i];
            let fl = &long.fits[i];
            let pairs = [
                (fs.range_offset_m, fl.range_offset_m, 0),
                (fs.range_gain_ppm, fl.range_gain_ppm, 1),
                (fs.azimuth_bias_rad, fl.azimuth_bias_rad, 2),
            ];
            let spatial = pairs.iter().any(|&(a, b, j)| match (a, b) {
                (Some((da, sa)), Some((db, sb))) => {
                    let ea = short.params[i][j] + da;
                    let eb = long.params[i][j] + db;
                    (ea - eb).abs() > k * (sa * sa + sb * sb).sqrt()
                }
                _ => false,
            });
            let time = match (short.time.sol[i], long.time.sol[i]) {
                (Some((a, sa)), Some((b, sb))) => (a - b).abs() > k * (sa * sa + sb * sb).sqrt(),
                _ => false,
            };
            spatial || time
        })
    }

    /// Converges the estimates on the final statistics and assembles the
    /// result: the long memory's unless it disagrees with the short one.
    pub fn finish(mut self) -> BiasResult {
        let t = self.now_ns.unwrap_or(0);
        self.converge(t, false);
        let mut long = self.clone();
        long.converge(t, true);
        let use_long = !Self::step_detected(&self, &long, self.cfg.memory.step_detection_sigmas);
        let mut chosen = if use_long { long } else { self };
        if let Some(extra) = chosen.time_variance_from_spatial(t, use_long) {
            for (s, v) in chosen.time.sol.iter_mut().zip(extra) {
                if let Some((_, sig)) = s.as_mut() {
                    *sig = (*sig * *sig + v).sqrt();
                }
            }
        }
        chosen.refresh_applied(t);
        // The final estimates replace an update's row at the same time.
        chosen.history.retain(|h| h.time_ns != t);
        chosen.record_history(t);
        super::result::assemble(chosen.into_parts(t, use_long))
    }

    fn into_parts(self, t: i64, long: bool) -> super::result::Parts {
        super::result::Parts {
            t_ns: t,
            long,
            ids: self.ids,
            cfg: self.cfg,
            time_reference: self.time_reference,
            params: self.params,
            fits: self.fits,
            groups: self.time.groups,
            edge_keys: self.time.keys,
            time_sol: self.time.sol,
            collector: self.col,
            history: self.history,
        }
    }
}

impl BiasFeedback for BiasControl {
    fn correction(&self, sensor: SensorIdx) -> PlotCorrection {
        self.applied
            .get(sensor as usize)
            .copied()
            .unwrap_or(PlotCorrection::NONE)
    }

    fn observe(&mut self, obs: &Observation) {
        self.weights_at = None;
        let applied = self.correction(obs.sensor);
        self.col.observe(obs, &applied, &self.params);
    }

    fn track_ended(&mut self, track_id: u64) {
        self.col.track_ended(track_id);
    }

    fn track_correction(&self, track_id: u64, sensor: SensorIdx) -> Option<[f64; 2]> {
        self.track_specific(track_id, sensor)
    }

    fn tick(&mut self, time_ns: i64) {
        let now = self.now_ns.map_or(time_ns, |n| n.max(time_ns));
        self.now_ns = Some(now);
        let step = (self.cfg.feedback.update_interval_s * 1e9) as i64;
        if self.next_update_ns == i64::MIN {
            self.prior_t0_ns = Some(now);
            self.next_update_ns = now + step;
            self.next_history_ns = now + step;
            return;
        }
        if now >= self.next_update_ns {
            self.update(now);
            self.next_update_ns = now + step;
            if now >= self.next_history_ns {
                self.record_history(now);
                self.next_history_ns = now + (self.cfg.feedback.history_interval_s * 1e9) as i64;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::SensorKind;

    fn sensor(id: &str) -> Sensor {
        Sensor {
            id: id.into(),
            name: None,
            lat_deg: 50.0,
            lon_deg: 8.0,
            alt_m: 0.0,
            kind: SensorKind::Mssr,
            sigma_range_m: 50.0,
            sigma_azimuth_deg: 0.05,
            scan_period_s: 5.0,
            max_range_m: None,
            dimension: 2,
            time_reference: false,
        }
    }

    #[test]
    fn prior_is_in_force_from_the_first_plot_and_forgotten_at_tau() {
        use crate::bias::prior::{BiasPrior, SensorPrior};
        let sensors = [sensor("A"), sensor("B")];
        let mut params = [None; NPAR];
        params[0] = Some((120.0, 2.0));
        params[2] = Some((0.002, 1e-5));
        params[TIME] = Some((-0.15, 0.005));
        let prior = BiasPrior {
            file_name: "bias.json".into(),
            sha256: String::new(),
            sensors: vec![Some(SensorPrior { params }), None],
            warnings: vec![],
        };
        let ctl = BiasControl::new(&sensors, BiasConfig::default(), true, None)
            .unwrap()
            .with_prior(&prior)
            .unwrap();
        let c = ctl.correction(0);
        assert_eq!(c.range_offset_m, 120.0);
        assert_eq!(c.azimuth_bias_rad, 0.002);
        assert_eq!(c.time_offset_ns, 150_000_000);
        assert_eq!(c.noise_inflation, 1.0);
        // No prior: cold, as without the option.
        assert_eq!(ctl.correction(1).range_offset_m, 0.0);
        assert!(ctl.correction(1).noise_inflation > 1.0);
        // Information: the long memory's sigma scaled to one short memory,
        // decaying with tau_s.
        let mut ctl = ctl;
        ctl.tick(0);
        let cfg = BiasConfig::default();
        let (v, w0) = ctl.prior_at(0, 0, 0).unwrap();
        assert_eq!(v, 120.0);
        let scale = cfg.memory.tau_final_s / cfg.memory.tau_s;
        assert!((w0 - 1.0 / (4.0 * scale)).abs() < 1e-12);
        let t = (cfg.memory.tau_s * 1e9) as i64;
        let (_, w1) = ctl.prior_at(0, 0, t).unwrap();
        assert!((w1 / w0 - (-1.0f64).exp()).abs() < 1e-12);
        // Equal information: the mean, with sigma / sqrt(2).
        let s = (1.0 / w0).sqrt();
        let (e, es) = ctl.with_prior_info(0, 0, 0, 100.0, s);
        assert!((e - 110.0).abs() < 1e-9 && (es - s / 2f64.sqrt()).abs() < 1e-9);
        // Without a prior the data pass unchanged; a wrong-sized prior is
        // refused.
        assert_eq!(ctl.with_prior_info(1, 0, 0, 100.0, s), (100.0, s));
        let short = BiasPrior {
            sensors: vec![None],
            ..prior
        };
        assert!(BiasControl::new(&sensors, cfg, true, None)
            .unwrap()
            .with_prior(&short)
            .is_err());
    }

    #[test]
    fn config_is_validated_and_round_trips() {
        let c = BiasConfig::default();
        c.validate().unwrap();
        let j = serde_json::to_string(&c).unwrap();
        assert_eq!(serde_json::from_str::<BiasConfig>(&j).unwrap(), c);
        // Partial configs take the defaults, whatever section a field is in
        // (unknown keys are refused by the config file's reader).
        let p: BiasConfig =
            serde_json::from_str(r#"{"beta": 0.3, "weak_link_ratio": 0.2}"#).unwrap();
        assert_eq!(p.feedback.beta, 0.3);
        assert_eq!(p.graph.split.weak_link_ratio, 0.2);
        assert_eq!(p.memory.tau_s, c.memory.tau_s);
        let with = |f: fn(&mut BiasConfig)| {
            let mut b = c.clone();
            f(&mut b);
            b
        };
        for bad in [
            with(|b| b.feedback.beta = 1.0),
            with(|b| b.memory.tau_s = 0.0),
            with(|b| b.correction.noise_inflation = 0.5),
            with(|b| b.correction.min_weight = f64::NAN),
        ] {
            assert!(bad.validate().is_err());
            assert!(BiasControl::new(&[sensor("R1")], bad, true, None).is_err());
        }
    }

    /// A plot of sensor 0 sitting 30 m beyond the track, sensor 1 on it:
    /// the track-specific correction pulls sensor 0's plots towards the
    /// mean of the two (at most half the deviation, less by the Wiener
    /// shrinkage), radially only; off (the default) it gives nothing.
    #[test]
    fn track_correction_pulls_towards_the_sensor_mean() {
        let sensors = [sensor("A"), sensor("B")];
        let mut cfg = BiasConfig::default();
        cfg.feedback.track_correction_gain = 1.0;
        let mut ctl = BiasControl::new(&sensors, cfg, true, None).unwrap();
        let mut off = BiasControl::new(&sensors, BiasConfig::default(), true, None).unwrap();
        ctl.correcting = vec![true; 2];
        off.correcting = vec![true; 2];
        let (r, a) = (80_000.0f64, 40f64.to_radians());
        let ur = [a.sin(), a.cos()];
        for k in 0..40 {
            let s = (k % 2) as SensorIdx;
            let extra = if s == 0 { 30.0 } else { 0.0 };
            let pred = [r * ur[0], r * ur[1]];
            let rp = r + extra;
            let o = Observation {
                track_id: 9,
                sensor: s,
                time_ns: k as i64 * 2_000_000_000,
                plot_range_m: rp,
                plot_azimuth_rad: a,
                predicted_range_m: r,
                predicted_azimuth_rad: a,
                dx: [-extra * ur[0], -extra * ur[1]],
                cov: [2500.0, 0.0, 0.0, 2500.0],
                track_xy: pred,
                velocity: [150.0, 0.0],
                dxy_dheight: [0.0, 0.0],
                dxy_height_sigma: [0.0; 2],
                maneuvering: false,
                group: false,
                confirmed: true,
                reported: Default::default(),
            };
            ctl.observe(&o);
            off.observe(&o);
        }
        let c = ctl.track_correction(9, 0).expect("correction");
        assert!(c[0] > 5.0 && c[0] <= 15.0, "radial {}", c[0]);
        assert!(c[1].abs() < 1e-6, "cross {}", c[1]);
        let c1 = ctl.track_correction(9, 1).expect("correction");
        assert!(c1[0] < -5.0 && c1[0] >= -15.0, "partner radial {}", c1[0]);
        assert_eq!(off.track_correction(9, 0), None);
        assert_eq!(ctl.track_correction(10, 0), None);
    }

    /// The integrator runs the control on its own thread.
    #[test]
    fn bias_control_is_send_and_static() {
        fn check<T: Send + 'static>() {}
        check::<BiasControl>();
    }

    /// The weights the fit hands `correctable_now` are bit for bit the
    /// collector's, and an observation invalidates them.
    #[test]
    fn cached_spatial_weights_equal_the_collectors() {
        let sensors = [sensor("A"), sensor("B")];
        let mut ctl = BiasControl::new(&sensors, BiasConfig::default(), true, None).unwrap();
        for k in 0..60 {
            for s in 0..2u16 {
                let az = (k % 7) as f64 * 20f64.to_radians();
                let r = 40_000.0 + 9_000.0 * (k % 5) as f64;
                let o = Observation {
                    track_id: 1 + (k % 3) as u64,
                    sensor: s,
                    time_ns: k as i64 * 1_000_000_000 + s as i64,
                    plot_range_m: r + 20.0 * s as f64,
                    plot_azimuth_rad: az,
                    predicted_range_m: r,
                    predicted_azimuth_rad: az,
                    dx: [-20.0 * s as f64 * az.sin(), -20.0 * s as f64 * az.cos()],
                    cov: [2500.0, 0.0, 0.0, 2500.0],
                    track_xy: [r * az.sin(), r * az.cos()],
                    velocity: [150.0, 0.0],
                    dxy_dheight: [0.0, 0.0],
                    dxy_height_sigma: [0.0; 2],
                    maneuvering: false,
                    group: false,
                    confirmed: true,
                    reported: Default::default(),
                };
                ctl.observe(&o);
            }
        }
        let t = 61_000_000_000;
        ctl.fit_spatial(t, 0.5, false);
        assert_eq!(ctl.weights_at, Some(t));
        for i in 0..2 {
            let w = ctl.col.spatial_weight(i, t);
            assert!(w > 0.0);
            assert_eq!(ctl.spatial_weight(i, t).to_bits(), w.to_bits());
        }
        // Another time or a new observation: computed afresh.
        assert_eq!(
            ctl.spatial_weight(0, t + 1),
            ctl.col.spatial_weight(0, t + 1)
        );
        ctl.fit_spatial(t, 0.5, true);
        assert_eq!(ctl.weights_at, Some(t), "the long memory leaves them");
        ctl.observe(&Observation {
            track_id: 9,
            sensor: 0,
            time_ns: t,
            plot_range_m: 50_000.0,
            plot_azimuth_rad: 0.3,
            predicted_range_m: 50_000.0,
            predicted_azimuth_rad: 0.3,
            dx: [0.0, 0.0],
            cov: [2500.0, 0.0, 0.0, 2500.0],
            track_xy: [0.0, 50_000.0],
            velocity: [150.0, 0.0],
            dxy_dheight: [0.0, 0.0],
            dxy_height_sigma: [0.0; 2],
            maneuvering: false,
            group: false,
            confirmed: true,
            reported: Default::default(),
        });
        assert_eq!(ctl.weights_at, None);
    }

    #[test]
    fn estimates_known_only_to_kilometres_are_not_applied() {
        let sensors = [sensor("A")];
        let mut cfg = BiasConfig::default();
        cfg.correction.min_weight = 0.0;
        let mut ctl = BiasControl::new(&sensors, cfg.clone(), true, None).unwrap();
        let fit = |range_sigma: f64, gain: Option<(f64, f64)>, az_sigma_deg: f64| SpatialFit {
            range_offset_m: Some((150.0, range_sigma)),
            range_gain_ppm: gain,
            azimuth_bias_rad: Some((0.002, az_sigma_deg.to_radians())),
            ..empty_fit()
        };
        // The GIADS case: a few hundred samples after 20 s, sigma 4 km.
        ctl.fits[0] = fit(4016.0, Some((-37341.0, 20618.0)), 0.23);
        assert!(!ctl.correctable_now(0, 0));
        ctl.fits[0] = fit(
            2.0,
            Some((200.0, 2.0 * cfg.correction.max_correction_sigma_gain_ppm)),
            0.001,
        );
        assert!(!ctl.correctable_now(0, 0), "gain too uncertain");
        ctl.fits[0] = fit(
            2.0,
            None,
            2.0 * cfg.correction.max_correction_sigma_azimuth_deg,
        );
        assert!(!ctl.correctable_now(0, 0), "azimuth too uncertain");
        // Known well enough; a gain that is not estimated does not block.
        ctl.fits[0] = fit(cfg.correction.max_correction_sigma_range_m, None, 0.001);
        assert!(ctl.correctable_now(0, 0));
        ctl.fits[0] = fit(2.0, Some((200.0, 10.0)), 0.001);
        assert!(ctl.correctable_now(0, 0));
    }

    #[test]
    fn no_data_means_no_correction_and_null_estimates() {
        let sensors = [sensor("A"), sensor("B")];
        let mut ctl = BiasControl::new(&sensors, BiasConfig::default(), true, None).unwrap();
        // Below the weight threshold: no correction, inflated noise.
        let c = ctl.correction(0);
        assert_eq!(c.range_offset_m, 0.0);
        assert_eq!(
            c.noise_inflation,
            BiasConfig::default().correction.noise_inflation
        );
        assert_eq!(ctl.correction(7), PlotCorrection::NONE);
        for t in 0..100 {
            ctl.tick(t * 1_000_000_000);
        }
        let res = ctl.finish();
        for s in &res.json.sensors {
            assert!(!s.correctable);
            assert_eq!(s.values.range_offset_m, None);
            assert_eq!(s.values.time_offset_ms, None);
            assert_eq!(s.reason.as_deref(), Some("no overlap"));
        }
        // Without feedback nothing is ever corrected or inflated.
        let open = BiasControl::new(&sensors, BiasConfig::default(), false, None).unwrap();
        assert_eq!(open.correction(0), PlotCorrection::NONE);
    }
}
