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
        let r = (self.cfg.gate_chi2 * lambda_max(&pa)).sqrt() * 2.0 + 2000.0;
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
                Some(inv) => (d.transpose() * inv * d)[(0, 0)] < self.cfg.gate_chi2,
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
        let alt = p.height_m.unwrap_or(self.cfg.default_altitude_m);
        let alt = Self::feasible_alt(info, cp.range_m, alt);
        let (xy, _, _) = self.project(p.sensor, cp.range_m, cp.azimuth_rad, alt);
        if !(xy[0].is_finite() && xy[1].is_finite()) {
            return None;
        }
        let gate = self.cfg.identity_gate_m;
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
