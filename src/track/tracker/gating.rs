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

    pub(super) fn evaluate(&self, tr: &Track, cp: &CorrectedPlot) -> PairEval {
        let info = &self.geo.sensors[cp.plot.sensor as usize];
        let dt_s = (cp.time_ns - tr.time_ns) as f64 * 1e-9;
        let pred = tr.imm.predict(dt_s, &self.params);
        let (alt_m, var_h) = match cp.plot.height_m {
            Some(h) => (h, self.cfg.mode_c_sigma_m * self.cfg.mode_c_sigma_m),
            None => {
                let adt = (cp.time_ns - tr.alt_time_ns) as f64 * 1e-9;
                let (x, p) = tr.alt.predict(adt, self.cfg.q_altitude);
                // A height-less track seen by this sensor alone lives in
                // that sensor's projection at the default height: the
                // height error is common to its plots, not noise.
                let own =
                    !tr.alt.measured && tr.sensors.len() == 1 && tr.sensors[0].0 == cp.plot.sensor;
                (x[0], if own { 0.0 } else { p[(0, 0)] })
            }
        };
        let alt_m = Self::feasible_alt(info, cp.range_m, alt_m);
        let xy = Vector2::new(pred.xc[0], pred.xc[1]);
        let (polar, h) = info.geom.polar_from_plane(&xy, alt_m);
        let nu = Vector2::new(
            cp.range_m - polar.range_m,
            wrap_pi(cp.azimuth_rad - polar.azimuth_rad),
        );
        let lin = Linearized {
            nu,
            h,
            r: Self::meas_cov(info, cp, alt_m, var_h),
        };
        // The gate allows for the sensors' uncorrected systematic errors
        // (the filter update does not: they are not noise).
        let gate_lin = Linearized {
            r: lin.r
                + Matrix2::new(
                    self.gate_sys[0] * self.gate_sys[0],
                    0.0,
                    0.0,
                    self.gate_sys[1] * self.gate_sys[1],
                ),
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
