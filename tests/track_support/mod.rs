//! Synthetic scenarios for the tracker tests: rotating radars, targets with
//! known truth (straight legs and coordinated turns in the system plane),
//! plots made with geo, optional clutter. Truth lives in the same system
//! plane the tracker builds (centroid of the sites), so errors are the
//! tracker's alone.
#![allow(dead_code)]

use nalgebra::Vector2;
use radalign::geo::{SensorGeometry, SystemPlane};
use radalign::model::{plot_id_of, Plot, Sensor, SensorKind};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

pub(crate) const T0_NS: i64 = 1_700_000_000_000_000_000;

pub(crate) fn sensor(id: &str, lat: f64, lon: f64, kind: SensorKind, scan: f64) -> Sensor {
    Sensor {
        id: id.to_string(),
        name: None,
        lat_deg: lat,
        lon_deg: lon,
        alt_m: 100.0,
        kind,
        sigma_range_m: 50.0,
        sigma_azimuth_deg: 0.08,
        scan_period_s: scan,
        max_range_m: Some(250_000.0),
        dimension: 2,
        time_reference: false,
    }
}

/// Three radars about 150 km apart around (50 N, 10 E).
pub(crate) fn three_sensors() -> Vec<Sensor> {
    vec![
        sensor("R1", 50.6, 9.4, SensorKind::Mssr, 4.0),
        sensor("R2", 50.5, 10.9, SensorKind::Cmb, 5.0),
        sensor("R3", 49.5, 10.0, SensorKind::Mssr, 6.0),
    ]
}

/// A target: straight, optionally one constant-rate turn, from `t_start_s`
/// to `t_end_s` (seconds after T0).
#[derive(Debug, Clone)]
pub(crate) struct Target {
    pub p0: Vector2<f64>,
    /// Heading, rad clockwise from plane north; speed m/s.
    pub heading: f64,
    pub speed: f64,
    pub alt_m: f64,
    pub turn: Option<(f64, f64, f64)>, // (start s, end s, rate rad/s), relative to t_start
    pub t_start_s: f64,
    pub t_end_s: f64,
    pub mode_s: Option<u32>,
    pub mode3a: Option<u16>,
}

impl Target {
    pub(crate) fn straight(p0: (f64, f64), heading_deg: f64, speed: f64, t_end_s: f64) -> Self {
        Target {
            p0: Vector2::new(p0.0, p0.1),
            heading: heading_deg.to_radians(),
            speed,
            alt_m: 9000.0,
            turn: None,
            t_start_s: 0.0,
            t_end_s,
            mode_s: None,
            mode3a: None,
        }
    }

    fn vel(&self, h: f64) -> Vector2<f64> {
        Vector2::new(self.speed * h.sin(), self.speed * h.cos())
    }

    /// Position, velocity and whether turning at `t_s` after T0.
    pub(crate) fn state(&self, t_s: f64) -> (Vector2<f64>, Vector2<f64>, bool) {
        let t = t_s - self.t_start_s;
        let h0 = self.heading;
        match self.turn {
            None => (self.p0 + self.vel(h0) * t, self.vel(h0), false),
            Some((ts, te, w)) => {
                if t < ts {
                    return (self.p0 + self.vel(h0) * t, self.vel(h0), false);
                }
                let pts = self.p0 + self.vel(h0) * ts;
                let arc = |tau: f64| {
                    let h = h0 + w * tau;
                    let p = pts
                        + Vector2::new(
                            self.speed / w * (h0.cos() - h.cos()),
                            self.speed / w * (h.sin() - h0.sin()),
                        );
                    (p, h)
                };
                if t < te {
                    let (p, h) = arc(t - ts);
                    (p, self.vel(h), true)
                } else {
                    let (p, h) = arc(te - ts);
                    (p + self.vel(h) * (t - te), self.vel(h), false)
                }
            }
        }
    }
}

/// A generated plot and where it came from.
#[derive(Debug, Clone, Copy)]
pub(crate) struct GenPlot {
    pub plot: Plot,
    /// Index into the targets, or None for clutter.
    pub target: Option<usize>,
}

pub(crate) struct Scenario {
    pub sensors: Vec<Sensor>,
    pub targets: Vec<Target>,
    pub plots: Vec<GenPlot>,
    pub plane: SystemPlane,
    pub geoms: Vec<SensorGeometry>,
}

pub(crate) struct GenOptions {
    pub duration_s: f64,
    pub pd: f64,
    /// Clutter plots per scan per primary-capable sensor.
    pub clutter_per_scan: usize,
    pub seed: u64,
    /// Added to each sensor's reported time (ms), for clock tests.
    pub time_offset_ms: Vec<f64>,
}

impl Default for GenOptions {
    fn default() -> Self {
        GenOptions {
            duration_s: 600.0,
            pd: 0.95,
            clutter_per_scan: 0,
            seed: 1,
            time_offset_ms: Vec::new(),
        }
    }
}

pub(crate) fn plane_for(sensors: &[Sensor]) -> SystemPlane {
    let n = sensors.len() as f64;
    SystemPlane::new(
        sensors.iter().map(|s| s.lat_deg).sum::<f64>() / n,
        sensors.iter().map(|s| s.lon_deg).sum::<f64>() / n,
    )
}

pub(crate) fn generate(sensors: Vec<Sensor>, targets: Vec<Target>, opt: &GenOptions) -> Scenario {
    let plane = plane_for(&sensors);
    let geoms: Vec<SensorGeometry> = sensors
        .iter()
        .map(|s| SensorGeometry::of_sensor(s, &plane))
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(opt.seed);
    let mut plots = Vec::new();
    for (si, s) in sensors.iter().enumerate() {
        let nr = Normal::new(0.0, s.sigma_range_m).unwrap();
        let na = Normal::new(0.0, s.sigma_azimuth_deg.to_radians()).unwrap();
        let phase = rng.random::<f64>() * s.scan_period_s;
        let offset_ns = (opt.time_offset_ms.get(si).copied().unwrap_or(0.0) * 1e6) as i64;
        let scans = (opt.duration_s / s.scan_period_s) as i64 + 1;
        let mut last_seen = vec![f64::NEG_INFINITY; targets.len()];
        for n in 0..scans {
            let t_scan = phase + n as f64 * s.scan_period_s;
            for (ti, tg) in targets.iter().enumerate() {
                // The beam meets the target where its azimuth equals the
                // beam's: fixed point of t = t_scan + T az(t) / 2 pi.
                let mut t = t_scan;
                let mut polar = None;
                for _ in 0..3 {
                    let (p, _, _) = tg.state(t);
                    let (pol, _) = geoms[si].polar_from_plane(&p, tg.alt_m);
                    t = t_scan + s.scan_period_s * pol.azimuth_rad / std::f64::consts::TAU;
                    polar = Some(pol);
                }
                let (p, _, _) = tg.state(t);
                let (pol, _) = geoms[si].polar_from_plane(&p, tg.alt_m);
                let _ = polar;
                if t < tg.t_start_s || t > tg.t_end_s || t > opt.duration_s || t < 0.0 {
                    continue;
                }
                // A target crossing north is met by the end of one sweep and
                // the start of the next: the beam sees it once.
                if last_seen[ti] > t - 0.5 * s.scan_period_s {
                    continue;
                }
                last_seen[ti] = t;
                if pol.range_m > s.max_range_m.unwrap_or(f64::INFINITY) {
                    continue;
                }
                if rng.random::<f64>() > opt.pd {
                    continue;
                }
                let range = pol.range_m + nr.sample(&mut rng);
                let az = (pol.azimuth_rad + na.sample(&mut rng)).rem_euclid(std::f64::consts::TAU);
                let time_ns = T0_NS + (t * 1e9) as i64 + offset_ns;
                let secondary = s.kind.has_secondary();
                let az_deg = az.to_degrees() % 360.0;
                plots.push(GenPlot {
                    plot: Plot {
                        plot_id: plot_id_of(&s.id, time_ns, range, az_deg),
                        sensor: si as u16,
                        time_ns,
                        range_m: range,
                        azimuth_deg: az_deg,
                        height_m: secondary.then(|| (tg.alt_m / 30.48).round() * 30.48),
                        elevation_deg: None,
                        mode3a: if secondary { tg.mode3a } else { None },
                        mode_s: if s.kind == SensorKind::Mssr || s.kind == SensorKind::Cmb {
                            tg.mode_s
                        } else {
                            None
                        },
                    },
                    target: Some(ti),
                });
            }
            if s.kind.has_primary() {
                for _ in 0..opt.clutter_per_scan {
                    let az = rng.random::<f64>() * std::f64::consts::TAU;
                    let t = t_scan + s.scan_period_s * az / std::f64::consts::TAU;
                    if t > opt.duration_s {
                        continue;
                    }
                    let range = 5_000.0 + rng.random::<f64>() * 195_000.0;
                    let time_ns = T0_NS + (t * 1e9) as i64 + offset_ns;
                    let az_deg = az.to_degrees() % 360.0;
                    plots.push(GenPlot {
                        plot: Plot {
                            plot_id: plot_id_of(&s.id, time_ns, range, az_deg),
                            sensor: si as u16,
                            time_ns,
                            range_m: range,
                            azimuth_deg: az_deg,
                            height_m: None,
                            elevation_deg: None,
                            mode3a: None,
                            mode_s: None,
                        },
                        target: None,
                    });
                }
            }
        }
    }
    plots.sort_by_key(|g| (g.plot.time_ns, g.plot.sensor, g.plot.plot_id));
    Scenario {
        sensors,
        targets,
        plots,
        plane,
        geoms,
    }
}

impl Scenario {
    pub(crate) fn plot_stream(
        &self,
    ) -> impl Iterator<Item = Result<Plot, std::convert::Infallible>> + '_ {
        self.plots.iter().map(|g| Ok(g.plot))
    }

    /// plot_id -> generating target.
    pub(crate) fn truth_of(&self) -> std::collections::BTreeMap<u64, Option<usize>> {
        self.plots
            .iter()
            .map(|g| (g.plot.plot_id, g.target))
            .collect()
    }
}

/// A bias feedback that records what the replay tells it.
#[derive(Debug, Default)]
pub(crate) struct Recorder {
    pub observations: Vec<radalign::model::Observation>,
    pub ended: Vec<(u64, i64)>,
    pub ticks: Vec<i64>,
    pub last_time: i64,
    pub correction: Vec<radalign::model::PlotCorrection>,
}

impl radalign::model::BiasFeedback for Recorder {
    fn correction(&self, sensor: u16) -> radalign::model::PlotCorrection {
        self.correction
            .get(sensor as usize)
            .copied()
            .unwrap_or(radalign::model::PlotCorrection::NONE)
    }
    fn observe(&mut self, obs: &radalign::model::Observation) {
        self.last_time = obs.time_ns;
        self.observations.push(*obs);
    }
    fn track_ended(&mut self, track_id: u64) {
        self.ended.push((track_id, self.last_time));
    }
    fn tick(&mut self, time_ns: i64) {
        self.last_time = time_ns;
        self.ticks.push(time_ns);
    }
}
