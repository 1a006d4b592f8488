//! Kalman filtering kernels: the two-model IMM on the horizontal plane and
//! the separate altitude filter on Mode C. Model 0 is near-constant
//! velocity on (x, y, vx, vy); model 1 is the coordinated turn with the turn
//! rate as a fifth state (x, y, vx, vy, omega), EKF-linearised about its
//! own mixed estimate. Pure arithmetic on nalgebra fixed-size matrices; the
//! measurement linearisation (geo) is done by the caller and handed in as
//! `Linearized`. Must not know about plots, sensors, tracks' lifecycle or
//! output.
//!
//! The prediction is the tracker's hottest arithmetic (every live track once
//! a second, every candidate pairing), so its kernels are unrolled: F's
//! zero and unit entries are skipped, but the remaining terms are summed in
//! the order of the dense nalgebra products, which keeps the results
//! bit-identical to `symmetrize(F P F^T + Q)` (the test module keeps that
//! dense form as the reference and compares exactly).
//!
//! Mixing across the two state dimensions follows Granstrom, Willett and
//! Bar-Shalom, "Systematic approach to IMM mixing for unequal dimension
//! states" (IEEE T-AES 51(4), 2015): mixing into the turn model, the CV
//! estimate is augmented with the turn model's own turn-rate mean and
//! variance (padding with zero would drag the turn rate to zero at every
//! step a CV-dominated track takes, and delay the turn's detection); mixing
//! into the CV model, the turn rate is dropped.

// The IMM formulas index the models' arrays by model number.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Matrix2, Matrix4, Matrix5, SMatrix, SVector, Vector2, Vector4, Vector5};

use super::config::TrackerConfig;

/// Model 0: near-constant velocity; model 1: coordinated turn.
pub(crate) const N_MODELS: usize = 2;
/// Index of the near-constant-velocity model in `mu`.
pub(crate) const MODEL_CV: usize = 0;
/// Index of the coordinated-turn model in `mu` (the manoeuvre flag's).
pub(crate) const MODEL_CT: usize = 1;

/// The IMM's numerical parameters, taken from `TrackerConfig`. The
/// switching probabilities are private: the logarithms the per-step
/// switching matrix needs are derived from them once, here, and must not go
/// stale (set them with `with_switching`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ImmParams {
    /// White-acceleration spectral density of the CV model (m^2/s^3).
    pub q_cv: f64,
    /// White-acceleration spectral density of the CT model (m^2/s^3): speed
    /// changes and turn-rate errors the turn rate state does not absorb.
    pub q_ct: f64,
    /// Spectral density of the CT model's turn-rate random walk (rad^2/s^3).
    pub q_turn_rate: f64,
    /// Turn-rate variance of a new track (rad^2/s^2).
    pub turn_rate_var0: f64,
    /// Switching probabilities per second: CV -> CT and CT -> CV.
    p01_per_s: f64,
    p10_per_s: f64,
    /// ln(1 - p01_per_s) and ln(1 - p10_per_s): the probability of staying
    /// in a model over dt seconds is exp(dt ln(1 - p)).
    ln_keep: [f64; N_MODELS],
}

impl ImmParams {
    pub(crate) fn from_config(cfg: &TrackerConfig) -> Self {
        let w = cfg.filter.turn_rate_noise_deg_s.to_radians();
        let w0 = cfg.filter.init_turn_rate_sigma_deg_s.to_radians();
        ImmParams {
            q_cv: cfg.filter.q_cv,
            q_ct: cfg.filter.q_turn,
            q_turn_rate: w * w,
            turn_rate_var0: w0 * w0,
            p01_per_s: 0.0,
            p10_per_s: 0.0,
            ln_keep: [0.0; N_MODELS],
        }
        .with_switching(
            cfg.filter.p_cv_to_maneuver_per_s,
            cfg.filter.p_maneuver_to_cv_per_s,
        )
    }

    /// The same parameters with other switching probabilities per second
    /// (CV -> CT, CT -> CV).
    pub(crate) fn with_switching(self, p01_per_s: f64, p10_per_s: f64) -> Self {
        ImmParams {
            p01_per_s,
            p10_per_s,
            ln_keep: [(-p01_per_s).ln_1p(), (-p10_per_s).ln_1p()],
            ..self
        }
    }
}

/// The transition matrix F and process noise Q of the white-acceleration
/// model over `dt` seconds (per-axis spectral density `q`).
pub(crate) fn cv_transition(dt: f64, q: f64) -> (Matrix4<f64>, Matrix4<f64>) {
    let mut f = Matrix4::identity();
    f[(0, 2)] = dt;
    f[(1, 3)] = dt;
    (f, cv_noise(dt, q))
}

/// The distinct entries of `cv_noise`: q dt^3 / 3, q dt^2 / 2, q dt.
#[inline]
fn cv_noise_terms(dt: f64, q: f64) -> (f64, f64, f64) {
    let dt2 = dt * dt;
    (q * dt2 * dt / 3.0, q * dt2 / 2.0, q * dt)
}

fn cv_noise(dt: f64, q: f64) -> Matrix4<f64> {
    let (a, b, c) = cv_noise_terms(dt, q);
    let mut qm = Matrix4::zeros();
    qm[(0, 0)] = a;
    qm[(1, 1)] = a;
    qm[(0, 2)] = b;
    qm[(2, 0)] = b;
    qm[(1, 3)] = b;
    qm[(3, 1)] = b;
    qm[(2, 2)] = c;
    qm[(3, 3)] = c;
    qm
}

/// sin(w t) / w, (1 - cos(w t)) / w and their derivatives in w, with the
/// series below |w t| = 1e-3 (where the closed forms lose digits); `(s, c)`
/// is sin_cos(w t), computed once by the caller (it needs it as well).
#[inline]
fn ct_coefficients(w: f64, t: f64, s: f64, c: f64) -> (f64, f64, f64, f64) {
    let wt = w * t;
    if wt.abs() < 1e-3 {
        let t2 = t * t;
        let t3 = t2 * t;
        let a = t - w * w * t3 / 6.0;
        let b = w * t2 / 2.0 - w * w * w * t2 * t2 / 24.0;
        let da = -w * t3 / 3.0;
        let db = t2 / 2.0 - w * w * t2 * t2 / 8.0;
        (a, b, da, db)
    } else {
        let a = s / w;
        let b = (1.0 - c) / w;
        let da = (t * c * w - s) / (w * w);
        let db = (t * s * w - (1.0 - c)) / (w * w);
        (a, b, da, db)
    }
}

/// The non-trivial entries of the coordinated-turn Jacobian F over one
/// step (the rest is the identity): F = [[1, 0, a, -b, f04], [0, 1, b, a,
/// f14], [0, 0, c, -s, f24], [0, 0, s, c, f34], [0, 0, 0, 0, 1]].
#[derive(Debug, Clone, Copy)]
struct CtJacobian {
    a: f64,
    b: f64,
    c: f64,
    s: f64,
    f04: f64,
    f14: f64,
    f24: f64,
    f34: f64,
}

/// The coordinated-turn motion of `x` over `dt`: predicted state and the
/// Jacobian's entries.
#[inline]
fn ct_motion(x: &Vector5<f64>, dt: f64) -> (Vector5<f64>, CtJacobian) {
    let (vx, vy, w) = (x[2], x[3], x[4]);
    let (s, c) = (w * dt).sin_cos();
    let (a, b, da, db) = ct_coefficients(w, dt, s, c);
    let xn = Vector5::new(
        x[0] + a * vx - b * vy,
        x[1] + b * vx + a * vy,
        c * vx - s * vy,
        s * vx + c * vy,
        w,
    );
    let jac = CtJacobian {
        a,
        b,
        c,
        s,
        f04: da * vx - db * vy,
        f14: db * vx + da * vy,
        f24: -dt * (s * vx + c * vy),
        f34: dt * (c * vx - s * vy),
    };
    (xn, jac)
}

#[cfg(test)]
/// The coordinated-turn motion over `dt` seconds from `x` = (x, y, vx, vy,
/// omega; omega counter-clockwise positive): the predicted state, the
/// Jacobian of the motion at `x` and the process noise (white acceleration
/// `q` on the kinematic states, turn-rate random walk `q_w`).
pub(crate) fn ct_transition(
    x: &Vector5<f64>,
    dt: f64,
    q: f64,
    q_w: f64,
) -> (Vector5<f64>, Matrix5<f64>, Matrix5<f64>) {
    let (xn, j) = ct_motion(x, dt);
    let mut f = Matrix5::identity();
    f[(0, 2)] = j.a;
    f[(0, 3)] = -j.b;
    f[(1, 2)] = j.b;
    f[(1, 3)] = j.a;
    f[(2, 2)] = j.c;
    f[(2, 3)] = -j.s;
    f[(3, 2)] = j.s;
    f[(3, 3)] = j.c;
    f[(0, 4)] = j.f04;
    f[(1, 4)] = j.f14;
    f[(2, 4)] = j.f24;
    f[(3, 4)] = j.f34;
    let mut qm = Matrix5::zeros();
    qm.fixed_view_mut::<4, 4>(0, 0).copy_from(&cv_noise(dt, q));
    qm[(4, 4)] = q_w * dt;
    (xn, f, qm)
}

/// The Markov switching matrix over `dt` seconds, row i = from model i.
#[inline]
pub(crate) fn switching(params: &ImmParams, dt: f64) -> [[f64; 2]; 2] {
    // A per-second probability compounded over dt, 1 - (1 - p)^dt, from
    // the precomputed logarithm: one expm1 per model instead of a pow. A
    // zero-length step does not switch (also for p = 1, where 0 * ln 0
    // would be NaN), and a long gap tends to the stationary mix.
    let dt = dt.max(0.0);
    if dt == 0.0 {
        return [[1.0, 0.0], [0.0, 1.0]];
    }
    let p01 = -(dt * params.ln_keep[MODEL_CV]).exp_m1();
    let p10 = -(dt * params.ln_keep[MODEL_CT]).exp_m1();
    [[1.0 - p01, p01], [p10, 1.0 - p10]]
}

/// IMM state: each model's mean and covariance plus the mode probabilities.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Imm {
    pub x_cv: Vector4<f64>,
    pub p_cv: Matrix4<f64>,
    pub x_ct: Vector5<f64>,
    pub p_ct: Matrix5<f64>,
    /// Mode probabilities, indexed by `MODEL_CV` and `MODEL_CT`.
    pub mu: [f64; N_MODELS],
    /// Each model's cross-covariance of its state error with the error of
    /// the height the track's 2-D plots are projected at (the consider
    /// parameter: see `Linearized::j`).
    pub c_cv: Vector4<f64>,
    pub c_ct: Vector5<f64>,
}

/// An IMM prediction to some time, before any measurement.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Prediction {
    pub x_cv: Vector4<f64>,
    pub p_cv: Matrix4<f64>,
    pub x_ct: Vector5<f64>,
    pub p_ct: Matrix5<f64>,
    /// Predicted mode probabilities.
    pub c: [f64; N_MODELS],
    /// Moment-matched combination of the kinematic states (x, y, vx, vy).
    pub xc: Vector4<f64>,
    pub pc: Matrix4<f64>,
    /// Predicted cross-covariances with the height error, per model and
    /// combined (the height error's mean is zero in every model, so the
    /// combination has no spread term).
    pub c_cv: Vector4<f64>,
    pub c_ct: Vector5<f64>,
    pub cc: Vector4<f64>,
}

/// The mixing step's result: predicted mode probabilities and each model's
/// mixed initial condition.
struct Mixed {
    c: [f64; N_MODELS],
    x0_cv: Vector4<f64>,
    p0_cv: Matrix4<f64>,
    x0_ct: Vector5<f64>,
    p0_ct: Matrix5<f64>,
    c0_cv: Vector4<f64>,
    c0_ct: Vector5<f64>,
}

/// A measurement linearised at the combined prediction: innovation
/// `nu = z - h(xc)`, Jacobian `h = dz/d(x, y)` and noise covariance `r`.
///
/// A 2-D plot is compared at the track's height, whose error `b` is common
/// to all the track's plots, so it is not noise: the filter carries it as
/// a Schmidt-Kalman consider parameter (Schmidt 1966; Simon, "Optimal
/// State Estimation", 7.4). `j = dz/db` and `var_b` its variance; the
/// filter is not asked to estimate `b`, but its state error's correlation
/// with `b` (`Imm::c_*`) is kept, so plots of one sensor, all shifted
/// alike, do not count the shift again, while a second sensor's plots,
/// shifted otherwise, see the difference with the right covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Linearized {
    pub nu: Vector2<f64>,
    pub h: Matrix2<f64>,
    pub r: Matrix2<f64>,
    pub j: Vector2<f64>,
    pub var_b: f64,
}

impl Linearized {
    /// The innovation covariance against a (position) covariance `pp` and
    /// the position's cross-covariance `cp` with the height error:
    /// `H P H' + H c j' + j c' H' + j j' var_b + R`.
    fn innovation_cov(&self, pp: &Matrix2<f64>, cp: &Vector2<f64>) -> Matrix2<f64> {
        let hc = self.h * cp;
        let hcj = hc * self.j.transpose();
        self.h * pp * self.h.transpose()
            + hcj
            + hcj.transpose()
            + self.j * self.j.transpose() * self.var_b
            + self.r
    }
}

/// (P + P^T) / 2 in place, entry by entry (the same values as the dense
/// expression: each pair is averaged once and mirrored).
#[inline]
fn symmetrize<const N: usize>(p: &mut SMatrix<f64, N, N>) {
    for j in 0..N {
        for i in 0..=j {
            let v = (p[(i, j)] + p[(j, i)]) * 0.5;
            p[(i, j)] = v;
            p[(j, i)] = v;
        }
    }
}

fn head4(x: &Vector5<f64>) -> Vector4<f64> {
    x.fixed_rows::<4>(0).into_owned()
}

fn head44(p: &Matrix5<f64>) -> Matrix4<f64> {
    p.fixed_view::<4, 4>(0, 0).into_owned()
}

/// Combines means and covariances of one dimension with weights `w` (sum
/// 1): `sum_j w_j x_j` and `sum_j w_j (P_j + d_j d_j^T)`, with exactly the
/// operations, in exactly the order, of the dense nalgebra expression
/// (bit-identical to it), unrolled and without temporaries. Every entry is
/// computed: the inputs need not be exactly symmetric (a new track's
/// covariance `J R J^T` is not, to rounding).
#[inline]
fn mix<const N: usize>(
    x: &[SVector<f64, N>; N_MODELS],
    p: &[SMatrix<f64, N, N>; N_MODELS],
    w: &[f64; N_MODELS],
) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
    let mut xc = SVector::<f64, N>::zeros();
    for i in 0..N {
        // The leading `0.0 +` is the accumulator's start (it turns a -0.0
        // into +0.0, as the dense sum does).
        xc[i] = 0.0 + x[0][i] * w[0] + x[1][i] * w[1];
    }
    let d0 = x[0] - xc;
    let d1 = x[1] - xc;
    let mut pc = SMatrix::<f64, N, N>::zeros();
    for j in 0..N {
        for i in 0..N {
            pc[(i, j)] =
                0.0 + (p[0][(i, j)] + d0[i] * d0[j]) * w[0] + (p[1][(i, j)] + d1[i] * d1[j]) * w[1];
        }
    }
    (xc, pc)
}

/// Combines the models' cross-covariances with the height error with
/// weights `w` (the height error's mean is zero in both, so no spread).
#[inline]
fn mix_cross<const N: usize>(
    c: &[SVector<f64, N>; N_MODELS],
    w: &[f64; N_MODELS],
) -> SVector<f64, N> {
    let mut cc = SVector::<f64, N>::zeros();
    for i in 0..N {
        cc[i] = 0.0 + c[0][i] * w[0] + c[1][i] * w[1];
    }
    cc
}

/// The CT Jacobian times a vector (the cross-covariance's prediction).
#[inline]
fn ct_jacobian_times(j: &CtJacobian, v: &Vector5<f64>) -> Vector5<f64> {
    let (a, nb, b, c, ns, s) = (j.a, -j.b, j.b, j.c, -j.s, j.s);
    Vector5::new(
        ((v[0] + a * v[2]) + nb * v[3]) + j.f04 * v[4],
        ((v[1] + b * v[2]) + a * v[3]) + j.f14 * v[4],
        (c * v[2] + ns * v[3]) + j.f24 * v[4],
        (s * v[2] + c * v[3]) + j.f34 * v[4],
        v[4],
    )
}

/// The CV prediction of a mean: F x with F's zero and unit entries
/// skipped (the same sums as the dense product).
#[inline]
fn cv_predict_state(x: &Vector4<f64>, dt: f64) -> Vector4<f64> {
    Vector4::new(x[0] + dt * x[2], x[1] + dt * x[3], x[2], x[3])
}

/// The CV prediction of a covariance: F P F^T + Q, symmetrized. F's zero
/// and unit entries are skipped; the remaining terms are summed in the
/// dense product's order (k ascending), so the result is bit-identical to
/// `symmetrize(F * P * F^T + Q)` for finite input (up to the sign of an
/// exact zero).
#[inline]
fn cv_predict_cov(p: &Matrix4<f64>, dt: f64, q: f64) -> Matrix4<f64> {
    // M = F P: rows 0 and 1 pick up dt times the velocity rows.
    let mut m = *p;
    for j in 0..4 {
        m[(0, j)] = p[(0, j)] + dt * p[(2, j)];
        m[(1, j)] = p[(1, j)] + dt * p[(3, j)];
    }
    // N = M F^T: columns 0 and 1 likewise.
    let mut n = m;
    for i in 0..4 {
        n[(i, 0)] = m[(i, 0)] + dt * m[(i, 2)];
        n[(i, 1)] = m[(i, 1)] + dt * m[(i, 3)];
    }
    let (qa, qb, qc) = cv_noise_terms(dt, q);
    n[(0, 0)] += qa;
    n[(1, 1)] += qa;
    n[(0, 2)] += qb;
    n[(2, 0)] += qb;
    n[(1, 3)] += qb;
    n[(3, 1)] += qb;
    n[(2, 2)] += qc;
    n[(3, 3)] += qc;
    symmetrize(&mut n);
    n
}

/// Rows `0..R` of M = F P for the CT Jacobian F (`R` = 5 for the whole
/// product, 4 when only the kinematic block of F P F^T is wanted). Same
/// terms and order as the dense product, zero and unit entries skipped.
#[inline]
fn ct_f_times<const R: usize>(j: &CtJacobian, p: &Matrix5<f64>) -> SMatrix<f64, R, 5> {
    let (a, nb, b, c, ns, s) = (j.a, -j.b, j.b, j.c, -j.s, j.s);
    let mut m = SMatrix::<f64, R, 5>::zeros();
    for k in 0..5 {
        let (p0, p1, p2, p3, p4) = (p[(0, k)], p[(1, k)], p[(2, k)], p[(3, k)], p[(4, k)]);
        m[(0, k)] = ((p0 + a * p2) + nb * p3) + j.f04 * p4;
        m[(1, k)] = ((p1 + b * p2) + a * p3) + j.f14 * p4;
        m[(2, k)] = (c * p2 + ns * p3) + j.f24 * p4;
        m[(3, k)] = (s * p2 + c * p3) + j.f34 * p4;
        if R > 4 {
            m[(4, k)] = p4;
        }
    }
    m
}

/// Entry (i, 0..4) of M F^T for one row `mi` of M = F P: the kinematic
/// columns of the CT sandwich.
#[inline]
fn ct_times_ft(j: &CtJacobian, mi: [f64; 5]) -> [f64; 4] {
    let (a, nb, b, c, ns, s) = (j.a, -j.b, j.b, j.c, -j.s, j.s);
    let [m0, m1, m2, m3, m4] = mi;
    [
        ((m0 + a * m2) + nb * m3) + j.f04 * m4,
        ((m1 + b * m2) + a * m3) + j.f14 * m4,
        (c * m2 + ns * m3) + j.f24 * m4,
        (s * m2 + c * m3) + j.f34 * m4,
    ]
}

/// The CT prediction of a covariance: F P F^T + Q, symmetrized, F the
/// Jacobian `j` over `dt`; bit-identical to the dense expression in the way
/// `cv_predict_cov` is.
#[inline]
fn ct_predict_cov(p: &Matrix5<f64>, j: &CtJacobian, dt: f64, q: f64, q_w: f64) -> Matrix5<f64> {
    let m = ct_f_times::<5>(j, p);
    let mut n = Matrix5::zeros();
    for i in 0..5 {
        let row = [m[(i, 0)], m[(i, 1)], m[(i, 2)], m[(i, 3)], m[(i, 4)]];
        let k = ct_times_ft(j, row);
        for c in 0..4 {
            n[(i, c)] = k[c];
        }
        n[(i, 4)] = row[4];
    }
    add_cv_noise(&mut n, dt, q);
    n[(4, 4)] += q_w * dt;
    symmetrize(&mut n);
    n
}

/// Adds the white-acceleration noise of `cv_noise` to the kinematic block
/// of `n` (its non-zero entries only).
#[inline]
fn add_cv_noise<const N: usize>(n: &mut SMatrix<f64, N, N>, dt: f64, q: f64) {
    let (qa, qb, qc) = cv_noise_terms(dt, q);
    n[(0, 0)] += qa;
    n[(1, 1)] += qa;
    n[(0, 2)] += qb;
    n[(2, 0)] += qb;
    n[(1, 3)] += qb;
    n[(3, 1)] += qb;
    n[(2, 2)] += qc;
    n[(3, 3)] += qc;
}

/// Combines per-model kinematic means and covariances with weights `w`
/// (sum 1).
pub(crate) fn combine(
    x: &[Vector4<f64>; N_MODELS],
    p: &[Matrix4<f64>; N_MODELS],
    w: &[f64; N_MODELS],
) -> (Vector4<f64>, Matrix4<f64>) {
    mix(x, p, w)
}

/// The Kalman update of one model (Joseph form) with the combined
/// innovation shifted by the model's own position offset from the combined
/// prediction, and the Schmidt-Kalman consider term of `m` (state error
/// cross-covariance `c` with the height error); returns the state,
/// covariance, cross-covariance and log-likelihood.
fn model_update<const N: usize>(
    x: &SVector<f64, N>,
    p: &SMatrix<f64, N, N>,
    c: &SVector<f64, N>,
    xc_pos: &Vector2<f64>,
    m: &Linearized,
) -> Option<ModelUpdate<N>> {
    let mut h = SMatrix::<f64, 2, N>::zeros();
    h.fixed_view_mut::<2, 2>(0, 0).copy_from(&m.h);
    let dpos = Vector2::new(x[0] - xc_pos[0], x[1] - xc_pos[1]);
    let nu = m.nu - m.h * dpos;
    let cj = c * m.j.transpose();
    let ph = p * h.transpose() + cj;
    let hcj = h * cj;
    let rb = m.j * m.j.transpose() * m.var_b + m.r;
    let s = h * p * h.transpose() + hcj + hcj.transpose() + rb;
    let det = s.determinant();
    if !(det.is_finite() && det > 0.0) {
        return None;
    }
    let s_inv = s.try_inverse()?;
    let k = ph * s_inv;
    let xn = x + k * nu;
    let ikh = SMatrix::<f64, N, N>::identity() - k * h;
    let kj = k * m.j;
    let a_c = ikh * c;
    let cross = a_c * kj.transpose();
    let mut pn = ikh * p * ikh.transpose() - cross - cross.transpose() + k * rb * k.transpose();
    symmetrize(&mut pn);
    let cn = a_c - kj * m.var_b;
    let d2 = (nu.transpose() * s_inv * nu)[(0, 0)];
    Some(ModelUpdate {
        x: xn,
        p: pn,
        c: cn,
        log_likelihood: -0.5 * d2 - 0.5 * det.ln(),
    })
}

/// One model's updated state, covariance and cross-covariance with the
/// height error, and the measurement's log-likelihood under it.
struct ModelUpdate<const N: usize> {
    x: SVector<f64, N>,
    p: SMatrix<f64, N, N>,
    c: SVector<f64, N>,
    log_likelihood: f64,
}

impl Imm {
    /// A new filter with the same kinematic state in both models; the turn
    /// model starts at zero turn rate with the configured variance.
    pub(crate) fn new(
        x: Vector4<f64>,
        p: Matrix4<f64>,
        mu: [f64; N_MODELS],
        params: &ImmParams,
    ) -> Self {
        let mut x_ct = Vector5::zeros();
        x_ct.fixed_rows_mut::<4>(0).copy_from(&x);
        let mut p_ct = Matrix5::zeros();
        p_ct.fixed_view_mut::<4, 4>(0, 0).copy_from(&p);
        p_ct[(4, 4)] = params.turn_rate_var0;
        Imm {
            x_cv: x,
            p_cv: p,
            x_ct,
            p_ct,
            mu,
            c_cv: Vector4::zeros(),
            c_ct: Vector5::zeros(),
        }
    }

    /// Sets both models' cross-covariance with the height error to the
    /// same kinematic vector `c` (a new track: its position error is the
    /// first plot's shift with the height error).
    pub(crate) fn with_height_cross(mut self, c: Vector4<f64>) -> Self {
        self.c_cv = c;
        self.c_ct.fixed_rows_mut::<4>(0).copy_from(&c);
        self.c_ct[4] = 0.0;
        self
    }

    /// Scales the cross-covariance with the height error by `f`: the
    /// track's height was re-estimated, and the new error keeps the share
    /// `f` of the old one (0: a new, independent height).
    pub(crate) fn scale_height_cross(&mut self, f: f64) {
        self.c_cv *= f;
        self.c_ct *= f;
    }

    /// Combined kinematic estimate (x, y, vx, vy) and its covariance.
    pub(crate) fn combined(&self) -> (Vector4<f64>, Matrix4<f64>) {
        combine(
            &[self.x_cv, head4(&self.x_ct)],
            &[self.p_cv, head44(&self.p_ct)],
            &self.mu,
        )
    }

    /// The IMM mixing step for a step of `dt >= 0` seconds: predicted mode
    /// probabilities and each model's mixed initial condition.
    #[inline]
    fn mixed(&self, dt: f64, params: &ImmParams) -> Mixed {
        let pi = switching(params, dt);
        let mut c = [0.0; N_MODELS];
        for j in 0..N_MODELS {
            for i in 0..N_MODELS {
                c[j] += pi[i][j] * self.mu[i];
            }
        }
        let weights = |j: usize| {
            let mut w = [0.0; N_MODELS];
            for i in 0..N_MODELS {
                w[i] = if c[j] > 0.0 {
                    pi[i][j] * self.mu[i] / c[j]
                } else {
                    self.mu[i]
                };
            }
            w
        };
        let (w_cv, w_ct) = (weights(MODEL_CV), weights(MODEL_CT));
        // Into CV: the turn model's kinematic part, its turn rate dropped.
        let (x0_cv, p0_cv) = mix(
            &[self.x_cv, head4(&self.x_ct)],
            &[self.p_cv, head44(&self.p_ct)],
            &w_cv,
        );
        // Into CT: the CV estimate augmented with the turn model's own turn
        // rate and variance (no cross-covariance: CV has no opinion on it).
        let mut aug_x = self.x_ct;
        aug_x.fixed_rows_mut::<4>(0).copy_from(&self.x_cv);
        let mut aug_p = Matrix5::zeros();
        aug_p.fixed_view_mut::<4, 4>(0, 0).copy_from(&self.p_cv);
        aug_p[(4, 4)] = self.p_ct[(4, 4)];
        let (x0_ct, p0_ct) = mix(&[aug_x, self.x_ct], &[aug_p, self.p_ct], &w_ct);
        let c0_cv = mix_cross(&[self.c_cv, head4(&self.c_ct)], &w_cv);
        let mut aug_c = self.c_ct;
        aug_c.fixed_rows_mut::<4>(0).copy_from(&self.c_cv);
        let c0_ct = mix_cross(&[aug_c, self.c_ct], &w_ct);
        Mixed {
            c,
            x0_cv,
            p0_cv,
            x0_ct,
            p0_ct,
            c0_cv,
            c0_ct,
        }
    }

    /// Mixing and per-model prediction over `dt` seconds (dt <= 0 mixes
    /// without moving: the tracker never predicts backwards).
    pub(crate) fn predict(&self, dt: f64, params: &ImmParams) -> Prediction {
        let dt = dt.max(0.0);
        let m = self.mixed(dt, params);
        let x_cv = cv_predict_state(&m.x0_cv, dt);
        let p_cv = cv_predict_cov(&m.p0_cv, dt, params.q_cv);
        let (x_ct, jac) = ct_motion(&m.x0_ct, dt);
        let p_ct = ct_predict_cov(&m.p0_ct, &jac, dt, params.q_ct, params.q_turn_rate);
        let (xc, pc) = combine(&[x_cv, head4(&x_ct)], &[p_cv, head44(&p_ct)], &m.c);
        let c_cv = cv_predict_state(&m.c0_cv, dt);
        let c_ct = ct_jacobian_times(&jac, &m.c0_ct);
        let cc = mix_cross(&[c_cv, head4(&c_ct)], &m.c);
        Prediction {
            x_cv,
            p_cv,
            x_ct,
            p_ct,
            c: m.c,
            xc,
            pc,
            c_cv,
            c_ct,
            cc,
        }
    }

    /// Measurement update of every model from a prediction; returns the
    /// updated filter. Each model's innovation is the combined one shifted
    /// by the model's own position offset (one linearisation point for all
    /// models, the usual IMM-EKF shortcut). `None` if an innovation
    /// covariance is not positive definite.
    pub(crate) fn update(pred: &Prediction, m: &Linearized) -> Option<Imm> {
        let xc_pos = Vector2::new(pred.xc[0], pred.xc[1]);
        let cv = model_update(&pred.x_cv, &pred.p_cv, &pred.c_cv, &xc_pos, m)?;
        let ct = model_update(&pred.x_ct, &pred.p_ct, &pred.c_ct, &xc_pos, m)?;
        let (l0, l1) = (cv.log_likelihood, ct.log_likelihood);
        let ll = [l0, l1];
        let lmax = l0.max(l1);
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
        Some(Imm {
            x_cv: cv.x,
            p_cv: cv.p,
            x_ct: ct.x,
            p_ct: ct.p,
            mu,
            c_cv: cv.c,
            c_ct: ct.c,
        })
    }
}

/// Innovation covariance and normalised distance squared of a linearised
/// measurement against the combined prediction.
pub(crate) fn gate_distance(pred: &Prediction, m: &Linearized) -> Option<(f64, Matrix2<f64>)> {
    let pp = pred.pc.fixed_view::<2, 2>(0, 0).into_owned();
    let s = m.innovation_cov(&pp, &Vector2::new(pred.cc[0], pred.cc[1]));
    let s_inv = s.try_inverse()?;
    let d2 = (m.nu.transpose() * s_inv * m.nu)[(0, 0)];
    if d2.is_finite() && d2 >= 0.0 {
        Some((d2, s))
    } else {
        None
    }
}

/// Where a track's height comes from, best first: a barometric Mode C
/// height, a 3-D radar's elevation, the geometry of several 2-D sensors'
/// slant ranges (`tracker::height`), or nothing (the default cruise height,
/// a guess the projection needs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum HeightSource {
    None,
    Geometric,
    Radar3d,
    ModeC,
}

impl HeightSource {
    /// The tracks table's `alt_source` text.
    pub(crate) fn label(self) -> &'static str {
        match self {
            HeightSource::None => "none",
            HeightSource::Geometric => "geometric",
            HeightSource::Radar3d => "radar_3d",
            HeightSource::ModeC => "mode_c",
        }
    }
}

/// Altitude filter: state (height, climb rate), fed by the best height
/// source the track has (`HeightSource`). A track with no measured height
/// keeps the configured default and its large uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct AltFilter {
    pub x: Vector2<f64>,
    pub p: Matrix2<f64>,
    /// The source of the heights filtered so far.
    pub source: HeightSource,
}

impl AltFilter {
    pub(crate) fn unknown(default_m: f64, sigma_m: f64) -> Self {
        AltFilter {
            x: Vector2::new(default_m, 0.0),
            p: Matrix2::new(sigma_m * sigma_m, 0.0, 0.0, 1.0),
            source: HeightSource::None,
        }
    }

    /// A measured height, not the default guess.
    pub(crate) fn known(&self) -> bool {
        self.source != HeightSource::None
    }

    /// A Mode C height, with the barometric error the bias control's
    /// height nuisance models.
    pub(crate) fn barometric(&self) -> bool {
        self.source == HeightSource::ModeC
    }

    /// A height estimated elsewhere (the geometric fit), replacing the
    /// state: the fit's window overlaps the earlier fits', so it is not
    /// fused with them.
    pub(crate) fn set(&mut self, x: Vector2<f64>, p: Matrix2<f64>, source: HeightSource) {
        self.x = x;
        self.p = p;
        self.source = source;
    }

    /// Predicted (height, variance) after `dt` seconds.
    pub(crate) fn predict(&self, dt: f64, q: f64) -> (Vector2<f64>, Matrix2<f64>) {
        if !self.known() {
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

    /// Update with one height of `source`. The first height of a better
    /// source than the filter's (re)initialises it (climb rate unknown:
    /// 20 m/s sigma): a barometric height and a geometric one differ by the
    /// pressure field, so they are not mixed; a worse source is ignored.
    pub(crate) fn update(
        &mut self,
        dt: f64,
        q: f64,
        height_m: f64,
        sigma_m: f64,
        source: HeightSource,
    ) {
        let r = sigma_m * sigma_m;
        if source < self.source {
            return;
        }
        if source > self.source {
            self.x = Vector2::new(height_m, 0.0);
            self.p = Matrix2::new(r, 0.0, 0.0, 400.0);
            self.source = source;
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
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    fn params() -> ImmParams {
        ImmParams::from_config(&TrackerConfig::default())
    }

    /// The CV model alone: a switching matrix that never leaves CV and all
    /// the probability on it make the IMM a plain Kalman filter.
    fn cv_only() -> ImmParams {
        params().with_switching(0.0, 1.0)
    }

    const SIGMA: f64 = 50.0;
    const DT: f64 = 4.0;

    fn start(z: Vector2<f64>, params: &ImmParams, mu: [f64; 2]) -> Imm {
        let mut p = Matrix4::zeros();
        p[(0, 0)] = SIGMA * SIGMA;
        p[(1, 1)] = SIGMA * SIGMA;
        p[(2, 2)] = 150.0 * 150.0;
        p[(3, 3)] = 150.0 * 150.0;
        Imm::new(Vector4::new(z[0], z[1], 0.0, 0.0), p, mu, params)
    }

    fn step(f: &Imm, z: Vector2<f64>, params: &ImmParams) -> Imm {
        let pred = f.predict(DT, params);
        let m = Linearized {
            nu: z - Vector2::new(pred.xc[0], pred.xc[1]),
            h: Matrix2::identity(),
            r: Matrix2::identity() * (SIGMA * SIGMA),
            j: Vector2::zeros(),
            var_b: 0.0,
        };
        Imm::update(&pred, &m).unwrap()
    }

    /// Position NEES, averaged over runs, at the last step of a CV target
    /// seen by one sensor, or alternately by two, whose plots a common,
    /// unknown height error `b` (sigma 4 km) shifts by `j_a b` and `j_b b`
    /// (plane measurements, so `h` = I, and the first plot's shift is
    /// `j_a b` wherever the track starts). With the consider term
    /// (`consider`) the filter carries b's effect; without it, b is left
    /// out of the filter altogether, as a track living in its one sensor's
    /// projection used to be.
    fn height_nees(consider: bool, sensors: usize, runs: usize, steps: usize) -> f64 {
        let p = cv_only();
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let var_b = 4000.0f64 * 4000.0;
        let js = [Vector2::new(0.06, 0.0), Vector2::new(-0.03, 0.05)];
        let r = Matrix2::identity() * (SIGMA * SIGMA);
        let mut sum = 0.0;
        for _ in 0..runs {
            let truth = truth_run(&mut rng, &p, None, steps);
            let b = 4000.0 * unit.sample(&mut rng);
            let plot = |k: usize, rng: &mut ChaCha8Rng| {
                Vector2::new(truth[k][0], truth[k][1])
                    + js[k % sensors] * b
                    + Vector2::new(SIGMA * unit.sample(rng), SIGMA * unit.sample(rng))
            };
            let z0 = plot(0, &mut rng);
            let mut p0 = Matrix4::zeros();
            let mut pp = r;
            if consider {
                pp += js[0] * js[0].transpose() * var_b;
            }
            p0.fixed_view_mut::<2, 2>(0, 0).copy_from(&pp);
            p0[(2, 2)] = 150.0 * 150.0;
            p0[(3, 3)] = 150.0 * 150.0;
            let g = js[0] * var_b;
            let mut f = Imm::new(Vector4::new(z0[0], z0[1], 0.0, 0.0), p0, [1.0, 0.0], &p);
            if consider {
                f = f.with_height_cross(Vector4::new(g[0], g[1], 0.0, 0.0));
            }
            for k in 1..=steps {
                let pred = f.predict(DT, &p);
                let z = plot(k, &mut rng);
                let j = js[k % sensors];
                let m = Linearized {
                    nu: z - Vector2::new(pred.xc[0], pred.xc[1]),
                    h: Matrix2::identity(),
                    r,
                    // z = h(x, height used) - j b: a plot shifted by +j b
                    // has dz/db = -j.
                    j: if consider { -j } else { Vector2::zeros() },
                    var_b: if consider { var_b } else { 0.0 },
                };
                f = Imm::update(&pred, &m).unwrap();
            }
            let (xc, pc) = f.combined();
            let e = Vector2::new(xc[0] - truth[steps][0], xc[1] - truth[steps][1]);
            let pp = pc.fixed_view::<2, 2>(0, 0).into_owned();
            sum += (e.transpose() * pp.try_inverse().unwrap() * e)[(0, 0)];
        }
        sum / runs as f64
    }

    #[test]
    fn a_common_height_error_as_a_consider_parameter_keeps_the_filter_consistent() {
        let runs = 400;
        // Mean of `runs` chi-square(2) draws: sigma 2 / sqrt(runs) = 0.1.
        for sensors in [1, 2] {
            let with = height_nees(true, sensors, runs, 30);
            assert!((with - 2.0).abs() < 0.4, "{sensors} sensors: {with}");
        }
        // Left out, the shift (240 m a sigma) is in the state's error but
        // not in its covariance.
        let without = height_nees(false, 1, runs, 30);
        assert!(without > 10.0, "left out: {without}");
    }

    #[test]
    fn consider_term_of_zero_variance_is_the_plain_update() {
        let p = params();
        let mut f = start(Vector2::new(1000.0, -500.0), &p, [0.5, 0.5]);
        let pred = f.predict(DT, &p);
        let plain = Linearized {
            nu: Vector2::new(30.0, -20.0),
            h: Matrix2::new(0.8, 0.6, -0.6, 0.8),
            r: Matrix2::identity() * (SIGMA * SIGMA),
            j: Vector2::zeros(),
            var_b: 0.0,
        };
        let consider = Linearized {
            j: Vector2::new(0.07, 0.0),
            ..plain
        };
        let a = Imm::update(&pred, &plain).unwrap();
        let b = Imm::update(&pred, &consider).unwrap();
        assert_eq!(a.x_cv, b.x_cv);
        assert_eq!(a.p_cv, b.p_cv);
        assert_eq!(a.p_ct, b.p_ct);
        // With a variance, the same sensor's shift is taken as the
        // track's: the first plot's shift explains the second's.
        f = f.with_height_cross(Vector4::new(-0.07 * 1.0e6, 0.0, 0.0, 0.0));
        let pred = f.predict(DT, &p);
        let with_var = Linearized {
            var_b: 1.0e6,
            h: Matrix2::identity(),
            ..consider
        };
        let (_, s_with) = gate_distance(&pred, &with_var).unwrap();
        let (_, s_plain) = gate_distance(
            &pred,
            &Linearized {
                h: Matrix2::identity(),
                ..plain
            },
        )
        .unwrap();
        assert!(s_with[(0, 0)] < s_plain[(0, 0)], "{s_with} {s_plain}");
    }

    /// Chi-square quantile (Wilson-Hilferty; relative error below 1e-3 for
    /// the hundreds of degrees of freedom used here).
    fn chi2_quantile(k: f64, z: f64) -> f64 {
        let a = 2.0 / (9.0 * k);
        k * (1.0 - a + z * a.sqrt()).powi(3)
    }

    #[test]
    fn ct_transition_matches_the_circle_and_its_jacobian() {
        let w = 3f64.to_radians();
        let x = Vector5::new(100.0, -50.0, 200.0, 30.0, w);
        let t = 7.0;
        let (xn, f, _) = ct_transition(&x, t, 0.0, 0.0);
        // Exact circular motion: the velocity rotated by w t, the position
        // moved along the arc.
        let (s, c) = (w * t).sin_cos();
        assert!((xn[2] - (c * 200.0 - s * 30.0)).abs() < 1e-9);
        assert!((xn[3] - (s * 200.0 + c * 30.0)).abs() < 1e-9);
        let speed = (200f64.powi(2) + 30f64.powi(2)).sqrt();
        let chord = ((xn[0] - 100.0).powi(2) + (xn[1] + 50.0).powi(2)).sqrt();
        assert!((chord - 2.0 * speed / w * (w * t / 2.0).sin()).abs() < 1e-6);
        // Jacobian against central differences, on both sides of the
        // series switch-over.
        for w in [3f64.to_radians(), 1e-5, 0.0] {
            let x = Vector5::new(100.0, -50.0, 200.0, 30.0, w);
            let (_, f, _) = ct_transition(&x, t, 0.0, 0.0);
            for k in 0..5 {
                let h = if k == 4 { 1e-6 } else { 1e-3 };
                let mut a = x;
                let mut b = x;
                a[k] += h;
                b[k] -= h;
                let d = (ct_transition(&a, t, 0.0, 0.0).0 - ct_transition(&b, t, 0.0, 0.0).0)
                    / (2.0 * h);
                for r in 0..5 {
                    assert!(
                        (d[r] - f[(r, k)]).abs() < 1e-4 * (1.0 + f[(r, k)].abs()),
                        "w {w} d{r}/d{k}: {} vs {}",
                        d[r],
                        f[(r, k)]
                    );
                }
            }
        }
        let _ = f;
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

    proptest! {
        /// The switching matrix from the precomputed logarithms agrees with
        /// the direct 1 - (1 - p)^dt to rounding: the relative error of
        /// exp(dt ln(1 - p)) is a few ulp of dt |ln(1 - p)| (below 10 here),
        /// so 1e-13 of the stay probability, and the switch probability,
        /// computed with expm1, is the more accurate of the two.
        #[test]
        fn switching_matches_the_direct_power(p01 in 0.0f64..0.5, p10 in 0.0f64..1.0,
                                              dt in prop_oneof![Just(0.0), 0.0f64..60.0, 0.0f64..1e-3]) {
            let pi = switching(&params().with_switching(p01, p10), dt);
            for (i, p) in [p01, p10].into_iter().enumerate() {
                let keep = (1.0 - p).powf(dt);
                let switch = 1.0 - keep;
                prop_assert!((pi[i][i] - keep).abs() <= 1e-13 * keep + 1e-16, "{i}: {} vs {keep}", pi[i][i]);
                prop_assert!((pi[i][1 - i] - switch).abs() <= 1e-12 * switch + 2e-16, "{i}: {} vs {switch}", pi[i][1 - i]);
            }
        }
    }

    #[test]
    fn mixing_keeps_the_overall_mean() {
        let p = params();
        let mut f = start(Vector2::new(0.0, 0.0), &p, [0.6, 0.4]);
        f.x_ct[0] += 300.0;
        f.x_ct[3] += 20.0;
        f.x_ct[4] = 0.03;
        let (before, _) = f.combined();
        // No motion: mixing and combining give back the combined mean.
        let pred = f.predict(0.0, &p);
        assert!((pred.xc - before).norm() < 1e-9);
        // The turn model keeps its own turn rate through mixing.
        assert!((pred.x_ct[4] - 0.03).abs() < 1e-12);
    }

    /// Truth of one run: `steps` states every `DT` seconds, by the CV model
    /// (turn rate `None`) or the CT model at a constant turn rate, each with
    /// the filter's own acceleration noise for that model (the turn rate
    /// itself held constant: a random walk at the filter's turn-rate noise
    /// would reach implausible rates within minutes).
    fn truth_run(
        rng: &mut ChaCha8Rng,
        p: &ImmParams,
        w: Option<f64>,
        steps: usize,
    ) -> Vec<Vector4<f64>> {
        let unit = Normal::new(0.0, 1.0).unwrap();
        let mut out = Vec::with_capacity(steps + 1);
        let mut x = Vector5::new(1000.0, 2000.0, 200.0, -120.0, w.unwrap_or(0.0));
        out.push(head4(&x));
        for _ in 0..steps {
            let (xn, qm) = match w {
                None => {
                    let (f, q) = cv_transition(DT, p.q_cv);
                    let mut xn = x;
                    xn.fixed_rows_mut::<4>(0).copy_from(&(f * head4(&x)));
                    let mut qm = Matrix5::zeros();
                    qm.fixed_view_mut::<4, 4>(0, 0).copy_from(&q);
                    (xn, qm)
                }
                Some(_) => {
                    let (xn, _, mut q) = ct_transition(&x, DT, p.q_ct, 0.0);
                    q[(4, 4)] = 1.0;
                    (xn, q)
                }
            };
            let mut qm = qm;
            qm[(4, 4)] = 1.0;
            let l = qm.cholesky().unwrap().l();
            let mut noise = l * Vector5::from_fn(|_, _| unit.sample(rng));
            noise[4] = 0.0;
            x = xn + noise;
            out.push(head4(&x));
        }
        out
    }

    /// Run-averaged NEES of the combined state at each step: (values from
    /// step `burn` on, runs).
    fn nees_by_step(w: Option<f64>, runs: usize, steps: usize, burn: usize) -> Vec<f64> {
        nees_by_step_with(&params(), w, runs, steps, burn)
    }

    fn nees_by_step_with(
        p: &ImmParams,
        w: Option<f64>,
        runs: usize,
        steps: usize,
        burn: usize,
    ) -> Vec<f64> {
        let p = *p;
        let mut rng = ChaCha8Rng::seed_from_u64(11 + w.is_some() as u64);
        let noise = Normal::new(0.0, SIGMA).unwrap();
        let mut sums = vec![0.0; steps + 1];
        for _ in 0..runs {
            let truth = truth_run(&mut rng, &p, w, steps);
            let mut meas = |k: usize| {
                Vector2::new(truth[k][0], truth[k][1])
                    + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng))
            };
            let mut f = start(meas(0), &p, [0.5, 0.5]);
            for k in 1..=steps {
                f = step(&f, meas(k), &p);
                let (xc, pc) = f.combined();
                let e = truth[k] - xc;
                sums[k] += (e.transpose() * pc.try_inverse().unwrap() * e)[(0, 0)];
            }
        }
        sums[burn..].iter().map(|s| s / runs as f64).collect()
    }

    /// The run-averaged NEES of a consistent 4-state estimate at one step,
    /// over `runs` independent runs, is chi-square(4 runs) / runs: its
    /// two-sided 99 % band, and how many of `n` steps may fall outside one
    /// side of it by chance (the 99.9 % point of the binomial(n, 0.005)
    /// count, normal approximation, plus one).
    fn nees_band(runs: usize, n: usize) -> (f64, f64, usize) {
        let k = 4.0 * runs as f64;
        let lo = chi2_quantile(k, -2.576) / runs as f64;
        let hi = chi2_quantile(k, 2.576) / runs as f64;
        let n = n as f64;
        let allowed = (0.005 * n + 3.1 * (0.005 * 0.995 * n).sqrt() + 1.0).floor() as usize;
        (lo, hi, allowed)
    }

    const RUNS: usize = 100;
    const STEPS: usize = 60;
    const BURN: usize = 8;

    /// The harness itself: the CV model alone on CV motion is a matched
    /// linear Kalman filter, so its NEES must sit in the two-sided band.
    #[test]
    fn nees_harness_cv_filter_alone_is_consistent() {
        let v = nees_by_step_with(&cv_only(), None, RUNS, STEPS, BURN);
        let (lo, hi, allowed) = nees_band(RUNS, v.len());
        let low = v.iter().filter(|&&x| x < lo).count();
        let high = v.iter().filter(|&&x| x > hi).count();
        assert!(
            low <= allowed && high <= allowed,
            "{low} low, {high} high of {} (allowed {allowed}) outside [{lo:.2}, {hi:.2}]: {v:.2?}",
            v.len()
        );
    }

    /// The IMM on motion of either of its models. Never over-confident: the
    /// upper side of the band holds as for a matched filter (the gates and
    /// the bias statistics rely on the covariance not being too small).
    /// The lower side cannot hold exactly: the combined covariance of a
    /// mixture carries the other model's wider spread even when the motion
    /// is exactly one model's, so an IMM is conservative on model-matched
    /// motion by construction (about 15-20 % here). It must stay within a
    /// quarter of the dimension of the matched value on average.
    fn assert_nees_consistent(w: Option<f64>) {
        let v = nees_by_step(w, RUNS, STEPS, BURN);
        let (_, hi, allowed) = nees_band(RUNS, v.len());
        let high = v.iter().filter(|&&x| x > hi).count();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        assert!(
            high <= allowed,
            "turn {w:?}: {high} of {} steps above {hi:.2} (allowed {allowed}); mean {mean:.2}; {v:.2?}",
            v.len()
        );
        assert!(
            mean > 3.0,
            "turn {w:?}: mean NEES {mean:.2}: far too conservative"
        );
    }

    #[test]
    fn nees_is_consistent_on_cv_motion() {
        assert_nees_consistent(None);
    }

    #[test]
    fn nees_is_consistent_on_ct_motion() {
        for deg_s in [1.5, 3.0] {
            assert_nees_consistent(Some(f64::to_radians(deg_s)));
        }
    }

    /// Straight for `straight` updates, then a constant-rate turn (`w`
    /// rad/s, clockwise) at 220 m/s for `turn` updates, measured every DT.
    fn turn_truth(straight: usize, turn: usize, w: f64) -> Vec<Vector2<f64>> {
        let speed = 220.0;
        let t_turn = straight as f64 * DT;
        (0..=straight + turn)
            .map(|k| {
                let t = k as f64 * DT;
                if t <= t_turn {
                    Vector2::new(speed * t, 0.0)
                } else {
                    let tt = t - t_turn;
                    let rad = speed / w;
                    Vector2::new(
                        speed * t_turn + rad * (w * tt).sin(),
                        -rad * (1.0 - (w * tt).cos()),
                    )
                }
            })
            .collect()
    }

    /// (position RMSE during the turn, updates after the turn's start until
    /// the turn mode passes 0.5 (None if never), straight-leg updates
    /// flagged) per run.
    fn turn_runs(
        p: &ImmParams,
        mu0: [f64; 2],
        w: f64,
        runs: usize,
    ) -> Vec<(f64, Option<usize>, usize)> {
        let (straight, turn) = (20, 15);
        let truth = turn_truth(straight, turn, w);
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        let noise = Normal::new(0.0, SIGMA).unwrap();
        (0..runs)
            .map(|_| {
                let mut meas = |k: usize| {
                    truth[k] + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng))
                };
                let mut f = start(meas(0), p, mu0);
                let (mut sq, mut n) = (0.0, 0);
                let mut detect = None;
                let mut false_flags = 0;
                for k in 1..truth.len() {
                    f = step(&f, meas(k), p);
                    let flagged = f.mu[MODEL_CT] > 0.5;
                    if k > straight {
                        let (xc, _) = f.combined();
                        sq += (Vector2::new(xc[0], xc[1]) - truth[k]).norm_squared();
                        n += 1;
                        if flagged && detect.is_none() {
                            detect = Some(k - straight);
                        }
                    } else if k > 5 && flagged {
                        false_flags += 1;
                    }
                }
                ((sq / n as f64).sqrt(), detect, false_flags)
            })
            .collect()
    }

    #[test]
    fn imm_follows_a_turn_better_than_cv_alone() {
        for deg_s in [1.5, 3.0] {
            let w = f64::to_radians(deg_s);
            let runs = 100;
            let imm = turn_runs(&params(), [0.5, 0.5], w, runs);
            let cv = turn_runs(&cv_only(), [1.0, 0.0], w, runs);
            let rms = |v: &[(f64, Option<usize>, usize)]| {
                (v.iter().map(|r| r.0 * r.0).sum::<f64>() / v.len() as f64).sqrt()
            };
            let (a, b) = (rms(&imm), rms(&cv));
            eprintln!("{deg_s} deg/s turn: IMM RMSE {a:.1} m, CV alone {b:.1} m");
            // The turn model follows the arc with about the plot noise; the
            // CV filter lags by several plot sigmas.
            assert!(a < 0.5 * b, "IMM {a:.1} m vs CV alone {b:.1} m");
            assert!(a < SIGMA * 1.5, "IMM turn RMSE {a:.1} m");
        }
    }

    /// The manoeuvre flag (turn-mode probability above 0.5) is raised
    /// within four updates of the turn's start in at least 95 % of runs,
    /// and on the straight leg on under 5 % of the updates.
    #[test]
    fn turn_mode_switches_within_a_few_updates() {
        for deg_s in [1.5, 3.0] {
            let runs = 200;
            let v = turn_runs(&params(), [0.5, 0.5], f64::to_radians(deg_s), runs);
            let quick = v
                .iter()
                .filter(|r| matches!(r.1, Some(k) if k <= 4))
                .count();
            let false_flags: usize = v.iter().map(|r| r.2).sum();
            let straight_updates = runs * (20 - 5);
            let mut lat: Vec<usize> = v.iter().filter_map(|r| r.1).collect();
            lat.sort_unstable();
            eprintln!(
                "{deg_s} deg/s: {quick}/{runs} within 4 updates, median {:?}, false flags {false_flags}/{straight_updates}",
                lat.get(lat.len() / 2)
            );
            assert!(quick as f64 >= 0.95 * runs as f64, "{quick} of {runs}");
            assert!(
                (false_flags as f64) < 0.05 * straight_updates as f64,
                "{false_flags} of {straight_updates} straight updates flagged"
            );
        }
    }

    /// The straightforward dense prediction the kernels replaced: nalgebra
    /// products of the full F, P and Q, kept as the reference.
    mod reference {
        use super::super::*;

        fn symmetrize<const N: usize>(p: &mut SMatrix<f64, N, N>) {
            let t = p.transpose();
            *p = (*p + t) * 0.5;
        }

        fn mix<const N: usize>(
            x: &[SVector<f64, N>; N_MODELS],
            p: &[SMatrix<f64, N, N>; N_MODELS],
            w: &[f64; N_MODELS],
        ) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
            let mut xc = SVector::<f64, N>::zeros();
            for j in 0..N_MODELS {
                xc += x[j] * w[j];
            }
            let mut pc = SMatrix::<f64, N, N>::zeros();
            for j in 0..N_MODELS {
                let d = x[j] - xc;
                pc += (p[j] + d * d.transpose()) * w[j];
            }
            (xc, pc)
        }

        fn ct_transition(
            x: &Vector5<f64>,
            dt: f64,
            q: f64,
            q_w: f64,
        ) -> (Vector5<f64>, Matrix5<f64>, Matrix5<f64>) {
            let (vx, vy, w) = (x[2], x[3], x[4]);
            let wt = w * dt;
            let (a, b, da, db) = if wt.abs() < 1e-3 {
                let t2 = dt * dt;
                let t3 = t2 * dt;
                (
                    dt - w * w * t3 / 6.0,
                    w * t2 / 2.0 - w * w * w * t2 * t2 / 24.0,
                    -w * t3 / 3.0,
                    t2 / 2.0 - w * w * t2 * t2 / 8.0,
                )
            } else {
                let (s, c) = wt.sin_cos();
                (
                    s / w,
                    (1.0 - c) / w,
                    (dt * c * w - s) / (w * w),
                    (dt * s * w - (1.0 - c)) / (w * w),
                )
            };
            let (s, c) = (w * dt).sin_cos();
            let xn = Vector5::new(
                x[0] + a * vx - b * vy,
                x[1] + b * vx + a * vy,
                c * vx - s * vy,
                s * vx + c * vy,
                w,
            );
            let mut f = Matrix5::identity();
            f[(0, 2)] = a;
            f[(0, 3)] = -b;
            f[(1, 2)] = b;
            f[(1, 3)] = a;
            f[(2, 2)] = c;
            f[(2, 3)] = -s;
            f[(3, 2)] = s;
            f[(3, 3)] = c;
            f[(0, 4)] = da * vx - db * vy;
            f[(1, 4)] = db * vx + da * vy;
            f[(2, 4)] = -dt * (s * vx + c * vy);
            f[(3, 4)] = dt * (c * vx - s * vy);
            let mut qm = Matrix5::zeros();
            qm.fixed_view_mut::<4, 4>(0, 0).copy_from(&cv_noise(dt, q));
            qm[(4, 4)] = q_w * dt;
            (xn, f, qm)
        }

        /// The switching matrix as first written: a pow per model.
        fn switching_pow(params: &ImmParams, dt: f64) -> [[f64; 2]; 2] {
            let dt = dt.max(0.0);
            let p01 = 1.0 - (1.0 - params.p01_per_s).powf(dt);
            let p10 = 1.0 - (1.0 - params.p10_per_s).powf(dt);
            [[1.0 - p01, p01], [p10, 1.0 - p10]]
        }

        /// The dense prediction, with the switching matrix of the module
        /// (`pow` false) or the original pow form.
        pub(super) fn predict(imm: &Imm, dt: f64, params: &ImmParams, pow: bool) -> Prediction {
            let dt = dt.max(0.0);
            let pi = if pow {
                switching_pow(params, dt)
            } else {
                switching(params, dt)
            };
            let mut c = [0.0; N_MODELS];
            for j in 0..N_MODELS {
                for i in 0..N_MODELS {
                    c[j] += pi[i][j] * imm.mu[i];
                }
            }
            let weights = |j: usize| {
                let mut w = [0.0; N_MODELS];
                for i in 0..N_MODELS {
                    w[i] = if c[j] > 0.0 {
                        pi[i][j] * imm.mu[i] / c[j]
                    } else {
                        imm.mu[i]
                    };
                }
                w
            };
            let (x0_cv, p0_cv) = mix(
                &[imm.x_cv, head4(&imm.x_ct)],
                &[imm.p_cv, head44(&imm.p_ct)],
                &weights(MODEL_CV),
            );
            let mut aug_x = imm.x_ct;
            aug_x.fixed_rows_mut::<4>(0).copy_from(&imm.x_cv);
            let mut aug_p = Matrix5::zeros();
            aug_p.fixed_view_mut::<4, 4>(0, 0).copy_from(&imm.p_cv);
            aug_p[(4, 4)] = imm.p_ct[(4, 4)];
            let (x0_ct, p0_ct) = mix(&[aug_x, imm.x_ct], &[aug_p, imm.p_ct], &weights(MODEL_CT));
            let mut f = Matrix4::identity();
            f[(0, 2)] = dt;
            f[(1, 3)] = dt;
            let q = cv_noise(dt, params.q_cv);
            let x_cv = f * x0_cv;
            let mut p_cv = f * p0_cv * f.transpose() + q;
            symmetrize(&mut p_cv);
            let (x_ct, f, q) = ct_transition(&x0_ct, dt, params.q_ct, params.q_turn_rate);
            let mut p_ct = f * p0_ct * f.transpose() + q;
            symmetrize(&mut p_ct);
            let (xc, pc) = mix(&[x_cv, head4(&x_ct)], &[p_cv, head44(&p_ct)], &c);
            // The cross-covariances: mixed without spread, then F c.
            let (c0_cv, _) = mix(
                &[imm.c_cv, head4(&imm.c_ct)],
                &[Matrix4::zeros(), Matrix4::zeros()],
                &weights(MODEL_CV),
            );
            let mut aug_c = imm.c_ct;
            aug_c.fixed_rows_mut::<4>(0).copy_from(&imm.c_cv);
            let (c0_ct, _) = mix(
                &[aug_c, imm.c_ct],
                &[Matrix5::zeros(), Matrix5::zeros()],
                &weights(MODEL_CT),
            );
            let mut f_cv = Matrix4::identity();
            f_cv[(0, 2)] = dt;
            f_cv[(1, 3)] = dt;
            let c_cv = f_cv * c0_cv;
            let c_ct = f * c0_ct;
            let (cc, _) = mix(
                &[c_cv, head4(&c_ct)],
                &[Matrix4::zeros(), Matrix4::zeros()],
                &c,
            );
            Prediction {
                x_cv,
                p_cv,
                x_ct,
                p_ct,
                c,
                xc,
                pc,
                c_cv,
                c_ct,
                cc,
            }
        }
    }

    /// A covariance built the way the tracker builds them (a dense `A D
    /// A^T`, symmetric only to rounding), optionally with the zero
    /// position-velocity blocks of a new track.
    fn dense_cov<const N: usize>(a: &[f64], d: &[f64], new_track: bool) -> SMatrix<f64, N, N> {
        let am = SMatrix::<f64, N, N>::from_fn(|i, j| {
            if new_track && (i < 2) != (j < 2) {
                0.0
            } else {
                a[i * N + j] + if i == j { 1.5 } else { 0.0 }
            }
        });
        let dm = SMatrix::<f64, N, N>::from_fn(|i, j| if i == j { d[i] } else { 0.0 });
        am * dm * am.transpose()
    }

    fn arb_imm() -> impl Strategy<Value = Imm> {
        (
            proptest::collection::vec(-1.0e5f64..1.0e5, 9),
            proptest::collection::vec(-1.0f64..1.0, 41),
            proptest::collection::vec(1.0f64..1.0e4, 9),
            -0.2f64..0.2,
            prop_oneof![Just(0.0), Just(1.0), 0.0f64..1.0],
            any::<bool>(),
        )
            .prop_map(|(x, a, d, w, mu0, new_track)| {
                let mut x_ct = Vector5::new(x[4], x[5], x[6] * 3e-3, x[7] * 3e-3, w);
                if new_track {
                    x_ct[4] = 0.0;
                }
                let mut p_ct: Matrix5<f64> = dense_cov(&a[16..41], &d[4..9], new_track);
                p_ct[(4, 4)] = d[8] * 1e-8;
                Imm {
                    x_cv: Vector4::new(x[0], x[1], x[2] * 3e-3, x[3] * 3e-3),
                    p_cv: dense_cov(&a[0..16], &d[0..4], new_track),
                    x_ct,
                    p_ct,
                    mu: [mu0, 1.0 - mu0],
                    c_cv: Vector4::new(a[0], a[1], a[2], a[3]) * d[0],
                    c_ct: Vector5::new(a[4], a[5], a[6], a[7], a[8] * 1e-4) * d[1],
                }
            })
    }

    fn same<const R: usize, const C: usize>(
        what: &str,
        a: &SMatrix<f64, R, C>,
        b: &SMatrix<f64, R, C>,
    ) -> Result<(), TestCaseError> {
        for (i, (x, y)) in a.iter().zip(b.iter()).enumerate() {
            // Bit-identical values (== also equates +0.0 and -0.0).
            prop_assert!(x == y, "{what}[{i}]: {x:e} vs {y:e} (diff {:e})", x - y);
        }
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(4096))]

        /// The unrolled prediction agrees with the dense reference exactly,
        /// over random states, covariances (symmetric to rounding only, and
        /// a new track's zero blocks), mode probabilities (including 0 and
        /// 1), turn rates on both sides of the series switch-over and dt in
        /// [0, 60] s.
        #[test]
        fn predict_matches_the_dense_reference(
            imm in arb_imm(),
            dt in prop_oneof![Just(0.0), 0.0f64..60.0, 0.0f64..0.01],
        ) {
            let p = params();
            let got = imm.predict(dt, &p);
            let want = reference::predict(&imm, dt, &p, false);
            prop_assert_eq!(got.c, want.c);
            same("x_cv", &got.x_cv, &want.x_cv)?;
            same("p_cv", &got.p_cv, &want.p_cv)?;
            same("x_ct", &got.x_ct, &want.x_ct)?;
            same("p_ct", &got.p_ct, &want.p_ct)?;
            same("xc", &got.xc, &want.xc)?;
            same("pc", &got.pc, &want.pc)?;
            same("c_cv", &got.c_cv, &want.c_cv)?;
            same("c_ct", &got.c_ct, &want.c_ct)?;
            same("cc", &got.cc, &want.cc)?;
        }

        /// Against the original code as a whole (the switching matrix from
        /// pow rather than the precomputed logarithms): equal to rounding.
        /// The original's 1 - (1 - p)^dt carries an absolute error of an
        /// ulp of 1 in a small switching probability, which the mixing
        /// multiplies by the spread between the models' estimates; so the
        /// bound is 1e-12 of each entry plus 1e-12 of the scale of what is
        /// mixed (the largest state entry for means, the largest covariance
        /// entry plus the squared spread for covariances).
        #[test]
        fn predict_matches_the_original_to_rounding(
            imm in arb_imm(),
            dt in prop_oneof![Just(0.0), 0.0f64..60.0, 0.0f64..0.01],
        ) {
            let p = params();
            let got = imm.predict(dt, &p);
            let want = reference::predict(&imm, dt, &p, true);
            let xs = imm.x_cv.amax().max(imm.x_ct.amax());
            let spread = (imm.x_cv - head4(&imm.x_ct)).amax();
            let ps = imm.p_cv.amax().max(imm.p_ct.amax()) + spread * spread;
            close("c", &Vector2::from(got.c), &Vector2::from(want.c), 1.0)?;
            close("x_cv", &got.x_cv, &want.x_cv, xs)?;
            close("p_cv", &got.p_cv, &want.p_cv, ps)?;
            close("x_ct", &got.x_ct, &want.x_ct, xs)?;
            close("p_ct", &got.p_ct, &want.p_ct, ps)?;
            close("xc", &got.xc, &want.xc, xs)?;
            close("pc", &got.pc, &want.pc, ps)?;
        }
    }

    fn close<const R: usize, const C: usize>(
        what: &str,
        a: &SMatrix<f64, R, C>,
        b: &SMatrix<f64, R, C>,
        scale: f64,
    ) -> Result<(), TestCaseError> {
        for (i, (x, y)) in a.iter().zip(b.iter()).enumerate() {
            let tol = 1e-12 * (y.abs() + scale);
            prop_assert!(
                (x - y).abs() <= tol,
                "{what}[{i}]: {x:e} vs {y:e} (scale {scale:e})"
            );
        }
        Ok(())
    }

    #[test]
    fn altitude_filter_tracks_climb() {
        let mut a = AltFilter::unknown(6000.0, 4000.0);
        assert!(!a.known());
        for k in 0..30 {
            a.update(
                4.0,
                1.0,
                3000.0 + 10.0 * 4.0 * k as f64,
                30.0,
                HeightSource::ModeC,
            );
        }
        assert!(a.barometric());
        assert!((a.x[0] - (3000.0 + 10.0 * 4.0 * 29.0)).abs() < 30.0);
        assert!((a.x[1] - 10.0).abs() < 3.0);
    }

    /// A 3-D radar's heights start the filter; the first Mode C replaces
    /// them (the pressure field separates the two), and later 3-D heights
    /// leave a barometric track alone.
    #[test]
    fn altitude_filter_prefers_mode_c_over_radar_heights() {
        let mut a = AltFilter::unknown(6000.0, 4000.0);
        for k in 0..10 {
            a.update(
                4.0,
                1.0,
                8000.0 + 50.0 * (k % 2) as f64,
                400.0,
                HeightSource::Radar3d,
            );
        }
        assert_eq!(a.source, HeightSource::Radar3d);
        assert!((a.x[0] - 8025.0).abs() < 200.0 && a.p[(0, 0)] < 400.0 * 400.0);
        a.update(4.0, 1.0, 7900.0, 30.0, HeightSource::ModeC);
        assert_eq!((a.source, a.x[0]), (HeightSource::ModeC, 7900.0));
        a.update(4.0, 1.0, 9000.0, 400.0, HeightSource::Radar3d);
        assert_eq!(a.x[0], 7900.0);
    }
}
