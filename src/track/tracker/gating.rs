//! Gating: a plot's projection to the plane at a height, its measurement
//! covariance, and the gate distance and score of a (track, plot) pair.

#[allow(unused_imports)]
use super::*;

impl Tracker {
    /// Slant-range sensitivity to target height, for the measurement noise
    /// of an uncertain height: d(slant)/d(h) = (h - h_site - r^2 / 2R) / r.
    pub(super) fn drange_dheight(info: &SensorInfo, range_m: f64, alt_m: f64) -> f64 {
        let drop = range_m * range_m / (2.0 * info.earth_radius_m);
        ((alt_m - info.alt_m - drop) / range_m).clamp(-1.0, 1.0)
    }

    /// A height the plot's slant range can reach: a PSR plot close to the
    /// sensor cannot be at the default cruise altitude (nor a Mode C height
    /// above the slant range), and the polar-to-plane conversion needs a
    /// real ground range.
    pub(super) fn feasible_alt(info: &SensorInfo, range_m: f64, alt_m: f64) -> f64 {
        let reach = 0.9 * range_m;
        alt_m.clamp(info.alt_m - reach, info.alt_m + reach)
    }

    pub(super) fn meas_cov(
        info: &SensorInfo,
        cp: &CorrectedPlot,
        alt_m: f64,
        var_h: f64,
    ) -> Matrix2<f64> {
        let k = Self::drange_dheight(info, cp.range_m, alt_m);
        Matrix2::new(
            cp.sigma_range_m * cp.sigma_range_m + k * k * var_h,
            0.0,
            0.0,
            cp.sigma_azimuth_rad * cp.sigma_azimuth_rad,
        )
    }

    /// A 3-D radar plot's own height (m above the ellipsoid) from its
    /// elevation at its corrected slant range and azimuth, and the height's
    /// variance from the configured elevation noise; `None` for a plot
    /// without elevation.
    pub(super) fn radar_height(&self, cp: &CorrectedPlot) -> Option<(f64, f64)> {
        let el = cp.plot.elevation_deg?;
        let info = &self.geo.sensors[cp.plot.sensor as usize];
        let (h, dh_del) = info
            .geom
            .height_from_polar(cp.range_m, cp.azimuth_rad, el.to_radians());
        let s = dh_del * self.cfg.altitude.elevation_sigma_deg.to_radians();
        (h.is_finite() && s.is_finite()).then_some((h, s * s))
    }

    /// The height the plot itself measures, with its variance and source:
    /// Mode C, else a 3-D radar's elevation; `None` for a 2-D plot without
    /// Mode C.
    pub(super) fn measured_height(&self, cp: &CorrectedPlot) -> Option<(f64, f64, HeightSource)> {
        match cp.plot.height_m {
            Some(h) => {
                let s = self.cfg.altitude.mode_c_sigma_m;
                Some((h, s * s, HeightSource::ModeC))
            }
            None => self
                .radar_height(cp)
                .map(|(h, var)| (h, var, HeightSource::Radar3d)),
        }
    }

    /// `plane_from_polar_with_height` of a plot of `sensor`, memoised.
    pub(super) fn project(
        &self,
        sensor: SensorIdx,
        range_m: f64,
        azimuth_rad: f64,
        alt_m: f64,
    ) -> Projection {
        let key = [
            sensor as u64,
            range_m.to_bits(),
            azimuth_rad.to_bits(),
            alt_m.to_bits(),
        ];
        let mut memo = self.proj_memo.borrow_mut();
        if let Some((_, p)) = memo.entries.iter().flatten().find(|(k, _)| *k == key) {
            return *p;
        }
        let p = self.geo.sensors[sensor as usize]
            .geom
            .plane_from_polar_with_height(range_m, azimuth_rad, alt_m);
        let slot = memo.next;
        memo.entries[slot] = Some((key, p));
        memo.next = (slot + 1) % PROJECTION_MEMO;
        p
    }

    /// The covariance of the plot's remaining systematic error in (range,
    /// azimuth), which the gate adds to the noise. A corrected sensor's is
    /// `gate_correction_sigmas` times the correction's standard errors: the
    /// range offset and gain at the plot's range, the azimuth, and the
    /// clock's along the track's velocity (`h` is d(polar)/d(x, y) at the
    /// prediction `xc`). A sensor not yet corrected (the paper's section
    /// 2.2) keeps its prior spread, `gate_systematic_*`.
    pub(super) fn systematic_cov(
        &self,
        cp: &CorrectedPlot,
        h: &Matrix2<f64>,
        xc: &Vector4<f64>,
    ) -> Matrix2<f64> {
        match cp.correction_sigma {
            Some(s) => {
                let k2 = self.cfg.gate.gate_correction_sigmas.powi(2);
                let gain = cp.range_m * s.range_gain_ppm * 1e-6;
                let clock = h * Vector2::new(xc[2], xc[3]) * s.time_s;
                (Matrix2::new(
                    s.range_offset_m * s.range_offset_m + gain * gain,
                    0.0,
                    0.0,
                    s.azimuth_rad * s.azimuth_rad,
                ) + clock * clock.transpose())
                    * k2
            }
            None => Matrix2::new(
                self.gate_sys[0] * self.gate_sys[0],
                0.0,
                0.0,
                self.gate_sys[1] * self.gate_sys[1],
            ),
        }
    }

    /// A bound (m, one sigma) of the plane extent `systematic_cov` adds to
    /// a plot's gate, for the pre-gate: the clock's share taken at
    /// `max_speed_mps`.
    pub(super) fn systematic_extent_m(&self, cp: &CorrectedPlot) -> f64 {
        let (sr, sa, clock) = match cp.correction_sigma {
            Some(s) => {
                let k = self.cfg.gate.gate_correction_sigmas;
                let gain = cp.range_m * s.range_gain_ppm * 1e-6;
                (
                    k * s.range_offset_m.hypot(gain),
                    k * s.azimuth_rad,
                    k * s.time_s * self.cfg.lifecycle.max_speed_mps,
                )
            }
            None => (self.gate_sys[0], self.gate_sys[1], 0.0),
        };
        sr.max(cp.range_m * sa) + clock
    }

    /// The height a plot is placed at against this track, the plot's own
    /// height variance and the track height's (the consider parameter's).
    /// The plot's own height (Mode C, a 3-D radar's elevation) is noise of
    /// this plot alone; the track's height is common to all its 2-D plots.
    pub(super) fn pair_height(&self, tr: &Track, cp: &CorrectedPlot) -> (f64, f64, f64) {
        match cp.plot.height_m {
            Some(h) => (
                h,
                self.cfg.altitude.mode_c_sigma_m * self.cfg.altitude.mode_c_sigma_m,
                0.0,
            ),
            None => match self.radar_height(cp).filter(|_| !tr.alt.known()) {
                Some((h, var)) => (h, var, 0.0),
                None => {
                    let adt = (cp.time_ns - tr.alt_time_ns) as f64 * 1e-9;
                    let (x, p) = tr.alt.predict(adt, self.cfg.altitude.q_altitude);
                    (x[0], 0.0, p[(0, 0)].max(0.0))
                }
            },
        }
    }

    pub(super) fn evaluate(&self, tr: &Track, cp: &CorrectedPlot) -> PairEval {
        let info = &self.geo.sensors[cp.plot.sensor as usize];
        let dt_s = (cp.time_ns - tr.time_ns) as f64 * 1e-9;
        let pred = tr.imm.predict(dt_s, &self.params);
        let (alt_m, var_noise, var_b) = self.pair_height(tr, cp);
        let alt_m = Self::feasible_alt(info, cp.range_m, alt_m);
        let xy = Vector2::new(pred.xc[0], pred.xc[1]);
        // d(polar)/d(height) at the predicted position: exactly minus H
        // times the projection's dxy/dh, so a sensor's own shift cancels.
        let (polar, h, j) = info.geom.polar_from_plane_with_height(&xy, alt_m);
        let nu = Vector2::new(
            cp.range_m - polar.range_m,
            wrap_pi(cp.azimuth_rad - polar.azimuth_rad),
        );
        // The slope only matters where there is a variance to hold back
        // (not for a Mode C plot, most of them).
        let var_b = if var_b > 0.0 {
            let shift = h.try_inverse().map_or(f64::INFINITY, |hi| (hi * j).norm());
            capped_height_var(var_b, shift)
        } else {
            0.0
        };
        let lin = Linearized {
            nu,
            h,
            r: Self::meas_cov(info, cp, alt_m, var_noise),
            // A plot at its own height does not see the track's, nor does
            // one too close to overhead; without a variance the cross terms
            // must go too, or the joint covariance is not positive.
            j: if var_b > 0.0 { j } else { Vector2::zeros() },
            var_b,
        };
        // The gate allows for what is still unknown of the sensor's
        // systematic errors (the filter update does not: they are not
        // noise).
        let gate_lin = Linearized {
            r: lin.r + self.systematic_cov(cp, &h, &pred.xc),
            ..lin
        };
        let d2 = gate_distance(&pred, &gate_lin).map_or(f64::INFINITY, |(d2, _)| d2);
        PairEval {
            pred,
            lin,
            d2,
            alt_m,
            predicted_range_m: polar.range_m,
            predicted_azimuth_rad: polar.azimuth_rad,
        }
    }
}

/// The largest ground shift per metre of height (an elevation of about
/// 27 deg) at which the consider parameter is used. Closer to overhead a
/// 2-D plot's ground position is far from linear in the height over its
/// 4 km sigma, the linearised consider terms of successive plots disagree,
/// and a track's gate for its own sensor's plots opens by kilometres
/// (clutter near a psr then confirmed as tracks); there the height is left
/// out, and such a track lives in its sensor's projection.
pub(super) const MAX_HEIGHT_SLOPE: f64 = 0.5;

/// `var_b` of a plot whose ground position moves `shift` metres per metre
/// of height: itself up to `MAX_HEIGHT_SLOPE`, else 0.
pub(super) fn capped_height_var(var_b: f64, shift: f64) -> f64 {
    if shift.is_finite() && shift <= MAX_HEIGHT_SLOPE {
        var_b
    } else {
        0.0
    }
}

/// The chi-square gate of a (track, plot) pair and its systematic margins.
#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::tracker::test_support::*;

    /// The test radars' range noise plus the gate's systematic range
    /// margin (m): a lower bound of the range innovation's sigma.
    fn range_sigma_floor(cfg: &TrackerConfig) -> f64 {
        (50.0f64.powi(2) + cfg.gate.gate_systematic_range_m.powi(2)).sqrt()
    }

    #[test]
    fn plot_a_few_sigma_off_is_gated_in_and_a_far_one_starts_a_track() {
        let cfg = TrackerConfig::default();
        let (mut b, f) = established(cfg.clone());
        let probe = b.plot(0, 24.5, f.at(24.5));
        let near = b.off_prediction(1, &probe, 3.0 * range_sigma_floor(&cfg), 0.0);
        let mut far = b.off_prediction(1, &probe, 3000.0, 0.0);
        // No identity, so only the gate decides.
        far.plot.mode_s = None;
        far.plot.mode3a = None;
        let (d_near, d_far) = (b.d2(1, &near), b.d2(1, &far));
        // The innovation variance is at least noise plus margin: 3 sigma
        // of those is at most 9.
        assert!(d_near <= 9.0 && d_near < cfg.gate.gate_chi2, "{d_near}");
        assert!(d_far > cfg.gate.gate_chi2, "{d_far}");
        b.feed(&[near, far]);
        let row = b.row(near.plot.plot_id).expect("confirmed track's row");
        assert_eq!(row.outcome, Outcome::Associated);
        assert_eq!(row.track_id, Some(1));
        assert_eq!(row.distance2, Some(d_near));
        assert_eq!(b.tracker.live_tracks(), 2);
        assert_eq!(b.track(1).time_ns, near.time_ns);
        let t2 = b.track(2);
        assert!(!t2.confirmed);
        assert_eq!(t2.pending_assoc[0].plot_id, far.plot.plot_id);
        assert_eq!(t2.pending_assoc[0].outcome, Outcome::Initiated);
    }

    /// A corrected sensor's gate allows for `gate_correction_sigmas` of its
    /// correction's standard errors (gain at the plot's range, clock along
    /// the track), an uncorrected one's for the prior spread; the pre-gate
    /// bound covers both.
    #[test]
    fn gate_margin_follows_the_correction_sigmas() {
        let cfg = TrackerConfig::default();
        let (b, f) = established(cfg.clone());
        let probe = b.plot(0, 24.5, f.at(24.5));
        let cp = b.off_prediction(1, &probe, 450.0, 0.0);
        let tr = b.track(1);
        let pred = tr.imm.predict(0.0, &b.tracker.params);
        let info = &b.tracker.geo.sensors[cp.plot.sensor as usize];
        let (_, h) = info
            .geom
            .polar_from_plane(&Vector2::new(pred.xc[0], pred.xc[1]), ALT_M);
        let prior = b.tracker.systematic_cov(&cp, &h, &pred.xc);
        assert_eq!(prior[(0, 0)], 150.0f64.powi(2));
        assert_eq!(prior[(1, 1)], 0.1f64.to_radians().powi(2));
        let sigma = CorrectionSigma {
            range_offset_m: 4.0,
            range_gain_ppm: 20.0,
            azimuth_rad: 0.01f64.to_radians(),
            time_s: 0.005,
        };
        let corrected = CorrectedPlot {
            correction_sigma: Some(sigma),
            ..cp
        };
        let c = b.tracker.systematic_cov(&corrected, &h, &pred.xc);
        let gain = cp.range_m * 20e-6;
        let clock = h * Vector2::new(pred.xc[2], pred.xc[3]) * 0.005;
        let want_rr = 9.0 * (16.0 + gain * gain + clock[0] * clock[0]);
        assert!((c[(0, 0)] - want_rr).abs() < 1e-9 * want_rr, "{c}");
        let want_aa = 9.0 * (sigma.azimuth_rad.powi(2) + clock[1] * clock[1]);
        assert!((c[(1, 1)] - want_aa).abs() < 1e-9 * want_aa, "{c}");
        // A plot 450 m off in range: inside the prior's gate, outside the
        // corrected sensor's (50 m noise against a few metres left).
        assert!(b.d2(1, &cp) < cfg.gate.gate_chi2);
        assert!(b.d2(1, &corrected) > cfg.gate.gate_chi2);
        // The pre-gate's bound holds the larger margin.
        let speed = cfg.lifecycle.max_speed_mps;
        let bound = b.tracker.systematic_extent_m(&corrected);
        assert!(bound >= c[(0, 0)].sqrt() && bound >= 3.0 * 0.005 * speed);
        assert!(b.tracker.systematic_extent_m(&cp) >= 150.0);
    }

    /// The consider variance is used up to `MAX_HEIGHT_SLOPE` of ground
    /// shift per metre of height, and dropped beyond it or when the slope
    /// is unknown.
    #[test]
    fn consider_variance_stops_at_the_height_slope_limit() {
        let var = 4000.0f64.powi(2);
        assert_eq!(capped_height_var(var, 0.06), var);
        assert_eq!(capped_height_var(var, MAX_HEIGHT_SLOPE), var);
        assert_eq!(capped_height_var(var, MAX_HEIGHT_SLOPE * 1.01), 0.0);
        assert_eq!(capped_height_var(var, f64::INFINITY), 0.0);
        assert_eq!(capped_height_var(var, f64::NAN), 0.0);
    }

    #[test]
    fn gate_threshold_is_gate_chi2() {
        let cfg = TrackerConfig::default();
        let (b, f) = established(cfg.clone());
        let probe = b.plot(0, 24.5, f.at(24.5));
        // d2 grows with the square of a pure range offset: its variance.
        let unit = b.off_prediction(1, &probe, 100.0, 0.0);
        let var = 100.0f64.powi(2) / b.d2(1, &unit);
        let edge = (cfg.gate.gate_chi2 * var).sqrt();
        for (scale, chi2, inside) in [
            (0.98, cfg.gate.gate_chi2, true),
            (1.02, cfg.gate.gate_chi2, false),
            (1.02, 2.0 * cfg.gate.gate_chi2, true),
        ] {
            let (mut b, _) = established(TrackerConfig {
                gate: GateConfig {
                    gate_chi2: chi2,
                    ..cfg.clone().gate
                },
                ..cfg.clone()
            });
            let mut cp = b.off_prediction(1, &probe, scale * edge, 0.0);
            cp.plot.mode_s = None;
            cp.plot.mode3a = None;
            b.feed(&[cp]);
            assert_eq!(
                b.track(1).time_ns == cp.time_ns,
                inside,
                "offset {scale} x edge, gate {chi2}"
            );
            assert_eq!(b.tracker.live_tracks(), if inside { 1 } else { 2 });
        }
    }

    #[test]
    fn systematic_margins_add_to_the_innovation_variance_only_in_the_gate() {
        let no_margin = TrackerConfig {
            gate: GateConfig {
                gate_systematic_range_m: 0.0,
                gate_systematic_azimuth_deg: 0.0,
                ..TrackerConfig::default().gate
            },
            ..TrackerConfig::default()
        };
        let range_only = TrackerConfig {
            gate: GateConfig {
                gate_systematic_range_m: 150.0,
                ..no_margin.clone().gate
            },
            ..no_margin.clone()
        };
        let azimuth_only = TrackerConfig {
            gate: GateConfig {
                gate_systematic_azimuth_deg: 0.1,
                ..no_margin.clone().gate
            },
            ..no_margin.clone()
        };
        let (b0, f) = established(no_margin);
        let (br, _) = established(range_only);
        let (ba, _) = established(azimuth_only);
        let default = TrackerConfig::default();
        let (bd, _) = established(default.clone());
        assert_eq!(b0.track(1).imm, br.track(1).imm);
        assert_eq!(b0.track(1).imm, ba.track(1).imm);
        let probe = b0.plot(0, 24.5, f.at(24.5));
        // A pure range (azimuth) offset's d2 is offset^2 over the Schur
        // complement of the innovation covariance, which a diagonal margin
        // raises by exactly its variance.
        let dr = b0.off_prediction(1, &probe, 500.0, 0.0);
        let var0 = 500.0f64.powi(2) / b0.d2(1, &dr);
        let var_r = 500.0f64.powi(2) / br.d2(1, &dr);
        assert!(
            (var_r - var0 - 150.0f64.powi(2)).abs() < 1e-6 * var_r,
            "{var0} -> {var_r}"
        );
        let da = b0.off_prediction(1, &probe, 0.0, 0.3f64.to_radians());
        let a2 = 0.3f64.to_radians().powi(2);
        let (vara0, vara) = (a2 / b0.d2(1, &da), a2 / ba.d2(1, &da));
        let sys_a = 0.1f64.to_radians().powi(2);
        assert!(
            (vara - vara0 - sys_a).abs() < 1e-6 * vara,
            "{vara0} -> {vara}"
        );
        // 500 m long: out of the noise-only gate, inside the default one.
        assert!(b0.d2(1, &dr) > default.gate.gate_chi2, "{}", b0.d2(1, &dr));
        assert!(bd.d2(1, &dr) < default.gate.gate_chi2, "{}", bd.d2(1, &dr));
        // The update itself ignores the margins.
        let small = b0.off_prediction(1, &probe, 60.0, 0.0);
        let (mut b0, mut bd) = (b0, bd);
        b0.feed(&[small]);
        bd.feed(&[small]);
        assert_eq!(b0.track(1).time_ns, small.time_ns);
        assert_eq!(b0.track(1).imm, bd.track(1).imm);
    }
}
