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
        let cfg = &self.cfg;
        let info = &self.geo.sensors[cp.plot.sensor as usize];
        let (alt, alt_m, var_h) = match cp.plot.height_m {
            Some(h) => {
                let mut a =
                    AltFilter::unknown(cfg.default_altitude_m, cfg.default_altitude_sigma_m);
                a.update(0.0, cfg.q_altitude, h, cfg.mode_c_sigma_m);
                (a, h, cfg.mode_c_sigma_m * cfg.mode_c_sigma_m)
            }
            // Projected at the default height; the height uncertainty
            // enters when another sensor's plot is compared (`evaluate`).
            None => (
                AltFilter::unknown(cfg.default_altitude_m, cfg.default_altitude_sigma_m),
                cfg.default_altitude_m,
                0.0,
            ),
        };
        let alt_m = Self::feasible_alt(info, cp.range_m, alt_m);
        let (xy, j, _) = self.project(cp.plot.sensor, cp.range_m, cp.azimuth_rad, alt_m);
        let r = Self::meas_cov(info, cp, alt_m, var_h);
        let pp = j * r * j.transpose();
        let sigma = lambda_max(&pp).sqrt();
        if !(xy[0].is_finite() && xy[1].is_finite() && sigma <= cfg.max_position_sigma_m) {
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
        p.fixed_view_mut::<2, 2>(0, 0).copy_from(&pp);
        let sv = cfg.init_velocity_sigma_mps * cfg.init_velocity_sigma_mps;
        p[(2, 2)] = sv;
        p[(3, 3)] = sv;
        let imm = Imm::new(
            Vector4::new(xy[0], xy[1], 0.0, 0.0),
            p,
            [0.5, 0.5],
            &self.params,
        );
        let id = self.next_id;
        self.next_id += 1;
        let confirmed = if has_secondary(&cp.plot) {
            cfg.confirm_m <= 1
        } else {
            cfg.confirm_m_primary <= 1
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
                sensors: vec![(cp.plot.sensor, cp.time_ns)],
                mode3a: cp.plot.mode3a,
                mode_s: cp.plot.mode_s,
                check_ns: CHECK_NEXT_TICK,
                pending_assoc: Vec::new(),
                pending_resid: Vec::new(),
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
        let row = self.track_row(id, cp);
        out.sink.track(&row)?;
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
