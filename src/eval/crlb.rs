//! Cramer-Rao lower bound for the per-sensor systematic biases (range
//! offset, range gain, azimuth bias, clock offset) from a scenario's
//! geometry and noise, with the target trajectories as nuisance parameters
//! (DESIGN-NOTES.md): each target's truth is cut into constant-velocity
//! segments whose start position and velocity are unknown, so a single plot
//! carries no bias information and only plots of several sensors on one
//! segment do. Clock offsets are only relatively observable: the bound is
//! taken on the zero-sum subspace of each group of clock-coupled sensors.
//! Owns only the bound; reads truth through `eval::load` and geometry
//! through `geo`; never touches the tracker, the store or the estimator.

use nalgebra::{DMatrix, Matrix2, Matrix2x4, SMatrix, Vector2};
use serde::{Deserialize, Serialize};

use crate::bias::linalg;
use crate::eval::load::TruthSample;
use crate::geo::{SensorGeometry, SystemPlane};
use crate::model::Sensor;

/// Bias parameters per sensor, in this order and these units: range offset
/// (m), range gain (ppm), azimuth bias (deg), clock offset (ms).
pub const PARAMS: usize = 4;
const CLOCK: usize = 3;

/// One plot's geometry inside a constant-velocity segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub sensor: usize,
    /// d(slant range m, azimuth rad)/d(plane x, y) at the target.
    pub h: Matrix2<f64>,
    /// Target velocity in the plane (m/s).
    pub vel: Vector2<f64>,
    /// Slant range (m), for the gain column.
    pub range_m: f64,
    /// Time since the segment start (s): the velocity nuisance's lever.
    pub dt_s: f64,
    pub sigma_range_m: f64,
    pub sigma_azimuth_rad: f64,
    /// Expected number of plots this observation stands for (detection
    /// probability, or 1 for an actual plot).
    pub weight: f64,
    /// d(slant range m, azimuth rad)/d(target height m) at a fixed plane
    /// position: the lever of a Mode C height error.
    pub g_up: Vector2<f64>,
    /// The plot carries a Mode C height (a secondary sensor and a target
    /// with a transponder), so a per-sensor Mode C height error enters it.
    pub mode_c: bool,
    /// Nothing gives this plot's height (a 2-D primary plot of a target
    /// without transponder): the segment's height is a further nuisance
    /// with the prior `CrlbConfig::unknown_height_sigma_m`.
    pub height_unknown: bool,
}

/// Parameters per sensor inside [`information`]: the four biases and the
/// Mode C height error (barometric minus true, m).
const FULL: usize = PARAMS + 1;

/// Bias Jacobian of one plot (2 x PARAMS): d(range, azimuth rad) / d(range
/// offset m, gain ppm, azimuth deg, clock ms). A clock offset `dt` makes the
/// plot show the target where it was `dt` earlier: d z / d dt = -H v.
fn bias_jacobian(o: &Observation) -> Matrix2x4<f64> {
    let hv = o.h * o.vel * 1e-3;
    Matrix2x4::new(
        1.0,
        o.range_m * 1e-6,
        0.0,
        -hv[0],
        0.0,
        0.0,
        std::f64::consts::PI / 180.0,
        -hv[1],
    )
}

/// Fisher information of the biases of `n_sensors` sensors (PARAMS each,
/// sensor-major) from `segments`, each a list of plots sharing one unknown
/// constant-velocity trajectory (position at the segment start, velocity):
/// J = sum_seg (D - C^T A^+ C) with A, C, D the nuisance, cross and bias
/// blocks of that segment's information. The Mode C height errors are
/// ignored (taken as known to be zero).
pub fn information(segments: &[Vec<Observation>], n_sensors: usize) -> DMatrix<f64> {
    information_with_height(segments, n_sensors, false)
}

/// Prior sigma (m) of a segment's height where no plot measures it: the
/// spread of cruise heights, as the estimators' default-height prior.
pub const UNKNOWN_HEIGHT_SIGMA_M: f64 = 3000.0;

/// [`information`], optionally with a Mode C height error per sensor as a
/// further nuisance (eliminated from the whole-network information, since
/// it is common to all of a sensor's segments): the bound of an estimator
/// that must find the barometric error itself.
pub fn information_with_height(
    segments: &[Vec<Observation>],
    n_sensors: usize,
    height_nuisance: bool,
) -> DMatrix<f64> {
    let full = full_information(segments, n_sensors);
    let np = n_sensors * PARAMS;
    let keep: Vec<usize> = (0..n_sensors)
        .flat_map(|i| (0..PARAMS).map(move |q| i * FULL + q))
        .collect();
    let jb = DMatrix::from_fn(np, np, |r, c| full[(keep[r], keep[c])]);
    if !height_nuisance {
        return jb;
    }
    let hs: Vec<usize> = (0..n_sensors)
        .map(|i| i * FULL + PARAMS)
        .filter(|&h| full[(h, h)] > 0.0)
        .collect();
    if hs.is_empty() {
        return jb;
    }
    let nh = hs.len();
    let jhh = DMatrix::from_fn(nh, nh, |r, c| full[(hs[r], hs[c])]);
    let jbh = DMatrix::from_fn(np, nh, |r, c| full[(keep[r], hs[c])]);
    let Some(inv) = jhh.clone().cholesky().map(|c| c.inverse()) else {
        return jb;
    };
    let j = jb - &jbh * inv * jbh.transpose();
    let jt = j.transpose();
    (j + jt) * 0.5
}

fn full_information(segments: &[Vec<Observation>], n_sensors: usize) -> DMatrix<f64> {
    const PARAMS: usize = FULL;
    let np = n_sensors * PARAMS;
    let mut j = DMatrix::<f64>::zeros(np, np);
    for seg in segments {
        let mut sensors: Vec<usize> = seg.iter().map(|o| o.sensor).collect();
        sensors.sort_unstable();
        sensors.dedup();
        let m = sensors.len() * PARAMS;
        let slot = |s: usize| sensors.binary_search(&s).expect("listed") * PARAMS;
        // Nuisance: start position, velocity and the segment's height
        // (only felt by plots whose height nothing measures).
        let mut a = SMatrix::<f64, 5, 5>::zeros();
        a[(4, 4)] = 1.0 / (UNKNOWN_HEIGHT_SIGMA_M * UNKNOWN_HEIGHT_SIGMA_M);
        let mut c = DMatrix::<f64>::zeros(5, m);
        let mut d = DMatrix::<f64>::zeros(m, m);
        for o in seg {
            if o.weight.is_nan() || o.weight <= 0.0 {
                continue;
            }
            let w = Matrix2::new(
                o.weight / (o.sigma_range_m * o.sigma_range_m),
                0.0,
                0.0,
                o.weight / (o.sigma_azimuth_rad * o.sigma_azimuth_rad),
            );
            let mut g = SMatrix::<f64, 2, 5>::zeros();
            g.fixed_view_mut::<2, 2>(0, 0).copy_from(&o.h);
            g.fixed_view_mut::<2, 2>(0, 2).copy_from(&(o.h * o.dt_s));
            if o.height_unknown {
                g[(0, 4)] = o.g_up[0];
                g[(1, 4)] = o.g_up[1];
            }
            let mut b = SMatrix::<f64, 2, FULL>::zeros();
            b.fixed_view_mut::<2, 4>(0, 0).copy_from(&bias_jacobian(o));
            if o.mode_c {
                b[(0, FULL - 1)] = -o.g_up[0];
                b[(1, FULL - 1)] = -o.g_up[1];
            }
            a += g.transpose() * w * g;
            let gb = g.transpose() * w * b;
            let bb = b.transpose() * w * b;
            let k = slot(o.sensor);
            for r in 0..5 {
                for q in 0..PARAMS {
                    c[(r, k + q)] += gb[(r, q)];
                }
            }
            for r in 0..PARAMS {
                for q in 0..PARAMS {
                    d[(k + r, k + q)] += bb[(r, q)];
                }
            }
        }
        let a_pinv = match a.pseudo_inverse(1e-12 * a.norm().max(f64::MIN_POSITIVE)) {
            Ok(p) => DMatrix::from_iterator(5, 5, p.iter().cloned()),
            Err(_) => continue,
        };
        let schur = &d - c.transpose() * a_pinv * &c;
        for (ri, &si) in sensors.iter().enumerate() {
            for (qi, &sq) in sensors.iter().enumerate() {
                for r in 0..PARAMS {
                    for q in 0..PARAMS {
                        j[(si * PARAMS + r, sq * PARAMS + q)] +=
                            schur[(ri * PARAMS + r, qi * PARAMS + q)];
                    }
                }
            }
        }
    }
    // Symmetrise away rounding.
    let jt = j.transpose();
    (j + jt) * 0.5
}

/// One sensor's bounds (1-sigma); `None` where the geometry does not make
/// the parameter observable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorBound {
    pub id: String,
    pub range_offset_sigma_m: Option<f64>,
    pub range_gain_sigma_ppm: Option<f64>,
    pub azimuth_bias_sigma_deg: Option<f64>,
    /// Bound of the zero-sum (within its clock group) time offset.
    pub time_offset_sigma_ms: Option<f64>,
}

/// Bounds from the information `j` (PARAMS per sensor, sensor-major).
/// Clock offsets are restricted to the zero-sum subspace of every group of
/// sensors whose clocks the information couples; the covariance is the
/// pseudo-inverse (faer SVD, sequential) of the information projected on
/// that subspace, after scaling each parameter to unit information so the
/// rank decision does not depend on the units.
pub fn bounds(j: &DMatrix<f64>, ids: &[String]) -> Vec<[Option<f64>; PARAMS]> {
    let n = ids.len();
    let np = n * PARAMS;
    assert_eq!(j.nrows(), np, "information size");
    // Clock groups: union-find on the clock block's couplings.
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], i: usize) -> usize {
        let mut r = i;
        while p[r] != r {
            r = p[r];
        }
        p[i] = r;
        r
    }
    let ck = |i: usize| i * PARAMS + CLOCK;
    let clock_max = (0..n).map(|i| j[(ck(i), ck(i))]).fold(0.0, f64::max);
    for a in 0..n {
        for b in a + 1..n {
            if j[(ck(a), ck(b))].abs() > 1e-9 * clock_max {
                let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                parent[ra.max(rb)] = ra.min(rb);
            }
        }
    }
    // Scale: each parameter by its own information, clocks of one group by
    // one common factor (so the zero-sum projection commutes with it).
    let mut scale = vec![1.0; np];
    for i in 0..np {
        let v = j[(i, i)];
        scale[i] = if v > 0.0 { 1.0 / v.sqrt() } else { 1.0 };
    }
    let roots: Vec<usize> = (0..n).map(|i| find(&mut parent, i)).collect();
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for r in 0..n {
        let g: Vec<usize> = (0..n).filter(|&i| roots[i] == r).collect();
        if g.is_empty() {
            continue;
        }
        let pos: Vec<f64> = g
            .iter()
            .map(|&i| j[(ck(i), ck(i))])
            .filter(|v| *v > 0.0)
            .collect();
        if !pos.is_empty() {
            let mean = pos.iter().sum::<f64>() / pos.len() as f64;
            for &i in &g {
                scale[ck(i)] = 1.0 / mean.sqrt();
            }
        }
        groups.push(g);
    }
    let js = DMatrix::from_fn(np, np, |r, c| j[(r, c)] * scale[r] * scale[c]);
    let mut p = DMatrix::<f64>::identity(np, np);
    for g in &groups {
        let k = g.len() as f64;
        for &a in g {
            for &b in g {
                p[(ck(a), ck(b))] -= 1.0 / k;
            }
        }
    }
    let m = &p * js * &p;
    let fm = faer::Mat::from_fn(np, np, |r, c| 0.5 * (m[(r, c)] + m[(c, r)]));
    let mut out = vec![[None; PARAMS]; n];
    let Some((u, s, v)) = linalg::svd(&fm) else {
        return out;
    };
    let smax = s.iter().cloned().fold(0.0, f64::max);
    let cut = 1e-9 * smax;
    for (i, row) in out.iter_mut().enumerate() {
        for (q, slot) in row.iter_mut().enumerate() {
            let idx = i * PARAMS + q;
            // P e_idx: the parameter's direction in the gauge-fixed space.
            let pe: Vec<f64> = (0..np).map(|r| p[(r, idx)]).collect();
            let pe2: f64 = pe.iter().map(|x| x * x).sum();
            if pe2 == 0.0 || smax == 0.0 {
                continue;
            }
            let mut null2 = 0.0;
            let mut var = 0.0;
            for (k, &sk) in s.iter().enumerate() {
                let proj: f64 = (0..np).map(|r| v[(r, k)] * pe[r]).sum();
                if sk > cut {
                    let pu: f64 = (0..np).map(|r| u[(r, k)] * pe[r]).sum();
                    var += proj * pu / sk;
                } else {
                    null2 += proj * proj;
                }
            }
            if null2 <= 1e-6 * pe2 && var.is_finite() && var >= 0.0 {
                *slot = Some(var.sqrt() * scale[idx]);
            }
        }
    }
    out
}

/// What the scenario bound needs to know about the plots' statistics.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct CrlbConfig {
    /// Longest constant-velocity segment (s): the nuisance is one start
    /// position and velocity per segment. Default 60.
    pub segment_s: f64,
    /// Count a Mode C height error per sensor as an unknown (the bias
    /// control and the registration estimate it). Default true.
    pub height_nuisance: bool,
}

impl Default for CrlbConfig {
    fn default() -> Self {
        CrlbConfig {
            segment_s: 60.0,
            height_nuisance: true,
        }
    }
}

/// What one sensor sees of a target at one truth sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Expected number of plots per antenna pass (the detection
    /// probability; 0 out of coverage or for a sensor that cannot see the
    /// target, such as a secondary radar and a target without transponder).
    pub expected: f64,
    /// The plot carries a Mode C height.
    pub mode_c: bool,
    /// Nothing measures the plot's height (see [`Observation`]).
    pub height_unknown: bool,
}

/// The detection model a bound is taken for: sensor index, truth sample and
/// the target's slant range (m) from that sensor.
pub type DetectionModel<'a> = dyn Fn(usize, &TruthSample, f64) -> Detection + 'a;

/// Segments from truth: every target's samples (1 Hz) cut at turns and
/// every `segment_s`; each sensor contributes a plot once per scan period
/// (at the sample nearest its antenna's pass: phase set by the azimuth),
/// weighted by what `detect` expects of it there.
pub fn segments_from_truth(
    truth: &std::collections::BTreeMap<u32, Vec<TruthSample>>,
    sensors: &[Sensor],
    plane: &SystemPlane,
    cfg: &CrlbConfig,
    detect: &DetectionModel<'_>,
) -> Vec<Vec<Observation>> {
    let geos: Vec<SensorGeometry> = sensors
        .iter()
        .map(|s| SensorGeometry::of_sensor(s, plane))
        .collect();
    let mut out = Vec::new();
    for samples in truth.values() {
        let mut seg: Vec<Observation> = Vec::new();
        let mut seg_start: Option<i64> = None;
        // Last scan index at which each sensor produced a plot.
        let mut last_scan: Vec<Option<i64>> = vec![None; sensors.len()];
        for t in samples {
            let cut = t.turning
                || seg_start.is_some_and(|s0| (t.time_ns - s0) as f64 * 1e-9 >= cfg.segment_s);
            if cut {
                if !seg.is_empty() {
                    out.push(std::mem::take(&mut seg));
                }
                seg_start = None;
            }
            if t.turning {
                continue;
            }
            let s0 = *seg_start.get_or_insert(t.time_ns);
            let dt_s = (t.time_ns - s0) as f64 * 1e-9;
            let xy = plane.plane_from_geodetic(t.lat_deg, t.lon_deg);
            let jac = plane.plane_jacobian_from_enu(t.lat_deg, t.lon_deg);
            let vel = jac * Vector2::new(t.vel_east_mps, t.vel_north_mps);
            for (i, (s, g)) in sensors.iter().zip(&geos).enumerate() {
                let (pol, h, g_up) = g.polar_from_plane_with_height(&xy, t.alt_m);
                if !(pol.range_m.is_finite() && h.iter().all(|x| x.is_finite())) {
                    continue;
                }
                // The antenna passes azimuth a at (k + a / 2 pi) * period.
                let phase = pol.azimuth_rad / std::f64::consts::TAU;
                let scan = ((t.time_ns as f64 * 1e-9) / s.scan_period_s - phase).floor() as i64;
                if last_scan[i] == Some(scan) {
                    continue;
                }
                last_scan[i] = Some(scan);
                let det = detect(i, t, pol.range_m);
                if det.expected <= 0.0 {
                    continue;
                }
                seg.push(Observation {
                    sensor: i,
                    h,
                    vel,
                    range_m: pol.range_m,
                    dt_s,
                    sigma_range_m: s.sigma_range_m,
                    sigma_azimuth_rad: s.sigma_azimuth_deg.to_radians(),
                    weight: det.expected,
                    g_up,
                    mode_c: det.mode_c,
                    height_unknown: det.height_unknown,
                });
            }
        }
        if !seg.is_empty() {
            out.push(seg);
        }
    }
    out
}

/// Per-sensor bounds for a scenario's truth.
pub fn scenario_bounds(
    truth: &std::collections::BTreeMap<u32, Vec<TruthSample>>,
    sensors: &[Sensor],
    plane: &SystemPlane,
    cfg: &CrlbConfig,
    detect: &DetectionModel<'_>,
) -> Vec<SensorBound> {
    let segs = segments_from_truth(truth, sensors, plane, cfg, detect);
    let j = information_with_height(&segs, sensors.len(), cfg.height_nuisance);
    let ids: Vec<String> = sensors.iter().map(|s| s.id.clone()).collect();
    bounds(&j, &ids)
        .into_iter()
        .zip(ids)
        .map(|(b, id)| SensorBound {
            id,
            range_offset_sigma_m: b[0],
            range_gain_sigma_ppm: b[1],
            azimuth_bias_sigma_deg: b[2],
            time_offset_sigma_ms: b[3],
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A plot of sensor `sensor` seeing the target from azimuth `az` at
    /// ground range `r` (flat geometry: H = [u_r^T; u_c^T / r]).
    fn obs(sensor: usize, az: f64, r: f64, vel: Vector2<f64>, dt_s: f64) -> Observation {
        let (s, c) = az.sin_cos();
        Observation {
            sensor,
            h: Matrix2::new(s, c, c / r, -s / r),
            vel,
            range_m: r,
            dt_s,
            sigma_range_m: 50.0,
            sigma_azimuth_rad: 0.001,
            weight: 1.0,
            g_up: Vector2::zeros(),
            mode_c: false,
            height_unknown: false,
        }
    }

    /// Two sensors looking at a static target along orthogonal lines, one
    /// plot each per segment, position nuisance only (zero velocity and dt).
    /// Sensor 0 sees the target due north (azimuth 0), sensor 1 due east
    /// (azimuth 90 deg), both at range r. The range offset of sensor 0 and
    /// its cross-range counterpart of sensor 1 both measure the target's
    /// north coordinate: from z0 = y + b0 + n0 (sigma_r) and
    /// z1' = y + r * beta1 + m1 (sigma_a * r) only the difference b0 - r
    /// beta1 is observable, so neither range offset alone is: the bound is
    /// infinite (None).
    #[test]
    fn two_sensor_pair_is_not_separable() {
        let v = Vector2::zeros();
        let segs: Vec<Vec<Observation>> = (0..10)
            .map(|_| {
                vec![
                    obs(0, 0.0, 1e5, v, 0.0),
                    obs(1, std::f64::consts::FRAC_PI_2, 1e5, v, 0.0),
                ]
            })
            .collect();
        let j = information(&segs, 2);
        let ids = vec!["A".to_string(), "B".to_string()];
        let b = bounds(&j, &ids);
        assert!(b[0][0].is_none(), "{:?}", b);
    }

    /// Closed form on the information itself. Sensor 0 north of the target
    /// and sensor 1 south of it, both along the y axis: z0 = -y + b0 + n,
    /// z1 = y + b1 + n (signs from u_r), cross-range rows see x only. The
    /// information on (b0, b1) after removing y is
    /// (1 / (2 s^2)) [[1, 1], [1, 1]] per segment: only b0 + b1 is seen,
    /// with variance 2 s^2 / n for n segments.
    #[test]
    fn closed_form_opposed_sensors() {
        let v = Vector2::zeros();
        let n = 25;
        let segs: Vec<Vec<Observation>> = (0..n)
            .map(|_| {
                vec![
                    obs(0, std::f64::consts::PI, 1e5, v, 0.0),
                    obs(1, 0.0, 1e5, v, 0.0),
                ]
            })
            .collect();
        let j = information(&segs, 2);
        let s2 = 50.0f64 * 50.0;
        let expect = n as f64 / (2.0 * s2);
        let (a, b) = (0, PARAMS);
        assert!((j[(a, a)] - expect).abs() < 1e-9 * expect, "{}", j[(a, a)]);
        assert!((j[(a, b)] - expect).abs() < 1e-9 * expect, "{}", j[(a, b)]);
        // Information on the sum u = b0 + b1: e = (1,1)/2 direction.
        let var_sum = 2.0 * s2 / n as f64;
        // (1, 1)^T J (1, 1) = 4 / var(b0 + b1).
        let sum_info = j[(a, a)] + 2.0 * j[(a, b)] + j[(b, b)];
        assert!((sum_info - 4.0 / var_sum).abs() < 1e-9 * sum_info);
    }

    /// Closed form through `bounds`: two sensors whose range offset, gain
    /// and azimuth bias have independent information j_q (bound
    /// 1/sqrt(j_q)), and whose clocks are seen only through their
    /// difference d = t0 - t1 with information a: x^T J x = a (t0 - t1)^2,
    /// so var(d) = 1/a; in the zero-sum gauge t0 = d/2 = -t1, hence
    /// sigma(t0) = sigma(t1) = 1 / (2 sqrt(a)).
    #[test]
    fn closed_form_bounds_with_clock_gauge() {
        let diag = [4.0, 0.25, 1e6, 0.0];
        let a = 9.0;
        let mut j = DMatrix::<f64>::zeros(2 * PARAMS, 2 * PARAMS);
        for i in 0..2 {
            for q in 0..CLOCK {
                j[(i * PARAMS + q, i * PARAMS + q)] = diag[q] * (i + 1) as f64;
            }
        }
        let (c0, c1) = (CLOCK, PARAMS + CLOCK);
        j[(c0, c0)] = a;
        j[(c1, c1)] = a;
        j[(c0, c1)] = -a;
        j[(c1, c0)] = -a;
        let ids = vec!["A".to_string(), "B".to_string()];
        let b = bounds(&j, &ids);
        for (i, row) in b.iter().enumerate() {
            for q in 0..CLOCK {
                let expect = 1.0 / (diag[q] * (i + 1) as f64).sqrt();
                let got = row[q].unwrap();
                assert!(
                    (got - expect).abs() < 1e-9 * expect,
                    "{i} {q}: {got} vs {expect}"
                );
            }
            let got = row[CLOCK].unwrap();
            let expect = 1.0 / (2.0 * a.sqrt());
            assert!(
                (got - expect).abs() < 1e-9 * expect,
                "clock {i}: {got} vs {expect}"
            );
        }
    }

    /// A diverse geometry: three sensors on a triangle, targets spread
    /// around and moving in several directions, so every bias of every
    /// sensor is observable.
    fn diverse(n_seg: usize) -> Vec<Vec<Observation>> {
        let sites = [
            Vector2::new(0.0, 0.0),
            Vector2::new(120e3, 0.0),
            Vector2::new(60e3, 100e3),
        ];
        let mut segs = Vec::new();
        for k in 0..n_seg {
            let ang = k as f64 * 2.399;
            let p0 = Vector2::new(60e3 + 50e3 * ang.cos(), 40e3 + 50e3 * ang.sin());
            let hdg = k as f64 * 1.7;
            let vel = Vector2::new(220.0 * hdg.sin(), 220.0 * hdg.cos());
            let mut seg = Vec::new();
            for step in 0..6 {
                let dt = step as f64 * 10.0;
                let p = p0 + vel * dt;
                for (i, s) in sites.iter().enumerate() {
                    let d = p - s;
                    let r = d.norm();
                    seg.push(obs(i, d.x.atan2(d.y), r, vel, dt));
                }
            }
            segs.push(seg);
        }
        segs
    }

    #[test]
    fn common_clock_shift_is_invisible_and_gauge_fixed() {
        let segs = diverse(40);
        let j = information(&segs, 3);
        // J times the common clock direction vanishes.
        let mut g = DMatrix::<f64>::zeros(3 * PARAMS, 1);
        for i in 0..3 {
            g[(i * PARAMS + CLOCK, 0)] = 1.0;
        }
        let jg = &j * &g;
        let scale = (0..3)
            .map(|i| j[(i * PARAMS + CLOCK, i * PARAMS + CLOCK)])
            .fold(0.0, f64::max);
        // Up to rounding of the whole matrix (its entries span many units).
        assert!(jg.norm() < 1e-8 * j.norm(), "{} vs {}", jg.norm(), j.norm());
        let ids: Vec<String> = ["A", "B", "C"].iter().map(|s| s.to_string()).collect();
        let b = bounds(&j, &ids);
        for (i, row) in b.iter().enumerate() {
            for (q, v) in row.iter().enumerate() {
                assert!(
                    v.is_some_and(|x| x > 0.0 && x.is_finite()),
                    "sensor {i} param {q}: {b:?}"
                );
            }
        }
        // Shifting the clock of every plot by the same amount is a
        // reparametrisation of the nuisance: adding the gauge direction to
        // the information (as a prior) must not change the zero-sum bounds.
        let j2 = &j + &g * g.transpose() * scale;
        let b2 = bounds(&j2, &ids);
        for (r1, r2) in b.iter().zip(&b2) {
            for (x, y) in r1.iter().zip(r2) {
                let (x, y) = (x.unwrap(), y.unwrap());
                assert!((x - y).abs() < 1e-6 * x, "{x} vs {y}");
            }
        }
    }

    #[test]
    fn bound_shrinks_as_one_over_root_n() {
        let ids: Vec<String> = ["A", "B", "C"].iter().map(|s| s.to_string()).collect();
        let one = diverse(30);
        // The same segments twice: exactly double the information.
        let mut two = one.clone();
        two.extend(one.iter().cloned());
        let b1 = bounds(&information(&one, 3), &ids);
        let b2 = bounds(&information(&two, 3), &ids);
        for (r1, r2) in b1.iter().zip(&b2) {
            for (x, y) in r1.iter().zip(r2) {
                let ratio = x.unwrap() / y.unwrap();
                assert!((ratio - 2f64.sqrt()).abs() < 1e-6, "ratio {ratio}");
            }
        }
    }

    #[test]
    fn sensor_without_plots_is_unobservable() {
        let ids: Vec<String> = ["A", "B", "C", "D"].iter().map(|s| s.to_string()).collect();
        let b = bounds(&information(&diverse(20), 4), &ids);
        assert!(b[3].iter().all(|x| x.is_none()), "{b:?}");
        assert!(b[0].iter().all(|x| x.is_some()), "{b:?}");
    }
}
