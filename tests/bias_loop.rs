//! The whole bias loop without the tracker: a flat-plane world with known
//! straight-flying targets, four radars with injected biases of every kind
//! (CONTRACT section 2 signs), and a stand-in "tracker" whose predicted
//! position is the truth plus the mean of all sensors' corrected
//! systematic deviations plus a little random error (a fused track). The
//! estimates must converge to the injected biases, and a step in the middle
//! must be followed within the settling time without overshoot.

use radalign::bias::{BiasConfig, BiasControl, BiasResult};
use radalign::model::{BiasFeedback, Observation, PlotCorrection, Sensor, SensorKind};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

#[derive(Clone, Copy)]
struct Bias {
    dr: f64,
    gain_ppm: f64,
    az_deg: f64,
    time_ms: f64,
}

struct Radar {
    site: [f64; 2],
    period_s: f64,
    bias: Bias,
    /// (time s, new bias) applied from that time on.
    step: Option<(f64, Bias)>,
}

impl Radar {
    fn bias_at(&self, t: f64) -> Bias {
        match self.step {
            Some((ts, b)) if t >= ts => b,
            _ => self.bias,
        }
    }
}

const SIGMA_R: f64 = 50.0;
const SIGMA_AZ_DEG: f64 = 0.06;
const TRACK_SIGMA: f64 = 15.0;
const MAX_RANGE: f64 = 250_000.0;

struct Target {
    p0: [f64; 2],
    v: [f64; 2],
    t0: f64,
    t1: f64,
    id: u64,
}

impl Target {
    fn pos(&self, t: f64) -> [f64; 2] {
        [
            self.p0[0] + self.v[0] * (t - self.t0),
            self.p0[1] + self.v[1] * (t - self.t0),
        ]
    }
}

fn polar(site: [f64; 2], p: [f64; 2]) -> (f64, f64) {
    let (e, n) = (p[0] - site[0], p[1] - site[1]);
    (
        (e * e + n * n).sqrt(),
        e.atan2(n).rem_euclid(std::f64::consts::TAU),
    )
}

fn from_polar(site: [f64; 2], r: f64, a: f64) -> [f64; 2] {
    [site[0] + r * a.sin(), site[1] + r * a.cos()]
}

fn sensors(radars: &[Radar]) -> Vec<Sensor> {
    radars
        .iter()
        .enumerate()
        .map(|(i, r)| Sensor {
            id: format!("R{}", i + 1),
            name: None,
            lat_deg: 50.0,
            lon_deg: 8.0,
            alt_m: 100.0,
            kind: SensorKind::Mssr,
            sigma_range_m: SIGMA_R,
            sigma_azimuth_deg: SIGMA_AZ_DEG,
            scan_period_s: r.period_s,
            max_range_m: Some(MAX_RANGE),
            dimension: 2,
            time_reference: false,
        })
        .collect()
}

/// Noise-free corrected plot position sensor `k` would report for the
/// target at corrected time `tc` under correction `c`.
fn systematic_plot(radar: &Radar, c: &PlotCorrection, tgt: &Target, tc: f64) -> [f64; 2] {
    let b = radar.bias_at(tc);
    let t_true = tc + c.time_offset_ns as f64 * 1e-9 - b.time_ms * 1e-3;
    let (r, a) = polar(radar.site, tgt.pos(t_true));
    let r_rep = (1.0 + b.gain_ppm * 1e-6) * r + b.dr;
    let a_rep = a + b.az_deg.to_radians();
    from_polar(radar.site, c.range(r_rep), c.azimuth(a_rep))
}

/// Straight-flying targets: per region (x range, y range, number alive at
/// any time), each living 1200 s, respawned at a random place and heading.
fn targets(regions: &[([f64; 2], [f64; 2], usize)], duration_s: f64, seed: u64) -> Vec<Target> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut targets = Vec::new();
    let life = 1200.0;
    let mut id = 0;
    for &(xr, yr, n_live) in regions {
        for k in 0..n_live {
            let mut t0 = -(k as f64) * life / n_live as f64;
            while t0 < duration_s {
                let p0 = [
                    rng.random_range(xr[0]..xr[1]),
                    rng.random_range(yr[0]..yr[1]),
                ];
                let hdg: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let speed = rng.random_range(150.0..250.0);
                id += 1;
                targets.push(Target {
                    p0,
                    v: [speed * hdg.sin(), speed * hdg.cos()],
                    t0,
                    t1: t0 + life,
                    id,
                });
                t0 += life;
            }
        }
    }
    targets
}

struct World {
    radars: Vec<Radar>,
    targets: Vec<Target>,
    duration_s: f64,
}

fn world(steps: bool, seed: u64) -> World {
    let b = |dr, gain_ppm, az_deg, time_ms| Bias {
        dr,
        gain_ppm,
        az_deg,
        time_ms,
    };
    let mut radars = vec![
        Radar {
            site: [0.0, 0.0],
            period_s: 5.0,
            bias: b(120.0, 80.0, 0.08, 150.0),
            step: None,
        },
        Radar {
            site: [160_000.0, 10_000.0],
            period_s: 6.0,
            bias: b(-60.0, -40.0, -0.05, -300.0),
            step: None,
        },
        Radar {
            site: [10_000.0, 150_000.0],
            period_s: 4.0,
            bias: b(200.0, 150.0, 0.12, 50.0),
            step: None,
        },
        Radar {
            site: [150_000.0, 160_000.0],
            period_s: 8.0,
            bias: b(-100.0, 0.0, -0.1, 100.0),
            step: None,
        },
    ];
    let duration_s = if steps { 4800.0 } else { 3600.0 };
    if steps {
        radars[1].step = Some((2400.0, b(90.0, -40.0, -0.05, -300.0)));
    }
    let targets = targets(
        &[([-40_000.0, 200_000.0], [-40_000.0, 200_000.0], 50)],
        duration_s,
        seed,
    );
    World {
        radars,
        targets,
        duration_s,
    }
}

/// Runs the loop; returns the result and the control's snapshots.
fn run(w: &World, cfg: BiasConfig, feedback: bool, seed: u64) -> BiasResult {
    run_with(w, cfg, feedback, seed, None)
}

fn run_with(
    w: &World,
    cfg: BiasConfig,
    feedback: bool,
    seed: u64,
    reference: Option<&str>,
) -> BiasResult {
    let sensors = sensors(&w.radars);
    let mut ctl = BiasControl::new(&sensors, cfg, feedback, reference.map(str::to_string)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let nr = Normal::new(0.0, SIGMA_R).unwrap();
    let na = Normal::new(0.0, SIGMA_AZ_DEG.to_radians()).unwrap();
    let nt = Normal::new(0.0, TRACK_SIGMA).unwrap();
    // Scan events: (true detection time, radar, target), in time order.
    let mut events: Vec<(f64, usize, usize)> = Vec::new();
    for (ri, radar) in w.radars.iter().enumerate() {
        for (ti, tgt) in w.targets.iter().enumerate() {
            let mut k = (tgt.t0.max(0.0) / radar.period_s).floor();
            loop {
                let ts = k * radar.period_s;
                if ts > tgt.t1.min(w.duration_s) {
                    break;
                }
                // Detection when the beam passes the target's azimuth.
                let (_, a) = polar(radar.site, tgt.pos(ts));
                let t = ts + a / std::f64::consts::TAU * radar.period_s;
                if t >= tgt.t0.max(0.0) && t <= tgt.t1.min(w.duration_s) {
                    let (r, _) = polar(radar.site, tgt.pos(t));
                    if r < MAX_RANGE && r > 5_000.0 {
                        events.push((t, ri, ti));
                    }
                }
                k += 1.0;
            }
        }
    }
    events.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut next_tick = 0.0;
    for &(t, ri, ti) in &events {
        while next_tick <= t {
            ctl.tick((next_tick * 1e9) as i64);
            next_tick += 1.0;
        }
        let radar = &w.radars[ri];
        let tgt = &w.targets[ti];
        let b = radar.bias_at(t);
        let (r, a) = polar(radar.site, tgt.pos(t));
        let r_rep = (1.0 + b.gain_ppm * 1e-6) * r + b.dr + nr.sample(&mut rng);
        let a_rep =
            (a + b.az_deg.to_radians() + na.sample(&mut rng)).rem_euclid(std::f64::consts::TAU);
        let t_rep_ns = ((t + b.time_ms * 1e-3) * 1e9).round() as i64;
        let c = ctl.correction(ri as u16);
        let rc = c.range(r_rep);
        let ac = c.azimuth(a_rep);
        let tc = c.time(t_rep_ns) as f64 * 1e-9;
        let plot = from_polar(radar.site, rc, ac);
        // The fused track: truth plus the mean systematic deviation of the
        // sensors that see the target, plus random error.
        let truth = tgt.pos(tc);
        let mut err = [0.0, 0.0];
        let mut n = 0.0;
        for (k, rk) in w.radars.iter().enumerate() {
            let (rr, _) = polar(rk.site, truth);
            if rr < MAX_RANGE && rr > 5_000.0 {
                let ck = ctl.correction(k as u16);
                let sp = systematic_plot(rk, &ck, tgt, tc);
                err[0] += sp[0] - truth[0];
                err[1] += sp[1] - truth[1];
                n += 1.0;
            }
        }
        let pred = [
            truth[0] + err[0] / n + nt.sample(&mut rng),
            truth[1] + err[1] / n + nt.sample(&mut rng),
        ];
        let (pr, pa) = polar(radar.site, pred);
        // Plot covariance in the plane plus the track's.
        let (ur, uc) = ([ac.sin(), ac.cos()], [ac.cos(), -ac.sin()]);
        let sr2 = (SIGMA_R * c.noise_inflation).powi(2);
        let sc2 = (rc * SIGMA_AZ_DEG.to_radians() * c.noise_inflation).powi(2);
        let t2 = TRACK_SIGMA * TRACK_SIGMA;
        let cov = [
            sr2 * ur[0] * ur[0] + sc2 * uc[0] * uc[0] + t2,
            sr2 * ur[0] * ur[1] + sc2 * uc[0] * uc[1],
            sr2 * ur[0] * ur[1] + sc2 * uc[0] * uc[1],
            sr2 * ur[1] * ur[1] + sc2 * uc[1] * uc[1] + t2,
        ];
        ctl.observe(&Observation {
            track_id: tgt.id,
            sensor: ri as u16,
            time_ns: (tc * 1e9).round() as i64,
            plot_range_m: rc,
            plot_azimuth_rad: ac,
            predicted_range_m: pr,
            predicted_azimuth_rad: pa,
            dx: [pred[0] - plot[0], pred[1] - plot[1]],
            cov,
            track_xy: pred,
            velocity: tgt.v,
            dxy_dheight: [0.0, 0.0],
            dxy_height_sigma: [0.0; 2],
            maneuvering: false,
            group: false,
            confirmed: true,
            reported: Default::default(),
        });
    }
    ctl.tick((w.duration_s * 1e9) as i64);
    ctl.finish()
}

fn check_converged(res: &BiasResult, w: &World, t_end: f64, acceptance_factor: f64) {
    let mean_time: f64 = w
        .radars
        .iter()
        .map(|r| r.bias_at(t_end).time_ms)
        .sum::<f64>()
        / w.radars.len() as f64;
    for (i, radar) in w.radars.iter().enumerate() {
        let id = format!("R{}", i + 1);
        let s = res.sensor(&id).unwrap();
        let b = radar.bias_at(t_end);
        assert!(s.correctable, "{id} not correctable: {:?}", s.reason);
        let checks = [
            (
                "range offset",
                s.values.range_offset_m,
                s.values.range_offset_sigma_m,
                b.dr,
                10.0,
            ),
            (
                "gain",
                s.values.range_gain_ppm,
                s.values.range_gain_sigma_ppm,
                b.gain_ppm,
                50.0,
            ),
            (
                "azimuth",
                s.values.azimuth_bias_deg,
                s.values.azimuth_bias_sigma_deg,
                b.az_deg,
                0.01,
            ),
            (
                "time",
                s.values.time_offset_ms,
                s.values.time_offset_sigma_ms,
                b.time_ms - mean_time,
                20.0,
            ),
        ];
        for (what, est, sig, truth, acceptance) in checks {
            let (est, sig) = (est.unwrap(), sig.unwrap());
            let err = est - truth;
            eprintln!("{id} {what}: est {est:.4} truth {truth:.4} err {err:.4} sigma {sig:.4}");
            // Acceptance bound of the issue, and consistency with the
            // reported standard error (5 sigma, plus the acceptance
            // bound's tenth for the stand-in tracker's linearisation).
            let acceptance = acceptance * acceptance_factor;
            assert!(
                err.abs() <= acceptance,
                "{id} {what}: error {err} beyond {acceptance}"
            );
            assert!(
                acceptance_factor > 1.0 || err.abs() <= 5.0 * sig + 0.1 * acceptance,
                "{id} {what}: error {err} inconsistent with sigma {sig}"
            );
        }
    }
}

fn test_config() -> BiasConfig {
    let mut cfg = BiasConfig::default();
    cfg.memory.tau_s = 400.0;
    cfg
}

#[test]
fn loop_converges_to_injected_biases() {
    let w = world(false, 1);
    let res = run(&w, test_config(), true, 1);
    check_converged(&res, &w, w.duration_s, 1.0);
    assert_eq!(res.json.groups.len(), 1);
    assert!(!res.json.groups[0].loosely_coupled);
    // Residual cells after correction are small on average.
    let mean_abs: f64 = res
        .cells
        .iter()
        .map(|c| c.mean_range_residual_m.abs())
        .sum::<f64>()
        / res.cells.len() as f64;
    assert!(mean_abs < 30.0, "mean |range residual| {mean_abs}");
}

#[test]
fn open_loop_estimates_the_same_biases() {
    // --no-bias-control: no correction reaches the plots, the estimates are
    // still formed.
    let w = world(false, 2);
    let res = run(&w, test_config(), false, 2);
    // Open loop the tracks carry the mean bias of all sensors, which
    // varies along the track and leaks into the statistics (a bias the
    // standard errors do not cover): only twice the acceptance bound holds.
    check_converged(&res, &w, w.duration_s, 2.0);
}

#[test]
fn step_is_tracked_without_overshoot() {
    let w = world(true, 3);
    let mut cfg = BiasConfig::default();
    cfg.memory.tau_s = 200.0;
    let q = 0.05;
    let settle = cfg.settling_time_s(q);
    let res = run(&w, cfg, true, 3);
    let (t_step, new) = w.radars[1].step.unwrap();
    let old = w.radars[1].bias.dr;
    let step = new.dr - old;
    let hist: Vec<(f64, f64)> = res
        .history
        .iter()
        .filter(|h| h.sensor == 1)
        .filter_map(|h| Some((h.time_ns as f64 * 1e-9, h.values.range_offset_m?)))
        .collect();
    // Before the step: at the old value.
    let before = hist.iter().rev().find(|h| h.0 < t_step).unwrap().1;
    assert!((before - old).abs() < 10.0, "before step {before} vs {old}");
    // The estimator's own noise: the scatter of the estimate about the
    // truth over the settled half hour before the step.
    let settled: Vec<f64> = hist
        .iter()
        .filter(|h| h.0 >= t_step - 1200.0 && h.0 < t_step)
        .map(|h| h.1 - old)
        .collect();
    let rms = (settled.iter().map(|d| d * d).sum::<f64>() / settled.len() as f64).sqrt();
    eprintln!("steady-state rms {rms:.2} m, settling time {settle:.0} s");
    // Within the settling time: within q of the step (plus noise) and
    // staying there; never beyond the new value by more than noise.
    let noise = 4.0 * rms;
    for &(t, v) in hist.iter().filter(|h| h.0 >= t_step) {
        let overshoot = (v - new.dr) * step.signum();
        assert!(overshoot <= noise, "t {t}: {v} overshoots {}", new.dr);
        if t >= t_step + settle {
            assert!(
                (v - new.dr).abs() <= q * step.abs() + noise,
                "t {t}: {v} not settled to {} (settling {settle} s)",
                new.dr
            );
        }
    }
    // The response is monotone up to noise: no oscillation.
    let after: Vec<f64> = hist.iter().filter(|h| h.0 >= t_step).map(|h| h.1).collect();
    let mut peak = f64::NEG_INFINITY;
    for v in &after {
        let x = (v - old) * step.signum();
        assert!(x >= peak - noise, "response turned back: {x} after {peak}");
        peak = peak.max(x);
    }
    check_converged(&res, &w, w.duration_s, 1.0);
}

#[test]
#[ignore]
fn print_step_trace() {
    let w = world(true, 3);
    let mut cfg = BiasConfig::default();
    cfg.memory.tau_s = 200.0;
    let res = run(&w, cfg, true, 3);
    for h in res
        .history
        .iter()
        .filter(|h| h.sensor == 1 && h.time_ns % 60_000_000_000 < 10_000_000_000)
    {
        let o: Vec<String> = res
            .history
            .iter()
            .filter(|x| x.time_ns == h.time_ns)
            .map(|x| {
                format!(
                    "{:8.1} {:7.1} {:7.4} {:7.1}",
                    x.values.range_offset_m.unwrap_or(f64::NAN),
                    x.values.range_gain_ppm.unwrap_or(f64::NAN),
                    x.values.azimuth_bias_deg.unwrap_or(f64::NAN),
                    x.values.time_offset_ms.unwrap_or(f64::NAN)
                )
            })
            .collect();
        eprintln!("{:6.0} | {}", h.time_ns as f64 * 1e-9, o.join(" | "));
    }
}

#[test]
fn disconnected_groups_and_a_loosely_coupled_radar() {
    let b = |dr, gain_ppm, az_deg, time_ms| Bias {
        dr,
        gain_ppm,
        az_deg,
        time_ms,
    };
    let r = |x: f64, y: f64, period_s, bias| Radar {
        site: [x * 1e3, y * 1e3],
        period_s,
        bias,
        step: None,
    };
    // Group A (R1-R3) and group B (R4-R6) 1000 km apart; R7 west of A
    // sees A's traffic only where both coverages barely meet.
    let radars = vec![
        r(0.0, 0.0, 5.0, b(100.0, 50.0, 0.05, 100.0)),
        r(150.0, 0.0, 6.0, b(-50.0, 0.0, -0.05, -50.0)),
        r(0.0, 150.0, 4.0, b(0.0, -50.0, 0.1, -50.0)),
        r(1000.0, 0.0, 5.0, b(80.0, 20.0, 0.02, 200.0)),
        r(1150.0, 0.0, 6.0, b(-80.0, -20.0, -0.02, -100.0)),
        r(1000.0, 150.0, 4.0, b(40.0, 0.0, 0.08, -100.0)),
        r(-430.0, 75.0, 5.0, b(60.0, 0.0, 0.03, 0.0)),
    ];
    let duration_s = 2400.0;
    let targets = targets(
        &[
            ([-40e3, 190e3], [-40e3, 190e3], 40),
            ([960e3, 1190e3], [-40e3, 190e3], 40),
            ([-560e3, -300e3], [-50e3, 200e3], 15),
        ],
        duration_s,
        11,
    );
    let w = World {
        radars,
        targets,
        duration_s,
    };
    let res = run(&w, test_config(), true, 11);
    for g in &res.json.groups {
        eprintln!("{g:?}");
    }
    for p in &res.json.pairs {
        eprintln!("{p:?}");
    }
    for s in &res.json.sensors {
        eprintln!(
            "{} {:?} {:?} {:?} {:?} {:?}",
            s.id,
            s.values.range_offset_m,
            s.values.range_gain_ppm,
            s.values.azimuth_bias_deg,
            s.values.time_offset_ms,
            s.values.time_offset_sigma_ms
        );
    }
    let group_of = |id: &str| res.sensor(id).unwrap().group.clone();
    // The two clusters are separate groups.
    assert_eq!(group_of("R1"), group_of("R2"));
    assert_eq!(group_of("R1"), group_of("R3"));
    assert_eq!(group_of("R4"), group_of("R5"));
    assert_eq!(group_of("R4"), group_of("R6"));
    assert_ne!(group_of("R1"), group_of("R4"));
    assert!(!res.json.pairs.iter().any(|p| p.a == "R1" && p.b == "R4"));
    // R7 overlaps A a little: flagged, split off, no clock estimate.
    let r7 = res.sensor("R7").unwrap();
    let g7 = res
        .json
        .groups
        .iter()
        .find(|g| r7.group.as_deref() == Some(g.id.as_str()))
        .unwrap();
    assert!(g7.loosely_coupled, "{g7:?}");
    assert!(!g7.weak_links.is_empty());
    assert_eq!(r7.values.time_offset_ms, None);
    assert!(!r7.correctable);
    assert_eq!(r7.reason.as_deref(), Some("loosely coupled"));
    // Zero sum of the clock offsets within each solved group.
    for g in res.json.groups.iter().filter(|g| g.sensors.len() > 1) {
        let sum: f64 = g
            .sensors
            .iter()
            .map(|id| res.sensor(id).unwrap().values.time_offset_ms.unwrap())
            .sum();
        assert!(sum.abs() < 1e-6, "{} sums to {sum}", g.id);
    }
}

#[test]
fn run_files_are_written_and_deterministic() {
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
    let mut w = world(false, 5);
    w.duration_s = 900.0;
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = Vec::new();
    for k in 0..2 {
        let res = run(&w, test_config(), true, 5);
        let d = dir.path().join(format!("run{k}"));
        std::fs::create_dir_all(&d).unwrap();
        res.write_run_files(&d).unwrap();
        let json = std::fs::read(d.join("bias.json")).unwrap();
        let parsed: radalign::bias::BiasJson = serde_json::from_slice(&json).unwrap();
        assert_eq!(parsed, res.json);
        assert_eq!(parsed.format, "radalign.bias/1");
        let v: serde_json::Value = serde_json::from_slice(&json).unwrap();
        for key in [
            "id",
            "range_offset_m",
            "range_offset_sigma_m",
            "range_gain_ppm",
            "range_gain_sigma_ppm",
            "azimuth_bias_deg",
            "azimuth_bias_sigma_deg",
            "time_offset_ms",
            "time_offset_sigma_ms",
            "group",
            "correctable",
            "samples",
            "weight",
            "reason",
        ] {
            assert!(v["sensors"][0].get(key).is_some(), "missing {key}");
        }
        let read = |name: &str| {
            let f = std::fs::File::open(d.join(name)).unwrap();
            let r = ParquetRecordBatchReaderBuilder::try_new(f)
                .unwrap()
                .build()
                .unwrap();
            let batches: Vec<_> = r.map(|b| b.unwrap()).collect();
            let rows: usize = batches.iter().map(|b| b.num_rows()).sum();
            (batches[0].schema(), rows)
        };
        let (hs, hrows) = read("bias_history.parquet");
        assert_eq!(hrows, res.history.len());
        let names: Vec<&str> = hs.fields().iter().map(|f| f.name().as_str()).collect();
        assert_eq!(
            names,
            [
                "time_ns",
                "sensor",
                "range_offset_m",
                "range_gain_ppm",
                "azimuth_bias_deg",
                "time_offset_ms",
                "range_offset_sigma_m",
                "range_gain_sigma_ppm",
                "azimuth_bias_sigma_deg",
                "time_offset_sigma_ms"
            ]
        );
        assert!(matches!(
            hs.field(0).data_type(),
            arrow_schema::DataType::Timestamp(arrow_schema::TimeUnit::Nanosecond, Some(z)) if &**z == "UTC"
        ));
        let (cs, crows) = read("residual_cells.parquet");
        assert_eq!(crows, res.cells.len());
        assert!(crows > 0);
        assert_eq!(cs.field(5).name(), "count");
        bytes.push((
            json,
            std::fs::read(d.join("bias_history.parquet")).unwrap(),
            std::fs::read(d.join("residual_cells.parquet")).unwrap(),
        ));
    }
    assert!(
        bytes[0] == bytes[1],
        "two identical runs gave different files"
    );
}

#[test]
fn time_reference_pins_one_clock() {
    let mut w = world(false, 7);
    w.duration_s = 1800.0;
    let res = run_with(&w, test_config(), true, 7, Some("R2"));
    assert_eq!(res.json.time_reference.as_deref(), Some("R2"));
    let r2 = res.sensor("R2").unwrap();
    assert_eq!(r2.values.time_offset_ms, Some(0.0));
    assert_eq!(r2.values.time_offset_sigma_ms, Some(0.0));
    let t2 = w.radars[1].bias.time_ms;
    for (i, radar) in w.radars.iter().enumerate() {
        let s = res.sensor(&format!("R{}", i + 1)).unwrap();
        let err = s.values.time_offset_ms.unwrap() - (radar.bias.time_ms - t2);
        let sig = s.values.time_offset_sigma_ms.unwrap();
        eprintln!("R{} time rel. R2: err {err:.2} ms sigma {sig:.2}", i + 1);
        assert!(err.abs() <= 20.0, "R{} error {err}", i + 1);
    }
    // An unknown reference is refused.
    let sensors = sensors(&w.radars);
    assert!(BiasControl::new(&sensors, test_config(), true, Some("R9".into())).is_err());
}
