//! One track segment's contribution to the whole-night registration: the
//! segment's plots, a smooth trajectory fitted to them with robust weights,
//! and the segment's normal equations with the trajectory eliminated (its
//! Schur complement), so that only the sensors x parameters block is kept.
//! Owns the measurement model; must not know how segments are cut from the
//! replay or how the reduced systems are summed.
//!
//! The model is written on the raw reported measurement, in the sensor's
//! polar coordinates, where the four contract biases enter linearly
//! (CONTRACT section 2):
//!
//! - range = (1 + k) rho(x(t - dt), H) + dr
//! - azimuth = alpha(x(t - dt), H) + dtheta
//!
//! with `x` the segment's quadratic trajectory in the system plane and `H`
//! the target's height: the plot's Mode C minus the sensor's height
//! nuisance `dh` (barometric minus true), or, for a plot without Mode C,
//! the height the tracker used plus a segment height offset (a trajectory
//! parameter with a prior). The trajectory and the polar mapping are
//! linearised at a fit made with the corrections the online control had in
//! force; the biases themselves enter exactly, so the estimate does not
//! depend on how good those corrections were beyond second order.

use nalgebra::{Matrix2, Matrix6, SMatrix, SVector, Vector2, Vector6};

use super::config::RegistrationConfig;
use super::{Param, NPAR};
use crate::geo::SensorGeometry;
use crate::model::SensorIdx;

/// Trajectory parameters: position, velocity, acceleration (x, y
/// interleaved) and the segment height offset.
const NTRAJ: usize = 7;

/// One plot of a segment, as reported, with the correction in force when
/// it was associated (the linearisation point).
#[derive(Debug, Clone, Copy)]
pub(super) struct SegPlot {
    pub sensor: SensorIdx,
    /// Reported time (ns).
    pub time_ns: i64,
    pub range_m: f64,
    pub azimuth_rad: f64,
    pub mode_c_m: Option<f64>,
    /// Height the tracker projected the plot at (m).
    pub alt_m: f64,
    pub alt_measured: bool,
    /// Correction in force: range offset (m), gain (ppm), azimuth (rad),
    /// time offset (s).
    pub corr: [f64; 4],
}

/// What a sensor contributes, needed to evaluate its plots.
#[derive(Debug, Clone)]
pub(super) struct SensorModel {
    pub geom: SensorGeometry,
    pub sigma_range_m: f64,
    pub sigma_azimuth_rad: f64,
    pub site_alt_m: f64,
}

/// Why a segment gave nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Dropped {
    /// Fewer than two sensors with enough plots: the trajectory absorbs
    /// everything a single sensor says about its biases.
    SingleSensor,
    /// The robust fit still does not describe the plots (a manoeuvre the
    /// quadratic cannot follow, a misassociated track).
    Misfit,
    /// A plot projected to a non-finite position or the system was singular.
    Degenerate,
}

/// A segment's reduced normal equations in the biases of the sensors it
/// involves (`sensors`, ascending; parameters `NPAR` per sensor in the
/// order of `super::Param`).
#[derive(Debug, Clone)]
pub(super) struct Reduced {
    pub time_ns: i64,
    pub sensors: Vec<SensorIdx>,
    /// Row-major `(NPAR m) x (NPAR m)`.
    pub n: Vec<f64>,
    pub g: Vec<f64>,
    /// Weighted sum of squares of the absolute pseudo-measurements after the
    /// trajectory's elimination: with `n` and `g`, the residual sum of
    /// squares at any bias vector.
    pub c: f64,
    /// Degrees of freedom of the residual (plot equations minus trajectory
    /// parameters).
    pub dof: f64,
    /// Plots used per involved sensor (weight > 0), same order as `sensors`.
    pub used: Vec<u64>,
    /// Sensitivity of the reduced score `g` to a Mode C height error of
    /// 1 m common to the segment's heights from Mode C (its Mode C plots,
    /// and its height-less plots at a Mode C track height), after the
    /// trajectory's elimination: what a regional pressure field that the
    /// per-sensor height nuisance does not hold does to the biases.
    pub q: Vec<f64>,
    /// The segment's plane position at `time_ns` (m).
    pub xy: [f64; 2],
    /// Plots the robust fit gave zero weight.
    pub rejected: u64,
}

fn huber(d: f64, k: f64, reject: f64) -> f64 {
    if !d.is_finite() || d > reject {
        0.0
    } else if d <= k {
        1.0
    } else {
        k / d
    }
}

fn feasible_alt(site_alt_m: f64, range_m: f64, alt_m: f64) -> f64 {
    let reach = 0.9 * range_m;
    alt_m.clamp(site_alt_m - reach, site_alt_m + reach)
}

fn wrap_pi(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut x = a.rem_euclid(t);
    if x > std::f64::consts::PI {
        x -= t;
    }
    x
}

/// Basis of the quadratic trajectory at time `tau` (s): position row for x
/// and y.
fn phi(tau: f64) -> SMatrix<f64, 2, 6> {
    let q = 0.5 * tau * tau;
    SMatrix::<f64, 2, 6>::from_row_slice(&[
        1.0, 0.0, tau, 0.0, q, 0.0, //
        0.0, 1.0, 0.0, tau, 0.0, q,
    ])
}

/// A plot projected once with the corrections in force: the robust fit
/// reweights these without going back to polar coordinates.
struct Prepared {
    tau: f64,
    xy: Vector2<f64>,
    w_plane: Matrix2<f64>,
    h0: f64,
    weight: f64,
}

/// Reduces one segment (plots in any order, at least two sensors).
pub(super) fn reduce(
    plots: &[SegPlot],
    sensors: &[SensorModel],
    cfg: &RegistrationConfig,
) -> Result<Reduced, Dropped> {
    let n = plots.len();
    if n < 2 * cfg.min_plots_per_sensor as usize {
        return Err(Dropped::SingleSensor);
    }
    let t_ref = plots[n / 2].time_ns;
    let mut prep = prepare(plots, sensors, t_ref, cfg)?;
    let mut theta = robust_fit(&mut prep, cfg)?;
    let sensors_kept = kept_sensors(plots, &prep, cfg)?;
    let (rejected, used_n) = check_fit(plots, &mut prep, &sensors_kept, &theta, cfg)?;
    let model = Linearisation {
        plots,
        prep: &prep,
        sensors,
        kept: &sensors_kept,
        mode_c_slots: mode_c_slots(plots, &prep, &sensors_kept),
        cfg,
    };
    let sys = model.relinearise(&mut theta)?;
    let red = eliminate(&sys)?;
    let dof = 2.0 * used_n as f64 - 6.0 - if sys.has_free_height { 1.0 } else { 0.0 };
    Ok(Reduced {
        time_ns: t_ref,
        sensors: sensors_kept,
        n: red.n,
        g: red.g,
        c: red.c,
        dof,
        used: sys.used,
        rejected,
        q: red.q,
        xy: [theta[0], theta[1]],
    })
}

/// Plane positions with the corrections in force: the robust fit needs
/// the plots where the online control put them, each with its plane
/// covariance (range, azimuth and height uncertainty).
fn prepare(
    plots: &[SegPlot],
    sensors: &[SensorModel],
    t_ref: i64,
    cfg: &RegistrationConfig,
) -> Result<Vec<Prepared>, Dropped> {
    let mut prep = Vec::with_capacity(plots.len());
    for p in plots {
        let sm = &sensors[p.sensor as usize];
        let [dr0, k0, th0, dt0] = p.corr;
        let r_c = (p.range_m - dr0) / (1.0 + k0 * 1e-6);
        let a_c = p.azimuth_rad - th0;
        let h0 = feasible_alt(sm.site_alt_m, r_c, p.mode_c_m.unwrap_or(p.alt_m));
        let (xy, j, dxy_dh) = sm.geom.plane_from_polar_with_height(r_c, a_c, h0);
        let var_h = height_variance(p, cfg);
        let rp = Matrix2::new(
            sm.sigma_range_m * sm.sigma_range_m,
            0.0,
            0.0,
            sm.sigma_azimuth_rad * sm.sigma_azimuth_rad,
        );
        let cov = j * rp * j.transpose() + dxy_dh * dxy_dh.transpose() * var_h;
        let Some(w_plane) = cov.try_inverse() else {
            return Err(Dropped::Degenerate);
        };
        if !(xy[0].is_finite() && xy[1].is_finite() && w_plane.iter().all(|v| v.is_finite())) {
            return Err(Dropped::Degenerate);
        }
        let tau = (p.time_ns - t_ref) as f64 * 1e-9 - dt0;
        prep.push(Prepared {
            tau,
            xy,
            w_plane,
            h0,
            weight: 1.0,
        });
    }
    Ok(prep)
}

/// Iteratively reweighted fit of the quadratic (Huber weights on the
/// Mahalanobis distance, gross outliers rejected): the trajectory the
/// model is linearised at must not follow a few bad plots. Leaves the
/// final weights in `prep`.
fn robust_fit(prep: &mut [Prepared], cfg: &RegistrationConfig) -> Result<Vector6<f64>, Dropped> {
    let mut theta = Vector6::<f64>::zeros();
    for it in 0..5 {
        let mut m = Matrix6::<f64>::zeros();
        let mut b = Vector6::<f64>::zeros();
        for q in prep.iter() {
            if q.weight == 0.0 {
                continue;
            }
            let f = phi(q.tau);
            let fw = f.transpose() * q.w_plane * q.weight;
            m += fw * f;
            b += fw * q.xy;
        }
        let Some(ch) = m.cholesky() else {
            return Err(Dropped::Degenerate);
        };
        theta = ch.solve(&b);
        if it == 4 {
            break;
        }
        for q in prep.iter_mut() {
            let e = q.xy - phi(q.tau) * theta;
            let d = (e.transpose() * q.w_plane * e)[(0, 0)].max(0.0).sqrt();
            q.weight = huber(d, cfg.huber_k, cfg.reject_sigmas);
        }
    }
    Ok(theta)
}

/// Per-sensor plot counts after the robust weights; sensors with too few
/// plots leave the segment, and a segment left with one sensor says
/// nothing about biases (the trajectory absorbs them).
fn kept_sensors(
    plots: &[SegPlot],
    prep: &[Prepared],
    cfg: &RegistrationConfig,
) -> Result<Vec<SensorIdx>, Dropped> {
    let mut slots: Vec<SensorIdx> = plots.iter().map(|p| p.sensor).collect();
    slots.sort_unstable();
    slots.dedup();
    let mut counts = vec![0u64; slots.len()];
    for (p, q) in plots.iter().zip(prep) {
        if q.weight > 0.0 {
            counts[slots.binary_search(&p.sensor).unwrap()] += 1;
        }
    }
    let keep: Vec<bool> = counts
        .iter()
        .map(|&c| c >= cfg.min_plots_per_sensor as u64)
        .collect();
    if keep.iter().filter(|&&k| k).count() < 2 {
        return Err(Dropped::SingleSensor);
    }
    Ok(slots
        .iter()
        .zip(&keep)
        .filter(|(_, &k)| k)
        .map(|(&s, _)| s)
        .collect())
}

/// Gives the plots of sensors that left the segment zero weight and
/// refuses a fit the quadratic does not describe, before any work on the
/// polar model. Returns the plots the robust fit rejected and the plots
/// used.
fn check_fit(
    plots: &[SegPlot],
    prep: &mut [Prepared],
    kept: &[SensorIdx],
    theta: &Vector6<f64>,
    cfg: &RegistrationConfig,
) -> Result<(u64, usize), Dropped> {
    let mut rejected = 0u64;
    let mut chi2 = 0.0;
    let mut used_n = 0usize;
    for (p, q) in plots.iter().zip(prep.iter_mut()) {
        if q.weight == 0.0 {
            rejected += 1;
            continue;
        }
        if kept.binary_search(&p.sensor).is_err() {
            q.weight = 0.0;
            continue;
        }
        let e = q.xy - phi(q.tau) * theta;
        chi2 += (e.transpose() * q.w_plane * e)[(0, 0)] * q.weight;
        used_n += 1;
    }
    let dof_fit = 2.0 * used_n as f64 - 6.0;
    if dof_fit <= 0.0 || chi2 / dof_fit > cfg.max_segment_chi2 {
        return Err(Dropped::Misfit);
    }
    Ok((rejected, used_n))
}

/// Slots of the sensors whose Mode C plots are in the segment: the
/// tracker's height of a height-less plot carries their barometric error.
fn mode_c_slots(plots: &[SegPlot], prep: &[Prepared], kept: &[SensorIdx]) -> Vec<usize> {
    (0..kept.len())
        .filter(|&j| {
            plots
                .iter()
                .zip(prep)
                .any(|(p, q)| q.weight > 0.0 && p.mode_c_m.is_some() && p.sensor == kept[j])
        })
        .collect()
}

/// The segment's normal equations, trajectory (`NTRAJ`) then `NPAR` per
/// kept sensor, with what the Gauss-Newton step on the trajectory and the
/// trajectory's elimination need besides.
struct System {
    dim: usize,
    /// Row-major `dim x dim`.
    mat: Vec<f64>,
    rhs: Vec<f64>,
    /// Cross terms with a height error of the Mode C heights.
    cross: Vec<f64>,
    /// Trajectory rows of the right-hand side at the biases in force.
    rhs_rel: [f64; NTRAJ],
    c: f64,
    used: Vec<u64>,
    hs_info: f64,
    has_free_height: bool,
}

/// One plot's linearised equations. The residual is kept twice: at the
/// biases in force (`y`, for the trajectory's relinearisation) and
/// absolute (`y_abs`, for the biases), so the estimate does not depend on
/// the corrections in force.
struct PlotRows {
    /// Jacobian rows: trajectory (`NTRAJ`) then this sensor's `NPAR` biases.
    a: SMatrix<f64, 2, { NTRAJ + NPAR }>,
    /// Robust-weighted inverse covariance.
    w: Matrix2<f64>,
    y: Vector2<f64>,
    y_abs: Vector2<f64>,
    g_up: Vector2<f64>,
    mode_c: bool,
    /// Prior information on the segment height offset from a plot
    /// without Mode C (`None` for a Mode C plot).
    height_info: Option<f64>,
}

/// Scratch of the sparse rows, (column, Jacobian) and W times it, kept
/// across plots and passes to avoid an allocation per plot.
struct Scratch {
    cols: Vec<(usize, [f64; 2])>,
    weighted: Vec<[f64; 2]>,
}

/// What stays fixed while the trajectory is relinearised, so that a pass
/// over the plots only takes the trajectory and the height offset.
struct Linearisation<'a> {
    plots: &'a [SegPlot],
    prep: &'a [Prepared],
    sensors: &'a [SensorModel],
    kept: &'a [SensorIdx],
    mode_c_slots: Vec<usize>,
    cfg: &'a RegistrationConfig,
}

impl Linearisation<'_> {
    /// The linearised polar model at the fitted trajectory, relinearised
    /// (Gauss-Newton on the trajectory and the segment height offset at
    /// the biases in force) while the height offset moves: a height-less
    /// plot's slant range is far from linear in a height error of
    /// kilometres. Updates `theta`.
    fn relinearise(&self, theta: &mut Vector6<f64>) -> Result<System, Dropped> {
        let m = self.kept.len();
        let mut h_shift = 0.0f64;
        let mut iteration = 0;
        let mut scratch = Scratch {
            cols: Vec::with_capacity(NTRAJ + NPAR + m),
            weighted: Vec::with_capacity(NTRAJ + NPAR + m),
        };
        loop {
            iteration += 1;
            let sys = self.assemble(theta, h_shift, &mut scratch)?;
            if !sys.has_free_height || iteration >= 4 {
                return Ok(sys);
            }
            let dim = sys.dim;
            let maa = SMatrix::<f64, NTRAJ, NTRAJ>::from_fn(|i, j| sys.mat[i * dim + j]);
            let Some(ch) = maa.cholesky() else {
                return Err(Dropped::Degenerate);
            };
            let step = ch.solve(&SVector::<f64, NTRAJ>::from_column_slice(&sys.rhs_rel));
            for i in 0..6 {
                theta[i] += step[i];
            }
            h_shift += step[6];
            if step[6].abs() < 10.0 {
                return Ok(sys);
            }
        }
    }

    /// One pass over the plots at trajectory `theta` and height offset
    /// `h_shift`: each relinearisation rebuilds the whole system.
    fn assemble(
        &self,
        theta: &Vector6<f64>,
        h_shift: f64,
        scratch: &mut Scratch,
    ) -> Result<System, Dropped> {
        let m = self.kept.len();
        let dim = NTRAJ + NPAR * m;
        let mut sys = System {
            dim,
            mat: vec![0.0; dim * dim],
            rhs: vec![0.0; dim],
            cross: vec![0.0; dim],
            rhs_rel: [0.0; NTRAJ],
            c: 0.0,
            used: vec![0u64; m],
            hs_info: 0.0,
            has_free_height: false,
        };
        for (p, q) in self.plots.iter().zip(self.prep) {
            if q.weight == 0.0 {
                continue;
            }
            let slot = self.kept.binary_search(&p.sensor).unwrap();
            sys.used[slot] += 1;
            let sm = &self.sensors[p.sensor as usize];
            let rows = linearise(p, q, sm, theta, h_shift, self.cfg)?;
            if let Some(info) = rows.height_info {
                sys.has_free_height = true;
                sys.hs_info = sys.hs_info.max(info);
            }
            sys.c += (rows.y_abs.transpose() * rows.w * rows.y_abs)[(0, 0)];
            let base = NTRAJ + NPAR * slot;
            if !rows.mode_c && p.alt_measured && !self.mode_c_slots.is_empty() {
                sys.add_shared_height(&rows, base, &self.mode_c_slots, scratch);
            } else {
                sys.add_local(&rows, base, p.alt_measured);
            }
        }
        // Segment height offset: prior on the whole offset (or pinned when
        // every plot has Mode C).
        if sys.has_free_height {
            sys.mat[6 * dim + 6] += sys.hs_info;
            sys.rhs[6] -= sys.hs_info * h_shift;
            sys.rhs_rel[6] -= sys.hs_info * h_shift;
        } else {
            sys.mat[6 * dim + 6] += 1.0;
        }
        Ok(sys)
    }
}

/// Local index (trajectory, then the plot's sensor's biases) to index in
/// the segment system, for the sensor whose biases start at `base`.
fn global(i: usize, base: usize) -> usize {
    if i < NTRAJ {
        i
    } else {
        base + i - NTRAJ
    }
}

impl System {
    /// A plot whose row reaches only its own sensor's biases: a dense
    /// local block, scattered.
    fn add_local(&mut self, r: &PlotRows, base: usize, alt_measured: bool) {
        let dim = self.dim;
        let aw = r.a.transpose() * r.w;
        let local = aw * r.a;
        let lrhs = aw * r.y_abs;
        let lrel = aw * r.y;
        let lcross = if r.mode_c || alt_measured {
            -(aw * r.g_up)
        } else {
            SVector::<f64, { NTRAJ + NPAR }>::zeros()
        };
        for i in 0..NTRAJ {
            self.rhs_rel[i] += lrel[i];
        }
        // Scatter: local index -> global index in the segment system.
        for i in 0..NTRAJ + NPAR {
            let gi = global(i, base);
            self.rhs[gi] += lrhs[i];
            self.cross[gi] += lcross[i];
            for j in 0..NTRAJ + NPAR {
                self.mat[gi * dim + global(j, base)] += local[(i, j)];
            }
        }
    }

    /// The tracker's height of a height-less plot is the target's Mode C,
    /// which carries the barometric error that the Mode C sensors of this
    /// segment estimate: H = alt - mean(dh_j). The row reaches other
    /// sensors' columns: sparse columns.
    fn add_shared_height(
        &mut self,
        r: &PlotRows,
        base: usize,
        mode_c_slots: &[usize],
        scratch: &mut Scratch,
    ) {
        let dim = self.dim;
        let (a, w, g_up) = (&r.a, &r.w, &r.g_up);
        let cols = &mut scratch.cols;
        cols.clear();
        for i in 0..NTRAJ + NPAR {
            cols.push((global(i, base), [a[(0, i)], a[(1, i)]]));
        }
        let share = 1.0 / mode_c_slots.len() as f64;
        for &j in mode_c_slots {
            let col = NTRAJ + NPAR * j + Param::Height as usize;
            let d = [-g_up[0] * share, -g_up[1] * share];
            match cols.iter_mut().find(|(c, _)| *c == col) {
                Some((_, v)) => {
                    v[0] += d[0];
                    v[1] += d[1];
                }
                None => cols.push((col, d)),
            }
        }
        let weighted = &mut scratch.weighted;
        weighted.clear();
        weighted.extend(cols.iter().map(|&(_, v)| {
            [
                w[(0, 0)] * v[0] + w[(1, 0)] * v[1],
                w[(0, 1)] * v[0] + w[(1, 1)] * v[1],
            ]
        }));
        for (k, &(ci, _)) in cols.iter().enumerate() {
            let wk = weighted[k];
            self.rhs[ci] += wk[0] * r.y_abs[0] + wk[1] * r.y_abs[1];
            self.cross[ci] -= wk[0] * g_up[0] + wk[1] * g_up[1];
            if ci < NTRAJ {
                self.rhs_rel[ci] += wk[0] * r.y[0] + wk[1] * r.y[1];
            }
            let row = ci * dim;
            for &(cj, vj) in cols.iter() {
                self.mat[row + cj] += wk[0] * vj[0] + wk[1] * vj[1];
            }
        }
    }
}

/// One plot's equations on the raw reported measurement at the trajectory
/// `theta` (module doc): the biases enter exactly, the trajectory and the
/// polar mapping linearised.
fn linearise(
    p: &SegPlot,
    q: &Prepared,
    sm: &SensorModel,
    theta: &Vector6<f64>,
    h_shift: f64,
    cfg: &RegistrationConfig,
) -> Result<PlotRows, Dropped> {
    let deg = std::f64::consts::PI / 180.0;
    let [dr0, k0, th0, dt0] = p.corr;
    let f = phi(q.tau);
    let xy = f * theta;
    let v = Vector2::new(theta[2] + theta[4] * q.tau, theta[3] + theta[5] * q.tau);
    let h_now = if p.mode_c_m.is_some() {
        q.h0
    } else {
        feasible_alt(sm.site_alt_m, p.range_m, q.h0 + h_shift)
    };
    let (polar, h, g_up) = sm.geom.polar_from_plane_with_height(&xy, h_now);
    let rho = polar.range_m;
    let scale = 1.0 + k0 * 1e-6;
    let y = Vector2::new(
        p.range_m - (scale * rho + dr0),
        wrap_pi(p.azimuth_rad - (polar.azimuth_rad + th0)),
    );
    let mode_c = p.mode_c_m.is_some();
    let var_c = if mode_c {
        cfg.mode_c_sigma_m * cfg.mode_c_sigma_m
    } else {
        cfg.height_variation_sigma_m * cfg.height_variation_sigma_m
    };
    let r = Matrix2::new(
        sm.sigma_range_m * sm.sigma_range_m,
        0.0,
        0.0,
        sm.sigma_azimuth_rad * sm.sigma_azimuth_rad,
    ) + g_up * g_up.transpose() * var_c;
    let Some(w) = r.try_inverse() else {
        return Err(Dropped::Degenerate);
    };
    let w = w * q.weight;
    let hf = h * f * scale;
    let mut a = SMatrix::<f64, 2, { NTRAJ + NPAR }>::zeros();
    for col in 0..6 {
        a[(0, col)] = hf[(0, col)];
        a[(1, col)] = hf[(1, col)];
    }
    let mut height_info = None;
    if !mode_c {
        a[(0, 6)] = g_up[0];
        a[(1, 6)] = g_up[1];
        let s = if p.alt_measured {
            cfg.height_track_sigma_m
        } else {
            cfg.height_default_sigma_m
        };
        height_info = Some(1.0 / (s * s));
    }
    let hv = h * v * 1e-3;
    let b_cols: [[f64; 2]; NPAR] = [
        [1.0, 0.0],
        [rho * 1e-6, 0.0],
        [0.0, 1e-3 * deg],
        [-hv[0], -hv[1]],
        if mode_c {
            [-g_up[0], -g_up[1]]
        } else {
            [0.0, 0.0]
        },
    ];
    for (k, col) in b_cols.iter().enumerate() {
        a[(0, NTRAJ + k)] = col[0];
        a[(1, NTRAJ + k)] = col[1];
    }
    let b0 = [dr0, k0, th0 / deg * 1e3, dt0 * 1e3, 0.0];
    let mut y_abs = y;
    for k in 0..NPAR {
        y_abs[0] += b_cols[k][0] * b0[k];
        y_abs[1] += b_cols[k][1] * b0[k];
    }
    if !(y_abs[0].is_finite() && y_abs[1].is_finite() && a.iter().all(|v| v.is_finite())) {
        return Err(Dropped::Degenerate);
    }
    Ok(PlotRows {
        a,
        w,
        y,
        y_abs,
        g_up,
        mode_c,
        height_info,
    })
}

/// The segment's contribution in the biases alone.
struct Eliminated {
    n: Vec<f64>,
    g: Vec<f64>,
    q: Vec<f64>,
    c: f64,
}

/// Eliminate the trajectory: N = Mbb - Mba Maa^-1 Mab. The trajectory is
/// the segment's own; only the bias block can be summed over segments.
fn eliminate(sys: &System) -> Result<Eliminated, Dropped> {
    let (mat, rhs, cross, dim) = (&sys.mat, &sys.rhs, &sys.cross, sys.dim);
    let maa = SMatrix::<f64, NTRAJ, NTRAJ>::from_fn(|i, j| mat[i * dim + j]);
    let Some(ch) = maa.cholesky() else {
        return Err(Dropped::Degenerate);
    };
    let nb = dim - NTRAJ;
    let ra = SVector::<f64, NTRAJ>::from_fn(|i, _| rhs[i]);
    let x_a = ch.solve(&ra);
    // Maa^-1 Mab, column by column.
    let mut sol = vec![SVector::<f64, NTRAJ>::zeros(); nb];
    for (j, s) in sol.iter_mut().enumerate() {
        let col = SVector::<f64, NTRAJ>::from_fn(|i, _| mat[i * dim + NTRAJ + j]);
        *s = ch.solve(&col);
    }
    let x_e = ch.solve(&SVector::<f64, NTRAJ>::from_fn(|i, _| cross[i]));
    let mut nred = vec![0.0; nb * nb];
    let mut g = vec![0.0; nb];
    let mut q = vec![0.0; nb];
    for i in 0..nb {
        let row_a = SVector::<f64, NTRAJ>::from_fn(|k, _| mat[(NTRAJ + i) * dim + k]);
        g[i] = rhs[NTRAJ + i] - row_a.dot(&x_a);
        q[i] = cross[NTRAJ + i] - row_a.dot(&x_e);
        for j in 0..nb {
            nred[i * nb + j] = mat[(NTRAJ + i) * dim + NTRAJ + j] - row_a.dot(&sol[j]);
        }
    }
    symmetrise(&mut nred, nb);
    Ok(Eliminated {
        n: nred,
        g,
        q,
        c: sys.c - ra.dot(&x_a),
    })
}

/// Exact symmetry (the two triangles are computed in different orders).
fn symmetrise(n: &mut [f64], nb: usize) {
    for i in 0..nb {
        for j in 0..i {
            let v = 0.5 * (n[i * nb + j] + n[j * nb + i]);
            n[i * nb + j] = v;
            n[j * nb + i] = v;
        }
    }
}

fn height_variance(p: &SegPlot, cfg: &RegistrationConfig) -> f64 {
    let s = if p.mode_c_m.is_some() {
        cfg.mode_c_sigma_m
    } else if p.alt_measured {
        cfg.height_track_sigma_m
    } else {
        cfg.height_default_sigma_m
    };
    s * s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::{Geodetic, SystemPlane};

    fn models() -> Vec<SensorModel> {
        let plane = SystemPlane::new(50.0, 9.0);
        [(50.0, 8.0), (50.5, 10.0), (49.6, 9.5)]
            .iter()
            .map(|&(lat, lon)| SensorModel {
                geom: SensorGeometry::new(
                    Geodetic {
                        lat_deg: lat,
                        lon_deg: lon,
                        alt_m: 100.0,
                    },
                    &plane,
                ),
                sigma_range_m: 50.0,
                sigma_azimuth_rad: 0.07f64.to_radians(),
                site_alt_m: 100.0,
            })
            .collect()
    }

    /// Noise-free plots of a straight flight with known biases: the reduced
    /// system's solution (with one clock pinned) is the truth.
    #[test]
    fn noise_free_segment_is_consistent_with_truth() {
        let sm = models();
        let cfg = RegistrationConfig::default();
        let bias = [
            [60.0, 200.0, 100.0, 150.0],
            [-40.0, -100.0, -50.0, -80.0],
            [20.0, 50.0, 80.0, 30.0],
        ];
        let t0 = 1_700_000_000_000_000_000i64;
        let mut plots = Vec::new();
        for k in 0..40 {
            for (s, m) in sm.iter().enumerate() {
                let t_true = 3.0 * k as f64 + 0.7 * s as f64;
                let xy = Vector2::new(-20_000.0 + 220.0 * t_true, 5_000.0 + 60.0 * t_true);
                let (pol, _, _) = m.geom.polar_from_plane_with_height(&xy, 9000.0);
                let b = bias[s];
                plots.push(SegPlot {
                    sensor: s as SensorIdx,
                    time_ns: t0 + ((t_true + b[3] * 1e-3) * 1e9) as i64,
                    range_m: (1.0 + b[1] * 1e-6) * pol.range_m + b[0],
                    azimuth_rad: pol.azimuth_rad + (b[2] * 1e-3_f64).to_radians(),
                    mode_c_m: Some(9000.0),
                    alt_m: 9000.0,
                    alt_measured: true,
                    // Linearised near, not at, the truth.
                    corr: [
                        b[0] + 15.0,
                        b[1] - 20.0,
                        (b[2] * 1e-3_f64 + 0.002).to_radians(),
                        (b[3] + 25.0) * 1e-3,
                    ],
                });
            }
        }
        let red = reduce(&plots, &sm, &cfg).expect("segment reduces");
        assert_eq!(red.sensors, vec![0, 1, 2]);
        // Residual of the truth: N b - g must vanish in every direction the
        // segment observes.
        let truth: Vec<f64> = bias
            .iter()
            .flat_map(|b| [b[0], b[1], b[2], b[3], 0.0])
            .collect();
        let nb = truth.len();
        let mut worst: f64 = 0.0;
        let mut scale: f64 = 0.0;
        for i in 0..nb {
            let nbi: f64 = (0..nb).map(|j| red.n[i * nb + j] * truth[j]).sum();
            let mag: f64 = (0..nb).map(|j| (red.n[i * nb + j] * truth[j]).abs()).sum();
            worst = worst.max((nbi - red.g[i]).abs());
            scale = scale.max(mag);
        }
        // Only the linearisation's second-order terms remain.
        assert!(worst <= 1e-4 * scale, "worst {worst} scale {scale}");
        // The truth's residual sum of squares is (almost) zero.
        let quad: f64 = (0..nb)
            .map(|i| truth[i] * (0..nb).map(|j| red.n[i * nb + j] * truth[j]).sum::<f64>())
            .sum();
        let gb: f64 = (0..nb).map(|i| red.g[i] * truth[i]).sum();
        let rss = red.c - 2.0 * gb + quad;
        assert!(rss.abs() < 1e-3 * red.c.max(1.0), "rss {rss} c {}", red.c);
    }

    #[test]
    fn one_sensor_gives_nothing() {
        let sm = models();
        let plots: Vec<SegPlot> = (0..20)
            .map(|k| SegPlot {
                sensor: 0,
                time_ns: k * 4_000_000_000,
                range_m: 100_000.0 + 800.0 * k as f64,
                azimuth_rad: 1.0,
                mode_c_m: Some(9000.0),
                alt_m: 9000.0,
                alt_measured: true,
                corr: [0.0; 4],
            })
            .collect();
        assert_eq!(
            reduce(&plots, &sm, &RegistrationConfig::default()).unwrap_err(),
            Dropped::SingleSensor
        );
    }
}
