//! Kalman filtering kernels: the two-model IMM on the horizontal plane state
//! (x, y, vx, vy) and the separate altitude filter on Mode C. Pure
//! arithmetic on nalgebra fixed-size matrices; the measurement linearisation
//! (geo) is done by the caller and handed in as `Linearized`. Must not know
//! about plots, sensors, tracks' lifecycle or output.

// The IMM formulas index the models' arrays by model number.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Matrix2, Matrix4, SMatrix, Vector2, Vector4};

/// Model 0: near-constant velocity; model 1: manoeuvre (high process noise).
pub const N_MODELS: usize = 2;

/// The IMM's numerical parameters, taken from `TrackerConfig`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImmParams {
    pub q: [f64; N_MODELS],
    /// Switching probabilities per second: 0 -> 1 and 1 -> 0.
    pub p01_per_s: f64,
    pub p10_per_s: f64,
}

/// The transition matrix F and process noise Q of the white-acceleration
/// model over `dt` seconds (per-axis spectral density `q`).
pub fn cv_transition(dt: f64, q: f64) -> (Matrix4<f64>, Matrix4<f64>) {
    let mut f = Matrix4::identity();
    f[(0, 2)] = dt;
    f[(1, 3)] = dt;
    let dt2 = dt * dt;
    let (a, b, c) = (q * dt2 * dt / 3.0, q * dt2 / 2.0, q * dt);
    let mut qm = Matrix4::zeros();
    qm[(0, 0)] = a;
    qm[(1, 1)] = a;
    qm[(0, 2)] = b;
    qm[(2, 0)] = b;
    qm[(1, 3)] = b;
    qm[(3, 1)] = b;
    qm[(2, 2)] = c;
    qm[(3, 3)] = c;
    (f, qm)
}

/// The Markov switching matrix over `dt` seconds, row i = from model i.
pub fn switching(params: &ImmParams, dt: f64) -> [[f64; 2]; 2] {
    // A per-second probability compounded over dt; a zero-length step
    // does not switch, and a long gap tends to the stationary mix.
    let dt = dt.max(0.0);
    let p01 = 1.0 - (1.0 - params.p01_per_s).powf(dt);
    let p10 = 1.0 - (1.0 - params.p10_per_s).powf(dt);
    [[1.0 - p01, p01], [p10, 1.0 - p10]]
}

/// IMM state: per-model means and covariances plus mode probabilities.
#[derive(Debug, Clone, PartialEq)]
pub struct Imm {
    pub x: [Vector4<f64>; N_MODELS],
    pub p: [Matrix4<f64>; N_MODELS],
    pub mu: [f64; N_MODELS],
}

/// An IMM prediction to some time, before any measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    pub x: [Vector4<f64>; N_MODELS],
    pub p: [Matrix4<f64>; N_MODELS],
    /// Predicted mode probabilities.
    pub c: [f64; N_MODELS],
    /// Moment-matched combination.
    pub xc: Vector4<f64>,
    pub pc: Matrix4<f64>,
}

/// A measurement linearised at the combined prediction: innovation
/// `nu = z - h(xc)`, Jacobian `h = dz/d(x, y)` and noise covariance `r`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linearized {
    pub nu: Vector2<f64>,
    pub h: Matrix2<f64>,
    pub r: Matrix2<f64>,
}

fn h4(h: &Matrix2<f64>) -> SMatrix<f64, 2, 4> {
    let mut m = SMatrix::<f64, 2, 4>::zeros();
    m.fixed_view_mut::<2, 2>(0, 0).copy_from(h);
    m
}

fn symmetrize(p: &mut Matrix4<f64>) {
    let t = p.transpose();
    *p = (*p + t) * 0.5;
}

/// Combines per-model means and covariances with weights `w` (sum 1).
pub fn combine(
    x: &[Vector4<f64>; N_MODELS],
    p: &[Matrix4<f64>; N_MODELS],
    w: &[f64; N_MODELS],
) -> (Vector4<f64>, Matrix4<f64>) {
    let mut xc = Vector4::zeros();
    for j in 0..N_MODELS {
        xc += x[j] * w[j];
    }
    let mut pc = Matrix4::zeros();
    for j in 0..N_MODELS {
        let d = x[j] - xc;
        pc += (p[j] + d * d.transpose()) * w[j];
    }
    (xc, pc)
}

impl Imm {
    /// A new filter with the same state in every model.
    pub fn new(x: Vector4<f64>, p: Matrix4<f64>, mu: [f64; N_MODELS]) -> Self {
        Imm {
            x: [x; N_MODELS],
            p: [p; N_MODELS],
            mu,
        }
    }

    pub fn combined(&self) -> (Vector4<f64>, Matrix4<f64>) {
        combine(&self.x, &self.p, &self.mu)
    }

    /// Mixing and per-model prediction over `dt` seconds (dt <= 0 mixes
    /// without moving: the tracker never predicts backwards).
    pub fn predict(&self, dt: f64, params: &ImmParams) -> Prediction {
        let dt = dt.max(0.0);
        let pi = switching(params, dt);
        let mut c = [0.0; N_MODELS];
        for j in 0..N_MODELS {
            for i in 0..N_MODELS {
                c[j] += pi[i][j] * self.mu[i];
            }
        }
        let mut x = [Vector4::zeros(); N_MODELS];
        let mut p = [Matrix4::zeros(); N_MODELS];
        for j in 0..N_MODELS {
            let mut w = [0.0; N_MODELS];
            for i in 0..N_MODELS {
                w[i] = if c[j] > 0.0 {
                    pi[i][j] * self.mu[i] / c[j]
                } else {
                    self.mu[i]
                };
            }
            let (x0, p0) = combine(&self.x, &self.p, &w);
            let (f, q) = cv_transition(dt, params.q[j]);
            x[j] = f * x0;
            let mut pj = f * p0 * f.transpose() + q;
            symmetrize(&mut pj);
            p[j] = pj;
        }
        let (xc, pc) = combine(&x, &p, &c);
        Prediction { x, p, c, xc, pc }
    }

    /// Measurement update of every model from a prediction; returns the
    /// updated filter. Each model's innovation is the combined one shifted
    /// by the model's own position offset (one linearisation point for all
    /// models, the usual IMM-EKF shortcut). `None` if an innovation
    /// covariance is not positive definite.
    pub fn update(pred: &Prediction, m: &Linearized) -> Option<Imm> {
        let h = h4(&m.h);
        let mut x = pred.x;
        let mut p = pred.p;
        let mut ll = [0.0; N_MODELS];
        for j in 0..N_MODELS {
            let dpos = Vector2::new(pred.x[j][0] - pred.xc[0], pred.x[j][1] - pred.xc[1]);
            let nu = m.nu - m.h * dpos;
            let ph = pred.p[j] * h.transpose();
            let s = h * ph + m.r;
            let det = s.determinant();
            if !(det.is_finite() && det > 0.0) {
                return None;
            }
            let s_inv = s.try_inverse()?;
            let k = ph * s_inv;
            x[j] = pred.x[j] + k * nu;
            // Joseph form keeps P symmetric positive definite.
            let ikh = Matrix4::identity() - k * h;
            let mut pj = ikh * pred.p[j] * ikh.transpose() + k * m.r * k.transpose();
            symmetrize(&mut pj);
            p[j] = pj;
            let d2 = (nu.transpose() * s_inv * nu)[(0, 0)];
            ll[j] = -0.5 * d2 - 0.5 * det.ln();
        }
        let lmax = ll.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let mut mu = [0.0; N_MODELS];
        let mut sum = 0.0;
        for j in 0..N_MODELS {
            mu[j] = pred.c[j] * (ll[j] - lmax).exp();
            sum += mu[j];
        }
        if !(sum.is_finite() && sum > 0.0) {
            return None;
        }
        for v in &mut mu {
            *v /= sum;
        }
        Some(Imm { x, p, mu })
    }
}

/// Innovation covariance and normalised distance squared of a linearised
/// measurement against the combined prediction.
pub fn gate_distance(pred: &Prediction, m: &Linearized) -> Option<(f64, Matrix2<f64>)> {
    let pp = pred.pc.fixed_view::<2, 2>(0, 0).into_owned();
    let s = m.h * pp * m.h.transpose() + m.r;
    let s_inv = s.try_inverse()?;
    let d2 = (m.nu.transpose() * s_inv * m.nu)[(0, 0)];
    if d2.is_finite() && d2 >= 0.0 {
        Some((d2, s))
    } else {
        None
    }
}

/// Altitude filter on Mode C: state (height, climb rate). A track with no
/// Mode C yet keeps the configured default and its large uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AltFilter {
    pub x: Vector2<f64>,
    pub p: Matrix2<f64>,
    /// Whether any Mode C has been seen.
    pub measured: bool,
}

impl AltFilter {
    pub fn unknown(default_m: f64, sigma_m: f64) -> Self {
        AltFilter {
            x: Vector2::new(default_m, 0.0),
            p: Matrix2::new(sigma_m * sigma_m, 0.0, 0.0, 1.0),
            measured: false,
        }
    }

    /// Predicted (height, variance) after `dt` seconds.
    pub fn predict(&self, dt: f64, q: f64) -> (Vector2<f64>, Matrix2<f64>) {
        if !self.measured {
            return (self.x, self.p);
        }
        let dt = dt.max(0.0);
        let f = Matrix2::new(1.0, dt, 0.0, 1.0);
        let qm = Matrix2::new(
            q * dt * dt * dt / 3.0,
            q * dt * dt / 2.0,
            q * dt * dt / 2.0,
            q * dt,
        );
        (f * self.x, f * self.p * f.transpose() + qm)
    }

    /// Update with one Mode C height; the first one initialises the filter
    /// (climb rate unknown: 20 m/s sigma).
    pub fn update(&mut self, dt: f64, q: f64, height_m: f64, sigma_m: f64) {
        let r = sigma_m * sigma_m;
        if !self.measured {
            self.x = Vector2::new(height_m, 0.0);
            self.p = Matrix2::new(r, 0.0, 0.0, 400.0);
            self.measured = true;
            return;
        }
        let (x, p) = self.predict(dt, q);
        let s = p[(0, 0)] + r;
        let k = Vector2::new(p[(0, 0)] / s, p[(1, 0)] / s);
        let nu = height_m - x[0];
        self.x = x + k * nu;
        let mut pn = p - k * Vector2::new(p[(0, 0)], p[(0, 1)]).transpose();
        let t = pn.transpose();
        pn = (pn + t) * 0.5;
        self.p = pn;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    fn params() -> ImmParams {
        ImmParams {
            q: [0.5, 100.0],
            p01_per_s: 0.01,
            p10_per_s: 0.05,
        }
    }

    #[test]
    fn switching_rows_sum_to_one() {
        for dt in [0.0, 0.3, 5.0, 100.0] {
            let pi = switching(&params(), dt);
            for row in pi {
                assert!((row[0] + row[1] - 1.0).abs() < 1e-12);
            }
        }
        assert_eq!(switching(&params(), 0.0), [[1.0, 0.0], [0.0, 1.0]]);
    }

    /// Linear position measurements of a straight target: the normalised
    /// estimation error squared averages to the state dimension.
    /// Mean NEES (combined state vs truth) over `runs` independent runs of
    /// a target whose truth follows the CV model with process noise
    /// `q_truth`, position measured with 50 m noise every 4 s.
    fn mean_nees(params: &ImmParams, q_truth: f64, runs: usize) -> (f64, usize) {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let sigma = 50.0;
        let noise = Normal::new(0.0, sigma).unwrap();
        let unit = Normal::new(0.0, 1.0).unwrap();
        let r = Matrix2::identity() * (sigma * sigma);
        let dt = 4.0;
        let (f_true, q_true) = cv_transition(dt, q_truth);
        let lq = q_true.cholesky().unwrap().l();
        let steps = 40;
        let mut nees_sum = 0.0;
        let mut n = 0usize;
        for _ in 0..runs {
            let mut truth = Vector4::new(1000.0, 2000.0, 200.0, -120.0);
            let z0 = Vector2::new(truth[0], truth[1])
                + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng));
            let mut pinit = Matrix4::zeros();
            pinit[(0, 0)] = sigma * sigma;
            pinit[(1, 1)] = sigma * sigma;
            pinit[(2, 2)] = 150.0 * 150.0;
            pinit[(3, 3)] = 150.0 * 150.0;
            let mut f = Imm::new(Vector4::new(z0[0], z0[1], 0.0, 0.0), pinit, [0.5, 0.5]);
            for k in 1..=steps {
                let w = Vector4::from_fn(|_, _| unit.sample(&mut rng));
                truth = f_true * truth + lq * w;
                let z = Vector2::new(truth[0], truth[1])
                    + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng));
                let pred = f.predict(dt, params);
                let nu = z - Vector2::new(pred.xc[0], pred.xc[1]);
                let m = Linearized {
                    nu,
                    h: Matrix2::identity(),
                    r,
                };
                f = Imm::update(&pred, &m).unwrap();
                if k >= 10 {
                    let (xc, pc) = f.combined();
                    let e = truth - xc;
                    nees_sum += (e.transpose() * pc.try_inverse().unwrap() * e)[(0, 0)];
                    n += 1;
                }
            }
        }
        (nees_sum / n as f64, n)
    }

    /// The single CV model on a CV truth: mean NEES is chi-square(4)/1
    /// averaged; with n samples correlated along each run (about 31 per run,
    /// treat each run as one independent sample of the run mean) the 99.9 %
    /// band of the overall mean is 4 +- 3.3 * sqrt(8 / runs).
    #[test]
    fn nees_is_consistent_cv_only() {
        let cv_only = ImmParams {
            q: [0.5, 0.5],
            p01_per_s: 0.0,
            p10_per_s: 1.0,
        };
        let runs = 200;
        let (mean, _) = mean_nees(&cv_only, 0.5, runs);
        let half = 3.3 * (8.0 / runs as f64).sqrt();
        assert!(
            (mean - 4.0).abs() < half,
            "mean NEES {mean} outside 4 +- {half}"
        );
    }

    /// The IMM on a CV truth: the manoeuvre model only adds covariance, so
    /// the IMM may be conservative but must stay within the same band's
    /// upper limit and not fall below half the dimension.
    #[test]
    fn nees_is_consistent_imm() {
        let runs = 200;
        let (mean, _) = mean_nees(&params(), 0.5, runs);
        let half = 3.3 * (8.0 / runs as f64).sqrt();
        assert!(mean < 4.0 + half && mean > 2.0, "IMM mean NEES {mean}");
        eprintln!("IMM mean NEES {mean}");
    }

    #[test]
    fn maneuver_mode_rises_in_a_turn() {
        let sigma = 30.0;
        let r = Matrix2::identity() * (sigma * sigma);
        let mut pinit = Matrix4::identity() * 900.0;
        pinit[(2, 2)] = 1e4;
        pinit[(3, 3)] = 1e4;
        let mut f = Imm::new(Vector4::new(0.0, 0.0, 200.0, 0.0), pinit, [0.9, 0.1]);
        let omega = 3f64.to_radians();
        let speed = 200.0;
        let mut max_mu1 = 0.0f64;
        for k in 1..=60 {
            let t = 2.0 * k as f64;
            // Straight for 60 s, then a standard-rate turn.
            let truth = if t <= 60.0 {
                Vector2::new(speed * t, 0.0)
            } else {
                let tt = t - 60.0;
                let rad = speed / omega;
                Vector2::new(
                    speed * 60.0 + rad * (omega * tt).sin(),
                    rad * (1.0 - (omega * tt).cos()),
                )
            };
            let pred = f.predict(2.0, &params());
            let m = Linearized {
                nu: truth - Vector2::new(pred.xc[0], pred.xc[1]),
                h: Matrix2::identity(),
                r,
            };
            f = Imm::update(&pred, &m).unwrap();
            if t == 58.0 {
                assert!(f.mu[1] < 0.5, "straight leg flagged: {:?}", f.mu);
            }
            if t > 60.0 {
                max_mu1 = max_mu1.max(f.mu[1]);
            }
        }
        assert!(max_mu1 > 0.5, "turn not flagged: {max_mu1}");
    }

    #[test]
    fn altitude_filter_tracks_climb() {
        let mut a = AltFilter::unknown(6000.0, 4000.0);
        assert!(!a.measured);
        for k in 0..30 {
            a.update(4.0, 1.0, 3000.0 + 10.0 * 4.0 * k as f64, 30.0);
        }
        assert!((a.x[0] - (3000.0 + 10.0 * 4.0 * 29.0)).abs() < 30.0);
        assert!((a.x[1] - 10.0).abs() < 3.0);
    }
}
