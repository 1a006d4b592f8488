//! One simulated radar: a clockwise rotating antenna that stamps each plot
//! at the instant its beam crosses the target, coverage (instrumented range,
//! 4/3-Earth radio horizon, minimum elevation), detection probability,
//! systematic biases (CONTRACT.md section 2), noise, clutter, sector batches
//! and reception latency. Owns the sensor's random stream; must not move
//! aircraft or write files (it returns encoded messages).

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Poisson, StandardNormal};
use serde::Serialize;

use super::scenario::{Baro, BiasStep, MessageMode, ResolutionCell, SensorSpec};
use super::traffic::{mode_c_height_m, radii_of_curvature, Aircraft};
use crate::geo::{self, EnuFrame, Geodetic};
use crate::model::{format_mode3a, format_mode_s, PlotBatchMsg, PlotMsg, Sensor, SensorKind};
use crate::util::Fnv64;

use std::f64::consts::{PI, TAU};

/// Seconds around a step boundary inside which a crossing is searched from
/// both sides (and deduplicated), so none is lost to rounding.
const MARGIN_S: f64 = 0.02;
/// Standard refraction: radio rays bend as if the Earth were 4/3 larger.
pub const REFRACTION_K: f64 = 4.0 / 3.0;

/// A sensor's systematic errors in force over an interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BiasState {
    pub range_offset_m: f64,
    pub range_gain_ppm: f64,
    pub azimuth_bias_deg: f64,
    pub time_offset_ms: f64,
}

/// The bias in force from each moment on (the first entry at 0).
pub fn bias_schedule(spec: &SensorSpec) -> Vec<(f64, BiasState)> {
    let mut cur = BiasState {
        range_offset_m: spec.range_offset_m,
        range_gain_ppm: spec.range_gain_ppm,
        azimuth_bias_deg: spec.azimuth_bias_deg,
        time_offset_ms: spec.time_offset_ms,
    };
    let mut out = vec![(0.0, cur)];
    for BiasStep {
        at_s,
        range_offset_m,
        range_gain_ppm,
        azimuth_bias_deg,
        time_offset_ms,
    } in &spec.bias_steps
    {
        cur.range_offset_m = range_offset_m.unwrap_or(cur.range_offset_m);
        cur.range_gain_ppm = range_gain_ppm.unwrap_or(cur.range_gain_ppm);
        cur.azimuth_bias_deg = azimuth_bias_deg.unwrap_or(cur.azimuth_bias_deg);
        cur.time_offset_ms = time_offset_ms.unwrap_or(cur.time_offset_ms);
        out.push((*at_s, cur));
    }
    out
}

/// Gaussian mean radius of curvature, the sphere the coverage model uses.
pub fn gaussian_radius(lat_deg: f64) -> f64 {
    let (m, n) = radii_of_curvature(lat_deg);
    (m * n).sqrt()
}

/// Coverage on a sphere of radius `r_earth` (at the site's latitude):
/// slant range within [min, max], the straight ray over the 4/3 Earth clear
/// of the surface, and its elevation at the antenna at least `min_el_deg`.
/// Heights are above the ellipsoid.
pub fn in_coverage(
    slant_m: f64,
    sensor_alt_m: f64,
    target_alt_m: f64,
    r_earth: f64,
    min_range_m: f64,
    max_range_m: f64,
    min_el_deg: f64,
) -> bool {
    if !(min_range_m..=max_range_m).contains(&slant_m) {
        return false;
    }
    let (hs, ht) = (sensor_alt_m, target_alt_m);
    // Central angle from the geometric slant on the true sphere (haversine
    // form, stable at short range).
    let q = (slant_m * slant_m - (ht - hs) * (ht - hs)) / (4.0 * (r_earth + hs) * (r_earth + ht));
    let phi = 2.0 * q.clamp(0.0, 1.0).sqrt().asin();
    let kr = REFRACTION_K * r_earth;
    let phi_k = phi * r_earth / kr;
    let horizon = (kr / (kr + hs.max(0.0))).acos() + (kr / (kr + ht.max(0.0))).acos();
    if phi_k > horizon {
        return false;
    }
    let s2 = (phi_k / 2.0).sin();
    let slant_k2 = (ht - hs) * (ht - hs) + 4.0 * (kr + hs) * (kr + ht) * s2 * s2;
    let slant_k = slant_k2.sqrt();
    let sin_el =
        ((kr + ht) * (kr + ht) - (kr + hs) * (kr + hs) - slant_k2) / (2.0 * (kr + hs) * slant_k);
    sin_el.clamp(-1.0, 1.0).asin() >= min_el_deg.to_radians()
}

fn wrap_pi(x: f64) -> f64 {
    let y = (x + PI).rem_euclid(TAU) - PI;
    if y < -PI {
        y + TAU
    } else {
        y
    }
}

/// Rounds to a resolution; for resolutions 1/n the division by n gives the
/// shortest decimal form on output.
fn quantise(x: f64, res: f64) -> f64 {
    if res <= 0.0 {
        return x;
    }
    let inv = 1.0 / res;
    let n = (x / res).round();
    if (inv - inv.round()).abs() < 1e-9 && inv.round() >= 1.0 {
        n / inv.round()
    } else {
        n * res
    }
}

fn wrap_deg(x: f64, res: f64) -> f64 {
    let a = quantise(x.rem_euclid(360.0), res);
    if a >= 360.0 {
        a - 360.0
    } else {
        a
    }
}

/// Merges primary-only target plots that share a resolution cell (within
/// `cell` in range and azimuth) into one at their centroid, stamped at the
/// first crossing: the antenna sees one echo. `plots` is sorted by time;
/// secondary replies carry their own codes and stay resolved. A pair split
/// by a sector boundary stays two plots. Returns the number merged away.
fn merge_unresolved(
    plots: &mut Vec<Pending>,
    cell: &ResolutionCell,
    omega: f64,
    s: &SensorSpec,
) -> u64 {
    let primary_only =
        |p: &Pending| p.msg.mode3a.is_none() && p.msg.mode_s.is_none() && p.msg.height_m.is_none();
    // The beam sweeps the cell's width in this time.
    let window_s = cell.azimuth_deg.to_radians() / omega + 1e-3;
    let mut gone = vec![false; plots.len()];
    let mut merged = 0u64;
    for i in 0..plots.len() {
        if gone[i] || !primary_only(&plots[i]) {
            continue;
        }
        let mut members = 1.0;
        let (mut sum_r, mut sum_daz, mut sum_el) = (plots[i].msg.range_m, 0.0, 0.0);
        let az0 = plots[i].msg.azimuth_deg;
        let el0 = plots[i].msg.elevation_deg;
        for j in i + 1..plots.len() {
            if plots[j].t - plots[i].t > window_s {
                break;
            }
            let (a, b) = (&plots[i].msg, &plots[j].msg);
            let daz = (b.azimuth_deg - az0 + 540.0).rem_euclid(360.0) - 180.0;
            if gone[j]
                || !primary_only(&plots[j])
                || (b.range_m - a.range_m).abs() >= cell.range_m
                || daz.abs() >= cell.azimuth_deg
            {
                continue;
            }
            gone[j] = true;
            merged += 1;
            members += 1.0;
            sum_r += b.range_m;
            sum_daz += daz;
            if let (Some(e0), Some(e)) = (el0, b.elevation_deg) {
                sum_el += e - e0;
            }
        }
        if members > 1.0 {
            let m = &mut plots[i].msg;
            m.range_m =
                quantise(sum_r / members, s.range_resolution_m).max(s.range_resolution_m.max(0.1));
            m.azimuth_deg = wrap_deg(az0 + sum_daz / members, s.azimuth_resolution_deg);
            m.elevation_deg = el0.map(|e0| quantise(e0 + sum_el / members, 0.001));
        }
    }
    let mut keep = gone.iter().map(|g| !g);
    plots.retain(|_| keep.next().unwrap_or(true));
    merged
}

/// Per-sensor tallies, for truth.json and the tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Counts {
    /// Beam crossings of a detectable target in coverage.
    pub opportunities: u64,
    /// Target plots (any channel).
    pub plots: u64,
    /// Of those, primary-only plots of a `cmb` sensor.
    pub primary_only: u64,
    pub clutter: u64,
    pub messages: u64,
    /// Beam crossings whose time did not converge (none expected; a
    /// target circling the antenna at the beam's speed would).
    pub unconverged: u64,
    /// Primary-only target plots merged into another's (same resolution
    /// cell): not in `plots`.
    #[serde(skip_serializing_if = "is_zero")]
    pub unresolved: u64,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// An encoded message waiting for its reception time.
#[derive(Debug, Clone)]
pub struct OutMsg {
    pub rec_ns: i64,
    pub sensor: u16,
    pub seq: u64,
    pub log_ns: i64,
    pub data: Vec<u8>,
}

struct Pending {
    t: f64,
    key: u64,
    msg: PlotMsg,
}

/// Scenario-wide facts a radar needs for one step.
pub struct StepCtx<'a> {
    pub start_ns: i64,
    pub baro: &'a Baro,
    pub aircraft: &'a [Aircraft],
    /// Scenario second the aircraft states are at.
    pub k: u32,
    /// End of this step (k + 1, or the scenario end).
    pub t_hi: f64,
    /// Aircraft born at `k` have no past: no crossing before `k`.
    pub born_at_k_from_id: u32,
}

pub struct RadarSim {
    pub spec: SensorSpec,
    pub idx: u16,
    frame: EnuFrame,
    site_ecef: Vector3<f64>,
    rng: ChaCha8Rng,
    omega: f64,
    /// Antenna azimuth at t = 0 (rad, [0, 2 pi)).
    pub theta0: f64,
    sector_w: f64,
    next_sector: i64,
    pub biases: Vec<(f64, BiasState)>,
    r_earth: f64,
    pending: Vec<Pending>,
    recent: Vec<(u32, f64)>,
    last_rec_ns: i64,
    seq: u64,
    pub counts: Counts,
}

/// The seeded random stream of a sensor: from its id, so it does not
/// depend on the order of sensors in the file.
pub fn sensor_rng(seed: u64, id: &str) -> ChaCha8Rng {
    let mut h = Fnv64::new();
    h.write(b"sensor\0");
    h.write(id.as_bytes());
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(h.finish() & !(1u64 << 63));
    r
}

impl RadarSim {
    pub fn new(spec: &SensorSpec, idx: u16, seed: u64) -> RadarSim {
        let site = Geodetic {
            lat_deg: spec.lat_deg,
            lon_deg: spec.lon_deg,
            alt_m: spec.alt_m,
        };
        let frame = EnuFrame::new(site);
        let mut rng = sensor_rng(seed, &spec.id);
        let drawn = rng.random::<f64>() * TAU;
        let theta0 = spec
            .antenna_start_azimuth_deg
            .map(|d| d.to_radians().rem_euclid(TAU))
            .unwrap_or(drawn);
        let sectors = if spec.messages == MessageMode::Batch {
            spec.sectors
        } else {
            // Plot mode still walks the scan in sectors to release plots in
            // time order; their size does not show in the output.
            32
        };
        let sector_w = TAU / f64::from(sectors);
        RadarSim {
            spec: spec.clone(),
            idx,
            site_ecef: frame.origin_ecef,
            frame,
            rng,
            omega: TAU / spec.scan_period_s,
            theta0,
            sector_w,
            next_sector: (theta0 / sector_w).floor() as i64 + 1,
            biases: bias_schedule(spec),
            r_earth: gaussian_radius(spec.lat_deg),
            pending: Vec::new(),
            recent: Vec::new(),
            last_rec_ns: i64::MIN,
            seq: 0,
            counts: Counts::default(),
        }
    }

    /// The `radalign.Sensor` description.
    pub fn sensor_msg(&self) -> Sensor {
        let s = &self.spec;
        Sensor {
            id: s.id.clone(),
            name: s.name.clone(),
            lat_deg: s.lat_deg,
            lon_deg: s.lon_deg,
            alt_m: s.alt_m,
            kind: s.kind,
            sigma_range_m: s.sigma_range_m,
            sigma_azimuth_deg: s.sigma_azimuth_deg,
            scan_period_s: s.scan_period_s,
            max_range_m: Some(s.max_range_m),
            dimension: s.dimension,
            time_reference: s.time_reference,
        }
    }

    fn bias_at(&self, t: f64) -> BiasState {
        let i = self.biases.partition_point(|(at, _)| *at <= t);
        self.biases[i.saturating_sub(1)].1
    }

    /// Unwrapped antenna azimuth at scenario time `t`.
    fn antenna(&self, t: f64) -> f64 {
        self.theta0 + self.omega * t
    }

    fn sector_end(&self, n: i64) -> f64 {
        (n as f64 * self.sector_w - self.theta0) / self.omega
    }

    fn sensor_time_ns(&self, start_ns: i64, t: f64) -> i64 {
        let off_us = (self.bias_at(t).time_offset_ms * 1e3).round() as i64;
        let true_us = (t * 1e6).round() as i64;
        start_ns + (true_us + off_us) * 1000
    }

    /// The earliest true time a message not yet produced can be sent at,
    /// plus the latency: no future message is received before this.
    pub fn earliest_future_reception_s(&self, t_hi: f64) -> f64 {
        let open_start = self.sector_end(self.next_sector - 1).max(0.0);
        open_start.min(t_hi - MARGIN_S) + self.spec.latency_ms * 1e-3
    }

    /// Target plots from beam crossings in [k, t_hi), then every sector
    /// that ended by t_hi. Returns the encoded messages.
    pub fn step(&mut self, ctx: &StepCtx) -> Vec<OutMsg> {
        let k = f64::from(ctx.k);
        let reach = self.spec.max_range_m + 400.0;
        let reach2 = reach * reach;
        let mut recent = Vec::new();
        for a in ctx.aircraft {
            let d = a.ecef - self.site_ecef;
            if d.norm_squared() > reach2 {
                continue;
            }
            let e = self.frame.rot * d;
            let ev = self.frame.rot * a.vel_ecef;
            let rh2 = e.x * e.x + e.y * e.y;
            if rh2 < 1.0 {
                continue;
            }
            let az = e.x.atan2(e.y);
            let az_rate = (e.y * ev.x - e.x * ev.y) / rh2;
            let w_rel = (self.omega - az_rate).max(0.2 * self.omega);
            let lead = (az - self.antenna(k)).rem_euclid(TAU);
            let earliest = if a.id >= ctx.born_at_k_from_id {
                k
            } else {
                k - MARGIN_S
            };
            let mut accepted: Vec<f64> = Vec::new();
            let mut t1 = k + (lead - TAU) / w_rel;
            while t1 < ctx.t_hi + MARGIN_S {
                if t1 >= k - MARGIN_S {
                    let Some((t, st, e)) = self.refine(a, k, t1, w_rel) else {
                        self.counts.unconverged += 1;
                        t1 += TAU / w_rel;
                        continue;
                    };
                    let dup = |tr: f64| (tr - t).abs() < 0.5 * self.spec.scan_period_s;
                    let seen = accepted.iter().any(|&x| dup(x))
                        || self.recent.iter().any(|&(id, x)| id == a.id && dup(x));
                    if t >= earliest && t < ctx.t_hi && !seen {
                        accepted.push(t);
                        if t >= ctx.t_hi - MARGIN_S {
                            recent.push((a.id, t));
                        }
                        self.crossing(ctx, a, t, &st.pos, &e);
                    }
                }
                t1 += TAU / w_rel;
            }
        }
        self.recent = recent;
        self.pending
            .sort_by(|x, y| x.t.total_cmp(&y.t).then(x.key.cmp(&y.key)));
        let mut out = Vec::new();
        while self.sector_end(self.next_sector) <= ctx.t_hi {
            let n = self.next_sector;
            self.close_sector(ctx.start_ns, n, self.sector_end(n), &mut out);
            self.next_sector += 1;
        }
        out
    }

    /// The last, partial sector at the scenario end.
    pub fn finish(&mut self, start_ns: i64, end_s: f64) -> Vec<OutMsg> {
        let mut out = Vec::new();
        let n = self.next_sector;
        self.close_sector(start_ns, n, end_s, &mut out);
        self.next_sector += 1;
        out
    }

    /// Solves azimuth(beam) = azimuth(target) from a linear first guess:
    /// a Newton step with the predicted closing rate, then secant steps.
    /// None if it does not converge (counted, never silently dropped).
    fn refine(
        &self,
        a: &Aircraft,
        k: f64,
        t: f64,
        w_rel: f64,
    ) -> Option<(f64, super::traffic::State, Vector3<f64>)> {
        // Converged when the beam is within 2 us of the target: below the
        // stamp's 1 us resolution plus a little.
        const TOL_S: f64 = 2e-6;
        let eval = |t: f64| {
            let st = a.at(t - k);
            let p = geo::ecef_from_geodetic(&st.pos);
            let e = self.frame.rot * (p - self.site_ecef);
            // Beam minus target azimuth: grows at the closing rate.
            let g = wrap_pi(self.antenna(t) - e.x.atan2(e.y));
            (g, st, e)
        };
        let (mut ta, (mut ga, st, e)) = (t, eval(t));
        if ga.abs() < TOL_S * w_rel {
            return Some((ta, st, e));
        }
        let mut rate = w_rel;
        for _ in 0..8 {
            let tb = ta - ga / rate;
            let (gb, st, e) = eval(tb);
            if gb.abs() < TOL_S * w_rel {
                return Some((tb, st, e));
            }
            let secant = (gb - ga) / (tb - ta);
            rate = if secant.is_finite() && secant > 0.05 * self.omega {
                secant
            } else {
                w_rel
            };
            (ta, ga) = (tb, gb);
        }
        None
    }

    fn crossing(&mut self, ctx: &StepCtx, a: &Aircraft, t: f64, pos: &Geodetic, e: &Vector3<f64>) {
        let s = &self.spec;
        let r = e.norm();
        if !in_coverage(
            r,
            s.alt_m,
            pos.alt_m,
            self.r_earth,
            s.min_range_m,
            s.max_range_m,
            s.min_elevation_deg,
        ) {
            return;
        }
        let secondary_kind = s.kind.has_secondary();
        let detectable = match s.kind {
            SensorKind::Psr | SensorKind::Cmb => true,
            SensorKind::Ssr | SensorKind::Mssr => a.has_transponder(),
        };
        if !detectable {
            return;
        }
        self.counts.opportunities += 1;
        let u1 = self.rng.random::<f64>();
        let u2 = self.rng.random::<f64>();
        let (det_s, det_p) = match s.kind {
            SensorKind::Psr => (false, u1 < s.pd),
            SensorKind::Ssr | SensorKind::Mssr => (u1 < s.pd, false),
            SensorKind::Cmb => (a.has_transponder() && u1 < s.pd, u2 < s.pd_primary),
        };
        if !det_s && !det_p {
            return;
        }
        let b = self.bias_at(t);
        let nr: f64 = self.rng.sample(StandardNormal);
        let na: f64 = self.rng.sample(StandardNormal);
        let ne: f64 = if s.dimension == 3 {
            self.rng.sample(StandardNormal)
        } else {
            0.0
        };
        let range = (1.0 + b.range_gain_ppm * 1e-6) * r + b.range_offset_m + s.sigma_range_m * nr;
        let az_deg = e.x.atan2(e.y).to_degrees() + b.azimuth_bias_deg + s.sigma_azimuth_deg * na;
        let el_deg = (e.z.atan2((e.x * e.x + e.y * e.y).sqrt()).to_degrees()
            + s.sigma_elevation_deg * ne)
            .clamp(-90.0, 90.0);
        let range = quantise(range, s.range_resolution_m).max(s.range_resolution_m.max(0.1));
        let with_codes = det_s && secondary_kind;
        let msg = PlotMsg {
            sensor: None,
            time_ns: self.sensor_time_ns(ctx.start_ns, t),
            range_m: range,
            azimuth_deg: wrap_deg(az_deg, s.azimuth_resolution_deg),
            height_m: with_codes.then(|| mode_c_height_m(ctx.baro, pos)),
            elevation_deg: (s.dimension == 3).then(|| quantise(el_deg, 0.001)),
            mode3a: if with_codes {
                a.mode3a.map(format_mode3a)
            } else {
                None
            },
            mode_s: if with_codes && matches!(s.kind, SensorKind::Mssr | SensorKind::Cmb) {
                a.mode_s.map(format_mode_s)
            } else {
                None
            },
        };
        self.counts.plots += 1;
        if !det_s && s.kind == SensorKind::Cmb {
            self.counts.primary_only += 1;
        }
        self.pending.push(Pending {
            t,
            key: u64::from(a.id),
            msg,
        });
    }

    fn reception_ns(&mut self, start_ns: i64, send_t: f64) -> i64 {
        let jitter = self.spec.latency_jitter_ms * self.rng.random::<f64>();
        let rec_s = send_t + (self.spec.latency_ms + jitter) * 1e-3;
        let rec_ns = start_ns + (rec_s * 1e6).round() as i64 * 1000;
        // A sensor's line delivers in order.
        let rec_ns = rec_ns.max(self.last_rec_ns);
        self.last_rec_ns = rec_ns;
        rec_ns
    }

    /// Closes sector `n` at true time `t_end`: its clutter, its pending
    /// target plots, and their message(s).
    fn close_sector(&mut self, start_ns: i64, n: i64, t_end: f64, out: &mut Vec<OutMsg>) {
        let s = self.spec.clone();
        let lo = ((n - 1) as f64 * self.sector_w).max(self.theta0);
        let hi = (n as f64 * self.sector_w).min(self.antenna(t_end));
        let mut plots: Vec<Pending> = Vec::new();
        if s.kind.has_primary() && s.clutter_per_scan > 0.0 && hi > lo {
            let lambda = s.clutter_per_scan * (hi - lo) / TAU;
            let count = Poisson::new(lambda)
                .map(|p| p.sample(&mut self.rng))
                .unwrap_or(0.0) as u64;
            for i in 0..count {
                let th = lo + (hi - lo) * self.rng.random::<f64>();
                let t = (th - self.theta0) / self.omega;
                let range =
                    s.min_range_m + (s.max_range_m - s.min_range_m) * self.rng.random::<f64>();
                let el = 3.0 * self.rng.random::<f64>();
                plots.push(Pending {
                    t,
                    key: u64::MAX - i,
                    msg: PlotMsg {
                        sensor: None,
                        time_ns: self.sensor_time_ns(start_ns, t),
                        range_m: quantise(range, s.range_resolution_m).max(s.min_range_m),
                        azimuth_deg: wrap_deg(th.to_degrees(), s.azimuth_resolution_deg),
                        height_m: None,
                        elevation_deg: (s.dimension == 3).then(|| quantise(el, 0.001)),
                        mode3a: None,
                        mode_s: None,
                    },
                });
                self.counts.clutter += 1;
            }
        }
        let take = self.pending.partition_point(|p| p.t < t_end);
        let mut targets: Vec<Pending> = self.pending.drain(..take).collect();
        if let Some(cell) = s.resolution_cell {
            let merged = merge_unresolved(&mut targets, &cell, self.omega, &s);
            self.counts.plots -= merged;
            self.counts.unresolved += merged;
        }
        plots.extend(targets);
        plots.sort_by(|x, y| x.t.total_cmp(&y.t).then(x.key.cmp(&y.key)));
        match s.messages {
            MessageMode::Batch => {
                if plots.is_empty() {
                    return;
                }
                let rec_ns = self.reception_ns(start_ns, t_end);
                let log_ns = self.sensor_time_ns(start_ns, t_end);
                let batch = PlotBatchMsg {
                    sensor: s.id.clone(),
                    plots: plots.into_iter().map(|p| p.msg).collect(),
                };
                let data = serde_json::to_vec(&batch).expect("plot batch serialises");
                self.push(out, rec_ns, log_ns, data);
            }
            MessageMode::Plot => {
                for p in plots {
                    let rec_ns = self.reception_ns(start_ns, p.t);
                    let mut msg = p.msg;
                    msg.sensor = Some(s.id.clone());
                    let data = serde_json::to_vec(&msg).expect("plot serialises");
                    self.push(out, rec_ns, msg.time_ns, data);
                }
            }
        }
    }

    fn push(&mut self, out: &mut Vec<OutMsg>, rec_ns: i64, log_ns: i64, data: Vec<u8>) {
        self.counts.messages += 1;
        out.push(OutMsg {
            rec_ns,
            sensor: self.idx,
            seq: self.seq,
            log_ns,
            data,
        });
        self.seq += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coverage_limits() {
        let r = 6_371_000.0;
        // 10 km up at 100 km: visible; the same at 2 m up far away: not.
        assert!(in_coverage(
            100_000.0, 50.0, 10_000.0, r, 500.0, 400_000.0, -2.0
        ));
        assert!(!in_coverage(
            100_000.0, 2.0, 20.0, r, 500.0, 400_000.0, -2.0
        ));
        assert!(!in_coverage(
            450_000.0, 50.0, 10_000.0, r, 500.0, 400_000.0, -2.0
        ));
        assert!(!in_coverage(300.0, 50.0, 100.0, r, 500.0, 400_000.0, -2.0));
        // Radio horizon of a 10 km target over a 4/3 Earth from 50 m:
        // sqrt(2 k R h_s) + sqrt(2 k R h_t) = 33.7 km + 412 km.
        let kr = REFRACTION_K * r;
        let d = (2.0 * kr * 50.0f64).sqrt() + (2.0 * kr * 10_000.0f64).sqrt();
        assert!(in_coverage(
            d * 0.98,
            50.0,
            10_000.0,
            r,
            0.0,
            900_000.0,
            -10.0
        ));
        assert!(!in_coverage(
            d * 1.02,
            50.0,
            10_000.0,
            r,
            0.0,
            900_000.0,
            -10.0
        ));
        // Minimum elevation: 10 km target at 150 km is at about +3 deg.
        assert!(in_coverage(
            150_000.0, 0.0, 10_000.0, r, 0.0, 900_000.0, 2.5
        ));
        assert!(!in_coverage(
            150_000.0, 0.0, 10_000.0, r, 0.0, 900_000.0, 3.5
        ));
    }

    #[test]
    fn quantisation_prints_short() {
        assert_eq!(
            serde_json::to_string(&quantise(123.456_4, 0.001)).unwrap(),
            "123.456"
        );
        assert_eq!(quantise(12.6, 1.0), 13.0);
        assert_eq!(wrap_deg(359.999_9, 0.001), 0.0);
        assert_eq!(wrap_deg(-0.25, 0.001), 359.75);
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12 || (wrap_pi(3.0 * PI) + PI).abs() < 1e-12);
        assert!((wrap_pi(0.1 - TAU) - 0.1).abs() < 1e-12);
    }

    /// Two primary echoes in one cell become one plot at their centroid; a
    /// secondary reply, an echo a cell away in range and one a beam width
    /// away in azimuth stay plots of their own.
    #[test]
    fn unresolved_echoes_merge_at_their_centroid() {
        let spec: SensorSpec = serde_json::from_str(
            r#"{"id": "P1", "lat_deg": 50, "lon_deg": 8, "alt_m": 100, "kind": "cmb",
                "sigma_range_m": 50, "sigma_azimuth_deg": 0.08, "scan_period_s": 4,
                "max_range_m": 200000, "range_resolution_m": 0.5,
                "azimuth_resolution_deg": 0.001,
                "resolution_cell": {"range_m": 250, "azimuth_deg": 1.4}}"#,
        )
        .unwrap();
        let cell = spec.resolution_cell.unwrap();
        let omega = TAU / spec.scan_period_s;
        let at = |key: u64, range_m: f64, azimuth_deg: f64| Pending {
            t: azimuth_deg.to_radians() / omega,
            key,
            msg: PlotMsg {
                sensor: None,
                time_ns: 0,
                range_m,
                azimuth_deg,
                height_m: None,
                elevation_deg: None,
                mode3a: None,
                mode_s: None,
            },
        };
        let mut ssr = at(3, 100_050.0, 10.2);
        ssr.msg.mode3a = Some("1234".into());
        let mut plots = vec![
            at(1, 100_000.0, 10.0),
            at(2, 100_200.0, 10.6),
            ssr,
            at(4, 100_400.0, 10.7),
            at(5, 100_100.0, 11.5),
        ];
        plots.sort_by(|x, y| x.t.total_cmp(&y.t));
        assert_eq!(merge_unresolved(&mut plots, &cell, omega, &spec), 1);
        let keys: Vec<u64> = plots.iter().map(|p| p.key).collect();
        assert_eq!(keys, [1, 3, 4, 5]);
        assert_eq!(plots[0].msg.range_m, 100_100.0);
        assert!((plots[0].msg.azimuth_deg - 10.3).abs() < 1e-9);
        // Across north the centroid wraps.
        let mut north = vec![at(1, 50_000.0, 359.8), at(2, 50_000.0, 0.4)];
        north[1].t = north[0].t + 0.6f64.to_radians() / omega;
        assert_eq!(merge_unresolved(&mut north, &cell, omega, &spec), 1);
        assert!(
            (north[0].msg.azimuth_deg - 0.1).abs() < 1e-9,
            "{:?}",
            north[0].msg
        );
    }

    #[test]
    fn bias_steps_override_in_order() {
        let spec: SensorSpec = serde_json::from_str(
            r#"{"id": "R1", "lat_deg": 50, "lon_deg": 8, "alt_m": 100, "kind": "psr",
                "sigma_range_m": 50, "sigma_azimuth_deg": 0.08, "scan_period_s": 5,
                "max_range_m": 200000, "range_offset_m": 100, "time_offset_ms": 50,
                "bias_steps": [{"at_s": 10, "range_offset_m": -20},
                               {"at_s": 20, "time_offset_ms": -5}]}"#,
        )
        .unwrap();
        let s = bias_schedule(&spec);
        assert_eq!(s.len(), 3);
        assert_eq!(s[1].1.range_offset_m, -20.0);
        assert_eq!(s[1].1.time_offset_ms, 50.0);
        assert_eq!(s[2].1.range_offset_m, -20.0);
        assert_eq!(s[2].1.time_offset_ms, -5.0);
    }
}
