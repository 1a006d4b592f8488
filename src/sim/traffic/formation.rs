//! Formations: a leader flying the traffic's plan and wingmen that keep
//! station on it, join it from a few miles away and split off to fly on
//! alone. Owns the wingmen's motion and the formation changes it logs for
//! the truth; the leader's motion and the aircraft's birth stay with the
//! traffic.
//!
//! A following wingman steers once a second: it flies the geodesic from
//! where it is to where it must be one second later (its station beside
//! the leader's next position, or a point `closing_speed` nearer to it),
//! with constant controls within the second like every aircraft, so the
//! truth and the plots agree exactly. The station's direction from the
//! leader is fixed on the ground (not turning with the leader's heading):
//! the wingmen fly the leader's track shifted sideways and share its speed,
//! also in turns.

use rand::Rng;
use serde::Serialize;

use super::{propagate, step, turn_plan, uni, whole_seconds, Aircraft, Controls, Horizontal};
use super::{Leave, Origin, TrafficSim};
use crate::geo;

const NM: f64 = 1852.0;

/// An aircraft's part in a formation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(in crate::sim) struct Member {
    /// The leader's aircraft id (the formation's id).
    leader: u32,
    /// The station: azimuth (rad) and distance (m) from the leader, height
    /// above it (m).
    station_az: f64,
    station_m: f64,
    stack_m: f64,
    /// The side of the leader's track the wingman breaks to (+1 right).
    side: f64,
    state: MemberState,
    /// The leader is turning this second (the wingman turns with it).
    leader_turning: bool,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum MemberState {
    Leader,
    /// Closing on its station at this speed (m/s); then in station for
    /// `split_after` seconds.
    Joining {
        closing_mps: f64,
        split_after: u32,
    },
    /// In station for this many more seconds.
    Station {
        split_left: u32,
    },
}

impl Member {
    /// Steered by its leader rather than by its own plan.
    pub(in crate::sim) fn follows(&self) -> bool {
        !matches!(self.state, MemberState::Leader)
    }

    pub(in crate::sim) fn leader_turning(&self) -> bool {
        self.leader_turning && self.follows()
    }
}

/// What happened to a formation, for truth.json.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub(in crate::sim) enum FormationChange {
    /// The aircraft leads a new formation.
    Leads,
    /// A wingman appears in station.
    InStation,
    /// A wingman appears some miles from its station, closing on it.
    Joining,
    /// A joining wingman reached its station.
    Joined,
    /// A wingman broke away and flies on alone.
    Split,
    /// The leader left: its wingmen fly on alone.
    Dissolved,
    /// A wingman left the scenario while in formation (with its leader).
    Left,
}

/// One formation change at a whole scenario second.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub(in crate::sim) struct FormationEvent {
    pub time_s: u32,
    pub aircraft: u32,
    /// The formation: its leader's aircraft id.
    pub formation: u32,
    pub change: FormationChange,
}

impl TrafficSim {
    fn log(&mut self, aircraft: u32, formation: u32, change: FormationChange) {
        self.formation_events.push(FormationEvent {
            time_s: self.second,
            aircraft,
            formation,
            change,
        });
    }

    /// A new formation (leader first, then its wingmen, in id order): the
    /// leader is born like any aircraft; the formation's draws come from
    /// its stream, each wingman's from its own.
    pub(super) fn spawn_formation(&mut self, initial: bool) -> Vec<Aircraft> {
        let Some(f) = self.spec.formations.clone() else {
            return Vec::new();
        };
        let mut lead = self.spawn(initial);
        lead.origin = Origin::FormationLeader;
        let size = lead.rng.random_range(f.size[0]..=f.size[1]);
        let silent = lead.rng.random::<f64>() < f.no_transponder_fraction;
        if silent {
            (lead.mode3a, lead.mode_s) = (None, None);
        }
        lead.member = Some(Member {
            leader: lead.id,
            station_az: 0.0,
            station_m: 0.0,
            stack_m: 0.0,
            side: 0.0,
            state: MemberState::Leader,
            leader_turning: false,
        });
        self.log(lead.id, lead.id, FormationChange::Leads);
        let mut out = Vec::with_capacity(size as usize);
        for i in 1..size {
            let mut w = self.spawn(initial);
            w.origin = Origin::Wingman;
            if silent {
                (w.mode3a, w.mode_s) = (None, None);
            }
            // Sides alternate; a second wingman on a side sits further aft.
            let side = if i % 2 == 1 { 1.0 } else { -1.0 };
            let aft =
                (45.0 + 55.0 * f64::from((i - 1) / 2) + 50.0 * w.rng.random::<f64>()).min(175.0);
            let station_az = lead.state.heading + side * aft.to_radians();
            let station_m = uni(&mut w.rng, f.spacing_nm) * NM;
            let stack_m = f.stack_m * (2.0 * w.rng.random::<f64>() - 1.0);
            let split_after = whole_seconds(uni(&mut w.rng, f.split_after_s));
            let (station, _) = step(&lead.state.pos, station_az, station_m);
            let (pos, state, change) = if w.rng.random::<f64>() < f.joining_fraction {
                let behind = lead.state.heading
                    + std::f64::consts::PI
                    + (2.0 * w.rng.random::<f64>() - 1.0) * 70f64.to_radians();
                let (start, _) = step(&station, behind, uni(&mut w.rng, f.join_distance_nm) * NM);
                let closing_mps = uni(&mut w.rng, f.closing_speed_mps);
                let st = MemberState::Joining {
                    closing_mps,
                    split_after,
                };
                (start, st, FormationChange::Joining)
            } else {
                let st = MemberState::Station {
                    split_left: split_after,
                };
                (station, st, FormationChange::InStation)
            };
            w.state.pos = geo::Geodetic {
                alt_m: (lead.state.pos.alt_m + stack_m).max(50.0),
                ..pos
            };
            w.state.heading = lead.state.heading;
            w.state.speed = lead.state.speed;
            w.ctl = Controls::default();
            w.life_left = w.life_left.max(lead.life_left);
            w.member = Some(Member {
                leader: lead.id,
                station_az,
                station_m,
                stack_m,
                side,
                state,
                leader_turning: false,
            });
            w.refresh();
            self.log(w.id, lead.id, change);
            out.push(w);
        }
        out.insert(0, lead);
        out
    }

    /// The changes due at the start of this second: a wingman whose time
    /// in station is up breaks away (a turn of 30-90 degrees to its side,
    /// then its own plan).
    pub(super) fn formation_changes(&mut self) {
        if self.spec.formations.is_none() {
            return;
        }
        let spec = &self.spec;
        let mut splits = Vec::new();
        for a in &mut self.aircraft {
            let Some(m) = a.member.as_mut() else { continue };
            let MemberState::Station { split_left } = &mut m.state else {
                continue;
            };
            if *split_left > 0 {
                *split_left -= 1;
                continue;
            }
            splits.push((a.id, m.leader));
            let side = m.side;
            a.member = None;
            let delta = (30.0 + 60.0 * a.rng.random::<f64>()).to_radians();
            let wanted = uni(&mut a.rng, spec.turn_rate_deg_s).to_radians();
            (a.horiz, a.horiz_left) = turn_plan(spec, a.state.speed.max(1.0), delta, side, wanted);
            a.vert_left = 0;
        }
        for (id, leader) in splits {
            self.log(id, leader, FormationChange::Split);
        }
    }

    /// Steers every following wingman for the coming second, once the
    /// leaders' controls are set.
    pub(super) fn follow_leaders(&mut self) {
        if self.spec.formations.is_none() {
            return;
        }
        let mut joined = Vec::new();
        for i in 0..self.aircraft.len() {
            let Some(m) = self.aircraft[i].member.filter(|m| m.follows()) else {
                continue;
            };
            // Leaders have smaller ids than their wingmen: already steered.
            let Ok(li) = self.aircraft[..i].binary_search_by_key(&m.leader, |a| a.id) else {
                self.aircraft[i].member = None;
                continue;
            };
            let lead = &self.aircraft[li];
            let next = propagate(&lead.state, &lead.ctl, 1.0);
            let turning = lead.turning();
            let (station, _) = step(&next.pos, m.station_az, m.station_m);
            let w = &self.aircraft[i];
            let mut state = m.state;
            let target = match m.state {
                MemberState::Joining {
                    closing_mps,
                    split_after,
                } => {
                    // The wingman's offset from its station shrinks at
                    // the closing speed; the station moves with the leader.
                    let (now, _) = step(&lead.state.pos, m.station_az, m.station_m);
                    let (gap, back) = geo::geodesic_inverse(&now, &w.state.pos);
                    if gap <= closing_mps {
                        state = MemberState::Station {
                            split_left: split_after,
                        };
                        joined.push((w.id, m.leader));
                        station
                    } else {
                        step(&station, back, gap - closing_mps).0
                    }
                }
                _ => station,
            };
            let (dist, az) = geo::geodesic_inverse(&w.state.pos, &target);
            if !(dist.is_finite() && az.is_finite()) {
                // Not reached for aircraft metres to miles apart; a wingman
                // that cannot be steered flies on alone.
                self.aircraft[i].member = None;
                continue;
            }
            let alt_next = (next.pos.alt_m + m.stack_m).max(50.0);
            let w = &mut self.aircraft[i];
            w.state.heading = az.rem_euclid(std::f64::consts::TAU);
            w.state.speed = dist;
            w.ctl = Controls {
                turn_rate: 0.0,
                accel: 0.0,
                vz: alt_next - w.state.pos.alt_m,
            };
            w.member = Some(Member {
                state,
                leader_turning: turning,
                ..m
            });
            w.refresh_velocity();
        }
        for (id, leader) in joined {
            self.log(id, leader, FormationChange::Joined);
        }
    }

    /// The wingmen of leaders that just left fly on alone.
    pub(super) fn dissolve_formations_of(&mut self, left: &[(Aircraft, Leave)]) {
        for (a, _) in left {
            if let Some(m) = a.member.filter(|m| m.follows()) {
                self.log(a.id, m.leader, FormationChange::Left);
            }
        }
        let gone: Vec<u32> = left
            .iter()
            .filter(|(a, _)| a.origin == Origin::FormationLeader)
            .map(|(a, _)| a.id)
            .collect();
        if gone.is_empty() {
            return;
        }
        let mut freed = Vec::new();
        for a in &mut self.aircraft {
            if let Some(m) = a.member.filter(|m| m.follows() && gone.contains(&m.leader)) {
                a.member = None;
                a.horiz = Horizontal::Straight;
                a.horiz_left = 0;
                a.vert_left = 0;
                freed.push((a.id, m.leader));
            }
        }
        for (id, leader) in freed {
            self.log(id, leader, FormationChange::Dissolved);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::TrafficSim;
    use super::*;
    use crate::sim::scenario::Traffic;

    fn spec(joining: f64) -> Traffic {
        serde_json::from_str(&format!(
            r#"{{"aircraft": 20, "area": {{"center_lat_deg": 50, "center_lon_deg": 9,
                "width_km": 600, "height_km": 500}},
                "formations": {{"count": 8, "joining_fraction": {joining},
                                "split_after_s": [400, 900]}}}}"#
        ))
        .unwrap()
    }

    fn find(t: &TrafficSim, id: u32) -> Option<&Aircraft> {
        t.aircraft.iter().find(|a| a.id == id)
    }

    /// Wingmen in station stay within the spacing of their leader (on the
    /// ground; heights within the stack), fly its speed, and turn with it.
    #[test]
    fn wingmen_keep_station() {
        let sp = spec(0.0);
        let f = sp.formations.clone().unwrap();
        let mut t = TrafficSim::new(&sp, 5);
        let (mut checked, mut turning) = (0, 0);
        for _ in 0..300 {
            t.prepare_second();
            for w in &t.aircraft {
                let Some(m) = w.member.filter(|m| m.follows()) else {
                    continue;
                };
                let lead = find(&t, m.leader).unwrap();
                let (d, _) = geo::geodesic_inverse(&lead.state.pos, &w.state.pos);
                assert!(
                    d > f.spacing_nm[0] * NM - 1.0 && d < f.spacing_nm[1] * NM + 1.0,
                    "wingman {} at {d} m from its leader",
                    w.id
                );
                let dh = w.state.pos.alt_m - lead.state.pos.alt_m;
                assert!(dh.abs() <= f.stack_m + 1e-6 || w.state.pos.alt_m <= 50.0);
                let dv = (w.state.speed - lead.state.speed).abs();
                assert!(dv < 0.05 * lead.state.speed + 15.0, "speeds {dv}");
                assert_eq!(w.turning(), lead.turning());
                turning += usize::from(w.turning());
                checked += 1;
            }
            t.advance();
        }
        assert!(checked > 2000 && turning > 50, "{checked} {turning}");
    }

    /// Joining wingmen close at their speed and reach the station; wingmen
    /// split off after their time and leave the formation behind.
    #[test]
    fn wingmen_join_and_split() {
        let sp = spec(1.0);
        let f = sp.formations.clone().unwrap();
        let mut t = TrafficSim::new(&sp, 8);
        let joining: Vec<u32> = t
            .formation_events
            .iter()
            .filter(|e| e.change == FormationChange::Joining)
            .map(|e| e.aircraft)
            .collect();
        assert!(joining.len() >= 8, "{:?}", t.formation_events);
        let mut split_at: Vec<(u32, u32, u32)> = Vec::new();
        for k in 0..1500u32 {
            t.prepare_second();
            for e in t.formation_events.iter().filter(|e| e.time_s == k) {
                if e.change == FormationChange::Split {
                    split_at.push((e.aircraft, e.formation, k));
                }
            }
            // Ten minutes after a split the two are far apart.
            for &(w, l, at) in &split_at {
                if k == at + 600 {
                    if let (Some(w), Some(l)) = (find(&t, w), find(&t, l)) {
                        let (d, _) = geo::geodesic_inverse(&l.state.pos, &w.state.pos);
                        assert!(d > 3.0 * f.spacing_nm[1] * NM, "{d} m after the split");
                    }
                }
            }
            t.advance();
        }
        let ev = &t.formation_events;
        for id in &joining {
            let joined = ev
                .iter()
                .find(|e| e.aircraft == *id && e.change == FormationChange::Joined);
            let dissolved = ev
                .iter()
                .any(|e| e.aircraft == *id && e.change == FormationChange::Dissolved);
            // At most 8 NM at 15 m/s or more: within 1000 s.
            assert!(
                joined.is_some_and(|e| e.time_s <= 1000) || dissolved,
                "wingman {id}: {ev:?}"
            );
        }
        assert!(!split_at.is_empty());
        assert!(ev.windows(2).all(|w| w[0].time_s <= w[1].time_s));
        // Formations are replaced as their leaders leave.
        let formations = ev
            .iter()
            .filter(|e| e.change == FormationChange::Leads)
            .count();
        assert!(formations > 8, "{formations}");
    }

    #[test]
    fn formations_are_reproducible() {
        let sp = spec(0.5);
        let mut a = TrafficSim::new(&sp, 2);
        let mut b = TrafficSim::new(&sp, 2);
        for _ in 0..400 {
            a.prepare_second();
            b.prepare_second();
            a.advance();
            b.advance();
        }
        assert_eq!(a.formation_events, b.formation_events);
        for (x, y) in a.aircraft.iter().zip(&b.aircraft) {
            assert_eq!(x.state, y.state);
        }
    }
}
