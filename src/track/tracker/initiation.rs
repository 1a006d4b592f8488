//! Initiation: tentative tracks from unassigned plots, M-of-N
//! confirmation, and the rows held until a track is confirmed.

#[allow(unused_imports)]
use super::*;

impl Tracker {
    /// Writes a track's held-back rows: as they are (`as_clutter` None) or
    /// as clutter without a track (residuals dropped).
    pub(super) fn flush_pending(
        &mut self,
        id: u64,
        as_clutter: Option<()>,
        out: &mut Outputs<'_>,
    ) -> Result<(), SinkError> {
        let (assoc, resid) = match self.tracks.get_mut(&id) {
            Some(tr) => (
                std::mem::take(&mut tr.pending_assoc),
                std::mem::take(&mut tr.pending_resid),
            ),
            None => return Ok(()),
        };
        for mut a in assoc {
            if as_clutter.is_some() {
                a.track_id = None;
                // A code conflict stays one: it says more than "clutter".
                if a.outcome != Outcome::Conflict {
                    a.outcome = Outcome::Clutter;
                }
            }
            self.emit_assoc(a, out)?;
        }
        if as_clutter.is_none() {
            for r in &resid {
                out.sink.residual(r)?;
            }
        }
        Ok(())
    }

    /// Starts a tentative track from one plot.
    pub(super) fn initiate(
        &mut self,
        cp: &CorrectedPlot,
        outcome: Outcome,
        out: &mut Outputs<'_>,
    ) -> Result<(), SinkError> {
        if outcome == Outcome::Initiated {
            if let Some(d) = self.identity_match(cp) {
                // The plot of a confirmed track's aircraft that fell outside
                // its gate (a manoeuvre's onset, a near-overhead pass): a new
                // track would only shadow it and take its plots.
                return self.emit_untracked(cp, Outcome::GatedOut, Some(d), out);
            }
        }
        let measured = self.measured_height(cp);
        let cfg = &self.cfg;
        let info = &self.geo.sensors[cp.plot.sensor as usize];
        let mut alt = AltFilter::unknown(
            cfg.altitude.default_altitude_m,
            cfg.altitude.default_altitude_sigma_m,
        );
        // The first plot places the track at a height (the plot's own, or
        // the default), and the track's position error starts as that
        // height's shift of the plot: the filter's consider parameter.
        let var_b = match measured {
            Some((h, var, source)) => {
                alt.update(0.0, cfg.altitude.q_altitude, h, var.sqrt(), source);
                var
            }
            None => cfg.altitude.default_altitude_sigma_m * cfg.altitude.default_altitude_sigma_m,
        };
        let alt_m = Self::feasible_alt(info, cp.range_m, alt.x[0]);
        let (xy, j, g) = self.project(cp.plot.sensor, cp.range_m, cp.azimuth_rad, alt_m);
        let r = Self::meas_cov(info, cp, alt_m, 0.0);
        let pp = j * r * j.transpose();
        let sigma = lambda_max(&pp).sqrt();
        let g = if g[0].is_finite() && g[1].is_finite() {
            g
        } else {
            Vector2::zeros()
        };
        let var_b = super::gating::capped_height_var(var_b, g.norm());
        if !(xy[0].is_finite() && xy[1].is_finite() && sigma <= cfg.lifecycle.max_position_sigma_m)
        {
            // Too vague to start anything (a primary plot right over the
            // sensor, say): it stays clutter.
            return self.emit_untracked(
                cp,
                if outcome == Outcome::Conflict {
                    Outcome::Conflict
                } else {
                    Outcome::Clutter
                },
                None,
                out,
            );
        }
        let mut p = Matrix4::zeros();
        p.fixed_view_mut::<2, 2>(0, 0)
            .copy_from(&(pp + g * g.transpose() * var_b));
        let sv = cfg.filter.init_velocity_sigma_mps * cfg.filter.init_velocity_sigma_mps;
        p[(2, 2)] = sv;
        p[(3, 3)] = sv;
        let c = g * var_b;
        let imm = Imm::new(
            Vector4::new(xy[0], xy[1], 0.0, 0.0),
            p,
            [0.5, 0.5],
            &self.params,
        )
        .with_height_cross(Vector4::new(c[0], c[1], 0.0, 0.0));
        let split_from = if outcome == Outcome::Initiated {
            self.group_parent(&xy, cp.time_ns)
        } else {
            None
        };
        let cfg = &self.cfg;
        let id = self.next_id;
        self.next_id += 1;
        let confirmed = if has_secondary(&cp.plot) {
            cfg.lifecycle.confirm_m <= 1
        } else {
            cfg.lifecycle.confirm_m_primary <= 1
        };
        let (xc, sig_pos, sig_vel) = summary_of(&imm);
        self.tracks.insert(
            id,
            Track {
                imm,
                xc,
                sig_pos,
                sig_vel,
                alt,
                alt_time_ns: cp.time_ns,
                time_ns: cp.time_ns,
                confirmed,
                secondary: has_secondary(&cp.plot),
                hits: 1,
                missed_before: 0,
                starved: 0,
                sensors: vec![(cp.plot.sensor, cp.time_ns)],
                mode3a: cp.plot.mode3a,
                mode_s: cp.plot.mode_s,
                check_ns: CHECK_NEXT_TICK,
                pending_assoc: Vec::new(),
                pending_resid: Vec::new(),
                heights: None,
                group: group::GroupCounter::default(),
                split_from,
            },
        );
        self.index_until_rebuild(id, cp.time_ns);
        self.checks.push(Reverse((CHECK_NEXT_TICK, id)));
        self.counts.tracks += 1;
        if confirmed {
            self.counts.confirmed_tracks += 1;
            let summary = ConfirmedSummary::of(&self.tracks[&id], None);
            self.confirmed.insert(id, summary);
        }
        self.emit_track_row(id, cp, out)?;
        let assoc = cp.association(Some(id), outcome, None);
        if confirmed {
            self.emit_assoc(assoc, out)?;
        } else {
            self.tracks
                .get_mut(&id)
                .expect("live")
                .pending_assoc
                .push(assoc);
        }
        Ok(())
    }
}

/// M-of-N confirmation (secondary, primary-only and multi-sensor rules),
/// the speed limit, vague plots, and the rows held until confirmation.
#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::tracker::test_support::*;

    fn outcomes(b: &Bench) -> Vec<(Outcome, Option<u64>)> {
        b.sink
            .associations
            .iter()
            .map(|a| (a.outcome, a.track_id))
            .collect()
    }

    #[test]
    fn secondary_track_confirms_on_the_third_hit_and_releases_its_rows() {
        let mut b = Bench::new(one_sensor(), TrackerConfig::default());
        let f = Flight::cruise();
        b.fly(0, &f, &scans(0.5, 4.0, 2));
        assert!(!b.track(1).confirmed);
        assert!(b.sink.associations.is_empty() && b.sink.residuals.is_empty());
        assert_eq!(b.track(1).pending_assoc.len(), 2);
        b.fly(0, &f, &[8.5]);
        assert!(b.track(1).confirmed);
        assert_eq!(b.tracker.counts.confirmed_tracks, 1);
        assert_eq!(
            outcomes(&b),
            vec![
                (Outcome::Initiated, Some(1)),
                (Outcome::Associated, Some(1)),
                (Outcome::Associated, Some(1)),
            ]
        );
        assert_eq!(b.sink.residuals.len(), 2);
        let states: Vec<bool> = b.sink.tracks.iter().map(|r| r.confirmed).collect();
        assert_eq!(states, vec![false, false, true]);
    }

    #[test]
    fn three_hits_among_five_expected_detections_confirm() {
        // Hit, miss, hit, miss, hit.
        let mut b = Bench::new(one_sensor(), TrackerConfig::default());
        let f = Flight::cruise();
        b.fly(0, &f, &[0.5, 8.5]);
        b.tick_until_s(16.0);
        assert!(b.is_live(1));
        b.fly(0, &f, &[16.5]);
        assert!(b.track(1).confirmed);
        assert_eq!(b.track(1).missed_before, 2);
    }

    #[test]
    fn a_miss_between_hits_counts_towards_confirm_n() {
        // Hit, miss, hit: the second hit books the miss, and two more
        // (at 6 s and 10 s after it) make five expected detections.
        let mut b = Bench::new(one_sensor(), TrackerConfig::default());
        b.fly(0, &Flight::cruise(), &[0.5, 8.5]);
        assert_eq!(b.track(1).missed_before, 1);
        b.tick_until_s(18.0);
        assert!(b.is_live(1), "2 hits, 2 misses");
        b.tick_until_s(19.0);
        assert!(!b.is_live(1), "2 hits, 3 misses");
    }

    #[test]
    fn tentative_track_dies_once_hits_and_misses_reach_confirm_n() {
        let f = Flight::cruise();
        // Two hits at 0.5 s and 4.5 s; a miss counts 1.5 scans after the
        // last hit, then every scan: the second at 14.5 s.
        for (confirm_n, alive_at_15) in [(4, false), (5, true)] {
            let cfg = TrackerConfig {
                lifecycle: LifecycleConfig {
                    confirm_n,
                    ..TrackerConfig::default().lifecycle
                },
                ..TrackerConfig::default()
            };
            let mut b = Bench::new(one_sensor(), cfg);
            b.fly(0, &f, &[0.5, 4.5]);
            b.tick_until_s(14.0);
            assert!(b.is_live(1), "n {confirm_n}: 2 hits + 1 miss");
            b.tick_until_s(15.0);
            assert_eq!(b.is_live(1), alive_at_15, "n {confirm_n}: 2 + 2");
            if !alive_at_15 {
                // Its plots were clutter: no track, no residuals.
                assert_eq!(outcomes(&b), vec![(Outcome::Clutter, None); 2]);
                assert!(b.sink.residuals.is_empty());
                assert_eq!(b.tracker.counts.deleted_tracks, 1);
                assert_eq!(b.fb.ended, vec![(1, T0_NS + 15_000_000_000)]);
            }
        }
    }

    #[test]
    fn primary_only_track_needs_five_hits() {
        let mut b = Bench::new(one_sensor(), TrackerConfig::default());
        let f = Flight::cruise();
        for (k, &t) in scans(0.5, 4.0, 5).iter().enumerate() {
            let cp = primary(b.plot(0, t, f.at(t)));
            b.feed(&[cp]);
            assert_eq!(b.track(1).confirmed, k + 1 >= 5, "after {} hits", k + 1);
        }
        assert!(!b.track(1).secondary);
    }

    #[test]
    fn primary_only_track_confirms_five_of_seven() {
        // Hit, hit, miss, hit, miss, hit, hit.
        let mut b = Bench::new(one_sensor(), TrackerConfig::default());
        let f = Flight::cruise();
        for t in [0.5, 4.5, 12.5, 20.5, 24.5] {
            let cp = primary(b.plot(0, t, f.at(t)));
            b.feed(&[cp]);
            assert!(b.is_live(1), "at {t} s");
        }
        assert!(b.track(1).confirmed);
        assert_eq!(b.track(1).missed_before, 2);
    }

    #[test]
    fn mode_c_alone_makes_a_track_secondary() {
        let mut b = Bench::new(one_sensor(), TrackerConfig::default());
        let f = Flight::cruise();
        for t in scans(0.5, 4.0, 3) {
            let mut cp = b.plot(0, t, f.at(t));
            cp.plot.mode_s = None;
            cp.plot.mode3a = None;
            b.feed(&[cp]);
        }
        assert!(b.track(1).secondary);
        assert!(b.track(1).confirmed, "3 of 5, not 5 of 7");
    }

    #[test]
    fn two_sensors_with_transponder_data_confirm_after_two_hits() {
        let f = Flight::cruise();
        let mut b = Bench::new(two_sensors(), TrackerConfig::default());
        b.fly(0, &f, &[0.5]);
        b.fly(1, &f, &[2.5]);
        assert_eq!(b.track(1).hits, 2);
        assert!(b.track(1).confirmed);
        assert_eq!(outcomes(&b)[0], (Outcome::Initiated, Some(1)));
        // confirm_m_multi_sensor is the number of hits needed.
        let cfg = TrackerConfig {
            lifecycle: LifecycleConfig {
                confirm_m_multi_sensor: 3,
                ..TrackerConfig::default().lifecycle
            },
            ..TrackerConfig::default()
        };
        let mut b = Bench::new(two_sensors(), cfg);
        b.fly(0, &f, &[0.5]);
        b.fly(1, &f, &[2.5]);
        assert!(!b.track(1).confirmed);
        // Primary plots of two sensors take the primary multi-sensor rule
        // (off by default): here three hits, not the single sensor's five.
        let cfg = TrackerConfig {
            lifecycle: LifecycleConfig {
                confirm_m_primary_multi_sensor: 3,
                ..TrackerConfig::default().lifecycle
            },
            ..TrackerConfig::default()
        };
        let mut b = Bench::new(two_sensors(), cfg.clone());
        for (s, t) in [(0, 0.5), (1, 2.5)] {
            let cp = primary(b.plot(s, t, f.at(t)));
            b.feed(&[cp]);
        }
        assert_eq!(b.track(1).hits, 2);
        assert!(!b.track(1).confirmed);
        let cp = primary(b.plot(0, 4.5, f.at(4.5)));
        b.feed(&[cp]);
        assert!(b.track(1).confirmed, "3 hits of two sensors");
        // One sensor's three primary plots are not enough.
        let mut b = Bench::new(one_sensor(), cfg);
        for t in scans(0.5, 4.0, 3) {
            let cp = primary(b.plot(0, t, f.at(t)));
            b.feed(&[cp]);
        }
        assert_eq!(b.track(1).hits, 3);
        assert!(!b.track(1).confirmed);
    }

    #[test]
    fn track_estimated_faster_than_max_speed_is_not_confirmed() {
        let f = Flight::cruise();
        let slow = TrackerConfig {
            lifecycle: LifecycleConfig {
                max_speed_mps: 150.0,
                ..TrackerConfig::default().lifecycle
            },
            ..TrackerConfig::default()
        };
        let mut b = Bench::new(one_sensor(), slow);
        b.fly(0, &f, &scans(0.5, 4.0, 4));
        assert_eq!(b.track(1).hits, 4);
        assert!(xc_speed(&b.track(1).imm) > 150.0);
        assert!(!b.track(1).confirmed);
        assert!(b.sink.associations.is_empty());
        // The same plots with the default 400 m/s limit: confirmed.
        let mut b = Bench::new(one_sensor(), TrackerConfig::default());
        b.fly(0, &f, &scans(0.5, 4.0, 3));
        assert!(b.track(1).confirmed);
    }

    #[test]
    fn plot_vaguer_than_max_position_sigma_starts_no_track() {
        // At about 50 km the 0.08 deg azimuth noise is 70 m across.
        let f = Flight::cruise();
        for (limit, starts) in [(60.0, false), (100.0, true)] {
            let cfg = TrackerConfig {
                lifecycle: LifecycleConfig {
                    max_position_sigma_m: limit,
                    ..TrackerConfig::default().lifecycle
                },
                ..TrackerConfig::default()
            };
            let mut b = Bench::new(one_sensor(), cfg);
            let cp = b.plot(0, 0.5, f.at(0.5));
            b.feed(&[cp]);
            assert_eq!(b.tracker.live_tracks(), usize::from(starts), "{limit} m");
            if !starts {
                assert_eq!(outcomes(&b), vec![(Outcome::Clutter, None)]);
            }
        }
    }

    #[test]
    fn confirm_m_of_one_confirms_the_first_plot() {
        let cfg = TrackerConfig {
            lifecycle: LifecycleConfig {
                confirm_m: 1,
                ..TrackerConfig::default().lifecycle
            },
            ..TrackerConfig::default()
        };
        let mut b = Bench::new(one_sensor(), cfg);
        b.fly(0, &Flight::cruise(), &[0.5]);
        assert!(b.track(1).confirmed);
        assert_eq!(outcomes(&b), vec![(Outcome::Initiated, Some(1))]);
        assert!(b.tracker.confirmed.contains_key(&1));
    }
}
