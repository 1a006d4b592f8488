//! End-to-end physics of `radalign simulate`: plots regenerated from the
//! truth tracks (with an independent geodesy) reproduce the injected range
//! offset, range gain, azimuth bias and clock offset of every sensor, and
//! the bias steps; plots are stamped when the beam crosses the target;
//! coverage and detection probability are respected; PSR plots carry no
//! height or codes; Mode C is quantised barometric height; clutter is
//! Poisson and uniform in range.

mod sim_common;

use std::collections::BTreeMap;

use serde_json::Value;
use sim_common::*;

const SCENARIO: &str = r#"{
  "format": "radalign.scenario/1", "seed": 11, "start_time": "2026-03-01T10:00:00Z",
  "duration_s": 600,
  "sensors": [
    {"id": "M", "lat_deg": 50.0, "lon_deg": 8.5, "alt_m": 320, "kind": "mssr",
     "sigma_range_m": 40, "sigma_azimuth_deg": 0.06, "scan_period_s": 4.8, "max_range_m": 220000,
     "pd": 0.9, "range_offset_m": 120, "range_gain_ppm": 250, "azimuth_bias_deg": 0.12,
     "time_offset_ms": 150, "latency_ms": 250,
     "bias_steps": [{"at_s": 300, "range_offset_m": -60, "time_offset_ms": -90}]},
    {"id": "S", "lat_deg": 49.6, "lon_deg": 9.6, "alt_m": 480, "kind": "ssr",
     "sigma_range_m": 50, "sigma_azimuth_deg": 0.07, "scan_period_s": 8.0, "max_range_m": 200000,
     "pd": 0.8, "range_offset_m": 60, "range_gain_ppm": -300, "azimuth_bias_deg": -0.15,
     "time_offset_ms": -400, "latency_ms": 300, "messages": "plot"},
    {"id": "P", "lat_deg": 50.3, "lon_deg": 10.2, "alt_m": 150, "kind": "psr", "dimension": 3,
     "sigma_range_m": 70, "sigma_azimuth_deg": 0.1, "sigma_elevation_deg": 0.15,
     "scan_period_s": 6.0, "max_range_m": 150000, "pd": 0.85, "clutter_per_scan": 30,
     "range_offset_m": 200, "range_gain_ppm": 400, "azimuth_bias_deg": 0.2,
     "time_offset_ms": 300, "latency_ms": 400},
    {"id": "C", "lat_deg": 50.9, "lon_deg": 9.4, "alt_m": 210, "kind": "cmb",
     "sigma_range_m": 60, "sigma_azimuth_deg": 0.08, "scan_period_s": 4.0, "max_range_m": 180000,
     "min_elevation_deg": 0.0, "pd": 0.9, "pd_primary": 0.7, "clutter_per_scan": 20,
     "range_offset_m": -80, "range_gain_ppm": -150, "azimuth_bias_deg": -0.08,
     "time_offset_ms": -220, "latency_ms": 180, "messages": "plot"}
  ],
  "traffic": {"aircraft": 60, "altitude_m": [300, 12000], "no_transponder_fraction": 0.1,
              "area": {"center_lat_deg": 50.2, "center_lon_deg": 9.4, "width_km": 400, "height_km": 320}}
}"#;

struct SensorTruth {
    id: String,
    kind: String,
    site: Site,
    alt: f64,
    sigma_r: f64,
    sigma_a: f64,
    sigma_e: f64,
    period: f64,
    theta0: f64,
    re: f64,
    min_r: f64,
    max_r: f64,
    min_el: f64,
    pd: f64,
    pd_primary: f64,
    clutter_per_scan: f64,
    /// (at_s, offset m, gain ppm, azimuth deg, clock ms)
    schedule: Vec<(f64, f64, f64, f64, f64)>,
    counts: Value,
}

fn sensors_of(truth: &Value, scenario: &Value) -> Vec<SensorTruth> {
    truth["sensors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            let id = s["id"].as_str().unwrap().to_string();
            let spec = scenario["sensors"]
                .as_array()
                .unwrap()
                .iter()
                .find(|x| x["id"] == s["id"])
                .unwrap();
            let f = |v: &Value, k: &str| v[k].as_f64().unwrap();
            SensorTruth {
                kind: s["kind"].as_str().unwrap().to_string(),
                site: Site::new(f(s, "lat_deg"), f(s, "lon_deg"), f(s, "alt_m")),
                alt: f(s, "alt_m"),
                sigma_r: f(spec, "sigma_range_m"),
                sigma_a: f(spec, "sigma_azimuth_deg"),
                sigma_e: spec["sigma_elevation_deg"].as_f64().unwrap_or(0.2),
                period: f(s, "scan_period_s"),
                theta0: f(s, "antenna_azimuth_at_start_deg"),
                re: f(s, "coverage_earth_radius_m"),
                min_r: f(s, "min_range_m"),
                max_r: f(s, "max_range_m"),
                min_el: f(s, "min_elevation_deg"),
                pd: f(s, "pd"),
                pd_primary: f(s, "pd_primary"),
                clutter_per_scan: f(s, "clutter_per_scan"),
                schedule: s["bias_schedule"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|e| {
                        let b = &e[1];
                        (
                            e[0].as_f64().unwrap(),
                            f(b, "range_offset_m"),
                            f(b, "range_gain_ppm"),
                            f(b, "azimuth_bias_deg"),
                            f(b, "time_offset_ms"),
                        )
                    })
                    .collect(),
                counts: s["counts"].clone(),
                id,
            }
        })
        .collect()
}

impl SensorTruth {
    fn antenna_deg(&self, t_s: f64) -> f64 {
        (self.theta0 + 360.0 * t_s / self.period).rem_euclid(360.0)
    }
    /// True time (ns) and bias interval of a sensor-stamped time. Around a
    /// clock step two intervals can explain a stamp; the antenna azimuth at
    /// the implied true time, compared with the reported azimuth, decides.
    fn true_time(&self, start_ns: i64, stamped: i64, azimuth_deg: f64) -> (i64, usize) {
        let mut best: Option<(f64, i64, usize)> = None;
        for i in 0..self.schedule.len() {
            let off_ns = (self.schedule[i].4 * 1e3).round() as i64 * 1000;
            let t = stamped - off_ns;
            let ts = (t - start_ns) as f64 * 1e-9;
            let next = self
                .schedule
                .get(i + 1)
                .map(|e| e.0)
                .unwrap_or(f64::INFINITY);
            if ts >= self.schedule[i].0 && ts < next {
                let miss = wrap180(azimuth_deg - self.schedule[i].3 - self.antenna_deg(ts)).abs();
                if best.is_none_or(|b| miss < b.0) {
                    best = Some((miss, t, i));
                }
            }
        }
        let (_, t, i) = best.unwrap_or_else(|| {
            panic!(
                "sensor {}: no bias interval explains time {stamped}",
                self.id
            )
        });
        (t, i)
    }
    fn primary(&self) -> bool {
        self.kind == "psr" || self.kind == "cmb"
    }
    fn detect_prob(&self, transponder: bool) -> f64 {
        match self.kind.as_str() {
            "psr" => self.pd,
            "cmb" => {
                if transponder {
                    1.0 - (1.0 - self.pd) * (1.0 - self.pd_primary)
                } else {
                    self.pd_primary
                }
            }
            _ => self.pd,
        }
    }
}

struct Matched {
    target: u32,
    interval: usize,
    t_ns: i64,
    slant: f64,
    az: f64,
    el: f64,
    alt: f64,
    plot: PlotRec,
}

/// Least squares of y on [1, x]: (b0, b1, se0, se1, residual sd).
fn line_fit(x: &[f64], y: &[f64]) -> (f64, f64, f64, f64, f64) {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxx: f64 = x.iter().map(|v| (v - mx).powi(2)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let b1 = sxy / sxx;
    let b0 = my - b1 * mx;
    let rss: f64 = x
        .iter()
        .zip(y)
        .map(|(a, b)| (b - b0 - b1 * a).powi(2))
        .sum();
    let s2 = rss / (n - 2.0);
    let se1 = (s2 / sxx).sqrt();
    let se0 = (s2 * (1.0 / n + mx * mx / sxx)).sqrt();
    (b0, b1, se0, se1, s2.sqrt())
}

#[test]
fn plots_regenerated_from_truth_reproduce_the_physics() {
    let dir = tempfile::tempdir().unwrap();
    let out = simulate(SCENARIO, dir.path(), &[]);
    let truth = read_json(&out.join("truth.json"));
    let scenario: Value = serde_json::from_str(SCENARIO).unwrap();
    let sensors = sensors_of(&truth, &scenario);
    let by_id: BTreeMap<&str, &SensorTruth> = sensors.iter().map(|s| (s.id.as_str(), s)).collect();
    let start_ns = truth["start_time_ns"].as_i64().unwrap();
    let end_ns = truth["end_time_ns"].as_i64().unwrap();
    let tracks = read_truth_tracks(&out.join("truth_tracks.parquet"));
    let msgs = read_mcap(&out.join("recording.mcap"));
    let plots = plots_of(&msgs);
    assert!(plots.len() > 10_000, "only {} plots", plots.len());
    let by_mode_s: BTreeMap<u32, u32> = tracks
        .iter()
        .filter_map(|(id, t)| t[0].mode_s.map(|m| (m, *id)))
        .collect();
    assert!(!by_mode_s.is_empty());

    // Associate every plot with its target.
    let mut matched: BTreeMap<&str, Vec<Matched>> = BTreeMap::new();
    let mut unmatched: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for p in &plots {
        let s = by_id[p.sensor.as_str()];
        let (t_ns, iv) = s.true_time(start_ns, p.time_ns, p.azimuth_deg);
        assert!(
            t_ns >= start_ns && t_ns < end_ns,
            "plot outside the scenario"
        );
        let (_, off, gain, azb, _) = s.schedule[iv];
        let predict = |id: u32| -> Option<Matched> {
            let (pos, alt) = truth_at(&tracks[&id], t_ns)?;
            let (r, az, el) = s.site.polar(&pos);
            Some(Matched {
                target: id,
                interval: iv,
                t_ns,
                slant: r,
                az,
                el,
                alt,
                plot: p.clone(),
            })
        };
        let norm = |m: &Matched| {
            let dr = (p.range_m - (1.0 + gain * 1e-6) * m.slant - off) / s.sigma_r;
            let da = wrap180(p.azimuth_deg - m.az - azb) / s.sigma_a;
            (dr, da)
        };
        let found = if let Some(ms) = p.mode_s {
            let m = predict(by_mode_s[&ms]).expect("Mode S target alive at its plot");
            Some(m)
        } else {
            let candidates: Vec<u32> = tracks
                .iter()
                .filter(|(_, t)| p.mode3a.is_none() || t[0].mode3a == p.mode3a)
                .map(|(id, _)| *id)
                .collect();
            candidates
                .into_iter()
                .filter_map(predict)
                .map(|m| {
                    let (dr, da) = norm(&m);
                    (dr * dr + da * da, m)
                })
                .filter(|(d2, _)| p.mode3a.is_some() || *d2 < 25.0)
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .map(|x| x.1)
        };
        match found {
            Some(m) => {
                if p.mode3a.is_some() {
                    let (dr, da) = norm(&m);
                    assert!(
                        dr.abs() < 6.5 && da.abs() < 6.5,
                        "{}: coded plot {dr:.1} / {da:.1} sigma off its target",
                        s.id
                    );
                }
                matched.entry(s.id.as_str()).or_default().push(m);
            }
            None => {
                assert!(p.mode3a.is_none(), "coded plot without a target");
                assert!(
                    s.primary(),
                    "{}: unexplained plot on a secondary radar",
                    s.id
                );
                unmatched.entry(s.id.as_str()).or_default().push(p.range_m);
            }
        }
    }

    for s in &sensors {
        let ms = &matched[s.id.as_str()];
        // Content by kind.
        for m in ms {
            let p = &m.plot;
            let track0 = &tracks[&m.target][0];
            match s.kind.as_str() {
                "psr" => assert!(p.height_m.is_none() && p.mode3a.is_none() && p.mode_s.is_none()),
                "ssr" => assert!(p.mode_s.is_none() && p.mode3a.is_some() && p.height_m.is_some()),
                "mssr" => {
                    assert_eq!(p.mode_s, track0.mode_s);
                    assert!(p.mode3a.is_some() && p.height_m.is_some());
                }
                _ => {
                    if p.mode3a.is_none() {
                        assert!(p.height_m.is_none() && p.mode_s.is_none());
                    } else {
                        assert_eq!(p.mode_s, track0.mode_s);
                    }
                }
            }
            if let Some(h) = p.height_m {
                let steps = h / 30.48;
                assert!(
                    (steps - steps.round()).abs() < 1e-6,
                    "Mode C {h} not in 100 ft steps"
                );
                assert!(
                    (m.alt - h).abs() < 40.0 + 25.0 + 15.3,
                    "Mode C {h} vs true {}",
                    m.alt
                );
            }
            assert_eq!(p.elevation_deg.is_some(), s.id == "P");
            // Coverage: every plot's target was inside it.
            let (r_ok, hor_ok, el_ok) = covered(
                m.slant - 0.01,
                s.alt,
                m.alt,
                s.re,
                s.min_r - 0.01,
                s.max_r,
                s.min_el - 1e-4,
            );
            assert!(r_ok && hor_ok && el_ok, "{}: plot outside coverage", s.id);
            // Stamped when the beam crossed the target (true time).
            let beam = s.antenna_deg((m.t_ns - start_ns) as f64 * 1e-9);
            let miss = wrap180(m.az - beam);
            assert!(
                miss.abs() < 5e-4,
                "{}: beam {beam} target {} at its stamp",
                s.id,
                m.az
            );
        }
        let coded: Vec<&Matched> = ms.iter().filter(|m| m.plot.height_m.is_some()).collect();
        if !coded.is_empty() {
            let d: Vec<f64> = coded
                .iter()
                .map(|m| m.alt - m.plot.height_m.unwrap())
                .collect();
            let (mean, _) = mean_sd(&d);
            assert!(
                mean.abs() > 5.0,
                "Mode C equals the geometric height on average"
            );
        }

        // Biases per interval of the schedule.
        for (iv, &(_, off, gain, azb, clock)) in s.schedule.iter().enumerate() {
            let g: Vec<&Matched> = ms.iter().filter(|m| m.interval == iv).collect();
            assert!(g.len() > 300, "{} interval {iv}: {} plots", s.id, g.len());
            let n = g.len() as f64;
            let x: Vec<f64> = g.iter().map(|m| m.slant).collect();
            let y: Vec<f64> = g.iter().map(|m| m.plot.range_m - m.slant).collect();
            let (b0, b1, se0, se1, sd) = line_fit(&x, &y);
            let sigma_q = (s.sigma_r.powi(2) + 1.0 / 12.0).sqrt();
            assert!(
                (b0 - off).abs() < 4.0 * se0,
                "{} range offset {b0} +- {se0}, injected {off}",
                s.id
            );
            assert!(
                (b1 * 1e6 - gain).abs() < 4.0 * se1 * 1e6,
                "{} range gain {} +- {} ppm, injected {gain}",
                s.id,
                b1 * 1e6,
                se1 * 1e6
            );
            assert!(
                (sd / sigma_q - 1.0).abs() < 4.0 / (2.0 * n).sqrt() + 0.01,
                "{} range sd {sd}",
                s.id
            );
            let da: Vec<f64> = g
                .iter()
                .map(|m| wrap180(m.plot.azimuth_deg - m.az))
                .collect();
            let (ma, sa) = mean_sd(&da);
            assert!(
                (ma - azb).abs() < 4.0 * sa / n.sqrt(),
                "{} azimuth bias {ma} +- {}, injected {azb}",
                s.id,
                sa / n.sqrt()
            );
            let sigma_aq = (s.sigma_a.powi(2) + 1e-6 / 12.0).sqrt();
            assert!(
                (sa / sigma_aq - 1.0).abs() < 4.0 / (2.0 * n).sqrt() + 0.01,
                "{} az sd {sa}",
                s.id
            );
            // Clock: the reported azimuth says when the beam was there; the
            // stamp differs from that by the clock offset.
            let w = 360.0 / s.period;
            let dt: Vec<f64> = g
                .iter()
                .map(|m| {
                    let stamped = (m.plot.time_ns - start_ns) as f64 * 1e-9;
                    -wrap180(m.plot.azimuth_deg - azb - s.antenna_deg(stamped)) / w
                })
                .collect();
            let (mt, st) = mean_sd(&dt);
            assert!(
                (mt * 1e3 - clock).abs() < 4.0 * st * 1e3 / n.sqrt(),
                "{} clock {} +- {} ms, injected {clock}",
                s.id,
                mt * 1e3,
                st * 1e3 / n.sqrt()
            );
            if s.id == "P" {
                let de: Vec<f64> = g
                    .iter()
                    .map(|m| m.plot.elevation_deg.unwrap() - m.el)
                    .collect();
                let (me, se) = mean_sd(&de);
                assert!(me.abs() < 4.0 * se / n.sqrt(), "elevation mean error {me}");
                assert!(
                    (se / s.sigma_e - 1.0).abs() < 4.0 / (2.0 * n).sqrt() + 0.02,
                    "elevation sd {se}"
                );
            }
        }

        // Opportunities, recomputed from the truth: every beam crossing of a
        // detectable target inside the coverage.
        let mut opportunities = 0u64;
        let mut expected = 0.0;
        let mut variance = 0.0;
        for track in tracks.values() {
            let transponder = track[0].mode3a.is_some();
            if !s.primary() && !transponder {
                continue;
            }
            for w in track.windows(2) {
                let (t0, t1) = (w[0].time_ns, w[1].time_ns);
                if t0 >= end_ns {
                    break;
                }
                let delta = |t: i64| {
                    let (p, _) = truth_at(track, t).unwrap();
                    let (_, az, _) = s.site.polar(&p);
                    wrap180(az - s.antenna_deg((t - start_ns) as f64 * 1e-9))
                };
                let (d0, d1) = (delta(t0), delta(t1));
                if !(d0 > 0.0 && d1 <= 0.0 && d0 - d1 < 180.0) {
                    continue;
                }
                let (mut lo, mut hi) = (t0, t1);
                while hi - lo > 100 {
                    let mid = lo + (hi - lo) / 2;
                    if delta(mid) > 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                let (p, alt) = truth_at(track, hi).unwrap();
                let (r, _, _) = s.site.polar(&p);
                let (a, b, c) = covered(r, s.alt, alt, s.re, s.min_r, s.max_r, s.min_el);
                if a && b && c {
                    opportunities += 1;
                    let pd = s.detect_prob(transponder);
                    expected += pd;
                    variance += pd * (1.0 - pd);
                }
            }
        }
        assert_eq!(
            s.counts["unconverged"], 0,
            "{}: crossing times that did not converge",
            s.id
        );
        let sim_opp = s.counts["opportunities"].as_u64().unwrap();
        assert!(
            (opportunities as f64 - sim_opp as f64).abs() <= 2.0 + 0.002 * sim_opp as f64,
            "{}: {opportunities} opportunities from the truth, simulator counted {sim_opp}",
            s.id
        );
        let detections = ms.len() as f64;
        assert!(
            (detections - expected).abs() < 4.0 * variance.sqrt() + 2.0,
            "{}: {detections} detections, expected {expected:.0} +- {:.0}",
            s.id,
            variance.sqrt()
        );

        // Clutter: Poisson per scan, uniform in range, no height or codes.
        let clutter = unmatched.get(s.id.as_str()).cloned().unwrap_or_default();
        let sim_clutter = s.counts["clutter"].as_u64().unwrap() as f64;
        if s.primary() {
            let scans = (end_ns - start_ns) as f64 * 1e-9 / s.period;
            let lambda = s.clutter_per_scan * scans;
            assert!(
                (sim_clutter - lambda).abs() < 4.0 * lambda.sqrt(),
                "{}: clutter {sim_clutter}",
                s.id
            );
            assert!(
                (clutter.len() as f64 - sim_clutter).abs() <= 3.0 + 0.01 * sim_clutter,
                "{}: {} unexplained primary plots, {sim_clutter} clutter",
                s.id,
                clutter.len()
            );
            let (mr, _) = mean_sd(&clutter);
            let sd_u = (s.max_r - s.min_r) / 12f64.sqrt();
            assert!(
                (mr - 0.5 * (s.max_r + s.min_r)).abs()
                    < 4.0 * sd_u / (clutter.len() as f64).sqrt() + 50.0,
                "{}: clutter mean range {mr}",
                s.id
            );
        } else {
            assert_eq!(sim_clutter, 0.0);
        }
    }
}
