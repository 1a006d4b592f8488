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
        let k = self.cfg.delete_misses as f64;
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
        let lin = match out.feedback.track_correction(id, cp.plot.sensor) {
            Some([dr, dc]) => Linearized {
                nu: ev.lin.nu - Vector2::new(dr, dc / cp.range_m),
                ..ev.lin
            },
            None => ev.lin,
        };
        let Some(imm) = Imm::update(&ev.pred, &lin) else {
            return Ok(false);
        };
        let cfg = &self.cfg;
        let pred_xy = Vector2::new(ev.pred.xc[0], ev.pred.xc[1]);
        let (prev_misses, _) = {
            let tr = &self.tracks[&id];
            self.misses(tr, cp.time_ns, &pred_xy)
        };
        let (plot_xy, jp, dxy_dh) =
            self.project(cp.plot.sensor, cp.range_m, cp.azimuth_rad, ev.alt_m);
        let s_dev = pos_cov(&ev.pred.pc) + jp * ev.lin.r * jp.transpose();
        let dx = pred_xy - plot_xy;
        let maneuvering = imm.mu[1] > cfg.maneuver_threshold;
        let (m_multi, m_primary) = (cfg.confirm_m_multi_sensor, cfg.confirm_m_primary);
        let m_need = cfg.confirm_m;
        let max_speed = cfg.max_speed_mps;
        let (q_alt, sig_c) = (cfg.q_altitude, cfg.mode_c_sigma_m);

        let tr = self.tracks.get_mut(&id).expect("assigned track is live");
        (tr.xc, tr.sig_pos, tr.sig_vel) = summary_of(&imm);
        tr.imm = imm;
        if let Some(h) = cp.plot.height_m {
            let adt = (cp.time_ns - tr.alt_time_ns) as f64 * 1e-9;
            tr.alt.update(adt, q_alt, h, sig_c);
            tr.alt_time_ns = cp.time_ns;
        }
        if cp.plot.mode_s.is_some() {
            tr.mode_s = cp.plot.mode_s;
        }
        if cp.plot.mode3a.is_some() {
            tr.mode3a = cp.plot.mode3a;
        }
        tr.missed_before += prev_misses;
        tr.hits += 1;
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
        let would_confirm = !tr.confirmed
            && if tr.secondary {
                tr.hits >= m_need || (tr.hits >= m_multi && tr.sensors.len() >= 2)
            } else {
                tr.hits >= m_primary
            }
            // Clutter strung together often moves faster than aircraft.
            && xc_speed(&tr.imm) <= max_speed;
        // A tentative track on top of a confirmed one that could be the same
        // aircraft is its shadow (plots gated out of the confirmed track at a
        // manoeuvre's onset, say): it stays tentative, and dies unless the
        // confirmed track does.
        let newly_confirmed = would_confirm && !self.shadows_confirmed(id, cp.time_ns);
        let tr = self.tracks.get_mut(&id).expect("assigned track is live");
        if newly_confirmed {
            tr.confirmed = true;
        }
        let confirmed = tr.confirmed;
        if confirmed {
            let dup = self.confirmed.get(&id).and_then(|c| c.dup);
            let tr = &self.tracks[&id];
            self.confirmed.insert(id, ConfirmedSummary::of(tr, dup));
        }
        let tr = &self.tracks[&id];
        let (xc, _) = tr.imm.combined();
        let baro = if tr.alt.measured {
            dxy_dh
        } else {
            Vector2::zeros()
        };

        out.feedback.observe(&Observation {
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
            maneuvering,
            confirmed,
            reported: ReportedPlot {
                time_ns: cp.plot.time_ns,
                range_m: cp.plot.range_m,
                azimuth_rad: cp.plot.azimuth_deg.to_radians(),
                mode_c_m: cp.plot.height_m,
                alt_m: ev.alt_m,
                alt_measured: cp.plot.height_m.is_some() || tr.alt.measured,
            },
        });
        let row = self.track_row(id, cp);
        out.sink.track(&row)?;
        let assoc = cp.association(Some(id), Outcome::Associated, Some(ev.d2));
        let resid = ResidualRow {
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
            maneuvering,
        };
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
        // Its entry from before the update stays until the rebuild: a
        // superset, which the pre-gate filters.
        self.index_until_rebuild(id, cp.time_ns);
        Ok(true)
    }

    pub(super) fn track_row(&self, id: u64, cp: &CorrectedPlot) -> TrackRow {
        let tr = &self.tracks[&id];
        let (xc, pc) = tr.imm.combined();
        let adt = (cp.time_ns - tr.alt_time_ns) as f64 * 1e-9;
        let (alt, _) = tr.alt.predict(adt, self.cfg.q_altitude);
        // Without any Mode C the filter holds the default cruise height: a
        // guess the projection needs, not a value to write.
        let known = tr.alt.measured;
        let (lat, lon) = self
            .geo
            .plane
            .geodetic_from_plane(&Vector2::new(xc[0], xc[1]));
        TrackRow {
            track_id: id,
            time_ns: cp.time_ns,
            x_m: xc[0],
            y_m: xc[1],
            vx_mps: xc[2],
            vy_mps: xc[3],
            alt_m: known.then_some(alt[0]),
            alt_rate_mps: known.then_some(alt[1]),
            p_xx: pc[(0, 0)],
            p_xy: pc[(0, 1)],
            p_yy: pc[(1, 1)],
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
        }
    }
}
