//! The decaying-count low-pass filter of Konle's data collection:
//! `G(+) = w + G exp(-dt/tau)`, `x(+) = (1 - a) x + a z` with
//! `a = w / G(+)` (w = 1 is the plain sample count of the issue text).
//!
//! The issue writes `a = exp(-dt/tau) / (1 + G)`; read literally that would
//! ignore the first sample after a long gap (G = 0, dt -> inf gives a = 0),
//! so this module uses the reading consistent with the G recursion: x is the
//! exponentially weighted mean of the samples and G their decayed weight.
//! Owns nothing but the filter.

/// Vector low-pass of `N` quantities sharing one weight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LowPass<const N: usize> {
    pub x: [f64; N],
    /// Decayed sum of sample weights (a sample count when w = 1).
    pub g: f64,
    /// Time of the last sample, ns.
    pub last_ns: i64,
}

/// `exp(-dt/tau)` for a step from `from_ns` to `to_ns`; time running back
/// (sensor clock corrections) does not grow the weight.
pub(super) fn decay(from_ns: i64, to_ns: i64, tau_s: f64) -> f64 {
    let dt = (to_ns - from_ns) as f64 * 1e-9;
    if dt <= 0.0 {
        1.0
    } else {
        (-dt / tau_s).exp()
    }
}

impl<const N: usize> Default for LowPass<N> {
    fn default() -> Self {
        LowPass {
            x: [0.0; N],
            g: 0.0,
            last_ns: i64::MIN,
        }
    }
}

impl<const N: usize> LowPass<N> {
    /// Adds sample `z` with weight `w` at `t_ns`.
    pub(crate) fn add(&mut self, t_ns: i64, z: &[f64; N], w: f64, tau_s: f64) {
        if !w.is_finite() || w <= 0.0 {
            return;
        }
        let e = if self.g > 0.0 {
            decay(self.last_ns, t_ns, tau_s)
        } else {
            0.0
        };
        let g_new = w + self.g * e;
        let a = w / g_new;
        for k in 0..N {
            self.x[k] = (1.0 - a) * self.x[k] + a * z[k];
        }
        self.g = g_new;
        self.last_ns = self.last_ns.max(t_ns);
    }

    /// The weight as seen at `t_ns` (decayed since the last sample).
    pub(crate) fn weight_at(&self, t_ns: i64, tau_s: f64) -> f64 {
        if self.g > 0.0 {
            self.g * decay(self.last_ns, t_ns, tau_s)
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn count_filter_matches_issue_recursion() {
        // Unit weights, constant dt: G follows 1 + G e exactly.
        let tau = 10.0;
        let mut f = LowPass::<1>::default();
        let mut g = 0.0;
        for k in 0..50 {
            let t = k as i64 * 1_000_000_000;
            f.add(t, &[k as f64], 1.0, tau);
            g = 1.0 + g * if k == 0 { 0.0 } else { (-1.0f64 / tau).exp() };
            assert!((f.g - g).abs() < 1e-12);
        }
        // Geometric sum: (1 - e^50) / (1 - e).
        let e = (-0.1f64).exp();
        assert!((f.g - (1.0 - e.powi(50)) / (1.0 - e)).abs() < 1e-9);
    }

    #[test]
    fn first_sample_after_gap_is_taken() {
        let mut f = LowPass::<1>::default();
        f.add(0, &[5.0], 1.0, 1.0);
        f.add(1_000_000_000_000, &[7.0], 1.0, 1.0);
        assert!((f.x[0] - 7.0).abs() < 1e-9);
    }

    proptest! {
        /// x is exactly the exponentially weighted mean of the samples.
        #[test]
        fn equals_weighted_mean(samples in prop::collection::vec((0.0f64..5.0, -100.0f64..100.0, 0.1f64..3.0), 1..40), tau in 0.5f64..50.0) {
            let mut f = LowPass::<1>::default();
            let mut t = 0i64;
            let mut times = vec![];
            for (dt, z, w) in &samples {
                t += (dt * 1e9) as i64;
                times.push(t);
                f.add(t, &[*z], *w, tau);
            }
            let tend = *times.last().unwrap();
            let mut sw = 0.0;
            let mut swz = 0.0;
            for ((_, z, w), ti) in samples.iter().zip(&times) {
                let e = (-((tend - ti) as f64 * 1e-9) / tau).exp();
                sw += w * e;
                swz += w * e * z;
            }
            prop_assert!((f.x[0] - swz / sw).abs() < 1e-9 * (1.0 + swz.abs() / sw));
            prop_assert!((f.g - sw).abs() < 1e-9 * sw);
        }
    }
}
