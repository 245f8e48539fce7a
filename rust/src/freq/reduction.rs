//! Reduction of `(A, B, C)` to upper Hessenberg form by an orthogonal similarity:
//!
//! ```text
//!   H = Qᵀ A Q,  B ← Qᵀ B,  C ← C Q,     Q = P₀ P₁ ⋯ P_{n−3},   P_k = I − τ_k w_k w_kᵀ,
//! ```
//!
//! `P_k` the Householder reflector that zeroes column `k` below the subdiagonal:
//! unblocked (LAPACK `dgehd2`) up to order [`UNBLOCKED_MAX`], faer's blocked reduction
//! beyond.

use crate::reflector::{reflect_column, reflect_columns};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::evd::hessenberg;
use faer::linalg::householder;
use faer::{Conj, Mat, Par};

/// Largest order reduced by [`hessenberg_unblocked`] (faer's blocked reduction, with
/// its block-reflector set-up and scratch allocations, pays off only beyond it).
pub const UNBLOCKED_MAX: usize = 30;

/// Unblocked Householder reduction to upper Hessenberg form (LAPACK `dgehd2`):
/// `H ← Qᵀ H Q`, `B ← Qᵀ B`, `C ← C Q` with `Q = P₀ P₁ ⋯ P_{n−3}`, `P_k = I − τ w wᵀ`
/// the reflector that maps `H(k+1.., k)` onto its first entry.
///
/// `h` (n×n), `b` (n×m) and `c` (p×n) are column-major and contiguous; the entries of
/// `h` below the subdiagonal are set to zero. Each column is scaled by its largest entry
/// before its norm is formed, so neither underflow nor overflow can hide a reflector.
pub fn hessenberg_unblocked(n: usize, h: &mut [f64], b: &mut [f64], m: usize, c: &mut [f64], p: usize) {
    assert!(h.len() == n * n && b.len() == n * m && c.len() == p * n, "shapes");
    let mut v = vec![0.0; n];
    let mut w = vec![0.0; n.max(p)];
    for k in 0..n.saturating_sub(2) {
        let (k1, len) = (k + 1, n - k - 1);
        let x = &mut h[k * n + k1..(k + 1) * n];
        let xmax = x.iter().fold(0.0f64, |acc, t| acc.max(t.abs()));
        if xmax == 0.0 {
            continue;
        }
        let inv = 1.0 / xmax;
        let alpha = x[0] * inv;
        let tail: f64 = x[1..].iter().map(|t| (t * inv) * (t * inv)).sum();
        if tail == 0.0 {
            continue;
        }
        let beta = -(alpha * alpha + tail).sqrt().copysign(alpha);
        let tau = (beta - alpha) / beta;
        let scale = inv / (alpha - beta);
        let v = &mut v[..len];
        v[0] = 1.0;
        for i in 1..len {
            v[i] = x[i] * scale;
        }
        x[0] = beta * xmax;
        x[1..].fill(0.0);
        // Left: H(k+1.., k+1..) and B(k+1.., :), column by column.
        for j in k1..n {
            reflect_column(&mut h[j * n + k1..(j + 1) * n], v, tau);
        }
        for q in 0..m {
            reflect_column(&mut b[q * n + k1..(q + 1) * n], v, tau);
        }
        // Right: columns k+1.. of H (all rows) and of C.
        reflect_columns(h, n, k1, v, tau, &mut w[..n]);
        reflect_columns(c, p, k1, v, tau, &mut w[..p]);
    }
}

/// [`hessenberg_unblocked`] on faer matrices: `(Qᵀ A Q, Qᵀ B, C Q)`, in place.
pub(super) fn reduce_unblocked(mut a: Mat<f64>, mut b: Mat<f64>, mut c: Mat<f64>) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
    let (n, m, p) = (a.nrows(), b.ncols(), c.nrows());
    let mut hs: Vec<f64> = (0..n * n).map(|k| a[(k % n, k / n)]).collect();
    let mut bs: Vec<f64> = (0..n * m).map(|k| b[(k % n, k / n)]).collect();
    let mut cs: Vec<f64> = (0..p * n).map(|k| c[(k % p, k / p)]).collect();
    hessenberg_unblocked(n, &mut hs, &mut bs, m, &mut cs, p);
    for (mat, data) in [(&mut a, &hs), (&mut b, &bs), (&mut c, &cs)] {
        let rows = mat.nrows();
        for j in 0..mat.ncols() {
            for i in 0..rows {
                mat[(i, j)] = data[i + j * rows];
            }
        }
    }
    (a, b, c)
}

/// faer's blocked Householder reduction: `(Qᵀ A Q, Qᵀ B, C Q)`.
pub(super) fn reduce_blocked(a: Mat<f64>, b: Mat<f64>, c: Mat<f64>) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
    let n = a.nrows();
    let (mut h, mut b, mut c) = (a, b, c);
    if n > 2 {
        let par = Par::Seq;
        let bs = faer::linalg::qr::no_pivoting::factor::recommended_block_size::<f64>(n - 1, n - 1);
        let mut factor = Mat::<f64>::zeros(bs, n - 1);
        let req = StackReq::any_of(&[
            hessenberg::hessenberg_in_place_scratch::<f64>(n, bs, par, Default::default()),
            householder::apply_block_householder_sequence_transpose_on_the_left_in_place_scratch::<f64>(
                n - 1,
                bs,
                b.ncols(),
            ),
            householder::apply_block_householder_sequence_on_the_right_in_place_scratch::<f64>(n - 1, bs, c.nrows()),
        ]);
        let mut buf = MemBuffer::new(req);
        let stack = MemStack::new(&mut buf);
        hessenberg::hessenberg_in_place(h.as_mut(), factor.as_mut(), par, stack, Default::default());
        let essentials = h.as_ref().submatrix(1, 0, n - 1, n - 1);
        let m = b.ncols();
        let p = c.nrows();
        householder::apply_block_householder_sequence_transpose_on_the_left_in_place_with_conj(
            essentials,
            factor.as_ref(),
            Conj::No,
            b.as_mut().submatrix_mut(1, 0, n - 1, m),
            par,
            stack,
        );
        householder::apply_block_householder_sequence_on_the_right_in_place_with_conj(
            essentials,
            factor.as_ref(),
            Conj::No,
            c.as_mut().submatrix_mut(0, 1, p, n - 1),
            par,
            stack,
        );
        for j in 0..n {
            for i in j + 2..n {
                h[(i, j)] = 0.0;
            }
        }
    }
    (h, b, c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::freq::HessenbergSystem;
    use crate::testing::{dense_response, random_stable, Rng};
    use faer::c64;

    /// The unblocked reduction against faer's blocked one on the same (random and badly
    /// scaled) models: both are Hessenberg similarities with the same frequency response.
    #[test]
    fn unblocked_hessenberg_matches_the_blocked_reduction() {
        let mut rng = Rng(29);
        for &(n, m, p) in &[(1usize, 1usize, 1usize), (2, 3, 1), (3, 1, 2), (7, 4, 4), (16, 2, 5), (30, 4, 4)] {
            for graded in [false, true] {
                let [mut a, mut b, mut c, d] = random_stable(&mut rng, n, m, p, 1e-3);
                if graded {
                    // Rows and columns scaled over ±150 decades (an unbalanced model).
                    let t: Vec<f64> = (0..n).map(|i| 10f64.powi(-150 + (300 * i / n.max(2)) as i32)).collect();
                    a = Mat::from_fn(n, n, |i, j| a[(i, j)] * t[j] / t[i]);
                    b = Mat::from_fn(n, m, |i, j| b[(i, j)] / t[i]);
                    c = Mat::from_fn(p, n, |i, j| c[(i, j)] * t[j]);
                }
                let (hu, bu, cu) = reduce_unblocked(a.clone(), b.clone(), c.clone());
                let (hb, bb, cb) = reduce_blocked(a.clone(), b.clone(), c.clone());
                for j in 0..n {
                    for i in j + 2..n {
                        assert_eq!(hu[(i, j)], 0.0, "n={n}: not Hessenberg");
                    }
                }
                // Orthogonal similarity: the Frobenius norms are kept.
                let rel =
                    |x: &Mat<f64>, y: &Mat<f64>| (x.norm_l2() - y.norm_l2()).abs() / y.norm_l2().max(f64::MIN_POSITIVE);
                assert!(rel(&hu, &a) <= 1e-13 && rel(&bu, &b) <= 1e-13 && rel(&cu, &c) <= 1e-13, "n={n}");
                let (su, sb) = (
                    HessenbergSystem::from_hessenberg(hu, bu, cu, d.clone()),
                    HessenbergSystem::from_hessenberg(hb, bb, cb, d.clone()),
                );
                let (mut gu, mut gb) = (Mat::<c64>::zeros(p, m), Mat::<c64>::zeros(p, m));
                for &w in &[0.0, 0.3, 2.0, 40.0] {
                    su.response_into(w, &mut su.workspace(), gu.as_mut()).unwrap();
                    sb.response_into(w, &mut sb.workspace(), gb.as_mut()).unwrap();
                    let err = (&gu - &gb).norm_l2();
                    if graded {
                        assert!(err.is_finite(), "n={n} ω={w}");
                    } else {
                        let want = dense_response(&a, &b, &c, &d, w);
                        assert!(err <= 1e-10 * want.norm_l2(), "n={n} ω={w}: {err:e}");
                        assert!((&gu - &want).norm_l2() <= 1e-10 * want.norm_l2(), "n={n} ω={w}");
                    }
                }
            }
        }
    }
}
