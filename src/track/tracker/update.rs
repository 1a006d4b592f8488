//! The filter update of an assigned plot, the miss count, and the rows a
//! track or plot emits to the sink and the bias feedback.

#[allow(unused_imports)]
use super::*;

impl Tracker {
    pub(super) fn count_plot(&mut self, s: SensorIdx) {
        self.counts.plots += 1;
        self.counts.per_sensor_plots[s as usize] += 1;
    }

    pub(super) fn emit_assoc(
        &mut self,
        row: AssociationRow,
        out: &mut Outputs<'_>,
    ) -> Result<(), SinkError> {
        self.counts.outcomes[outcome_index(row.outcome)] += 1;
        if row.track_id.is_some() {
            self.counts.associated_plots += 1;
            self.counts.per_sensor_associated[row.sensor as usize] += 1;
        }
        out.sink.association(&row)
    }

    /// A plot that goes to no track: its row, with the distance to the
    /// nearest gated track where there is one.
    pub(super) fn emit_untracked(
        &mut self,
        cp: &CorrectedPlot,
        outcome: Outcome,
        distance2: Option<f64>,
        out: &mut Outputs<'_>,
    ) -> Result<(), SinkError> {
        self.emit_assoc(cp.association(None, outcome, distance2), out)
    }

    /// Missed expected detections since the track's last update, summed over
    /// the sensors that should still see it, and whether any should. A
    /// sensor counts a miss once 1.5 of its scan periods have passed without
    /// a detection, then one per further scan; a sensor that has missed
    /// more than `delete_misses` scans since its own last detection, or
    /// whose declared range the track has left, is no longer expected.
    pub(super) fn misses(&self, tr: &Track, now_ns: i64, xy: &Vector2<f64>) -> (u32, bool) {
        let k = self.cfg.lifecycle.delete_misses as f64;
        let mut total = 0u32;
        let mut any = false;
        for &(s, last) in &tr.sensors {
            let info = &self.geo.sensors[s as usize];
            let scan = info.scan_period_s;
            if lapsed(now_ns, last, scan, k) {
                continue;
            }
            if let Some(maxr) = info.max_range_m {
                if (xy - info.geom.site_xy).norm() > maxr {
                    continue;
                }
            }
            any = true;
            let m = miss_phase(now_ns, tr.time_ns, scan).floor();
            total += m.max(0.0) as u32;
        }
        (total, any)
    }

    /// Updates track `id` with its assigned plot; false if the filter could
    /// not take it (the caller then starts a new track from the plot).
    pub(super) fn apply_update(
        &mut self,
        id: u64,
        cp: &CorrectedPlot,
        ev: &PairEval,
        out: &mut Outputs<'_>,
    ) -> Result<bool, SinkError> {
        let lin = track_linearization(id, cp, ev, out);
        let Some(imm) = Imm::update(&ev.pred, &lin) else {
            return Ok(false);
        };
        let pred_xy = Vector2::new(ev.pred.xc[0], ev.pred.xc[1]);
        let (prev_misses, _) = {
            let tr = &self.tracks[&id];
            self.misses(tr, cp.time_ns, &pred_xy)
        };
        let dev = self.plot_deviation(cp, ev, &imm, pred_xy);
        self.count_detection(id, cp);
        let would_confirm = self.absorb_plot(id, cp, imm, prev_misses);
        self.absorb_geometric_height(id, cp);
        let (newly_confirmed, confirmed) = self.settle_confirmation(id, cp.time_ns, would_confirm);
        out.feedback
            .observe(&self.bias_observation(id, cp, ev, &dev, confirmed));
        self.emit_track_row(id, cp, out)?;
        let assoc = cp.association(Some(id), Outcome::Associated, Some(ev.d2));
        let resid = residual_row(id, cp, ev, &dev);
        self.emit_update_rows(id, assoc, resid, newly_confirmed, confirmed, out)?;
        // Its entry from before the update stays until the rebuild: a
        // superset, which the pre-gate filters.
        self.index_until_rebuild(id, cp.time_ns);
        Ok(true)
    }

    /// The plot against the prediction in the plane, measured before the
    /// track moves on: what the bias feedback and the residual row report.
    fn plot_deviation(
        &self,
        cp: &CorrectedPlot,
        ev: &PairEval,
        imm: &Imm,
        pred_xy: Vector2<f64>,
    ) -> PlotDeviation {
        let (plot_xy, jp, dxy_dh) =
            self.project(cp.plot.sensor, cp.range_m, cp.azimuth_rad, ev.alt_m);
        // Prediction minus plot: the prediction's error is correlated with
        // the height error that shifts the plot (the filter's consider
        // parameter), so the shift is counted net of that correlation.
        let c_pos = Vector2::new(ev.pred.cc[0], ev.pred.cc[1]);
        let gc = dxy_dh * c_pos.transpose();
        let s_dev = pos_cov(&ev.pred.pc) - gc - gc.transpose()
            + dxy_dh * dxy_dh.transpose() * ev.lin.var_b
            + jp * ev.lin.r * jp.transpose();
        let dx = pred_xy - plot_xy;
        let maneuvering = imm.mu[1] > self.cfg.filter.maneuver_threshold;
        PlotDeviation {
            dx,
            s_dev,
            dxy_dh,
            maneuvering,
        }
    }

    /// A 2-D plot without Mode C of a track whose height nobody measured,
    /// seen by two or more sensors: into the geometric fit's window, and
    /// the fit's height into the track when one is accepted.
    fn absorb_geometric_height(&mut self, id: u64, cp: &CorrectedPlot) {
        self.expire_geometric_height(id, cp.time_ns);
        let tr = &self.tracks[&id];
        let wanted = cp.plot.height_m.is_none()
            && cp.plot.elevation_deg.is_none()
            && tr.alt.source <= HeightSource::Geometric
            && tr.sensors.len() >= 2;
        if !wanted {
            if tr.heights.is_some() && tr.alt.source > HeightSource::Geometric {
                // A measured height came: the window is no longer needed.
                self.tracks.get_mut(&id).expect("live").heights = None;
            }
            return;
        }
        if let Some(fit) = self.geometric_height(id, cp) {
            let tr = self.tracks.get_mut(&id).expect("assigned track is live");
            tr.alt.set(fit.x, fit.p, HeightSource::Geometric);
            tr.alt_time_ns = cp.time_ns;
            // The fit's error is not the old height's.
            tr.imm.scale_height_cross(0.0);
        }
    }

    /// A geometric height that no fit has renewed for so long that its
    /// sigma (the climb rate's uncertainty, extrapolated) exceeds what a
    /// fit may have: the track is back to the default height.
    fn expire_geometric_height(&mut self, id: u64, now_ns: i64) {
        let alt_cfg = &self.cfg.altitude;
        let tr = self.tracks.get_mut(&id).expect("assigned track is live");
        if tr.alt.source != HeightSource::Geometric {
            return;
        }
        let adt = (now_ns - tr.alt_time_ns) as f64 * 1e-9;
        let (_, p) = tr.alt.predict(adt, alt_cfg.q_altitude);
        if p[(0, 0)] > alt_cfg.geometric_max_sigma_m * alt_cfg.geometric_max_sigma_m {
            tr.alt =
                AltFilter::unknown(alt_cfg.default_altitude_m, alt_cfg.default_altitude_sigma_m);
            tr.alt_time_ns = now_ns;
            tr.imm.scale_height_cross(0.0);
        }
    }

    /// Takes the filtered state and the plot's codes, height and sensor
    /// into the track, and books the misses and the hit; whether the track
    /// now meets the confirmation rule (the shadow test comes after, as it
    /// needs the updated state).
    fn absorb_plot(&mut self, id: u64, cp: &CorrectedPlot, imm: Imm, prev_misses: u32) -> bool {
        let height = self
            .measured_height(cp)
            .map(|(h, var, source)| (h, var.sqrt(), source));
        let cfg = &self.cfg;
        let tr = self.tracks.get_mut(&id).expect("assigned track is live");
        (tr.xc, tr.sig_pos, tr.sig_vel) = summary_of(&imm);
        tr.imm = imm;
        if let Some((h, sigma, source)) = height.filter(|&(_, _, s)| s >= tr.alt.source) {
            let adt = (cp.time_ns - tr.alt_time_ns) as f64 * 1e-9;
            let (_, p_before) = tr.alt.predict(adt, cfg.altitude.q_altitude);
            let same_source = source == tr.alt.source;
            tr.alt
                .update(adt, cfg.altitude.q_altitude, h, sigma, source);
            tr.alt_time_ns = cp.time_ns;
            // A height fused into the old keeps the share p_after / p_before
            // of the old error (a scalar filter's 1 - gain); a better
            // source's first height replaces it.
            let keep = if same_source && p_before[(0, 0)] > 0.0 {
                (tr.alt.p[(0, 0)] / p_before[(0, 0)]).clamp(0.0, 1.0)
            } else {
                0.0
            };
            tr.imm.scale_height_cross(keep);
        }
        if cp.plot.mode_s.is_some() {
            tr.mode_s = cp.plot.mode_s;
        }
        if cp.plot.mode3a.is_some() {
            tr.mode3a = cp.plot.mode3a;
        }
        tr.missed_before += prev_misses;
        tr.hits += 1;
        tr.starved = 0;
        tr.time_ns = tr.time_ns.max(cp.time_ns);
        // Checked again at the next maintenance (one entry however many
        // updates come before it).
        if tr.check_ns != CHECK_NEXT_TICK {
            tr.check_ns = CHECK_NEXT_TICK;
            self.checks.push(Reverse((CHECK_NEXT_TICK, id)));
        }
        match tr
            .sensors
            .binary_search_by_key(&cp.plot.sensor, |&(s, _)| s)
        {
            Ok(k) => tr.sensors[k].1 = cp.time_ns,
            Err(k) => tr.sensors.insert(k, (cp.plot.sensor, cp.time_ns)),
        }
        tr.secondary |= has_secondary(&cp.plot);
        meets_confirmation(tr, cfg)
    }

    /// A tentative track on top of a confirmed one that could be the same
    /// aircraft is its shadow (plots gated out of the confirmed track at a
    /// manoeuvre's onset, say): it stays tentative, and dies unless the
    /// confirmed track does. A confirmed track's summary is refreshed so
    /// the shadow and duplicate tests see its latest state. Returns
    /// (newly confirmed, confirmed).
    fn settle_confirmation(&mut self, id: u64, now_ns: i64, would_confirm: bool) -> (bool, bool) {
        let newly_confirmed = would_confirm && !self.shadows_confirmed(id, now_ns);
        let tr = self.tracks.get_mut(&id).expect("assigned track is live");
        if newly_confirmed {
            tr.confirmed = true;
        }
        let confirmed = tr.confirmed;
        if newly_confirmed {
            self.settle_split(id);
            self.tracks.get_mut(&id).expect("live").split_from = None;
        }
        if confirmed {
            let dup = self.confirmed.get(&id).and_then(|c| c.dup);
            let tr = &self.tracks[&id];
            self.confirmed.insert(id, ConfirmedSummary::of(tr, dup));
        }
        (newly_confirmed, confirmed)
    }

    /// The bias control's view of the update. The height coefficient is
    /// zero unless the track's height is measured: a default cruise height
    /// says nothing about a Mode C error.
    fn bias_observation(
        &self,
        id: u64,
        cp: &CorrectedPlot,
        ev: &PairEval,
        dev: &PlotDeviation,
        confirmed: bool,
    ) -> Observation {
        let tr = &self.tracks[&id];
        let (xc, _) = tr.imm.combined();
        let baro = if tr.alt.barometric() {
            dev.dxy_dh
        } else {
            Vector2::zeros()
        };
        // The plot's own Mode C is as good as the track's: only a height
        // neither knows is an error common to the track.
        let free = if tr.alt.barometric() || cp.plot.height_m.is_some() {
            Vector2::zeros()
        } else {
            let adt = (cp.time_ns - tr.alt_time_ns) as f64 * 1e-9;
            let (_, p) = tr.alt.predict(adt, self.cfg.altitude.q_altitude);
            dev.dxy_dh * p[(0, 0)].max(0.0).sqrt()
        };
        let (dx, s_dev) = (dev.dx, dev.s_dev);
        // The registration fits a free height per segment about the height
        // it is given, with plot-to-plot variations of tens of metres: a
        // geometric or 3-D height renewed every few seconds by hundreds of
        // metres would break that model, so it gets the default height
        // the segment offset starts from, as for a height nobody measured.
        let alt_measured = cp.plot.height_m.is_some() || tr.alt.barometric();
        let registration_alt = if alt_measured {
            ev.alt_m
        } else {
            let info = &self.geo.sensors[cp.plot.sensor as usize];
            Self::feasible_alt(info, cp.range_m, self.cfg.altitude.default_altitude_m)
        };
        Observation {
            track_id: id,
            sensor: cp.plot.sensor,
            time_ns: cp.time_ns,
            plot_range_m: cp.range_m,
            plot_azimuth_rad: cp.azimuth_rad,
            predicted_range_m: ev.predicted_range_m,
            predicted_azimuth_rad: ev.predicted_azimuth_rad,
            dx: [dx[0], dx[1]],
            cov: [s_dev[(0, 0)], s_dev[(0, 1)], s_dev[(1, 0)], s_dev[(1, 1)]],
            track_xy: [xc[0], xc[1]],
            velocity: [xc[2], xc[3]],
            dxy_dheight: [baro[0], baro[1]],
            dxy_height_sigma: [free[0], free[1]],
            maneuvering: dev.maneuvering,
            group: tr.group.size() > 1,
            confirmed,
            reported: ReportedPlot {
                time_ns: cp.plot.time_ns,
                range_m: cp.plot.range_m,
                azimuth_rad: cp.plot.azimuth_deg.to_radians(),
                mode_c_m: cp.plot.height_m,
                alt_m: registration_alt,
                alt_measured,
            },
        }
    }

    /// A confirmed track's rows go out now; a tentative track's are held,
    /// so that if it never confirms they can still go out as clutter. On
    /// confirmation the held rows go out first, keeping the rows' order.
    fn emit_update_rows(
        &mut self,
        id: u64,
        assoc: AssociationRow,
        resid: ResidualRow,
        newly_confirmed: bool,
        confirmed: bool,
        out: &mut Outputs<'_>,
    ) -> Result<(), SinkError> {
        if newly_confirmed {
            self.counts.confirmed_tracks += 1;
            self.flush_pending(id, None, out)?;
        }
        if confirmed {
            self.emit_assoc(assoc, out)?;
            out.sink.residual(&resid)?;
        } else {
            let tr = self.tracks.get_mut(&id).expect("live");
            tr.pending_assoc.push(assoc);
            tr.pending_resid.push(resid);
        }
        Ok(())
    }

    /// The track's row after `cp`, built only where the sink keeps it: the
    /// row's geodetic position costs, and a sink keeping only a tail drops
    /// most rows.
    pub(super) fn emit_track_row(
        &self,
        id: u64,
        cp: &CorrectedPlot,
        out: &mut Outputs<'_>,
    ) -> Result<(), SinkError> {
        if out.sink.keeps(cp.time_ns) {
            out.sink.track(&self.track_row(id, cp))?;
        }
        Ok(())
    }

    pub(super) fn track_row(&self, id: u64, cp: &CorrectedPlot) -> TrackRow {
        let tr = &self.tracks[&id];
        let (xc, pc) = tr.imm.combined();
        let adt = (cp.time_ns - tr.alt_time_ns) as f64 * 1e-9;
        let (alt, alt_p) = tr.alt.predict(adt, self.cfg.altitude.q_altitude);
        // Without a measured height the filter holds the default cruise
        // height: a guess the projection needs, not a value to write.
        let known = tr.alt.known();
        let (lat, lon) = self
            .geo
            .plane
            .geodetic_from_plane(&Vector2::new(xc[0], xc[1]));
        let p_pos = pos_cov(&pc);
        TrackRow {
            track_id: id,
            time_ns: cp.time_ns,
            x_m: xc[0],
            y_m: xc[1],
            vx_mps: xc[2],
            vy_mps: xc[3],
            alt_m: known.then_some(alt[0]),
            alt_rate_mps: known.then_some(alt[1]),
            alt_sigma_m: known.then(|| alt_p[(0, 0)].max(0.0).sqrt()),
            alt_source: tr.alt.source.label(),
            p_xx: p_pos[(0, 0)],
            p_xy: p_pos[(0, 1)],
            p_yy: p_pos[(1, 1)],
            p_vxvx: pc[(2, 2)],
            p_vyvy: pc[(3, 3)],
            mode_cv: tr.imm.mu[0],
            mode_turn: tr.imm.mu[1],
            sensor: cp.plot.sensor,
            plot_id: cp.plot.plot_id,
            confirmed: tr.confirmed,
            lat_deg: lat,
            lon_deg: lon,
            mode3a: tr.mode3a,
            mode_s: tr.mode_s,
            group_size: tr.group.size(),
        }
    }
}

/// The plot measured against the prediction in the plane.
struct PlotDeviation {
    /// Prediction minus plot.
    dx: Vector2<f64>,
    /// Covariance of `dx`: the predicted position's plus the plot's.
    s_dev: Matrix2<f64>,
    /// The plot's plane displacement per metre of height.
    dxy_dh: Vector2<f64>,
    maneuvering: bool,
}

/// The gate's linearisation with the bias control's track-specific
/// correction taken out of the innovation, so the filter follows the
/// aircraft and not the sensor's residual error on this track.
fn track_linearization(
    id: u64,
    cp: &CorrectedPlot,
    ev: &PairEval,
    out: &Outputs<'_>,
) -> Linearized {
    match out.feedback.track_correction(id, cp.plot.sensor) {
        Some([dr, dc]) => Linearized {
            nu: ev.lin.nu - Vector2::new(dr, dc / cp.range_m),
            ..ev.lin
        },
        None => ev.lin,
    }
}

/// Whether a tentative track has enough hits to confirm: more for
/// primary-only tracks, fewer for either kind once two sensors see it.
fn meets_confirmation(tr: &Track, cfg: &TrackerConfig) -> bool {
    let split = cfg.group.confirm_m_split;
    !tr.confirmed
        && if tr.split_from.is_some() && split > 0 && tr.hits >= split {
            true
        } else if tr.secondary {
            tr.hits >= cfg.lifecycle.confirm_m
                || (tr.hits >= cfg.lifecycle.confirm_m_multi_sensor && tr.sensors.len() >= 2)
        } else {
            tr.hits >= cfg.lifecycle.confirm_m_primary
                || (tr.hits >= cfg.lifecycle.confirm_m_primary_multi_sensor
                    && tr.sensors.len() >= 2)
        }
        // Clutter strung together often moves faster than aircraft.
        && xc_speed(&tr.imm) <= cfg.lifecycle.max_speed_mps
}

/// The residual row of an update (the deviation as the gate saw it,
/// before the track-specific correction).
fn residual_row(id: u64, cp: &CorrectedPlot, ev: &PairEval, dev: &PlotDeviation) -> ResidualRow {
    let (dx, s_dev) = (dev.dx, dev.s_dev);
    ResidualRow {
        plot_id: cp.plot.plot_id,
        track_id: id,
        sensor: cp.plot.sensor,
        time_ns: cp.time_ns,
        dx_m: dx[0],
        dy_m: dx[1],
        d_range_m: -ev.lin.nu[0],
        d_azimuth_deg: (-ev.lin.nu[1]).to_degrees(),
        s_xx: s_dev[(0, 0)],
        s_xy: s_dev[(0, 1)],
        s_yy: s_dev[(1, 1)],
        range_m: cp.range_m,
        azimuth_deg: cp.azimuth_rad.to_degrees(),
        maneuvering: dev.maneuvering,
    }
}

/// The filter update of an assigned plot, the rows and observation it
/// emits, the miss count, and the track-specific correction.
#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::tracker::test_support::*;

    /// Track 1 confirmed and its next plot, 150 m long in range.
    fn next_plot() -> (Bench, CorrectedPlot) {
        let (b, f) = established(TrackerConfig::default());
        let cp = b.off_prediction(1, &b.plot(0, 24.5, f.at(24.5)), 150.0, 0.0);
        assert!(b.d2(1, &cp) < b.tracker.cfg.gate.gate_chi2);
        (b, cp)
    }

    #[test]
    fn update_moves_the_state_towards_the_plot_and_shrinks_the_covariance() {
        let (mut b, cp) = next_plot();
        let ev = b.tracker.evaluate(b.track(1), &cp);
        let (plot_xy, _, _) = b.tracker.project(0, cp.range_m, cp.azimuth_rad, ev.alt_m);
        let pred_xy = Vector2::new(ev.pred.xc[0], ev.pred.xc[1]);
        let hits = b.track(1).hits;
        b.feed(&[cp]);
        let tr = b.track(1);
        let (x, p) = tr.imm.combined();
        let new_xy = Vector2::new(x[0], x[1]);
        let towards = plot_xy - pred_xy;
        let moved = new_xy - pred_xy;
        assert!(moved.dot(&towards) > 0.0, "{moved:?} vs {towards:?}");
        assert!(moved.norm() < towards.norm(), "not past the plot");
        assert!((new_xy - plot_xy).norm() < towards.norm());
        let (pp, pp_pred) = (pos_cov(&p), pos_cov(&ev.pred.pc));
        assert!(pp.trace() < pp_pred.trace(), "{pp} vs {pp_pred}");
        assert!(pp.determinant() < pp_pred.determinant());
        assert!(vel_cov(&p).trace() < vel_cov(&ev.pred.pc).trace());
        assert_eq!((tr.hits, tr.time_ns), (hits + 1, cp.time_ns));
        assert_eq!(tr.sensors, vec![(0, cp.time_ns)]);
    }

    #[test]
    fn confirmed_update_writes_its_rows_and_observation() {
        let (mut b, cp) = next_plot();
        let ev = b.tracker.evaluate(b.track(1), &cp);
        let (assoc, resid, tracks) = (
            b.sink.associations.len(),
            b.sink.residuals.len(),
            b.sink.tracks.len(),
        );
        b.feed(&[cp]);
        assert_eq!(b.sink.associations.len(), assoc + 1);
        let row = b.sink.associations.last().unwrap();
        assert_eq!(row.plot_id, cp.plot.plot_id);
        assert_eq!(row.outcome, Outcome::Associated);
        assert_eq!(row.track_id, Some(1));
        assert_eq!(row.distance2, Some(ev.d2));
        assert_eq!(b.sink.residuals.len(), resid + 1);
        let r = b.sink.residuals.last().unwrap();
        assert_eq!((r.plot_id, r.track_id, r.sensor), (cp.plot.plot_id, 1, 0));
        // Predicted minus measured: the plot is 150 m further out.
        assert!((r.d_range_m + 150.0).abs() < 1e-6, "{}", r.d_range_m);
        assert!(r.d_azimuth_deg.abs() < 1e-9, "{}", r.d_azimuth_deg);
        assert_eq!(b.sink.tracks.len(), tracks + 1);
        let t = b.sink.tracks.last().unwrap();
        assert_eq!(
            (t.track_id, t.plot_id, t.confirmed),
            (1, cp.plot.plot_id, true)
        );
        assert_eq!(t.mode_s, Some(MODE_S));
        assert!(t.alt_m.is_some(), "Mode C seen");
        let obs = b.fb.observations.last().unwrap();
        assert!(obs.confirmed);
        assert_eq!((obs.track_id, obs.time_ns), (1, cp.time_ns));
        assert_eq!(obs.predicted_range_m, ev.predicted_range_m);
        assert_eq!(obs.plot_range_m, cp.range_m);
    }

    #[test]
    fn tentative_update_holds_its_rows_and_reports_unconfirmed() {
        let mut b = Bench::new(one_sensor(), TrackerConfig::default());
        b.fly(0, &Flight::cruise(), &scans(0.5, 4.0, 2));
        assert!(b.sink.associations.is_empty() && b.sink.residuals.is_empty());
        assert_eq!(b.sink.tracks.len(), 2, "track rows are not held");
        let tr = b.track(1);
        assert_eq!(tr.pending_resid.len(), 1);
        assert_eq!(tr.pending_assoc[1].outcome, Outcome::Associated);
        assert_eq!(b.fb.observations.len(), 1);
        assert!(!b.fb.observations[0].confirmed);
    }

    #[test]
    fn a_miss_counts_after_one_and_a_half_scans_then_every_scan() {
        let (b, f) = established(TrackerConfig::default());
        let tr = b.track(1);
        // Last update 20.5 s, 4 s scan, 3 misses to delete.
        let at = |e: f64| {
            let now = tr.time_ns + (e * 1e9) as i64;
            b.tracker.misses(tr, now, &f.at(20.5 + e))
        };
        assert_eq!(at(5.9), (0, true));
        assert_eq!(at(6.1), (1, true));
        assert_eq!(at(9.9), (1, true));
        assert_eq!(at(10.1), (2, true));
        assert_eq!(at(13.9), (2, true));
        // More than delete_misses scans since its detection: not expected.
        assert_eq!(at(14.1), (0, false));
        // Nor beyond the sensor's declared range (250 km).
        let far = Vector2::new(300_000.0, 0.0);
        assert_eq!(b.tracker.misses(tr, tr.time_ns, &far), (0, false));
    }

    #[test]
    fn track_correction_steers_the_filter_but_not_the_residual() {
        // With the plot's 150 m taken out by the correction, the filter
        // sees a plot at the prediction.
        let (mut corrected, cp) = next_plot();
        let (mut plain, _) = next_plot();
        let at_prediction = plain.off_prediction(1, &cp, 0.0, 0.0);
        corrected.fb.track_correction = Some([150.0, 0.0]);
        corrected.feed(&[cp]);
        plain.feed(&[at_prediction]);
        let (xa, _) = corrected.track(1).imm.combined();
        let (xb, _) = plain.track(1).imm.combined();
        assert!((xa - xb).norm() < 1e-3, "{xa} vs {xb}");
        let r = corrected.sink.residuals.last().unwrap();
        assert!((r.d_range_m + 150.0).abs() < 1e-6, "{}", r.d_range_m);
        let obs = corrected.fb.observations.last().unwrap();
        assert_eq!(obs.plot_range_m, cp.range_m);
    }

    /// A 3-D radar's primary plots give the track a height from their
    /// elevations (`radar_3d`, with a sigma that covers the error), written
    /// in the track rows; the first Mode C plot takes over.
    #[test]
    fn radar_3d_elevation_gives_the_height_until_mode_c_arrives() {
        let mut s = one_sensor();
        s[0].dimension = 3;
        let mut b = Bench::new(s, TrackerConfig::default());
        let f = Flight::cruise();
        for t in scans(0.5, 4.0, 8) {
            let mut cp = primary(b.plot(0, t, f.at(t)));
            let info = &b.tracker.geo.sensors[0];
            let (polar, _) = info.geom.polar_from_plane(&f.at(t), ALT_M);
            cp.plot.elevation_deg = Some(polar.elevation_rad.to_degrees());
            b.feed(&[cp]);
        }
        let tr = b.track(1);
        assert_eq!(tr.alt.source, HeightSource::Radar3d);
        let sigma = tr.alt.p[(0, 0)].sqrt();
        // 0.2 deg at about 50 km is 175 m a plot; eight plots average it.
        assert!(sigma > 20.0 && sigma < 175.0, "{sigma}");
        assert!((tr.alt.x[0] - ALT_M).abs() < 1.0, "{}", tr.alt.x[0]);
        let row = b.sink.tracks.last().unwrap();
        assert_eq!(row.alt_source, "radar_3d");
        assert!(row.alt_m.is_some() && row.alt_sigma_m.is_some());
        // A known height leaves no systematic height error for the bias
        // control beyond its own sigma.
        let obs = b.fb.observations.last().unwrap();
        let shift = obs.dxy_height_sigma[0].hypot(obs.dxy_height_sigma[1]);
        assert!(shift > 0.0 && shift < sigma, "{shift}");
        let cp = b.plot(0, 32.5, f.at(32.5));
        b.feed(&[cp]);
        assert_eq!(b.track(1).alt.source, HeightSource::ModeC);
        assert_eq!(b.sink.tracks.last().unwrap().alt_source, "mode_c");
        assert_eq!(b.fb.observations.last().unwrap().dxy_height_sigma, [0.0; 2]);
    }

    /// A 2-D primary track's height is unknown: null in its rows, and the
    /// bias control is told the plane shift of the default height's sigma.
    #[test]
    fn unknown_height_is_null_and_reaches_the_bias_control_as_a_sigma() {
        let mut b = Bench::new(one_sensor(), TrackerConfig::default());
        let f = Flight::cruise();
        for t in scans(0.5, 4.0, 6) {
            let cp = primary(b.plot(0, t, f.at(t)));
            b.feed(&[cp]);
        }
        let row = b.sink.tracks.last().unwrap();
        assert_eq!(
            (row.alt_m, row.alt_sigma_m, row.alt_source),
            (None, None, "none")
        );
        let obs = b.fb.observations.last().unwrap();
        let cfg = TrackerConfig::default();
        let shift = obs.dxy_height_sigma[0].hypot(obs.dxy_height_sigma[1]);
        // d(ground range)/d(height) at 50 km and 6 km is about 0.12.
        let k = shift / cfg.altitude.default_altitude_sigma_m;
        assert!(k > 0.05 && k < 0.2, "{k}");
        assert_eq!(obs.dxy_dheight, [0.0; 2]);
    }

    /// The covariance of a track without a measured height holds the
    /// ground shift of its height's sigma: the shift is the same on every
    /// plot of its sensor, so the plots cannot average it away, and the
    /// filter carries it as its consider parameter. A Mode C track's is
    /// far smaller. The written covariance is the filter's.
    #[test]
    fn track_covariance_counts_an_unknown_heights_ground_shift() {
        let f = Flight::cruise();
        let cfg = TrackerConfig::default();
        let trace = |mode_c: bool| {
            let mut b = Bench::new(one_sensor(), cfg.clone());
            for t in scans(0.5, 4.0, 8) {
                let cp = b.plot(0, t, f.at(t));
                b.feed(&[if mode_c { cp } else { primary(cp) }]);
            }
            let row = *b.sink.tracks.last().unwrap();
            let (_, pc) = b.track(1).imm.combined();
            let obs = *b.fb.observations.last().unwrap();
            (row.p_xx + row.p_yy, pc[(0, 0)] + pc[(1, 1)], obs)
        };
        let (written, filter, obs) = trace(false);
        assert_eq!(written, filter);
        // The bias control is told the same shift: dxy_dh times the sigma.
        let shift2 = obs.dxy_height_sigma[0].powi(2) + obs.dxy_height_sigma[1].powi(2);
        assert!(shift2 > 1.0e4);
        assert!(
            filter > shift2 && filter < 1.5 * shift2,
            "{filter} vs {shift2}"
        );
        let (written, filter, _) = trace(true);
        assert_eq!(written, filter);
        assert!(written < 0.1 * shift2, "{written} vs {shift2}");
    }
}
