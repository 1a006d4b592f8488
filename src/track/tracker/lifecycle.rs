//! Lifecycle: the spatial index's entries, scheduled deletion checks,
//! duplicate merging, deletion and the end of the replay.

#[allow(unused_imports)]
use super::*;

impl Tracker {
    /// `sigma_bound` of `tr`'s prediction `dt_s` ahead.
    pub(super) fn sigma_bound(&self, tr: &Track, dt_s: f64) -> f64 {
        sigma_bound(tr.sig_pos, tr.sig_vel, self.cfg.gate.q_maneuver, dt_s)
    }

    /// Registers `tr` in the spatial index for plots up to `horizon_s`
    /// after `from_ns`: a disc that covers the association pre-gate's track
    /// part (centre on the straight-line extrapolation, radius from
    /// `sigma_bound`) at every time in that window; the plot's own extent
    /// is added at query time. A plot the pre-gate passes therefore always
    /// finds the track, without predicting it.
    pub(super) fn index_track(&mut self, id: u64, from_ns: i64, horizon_s: f64) {
        let Some(tr) = self.tracks.get(&id) else {
            return;
        };
        let dt0 = ((from_ns - tr.time_ns) as f64 * 1e-9).max(0.0);
        let mid = dt0 + 0.5 * horizon_s;
        let end = dt0 + horizon_s;
        let r = 0.5 * speed_of(&tr.xc) * horizon_s
            + self.cfg.gate.gate_chi2.sqrt() * self.sigma_bound(tr, end)
            // The pre-gate's fixed allowance and a metre for rounding.
            + 51.0;
        let c = line_at(&tr.xc, mid);
        self.grid.insert_disc(id, c[0], c[1], r);
    }

    /// Indexes a track just started or updated at `t_ns` until the next
    /// rebuild of the index.
    pub(super) fn index_until_rebuild(&mut self, id: u64, t_ns: i64) {
        let left = if self.next_index_ns == i64::MIN {
            // Before the first maintenance, which comes within a second of
            // the first plot.
            1.0
        } else {
            self.next_index_ns.saturating_sub(t_ns).max(0) as f64 * 1e-9
        };
        self.index_track(id, t_ns, left + self.batch_slack_s);
    }

    /// A lower bound of the first maintenance tick after `now_ns` at which
    /// `tr`, not updated meanwhile, could be deleted: every deletion
    /// condition is a step function of time (coasting limit, each sensor's
    /// expiry and miss count) except coverage, which can change no sooner
    /// than the straight line reaches a sensor's range limit, and vagueness,
    /// whose sigma bound grows monotonically. Event times are taken a
    /// millisecond early against rounding; a check that finds nothing just
    /// schedules the next.
    pub(super) fn next_check(
        &self,
        tr: &Track,
        now_ns: i64,
        xy: &Vector2<f64>,
        over_bound: bool,
    ) -> i64 {
        const EARLY_NS: f64 = 1e6;
        let soon = now_ns.saturating_add(1);
        if over_bound {
            // Vague unless the exact prediction says otherwise: every tick.
            return soon;
        }
        let t0 = tr.time_ns as f64;
        let max_coast = self.cfg.lifecycle.max_coast_s;
        let mut next = t0 + max_coast * 1e9;
        let k = self.cfg.lifecycle.delete_misses as f64;
        let speed = speed_of(&tr.xc);
        for &(s, last) in &tr.sensors {
            let info = &self.geo.sensors[s as usize];
            let scan = info.scan_period_s;
            let expiry = last as f64 + (k + 0.5) * scan * 1e9;
            if lapsed(now_ns, last, scan, k) {
                continue; // for good (without an update)
            }
            next = next.min(expiry);
            if let Some(maxr) = info.max_range_m {
                let d = (xy - info.geom.site_xy).norm();
                if speed > 0.0 {
                    next = next.min(now_ns as f64 + (d - maxr).abs() / speed * 1e9);
                }
            }
            let step = (miss_phase(now_ns, tr.time_ns, scan).floor() + 1.0).max(1.0);
            next = next.min(t0 + (step + 0.5) * scan * 1e9);
        }
        // Vagueness: the first dt at which the bound passes the limit.
        let limit = self.cfg.lifecycle.max_position_sigma_m;
        if self.sigma_bound(tr, max_coast) > limit {
            let (mut lo, mut hi) = (((now_ns - tr.time_ns) as f64 * 1e-9).max(0.0), max_coast);
            for _ in 0..40 {
                let mid = 0.5 * (lo + hi);
                if self.sigma_bound(tr, mid) > limit {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            next = next.min(t0 + lo * 1e9);
        }
        let next = next - EARLY_NS;
        if next.is_finite() && next > now_ns as f64 {
            (next as i64).max(soon)
        } else {
            soon
        }
    }

    /// Once a second of plot time: deletes tracks that missed too many
    /// expected detections (or coasted too long), rebuilds the spatial index
    /// for the next second, and merges duplicates.
    ///
    /// Nothing here needs a full IMM prediction of every track (which was
    /// most of the replay's filter arithmetic: ~6 k live tracks predicted
    /// every second against ~1 k plots): coverage is judged at the
    /// straight-line extrapolation, vagueness through the pre-gate's sigma
    /// bound (predicting only when the bound exceeds the limit), the index
    /// from that bound, and duplicates are predicted only for pairs close
    /// enough to be one.
    pub fn maintain(&mut self, now_ns: i64, out: &mut Outputs<'_>) -> Result<(), SinkError> {
        let max_coast_ns = (self.cfg.lifecycle.max_coast_s * 1e9) as i64;
        let max_sigma = self.cfg.lifecycle.max_position_sigma_m;
        // Only the tracks whose deletion could be due (see `next_check`),
        // in id order as a pass over all of them would take them.
        let mut due = std::mem::take(&mut self.ids);
        due.clear();
        if self.maintenance == Maintenance::Exhaustive {
            due.extend(self.tracks.keys().copied());
        }
        while let Some(&Reverse((t, id))) = self.checks.peek() {
            if t > now_ns {
                break;
            }
            self.checks.pop();
            if self.tracks.get(&id).is_some_and(|tr| tr.check_ns == t) {
                due.push(id);
            }
        }
        due.sort_unstable();
        due.dedup();
        let mut doomed = Vec::new();
        for &id in &due {
            let tr = &self.tracks[&id];
            let dt = ((now_ns - tr.time_ns) as f64 * 1e-9).max(0.0);
            let xy = line_at(&tr.xc, dt);
            let (m, any) = self.misses(tr, now_ns, &xy);
            let bound = self.sigma_bound(tr, dt);
            // A NaN bound also takes the exact path.
            let vague = (bound > max_sigma || bound.is_nan()) && {
                let p = tr.imm.predict(dt, &self.params);
                let sp = lambda_max(&pos_cov(&p.pc)).sqrt();
                sp.is_nan() || sp > max_sigma
            };
            let redundant = self.cfg.lifecycle.delete_redundant_batches;
            let dead = now_ns - tr.time_ns > max_coast_ns
                || vague
                || !any
                || (tr.confirmed && redundant > 0 && tr.starved >= redundant)
                || if tr.confirmed {
                    m >= self.cfg.lifecycle.delete_misses
                } else {
                    let n = if tr.secondary {
                        self.cfg.lifecycle.confirm_n
                    } else {
                        self.cfg.lifecycle.confirm_n_primary
                    };
                    tr.hits + tr.missed_before + m >= n
                };
            if dead {
                doomed.push(id);
            } else {
                let next = self.next_check(tr, now_ns, &xy, bound > max_sigma);
                self.tracks.get_mut(&id).expect("live").check_ns = next;
                self.checks.push(Reverse((next, id)));
            }
        }
        self.ids = due;
        for id in doomed {
            self.delete(id, false, out)?;
        }
        if now_ns >= self.next_index_ns {
            // Every INDEX_REBUILD_S: entries then cover that long, and a
            // track started or updated in between adds its own entry
            // (`index_until_rebuild`). Rebuilding every second was a tenth
            // of the replay's time.
            let every_s = if self.maintenance == Maintenance::Exhaustive {
                1.0
            } else {
                INDEX_REBUILD_S
            };
            self.next_index_ns = now_ns + (every_s * 1e9) as i64;
            self.grid.clear();
            let mut ids = std::mem::take(&mut self.ids);
            ids.clear();
            ids.extend(self.tracks.keys().copied());
            let horizon = every_s + self.batch_slack_s;
            for &id in &ids {
                self.index_track(id, now_ns, horizon);
            }
            self.ids = ids;
        }
        self.merge_duplicates(now_ns, out)
    }

    /// After a batch's assignment: each confirmed track that gated a plot
    /// which went to another confirmed track, and got none itself, has
    /// been starved once more; it is checked at the next maintenance.
    pub(super) fn mark_starved(
        &mut self,
        assignment: &[Option<usize>],
        cols: &[u64],
        edges: &[Edge],
    ) {
        if self.cfg.lifecycle.delete_redundant_batches == 0 {
            return;
        }
        let mut fed = vec![false; cols.len()];
        let mut taken_by_confirmed = vec![false; assignment.len()];
        for (i, a) in assignment.iter().enumerate() {
            if let Some(k) = *a {
                let col = edges[k].track;
                fed[col] = true;
                taken_by_confirmed[i] = self.tracks.get(&cols[col]).is_some_and(|t| t.confirmed);
            }
        }
        let mut starved = vec![false; cols.len()];
        for e in edges {
            if !fed[e.track] && taken_by_confirmed[e.plot] {
                starved[e.track] = true;
            }
        }
        for (col, &s) in starved.iter().enumerate() {
            if !s {
                continue;
            }
            let id = cols[col];
            let Some(tr) = self.tracks.get_mut(&id) else {
                continue;
            };
            if !tr.confirmed {
                continue;
            }
            tr.starved += 1;
            if tr.check_ns != CHECK_NEXT_TICK {
                tr.check_ns = CHECK_NEXT_TICK;
                self.checks.push(Reverse((CHECK_NEXT_TICK, id)));
            }
        }
    }

    /// Marks confirmed tracks whose predictions at `now_ns` are within
    /// `merge_chi2` of an older confirmed track (codes not conflicting), and
    /// merges those that were so on `merge_checks` checks in a row. Pairs
    /// are found through an index of the confirmed tracks' straight-line
    /// positions, each with a reach that bounds how far its prediction can
    /// be from there and still pass: the marginal position distance never
    /// exceeds the joint one, so |d_pos| < sqrt(chi2) (sigma_a + sigma_b),
    /// and the IMM mean departs from the straight line by at most
    /// speed x turn rate x dt^2 / 2 (turn rates up to `MERGE_TURN_RATE`).
    pub(super) fn merge_duplicates(
        &mut self,
        now_ns: i64,
        out: &mut Outputs<'_>,
    ) -> Result<(), SinkError> {
        /// rad/s: 6 deg/s, twice a standard-rate turn.
        const MERGE_TURN_RATE: f64 = 0.105;
        let chi = self.cfg.lifecycle.merge_chi2.sqrt();
        // Confirmed tracks in id order: (id, straight-line position, reach).
        let mut conf: Vec<(u64, Vector2<f64>, f64)> = Vec::new();
        let q = self.cfg.gate.q_maneuver;
        for (&id, c) in &self.confirmed {
            let dt = ((now_ns - c.time_ns) as f64 * 1e-9).max(0.0);
            let reach = chi * sigma_bound(c.sig_pos, c.sig_vel, q, dt)
                + 0.5 * speed_of(&c.xc) * MERGE_TURN_RATE * dt * dt
                + 100.0;
            conf.push((id, line_at(&c.xc, dt), reach));
        }
        self.merge_grid.clear();
        for &(id, xy, r) in &conf {
            self.merge_grid.insert_disc(id, xy[0], xy[1], r);
        }
        // Exact predictions, made once per track and only for close pairs.
        let mut predicted: Vec<Option<(Vector4<f64>, Matrix4<f64>)>> = vec![None; conf.len()];
        let params = self.params;
        let predict = |tr: &Track| {
            let p = tr.imm.predict((now_ns - tr.time_ns) as f64 * 1e-9, &params);
            (p.xc, p.pc)
        };
        let mut found: BTreeMap<u64, u64> = BTreeMap::new(); // younger -> older
        let mut cands = std::mem::take(&mut self.cands);
        for (ia, &(a_id, pa_lin, ra)) in conf.iter().enumerate() {
            let a = &self.confirmed[&a_id];
            self.merge_grid.query(pa_lin[0], pa_lin[1], ra, &mut cands);
            for &b_id in cands.iter().filter(|&&b| b > a_id) {
                if found.contains_key(&b_id) {
                    continue;
                }
                let b = &self.confirmed[&b_id];
                if codes_differ((a.mode_s, a.mode3a), (b.mode_s, b.mode3a)) {
                    continue;
                }
                let ib = conf
                    .binary_search_by_key(&b_id, |c| c.0)
                    .expect("indexed tracks are confirmed and live");
                let (_, pb_lin, rb) = conf[ib];
                if (pa_lin - pb_lin).norm() >= ra + rb {
                    continue;
                }
                let (xa, pa) = *predicted[ia].get_or_insert_with(|| predict(&self.tracks[&a_id]));
                let (xb, pb) = *predicted[ib].get_or_insert_with(|| predict(&self.tracks[&b_id]));
                let d = xa - xb;
                let Some(inv) = (pa + pb).try_inverse() else {
                    continue;
                };
                let d2 = (d.transpose() * inv * d)[(0, 0)];
                if d2 < self.cfg.lifecycle.merge_chi2 {
                    found.insert(b_id, a_id);
                }
            }
        }
        self.cands = cands;
        let mut merged = Vec::new();
        // Only confirmed tracks are ever found (or marked) as duplicates.
        for (&id, tr) in self.confirmed.iter_mut() {
            match found.get(&id) {
                Some(&older) => {
                    let n = match tr.dup {
                        Some((o, n)) if o == older => n + 1,
                        _ => 1,
                    };
                    tr.dup = Some((older, n));
                    if n >= self.cfg.lifecycle.merge_checks {
                        merged.push(id);
                    }
                }
                None => tr.dup = None,
            }
        }
        for id in merged {
            self.delete(id, true, out)?;
        }
        Ok(())
    }

    pub(super) fn delete(
        &mut self,
        id: u64,
        merged: bool,
        out: &mut Outputs<'_>,
    ) -> Result<(), SinkError> {
        let confirmed = match self.tracks.get(&id) {
            Some(t) => t.confirmed,
            None => return Ok(()),
        };
        self.flush_pending(id, if confirmed { None } else { Some(()) }, out)?;
        self.tracks.remove(&id);
        self.confirmed.remove(&id);
        self.group_tracks.remove(&id);
        if merged {
            self.counts.merged_tracks += 1;
        } else {
            self.counts.deleted_tracks += 1;
        }
        out.feedback.track_ended(id);
        Ok(())
    }

    /// End of the data: every live track ends; a tentative track's rows are
    /// written as they are (unresolved, not proven clutter).
    pub fn finish(&mut self, out: &mut Outputs<'_>) -> Result<(), SinkError> {
        let ids: Vec<u64> = self.tracks.keys().copied().collect();
        for id in ids {
            self.flush_pending(id, None, out)?;
            self.tracks.remove(&id);
            self.confirmed.remove(&id);
            out.feedback.track_ended(id);
        }
        self.group_tracks.clear();
        Ok(())
    }
}

/// Deletion of confirmed tracks by missed detections and coasting,
/// duplicate merging, and the end of the replay.
#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::tracker::test_support::*;

    const S: i64 = 1_000_000_000;

    #[test]
    fn confirmed_track_is_deleted_after_delete_misses() {
        // Last plot at 20.5 s, 4 s scan: miss k counts at 20.5 + 4 (k + 0.5).
        for maintenance in [Maintenance::Scheduled, Maintenance::Exhaustive] {
            for (delete_misses, alive_s, dead_s) in [(3, 34.0, 35.0), (5, 42.0, 43.0)] {
                let mut cfg = TrackerConfig::default();
                cfg.lifecycle.delete_misses = delete_misses;
                let (mut b, _) = established_with(cfg, maintenance);
                let what = format!("{delete_misses} misses, {maintenance:?}");
                b.tick_until_s(alive_s);
                assert!(b.is_live(1), "{what}");
                b.tick_until_s(dead_s);
                assert!(!b.is_live(1), "{what}");
                assert_eq!(b.fb.ended, vec![(1, T0_NS + dead_s as i64 * S)], "{what}");
                assert_eq!(b.tracker.counts.deleted_tracks, 1);
                assert_eq!(b.tracker.counts.merged_tracks, 0);
                assert!(!b.tracker.confirmed.contains_key(&1));
            }
        }
    }

    /// A confirmed track 400 m beyond track 1, too far to be merged as
    /// its duplicate but close enough to gate track 1's plots, which all go
    /// to track 1: with `delete_redundant_batches` it goes after that many
    /// starved batches, without it only by its misses.
    #[test]
    fn a_starved_redundant_track_is_deleted_after_delete_redundant_batches() {
        let run = |redundant: u32| {
            let mut cfg = TrackerConfig::default();
            cfg.lifecycle.delete_redundant_batches = redundant;
            let (mut b, f) = established(cfg);
            let mut twin = b.track(1).clone();
            // Along the radar's line of sight, where the gate's range
            // margin is widest.
            let side = Vector2::new(twin.xc[0], twin.xc[1]).normalize() * 400.0;
            twin.imm = Imm::new(
                Vector4::new(
                    twin.xc[0] + side[0],
                    twin.xc[1] + side[1],
                    twin.xc[2],
                    twin.xc[3],
                ),
                twin.imm.combined().1,
                [0.5, 0.5],
                &b.tracker.params,
            );
            (twin.xc, twin.sig_pos, twin.sig_vel) = summary_of(&twin.imm);
            twin.mode_s = None;
            twin.mode3a = None;
            let now = twin.time_ns;
            b.tracker.tracks.insert(2, twin);
            b.tracker.next_id = 3;
            let summary = ConfirmedSummary::of(b.track(2), None);
            b.tracker.confirmed.insert(2, summary);
            b.tracker.index_until_rebuild(2, now);
            // Its deletion check, as every new track has.
            b.tracker.tracks.get_mut(&2).unwrap().check_ns = CHECK_NEXT_TICK;
            b.tracker.checks.push(Reverse((CHECK_NEXT_TICK, 2)));
            let mut gone_after = None;
            for k in 0..3 {
                let t = 24.5 + 4.0 * k as f64;
                let cp = primary(b.plot(0, t, f.at(t)));
                if b.is_live(2) {
                    assert!(
                        b.d2(2, &cp) < b.tracker.cfg.gate.gate_chi2,
                        "the twin gates it"
                    );
                }
                b.feed(&[cp]);
                b.tick_until_s(t + 1.0);
                if gone_after.is_none() && !b.is_live(2) {
                    gone_after = Some(k + 1);
                }
            }
            assert!(b.is_live(1));
            assert_eq!(b.tracker.counts.merged_tracks, 0, "not a duplicate");
            gone_after
        };
        assert_eq!(run(2), Some(2));
        assert_eq!(run(0), None);
    }

    #[test]
    fn misses_of_every_expecting_sensor_add_up() {
        // Sensor 0 (4 s) sees the track last at 20.5 s, sensor 1 (6 s) at
        // 19.5 s. From 20.5 s: sensor 0 misses at 6 and 10 s, sensor 1 at
        // 9 s; the third miss of the two together falls at 30.5 s, where
        // sensor 0 alone would take until 34.5 s.
        let mut b = Bench::new(two_sensors(), TrackerConfig::default());
        let f = Flight::cruise();
        let mut plots: Vec<(SensorIdx, f64)> =
            scans(0.5, 4.0, 6).into_iter().map(|t| (0, t)).collect();
        plots.extend(scans(1.5, 6.0, 4).into_iter().map(|t| (1, t)));
        plots.sort_by(|a, b| a.1.total_cmp(&b.1));
        for (s, t) in plots {
            b.fly(s, &f, &[t]);
        }
        assert!(b.track(1).confirmed);
        assert_eq!(b.tracker.live_tracks(), 1);
        b.tick_until_s(30.0);
        assert!(b.is_live(1));
        b.tick_until_s(31.0);
        assert_eq!(b.fb.ended, vec![(1, T0_NS + 31 * S)]);
    }

    #[test]
    fn track_coasting_longer_than_max_coast_is_deleted() {
        for (max_coast_s, alive_s, dead_s) in [(20.0, 40.0, 41.0), (40.0, 60.0, 61.0)] {
            // Misses alone would keep it for 400 s.
            let cfg = TrackerConfig {
                lifecycle: LifecycleConfig {
                    delete_misses: 100,
                    max_coast_s,
                    ..TrackerConfig::default().lifecycle
                },
                ..TrackerConfig::default()
            };
            let (mut b, _) = established(cfg);
            b.tick_until_s(alive_s);
            assert!(b.is_live(1), "coast limit {max_coast_s}");
            b.tick_until_s(dead_s);
            assert!(!b.is_live(1), "coast limit {max_coast_s}");
            assert_eq!(b.fb.ended, vec![(1, T0_NS + dead_s as i64 * S)]);
        }
    }

    /// Two confirmed tracks from one scan: a report with Mode C and
    /// `split_mode_s` and, 80 m further out, the aircraft's own with
    /// `MODE_S`.
    fn split_pair(cfg: TrackerConfig, split_mode_s: Option<u32>) -> Bench {
        let mut b = Bench::new(
            one_sensor(),
            TrackerConfig {
                lifecycle: LifecycleConfig {
                    confirm_m: 1,
                    ..cfg.lifecycle
                },
                ..cfg
            },
        );
        let f = Flight::cruise();
        let own = b.plot(0, 0.5, f.at(0.5));
        let mut split = b.moved(own, own.range_m - 80.0, own.azimuth_rad);
        split.plot.mode_s = split_mode_s;
        split.plot.mode3a = None;
        b.feed(&[split, own]);
        assert_eq!(b.tracker.live_tracks(), 2);
        assert!(b.track(1).confirmed && b.track(2).confirmed);
        assert_eq!(b.track(2).mode_s, Some(MODE_S));
        b
    }

    #[test]
    fn duplicate_is_merged_into_the_older_after_merge_checks() {
        for merge_checks in [3, 5] {
            let cfg = TrackerConfig {
                lifecycle: LifecycleConfig {
                    merge_checks,
                    ..TrackerConfig::default().lifecycle
                },
                ..TrackerConfig::default()
            };
            let mut b = split_pair(cfg, None);
            let last = i64::from(merge_checks);
            b.tick_until(T0_NS + (last - 1) * S);
            assert!(b.is_live(2), "{merge_checks} checks");
            assert_eq!(b.tracker.confirmed[&2].dup, Some((1, merge_checks - 1)));
            b.tick_until(T0_NS + last * S);
            assert!(!b.is_live(2) && b.is_live(1), "{merge_checks} checks");
            assert_eq!(b.fb.ended, vec![(2, T0_NS + last * S)]);
            assert_eq!(b.tracker.counts.merged_tracks, 1);
            assert_eq!(b.tracker.counts.deleted_tracks, 0);
        }
    }

    #[test]
    fn tracks_with_conflicting_codes_are_not_merged() {
        let mut b = split_pair(TrackerConfig::default(), Some(0xBA_DBAD));
        b.tick_until(T0_NS + 5 * S);
        assert_eq!(b.tracker.live_tracks(), 2);
        assert_eq!(b.tracker.confirmed[&2].dup, None);
        assert_eq!(b.tracker.counts.merged_tracks, 0);
    }

    #[test]
    fn tracks_far_apart_are_not_merged() {
        let cfg = TrackerConfig {
            lifecycle: LifecycleConfig {
                confirm_m: 1,
                ..TrackerConfig::default().lifecycle
            },
            ..TrackerConfig::default()
        };
        let mut b = Bench::new(one_sensor(), cfg);
        let f = Flight::cruise();
        let a = b.plot(0, 0.5, f.at(0.5));
        let mut c = b.plot(0, 0.5, f.at(0.5) + Vector2::new(3000.0, 0.0));
        c.plot.mode_s = None;
        c.plot.mode3a = None;
        b.feed(&[a, c]);
        assert_eq!(b.tracker.live_tracks(), 2);
        b.tick_until(T0_NS + 5 * S);
        assert_eq!(b.tracker.live_tracks(), 2);
        assert_eq!(b.tracker.counts.merged_tracks, 0);
    }

    #[test]
    fn finish_writes_a_tentative_tracks_rows_as_they_are() {
        let mut b = Bench::new(one_sensor(), TrackerConfig::default());
        b.fly(0, &Flight::cruise(), &scans(0.5, 4.0, 2));
        assert!(b.sink.associations.is_empty());
        let mut out = Outputs {
            sink: &mut b.sink,
            feedback: &mut b.fb,
        };
        b.tracker.finish(&mut out).expect("memory sink");
        let rows: Vec<_> = b
            .sink
            .associations
            .iter()
            .map(|a| (a.outcome, a.track_id))
            .collect();
        assert_eq!(
            rows,
            vec![
                (Outcome::Initiated, Some(1)),
                (Outcome::Associated, Some(1))
            ]
        );
        assert_eq!(b.sink.residuals.len(), 1);
        assert_eq!(b.tracker.live_tracks(), 0);
        assert_eq!(b.fb.ended.len(), 1);
        // Ended by the data, not deleted.
        assert_eq!(b.tracker.counts.deleted_tracks, 0);
    }
}
