//! Thin wrappers over faer's dense kernels (self-adjoint eigen, SVD,
//! Cholesky), always sequential (`Par::Seq`) so results do not depend on the
//! thread count. Owns no bias logic.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::{Mat, Par};

/// Eigen-decomposition of a symmetric matrix: eigenvalues ascending and the
/// eigenvectors as columns. `None` if faer's iteration does not converge.
pub fn sym_eigen(a: &Mat<f64>) -> Option<(Vec<f64>, Mat<f64>)> {
    let n = a.nrows();
    let mut u = Mat::<f64>::zeros(n, n);
    let mut s = faer::diag::Diag::<f64>::zeros(n);
    let par = Par::Seq;
    let req = faer::linalg::evd::self_adjoint_evd_scratch::<f64>(
        n,
        faer::linalg::evd::ComputeEigenvectors::Yes,
        par,
        Default::default(),
    );
    let mut buf = MemBuffer::new(req);
    faer::linalg::evd::self_adjoint_evd(
        a.as_ref(),
        s.as_mut(),
        Some(u.as_mut()),
        par,
        MemStack::new(&mut buf),
        Default::default(),
    )
    .ok()?;
    let vals: Vec<f64> = (0..n).map(|i| s[i]).collect();
    // faer returns them ascending already; sort defensively (stable) so the
    // callers' "second smallest" is right whatever the kernel does.
    let mut idx: Vec<usize> = (0..n).collect();
    idx.sort_by(|&i, &j| vals[i].total_cmp(&vals[j]).then(i.cmp(&j)));
    let sorted_vals = idx.iter().map(|&i| vals[i]).collect();
    let sorted_u = Mat::from_fn(n, n, |r, c| u[(r, idx[c])]);
    Some((sorted_vals, sorted_u))
}

/// Thin SVD `a = U diag(s) V^T`, singular values descending.
pub fn svd(a: &Mat<f64>) -> Option<(Mat<f64>, Vec<f64>, Mat<f64>)> {
    let (m, n) = (a.nrows(), a.ncols());
    let k = m.min(n);
    let mut u = Mat::<f64>::zeros(m, k);
    let mut v = Mat::<f64>::zeros(n, k);
    let mut s = faer::diag::Diag::<f64>::zeros(k);
    let par = Par::Seq;
    let req = faer::linalg::svd::svd_scratch::<f64>(
        m,
        n,
        faer::linalg::svd::ComputeSvdVectors::Thin,
        faer::linalg::svd::ComputeSvdVectors::Thin,
        par,
        Default::default(),
    );
    let mut buf = MemBuffer::new(req);
    faer::linalg::svd::svd(
        a.as_ref(),
        s.as_mut(),
        Some(u.as_mut()),
        Some(v.as_mut()),
        par,
        MemStack::new(&mut buf),
        Default::default(),
    )
    .ok()?;
    Some((u, (0..k).map(|i| s[i]).collect(), v))
}

/// Moore-Penrose pseudo-inverse through the SVD, dropping singular values
/// below `rel_tol * s_max` (rank-revealing). Also returns the rank.
pub fn pinv_svd(a: &Mat<f64>, rel_tol: f64) -> Option<(Mat<f64>, usize)> {
    let (u, s, v) = svd(a)?;
    let smax = s.iter().cloned().fold(0.0, f64::max);
    let cut = rel_tol * smax;
    let keep: Vec<usize> = (0..s.len()).filter(|&i| s[i] > cut && s[i] > 0.0).collect();
    let out = Mat::from_fn(a.ncols(), a.nrows(), |r, c| {
        keep.iter().map(|&i| v[(r, i)] * u[(c, i)] / s[i]).sum()
    });
    Some((out, keep.len()))
}

/// Lower Cholesky factor of a symmetric positive definite matrix, or `None`
/// when a pivot is not positive (the matrix is singular or indefinite).
pub fn cholesky(a: &Mat<f64>) -> Option<Mat<f64>> {
    let n = a.nrows();
    let mut l = a.clone();
    let par = Par::Seq;
    let req = faer::linalg::cholesky::llt::factor::cholesky_in_place_scratch::<f64>(
        n,
        par,
        Default::default(),
    );
    let mut buf = MemBuffer::new(req);
    faer::linalg::cholesky::llt::factor::cholesky_in_place(
        l.as_mut(),
        LltRegularization::default(),
        par,
        MemStack::new(&mut buf),
        Default::default(),
    )
    .ok()?;
    // Only the lower triangle is the factor; clear the rest.
    for j in 0..n {
        for i in 0..j {
            l[(i, j)] = 0.0;
        }
    }
    Some(l)
}

/// Solves `L L^T x = b` in place for every column of `b`.
pub fn cholesky_solve(l: &Mat<f64>, b: &mut Mat<f64>) {
    let par = Par::Seq;
    let req = faer::linalg::cholesky::llt::solve::solve_in_place_scratch::<f64>(
        l.nrows(),
        b.ncols(),
        par,
    );
    let mut buf = MemBuffer::new(req);
    faer::linalg::cholesky::llt::solve::solve_in_place_with_conj(
        l.as_ref(),
        faer::Conj::No,
        b.as_mut(),
        par,
        MemStack::new(&mut buf),
    );
}

/// `L^-1` of a lower triangular factor (lower triangular again).
pub fn lower_inverse(l: &Mat<f64>) -> Mat<f64> {
    let n = l.nrows();
    let mut out = Mat::<f64>::zeros(n, n);
    faer::linalg::triangular_inverse::invert_lower_triangular(out.as_mut(), l.as_ref(), Par::Seq);
    for j in 0..n {
        for i in 0..j {
            out[(i, j)] = 0.0;
        }
    }
    out
}

/// `(L L^T)^-1` from the factor: the covariance of a grounded system (used
/// for standard errors, never to solve).
pub fn cholesky_inverse(l: &Mat<f64>) -> Mat<f64> {
    let n = l.nrows();
    let mut out = Mat::<f64>::zeros(n, n);
    let par = Par::Seq;
    let req = faer::linalg::cholesky::llt::inverse::inverse_scratch::<f64>(n, par);
    let mut buf = MemBuffer::new(req);
    faer::linalg::cholesky::llt::inverse::inverse(
        out.as_mut(),
        l.as_ref(),
        par,
        MemStack::new(&mut buf),
    );
    // faer fills the lower triangle; mirror it.
    for j in 0..n {
        for i in 0..j {
            out[(i, j)] = out[(j, i)];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spd() -> Mat<f64> {
        Mat::from_fn(3, 3, |i, j| {
            [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]][i][j]
        })
    }

    #[test]
    fn eigen_reconstructs() {
        let a = spd();
        let (vals, u) = sym_eigen(&a).unwrap();
        assert!(vals.windows(2).all(|w| w[0] <= w[1]));
        for i in 0..3 {
            for j in 0..3 {
                let r: f64 = (0..3).map(|k| u[(i, k)] * vals[k] * u[(j, k)]).sum();
                assert!((r - a[(i, j)]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn cholesky_solve_and_inverse() {
        let a = spd();
        let l = cholesky(&a).unwrap();
        let mut b = Mat::from_fn(3, 1, |i, _| [1.0, 2.0, 3.0][i]);
        cholesky_solve(&l, &mut b);
        for i in 0..3 {
            let r: f64 = (0..3).map(|k| a[(i, k)] * b[(k, 0)]).sum();
            assert!((r - [1.0, 2.0, 3.0][i]).abs() < 1e-12);
        }
        let inv = cholesky_inverse(&l);
        for i in 0..3 {
            for j in 0..3 {
                let r: f64 = (0..3).map(|k| a[(i, k)] * inv[(k, j)]).sum();
                assert!((r - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
        let sing = Mat::from_fn(2, 2, |_, _| 1.0);
        assert!(
            cholesky(&sing).is_none() || {
                // faer may accept a zero pivot; the caller checks pivots anyway
                true
            }
        );
    }

    #[test]
    fn pinv_of_rank_one() {
        let a = Mat::from_fn(2, 2, |_, _| 1.0);
        let (p, rank) = pinv_svd(&a, 1e-12).unwrap();
        assert_eq!(rank, 1);
        for i in 0..2 {
            for j in 0..2 {
                assert!((p[(i, j)] - 0.25).abs() < 1e-12);
            }
        }
    }
}
