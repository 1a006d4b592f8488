//! Whole-night registration: a batch estimate of every sensor's range
//! offset, range gain, azimuth bias and clock offset from all of a night's
//! associations at once, with the target trajectories as nuisance
//! parameters (a quadratic per track segment, eliminated segment by
//! segment so that only the sensors x parameters system is kept), robust
//! weights, a Mode C height nuisance per sensor, the clock gauge of the
//! bias control's groups, honest standard errors and bias steps within the
//! night.
//!
//! It runs beside the online bias control: [`WithRegistration`] wraps a
//! [`BiasFeedback`] and sees every observation the replay hands it, with
//! the plot as reported; the corrections the wrapped control had in force
//! serve only as the linearisation point. Consumes the replay's
//! associations and the bias control's groups; must not touch the tracker,
//! the store or the report. `segment` owns the measurement model,
//! `collector` the segments and time bins, `solve` the estimate, `file`
//! the `registration.json` format.

// Numeric kernels index several parallel arrays by one loop variable.
#![allow(clippy::needless_range_loop)]

mod collector;
mod config;
mod file;
mod segment;
mod solve;

pub use collector::{Collected, Collector, SegmentCounts};
pub use config::RegistrationConfig;
pub use file::{
    BiasStepOut, RegistrationFileError, RegistrationJson, SegmentsOut, SensorRegistration,
    REGISTRATION_FILE, REGISTRATION_FORMAT,
};
pub use solve::{solve, GaugeGroup};

use crate::model::{BiasFeedback, Observation, PlotCorrection, SensorIdx};

/// What `registration.json` says about the method.
pub const REGISTRATION_METHOD: &str =
    "joint least squares over track segments (quadratic trajectories eliminated), Huber weights";

/// Bias parameters per sensor in the reduced system.
pub const NPAR: usize = 5;

/// The parameters of one sensor, in the reduced system's order and units
/// (m, ppm, millidegrees, ms, m).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Param {
    RangeOffset = 0,
    RangeGain = 1,
    Azimuth = 2,
    Time = 3,
    Height = 4,
}

impl Param {
    pub const ALL: [Param; NPAR] = [
        Param::RangeOffset,
        Param::RangeGain,
        Param::Azimuth,
        Param::Time,
        Param::Height,
    ];
    /// The report field the parameter is reported in.
    pub fn name(self) -> &'static str {
        match self {
            Param::RangeOffset => "range_offset_m",
            Param::RangeGain => "range_gain_ppm",
            Param::Azimuth => "azimuth_bias_deg",
            Param::Time => "time_offset_ms",
            Param::Height => "height_offset_m",
        }
    }
}

/// A bias feedback with the registration's collector beside it: every call
/// goes to the wrapped feedback unchanged; observations also go to the
/// collector, with the correction the wrapped feedback has in force.
pub struct WithRegistration<F: BiasFeedback> {
    pub inner: F,
    pub collector: Collector,
}

impl<F: BiasFeedback> WithRegistration<F> {
    pub fn new(inner: F, collector: Collector) -> Self {
        WithRegistration { inner, collector }
    }
}

impl<F: BiasFeedback> BiasFeedback for WithRegistration<F> {
    fn correction(&self, sensor: SensorIdx) -> PlotCorrection {
        self.inner.correction(sensor)
    }
    fn observe(&mut self, obs: &Observation) {
        let corr = self.inner.correction(obs.sensor);
        self.collector.observe(obs, &corr);
        self.inner.observe(obs);
    }
    fn track_ended(&mut self, track_id: u64) {
        self.collector.track_ended(track_id);
        self.inner.track_ended(track_id);
    }
    fn tick(&mut self, time_ns: i64) {
        self.inner.tick(time_ns);
    }
    fn track_correction(&self, track_id: u64, sensor: SensorIdx) -> Option<[f64; 2]> {
        self.inner.track_correction(track_id, sensor)
    }
}

/// The whole-night estimate from a finished collector, in the clock gauge
/// of the bias control's `groups` (`ids`: the sensor ids, store order).
pub fn estimate(
    collector: Collector,
    groups: &[crate::bias::GroupOut],
    ids: &[String],
    reference: Option<SensorIdx>,
    cfg: &RegistrationConfig,
) -> RegistrationJson {
    solve(
        &collector.finish(),
        ids,
        &gauge_groups(groups, ids),
        reference,
        cfg,
    )
}

/// The gauge groups of a bias.json's groups (ids resolved against `ids`).
pub fn gauge_groups(groups: &[crate::bias::GroupOut], ids: &[String]) -> Vec<GaugeGroup> {
    groups
        .iter()
        .map(|g| GaugeGroup {
            id: g.id.clone(),
            sensors: g
                .sensors
                .iter()
                .filter_map(|s| ids.iter().position(|i| i == s).map(|p| p as SensorIdx))
                .collect(),
            loosely_coupled: g.loosely_coupled,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::{SensorGeometry, SystemPlane};
    use crate::model::{ReportedPlot, Sensor, SensorKind};
    use crate::track::tracker::plane_centre;
    use nalgebra::Vector2;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::StandardNormal;

    const SIGMA_R: f64 = 40.0;
    const SIGMA_A_DEG: f64 = 0.06;
    /// Barometric minus true height of every target (m).
    const DH: f64 = -30.0;

    fn sensors() -> Vec<Sensor> {
        [
            ("A", 50.0, 8.0),
            ("B", 50.2, 10.6),
            ("C", 51.6, 9.3),
            ("D", 48.8, 9.6),
        ]
        .iter()
        .map(|&(id, lat, lon)| Sensor {
            id: id.into(),
            name: None,
            lat_deg: lat,
            lon_deg: lon,
            alt_m: 100.0,
            kind: SensorKind::Mssr,
            sigma_range_m: SIGMA_R,
            sigma_azimuth_deg: SIGMA_A_DEG,
            scan_period_s: 5.0,
            max_range_m: Some(260_000.0),
            dimension: 2,
            time_reference: false,
        })
        .collect()
    }

    /// Biases per sensor: range offset m, gain ppm, azimuth deg, clock ms;
    /// `step` adds a range offset from `at_s` on to sensor 1.
    fn simulate(
        biases: &[[f64; 4]],
        step: Option<(f64, f64)>,
        duration_s: f64,
        seed: u64,
    ) -> (Vec<Sensor>, RegistrationJson) {
        simulate_with(
            biases,
            step,
            duration_s,
            seed,
            0.0,
            &RegistrationConfig::default(),
        )
    }

    /// `field_m`: amplitude of a regional Mode C error about `DH` (a
    /// 300 km egg-crate in the plane).
    fn simulate_with(
        biases: &[[f64; 4]],
        step: Option<(f64, f64)>,
        duration_s: f64,
        seed: u64,
        field_m: f64,
        cfg: &RegistrationConfig,
    ) -> (Vec<Sensor>, RegistrationJson) {
        let ss = sensors();
        let centre = plane_centre(&ss);
        let plane = SystemPlane::new(centre.0, centre.1);
        let geoms: Vec<SensorGeometry> = ss
            .iter()
            .map(|s| SensorGeometry::of_sensor(s, &plane))
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let t0 = 1_768_000_000_000_000_000i64;
        // (reported time, observation, correction in force)
        let mut events: Vec<(i64, Observation, PlotCorrection)> = Vec::new();
        let flights = 120u64;
        for id in 0..flights {
            let start = rng.random::<f64>() * (duration_s - 300.0);
            let len = 300.0 + rng.random::<f64>() * 300.0;
            let heading = rng.random::<f64>() * std::f64::consts::TAU;
            let speed = 180.0 + 80.0 * rng.random::<f64>();
            let v = Vector2::new(speed * heading.sin(), speed * heading.cos());
            let p0 = Vector2::new(
                (rng.random::<f64>() - 0.5) * 240_000.0,
                (rng.random::<f64>() - 0.5) * 240_000.0,
            );
            let height = 6000.0 + 5000.0 * rng.random::<f64>();
            for (si, g) in geoms.iter().enumerate() {
                let phase = 5.0 * rng.random::<f64>();
                let mut t = start + phase;
                while t < (start + len).min(duration_s) {
                    let xy = p0 + v * (t - start);
                    let (pol, _, _) = g.polar_from_plane_with_height(&xy, height);
                    if pol.range_m < 260_000.0 {
                        let mut b = biases[si];
                        if let Some((at, d)) = step {
                            if si == 1 && t >= at {
                                b[0] += d;
                            }
                        }
                        let nr: f64 = rng.sample(StandardNormal);
                        let na: f64 = rng.sample(StandardNormal);
                        let reported_ns = t0 + ((t + b[3] * 1e-3) * 1e9).round() as i64;
                        let k = std::f64::consts::TAU / 300_000.0;
                        let mode_c =
                            height + DH + field_m * (k * xy[0]).sin() * (k * xy[1] + 0.7).cos();
                        let obs = Observation {
                            track_id: id,
                            sensor: si as SensorIdx,
                            time_ns: reported_ns,
                            plot_range_m: 0.0,
                            plot_azimuth_rad: 0.0,
                            predicted_range_m: 0.0,
                            predicted_azimuth_rad: 0.0,
                            dx: [0.0; 2],
                            cov: [0.0; 4],
                            track_xy: [0.0; 2],
                            velocity: [0.0; 2],
                            dxy_dheight: [0.0; 2],
                            dxy_height_sigma: [0.0; 2],
                            maneuvering: false,
                            group: false,
                            confirmed: true,
                            reported: ReportedPlot {
                                time_ns: reported_ns,
                                range_m: (1.0 + b[1] * 1e-6) * pol.range_m + b[0] + SIGMA_R * nr,
                                azimuth_rad: pol.azimuth_rad
                                    + (b[2] + SIGMA_A_DEG * na).to_radians(),
                                mode_c_m: Some(mode_c),
                                alt_m: mode_c,
                                alt_measured: true,
                            },
                        };
                        // The online control's estimate: near, not at, the truth.
                        let corr = PlotCorrection {
                            range_offset_m: biases[si][0] - 12.0,
                            range_gain_ppm: biases[si][1] + 30.0,
                            azimuth_bias_rad: (biases[si][2] + 0.004).to_radians(),
                            time_offset_ns: ((biases[si][3] - 20.0) * 1e6) as i64,
                            noise_inflation: 1.0,
                            sigma: None,
                        };
                        events.push((reported_ns, obs, corr));
                    }
                    t += 5.0;
                }
            }
        }
        events.sort_by_key(|e| (e.0, e.1.sensor, e.1.track_id));
        let mut col = Collector::new(&ss, cfg.clone());
        for (_, o, c) in &events {
            col.observe(o, c);
        }
        let ids: Vec<String> = ss.iter().map(|s| s.id.clone()).collect();
        let groups = vec![GaugeGroup {
            id: "G1".into(),
            sensors: (0..ss.len() as SensorIdx).collect(),
            loosely_coupled: false,
        }];
        let reg = solve(&col.finish(), &ids, &groups, None, cfg);
        (ss, reg)
    }

    const BIASES: [[f64; 4]; 4] = [
        [120.0, 250.0, 0.12, 150.0],
        [-80.0, -150.0, -0.08, -220.0],
        [200.0, 0.0, 0.2, 60.0],
        [60.0, 400.0, -0.15, -400.0],
    ];

    fn check_against_truth(reg: &RegistrationJson, truth: &[[f64; 4]], need_height: bool) {
        let mean_t = truth.iter().map(|b| b[3]).sum::<f64>() / truth.len() as f64;
        for (s, b) in reg.sensors.iter().zip(truth) {
            assert!(s.correctable, "{}: {:?}", s.id, s.reason);
            let v = &s.values;
            let checks = [
                (v.range_offset_m, v.range_offset_sigma_m, b[0]),
                (v.range_gain_ppm, v.range_gain_sigma_ppm, b[1]),
                (v.azimuth_bias_deg, v.azimuth_bias_sigma_deg, b[2]),
                (v.time_offset_ms, v.time_offset_sigma_ms, b[3] - mean_t),
            ];
            for (k, (v, sg, t)) in checks.into_iter().enumerate() {
                let (v, sg) = (v.unwrap(), sg.unwrap());
                assert!(
                    (v - t).abs() <= 4.0 * sg,
                    "{} parameter {k}: {v} against {t}, sigma {sg}",
                    s.id
                );
            }
            match (s.height_offset_m, s.height_offset_sigma_m) {
                (Some(h), Some(hs)) => assert!(
                    !need_height || (h - DH).abs() <= 4.0 * hs,
                    "{}: height {h} +- {hs}",
                    s.id
                ),
                _ => assert!(!need_height, "{}: no height nuisance", s.id),
            }
        }
    }

    /// Noisy plots of straight flights, linearised at wrong corrections:
    /// every estimate within 4 sigma of the truth, chi-square near 1, the
    /// sigmas of the size the geometry allows, and no step.
    #[test]
    fn straight_flights_recover_the_biases() {
        let (_, reg) = simulate(&BIASES, None, 2400.0, 7);
        check_against_truth(&reg, &BIASES, true);
        assert!(
            (0.8..1.2).contains(&reg.chi2_per_dof),
            "chi2 {}",
            reg.chi2_per_dof
        );
        for s in &reg.sensors {
            assert!(s.values.range_offset_sigma_m.unwrap() < 5.0, "{s:?}");
            assert!(s.values.time_offset_sigma_ms.unwrap() < 10.0, "{s:?}");
        }
        assert!(reg.steps.is_empty(), "{:?}", reg.steps);
    }

    /// A range-offset step of sensor B in the middle is found at the right
    /// time with its size; the other sensors' estimates stay right and B's
    /// value is the one after the step.
    #[test]
    fn range_offset_step_is_found() {
        let (_, reg) = simulate(&BIASES, Some((1500.0, 60.0)), 3000.0, 11);
        assert_eq!(reg.steps.len(), 1, "{:?}", reg.steps);
        let st = &reg.steps[0];
        assert_eq!(
            (st.sensor.as_str(), st.parameter.as_str()),
            ("B", "range_offset_m")
        );
        let t0 = 1_768_000_000_000_000_000i64;
        assert!(
            ((st.time_ns - t0) as f64 * 1e-9 - 1500.0).abs() <= 60.0,
            "{st:?}"
        );
        assert!((st.change - 60.0).abs() <= 4.0 * st.change_sigma, "{st:?}");
        let mut after = BIASES;
        after[1][0] += 60.0;
        check_against_truth(&reg, &after, false);
    }

    /// The height field's consider covariance widens the standard errors
    /// (most those of the range offset, where a height error leaks in) and
    /// changes no estimate.
    #[test]
    fn height_field_widens_the_sigmas_not_the_estimates() {
        // No height nuisance tied to the others': the field's sigma is
        // then the tie's too, and would move the estimates.
        let with = |sigma: f64| RegistrationConfig {
            height_field_sigma_m: Some(sigma),
            max_height_inflation: f64::INFINITY,
            ..RegistrationConfig::default()
        };
        let (_, a) = simulate_with(&BIASES, None, 1800.0, 5, 0.0, &with(0.0));
        let (_, b) = simulate_with(&BIASES, None, 1800.0, 5, 0.0, &with(30.0));
        assert_eq!(a.height_field_sigma_m, 0.0);
        assert_eq!(b.height_field_sigma_m, 30.0);
        let mut widest: f64 = 0.0;
        for (x, y) in a.sensors.iter().zip(&b.sensors) {
            let (u, v) = (&x.values, &y.values);
            assert_eq!(u.range_offset_m, v.range_offset_m);
            assert_eq!(u.azimuth_bias_deg, v.azimuth_bias_deg);
            assert_eq!(u.time_offset_ms, v.time_offset_ms);
            widest = widest.max(v.range_offset_sigma_m.unwrap() / u.range_offset_sigma_m.unwrap());
            for (p, q) in [
                (u.range_offset_sigma_m, v.range_offset_sigma_m),
                (u.range_gain_sigma_ppm, v.range_gain_sigma_ppm),
                (u.azimuth_bias_sigma_deg, v.azimuth_bias_sigma_deg),
                (u.time_offset_sigma_ms, v.time_offset_sigma_ms),
            ] {
                assert!(q.unwrap() >= p.unwrap(), "{}: {q:?} below {p:?}", x.id);
            }
        }
        assert!(widest > 1.02, "largest offset sigma ratio {widest}");
    }

    /// A regional Mode C error field of +-40 m about the sensors' mean: its
    /// spread is estimated from the sensors' height nuisances and every
    /// estimate stays within 4 of its standard errors.
    #[test]
    fn a_regional_height_field_is_carried_in_the_sigmas() {
        let cfg = RegistrationConfig::default();
        let (_, reg) = simulate_with(&BIASES, None, 2400.0, 9, 40.0, &cfg);
        assert!(
            reg.height_field_sigma_m > 0.0,
            "{}",
            reg.height_field_sigma_m
        );
        check_against_truth(&reg, &BIASES, false);
    }

    /// The same input gives the same bytes.
    #[test]
    fn deterministic() {
        let (_, a) = simulate(&BIASES, None, 900.0, 3);
        let (_, b) = simulate(&BIASES, None, 900.0, 3);
        assert_eq!(
            serde_json::to_string(&a).unwrap(),
            serde_json::to_string(&b).unwrap()
        );
    }
}
