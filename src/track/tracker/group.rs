//! Group tracking: how many aircraft one track holds, read off the
//! detections per sensor scan that fall in its gate (the plot it is
//! assigned and the plots gated out of it), and the split of a group when
//! a member leaves the gate. Owns the per-track counter and the split
//! rule; must not decide associations (the batch's assignment does).
//!
//! A single aircraft gives one detection per scan in which it is seen,
//! plus the odd split plot or nearby clutter; n aircraft in one gate give
//! up to n. The mean over the detected scans of every contributing sensor
//! estimates n times the detection probability, given that some member
//! is seen: 1.8 for two aircraft at Pd 0.9, 1.2 for one with a residual
//! second-detection probability of 0.2. The enter and leave thresholds
//! sit between the two with a hysteresis, so an isolated target's
//! residual second plots neither make a group nor start a track (they are
//! gated out of it).

#[allow(unused_imports)]
use super::*;
use crate::track::config::GroupConfig;

/// The most scans per sensor a counter keeps (`group_window_scans` is
/// validated against it).
const MAX_GROUP_WINDOW: usize = 32;

/// One sensor's scans of one track: the open scan and the closed ones'
/// detection counts (a ring, newest at `next - 1`).
#[derive(Debug, Clone, PartialEq)]
struct SensorScans {
    sensor: SensorIdx,
    scan_start_ns: i64,
    current: u8,
    history: [u8; MAX_GROUP_WINDOW],
    len: u8,
    next: u8,
}

impl SensorScans {
    /// (detections, detected scans) over its closed scans.
    fn totals(&self) -> (u32, u32) {
        let sum = self.history[..self.len as usize]
            .iter()
            .map(|&c| u32::from(c))
            .sum();
        (sum, u32::from(self.len))
    }
}

/// A track's detections per scan and the group size they give.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct GroupCounter {
    /// Sorted by sensor.
    sensors: Vec<SensorScans>,
    size: u8,
}

impl Default for GroupCounter {
    fn default() -> Self {
        GroupCounter {
            sensors: Vec::new(),
            size: 1,
        }
    }
}

impl GroupCounter {
    /// Aircraft the track is estimated to hold (1 until the evidence says
    /// more).
    pub(super) fn size(&self) -> u8 {
        self.size
    }

    /// One detection of the track by `sensor` at `time_ns`. Plots of one
    /// sensor less than half its scan period after the scan's first
    /// detection belong to that scan. When a scan closes the size is
    /// estimated again.
    pub(super) fn detect(
        &mut self,
        sensor: SensorIdx,
        time_ns: i64,
        scan_s: f64,
        cfg: &GroupConfig,
    ) {
        let window = (cfg.group_window_scans as usize).clamp(1, MAX_GROUP_WINDOW);
        let k = match self.sensors.binary_search_by_key(&sensor, |s| s.sensor) {
            Ok(k) => k,
            Err(k) => {
                self.sensors.insert(
                    k,
                    SensorScans {
                        sensor,
                        scan_start_ns: time_ns,
                        current: 1,
                        history: [0; MAX_GROUP_WINDOW],
                        len: 0,
                        next: 0,
                    },
                );
                return;
            }
        };
        let s = &mut self.sensors[k];
        if ((time_ns - s.scan_start_ns) as f64 * 1e-9) < 0.5 * scan_s {
            s.current = s.current.saturating_add(1);
            return;
        }
        s.history[s.next as usize] = s.current;
        s.next = ((s.next as usize + 1) % window) as u8;
        s.len = (s.len as usize + 1).min(window) as u8;
        s.scan_start_ns = time_ns;
        s.current = 1;
        self.estimate(cfg);
    }

    /// (detections, detected scans) over the closed scans of every sensor.
    #[cfg(test)]
    fn totals(&self) -> (u32, u32) {
        self.sensors.iter().fold((0, 0), |(d, n), s| {
            let (sd, sn) = s.totals();
            (d + sd, n + sn)
        })
    }

    /// The size the sensor that resolves the group best gives: a primary
    /// radar merges two echoes within its pulse length and beam width, so
    /// a pair flying abreast of one sensor is one plot to it and two to a
    /// sensor seeing them in trail. Sensors with fewer than
    /// `group_min_scans` closed scans do not vote; without any the size
    /// stays as it is.
    fn estimate(&mut self, cfg: &GroupConfig) {
        let threshold = if self.size > 1 {
            cfg.group_leave_mean
        } else {
            cfg.group_enter_mean
        };
        let mut voted = false;
        let mut size = 1u8;
        for s in &self.sensors {
            let (d, n) = s.totals();
            if n < cfg.group_min_scans.max(1) {
                continue;
            }
            voted = true;
            let mean = f64::from(d) / f64::from(n);
            if mean > threshold {
                size = size.max((mean / cfg.group_pd).round().clamp(2.0, 255.0) as u8);
            }
        }
        if voted {
            self.size = size;
        }
    }

    /// A member left as a track of its own: one aircraft fewer, and the
    /// scans counted so far (which included it) no longer count.
    pub(super) fn split(&mut self) {
        self.size = self.size.saturating_sub(1).max(1);
        for s in &mut self.sensors {
            s.len = 0;
            s.next = 0;
        }
    }
}

impl Tracker {
    /// One detection of track `id` by the plot: assigned to it or gated
    /// out of it.
    pub(super) fn count_detection(&mut self, id: u64, cp: &CorrectedPlot) {
        let scan_s = self.geo.sensors[cp.plot.sensor as usize].scan_period_s;
        if let Some(tr) = self.tracks.get_mut(&id) {
            tr.group
                .detect(cp.plot.sensor, cp.time_ns, scan_s, &self.cfg.group);
            let size = tr.group.size();
            self.note_group_size(id, size);
        }
    }

    /// Keeps `group_tracks` the set of live tracks holding a group.
    fn note_group_size(&mut self, id: u64, size: u8) {
        if size > 1 {
            self.group_tracks.insert(id);
        } else {
            self.group_tracks.remove(&id);
        }
    }

    /// The confirmed group track (two or more aircraft) whose straight-line
    /// prediction is nearest the plane position `xy` at `now_ns`, within
    /// `group_split_radius_m`: a plot there that no gate took is most
    /// likely a member leaving the group.
    pub(super) fn group_parent(&mut self, xy: &Vector2<f64>, now_ns: i64) -> Option<u64> {
        let radius = self.cfg.group.group_split_radius_m;
        if self.cfg.group.confirm_m_split == 0 {
            return None;
        }
        // Group tracks are few: walking them beats a grid query for every
        // plot that starts a track (clutter, mostly).
        let mut best: Option<(f64, u64)> = None;
        for &id in &self.group_tracks {
            let tr = &self.tracks[&id];
            if !tr.confirmed {
                continue;
            }
            let dt = ((now_ns - tr.time_ns) as f64 * 1e-9).max(0.0);
            let d = (line_at(&tr.xc, dt) - xy).norm();
            if d <= radius && best.is_none_or(|(bd, bid)| (d, id) < (bd, bid)) {
                best = Some((d, id));
            }
        }
        best.map(|(_, id)| id)
    }

    /// A track split off a group was confirmed: its parent holds one
    /// aircraft fewer.
    pub(super) fn settle_split(&mut self, id: u64) {
        let Some(parent) = self.tracks.get(&id).and_then(|t| t.split_from) else {
            return;
        };
        if let Some(p) = self.tracks.get_mut(&parent) {
            p.group.split();
            let size = p.group.size();
            self.note_group_size(parent, size);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> GroupConfig {
        GroupConfig::default()
    }

    /// Scans of 4 s by one sensor; `extra(k)` says whether scan k has a
    /// second detection.
    fn run(scans: usize, extra: impl Fn(usize) -> bool) -> Vec<u8> {
        let c = cfg();
        let mut g = GroupCounter::default();
        let mut sizes = Vec::new();
        for k in 0..scans {
            let t = k as i64 * 4_000_000_000;
            g.detect(0, t, 4.0, &c);
            if extra(k) {
                g.detect(0, t + 3_000_000, 4.0, &c);
            }
            sizes.push(g.size());
        }
        sizes
    }

    #[test]
    fn two_detections_a_scan_make_a_group_of_two_after_the_minimum_scans() {
        let sizes = run(40, |_| true);
        let c = cfg();
        // The first scan closes when the second starts.
        let first = sizes.iter().position(|&s| s == 2).expect("a group");
        assert_eq!(first, c.group_min_scans as usize);
        assert!(sizes[first..].iter().all(|&s| s == 2));
    }

    #[test]
    fn an_isolated_target_with_residual_second_detections_stays_one() {
        // A deterministic 1-in-5 second detection: a mean of 1.2.
        let sizes = run(400, |k| k % 5 == 2);
        assert!(sizes.iter().all(|&s| s == 1), "{sizes:?}");
    }

    #[test]
    fn random_residual_second_detections_at_0_2_almost_never_make_a_group() {
        // xorshift64*: a fixed stream, no dependency.
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut uniform = move || {
            state ^= state >> 12;
            state ^= state << 25;
            state ^= state >> 27;
            (state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
        };
        let draws: Vec<bool> = (0..20_000).map(|_| uniform() < 0.2).collect();
        let sizes = run(draws.len(), |k| draws[k]);
        let grouped = sizes.iter().filter(|&&s| s > 1).count();
        // One sensor's 16-scan window passes a mean of 1.5 with 9 or more
        // second detections: a binomial tail of about 1e-3.
        assert!(grouped * 200 < sizes.len(), "{grouped} of {}", sizes.len());
    }

    #[test]
    fn a_group_whose_member_leaves_the_gate_becomes_one_again() {
        let sizes = run(80, |k| k < 40);
        assert_eq!(sizes[39], 2);
        assert_eq!(*sizes.last().unwrap(), 1);
    }

    #[test]
    fn three_aircraft_at_pd_0_9_are_three() {
        let c = cfg();
        let mut g = GroupCounter::default();
        for k in 0..40i64 {
            let t = k * 4_000_000_000;
            // 2.7 detections a scan on average: 3, 3, 2 repeating.
            let n = if k % 3 == 2 { 2 } else { 3 };
            for j in 0..n {
                g.detect(0, t + j, 4.0, &c);
            }
        }
        assert_eq!(g.size(), 3);
    }

    #[test]
    fn sensors_count_their_own_scans() {
        let c = cfg();
        let mut g = GroupCounter::default();
        // Two sensors, 4 s and 6 s, each seeing both members every scan,
        // their detections interleaved in time.
        for k in 0..30i64 {
            g.detect(0, k * 4_000_000_000, 4.0, &c);
            g.detect(1, k * 6_000_000_000 + 1_000_000_000, 6.0, &c);
            g.detect(0, k * 4_000_000_000 + 1_000, 4.0, &c);
            g.detect(1, k * 6_000_000_000 + 1_000_001_000, 6.0, &c);
        }
        assert_eq!(g.size(), 2);
        let (d, n) = g.totals();
        assert_eq!(d, 2 * n);
    }

    #[test]
    fn a_split_takes_one_off_and_restarts_the_count() {
        let c = cfg();
        let mut g = GroupCounter::default();
        for k in 0..20i64 {
            for j in 0..3 {
                g.detect(0, k * 4_000_000_000 + j, 4.0, &c);
            }
        }
        assert_eq!(g.size(), 3);
        g.split();
        assert_eq!(g.size(), 2);
        assert_eq!(g.totals(), (0, 0));
        g.split();
        g.split();
        assert_eq!(g.size(), 1);
    }

    mod in_the_tracker {
        use super::super::*;
        use crate::track::tracker::test_support::*;

        /// 200 m abeam of `Flight::cruise` (which flies north-east).
        fn abeam(f: &Flight, t: f64, extra_m: f64) -> Vector2<f64> {
            let side = Vector2::new(1.0, -1.0) / 2f64.sqrt();
            f.at(t) + side * (200.0 + extra_m)
        }

        /// A primary track on the leader, with a wingman's plot in every
        /// scan's batch from `pair_from` on; returns the bench and the times.
        fn pair(scans_n: usize, pair_from: usize) -> (Bench, Flight, Vec<f64>) {
            let mut b = Bench::new(one_sensor(), TrackerConfig::default());
            let f = Flight::cruise();
            let times = scans(0.5, 4.0, scans_n);
            for (k, &t) in times.iter().enumerate() {
                let lead = primary(b.plot(0, t, f.at(t)));
                if k >= pair_from {
                    let wing = primary(b.plot(0, t, abeam(&f, t, 0.0)));
                    b.feed(&[lead, wing]);
                } else {
                    b.feed(&[lead]);
                }
            }
            (b, f, times)
        }

        #[test]
        fn a_wingman_inside_the_gate_makes_the_track_a_group_of_two() {
            let (b, _, _) = pair(30, 0);
            assert_eq!(b.tracker.live_tracks(), 1, "the wingman starts no track");
            let t = b.track(1);
            assert!(t.confirmed);
            assert_eq!(t.group.size(), 2);
            let last = b.sink.tracks.last().expect("rows");
            assert_eq!(last.group_size, 2);
            let obs = b.fb.observations.last().expect("observations");
            assert!(
                obs.group,
                "a group's deviations stay out of the bias control"
            );
            // Before the group was known its rows said 1.
            assert_eq!(b.sink.tracks[0].group_size, 1);
        }

        #[test]
        fn residual_second_plots_of_an_isolated_target_make_neither_group_nor_track() {
            let mut b = Bench::new(one_sensor(), TrackerConfig::default());
            let f = Flight::cruise();
            for (k, &t) in scans(0.5, 4.0, 100).iter().enumerate() {
                let lead = primary(b.plot(0, t, f.at(t)));
                if k % 5 == 3 {
                    let split = primary(b.plot(0, t, abeam(&f, t, -80.0)));
                    b.feed(&[lead, split]);
                } else {
                    b.feed(&[lead]);
                }
            }
            assert_eq!(b.tracker.live_tracks(), 1);
            assert!(b.sink.tracks.iter().all(|r| r.group_size == 1));
        }

        #[test]
        fn a_wingman_leaving_the_gate_splits_off_and_confirms_on_its_second_hit() {
            let (mut b, f, times) = pair(24, 0);
            assert_eq!(b.track(1).group.size(), 2);
            let t_last = *times.last().unwrap();
            // The wingman turns away at 100 m/s across the track.
            let mut child = None;
            for k in 1..=6 {
                let t = t_last + 4.0 * k as f64;
                let lead = primary(b.plot(0, t, f.at(t)));
                let wing = primary(b.plot(0, t, abeam(&f, t, 400.0 * k as f64)));
                b.feed(&[lead, wing]);
                if let Some(id) = (2..b.tracker.next_id).find(|id| b.is_live(*id)) {
                    child.get_or_insert((id, k));
                    if b.track(id).confirmed {
                        let (_, k0) = child.unwrap();
                        assert!(k - k0 <= 1, "confirmed {} scans after it started", k - k0);
                        assert_eq!(b.track(1).group.size(), 1, "the parent holds one");
                        return;
                    }
                }
            }
            panic!("no split-off track confirmed: {child:?}");
        }

        #[test]
        fn without_the_split_rule_the_split_off_needs_the_primary_m_of_n() {
            let cfg = TrackerConfig {
                group: GroupConfig {
                    confirm_m_split: 0,
                    ..GroupConfig::default()
                },
                ..TrackerConfig::default()
            };
            let mut b = Bench::new(one_sensor(), cfg);
            let f = Flight::cruise();
            let times = scans(0.5, 4.0, 24);
            for &t in &times {
                let lead = primary(b.plot(0, t, f.at(t)));
                let wing = primary(b.plot(0, t, abeam(&f, t, 0.0)));
                b.feed(&[lead, wing]);
            }
            let t_last = *times.last().unwrap();
            for k in 1..=3 {
                let t = t_last + 4.0 * k as f64;
                let lead = primary(b.plot(0, t, f.at(t)));
                let wing = primary(b.plot(0, t, abeam(&f, t, 400.0 * k as f64)));
                b.feed(&[lead, wing]);
            }
            let confirmed = (2..b.tracker.next_id)
                .filter(|id| b.is_live(*id) && b.track(*id).confirmed)
                .count();
            assert_eq!(confirmed, 0);
        }
    }
}
