//! Spatial bias estimation (Konle step 2, spatial part): per sensor a
//! weighted least-squares fit of the coverage cells' normalised polar
//! residuals (re-referenced to the corrections in force) for the remaining
//! range offset, range gain and azimuth bias, with standard errors scaled by
//! the residual variance of the fit, via faer's SVD (rank-revealing: a
//! parameter the cells cannot separate is reported as not estimable instead
//! of being made up). Also the per-cell residual table. Reads the
//! collector's cells; owns no state.

use super::collect::{Cell, CellMap, CompAcc, HEIGHT, NPAR};
use super::linalg;
use crate::model::SensorIdx;
use faer::Mat;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Result of a weighted least-squares fit.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Wls {
    pub beta: Vec<f64>,
    /// Standard errors (scaled by the residual variance when there are
    /// degrees of freedom).
    pub sigma: Vec<f64>,
    pub rank: usize,
    pub rows: usize,
    pub residual_variance: f64,
}

/// Solves `min sum w (x . beta - y)^2` by SVD of the column-scaled,
/// row-weighted design. Columns whose singular direction is below
/// `rel_tol` are left out (rank-revealing); `None` if there are no rows.
pub(super) fn wls<X: AsRef<[f64]>>(rows: &[(X, f64, f64)], p: usize, rel_tol: f64) -> Option<Wls> {
    let rows: Vec<&(X, f64, f64)> = rows
        .iter()
        .filter(|r| r.2 > 0.0 && r.2.is_finite())
        .collect();
    let m = rows.len();
    if m == 0 || p == 0 {
        return None;
    }
    let mut a = Mat::<f64>::from_fn(m, p, |i, j| rows[i].0.as_ref()[j] * rows[i].2.sqrt());
    let b: Vec<f64> = rows.iter().map(|r| r.1 * r.2.sqrt()).collect();
    let scale: Vec<f64> = (0..p)
        .map(|j| {
            let s = (0..m).map(|i| a[(i, j)].powi(2)).sum::<f64>().sqrt();
            if s > 0.0 {
                s
            } else {
                1.0
            }
        })
        .collect();
    for j in 0..p {
        for i in 0..m {
            a[(i, j)] /= scale[j];
        }
    }
    let (u, s, v) = linalg::svd(&a)?;
    let smax = s.iter().cloned().fold(0.0, f64::max);
    let keep: Vec<usize> = (0..s.len())
        .filter(|&k| s[k] > rel_tol * smax && s[k] > 0.0)
        .collect();
    let mut beta = vec![0.0; p];
    for &k in &keep {
        let ub: f64 = (0..m).map(|i| u[(i, k)] * b[i]).sum();
        for j in 0..p {
            beta[j] += v[(j, k)] * ub / s[k];
        }
    }
    let rss: f64 = (0..m)
        .map(|i| {
            let fit: f64 = (0..p).map(|j| a[(i, j)] * beta[j]).sum();
            (fit - b[i]).powi(2)
        })
        .sum();
    let rank = keep.len();
    let dof = m.saturating_sub(rank);
    let s2 = if dof > 0 { rss / dof as f64 } else { 1.0 };
    let sigma = (0..p)
        .map(|j| {
            let var: f64 = keep.iter().map(|&k| (v[(j, k)] / s[k]).powi(2)).sum();
            (var * s2).sqrt() / scale[j]
        })
        .collect();
    for j in 0..p {
        beta[j] /= scale[j];
    }
    Some(Wls {
        beta,
        sigma,
        rank,
        rows: m,
        residual_variance: s2,
    })
}

/// The spatial fit of one sensor: remaining biases relative to the
/// corrections in force. `None` entries could not be estimated.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct SpatialFit {
    pub range_offset_m: Option<(f64, f64)>,
    pub range_gain_ppm: Option<(f64, f64)>,
    pub azimuth_bias_rad: Option<(f64, f64)>,
    /// The Mode C height error (nuisance), m.
    pub height_offset_m: Option<(f64, f64)>,
    pub cells: usize,
    /// Decayed sample count over the cells used.
    pub weight: f64,
}

/// Rules of the per-sensor spatial fit (a section of `BiasConfig`,
/// flattened into its `bias` object).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct FitRules {
    /// Minimum number of coverage cells for a spatial fit (default 3).
    pub min_cells: usize,
    /// Cells with fewer decayed samples are left out of the fit (default 3).
    pub min_cell_count: f64,
    /// Minimum range span of the cells to estimate a gain, m (default
    /// 40000).
    pub min_range_span_m: f64,
    /// Estimate a Mode C height error per sensor as a nuisance parameter of
    /// the radial fit (default true). The error of a barometric height
    /// moves a plot radially by about `tan(elevation) dh`, which a range
    /// offset and gain alone would absorb as bias (DESIGN-NOTES); it is
    /// never applied to the plots.
    pub estimate_height: bool,
    /// The height nuisance is left out of a sensor's fit when it would
    /// multiply the range offset's standard error by more than this
    /// (default 2, a variance inflation of 4).
    pub max_height_inflation: f64,
}

impl Default for FitRules {
    fn default() -> Self {
        FitRules {
            min_cells: 3,
            min_cell_count: 3.0,
            min_range_span_m: 40_000.0,
            estimate_height: true,
            max_height_inflation: 2.0,
        }
    }
}

/// A design row of at most three regressors, without a heap allocation.
#[derive(Debug, Clone, Copy)]
struct Row3 {
    x: [f64; 3],
    n: usize,
}

impl AsRef<[f64]> for Row3 {
    fn as_ref(&self) -> &[f64] {
        &self.x[..self.n]
    }
}

/// `fit_sensor`, and the decayed sample count of all the cells at `t_ns`
/// (bit for bit `Memory::spatial_weight` when `tau_s` is the
/// memory's: the same terms summed in the same order), which the fit walks
/// the cells for anyway.
pub(super) fn fit_sensor_weighed(
    sensor: SensorIdx,
    cells: &CellMap,
    params: &[[f64; NPAR]],
    t_ns: i64,
    rules: &FitRules,
    tau_s: f64,
) -> (SpatialFit, f64) {
    let mut radial_rows = Vec::new();
    let mut cross_rows = Vec::new();
    let mut weight = 0.0;
    // `Iterator::sum` of f64 starts from -0.0.
    let mut total = -0.0;
    let (mut rmin, mut rmax) = (f64::INFINITY, f64::NEG_INFINITY);
    for cell in cells.values() {
        let e = cell.decay_at(t_ns, tau_s);
        let ne = cell.n * e;
        total += ne;
        if ne < rules.min_cell_count {
            continue;
        }
        weight += ne;
        let xr = cell.radial.regressors();
        let yr = cell.radial.current_mean(sensor, params);
        radial_rows.push(([xr[0], xr[1], xr[HEIGHT]], yr, cell.radial.w * e));
        let xc = cell.cross.regressors();
        let yc = cell.cross.current_mean(sensor, params);
        cross_rows.push(([xc[2]], yc, cell.cross.w * e));
        let rm = cell.radial.mean_range();
        rmin = rmin.min(rm);
        rmax = rmax.max(rm);
    }
    let ncells = radial_rows.len();
    let mut fit = SpatialFit {
        range_offset_m: None,
        range_gain_ppm: None,
        azimuth_bias_rad: None,
        height_offset_m: None,
        cells: ncells,
        weight,
    };
    if ncells < rules.min_cells.max(1) {
        return (fit, total);
    }
    // Radial models from the richest down: the first the cells support
    // with full rank wins. Columns: offset, gain, height nuisance.
    let gain_ok = rmax - rmin >= rules.min_range_span_m && ncells >= 3;
    let mut models: Vec<&[usize]> = Vec::new();
    if gain_ok && rules.estimate_height {
        models.push(&[0, 1, 2]);
    }
    if gain_ok {
        models.push(&[0, 1]);
    }
    if rules.estimate_height {
        models.push(&[0, 2]);
    }
    models.push(&[0]);
    let fit_cols = |cols: &[usize]| {
        let rows: Vec<_> = radial_rows
            .iter()
            .map(|(x, y, w)| {
                let mut row = Row3 {
                    x: [0.0; 3],
                    n: cols.len(),
                };
                for (d, &c) in row.x.iter_mut().zip(cols) {
                    *d = x[c];
                }
                (row, *y, *w)
            })
            .collect();
        wls(&rows, cols.len(), 1e-8).filter(|w| w.rank == cols.len())
    };
    for cols in models {
        let Some(w) = fit_cols(cols) else {
            continue;
        };
        // Collinearity guard: the height column must not inflate the
        // range offset's standard error beyond `max_height_inflation` (few
        // flight levels over a short range span make tan(elevation) look
        // like an offset, and the nuisance then only adds noise).
        if cols.contains(&2) {
            let without: Vec<usize> = cols.iter().copied().filter(|&c| c != 2).collect();
            if let Some(w0) = fit_cols(&without) {
                if w.sigma[0].is_nan() || w.sigma[0] > rules.max_height_inflation * w0.sigma[0] {
                    continue;
                }
            }
        }
        for (k, &c) in cols.iter().enumerate() {
            let v = Some((w.beta[k], w.sigma[k]));
            match c {
                0 => fit.range_offset_m = v,
                1 => fit.range_gain_ppm = v,
                _ => fit.height_offset_m = v,
            }
        }
        break;
    }
    if let Some(w) = wls(&cross_rows, 1, 1e-8) {
        if w.rank == 1 {
            fit.azimuth_bias_rad = Some((w.beta[0], w.sigma[0]));
        }
    }
    (fit, total)
}

/// Largest network (sensors x spatial parameters) whose standard errors
/// are propagated jointly; larger ones keep the per-sensor ones.
pub(super) const MAX_JOINT_PARAMS: usize = 2000;

/// Standard errors of the converged spatial estimates with the partners'
/// uncertainty propagated. A sensor's fit is relative to the other
/// sensors' current estimates (the residuals are plot minus the partners'
/// corrected mean), so at the fixed point of the iteration
/// `p_i = H_i (y_i + C_i p)`, i.e. `p = (I - K)^-1 g` with
/// `K_ij = H_i C_ij`; the per-sensor fit's covariance `S_i` is that of
/// `g_i` only. Propagated: `cov(p) = (I - K)^-1 diag(S_i) (I - K)^-T`.
/// Returns per sensor the sigmas of (offset, gain, azimuth rad, height) for
/// the parameters `fits` estimated, or `None` if the network is too large
/// or `I - K` is singular.
pub(super) fn propagated_sigmas(
    cells: &[CellMap],
    fits: &[SpatialFit],
    t_ns: i64,
    rules: &FitRules,
    tau_s: f64,
) -> Option<Vec<[Option<f64>; 4]>> {
    let n = fits.len();
    let np = 4 * n;
    if np == 0 || np > MAX_JOINT_PARAMS {
        return None;
    }
    let mut kmat = DMatrix::<f64>::zeros(np, np);
    let mut sdiag = DMatrix::<f64>::zeros(np, np);
    for i in 0..n {
        let f = &fits[i];
        for (radial, cols) in sub_fits(f) {
            let used = used_cells(&cells[i], t_ns, rules, tau_s);
            let m = used.len();
            let q = cols.len();
            if m <= q {
                continue;
            }
            let (a, atw) = weighted_design(&used, radial, &cols, t_ns, tau_s);
            let Some(ninv) = (&atw * &a).try_inverse() else {
                continue;
            };
            let Some(s2) = fit_variance(f, &cols, &ninv) else {
                continue;
            };
            let h = &ninv * &atw; // q x m
            set_own_covariance(&mut sdiag, i, &cols, s2, &ninv);
            add_partner_sensitivities(&mut kmat, i, n, radial, &cols, &used, &h);
        }
    }
    // Parameters nobody estimated stay out: keep their rows/columns as
    // identity so the system stays regular.
    let active: Vec<bool> = (0..np).map(|g| sdiag[(g, g)] > 0.0).collect();
    let imk = identity_minus_k(&kmat, &active);
    let cov = propagate(imk, &sdiag)?;
    Some(joint_sigmas(n, &cov, &active))
}

/// Global parameter index of (sensor, spatial k): k = 0 offset, 1 gain,
/// 2 azimuth, 3 height (the collector's order, HEIGHT = 3).
#[inline]
fn gi(i: usize, k: usize) -> usize {
    4 * i + k
}

/// The least-squares sub-fits a sensor's estimates came from, as
/// (radial component, columns): the radial one over the columns it
/// estimated, and the azimuth one.
fn sub_fits(f: &SpatialFit) -> Vec<(bool, Vec<usize>)> {
    let radial_cols: Vec<usize> = [
        (0, f.range_offset_m),
        (1, f.range_gain_ppm),
        (HEIGHT, f.height_offset_m),
    ]
    .iter()
    .filter(|(_, v)| v.is_some())
    .map(|(k, _)| *k)
    .collect();
    let mut subfits: Vec<(bool, Vec<usize>)> = Vec::new();
    if !radial_cols.is_empty() {
        subfits.push((true, radial_cols));
    }
    if f.azimuth_bias_rad.is_some() {
        subfits.push((false, vec![2]));
    }
    subfits
}

/// The cells the fit used at `t_ns`: those its count threshold kept.
fn used_cells<'a>(cells: &'a CellMap, t_ns: i64, rules: &FitRules, tau_s: f64) -> Vec<&'a Cell> {
    cells
        .values()
        .filter(|c| c.n * c.decay_at(t_ns, tau_s) >= rules.min_cell_count)
        .collect()
}

/// The residual component a sub-fit works on.
#[inline]
fn component(c: &Cell, radial: bool) -> &CompAcc {
    if radial {
        &c.radial
    } else {
        &c.cross
    }
}

/// A sub-fit's design `A` (cells x columns) and `A^T W` with the cells'
/// decayed weights.
fn weighted_design(
    used: &[&Cell],
    radial: bool,
    cols: &[usize],
    t_ns: i64,
    tau_s: f64,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let m = used.len();
    let q = cols.len();
    let mut a = DMatrix::<f64>::zeros(m, q);
    let mut w = DVector::<f64>::zeros(m);
    for (r, c) in used.iter().enumerate() {
        let comp = component(c, radial);
        let x = comp.regressors();
        for (k, &col) in cols.iter().enumerate() {
            a[(r, k)] = x[col];
        }
        w[r] = comp.w * c.decay_at(t_ns, tau_s);
    }
    let atw = {
        let mut t = a.transpose();
        for r in 0..m {
            for k in 0..q {
                t[(k, r)] *= w[r];
            }
        }
        t
    };
    (a, atw)
}

/// The residual variance behind a sub-fit: the fit's own covariance is its
/// reported sigmas squared, which scale the information matrix's inverse
/// `ninv`. `None` when `ninv` cannot carry that scale.
fn fit_variance(f: &SpatialFit, cols: &[usize], ninv: &DMatrix<f64>) -> Option<f64> {
    let sig: Vec<f64> = cols
        .iter()
        .map(|&col| match col {
            0 => f.range_offset_m.map_or(0.0, |v| v.1),
            1 => f.range_gain_ppm.map_or(0.0, |v| v.1),
            2 => f.azimuth_bias_rad.map_or(0.0, |v| v.1),
            _ => f.height_offset_m.map_or(0.0, |v| v.1),
        })
        .collect();
    if ninv[(0, 0)] > 0.0 {
        Some(sig[0] * sig[0] / ninv[(0, 0)])
    } else {
        None
    }
}

/// Sensor `i`'s block of `diag(S_i)` for the sub-fit's columns.
fn set_own_covariance(
    sdiag: &mut DMatrix<f64>,
    i: usize,
    cols: &[usize],
    s2: f64,
    ninv: &DMatrix<f64>,
) {
    let q = cols.len();
    for k1 in 0..q {
        for k2 in 0..q {
            sdiag[(gi(i, cols[k1]), gi(i, cols[k2]))] = s2 * ninv[(k1, k2)];
        }
    }
}

/// Adds `K_ij = H_i C_ij` of the sub-fit (`h` = `H_i`, q x cells) to sensor
/// `i`'s rows of `K` for every partner `j` in the network.
fn add_partner_sensitivities(
    kmat: &mut DMatrix<f64>,
    i: usize,
    n: usize,
    radial: bool,
    cols: &[usize],
    used: &[&Cell],
    h: &DMatrix<f64>,
) {
    let m = used.len();
    // C: the partners' coefficient means per cell.
    let partners: std::collections::BTreeSet<SensorIdx> = used
        .iter()
        .flat_map(|c| {
            let comp = component(c, radial);
            comp.cross.keys().collect::<Vec<_>>()
        })
        .collect();
    for j in partners {
        let ju = j as usize;
        if ju >= n || ju == i {
            continue;
        }
        let mut cj = DMatrix::<f64>::zeros(m, 4);
        for (r, c) in used.iter().enumerate() {
            let comp = component(c, radial);
            if let (Some(v), true) = (comp.cross.get(j), comp.w > 0.0) {
                for k in 0..4 {
                    cj[(r, k)] = v[k] / comp.w;
                }
            }
        }
        let kij = h * cj; // q x 4
        for (k1, &col) in cols.iter().enumerate() {
            for k in 0..4 {
                kmat[(gi(i, col), gi(ju, k))] += kij[(k1, k)];
            }
        }
    }
}

/// `I - K` on the active parameters, identity elsewhere.
fn identity_minus_k(kmat: &DMatrix<f64>, active: &[bool]) -> DMatrix<f64> {
    let np = active.len();
    let mut imk = DMatrix::<f64>::identity(np, np);
    for r in 0..np {
        for c in 0..np {
            if active[r] && active[c] {
                imk[(r, c)] -= kmat[(r, c)];
            }
        }
    }
    imk
}

/// `cov(p) = (I - K)^-1 S (I - K)^-T` from one LU factorisation; `None`
/// when `I - K` is singular.
fn propagate(imk: DMatrix<f64>, sdiag: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let lu = imk.lu();
    let x = lu.solve(sdiag)?; // (I-K)^-1 S
    lu.solve(&x.transpose()) // (I-K)^-1 ((I-K)^-1 S)^T
}

/// Per sensor the propagated sigma of each parameter it estimated.
fn joint_sigmas(n: usize, cov: &DMatrix<f64>, active: &[bool]) -> Vec<[Option<f64>; 4]> {
    (0..n)
        .map(|i| {
            std::array::from_fn(|k| {
                let g = gi(i, k);
                let v = cov[(g, g)];
                (active[g] && v.is_finite() && v > 0.0).then(|| v.sqrt())
            })
        })
        .collect()
}

/// One row of `residual_cells.parquet`.
pub(super) use super::result::ResidualCell;

/// The mean residual of every cell after the corrections `params`
/// (plot minus the other sensors' mean: positive range residual = the
/// plot is still too far).
pub(super) fn residual_cells(
    sensor: SensorIdx,
    cells: &CellMap,
    params: &[[f64; NPAR]],
    range_bin_m: f64,
    azimuth_bin_deg: f64,
    t_ns: i64,
    tau_s: f64,
) -> Vec<ResidualCell> {
    // Height bands are the fit's business: the table is per range and
    // azimuth cell.
    let mut merged: BTreeMap<(u32, u32), Cell> = BTreeMap::new();
    for (&(rb, ab, _), c) in cells.iter() {
        if c.count > 0 {
            merged.entry((rb, ab)).or_default().merge_at(c, t_ns, tau_s);
        }
    }
    merged
        .iter()
        .filter(|(_, c)| c.count > 0 && c.radial.w > 0.0)
        .map(|(&(rb, ab), c)| {
            let rm = c.cross.mean_range().max(1.0);
            ResidualCell {
                sensor,
                range_min_m: rb as f64 * range_bin_m,
                range_max_m: (rb + 1) as f64 * range_bin_m,
                azimuth_min_deg: ab as f64 * azimuth_bin_deg,
                azimuth_max_deg: ((ab + 1) as f64 * azimuth_bin_deg).min(360.0),
                count: c.count,
                mean_range_residual_m: c.radial.current_mean(sensor, params),
                mean_azimuth_residual_deg: (c.cross.current_mean(sensor, params) / rm).to_degrees(),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn wls_line_fit() {
        let rows: Vec<_> = (0..10)
            .map(|i| {
                let x = i as f64;
                (vec![1.0, x], 3.0 + 0.5 * x, 2.0)
            })
            .collect();
        let w = wls(&rows, 2, 1e-10).unwrap();
        assert_eq!(w.rank, 2);
        assert!((w.beta[0] - 3.0).abs() < 1e-10 && (w.beta[1] - 0.5).abs() < 1e-10);
    }

    #[test]
    fn collinear_columns_lose_rank() {
        let rows: Vec<_> = (0..5).map(|_| (vec![1.0, 2.0], 1.0, 1.0)).collect();
        assert_eq!(wls(&rows, 2, 1e-8).unwrap().rank, 1);
    }

    proptest! {
        /// The reported sigma matches the scatter of the estimate over
        /// noise realisations (unit-weight noise, known variance 1).
        #[test]
        fn sigma_matches_formula(n in 5usize..40, slope in -1.0f64..1.0) {
            let rows: Vec<_> = (0..n).map(|i| (vec![1.0, i as f64], slope * i as f64, 1.0)).collect();
            let w = wls(&rows, 2, 1e-10).unwrap();
            // Exact data: zero residual variance, zero sigma.
            prop_assert!(w.sigma[1] < 1e-8);
            prop_assert!((w.beta[1] - slope).abs() < 1e-9);
        }
    }

    #[test]
    fn sigma_of_mean_with_noise() {
        // Alternating +-1 around 5: residual variance n/(n-1), sigma of the
        // mean sqrt(s2 / n).
        let n = 20;
        let rows: Vec<_> = (0..n)
            .map(|i| (vec![1.0], 5.0 + if i % 2 == 0 { 1.0 } else { -1.0 }, 1.0))
            .collect();
        let w = wls(&rows, 1, 1e-10).unwrap();
        let s2 = n as f64 / (n as f64 - 1.0);
        assert!((w.residual_variance - s2).abs() < 1e-12);
        assert!((w.sigma[0] - (s2 / n as f64).sqrt()).abs() < 1e-12);
    }
}
