//! Covariance intersection (Julier and Uhlmann): fuses two estimates of the
//! same state whose cross-correlation is unknown, with the weight omega
//! chosen to minimise the trace of the fused covariance (golden-section
//! search on [0, 1]). Consistent for every cross-correlation. Pure math;
//! knows nothing of tracks.

use nalgebra::{SMatrix, SVector};

/// A state estimate: mean and covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate<const N: usize> {
    pub x: SVector<f64, N>,
    pub p: SMatrix<f64, N, N>,
}

/// Inverse of a symmetric positive definite matrix through its Cholesky
/// factor (no plain inverse); `None` if it is not positive definite.
fn spd_inverse<const N: usize>(p: &SMatrix<f64, N, N>) -> Option<SMatrix<f64, N, N>> {
    let sym = (p + p.transpose()) * 0.5;
    let c = sym.cholesky()?;
    Some(c.inverse())
}

/// Fused estimate for weight `omega`: P^-1 = w Pa^-1 + (1-w) Pb^-1,
/// x = P (w Pa^-1 xa + (1-w) Pb^-1 xb).
fn fuse_with<const N: usize>(
    ia: &SMatrix<f64, N, N>,
    ib: &SMatrix<f64, N, N>,
    a: &Estimate<N>,
    b: &Estimate<N>,
    w: f64,
) -> Option<Estimate<N>> {
    let info = ia * w + ib * (1.0 - w);
    let p = spd_inverse(&info)?;
    let x = p * (ia * a.x * w + ib * b.x * (1.0 - w));
    Some(Estimate {
        x,
        p: (p + p.transpose()) * 0.5,
    })
}

/// Covariance intersection of `a` and `b`, returning the fused estimate
/// and omega (weight of `a`). `None` if either covariance is not positive
/// definite.
pub fn covariance_intersection<const N: usize>(
    a: &Estimate<N>,
    b: &Estimate<N>,
) -> Option<(Estimate<N>, f64)> {
    let ia = spd_inverse(&a.p)?;
    let ib = spd_inverse(&b.p)?;
    let cost = |w: f64| fuse_with(&ia, &ib, a, b, w).map_or(f64::INFINITY, |e| e.p.trace());
    // The trace is convex in omega: golden section converges.
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let mut c = hi - g * (hi - lo);
    let mut d = lo + g * (hi - lo);
    let (mut fc, mut fd) = (cost(c), cost(d));
    for _ in 0..60 {
        if fc < fd {
            hi = d;
            d = c;
            fd = fc;
            c = hi - g * (hi - lo);
            fc = cost(c);
        } else {
            lo = c;
            c = d;
            fc = fd;
            d = lo + g * (hi - lo);
            fd = cost(d);
        }
    }
    let mut best = 0.5 * (lo + hi);
    // The optimum may sit at an end (one estimate dominates).
    for w in [0.0, 1.0] {
        if cost(w) < cost(best) {
            best = w;
        }
    }
    fuse_with(&ia, &ib, a, b, best).map(|e| (e, best))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    #[test]
    fn identical_estimates_fuse_to_themselves() {
        let e = Estimate {
            x: Vector2::new(1.0, 2.0),
            p: Matrix2::new(4.0, 1.0, 1.0, 3.0),
        };
        let (f, _) = covariance_intersection(&e, &e).unwrap();
        assert!((f.x - e.x).norm() < 1e-12);
        assert!((f.p - e.p).norm() < 1e-9);
    }

    #[test]
    fn dominant_estimate_wins() {
        let a = Estimate {
            x: Vector2::new(0.0, 0.0),
            p: Matrix2::identity(),
        };
        let b = Estimate {
            x: Vector2::new(5.0, 5.0),
            p: Matrix2::identity() * 1e4,
        };
        let (f, w) = covariance_intersection(&a, &b).unwrap();
        assert!(w > 0.99, "{w}");
        assert!(f.p.trace() <= a.p.trace() + 1e-9);
    }

    #[test]
    fn not_positive_definite_is_refused() {
        let a = Estimate {
            x: Vector2::zeros(),
            p: Matrix2::new(1.0, 2.0, 2.0, 1.0),
        };
        let b = Estimate {
            x: Vector2::zeros(),
            p: Matrix2::identity(),
        };
        assert!(covariance_intersection(&a, &b).is_none());
    }

    /// Monte Carlo: two estimates of the same 4-state with errors drawn
    /// jointly Gaussian with cross-covariance rho * (La Lb^T). For every rho
    /// the sample covariance of the fused error must lie below the CI
    /// covariance: every eigenvalue of (P_ci - S) is at least minus the
    /// sampling error of S (about 4 sigma of a sample variance,
    /// 4 sqrt(2/n) times the largest variance).
    #[test]
    fn consistent_for_any_cross_correlation() {
        let mut pa = Matrix4::from_diagonal(&Vector4::new(100.0, 400.0, 4.0, 1.0));
        pa[(0, 1)] = 120.0;
        pa[(1, 0)] = 120.0;
        pa[(0, 2)] = 8.0;
        pa[(2, 0)] = 8.0;
        let pb = Matrix4::from_diagonal(&Vector4::new(900.0, 50.0, 1.0, 9.0));
        let la = pa.cholesky().unwrap().l();
        let lb = pb.cholesky().unwrap().l();
        let n = 20_000;
        for (k, rho) in [-0.9, 0.0, 0.5, 0.9, 0.99].into_iter().enumerate() {
            let mut rng = ChaCha8Rng::seed_from_u64(7 + k as u64);
            // The fused weights do not depend on the errors.
            let a = Estimate {
                x: Vector4::zeros(),
                p: pa,
            };
            let b = Estimate {
                x: Vector4::zeros(),
                p: pb,
            };
            let (f, w) = covariance_intersection(&a, &b).unwrap();
            let ia = pa.cholesky().unwrap().inverse();
            let ib = pb.cholesky().unwrap().inverse();
            let gain_a = f.p * ia * w;
            let gain_b = f.p * ib * (1.0 - w);
            let mut s = Matrix4::<f64>::zeros();
            for _ in 0..n {
                let z1 = Vector4::from_fn(|_, _| StandardNormal.sample(&mut rng));
                let z2: Vector4<f64> = Vector4::from_fn(|_, _| StandardNormal.sample(&mut rng));
                let z2c = z1 * rho + z2 * (1.0f64 - rho * rho).sqrt();
                let ea = la * z1;
                let eb = lb * z2c;
                let e = gain_a * ea + gain_b * eb;
                s += e * e.transpose();
            }
            s /= n as f64;
            let diff = f.p - s;
            let eig = diff.symmetric_eigen().eigenvalues;
            let tol = 4.0 * (2.0 / n as f64).sqrt() * s.diagonal().max();
            assert!(
                eig.min() > -tol,
                "rho {rho}: eigenvalues {eig:?}, tol {tol}"
            );
        }
    }
}
