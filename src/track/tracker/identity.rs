//! Identity: a plot's Mode S / Mode 3/A match with a confirmed track, and
//! tentative tracks shadowing a confirmed one.

#[allow(unused_imports)]
use super::*;

impl Tracker {
    /// Whether tentative track `id` duplicates a live confirmed track at
    /// `now_ns`: codes that do not conflict and a position difference
    /// within the association gate (`gate_chi2`, on the sum of both
    /// position covariances and the gate's systematic range allowance in
    /// each axis: a confirmed track lagging in a turn is what lets the
    /// shadow start).
    pub(super) fn shadows_confirmed(&mut self, id: u64, now_ns: i64) -> bool {
        let Some(a) = self.tracks.get(&id) else {
            return false;
        };
        let (xa, pa) = a.imm.combined();
        let pa = pos_cov(&pa);
        let r = (self.cfg.gate.gate_chi2 * lambda_max(&pa)).sqrt() * 2.0 + 2000.0;
        let mut cands = std::mem::take(&mut self.cands);
        self.grid.query(xa[0], xa[1], r, &mut cands);
        let found = cands.iter().any(|&b_id| {
            let Some(b) = self.tracks.get(&b_id) else {
                return false;
            };
            if b_id == id || !b.confirmed || codes_conflict_tracks(a, b) {
                return false;
            }
            let dt = (now_ns - b.time_ns) as f64 * 1e-9;
            let pred = b.imm.predict(dt, &self.params);
            let d = Vector2::new(xa[0] - pred.xc[0], xa[1] - pred.xc[1]);
            let slack = Matrix2::identity() * (self.gate_sys[0] * self.gate_sys[0]);
            match (pa + pos_cov(&pred.pc) + slack).try_inverse() {
                Some(inv) => (d.transpose() * inv * d)[(0, 0)] < self.cfg.gate.gate_chi2,
                None => false,
            }
        });
        self.cands = cands;
        found
    }

    /// A live confirmed track carrying the plot's identity (its Mode S
    /// address; or, when the plot has none, its Mode 3/A code without a
    /// Mode S conflict) whose prediction lies within `identity_gate_m` of
    /// the plot; returns the normalised distance squared to the nearest
    /// (distance over the gate, squared), for the association row.
    pub(super) fn identity_match(&mut self, cp: &CorrectedPlot) -> Option<f64> {
        let p = &cp.plot;
        if p.mode_s.is_none() && p.mode3a.is_none() {
            return None;
        }
        let info = &self.geo.sensors[p.sensor as usize];
        let alt = p.height_m.unwrap_or(self.cfg.altitude.default_altitude_m);
        let alt = Self::feasible_alt(info, cp.range_m, alt);
        let (xy, _, _) = self.project(p.sensor, cp.range_m, cp.azimuth_rad, alt);
        if !(xy[0].is_finite() && xy[1].is_finite()) {
            return None;
        }
        let gate = self.cfg.gate.identity_gate_m;
        let mut cands = std::mem::take(&mut self.cands);
        self.grid.query(xy[0], xy[1], gate, &mut cands);
        let mut best: Option<f64> = None;
        for &id in &cands {
            let Some(tr) = self.tracks.get(&id) else {
                continue;
            };
            let same = match (tr.mode_s, p.mode_s) {
                (Some(a), Some(b)) => a == b,
                (_, Some(_)) => false,
                (_, None) => matches!((tr.mode3a, p.mode3a), (Some(a), Some(b)) if a == b),
            };
            if !tr.confirmed || !same {
                continue;
            }
            let dt = ((cp.time_ns - tr.time_ns) as f64 * 1e-9).max(0.0);
            let d = (line_at(&tr.xc, dt) - xy).norm();
            if d <= gate {
                let d2 = (d / gate).powi(2);
                best = Some(best.map_or(d2, |b: f64| b.min(d2)));
            }
        }
        self.cands = cands;
        best
    }
}

/// Plots outside every gate that carry a confirmed track's identity, code
/// conflicts inside a gate, and tentative shadows of a confirmed track.
#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::tracker::test_support::*;

    /// Track 1 confirmed, and its next plot `d_range_m` long in range.
    fn long_plot(cfg: TrackerConfig, d_range_m: f64) -> (Bench, CorrectedPlot) {
        let (b, f) = established(cfg);
        let probe = b.plot(0, 24.5, f.at(24.5));
        let cp = b.off_prediction(1, &probe, d_range_m, 0.0);
        assert!(
            b.d2(1, &cp) > b.tracker.cfg.gate.gate_chi2,
            "outside the gate"
        );
        (b, cp)
    }

    #[test]
    fn gated_out_plot_with_the_tracks_mode_s_starts_no_track() {
        let (mut b, cp) = long_plot(TrackerConfig::default(), 1200.0);
        b.feed(&[cp]);
        assert_eq!(b.tracker.live_tracks(), 1);
        assert_eq!(b.tracker.counts.tracks, 1);
        let row = b.row(cp.plot.plot_id).expect("written at once");
        assert_eq!(row.outcome, Outcome::GatedOut);
        assert_eq!(row.track_id, None);
        // Distance over identity_gate_m, squared: about 1.2 km of 2 km.
        let d2 = row.distance2.expect("distance to the confirmed track");
        assert!((0.33..0.40).contains(&d2), "{d2}");
        // The plot did not update the track.
        assert!(b.track(1).time_ns < cp.time_ns);
    }

    #[test]
    fn conflicting_mode_s_outside_the_gate_starts_a_track() {
        let (mut b, mut cp) = long_plot(TrackerConfig::default(), 1200.0);
        cp.plot.mode_s = Some(0xBA_DBAD);
        b.feed(&[cp]);
        assert_eq!(b.tracker.live_tracks(), 2);
        assert!(b.row(cp.plot.plot_id).is_none(), "held by the new track");
        let t2 = b.track(2);
        assert!(!t2.confirmed);
        assert_eq!(t2.mode_s, Some(0xBA_DBAD));
        assert_eq!(t2.pending_assoc[0].outcome, Outcome::Initiated);
    }

    #[test]
    fn mode3a_identifies_a_plot_without_mode_s() {
        let (mut b, mut cp) = long_plot(TrackerConfig::default(), 1200.0);
        cp.plot.mode_s = None;
        b.feed(&[cp]);
        assert_eq!(b.tracker.live_tracks(), 1);
        assert_eq!(b.row(cp.plot.plot_id).unwrap().outcome, Outcome::GatedOut);
        let (mut b, mut cp) = long_plot(TrackerConfig::default(), 1200.0);
        cp.plot.mode_s = None;
        cp.plot.mode3a = Some(0o7000);
        b.feed(&[cp]);
        assert_eq!(b.tracker.live_tracks(), 2);
    }

    #[test]
    fn identity_reaches_identity_gate_m_only() {
        let (mut b, cp) = long_plot(TrackerConfig::default(), 3000.0);
        b.feed(&[cp]);
        assert_eq!(b.tracker.live_tracks(), 2, "3 km is beyond 2 km");
        let wide = TrackerConfig {
            gate: GateConfig {
                identity_gate_m: 4000.0,
                ..TrackerConfig::default().gate
            },
            ..TrackerConfig::default()
        };
        let (mut b, cp) = long_plot(wide, 3000.0);
        b.feed(&[cp]);
        assert_eq!(b.tracker.live_tracks(), 1);
        assert_eq!(b.row(cp.plot.plot_id).unwrap().outcome, Outcome::GatedOut);
    }

    #[test]
    fn only_a_confirmed_tracks_identity_holds_a_plot_back() {
        for (confirm_m, tracks) in [(3, 2), (1, 1)] {
            let cfg = TrackerConfig {
                lifecycle: LifecycleConfig {
                    confirm_m,
                    ..TrackerConfig::default().lifecycle
                },
                ..TrackerConfig::default()
            };
            let mut b = Bench::new(one_sensor(), cfg);
            let f = Flight::cruise();
            let first = b.plot(0, 0.5, f.at(0.5));
            b.feed(&[first]);
            // A second report of the same scan 1 km further out.
            let split = b.moved(first, first.range_m + 1000.0, first.azimuth_rad);
            assert!(b.d2(1, &split) > b.tracker.cfg.gate.gate_chi2);
            b.feed(&[split]);
            assert_eq!(b.tracker.live_tracks(), tracks, "confirm_m {confirm_m}");
        }
    }

    #[test]
    fn plot_in_the_gate_with_a_conflicting_code_is_a_conflict() {
        let (mut b, f) = established(TrackerConfig::default());
        let mut cp = b.off_prediction(1, &b.plot(0, 24.5, f.at(24.5)), 0.0, 0.0);
        cp.plot.mode_s = Some(0xBA_DBAD);
        b.feed(&[cp]);
        assert!(b.track(1).time_ns < cp.time_ns, "not updated");
        assert_eq!(b.tracker.live_tracks(), 2);
        assert_eq!(b.track(2).pending_assoc[0].outcome, Outcome::Conflict);
        // Mode S decides over Mode 3/A: a changed squawk is no conflict.
        let (mut b, f) = established(TrackerConfig::default());
        let mut cp = b.off_prediction(1, &b.plot(0, 24.5, f.at(24.5)), 0.0, 0.0);
        cp.plot.mode3a = Some(0o7000);
        b.feed(&[cp]);
        assert_eq!(b.track(1).time_ns, cp.time_ns);
        assert_eq!(b.track(1).mode3a, Some(0o7000));
    }

    #[test]
    fn tentative_track_on_a_confirmed_one_shadows_it() {
        let (mut b, f) = established(TrackerConfig::default());
        let t = 22.5;
        let now = T0_NS + (t * 1e9) as i64;
        let start = |b: &mut Bench, cp: CorrectedPlot| -> u64 {
            let mut out = Outputs {
                sink: &mut b.sink,
                feedback: &mut b.fb,
            };
            // As a conflict, so that the identity rule does not apply.
            b.tracker
                .initiate(&cp, Outcome::Conflict, &mut out)
                .expect("memory sink");
            b.tracker.next_id - 1
        };
        let mut here = b.plot(0, t, f.at(t));
        here.plot.mode_s = None;
        here.plot.mode3a = None;
        let id = start(&mut b, here);
        assert!(b.tracker.shadows_confirmed(id, now));
        let mut other = here;
        other.plot.mode_s = Some(0xBA_DBAD);
        let id = start(&mut b, other);
        assert!(!b.tracker.shadows_confirmed(id, now), "codes conflict");
        let away = b.plot(0, t, f.at(t) + Vector2::new(5000.0, 0.0));
        let id = start(&mut b, away);
        assert!(!b.tracker.shadows_confirmed(id, now), "5 km away");
    }
}
