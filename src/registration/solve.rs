//! Solves the summed reduced system of the whole night: all sensors' range
//! offset, gain, azimuth bias, clock offset and Mode C height nuisance at
//! once, the clock gauge per group, standard errors from the reduced
//! information inflated by the residual variance and checked against a
//! robust (sandwich) estimate over the time bins, and bias steps found by a
//! change-point scan over the bins. Owns no measurement model and no file
//! format.

use faer::Mat;

use super::collector::{index, Collected};
use super::config::RegistrationConfig;
use super::file::{BiasStepOut, RegistrationJson, SegmentsOut, SensorRegistration};
use super::{Param, NPAR, REGISTRATION_METHOD};
use crate::bias::linalg::{cholesky, cholesky_inverse, cholesky_solve};
use crate::model::{BiasValues, SensorIdx};

/// A group of the clock gauge (from the bias control's overlap graph).
#[derive(Debug, Clone, PartialEq)]
pub struct GaugeGroup {
    pub id: String,
    pub sensors: Vec<SensorIdx>,
    pub loosely_coupled: bool,
}

/// Weak priors that keep parameters without data finite (they then come
/// out with a standard error of the prior and are reported null): m, ppm,
/// mdeg, ms, m.
const PRIOR_SIGMA: [f64; NPAR] = [1e4, 1e4, 1e4, 1e6, 2e3];
/// A height nuisance left out is pinned at zero this tightly (m); a tied
/// one is held to the free sensors' mean at least this tightly.
const PINNED_SIGMA: f64 = 1e-3;
/// Sensors need this many plots in used segments on each side of a step.
const STEP_MIN_PLOTS: u64 = 100;

/// A step parameter: `param` of the `P` vector changes by the extra
/// unknown from bin key `from_bin` on.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Extra {
    param: usize,
    from_bin: i64,
}

struct Solution {
    /// Base parameters then the extras.
    x: Vec<f64>,
    /// Inverse of the regularised information (same order).
    cov: Mat<f64>,
}

struct Problem<'a> {
    col: &'a Collected,
    p: usize,
    /// Summed data information and score (no priors).
    n: Vec<f64>,
    g: Vec<f64>,
    c: f64,
    dof: f64,
    plots: Vec<u64>,
    /// Sensors without a height nuisance (none estimated, or no height
    /// information at all): pinned at zero.
    pinned_height: Vec<bool>,
    /// Sensors whose own data hold their height nuisance too loosely: tied
    /// to the free sensors' mean with `tie_sigma_m`, the spread of the
    /// Mode C error between sensors, so their range offset neither takes
    /// up a height error nor hides its uncertainty.
    tied_height: Vec<bool>,
    tie_sigma_m: f64,
    /// Clock components (sensors linked by clock information).
    components: Vec<Vec<usize>>,
}

impl<'a> Problem<'a> {
    fn new(col: &'a Collected, cfg: &RegistrationConfig) -> Self {
        let s = col.sensors;
        let p = NPAR * s;
        let mut n = vec![0.0; p * p];
        let mut g = vec![0.0; p];
        let (mut c, mut dof) = (0.0, 0.0);
        let mut plots = vec![0u64; s];
        for b in col.bins.values() {
            for (a, v) in n.iter_mut().zip(&b.n) {
                *a += v;
            }
            for (a, v) in g.iter_mut().zip(&b.g) {
                *a += v;
            }
            c += b.c;
            dof += b.dof;
            for (a, v) in plots.iter_mut().zip(&b.plots) {
                *a += v;
            }
        }
        let h = Param::Height as usize;
        let pinned_height = (0..s)
            .map(|i| {
                let d = n[index(i as SensorIdx, h) * p + index(i as SensorIdx, h)];
                !cfg.estimate_height || d <= 0.0
            })
            .collect();
        // Union-find over clock couplings.
        let mut parent: Vec<usize> = (0..s).collect();
        fn find(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        let t = Param::Time as usize;
        for i in 0..s {
            for j in (i + 1)..s {
                let v = n[index(i as SensorIdx, t) * p + index(j as SensorIdx, t)];
                if v != 0.0 {
                    let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                    if a != b {
                        parent[a.max(b)] = a.min(b);
                    }
                }
            }
        }
        let mut components: Vec<Vec<usize>> = Vec::new();
        let mut root_of = vec![usize::MAX; s];
        for i in 0..s {
            let r = find(&mut parent, i);
            if root_of[r] == usize::MAX {
                root_of[r] = components.len();
                components.push(Vec::new());
            }
            components[root_of[r]].push(i);
        }
        Problem {
            col,
            p,
            n,
            g,
            c,
            dof,
            plots,
            pinned_height,
            tied_height: vec![false; s],
            tie_sigma_m: PINNED_SIGMA,
            components,
        }
    }

    /// Data information between extra `e`'s parameter and base parameter
    /// `j`: the sums over the bins from the extra's start.
    fn suffix_row(&self, from_bin: i64, row: usize) -> (Vec<f64>, f64) {
        let mut r = vec![0.0; self.p];
        let mut gs = 0.0;
        for (_, b) in self.col.bins.range(from_bin..) {
            let base = row * self.p;
            for (a, v) in r.iter_mut().zip(&b.n[base..base + self.p]) {
                *a += v;
            }
            gs += b.g[row];
        }
        (r, gs)
    }

    /// The information matrix (data only) and score of base + extras.
    fn data_system(&self, extras: &[Extra]) -> (Vec<f64>, Vec<f64>) {
        let p = self.p;
        let d = p + extras.len();
        let mut a = vec![0.0; d * d];
        let mut rhs = vec![0.0; d];
        for i in 0..p {
            a[i * d..i * d + p].copy_from_slice(&self.n[i * p..(i + 1) * p]);
            rhs[i] = self.g[i];
        }
        for (e, ex) in extras.iter().enumerate() {
            let (row, gs) = self.suffix_row(ex.from_bin, ex.param);
            let k = p + e;
            for j in 0..p {
                a[k * d + j] = row[j];
                a[j * d + k] = row[j];
            }
            rhs[k] = gs;
            for (f, fx) in extras.iter().enumerate() {
                let (row2, _) = self.suffix_row(ex.from_bin.max(fx.from_bin), ex.param);
                a[k * d + p + f] = row2[fx.param];
            }
        }
        (a, rhs)
    }

    fn solve(&self, extras: &[Extra]) -> Option<Solution> {
        let p = self.p;
        let d = p + extras.len();
        let (mut a, rhs) = self.data_system(extras);
        for i in 0..self.col.sensors {
            for k in 0..NPAR {
                let j = index(i as SensorIdx, k);
                let s = if k == Param::Height as usize && self.pinned_height[i] {
                    PINNED_SIGMA
                } else {
                    PRIOR_SIGMA[k]
                };
                a[j * d + j] += 1.0 / (s * s);
            }
        }
        let h = Param::Height as usize;
        let free: Vec<usize> = (0..self.col.sensors)
            .filter(|&i| self.free_height(i))
            .map(|i| index(i as SensorIdx, h))
            .collect();
        let tie_w = 1.0 / (self.tie_sigma_m * self.tie_sigma_m);
        for i in (0..self.col.sensors).filter(|&i| self.tied_height[i]) {
            let j = index(i as SensorIdx, h);
            if free.is_empty() {
                a[j * d + j] += 1.0 / (PINNED_SIGMA * PINNED_SIGMA);
                continue;
            }
            // (x_j - mean of the free)^2 / tie^2, expanded.
            let w = 1.0 / free.len() as f64;
            let mut terms: Vec<(usize, f64)> = vec![(j, 1.0)];
            terms.extend(free.iter().map(|&f| (f, -w)));
            for &(u, cu) in &terms {
                for &(v, cv) in &terms {
                    a[u * d + v] += tie_w * cu * cv;
                }
            }
        }
        // Each clock component's common shift is not observable: pin it
        // with a penalty on the component's sum, scaled like its data.
        let t = Param::Time as usize;
        for comp in &self.components {
            let idx: Vec<usize> = comp.iter().map(|&i| index(i as SensorIdx, t)).collect();
            let lam = idx.iter().map(|&j| self.n[j * p + j]).sum::<f64>() / idx.len() as f64;
            let lam = if lam > 0.0 { lam } else { 1.0 };
            for &i in &idx {
                for &j in &idx {
                    a[i * d + j] += lam / idx.len() as f64;
                }
            }
        }
        let m = Mat::from_fn(d, d, |i, j| a[i * d + j]);
        let l = cholesky(&m)?;
        let mut b = Mat::from_fn(d, 1, |i, _| rhs[i]);
        cholesky_solve(&l, &mut b);
        let x: Vec<f64> = (0..d).map(|i| b[(i, 0)]).collect();
        if !x.iter().all(|v| v.is_finite()) {
            return None;
        }
        Some(Solution {
            x,
            cov: cholesky_inverse(&l),
        })
    }

    /// The sensor's height nuisance is estimated from its own data.
    fn free_height(&self, i: usize) -> bool {
        self.plots[i] > 0 && !self.pinned_height[i] && !self.tied_height[i]
    }

    /// Bias vector in force in bin `key`.
    fn effective(&self, sol: &Solution, extras: &[Extra], key: i64) -> Vec<f64> {
        let mut beta = sol.x[..self.p].to_vec();
        for (e, ex) in extras.iter().enumerate() {
            if key >= ex.from_bin {
                beta[ex.param] += sol.x[self.p + e];
            }
        }
        beta
    }

    /// Per-bin residual scores `g_k - N_k beta_k`.
    fn scores(&self, sol: &Solution, extras: &[Extra]) -> Vec<(i64, Vec<f64>)> {
        let p = self.p;
        self.col
            .bins
            .iter()
            .map(|(&key, b)| {
                let beta = self.effective(sol, extras, key);
                let r = (0..p)
                    .map(|i| {
                        let row = &b.n[i * p..(i + 1) * p];
                        b.g[i] - row.iter().zip(&beta).map(|(a, v)| a * v).sum::<f64>()
                    })
                    .collect();
                (key, r)
            })
            .collect()
    }

    /// Residual sum of squares at the solution (data only).
    fn chi2(&self, sol: &Solution, extras: &[Extra]) -> f64 {
        let (a, rhs) = self.data_system(extras);
        let d = rhs.len();
        let x = &sol.x;
        let mut quad = 0.0;
        for i in 0..d {
            quad += x[i] * (0..d).map(|j| a[i * d + j] * x[j]).sum::<f64>();
        }
        let gx: f64 = rhs.iter().zip(x).map(|(a, b)| a * b).sum();
        (self.c - 2.0 * gx + quad).max(0.0)
    }
}

/// Gauge transform of the clock entries: zero sum per group, or relative
/// to the reference sensor in its group. Returns, per sensor, the weights
/// `w` with `t_gauge(i) = sum_j w[j] t(j)`, or `None` where the clock is not
/// reported (no group with another sensor).
fn clock_gauge(
    s: usize,
    groups: &[GaugeGroup],
    reference: Option<SensorIdx>,
) -> Vec<Option<Vec<(usize, f64)>>> {
    let mut out = vec![None; s];
    for g in groups {
        if g.sensors.len() < 2 {
            continue;
        }
        let has_ref = reference.filter(|r| g.sensors.contains(r));
        for &i in &g.sensors {
            let w: Vec<(usize, f64)> = match has_ref {
                Some(r) => {
                    if i == r {
                        vec![(i as usize, 0.0)]
                    } else {
                        vec![(i as usize, 1.0), (r as usize, -1.0)]
                    }
                }
                None => {
                    let n = g.sensors.len() as f64;
                    g.sensors
                        .iter()
                        .map(|&j| (j as usize, if j == i { 1.0 - 1.0 / n } else { -1.0 / n }))
                        .collect()
                }
            };
            out[i as usize] = Some(w);
        }
    }
    out
}

/// A reported quantity: a linear combination of the solution.
type Combo = Vec<(usize, f64)>;

fn value(x: &[f64], c: &Combo) -> f64 {
    c.iter().map(|&(i, w)| w * x[i]).sum()
}

/// The combination's row of the covariance: `sum_i w_i cov[i, j]` for the
/// first `n` columns.
fn cov_row(cov: &Mat<f64>, c: &Combo, n: usize) -> Vec<f64> {
    (0..n)
        .map(|j| c.iter().map(|&(i, w)| w * cov[(i, j)]).sum())
        .collect()
}

fn variance(cov: &Mat<f64>, c: &Combo) -> f64 {
    let mut v = 0.0;
    for &(i, wi) in c {
        for &(j, wj) in c {
            v += wi * wj * cov[(i, j)];
        }
    }
    v.max(0.0)
}

/// Runs the whole solve. `ids` are the sensor ids (store order), `groups`
/// the clock gauge groups, `reference` the time reference.
pub fn solve(
    col: &Collected,
    ids: &[String],
    groups: &[GaugeGroup],
    reference: Option<SensorIdx>,
    cfg: &RegistrationConfig,
) -> RegistrationJson {
    let mut prob = Problem::new(col, cfg);
    let s = col.sensors;
    let p = prob.p;
    let mut sol = prob.solve(&[]);
    // The Mode C error's spread between sensors, measured while every
    // height nuisance is still free (each with its own variance, however
    // loose, so the moment estimate stays unbiased).
    let field_sigma_m = cfg.height_field_sigma_m.unwrap_or_else(|| {
        sol.as_ref().map_or(0.0, |so| {
            estimated_field_sigma(&prob, so, variance_factor(&prob, so))
        })
    });
    if let Some(so) = &sol {
        if tie_loose_heights(&mut prob, so, cfg) {
            prob.tie_sigma_m = field_sigma_m.max(PINNED_SIGMA);
            sol = prob.solve(&[]);
        }
    }
    let mut s2 = sol.as_ref().map_or(1.0, |so| variance_factor(&prob, so));
    let (sol, extras) = match sol {
        Some(so) => {
            let (so, extras) = search_steps(&prob, so, s2, cfg);
            (Some(so), extras)
        }
        None => (None, Vec::new()),
    };
    let chi2 = sol.as_ref().map_or(0.0, |so| prob.chi2(so, &extras));
    let dof = prob.dof - active_params(&prob) as f64 - extras.len() as f64;
    if dof > 0.0 {
        s2 = (chi2 / dof).max(1.0);
    }
    let gauge = clock_gauge(s, groups, reference);
    let field = sol
        .as_ref()
        .map(|_| HeightField::new(&prob, field_sigma_m, cfg))
        .unwrap_or_default();
    let est = sol.as_ref().map(|so| Estimates {
        so,
        extras: &extras,
        p,
        gauge: &gauge,
        scores: prob.scores(so, &extras),
        field: &field,
        s2,
    });
    let limits = sigma_limits(cfg);
    let sensors_out = (0..s)
        .map(|i| sensor_entry(i, &ids[i], &prob, est.as_ref(), groups, &limits))
        .collect();
    let steps = est
        .as_ref()
        .map(|e| report_steps(e, ids, col.bin_ns))
        .unwrap_or_default();
    let c = &col.counts;
    RegistrationJson {
        format: super::file::REGISTRATION_FORMAT.into(),
        method: REGISTRATION_METHOD.into(),
        time_gauge: match reference {
            Some(r) => format!(
                "relative to {} within its group; zero sum per other group",
                ids[r as usize]
            ),
            None => "zero sum per group".into(),
        },
        time_reference: reference.map(|r| ids[r as usize].clone()),
        sensors: sensors_out,
        steps,
        chi2_per_dof: if dof > 0.0 { chi2 / dof } else { 0.0 },
        degrees_of_freedom: dof.max(0.0),
        bins: col.bins.len() as u64,
        bin_s: col.bin_ns as f64 * 1e-9,
        height_field_sigma_m: field.sigma_m,
        height_field_length_km: cfg.height_field_length_km,
        segments: SegmentsOut {
            used: c.used,
            single_sensor: c.single_sensor,
            misfit: c.misfit,
            degenerate: c.degenerate,
            rejected_plots: c.rejected_plots,
            maneuvering_plots: c.maneuvering_plots,
            high_elevation_plots: c.high_elevation_plots,
            group_plots: c.group_plots,
        },
    }
}

/// The residual variance factor of the base model (at least 1): standard
/// errors are inflated by it, and the field's spread is measured with it.
fn variance_factor(prob: &Problem, so: &Solution) -> f64 {
    let dof = prob.dof - active_params(prob) as f64;
    if dof > 0.0 {
        (prob.chi2(so, &[]) / dof).max(1.0)
    } else {
        1.0
    }
}

/// The height nuisance stays free only where it does not blur the range
/// offset beyond the allowed inflation; elsewhere it is tied to the free
/// sensors' mean. Returns whether any was tied (the system then changed).
fn tie_loose_heights(prob: &mut Problem, so: &Solution, cfg: &RegistrationConfig) -> bool {
    let mut changed = false;
    for i in 0..prob.col.sensors {
        if !prob.free_height(i) {
            continue;
        }
        let (r, h) = (
            index(i as SensorIdx, Param::RangeOffset as usize),
            index(i as SensorIdx, Param::Height as usize),
        );
        let (vr, vh, vrh) = (so.cov[(r, r)], so.cov[(h, h)], so.cov[(r, h)]);
        let cond = (vr - vrh * vrh / vh).max(0.0);
        if vr > cfg.max_height_inflation.powi(2) * cond {
            prob.tied_height[i] = true;
            changed = true;
        }
    }
    changed
}

/// Greedy change-point search: the most significant step first, then the
/// rest given it, since a step not yet modelled inflates the scan's
/// statistics at every other boundary. Returns the solution with the steps.
fn search_steps(
    prob: &Problem,
    mut so: Solution,
    s2: f64,
    cfg: &RegistrationConfig,
) -> (Solution, Vec<Extra>) {
    let mut extras: Vec<Extra> = Vec::new();
    for _ in 0..(2 * prob.col.sensors) {
        let Some(best) = best_step(prob, &so, &extras, s2, cfg) else {
            break;
        };
        let mut trial = extras.clone();
        trial.extend(best);
        match prob.solve(&trial) {
            Some(ns) => {
                extras = trial;
                so = ns;
            }
            None => break,
        }
    }
    (so, extras)
}

/// Units of the reported values: m, ppm, deg, ms, m.
const UNIT: [f64; NPAR] = [1.0, 1.0, 1e-3, 1.0, 1.0];

/// Largest standard error a value is reported with, in the solve's units.
fn sigma_limits(cfg: &RegistrationConfig) -> [f64; NPAR] {
    [
        cfg.max_sigma_range_m,
        cfg.max_sigma_gain_ppm,
        cfg.max_sigma_azimuth_deg * 1e3,
        cfg.max_sigma_time_ms,
        f64::INFINITY,
    ]
}

/// The final solution with what its reported values and standard errors
/// need, so that the sensors and the steps are reported in the same gauge
/// with the same variance terms.
struct Estimates<'a> {
    so: &'a Solution,
    extras: &'a [Extra],
    p: usize,
    gauge: &'a [Option<Vec<(usize, f64)>>],
    /// Per-bin residual scores at the solution.
    scores: Vec<(i64, Vec<f64>)>,
    field: &'a HeightField,
    s2: f64,
}

impl Estimates<'_> {
    /// Reported combination before any step: clocks in their group's gauge.
    fn start_combo(&self, i: usize, k: usize) -> Option<Combo> {
        if k == Param::Time as usize {
            Some(
                self.gauge[i]
                    .as_ref()?
                    .iter()
                    .map(|&(j, w)| (index(j as SensorIdx, k), w))
                    .collect(),
            )
        } else {
            Some(vec![(index(i as SensorIdx, k), 1.0)])
        }
    }

    /// Reported combination at the end state: base plus every step.
    fn end_combo(&self, i: usize, k: usize) -> Option<Combo> {
        let mut c = self.start_combo(i, k)?;
        let base: Vec<(usize, f64)> = c.clone();
        for (e, ex) in self.extras.iter().enumerate() {
            for &(j, w) in &base {
                if ex.param == j {
                    c.push((self.p + e, w));
                }
            }
        }
        Some(c)
    }

    /// Robust variance of a combination: the spread of its influence over
    /// the time bins, which holds where the model's variance is too
    /// optimistic.
    fn sandwich(&self, c: &Combo) -> f64 {
        let p = self.p;
        let kb = self.scores.len();
        if kb < 2 {
            return 0.0;
        }
        let row = cov_row(&self.so.cov, c, p + self.extras.len());
        let mut v = 0.0;
        for (key, r) in &self.scores {
            let mut u: f64 = row[..p].iter().zip(r).map(|(a, b)| a * b).sum();
            for (e, ex) in self.extras.iter().enumerate() {
                if *key >= ex.from_bin {
                    u += row[p + e] * r[ex.param];
                }
            }
            v += u * u;
        }
        v * kb as f64 / (kb - 1) as f64
    }

    /// The reported standard error: the larger of the model's and the
    /// robust one, plus what the unmodelled regional height field can do.
    fn sigma(&self, c: &Combo) -> f64 {
        ((self.s2 * variance(&self.so.cov, c)).max(self.sandwich(c))
            + self.field.variance(self.so, c, self.p))
        .sqrt()
    }

    /// A change within the night: the static field cancels.
    fn change_sigma(&self, c: &Combo) -> f64 {
        (self.s2 * variance(&self.so.cov, c))
            .max(self.sandwich(c))
            .sqrt()
    }
}

/// One sensor's entry: a value only where its standard error is within
/// the limit, and the reason for what is missing in the bias control's
/// vocabulary (bias.json `reason`), so both files read alike.
fn sensor_entry(
    i: usize,
    id: &str,
    prob: &Problem,
    est: Option<&Estimates>,
    groups: &[GaugeGroup],
    limits: &[f64; NPAR],
) -> SensorRegistration {
    let group = groups
        .iter()
        .find(|g| g.sensors.contains(&(i as SensorIdx)));
    let mut vals: [Option<(f64, f64)>; NPAR] = [None; NPAR];
    let mut reason: Option<String> = None;
    if let Some(est) = est {
        if prob.plots[i] > 0 {
            for k in 0..NPAR {
                if k == Param::Height as usize && prob.pinned_height[i] {
                    continue;
                }
                let Some(c) = est.end_combo(i, k) else {
                    continue;
                };
                let sd = est.sigma(&c);
                if sd.is_finite() && sd <= limits[k] {
                    vals[k] = Some((value(&est.so.x, &c) * UNIT[k], sd * UNIT[k]));
                }
            }
        }
    }
    let spatial_ok = vals[..3].iter().all(|v| v.is_some());
    if prob.plots[i] == 0 {
        reason = Some("no overlap".into());
    } else if !spatial_ok {
        reason = Some("too few samples".into());
    } else if vals[Param::Time as usize].is_none() {
        reason = Some(match group {
            Some(g) if g.loosely_coupled => "loosely coupled".into(),
            _ => "no overlap".into(),
        });
    }
    let get = |k: usize| vals[k].map(|v| v.0);
    let sig = |k: usize| vals[k].map(|v| v.1);
    SensorRegistration {
        id: id.to_string(),
        values: BiasValues {
            range_offset_m: get(0),
            range_offset_sigma_m: sig(0),
            range_gain_ppm: get(1),
            range_gain_sigma_ppm: sig(1),
            azimuth_bias_deg: get(2),
            azimuth_bias_sigma_deg: sig(2),
            time_offset_ms: get(3),
            time_offset_sigma_ms: sig(3),
        },
        height_offset_m: get(4),
        height_offset_sigma_m: sig(4),
        group: group.map(|g| g.id.clone()),
        correctable: spatial_ok,
        plots: prob.plots[i],
        reason,
    }
}

/// The steps found, each with the state before and after it and its
/// change, sorted by sensor, time and parameter so the report is stable.
fn report_steps(est: &Estimates, ids: &[String], bin_ns: i64) -> Vec<BiasStepOut> {
    let (so, p) = (est.so, est.p);
    let mut steps = Vec::new();
    for (e, ex) in est.extras.iter().enumerate() {
        let (i, k) = (ex.param / NPAR, ex.param % NPAR);
        let (Some(cs), Some(ce)) = (est.start_combo(i, k), est.end_combo(i, k)) else {
            continue;
        };
        let change: Combo = vec![(p + e, 1.0)];
        let delta_sd = est.change_sigma(&change);
        let time_ns = ex.from_bin * bin_ns;
        steps.push(BiasStepOut {
            sensor: ids[i].clone(),
            parameter: Param::ALL[k].name().to_string(),
            time_ns,
            time: crate::util::format_utc_ns(time_ns),
            before: value(&so.x, &cs) * UNIT[k],
            before_sigma: est.sigma(&cs) * UNIT[k],
            after: value(&so.x, &ce) * UNIT[k],
            after_sigma: est.sigma(&ce) * UNIT[k],
            change: so.x[p + e] * UNIT[k],
            change_sigma: delta_sd * UNIT[k],
            significance: (so.x[p + e] / delta_sd).abs(),
        });
    }
    steps.sort_by(|a, b| {
        (a.sensor.as_str(), a.time_ns, a.parameter.as_str()).cmp(&(
            b.sensor.as_str(),
            b.time_ns,
            b.parameter.as_str(),
        ))
    });
    steps
}

/// The consider covariance of the Mode C height error's regional field:
/// the biases' sensitivity to a height error in each plane cell (summed
/// from the segments, through the solved system's inverse) and a Gaussian
/// covariance of the field between cells. The per-sensor height nuisance
/// takes each sensor's mean, so only the field about it remains.
#[derive(Default)]
struct HeightField {
    /// Per cell: the summed score sensitivity (`P`).
    q: Vec<Vec<f64>>,
    /// Per cell: (other cell, field covariance m^2), itself included.
    neighbours: Vec<Vec<(usize, f64)>>,
    /// Standard deviation (m) of the field in force (0: none carried).
    sigma_m: f64,
}

impl HeightField {
    fn new(prob: &Problem, sigma_m: f64, cfg: &RegistrationConfig) -> HeightField {
        let cells = &prob.col.height_cells;
        if sigma_m <= 0.0 || cells.is_empty() {
            return HeightField::default();
        }
        let cell = prob.col.cell_m;
        let len = cfg.height_field_length_km * 1e3;
        let centres: Vec<(f64, f64)> = cells
            .keys()
            .map(|&(cx, cy)| ((cx as f64 + 0.5) * cell, (cy as f64 + 0.5) * cell))
            .collect();
        let var = sigma_m * sigma_m;
        // Beyond 4 correlation lengths the covariance is below 3.4e-4 of the
        // variance.
        let reach2 = (4.0 * len) * (4.0 * len);
        let neighbours = centres
            .iter()
            .map(|&(xa, ya)| {
                centres
                    .iter()
                    .enumerate()
                    .filter_map(|(b, &(xb, yb))| {
                        let d2 = (xa - xb) * (xa - xb) + (ya - yb) * (ya - yb);
                        (d2 <= reach2).then(|| (b, var * (-0.5 * d2 / (len * len)).exp()))
                    })
                    .collect()
            })
            .collect();
        HeightField {
            q: cells.values().cloned().collect(),
            neighbours,
            sigma_m,
        }
    }

    fn variance(&self, so: &Solution, c: &Combo, p: usize) -> f64 {
        if self.q.is_empty() {
            return 0.0;
        }
        let row = cov_row(&so.cov, c, p);
        let u: Vec<f64> = self
            .q
            .iter()
            .map(|q| row.iter().zip(q).map(|(a, b)| a * b).sum())
            .collect();
        let mut v = 0.0;
        for (a, nb) in self.neighbours.iter().enumerate() {
            let mut acc = 0.0;
            for &(b, k) in nb {
                acc += k * u[b];
            }
            v += u[a] * acc;
        }
        v.max(0.0)
    }
}

/// The field's spread as the sensors see it: the variance of the
/// estimated height nuisances across sensors less their own variance
/// (0 with fewer than three).
fn estimated_field_sigma(prob: &Problem, so: &Solution, s2: f64) -> f64 {
    let h = Param::Height as usize;
    let est: Vec<(f64, f64)> = (0..prob.col.sensors)
        .filter(|&i| prob.free_height(i))
        .map(|i| {
            let j = index(i as SensorIdx, h);
            (so.x[j], s2 * so.cov[(j, j)])
        })
        .collect();
    let n = est.len();
    if n < 3 {
        return 0.0;
    }
    let mean = est.iter().map(|e| e.0).sum::<f64>() / n as f64;
    let spread = est.iter().map(|e| (e.0 - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let own = est.iter().map(|e| e.1).sum::<f64>() / n as f64;
    (spread - own).max(0.0).sqrt()
}

fn active_params(prob: &Problem) -> usize {
    (0..prob.col.sensors)
        .filter(|&i| prob.plots[i] > 0)
        .map(|i| if !prob.free_height(i) { NPAR - 1 } else { NPAR })
        .sum()
}

/// The most significant bias step not yet in the model: a sensor and a
/// bin boundary at which its four biases change jointly (a maintenance
/// changes several at once), tested with the joint chi-square; the step's
/// parameters are those whose own change is significant and large enough
/// to matter. Steps of one sensor are at least `step_min_side_s` apart, so
/// a step inside a bin is found once, at the nearer boundary.
fn best_step(
    prob: &Problem,
    sol: &Solution,
    extras: &[Extra],
    s2: f64,
    cfg: &RegistrationConfig,
) -> Option<Vec<Extra>> {
    let p = prob.p;
    let keys: Vec<i64> = prob.col.bins.keys().copied().collect();
    if keys.len() < 3 {
        return None;
    }
    let bin_ns = prob.col.bin_ns;
    let side = (cfg.step_min_side_s * 1e9 / bin_ns as f64).ceil() as i64;
    let scores = prob.scores(sol, extras);
    let s = prob.col.sensors;
    let total = &prob.plots;
    let (first, last) = (keys[0], keys[keys.len() - 1]);
    let per_bin_before = plots_before_bins(prob);
    let scan = StepScan {
        prob,
        sol,
        extras,
        // Each extra's information row from its own start: a candidate's
        // column against extra e needs N summed from max(k, k_e).
        extra_rows: extras
            .iter()
            .map(|ex| prob.suffix_row(ex.from_bin, ex.param).0)
            .collect(),
        s2,
        cfg,
        min_size: [
            cfg.step_min_range_m,
            cfg.step_min_gain_ppm,
            cfg.step_min_azimuth_deg * 1e3,
            cfg.step_min_time_ms,
        ],
    };
    let mut suffix_n = vec![0.0; p * p];
    let mut suffix_r = vec![0.0; p];
    let mut best: Option<(f64, Vec<Extra>)> = None;
    let bins: Vec<&super::collector::Bin> = prob.col.bins.values().collect();
    for bi in (0..bins.len()).rev() {
        let key = keys[bi];
        for (a, v) in suffix_n.iter_mut().zip(&bins[bi].n) {
            *a += v;
        }
        for (a, v) in suffix_r.iter_mut().zip(&scores[bi].1) {
            *a += v;
        }
        if key - first < side || last + 1 - key < side {
            continue;
        }
        for i in 0..s {
            let (nb, na) = (per_bin_before[bi][i], total[i] - per_bin_before[bi][i]);
            if nb < STEP_MIN_PLOTS || na < STEP_MIN_PLOTS {
                continue;
            }
            let near = extras
                .iter()
                .any(|e| e.param / NPAR == i && (e.from_bin - key).abs() < side);
            if near {
                continue;
            }
            let Some((stat, chosen)) = scan.candidate(i, key, &suffix_n, &suffix_r) else {
                continue;
            };
            if best.as_ref().is_none_or(|(bt, _)| stat > *bt) {
                best = Some((stat, chosen));
            }
        }
    }
    best.map(|(_, e)| e)
}

/// Per bin, every sensor's plot count in the bins before it.
fn plots_before_bins(prob: &Problem) -> Vec<Vec<u64>> {
    let mut before = vec![0u64; prob.col.sensors];
    let mut per_bin_before: Vec<Vec<u64>> = Vec::with_capacity(prob.col.bins.len());
    for b in prob.col.bins.values() {
        per_bin_before.push(before.clone());
        for (a, v) in before.iter_mut().zip(&b.plots) {
            *a += v;
        }
    }
    per_bin_before
}

/// What the scan for a bias step shares across its candidates.
struct StepScan<'a> {
    prob: &'a Problem<'a>,
    sol: &'a Solution,
    extras: &'a [Extra],
    extra_rows: Vec<Vec<f64>>,
    s2: f64,
    cfg: &'a RegistrationConfig,
    /// Smallest step worth reporting per parameter, in the solver's units.
    min_size: [f64; 4],
}

impl StepScan<'_> {
    /// The score test of a step of sensor `i`'s parameters from bin `key`
    /// on (the information `suffix_n` and score `suffix_r` summed from that
    /// bin): its statistic and the parameters that stepped, when it passes.
    fn candidate(
        &self,
        i: usize,
        key: i64,
        suffix_n: &[f64],
        suffix_r: &[f64],
    ) -> Option<(f64, Vec<Extra>)> {
        let (prob, sol, extras, cfg) = (self.prob, self.sol, self.extras, self.cfg);
        let p = prob.p;
        let d = p + extras.len();
        let clock_ok = !prob
            .components
            .iter()
            .any(|c| c.len() < 2 && c.contains(&i));
        let params: Vec<usize> = (0..4)
            .filter(|&k| k != Param::Time as usize || clock_ok)
            .collect();
        let q = params.len();
        // Candidate columns (base + extras) of the sensor's parameters.
        let cols: Vec<Vec<f64>> = params
            .iter()
            .map(|&k| {
                let j = index(i as SensorIdx, k);
                let mut a = vec![0.0; d];
                for r in 0..p {
                    a[r] = suffix_n[r * p + j];
                }
                for (e, ex) in extras.iter().enumerate() {
                    a[p + e] = if key >= ex.from_bin {
                        suffix_n[ex.param * p + j]
                    } else {
                        self.extra_rows[e][j]
                    };
                }
                a
            })
            .collect();
        // C a for each column.
        let ca: Vec<Vec<f64>> = cols
            .iter()
            .map(|a| {
                (0..d)
                    .map(|r| (0..d).map(|c| sol.cov[(r, c)] * a[c]).sum())
                    .collect()
            })
            .collect();
        let mut schur = nalgebra::DMatrix::<f64>::zeros(q, q);
        let mut e = nalgebra::DVector::<f64>::zeros(q);
        for (x, &kx) in params.iter().enumerate() {
            let jx = index(i as SensorIdx, kx);
            e[x] = suffix_r[jx];
            for (y, &ky) in params.iter().enumerate() {
                let jy = index(i as SensorIdx, ky);
                let quad: f64 = cols[x].iter().zip(&ca[y]).map(|(a, b)| a * b).sum();
                schur[(x, y)] = suffix_n[jx * p + jy] - quad;
            }
        }
        let ch = schur.clone().cholesky()?;
        let delta = ch.solve(&e);
        let stat = e.dot(&delta) / self.s2;
        if stat < cfg.step_sigmas * cfg.step_sigmas {
            return None;
        }
        let cov = ch.inverse() * self.s2;
        let chosen: Vec<Extra> = params
            .iter()
            .enumerate()
            .filter(|&(x, &k)| {
                let z = delta[x].abs() / cov[(x, x)].max(0.0).sqrt();
                z >= 0.5 * cfg.step_sigmas && delta[x].abs() >= self.min_size[k]
            })
            .map(|(_, &k)| Extra {
                param: index(i as SensorIdx, k),
                from_bin: key,
            })
            .collect();
        (!chosen.is_empty()).then_some((stat, chosen))
    }
}
