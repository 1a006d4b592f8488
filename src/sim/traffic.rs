//! Aircraft motion on the WGS-84 ellipsoid and the traffic that flies it:
//! straight (geodesic) legs, coordinated turns, speed changes, climbs and
//! descents, aircraft entering and leaving. Owns the truth of where every
//! aircraft is; must not know about radars or output files.
//!
//! Motion model: the controls (turn rate, along-track acceleration, vertical
//! rate) are constant within each whole second of scenario time, so the
//! position at any instant inside a second follows exactly from the state at
//! the start of that second (`propagate`). The per-second states are produced
//! by the same function, so the truth and the plots agree to rounding.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::scenario::{Baro, Traffic};
use crate::geo::{self, EnuFrame, Geodetic, WGS84_A, WGS84_F};

const G: f64 = 9.806_65;
const FT: f64 = 0.3048;

/// Kinematic state at an instant: position, heading (rad, clockwise from
/// north, the geodesic azimuth at the point), ground speed along the
/// ellipsoid surface (m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    pub pos: Geodetic,
    pub heading: f64,
    pub speed: f64,
}

/// Controls held for one second.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Controls {
    /// Heading rate, rad/s, positive to the right (clockwise).
    pub turn_rate: f64,
    /// Along-track acceleration, m/s^2 (never together with a turn).
    pub accel: f64,
    /// Vertical rate, m/s.
    pub vz: f64,
}

/// A geodesic step that also accepts negative distances (backwards).
fn step(pos: &Geodetic, az: f64, dist: f64) -> (Geodetic, f64) {
    if dist >= 0.0 {
        geo::geodesic_step(pos, az, dist)
    } else {
        let (p, back) = geo::geodesic_step(pos, az + std::f64::consts::PI, -dist);
        (p, back - std::f64::consts::PI)
    }
}

/// The state `tau` seconds after `s` under controls `c` (tau may be slightly
/// negative). A turn flies the chord of the arc along its mid heading, which
/// is exact for a circular arc in the tangent plane.
pub(super) fn propagate(s: &State, c: &Controls, tau: f64) -> State {
    let (pos, heading, speed) = if c.turn_rate != 0.0 {
        let half = 0.5 * c.turn_rate * tau;
        let chord = 2.0 * s.speed / c.turn_rate * half.sin();
        let (p, az) = step(&s.pos, s.heading + half, chord);
        (p, az + half, s.speed)
    } else {
        let dist = s.speed * tau + 0.5 * c.accel * tau * tau;
        let (p, az) = step(&s.pos, s.heading, dist);
        (p, az, s.speed + c.accel * tau)
    };
    State {
        pos: Geodetic {
            lat_deg: pos.lat_deg,
            lon_deg: pos.lon_deg,
            alt_m: s.pos.alt_m + c.vz * tau,
        },
        heading: heading.rem_euclid(std::f64::consts::TAU),
        speed,
    }
}

/// Meridional (M) and prime-vertical (N) radii of curvature.
pub(super) fn radii_of_curvature(lat_deg: f64) -> (f64, f64) {
    let e2 = WGS84_F * (2.0 - WGS84_F);
    let s = lat_deg.to_radians().sin();
    let w = (1.0 - e2 * s * s).sqrt();
    (WGS84_A * (1.0 - e2) / (w * w * w), WGS84_A / w)
}

/// True velocity (east, north, up) at the aircraft: surface speed scaled to
/// the aircraft's height on each radius of curvature.
pub(super) fn velocity_enu(s: &State, c: &Controls) -> [f64; 3] {
    let (m, n) = radii_of_curvature(s.pos.lat_deg);
    let h = s.pos.alt_m;
    [
        s.speed * s.heading.sin() * (n + h) / n,
        s.speed * s.heading.cos() * (m + h) / m,
        c.vz,
    ]
}

/// ENU (at the point) -> ECEF rotation applied to a vector.
pub(super) fn ecef_vector_from_enu(lat_deg: f64, lon_deg: f64, v: &[f64; 3]) -> Vector3<f64> {
    let (sp, cp) = lat_deg.to_radians().sin_cos();
    let (sl, cl) = lon_deg.to_radians().sin_cos();
    let east = Vector3::new(-sl, cl, 0.0);
    let north = Vector3::new(-sp * cl, -sp * sl, cp);
    let up = Vector3::new(cp * cl, cp * sl, sp);
    east * v[0] + north * v[1] + up * v[2]
}

/// Geometric minus barometric altitude at a place: smooth, tens of metres.
pub(super) fn baro_offset_m(b: &Baro, lat_deg: f64, lon_deg: f64) -> f64 {
    let k = std::f64::consts::TAU / b.wavelength_km;
    let y = lat_deg * 111.195;
    let x = lon_deg * 111.195 * lat_deg.to_radians().cos();
    b.mean_m + b.amplitude_m * (k * x).sin() * (k * y + 0.7).cos()
}

/// Mode C: pressure altitude in 100 ft steps, as metres.
pub(super) fn mode_c_height_m(b: &Baro, pos: &Geodetic) -> f64 {
    let pressure_alt = pos.alt_m - baro_offset_m(b, pos.lat_deg, pos.lon_deg);
    let hundreds = (pressure_alt / (100.0 * FT)).round();
    // n * 3048 is exact, so the division gives the double nearest n * 30.48.
    hundreds * 3048.0 / 100.0
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Horizontal {
    Straight,
    Turn(f64),
    Speed(f64),
}

/// One aircraft: identity, state at the current whole second, plan.
#[derive(Debug, Clone)]
pub struct Aircraft {
    pub id: u32,
    pub mode3a: Option<u16>,
    pub mode_s: Option<u32>,
    pub state: State,
    pub ctl: Controls,
    pub ecef: Vector3<f64>,
    pub vel_enu: [f64; 3],
    pub vel_ecef: Vector3<f64>,
    rng: ChaCha8Rng,
    horiz: Horizontal,
    horiz_left: u32,
    vert_left: u32,
    /// Seconds until the flight ends.
    life_left: u32,
    /// Whether a newcomer takes its place when it leaves, and its part in a
    /// formation.
    origin: Origin,
    member: Option<formation::Member>,
}

/// What replaces an aircraft that leaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Origin {
    /// Independent traffic: a new independent aircraft.
    Traffic,
    /// A formation's leader: a new formation.
    FormationLeader,
    /// A wingman, in station or split off: nothing.
    Wingman,
}

impl Aircraft {
    /// Turning, or following a turning leader.
    pub fn turning(&self) -> bool {
        self.ctl.turn_rate != 0.0 || self.member.is_some_and(|m| m.leader_turning())
    }
    pub fn has_transponder(&self) -> bool {
        self.mode3a.is_some()
    }

    /// Position and ECEF at `tau` seconds into the current second.
    pub fn at(&self, tau: f64) -> State {
        propagate(&self.state, &self.ctl, tau)
    }

    fn refresh(&mut self) {
        self.ecef = geo::ecef_from_geodetic(&self.state.pos);
        self.refresh_velocity();
    }

    fn refresh_velocity(&mut self) {
        self.vel_enu = velocity_enu(&self.state, &self.ctl);
        self.vel_ecef = ecef_vector_from_enu(
            self.state.pos.lat_deg,
            self.state.pos.lon_deg,
            &self.vel_enu,
        );
    }
}

fn uni(rng: &mut ChaCha8Rng, r: [f64; 2]) -> f64 {
    r[0] + (r[1] - r[0]) * rng.random::<f64>()
}

/// A turn through `delta` (rad, to the side `sign`) at the `wanted` rate
/// (rad/s) or the bank limit at `speed`, whichever is lower, in whole
/// seconds: the plan and its duration.
fn turn_plan(spec: &Traffic, speed: f64, delta: f64, sign: f64, wanted: f64) -> (Horizontal, u32) {
    let bank_limit = G * spec.max_bank_deg.to_radians().tan() / speed;
    let rate = wanted.min(bank_limit);
    // Rounding up keeps the rate within the wanted and the bank limit.
    let n = whole_seconds((delta / rate).ceil());
    (Horizontal::Turn(sign * delta / f64::from(n)), n)
}

fn whole_seconds(x: f64) -> u32 {
    (x.round().max(1.0)).min(u32::MAX as f64 / 2.0) as u32
}

/// Special Mode 3/A codes (emergency, VFR, conspicuity) that traffic does
/// not squawk.
const RESERVED_CODES: [u16; 6] = [0o0000, 0o1200, 0o2000, 0o7000, 0o7500, 0o7600];

/// The seeded random stream of one aircraft.
pub(super) fn aircraft_rng(seed: u64, id: u32) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream((1u64 << 63) | u64::from(id));
    r
}

/// All aircraft in the air and the rules that create, move and remove them.
pub(super) struct TrafficSim {
    spec: Traffic,
    seed: u64,
    area: EnuFrame,
    half_w: f64,
    half_h: f64,
    codes: Vec<u16>,
    next_id: u32,
    /// Sorted by id (new aircraft get larger ids and are appended).
    pub aircraft: Vec<Aircraft>,
    /// Whole seconds advanced.
    second: u32,
    /// Formation changes so far, in time order.
    pub formation_events: Vec<formation::FormationEvent>,
}

/// Why an aircraft leaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Leave {
    AreaExit,
    FlightEnd,
}

impl TrafficSim {
    pub(super) fn new(spec: &Traffic, seed: u64) -> TrafficSim {
        let area = EnuFrame::new(Geodetic {
            lat_deg: spec.area.center_lat_deg,
            lon_deg: spec.area.center_lon_deg,
            alt_m: 0.0,
        });
        let codes = (1u16..0o10000)
            .filter(|c| !RESERVED_CODES.contains(c) && (*c & 0o7700) != 0o7700)
            .collect();
        let mut t = TrafficSim {
            spec: spec.clone(),
            seed,
            half_w: spec.area.width_km * 500.0,
            half_h: spec.area.height_km * 500.0,
            area,
            codes,
            next_id: 1,
            aircraft: Vec::with_capacity(spec.aircraft as usize),
            second: 0,
            formation_events: Vec::new(),
        };
        for _ in 0..spec.aircraft {
            let a = t.spawn(true);
            t.aircraft.push(a);
        }
        for _ in 0..spec.formations.as_ref().map_or(0, |f| f.count) {
            let members = t.spawn_formation(true);
            t.aircraft.extend(members);
        }
        t
    }

    /// The id the next new aircraft will get.
    pub(super) fn next_id(&self) -> u32 {
        self.next_id
    }

    fn inside(&self, pos: &Geodetic) -> bool {
        let e = self.area.enu_from_geodetic(pos);
        e.x.abs() <= self.half_w + 1000.0 && e.y.abs() <= self.half_h + 1000.0
    }

    fn place(&self, x: f64, y: f64, alt: f64) -> Geodetic {
        let g = self.area.geodetic_from_enu(&Vector3::new(x, y, 0.0));
        Geodetic {
            lat_deg: g.lat_deg,
            lon_deg: g.lon_deg,
            alt_m: alt,
        }
    }

    /// A new aircraft: at t = 0 anywhere in the area at cruise level; later
    /// either across the area's edge heading inwards or taking off inside.
    fn spawn(&mut self, initial: bool) -> Aircraft {
        let id = self.next_id;
        self.next_id += 1;
        let sp = self.spec.clone();
        let mut rng = aircraft_rng(self.seed, id);
        let (hw, hh) = (self.half_w, self.half_h);
        let cruise = uni(&mut rng, sp.altitude_m);
        let speed = uni(&mut rng, sp.speed_mps);
        let flight = uni(&mut rng, sp.flight_s);
        let departure = !initial && rng.random::<f64>() < sp.departures_fraction;
        let (pos, heading, life, climb_to) = if initial {
            let x = hw * (2.0 * rng.random::<f64>() - 1.0);
            let y = hh * (2.0 * rng.random::<f64>() - 1.0);
            let hd = std::f64::consts::TAU * rng.random::<f64>();
            let life = flight * (0.05 + 0.95 * rng.random::<f64>());
            (self.place(x, y, cruise), hd, life, None)
        } else if departure {
            let x = 0.8 * hw * (2.0 * rng.random::<f64>() - 1.0);
            let y = 0.8 * hh * (2.0 * rng.random::<f64>() - 1.0);
            let hd = std::f64::consts::TAU * rng.random::<f64>();
            let start_alt = 300.0 + 300.0 * rng.random::<f64>();
            (self.place(x, y, start_alt), hd, flight, Some(cruise))
        } else {
            // A point on the perimeter, chosen by length, aimed at a point
            // inside: every direction of flight occurs.
            let per = 4.0 * (hw + hh);
            let u = per * rng.random::<f64>();
            let (x, y) = if u < 2.0 * hw {
                (u - hw, -hh)
            } else if u < 4.0 * hw {
                (u - 3.0 * hw, hh)
            } else if u < 4.0 * hw + 2.0 * hh {
                (-hw, u - 4.0 * hw - hh)
            } else {
                (hw, u - 4.0 * hw - 3.0 * hh)
            };
            let tx = 0.8 * hw * (2.0 * rng.random::<f64>() - 1.0);
            let ty = 0.8 * hh * (2.0 * rng.random::<f64>() - 1.0);
            let p = self.place(x, y, cruise);
            let target = self.place(tx, ty, cruise);
            let (_, hd) = geo::geodesic_inverse(&p, &target);
            (p, hd, flight, None)
        };
        let transponder = rng.random::<f64>() >= sp.no_transponder_fraction;
        let mode_s_eq = rng.random::<f64>() < sp.mode_s_fraction;
        let code_ix = (u64::from(id) * 1237 + (self.seed % 4001)) % self.codes.len() as u64;
        let mode3a = transponder.then(|| self.codes[code_ix as usize]);
        // A bijection of the id onto 24 bits: unique addresses per run.
        let addr = (id.wrapping_mul(0x9E_3779) ^ (self.seed as u32)) & 0xFF_FFFF;
        let mode_s = (transponder && mode_s_eq && addr != 0).then_some(addr);
        let mut a = Aircraft {
            id,
            mode3a,
            mode_s,
            state: State {
                pos,
                heading: heading.rem_euclid(std::f64::consts::TAU),
                speed,
            },
            ctl: Controls::default(),
            ecef: Vector3::zeros(),
            vel_enu: [0.0; 3],
            vel_ecef: Vector3::zeros(),
            rng,
            horiz: Horizontal::Straight,
            horiz_left: 0,
            vert_left: 0,
            life_left: whole_seconds(life),
            origin: Origin::Traffic,
            member: None,
        };
        a.horiz_left = whole_seconds(
            uni(&mut a.rng, sp.leg_s) * if initial { a.rng.random::<f64>() } else { 1.0 },
        );
        if let Some(target) = climb_to {
            let rate = uni(&mut a.rng, sp.climb_rate_mps);
            let n = whole_seconds((target - a.state.pos.alt_m).abs() / rate);
            a.ctl.vz = (target - a.state.pos.alt_m) / f64::from(n);
            a.vert_left = n;
        } else {
            a.vert_left = whole_seconds(uni(&mut a.rng, sp.level_s) * a.rng.random::<f64>());
        }
        a.refresh();
        a
    }

    fn next_horizontal(spec: &Traffic, a: &mut Aircraft) {
        let rng = &mut a.rng;
        let next = match a.horiz {
            Horizontal::Straight => {
                let u = rng.random::<f64>();
                if u < 0.65 {
                    let delta = (15.0 + 165.0 * rng.random::<f64>()).to_radians();
                    let sign = if rng.random::<f64>() < 0.5 { -1.0 } else { 1.0 };
                    let wanted = uni(rng, spec.turn_rate_deg_s).to_radians();
                    let (turn, n) = turn_plan(spec, a.state.speed, delta, sign, wanted);
                    a.horiz_left = n;
                    turn
                } else if u < 0.85 {
                    let target = uni(rng, spec.speed_mps);
                    let dv = target - a.state.speed;
                    let acc = 0.3 + 0.7 * rng.random::<f64>();
                    let n = whole_seconds(dv.abs() / acc);
                    a.horiz_left = n;
                    Horizontal::Speed(dv / f64::from(n))
                } else {
                    a.horiz_left = whole_seconds(uni(rng, spec.leg_s));
                    Horizontal::Straight
                }
            }
            _ => {
                a.horiz_left = whole_seconds(uni(rng, spec.leg_s));
                Horizontal::Straight
            }
        };
        a.horiz = next;
    }

    fn next_vertical(spec: &Traffic, a: &mut Aircraft) {
        let rng = &mut a.rng;
        if a.ctl.vz != 0.0 {
            a.ctl.vz = 0.0;
            a.vert_left = whole_seconds(uni(rng, spec.level_s));
            return;
        }
        let target = uni(rng, spec.altitude_m);
        let dh = target - a.state.pos.alt_m;
        if dh.abs() < 300.0 {
            a.vert_left = whole_seconds(uni(rng, spec.level_s));
            return;
        }
        let rate = uni(rng, spec.climb_rate_mps);
        let n = whole_seconds(dh.abs() / rate);
        a.ctl.vz = dh / f64::from(n);
        a.vert_left = n;
    }

    /// Sets the controls for the coming second (plans that ran out are
    /// replaced first). Call before using `Aircraft::at` for that second.
    pub(super) fn prepare_second(&mut self) {
        self.formation_changes();
        let spec = &self.spec;
        for a in &mut self.aircraft {
            if a.member.is_some_and(|m| m.follows()) {
                continue;
            }
            if a.horiz_left == 0 {
                Self::next_horizontal(spec, a);
            }
            if a.vert_left == 0 {
                Self::next_vertical(spec, a);
            }
            match a.horiz {
                Horizontal::Straight => {
                    a.ctl.turn_rate = 0.0;
                    a.ctl.accel = 0.0;
                }
                Horizontal::Turn(r) => {
                    a.ctl.turn_rate = r;
                    a.ctl.accel = 0.0;
                }
                Horizontal::Speed(acc) => {
                    a.ctl.turn_rate = 0.0;
                    a.ctl.accel = acc;
                }
            }
            a.refresh_velocity();
        }
        self.follow_leaders();
    }

    /// Moves every aircraft one second on; returns those that left (with
    /// their final state) and replaces each by a newcomer (a formation's
    /// leader by a new formation, a wingman by nobody).
    pub(super) fn advance(&mut self) -> Vec<(Aircraft, Leave)> {
        for a in &mut self.aircraft {
            a.state = propagate(&a.state, &a.ctl, 1.0);
            a.horiz_left = a.horiz_left.saturating_sub(1);
            a.vert_left = a.vert_left.saturating_sub(1);
            a.life_left = a.life_left.saturating_sub(1);
            a.refresh();
        }
        self.second += 1;
        let mut left = Vec::new();
        let mut kept = Vec::with_capacity(self.aircraft.len());
        for a in std::mem::take(&mut self.aircraft) {
            // A wingman in formation leaves with its leader, wherever it is.
            let why = if a.life_left == 0 {
                Some(Leave::FlightEnd)
            } else if !a.member.is_some_and(|m| m.follows()) && !self.inside(&a.state.pos) {
                Some(Leave::AreaExit)
            } else {
                None
            };
            match why {
                Some(w) => left.push((a, w)),
                None => kept.push(a),
            }
        }
        self.aircraft = kept;
        self.dissolve_formations_of(&left);
        for (a, _) in &left {
            match a.origin {
                Origin::Traffic => {
                    let n = self.spawn(false);
                    self.aircraft.push(n);
                }
                Origin::FormationLeader => {
                    let members = self.spawn_formation(false);
                    self.aircraft.extend(members);
                }
                Origin::Wingman => {}
            }
        }
        left
    }
}

mod formation;
pub(super) use formation::FormationEvent;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mode_c_is_quantised_and_offset() {
        let b = Baro::default();
        let p = Geodetic {
            lat_deg: 50.0,
            lon_deg: 8.0,
            alt_m: 10_000.0,
        };
        let h = mode_c_height_m(&b, &p);
        let steps = h / 30.48;
        assert!((steps - steps.round()).abs() < 1e-9);
        let off = baro_offset_m(&b, 50.0, 8.0);
        assert!((h - (10_000.0 - off)).abs() <= 15.24 + 1e-9);
        assert!(off.abs() > 1.0 && off.abs() < 100.0);
    }

    #[test]
    fn radii() {
        let (m, n) = radii_of_curvature(0.0);
        assert!((n - WGS84_A).abs() < 1e-6);
        assert!(m < n);
        let (m, n) = radii_of_curvature(90.0);
        assert!((m - n).abs() < 1e-6);
    }

    #[test]
    fn enu_basis_is_orthonormal() {
        let e = ecef_vector_from_enu(47.0, 11.0, &[1.0, 0.0, 0.0]);
        let n = ecef_vector_from_enu(47.0, 11.0, &[0.0, 1.0, 0.0]);
        let u = ecef_vector_from_enu(47.0, 11.0, &[0.0, 0.0, 1.0]);
        assert!((e.dot(&n)).abs() < 1e-15 && (e.dot(&u)).abs() < 1e-15);
        assert!((e.cross(&n) - u).norm() < 1e-15);
    }

    fn dist(a: &Geodetic, b: &Geodetic) -> f64 {
        (geo::ecef_from_geodetic(a) - geo::ecef_from_geodetic(b)).norm()
    }

    proptest::proptest! {
        #[test]
        fn propagation_composes_and_reverses(
            lat in -70.0f64..70.0, lon in -180.0f64..180.0, alt in 0.0f64..12_000.0,
            hd in 0.0f64..std::f64::consts::TAU, v in 100.0f64..280.0, w in -0.06f64..0.06,
            acc in -1.0f64..1.0, vz in -15.0f64..15.0, tau in 0.0f64..1.0, turn in proptest::bool::ANY,
        ) {
            let s = State { pos: Geodetic { lat_deg: lat, lon_deg: lon, alt_m: alt }, heading: hd, speed: v };
            let c = Controls { turn_rate: if turn { w } else { 0.0 }, accel: if turn { 0.0 } else { acc }, vz };
            let whole = propagate(&s, &c, 1.0);
            let part = propagate(&propagate(&s, &c, tau), &c, 1.0 - tau);
            proptest::prop_assert!(dist(&whole.pos, &part.pos) < 1e-3);
            proptest::prop_assert!((whole.speed - part.speed).abs() < 1e-9);
            let back = propagate(&whole, &c, -1.0);
            proptest::prop_assert!(dist(&back.pos, &s.pos) < 1e-3);
            // Distance flown: arc length v for turns (chord slightly less),
            // v + a/2 along a straight leg.
            let flown = geo::geodesic_inverse(&s.pos, &Geodetic { alt_m: s.pos.alt_m, ..whole.pos }).0;
            let expect = if turn { 2.0 * v / w * (w / 2.0).sin() } else { v + acc / 2.0 };
            let expect = if turn && w == 0.0 { v } else { expect };
            proptest::prop_assert!((flown - expect.abs()).abs() < 1e-3, "flown {} expected {}", flown, expect);
            let dh = (whole.heading - s.heading - c.turn_rate).rem_euclid(std::f64::consts::TAU);
            // Heading change is the turn (plus geodesic convergence, small).
            proptest::prop_assert!(dh.min(std::f64::consts::TAU - dh) < 1e-3);
        }
    }

    #[test]
    fn a_full_turn_closes_a_circle_of_radius_v_over_omega() {
        let s = State {
            pos: Geodetic {
                lat_deg: 50.0,
                lon_deg: 8.0,
                alt_m: 0.0,
            },
            heading: 0.3,
            speed: 200.0,
        };
        let n = 120;
        let c = Controls {
            turn_rate: std::f64::consts::TAU / n as f64,
            accel: 0.0,
            vz: 0.0,
        };
        let mut x = s;
        let mut far: f64 = 0.0;
        for _ in 0..n {
            x = propagate(&x, &c, 1.0);
            far = far.max(dist(&x.pos, &s.pos));
        }
        assert!(dist(&x.pos, &s.pos) < 0.5, "{}", dist(&x.pos, &s.pos));
        let r = 200.0 / c.turn_rate;
        assert!((far - 2.0 * r).abs() < 1.0, "diameter {far} vs {}", 2.0 * r);
    }

    fn spec() -> Traffic {
        serde_json::from_str(
            r#"{"aircraft": 200, "area": {"center_lat_deg": 50, "center_lon_deg": 9,
                "width_km": 300, "height_km": 200}}"#,
        )
        .unwrap()
    }

    #[test]
    fn traffic_stays_plausible() {
        let sp = spec();
        let mut t = TrafficSim::new(&sp, 3);
        let mut left = 0;
        let mut headings = [0usize; 8];
        let mut turning = 0usize;
        let mut climbing = 0usize;
        let mut samples = 0usize;
        for _ in 0..900 {
            t.prepare_second();
            for a in &t.aircraft {
                assert!(
                    a.state.speed >= sp.speed_mps[0] - 1e-9
                        && a.state.speed <= sp.speed_mps[1] + 1e-9
                );
                assert!(a.state.pos.alt_m > 0.0 && a.state.pos.alt_m <= sp.altitude_m[1] + 1e-6);
                let w = a.ctl.turn_rate.abs().to_degrees();
                if w > 0.0 {
                    turning += 1;
                    let bank = (a.ctl.turn_rate.abs() * a.state.speed / G)
                        .atan()
                        .to_degrees();
                    assert!(bank <= sp.max_bank_deg + 1.0, "bank {bank}");
                    assert!(w <= sp.turn_rate_deg_s[1] + 0.1, "turn {w} deg/s");
                }
                climbing += usize::from(a.ctl.vz != 0.0);
                headings[(a.state.heading / std::f64::consts::TAU * 8.0) as usize % 8] += 1;
                samples += 1;
            }
            left += t.advance().len();
            assert_eq!(t.aircraft.len(), 200);
            assert!(t.aircraft.windows(2).all(|w| w[0].id < w[1].id));
        }
        assert!(
            left > 20,
            "only {left} aircraft left the area in 15 minutes"
        );
        for h in headings {
            assert!(
                h as f64 > samples as f64 / 8.0 * 0.5,
                "headings {headings:?}"
            );
        }
        let share = turning as f64 / samples as f64;
        assert!(share > 0.05 && share < 0.6, "turning share {share}");
        assert!(climbing as f64 / samples as f64 > 0.05);
        // Codes: transponder aircraft squawk, Mode S addresses are unique.
        let mut addrs: Vec<u32> = t.aircraft.iter().filter_map(|a| a.mode_s).collect();
        let n = addrs.len();
        addrs.sort_unstable();
        addrs.dedup();
        assert_eq!(addrs.len(), n);
        assert!(t
            .aircraft
            .iter()
            .all(|a| a.mode_s.is_none() || a.mode3a.is_some()));
    }

    #[test]
    fn traffic_is_reproducible() {
        let sp = spec();
        let mut a = TrafficSim::new(&sp, 9);
        let mut b = TrafficSim::new(&sp, 9);
        for _ in 0..50 {
            a.prepare_second();
            b.prepare_second();
            a.advance();
            b.advance();
        }
        for (x, y) in a.aircraft.iter().zip(&b.aircraft) {
            assert_eq!(x.state, y.state);
            assert_eq!(x.mode3a, y.mode3a);
        }
    }
}
