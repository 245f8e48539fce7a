//! Eigenvalues of a product `S T` (upper Hessenberg times upper triangular) by the
//! periodic QR algorithm, without forming the product:
//!
//! ```text
//!   S ← Qᵀ S Z,   T ← Zᵀ T Q     ⇒   S T ← Qᵀ (S T) Q,
//! ```
//!
//! the Francis iteration of [`super::francis`] on `S T`.

use super::chain::LeftChain;
use super::francis::{francis_iteration, FrancisProblem};
use super::kernels::{apply, apply_reflector, reflect3_rows_scalar, Reflector3, Side, REFLECT32_COLS, REFLECT3_COLS};
use super::shifts::{francis_shifts, shift_vector};
use super::zero_below_subdiagonal;
use crate::error::Result;
use crate::reflector::{householder, householder3};
use crate::simd::{self, Simd, WithSimd};

/// Eigenvalues of the product `S T` of an upper Hessenberg `s` and an upper triangular
/// `t` (both `n × n`, column-major, contiguous; overwritten, entries outside the two
/// shapes are set to zero first), written to `wr`, `wi` as in [`hessenberg_eigenvalues`](super::hessenberg_eigenvalues),
/// without forming the product: the periodic QR algorithm.
///
/// A double-shift step transforms `S ← Qᵀ S Z`, `T ← Zᵀ T Q` (so `S T ← Qᵀ (S T) Q`):
/// the 3×3 reflector `Q_k` of the bulge in `S` acts on rows `k..k+3` of `S` and on
/// columns `k..k+3` of `T`; the fill this leaves below the diagonal of `T` is removed
/// from the left by a 3×3 and a 2×2 reflector (`Z_k`), which continue the bulge in `S`
/// from the right (Bojanczyk, Golub & Van Dooren 1992; Hench & Laub 1994). The bulge
/// column of `S` is parallel to that of `S T` (`T` is triangular), so the iterates are
/// those of the Francis iteration on the product, with shifts from the entries of `S T`.
/// Deflation tests the subdiagonal of `S` against `S` alone. The computed eigenvalues are
/// exact for `(S + E)(T + F)` with `‖E‖ ≈ ε‖S‖`, `‖F‖ ≈ ε‖T‖`.
///
/// Errors: [`Error::Numerical`](crate::Error::Numerical) as for [`hessenberg_eigenvalues`](super::hessenberg_eigenvalues).
pub fn product_eigenvalues(s: &mut [f64], t: &mut [f64], n: usize, wr: &mut [f64], wi: &mut [f64]) -> Result<()> {
    simd::dispatch(ProductJob { s, t, n, wr, wi })
}

/// [`product_eigenvalues_with`] as a [`WithSimd`] job.
struct ProductJob<'a> {
    s: &'a mut [f64],
    t: &'a mut [f64],
    n: usize,
    wr: &'a mut [f64],
    wi: &'a mut [f64],
}

impl WithSimd for ProductJob<'_> {
    type Output = Result<()>;

    fn with_simd<S: Simd>(self, simd: S) -> Result<()> {
        product_eigenvalues_with(self.s, self.t, self.n, self.wr, self.wi, simd)
    }
}

/// [`product_eigenvalues`] with the reflector kernels of the token `simd` (for a caller
/// that already runs under [`simd::dispatch`]).
pub(crate) fn product_eigenvalues_with<S: Simd>(
    s: &mut [f64],
    t: &mut [f64],
    n: usize,
    wr: &mut [f64],
    wi: &mut [f64],
    simd: S,
) -> Result<()> {
    assert!(s.len() == n * n && t.len() == n * n && wr.len() == n && wi.len() == n, "shapes");
    zero_below_subdiagonal(s, n);
    for j in 0..n {
        t[j + 1 + j * n..(j + 1) * n].fill(0.0);
    }
    francis_iteration(&mut Product { s, t, n }, wr, wi, simd)
}

/// The product of an upper Hessenberg `s` and an upper triangular `t` (column-major).
struct Product<'a> {
    s: &'a mut [f64],
    t: &'a mut [f64],
    n: usize,
}

impl Product<'_> {
    /// Entry `(r, c)` (`r ≤ c + 1`) of `S T` restricted to the window starting at `l`.
    fn entry(&self, l: usize, r: usize, c: usize) -> f64 {
        let n = self.n;
        (r.saturating_sub(1).max(l)..=c).map(|j| self.s[r + j * n] * self.t[j + c * n]).sum()
    }
}

impl FrancisProblem for Product<'_> {
    fn order(&self) -> usize {
        self.n
    }

    fn hessenberg(&mut self) -> &mut [f64] {
        self.s
    }

    fn step<S: Simd>(&mut self, l: usize, i: usize, since_deflation: usize, simd: S) {
        let n = self.n;
        let shifts = francis_shifts(|r, c| self.entry(l, r, c), l, i, since_deflation);
        let mut v = shift_vector(|r, c| self.entry(l, r, c), l, shifts);
        let (s, t) = (&mut *self.s, &mut *self.t);
        // The left reflectors of S (Q_k) and of T (Z_k) reach the far columns in chains.
        let (mut chain_s, mut chain_t) = (LeftChain::<Reflector3>::new(), LeftChain::new());
        // Q_k of a 3×3 position, when the previous position already made it.
        let mut next: Option<(f64, f64, [f64; 2])> = None;
        for k in l..i {
            let nr = 3.min(i - k + 1);
            if nr < 3 {
                chain_s.flush(simd, s, n, i);
                chain_t.flush(simd, t, n, i);
            }
            if k > l && next.is_none() {
                for r in 0..nr {
                    v[r] = s[k + r + (k - 1) * n];
                }
            }
            // Q_k: the bulge of S (rows k..k+nr), and the columns k..k+nr of T.
            if nr == 2 {
                // The last position: 2×2 reflectors.
                let mut q = [v[0], v[1]];
                let (beta, tau) = householder(&mut q);
                if k > l {
                    s[k + (k - 1) * n] = beta;
                    s[k + 1 + (k - 1) * n] = 0.0;
                }
                apply_reflector(simd, s, n, k, Side::Rows(k, i), &q, tau);
                apply_reflector(simd, t, n, k, Side::Cols(l, k + 1), &q, tau);
                let mut z = [t[k + k * n], t[k + 1 + k * n]];
                let (beta, tau) = householder(&mut z);
                t[k + k * n] = beta;
                t[k + 1 + k * n] = 0.0;
                apply_reflector(simd, t, n, k, Side::Rows(k + 1, i), &z, tau);
                apply_reflector(simd, s, n, k, Side::Cols(l, i), &z, tau);
                continue;
            }
            // The reflectors stay in registers (`householder3`). Each position's work waits
            // on three of them in turn (a square root and a division each), so the work that
            // does not feed the next one comes after it: S's rows after Z_k, T's rows after
            // the next Q (both only reorder operations on disjoint entries: bit-identical).
            let (beta, tau, tail) = next.take().unwrap_or_else(|| householder3(v));
            if k > l {
                s[k + (k - 1) * n] = beta;
                s[k + 1 + (k - 1) * n] = 0.0;
                s[k + 2 + (k - 1) * n] = 0.0;
            }
            let q = (tail, tau);
            apply(simd, &REFLECT3_COLS, t, n, k, (l, k + 2), q);
            // Z_k: make T upper triangular again from the left, column k then k + 1.
            let (beta, tau, tail) = householder3([t[k + k * n], t[k + 1 + k * n], t[k + 2 + k * n]]);
            t[k + k * n] = beta;
            t[k + 1 + k * n] = 0.0;
            t[k + 2 + k * n] = 0.0;
            // Column k + 1 of T through the 3×3 reflector gives the 2×2 one; both then
            // act together on the rest of T's rows and on S's columns.
            let z1 = (tail, tau);
            reflect3_rows_scalar(t, n, k, (k + 1, k + 1), z1);
            let mut w2 = [t[k + 1 + (k + 1) * n], t[k + 2 + (k + 1) * n]];
            let (beta, tau2) = householder(&mut w2);
            t[k + 1 + (k + 1) * n] = beta;
            t[k + 2 + (k + 1) * n] = 0.0;
            let z2 = (w2[1], tau2);
            chain_s.reflect(simd, s, n, k, (k, i), q);
            // S's columns first: the next bulge vector is read from them, while T's rows (and
            // a flush of their chain) are not needed before the next position's T columns.
            apply(simd, &REFLECT32_COLS, s, n, k, (l, (k + 3).min(i)), (z1, z2));
            if k + 3 <= i {
                // The next position is 3×3 too: its Q from S's column k, now final.
                next = Some(householder3([s[k + 1 + k * n], s[k + 2 + k * n], s[k + 3 + k * n]]));
            }
            chain_t.reflect(simd, t, n, k, (k + 2, i), (z1, z2));
        }
        chain_s.flush(simd, s, n, i);
        chain_t.flush(simd, t, n, i);
    }

    fn block(&self, k: usize) -> [f64; 4] {
        let (s, t, n) = (&self.s, &self.t, self.n);
        let s11 = s[k + k * n];
        if k + 1 == n {
            return [s11 * t[k + k * n], 0.0, 0.0, 0.0];
        }
        let (s12, s21, s22) = (s[k + (k + 1) * n], s[k + 1 + k * n], s[k + 1 + (k + 1) * n]);
        let (t11, t12, t22) = (t[k + k * n], t[k + (k + 1) * n], t[k + 1 + (k + 1) * n]);
        [s11 * t11, s11 * t12 + s12 * t22, s21 * t11, s21 * t12 + s22 * t22]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Rng;
    use faer::c64;
    use faer::Mat;

    /// `s` upper Hessenberg and `t` upper triangular with normal entries (the diagonal of
    /// `t` kept away from zero), each times `scale`.
    fn hessenberg_triangular(rng: &mut Rng, n: usize, scale: [f64; 2]) -> (Mat<f64>, Mat<f64>) {
        let s = Mat::<f64>::from_fn(n, n, |i, j| if i <= j + 1 { scale[0] * rng.normal() } else { 0.0 });
        let t = Mat::<f64>::from_fn(n, n, |i, j| match i.cmp(&j) {
            std::cmp::Ordering::Less => scale[1] * rng.normal(),
            std::cmp::Ordering::Equal => scale[1] * (1.0 + rng.normal().abs()),
            std::cmp::Ordering::Greater => 0.0,
        });
        (s, t)
    }

    /// The eigenvalues of `S T` by [`product_eigenvalues`] against faer's of the explicit
    /// product, each within `tol·‖S‖‖T‖` of a distinct one.
    fn assert_product_spectrum(s: &Mat<f64>, t: &Mat<f64>, tol: f64) {
        let n = s.nrows();
        let mut theirs: Vec<c64> = (s * t).eigenvalues().unwrap();
        let (mut sv, mut tv) = (vec![0.0; n * n], vec![0.0; n * n]);
        for j in 0..n {
            for i in 0..n {
                sv[i + j * n] = s[(i, j)];
                tv[i + j * n] = t[(i, j)];
            }
        }
        let (mut re, mut im) = (vec![0.0; n], vec![0.0; n]);
        product_eigenvalues(&mut sv, &mut tv, n, &mut re, &mut im).unwrap();
        let scale = s.norm_l2() * t.norm_l2();
        for (&r, &i) in re.iter().zip(&im) {
            let z = c64::new(r, i);
            let (k, dist) =
                theirs.iter().enumerate().map(|(k, w)| (k, (w - z).norm())).min_by(|x, y| x.1.total_cmp(&y.1)).unwrap();
            assert!(dist <= tol * scale, "n = {n}: {z:?} off by {dist:e} (‖S‖‖T‖ = {scale:e})");
            theirs.swap_remove(k);
        }
    }

    #[test]
    fn product_eigenvalues_match_the_explicit_product() {
        let mut rng = Rng(31);
        for n in [1usize, 2, 3, 4, 5, 6, 9, 20, 50, 72] {
            for scale in [[1.0, 1.0], [1e6, 1e-3]] {
                let (s, t) = hessenberg_triangular(&mut rng, n, scale);
                assert_product_spectrum(&s, &t, 1e-11);
            }
        }
    }

    #[test]
    fn product_simd_and_scalar_reflectors_give_identical_eigenvalues() {
        let mut rng = Rng(51);
        for n in [3usize, 4, 5, 6, 7, 8, 9, 13, 30, 57, 72] {
            let (s, t) = hessenberg_triangular(&mut rng, n, [1.0, 1.0]);
            let run = |dispatched: bool| {
                let (mut sv, mut tv) = (vec![0.0; n * n], vec![0.0; n * n]);
                for j in 0..n {
                    for i in 0..n {
                        (sv[i + j * n], tv[i + j * n]) = (s[(i, j)], t[(i, j)]);
                    }
                }
                let (mut re, mut im) = (vec![0.0; n], vec![0.0; n]);
                if dispatched {
                    product_eigenvalues(&mut sv, &mut tv, n, &mut re, &mut im).unwrap();
                } else {
                    product_eigenvalues_with(&mut sv, &mut tv, n, &mut re, &mut im, simd::Scalar).unwrap();
                }
                (re, im)
            };
            assert_eq!(run(true), run(false), "n = {n}");
        }
    }

    #[test]
    fn product_eigenvalue_cluster_converges() {
        // S T ≈ −1.58e8 I + O(1e-2), the shape met on the paper closed loop's Hamiltonian:
        // the expanded shift polynomial (S T)² − s S T + t I would cancel to rounding noise
        // and never converge; the differences (h − σ) of `shift_vector` do not.
        let mut rng = Rng(41);
        for n in [3usize, 4, 7] {
            let s = Mat::<f64>::from_fn(n, n, |i, j| match i.cmp(&j) {
                std::cmp::Ordering::Equal => -1.2839e4 + 200.0 * rng.normal(),
                std::cmp::Ordering::Less => 100.0 * rng.normal(),
                std::cmp::Ordering::Greater if i == j + 1 => 1e-7 * rng.normal(),
                _ => 0.0,
            });
            let t = Mat::<f64>::from_fn(n, n, |i, j| match i.cmp(&j) {
                std::cmp::Ordering::Equal => 1.579137e8 / -s[(i, i)],
                std::cmp::Ordering::Less => 100.0 * rng.normal(),
                _ => 0.0,
            });
            // Both solves move a near-multiple eigenvalue by more than ε‖S‖‖T‖.
            assert_product_spectrum(&s, &t, 1e-9);
        }
    }
}
