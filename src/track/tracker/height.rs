//! Geometric height: a track that has neither Mode C nor a 3-D radar's
//! elevation, seen by two or more 2-D sensors, gets its height from the
//! geometry. Each sensor's slant range puts the target on a sphere about
//! that sensor; at the wrong height the ground positions that two sensors'
//! plots project to disagree, and the disagreement grows with the height
//! error (d(slant)/d(height) is about the elevation's sine, different for
//! every sensor). A short window of the track's 2-D plots is fitted with a
//! straight, steadily climbing path: position, velocity, height and climb
//! rate at the newest plot, by Gauss-Newton on the exact projection, with a
//! prior on height (the default cruise height) and climb rate. The fit's
//! height and covariance replace the altitude filter's when the fit is good
//! and its height sigma small enough; otherwise the track keeps what it
//! had. Owns the window and the fit; the altitude filter's sources and
//! their order belong to `filter::AltFilter`.

#[allow(unused_imports)]
use super::*;
use nalgebra::{Matrix6, Vector6};

/// Most plots a window keeps (the oldest go first).
const MAX_WINDOW_PLOTS: usize = 96;
/// Plots each of at least two sensors must have in the window.
const MIN_PLOTS_PER_SENSOR: usize = 3;
/// Gauss-Newton iterations (the projection is smooth: two or three reach
/// the minimum from the track's own state).
const ITERATIONS: usize = 4;
/// Worst fit accepted, chi-square per degree of freedom: a manoeuvre the
/// straight path cannot follow, a wrong association.
const MAX_CHI2_DOF: f64 = 4.0;

/// One 2-D plot of the window: corrected measurement and its noise.
#[derive(Debug, Clone, Copy)]
struct WindowPlot {
    sensor: SensorIdx,
    time_ns: i64,
    range_m: f64,
    azimuth_rad: f64,
    sigma_range_m: f64,
    sigma_azimuth_rad: f64,
}

/// A track's recent 2-D plots and when to fit them next.
#[derive(Debug, Clone, Default)]
pub(super) struct HeightWindow {
    plots: std::collections::VecDeque<WindowPlot>,
    next_fit_ns: i64,
}

/// A fitted height: (height, climb rate) and its covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct HeightFit {
    pub x: Vector2<f64>,
    pub p: Matrix2<f64>,
    pub chi2_dof: f64,
}

impl Tracker {
    /// Books a 2-D plot without Mode C in its track's window, and refits
    /// when one is due: the new height, if the fit is accepted.
    pub(super) fn geometric_height(&mut self, id: u64, cp: &CorrectedPlot) -> Option<HeightFit> {
        let cfg = &self.cfg.altitude;
        if !cfg.geometric {
            return None;
        }
        let window_ns = (cfg.geometric_window_s * 1e9) as i64;
        let refit_ns = (cfg.geometric_refit_s * 1e9) as i64;
        let tr = self.tracks.get_mut(&id)?;
        let w = tr.heights.get_or_insert_with(Box::default);
        w.plots.push_back(WindowPlot {
            sensor: cp.plot.sensor,
            time_ns: cp.time_ns,
            range_m: cp.range_m,
            azimuth_rad: cp.azimuth_rad,
            sigma_range_m: cp.sigma_range_m,
            sigma_azimuth_rad: cp.sigma_azimuth_rad,
        });
        while w.plots.len() > MAX_WINDOW_PLOTS
            || w.plots
                .front()
                .is_some_and(|p| cp.time_ns - p.time_ns > window_ns)
        {
            w.plots.pop_front();
        }
        if cp.time_ns < w.next_fit_ns || !observable(&w.plots) {
            return None;
        }
        w.next_fit_ns = cp.time_ns + refit_ns;
        let start = Start {
            xy: Vector2::new(tr.xc[0], tr.xc[1]),
            v: Vector2::new(tr.xc[2], tr.xc[3]),
            alt_m: tr.alt.x[0],
        };
        let plots: Vec<WindowPlot> = w.plots.iter().copied().collect();
        let fit = self.fit_height(&plots, cp.time_ns, start)?;
        (fit.p[(0, 0)].sqrt() <= self.cfg.altitude.geometric_max_sigma_m).then_some(fit)
    }

    /// The Gauss-Newton fit of the window (see the module doc).
    fn fit_height(&self, plots: &[WindowPlot], t_ref_ns: i64, start: Start) -> Option<HeightFit> {
        let cfg = &self.cfg.altitude;
        let mut th = Vector6::new(
            start.xy[0],
            start.xy[1],
            start.v[0],
            start.v[1],
            start.alt_m,
            0.0,
        );
        let prior_h = 1.0 / (cfg.default_altitude_sigma_m * cfg.default_altitude_sigma_m);
        let prior_c = 1.0 / (cfg.geometric_climb_sigma_mps * cfg.geometric_climb_sigma_mps);
        let mut normal = Matrix6::zeros();
        let mut chi2 = 0.0;
        for _ in 0..ITERATIONS {
            normal = Matrix6::zeros();
            let mut rhs = Vector6::zeros();
            chi2 = 0.0;
            for p in plots {
                let dt = (p.time_ns - t_ref_ns) as f64 * 1e-9;
                let xy = Vector2::new(th[0] + th[2] * dt, th[1] + th[3] * dt);
                let alt = th[4] + th[5] * dt;
                let geom = &self.geo.sensors[p.sensor as usize].geom;
                let (polar, h, g_up) = geom.polar_from_plane_with_height(&xy, alt);
                let nu = Vector2::new(
                    p.range_m - polar.range_m,
                    wrap_pi(p.azimuth_rad - polar.azimuth_rad),
                );
                let wr = 1.0 / (p.sigma_range_m * p.sigma_range_m);
                let wa = 1.0 / (p.sigma_azimuth_rad * p.sigma_azimuth_rad);
                let mut j = nalgebra::SMatrix::<f64, 2, 6>::zeros();
                for r in 0..2 {
                    j[(r, 0)] = h[(r, 0)];
                    j[(r, 1)] = h[(r, 1)];
                    j[(r, 2)] = h[(r, 0)] * dt;
                    j[(r, 3)] = h[(r, 1)] * dt;
                    j[(r, 4)] = g_up[r];
                    j[(r, 5)] = g_up[r] * dt;
                }
                let wm = Matrix2::new(wr, 0.0, 0.0, wa);
                let jtw = j.transpose() * wm;
                normal += jtw * j;
                rhs += jtw * nu;
                chi2 += nu[0] * nu[0] * wr + nu[1] * nu[1] * wa;
            }
            normal[(4, 4)] += prior_h;
            rhs[4] += prior_h * (cfg.default_altitude_m - th[4]);
            normal[(5, 5)] += prior_c;
            rhs[5] -= prior_c * th[5];
            let step = normal.cholesky()?.solve(&rhs);
            if !step.iter().all(|x| x.is_finite()) {
                return None;
            }
            th += step;
        }
        let cov = normal.cholesky()?.inverse();
        let dof = (2 * plots.len()).saturating_sub(6).max(1) as f64;
        let fit = HeightFit {
            x: Vector2::new(th[4], th[5]),
            p: Matrix2::new(cov[(4, 4)], cov[(4, 5)], cov[(5, 4)], cov[(5, 5)]),
            chi2_dof: chi2 / dof,
        };
        let plausible = (-500.0..=25_000.0).contains(&fit.x[0]);
        (plausible && fit.chi2_dof <= MAX_CHI2_DOF && fit.p[(0, 0)] > 0.0).then_some(fit)
    }
}

/// Where the fit starts: the track's plane state and its current height.
#[derive(Debug, Clone, Copy)]
struct Start {
    xy: Vector2<f64>,
    v: Vector2<f64>,
    alt_m: f64,
}

/// At least two sensors with `MIN_PLOTS_PER_SENSOR` plots each.
fn observable(plots: &std::collections::VecDeque<WindowPlot>) -> bool {
    let mut counts: Vec<(SensorIdx, usize)> = Vec::new();
    for p in plots {
        match counts.iter_mut().find(|c| c.0 == p.sensor) {
            Some(c) => c.1 += 1,
            None => counts.push((p.sensor, 1)),
        }
    }
    counts
        .iter()
        .filter(|c| c.1 >= MIN_PLOTS_PER_SENSOR)
        .count()
        >= 2
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::tracker::test_support::*;

    /// Two 2-D radars about 90 km apart see a primary target at `ALT_M`:
    /// the window's fit finds its height within its sigma, and the track
    /// reports it as geometric.
    #[test]
    fn two_radars_find_the_height_of_a_primary_target() {
        let mut b = Bench::new(two_sensors(), TrackerConfig::default());
        let f = Flight::cruise();
        let mut times: Vec<(f64, SensorIdx)> = scans(0.5, 4.0, 20)
            .into_iter()
            .map(|t| (t, 0))
            .chain(scans(1.7, 6.0, 14).into_iter().map(|t| (t, 1)))
            .collect();
        times.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (t, s) in times {
            let cp = primary(b.plot(s, t, f.at(t)));
            b.feed(&[cp]);
        }
        assert_eq!(b.tracker.live_tracks(), 1);
        let id = *b.tracker.tracks.keys().next().unwrap();
        let tr = b.track(id);
        assert_eq!(tr.alt.source, HeightSource::Geometric);
        let sigma = tr.alt.p[(0, 0)].sqrt();
        // Noise-free plots: the fit is exact up to the prior's pull.
        assert!(
            (tr.alt.x[0] - ALT_M).abs() < 0.2 * sigma + 5.0,
            "{} +- {sigma}",
            tr.alt.x[0]
        );
        assert!(sigma < 1000.0, "{sigma}");
        assert_eq!(b.sink.tracks.last().unwrap().alt_source, "geometric");
    }

    /// One sensor alone cannot tell the height: no fit.
    #[test]
    fn one_radar_leaves_the_height_unknown() {
        let mut b = Bench::new(one_sensor(), TrackerConfig::default());
        let f = Flight::cruise();
        for t in scans(0.5, 4.0, 20) {
            let cp = primary(b.plot(0, t, f.at(t)));
            b.feed(&[cp]);
        }
        assert_eq!(b.track(1).alt.source, HeightSource::None);
    }
}
