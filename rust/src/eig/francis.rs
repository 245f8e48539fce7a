//! The Francis double-shift QR iteration on an upper Hessenberg matrix (or, through
//! [`FrancisProblem`], on a Hessenberg-triangular product), eigenvalues only:
//!
//! ```text
//!   H  ←  Qᵀ H Q,     Q R = (H − σ₁I)(H − σ₂I),   on the active window l..=i,
//!   h[k, k−1] ← 0   when negligible (Ahues & Kressner 2004): 1×1 and 2×2 blocks split off.
//! ```

use super::chain::LeftChain;
use super::kernels::{apply, apply_reflector, Reflector3, Side, REFLECT3_COLS};
use super::shifts::{francis_shifts, shift_vector, standard_2x2};
use super::zero_below_subdiagonal;
use crate::error::{Error, Result};
use crate::reflector::{householder, householder3};
use crate::simd::{self, Simd, WithSimd};
use faer::MatRef;

/// Eigenvalues of an upper Hessenberg `h` (entries below the subdiagonal are ignored),
/// written to `wr`, `wi` (`wr[k] + j·wi[k]`; complex pairs are adjacent, positive
/// imaginary part first). The iteration runs on a contiguous column-major copy.
///
/// Errors: [`Error::Numerical`] if the iteration does not converge within `30·max(10, n)`
/// steps (never seen for finite input).
pub fn hessenberg_eigenvalues(h: MatRef<'_, f64>, wr: &mut [f64], wi: &mut [f64]) -> Result<()> {
    let n = h.nrows();
    assert!(h.ncols() == n, "shapes");
    let mut hs = vec![0.0; n * n];
    for j in 0..n {
        for i in 0..(j + 2).min(n) {
            hs[i + j * n] = h[(i, j)];
        }
    }
    hessenberg_eigenvalues_in_place(&mut hs, n, wr, wi)
}

/// [`hessenberg_eigenvalues`] on `hs`, the `n × n` matrix stored column-major and
/// contiguously, overwritten (entries below the subdiagonal are set to zero first).
pub(super) fn hessenberg_eigenvalues_in_place(hs: &mut [f64], n: usize, wr: &mut [f64], wi: &mut [f64]) -> Result<()> {
    simd::dispatch(HessenbergJob { hs, n, wr, wi })
}

/// [`hessenberg_eigenvalues_with`] as a [`WithSimd`] job.
struct HessenbergJob<'a> {
    hs: &'a mut [f64],
    n: usize,
    wr: &'a mut [f64],
    wi: &'a mut [f64],
}

impl WithSimd for HessenbergJob<'_> {
    type Output = Result<()>;

    fn with_simd<S: Simd>(self, simd: S) -> Result<()> {
        hessenberg_eigenvalues_with(self.hs, self.n, self.wr, self.wi, simd)
    }
}

/// [`hessenberg_eigenvalues_in_place`] with the reflector kernels of the token `simd`.
pub(super) fn hessenberg_eigenvalues_with<S: Simd>(
    hs: &mut [f64],
    n: usize,
    wr: &mut [f64],
    wi: &mut [f64],
    simd: S,
) -> Result<()> {
    assert!(hs.len() == n * n && wr.len() == n && wi.len() == n, "shapes");
    zero_below_subdiagonal(hs, n);
    francis_iteration(&mut Single { hs, n }, wr, wi, simd)
}

/// A matrix the Francis iteration runs on: a Hessenberg matrix ([`Single`]) or the
/// product of a Hessenberg and a triangular factor (`Product`, [`super::periodic`]).
pub(super) trait FrancisProblem {
    /// The order `n`.
    fn order(&self) -> usize;
    /// The Hessenberg factor (column-major `n × n`), whose negligible subdiagonal entries
    /// split the problem.
    fn hessenberg(&mut self) -> &mut [f64];
    /// One implicit double-shift step on the window `l..=i` (`i ≥ l + 2`).
    fn step<S: Simd>(&mut self, l: usize, i: usize, since_deflation: usize, simd: S);
    /// The 2×2 block of the matrix (or of the product) at rows and columns `k, k + 1`
    /// of a split-off window, `[[a, b], [c, d]]` (`a` alone for a 1×1 block).
    fn block(&self, k: usize) -> [f64; 4];
}

/// The Francis double-shift iteration on `p` until every 1×1 and 2×2 diagonal block has
/// split off, with the eigenvalues written to `wr`, `wi` (pairs adjacent, positive
/// imaginary part first).
pub(super) fn francis_iteration(
    p: &mut impl FrancisProblem,
    wr: &mut [f64],
    wi: &mut [f64],
    simd: impl Simd,
) -> Result<()> {
    let n = p.order();
    let max_iterations = 30 * n.max(10);
    let mut since_deflation = 0;
    // `i` is the bottom of the active window; it moves up by 1 or 2 at each deflation.
    let mut i = n as isize - 1;
    while i >= 0 {
        let iu = i as usize;
        let mut converged = false;
        let mut l = 0;
        for _ in 0..=max_iterations {
            // A negligible subdiagonal entry h[k, k−1] splits off rows k..=i.
            let hs = p.hessenberg();
            let mut k = iu;
            while k > l && !subdiagonal_negligible(hs, n, k) {
                k -= 1;
            }
            l = k;
            if l > 0 {
                hs[l + (l - 1) * n] = 0.0;
            }
            if l + 1 >= iu {
                converged = true;
                break;
            }
            since_deflation += 1;
            p.step(l, iu, since_deflation, simd);
        }
        if !converged {
            return Err(Error::Numerical(format!(
                "the Hessenberg QR iteration did not converge (order {n}, row {iu})"
            )));
        }
        if l == iu {
            wr[iu] = p.block(iu)[0];
            wi[iu] = 0.0;
        } else {
            let [a, b, c, d] = p.block(iu - 1);
            let [(r1, i1), (r2, i2)] = standard_2x2(a, b, c, d);
            (wr[iu - 1], wi[iu - 1], wr[iu], wi[iu]) = (r1, i1, r2, i2);
        }
        since_deflation = 0;
        i = l as isize - 1;
    }
    Ok(())
}

/// A Hessenberg matrix (column-major, contiguous).
struct Single<'a> {
    hs: &'a mut [f64],
    n: usize,
}

impl FrancisProblem for Single<'_> {
    fn order(&self) -> usize {
        self.n
    }

    fn hessenberg(&mut self) -> &mut [f64] {
        self.hs
    }

    fn step<S: Simd>(&mut self, l: usize, i: usize, since_deflation: usize, simd: S) {
        double_shift_step(self.hs, self.n, l, i, since_deflation, simd);
    }

    fn block(&self, k: usize) -> [f64; 4] {
        let (h, n) = (&self.hs, self.n);
        if k + 1 < n {
            [h[k + k * n], h[k + (k + 1) * n], h[k + 1 + k * n], h[k + 1 + (k + 1) * n]]
        } else {
            [h[k + k * n], 0.0, 0.0, 0.0]
        }
    }
}

/// Whether the subdiagonal entry `h[k, k−1]` (`k ≥ 1`) of the column-major `n × n`
/// Hessenberg matrix `hs` is negligible: below underflow, below `ε(|h[k−1, k−1]| + |h[k, k]|)`
/// and, for that 2×2 block, by the conservative criterion of Ahues & Kressner (2004).
fn subdiagonal_negligible(hs: &[f64], n: usize, k: usize) -> bool {
    macro_rules! at {
        ($i:expr, $j:expr) => {
            hs[$i + $j * n]
        };
    }
    let ulp = f64::EPSILON;
    let small = f64::MIN_POSITIVE * (n as f64 / ulp);
    let sub = at!(k, k - 1).abs();
    if sub <= small {
        return true;
    }
    let mut tst = at!(k - 1, k - 1).abs() + at!(k, k).abs();
    if tst == 0.0 {
        if k >= 2 {
            tst += at!(k - 1, k - 2).abs();
        }
        if k + 1 < n {
            tst += at!(k + 1, k).abs();
        }
    }
    if sub > ulp * tst {
        return false;
    }
    let sup = at!(k - 1, k).abs();
    let (ab, ba) = (sub.max(sup), sub.min(sup));
    let diff = (at!(k - 1, k - 1) - at!(k, k)).abs();
    let (aa, bb) = (at!(k, k).abs().max(diff), at!(k, k).abs().min(diff));
    let s = aa + ab;
    // Setting h[k, k−1] to zero moves the eigenvalues of the 2×2 block by at most
    // √(|h[k, k−1] h[k−1, k]|), so that product below (ε·tst)² is negligible as well:
    // this deflates exactly repeated diagonals, where the criterion above asks for an
    // underflow.
    ba * (ab / s) <= small.max(ulp * (bb * (aa / s))) || ba * ab <= (ulp * tst) * (ulp * tst)
}

/// One implicit double-shift QR step on the window `l..=i` (`i ≥ l + 2`).
fn double_shift_step<S: Simd>(hs: &mut [f64], n: usize, l: usize, i: usize, since_deflation: usize, simd: S) {
    let ulp = f64::EPSILON;
    macro_rules! at {
        ($i:expr, $j:expr) => {
            hs[$i + $j * n]
        };
    }
    let shifts = francis_shifts(|r, c| hs[r + c * n], l, i, since_deflation);
    // Start the bulge at the lowest row m where two consecutive small subdiagonals
    // make h[m, m−1] negligible after the first reflector.
    let mut v;
    let mut m = i - 2;
    loop {
        v = shift_vector(|r, c| hs[r + c * n], m, shifts);
        if m == l {
            break;
        }
        let h00 = at!(m, m - 1).abs() * (v[1].abs() + v[2].abs());
        let h01 = ulp * v[0].abs() * (at!(m - 1, m - 1).abs() + at!(m, m).abs() + at!(m + 1, m + 1).abs());
        if h00 <= h01 {
            break;
        }
        m -= 1;
    }
    // Chase the bulge down to row i (only the window l..=i is transformed); the columns
    // beyond the bulge's reach get the 3×3 reflectors from the left in chains.
    let mut chain = LeftChain::<Reflector3>::new();
    for k in m..i {
        let nr = 3.min(i - k + 1);
        if nr < 3 {
            chain.flush(simd, hs, n, i);
        }
        if k > m {
            for r in 0..nr {
                v[r] = at!(k + r, k - 1);
            }
        }
        let (beta, tau, tail) = if nr == 3 {
            householder3(v)
        } else {
            let mut w = [v[0], v[1]];
            let (beta, tau) = householder(&mut w);
            (beta, tau, [w[1], 0.0])
        };
        if k > m {
            at!(k, k - 1) = beta;
            at!(k + 1, k - 1) = 0.0;
            if k + 2 < i + 1 {
                at!(k + 2, k - 1) = 0.0;
            }
        } else if m > l {
            at!(k, k - 1) *= 1.0 - tau;
        }
        if nr == 3 {
            chain.reflect(simd, hs, n, k, (k, i), (tail, tau));
            apply(simd, &REFLECT3_COLS, hs, n, k, (l, (k + 3).min(i)), (tail, tau));
        } else {
            let w = [1.0, tail[0]];
            apply_reflector(simd, hs, n, k, Side::Rows(k, i), &w, tau);
            apply_reflector(simd, hs, n, k, Side::Cols(l, i), &w, tau);
        }
    }
    chain.flush(simd, hs, n, i);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Rng;
    use faer::c64;
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::evd::hessenberg;
    use faer::{Mat, MatMut, Par};

    /// Eigenvalues of a dense square matrix with a reusable workspace: an orthogonal
    /// Hessenberg reduction, then [`hessenberg_eigenvalues`].
    struct Eigenvalues {
        /// The matrix, reduced in place (column-major, contiguous).
        h: Vec<f64>,
        factor: Mat<f64>,
        buf: MemBuffer,
        /// Real parts of the last solve.
        re: Vec<f64>,
        /// Imaginary parts of the last solve (pairs adjacent, positive first).
        im: Vec<f64>,
    }

    impl Eigenvalues {
        /// A workspace for matrices of order `n`.
        fn new(n: usize) -> Self {
            let bs = if n > 1 {
                faer::linalg::qr::no_pivoting::factor::recommended_block_size::<f64>(n - 1, n - 1)
            } else {
                1
            };
            let req = hessenberg::hessenberg_in_place_scratch::<f64>(n, bs, Par::Seq, Default::default());
            Eigenvalues {
                h: vec![0.0; n * n],
                factor: Mat::zeros(bs, n.saturating_sub(1)),
                buf: MemBuffer::new(req),
                re: vec![0.0; n],
                im: vec![0.0; n],
            }
        }

        /// Computes the eigenvalues of `a` (order `n` of [`Self::new`]) into [`Self::re`], [`Self::im`].
        fn solve(&mut self, a: MatRef<'_, f64>) -> Result<()> {
            self.reduce(a);
            let n = self.re.len();
            hessenberg_eigenvalues_in_place(&mut self.h, n, &mut self.re, &mut self.im)
        }

        /// Reduces `a` to upper Hessenberg form into the workspace matrix `h`.
        fn reduce(&mut self, a: MatRef<'_, f64>) {
            let n = self.re.len();
            assert!(a.nrows() == n && a.ncols() == n, "shape");
            let mut h = MatMut::from_column_major_slice_mut(&mut self.h, n, n);
            h.copy_from(a);
            if n > 2 {
                hessenberg::hessenberg_in_place(
                    h,
                    self.factor.as_mut(),
                    Par::Seq,
                    MemStack::new(&mut self.buf),
                    Default::default(),
                );
            }
        }

        /// `(re, im)` pairs of the last solve.
        fn pairs(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
            self.re.iter().copied().zip(self.im.iter().copied())
        }
    }

    /// Each eigenvalue of `ours` matches a distinct one of faer's to `tol·‖a‖`.
    fn assert_same_spectrum(a: &Mat<f64>, ours: &Eigenvalues, tol: f64) {
        let mut theirs: Vec<c64> = a.eigenvalues().unwrap();
        let scale = a.norm_l2().max(1e-300);
        for (re, im) in ours.pairs() {
            let z = c64::new(re, im);
            let (k, dist) =
                theirs.iter().enumerate().map(|(k, w)| (k, (w - z).norm())).min_by(|x, y| x.1.total_cmp(&y.1)).unwrap();
            assert!(dist <= tol * scale, "eigenvalue {z:?} off by {dist:e} (‖a‖ = {scale:e})");
            theirs.swap_remove(k);
        }
        assert!(theirs.is_empty());
    }

    #[test]
    fn random_dense_matrices_match_faer() {
        let mut rng = Rng(11);
        for n in [1usize, 2, 3, 4, 5, 7, 10, 16, 31, 64, 100] {
            for _ in 0..3 {
                let a = rng.mat(n, n);
                let mut eig = Eigenvalues::new(n);
                eig.solve(a.as_ref()).unwrap();
                assert_same_spectrum(&a, &eig, 1e-10);
                // Conjugate pairs are adjacent, positive imaginary part first, equal real parts.
                let mut k = 0;
                while k < n {
                    if eig.im[k] != 0.0 {
                        assert!(eig.im[k] > 0.0 && eig.im[k + 1] == -eig.im[k] && eig.re[k] == eig.re[k + 1]);
                        k += 2;
                    } else {
                        k += 1;
                    }
                }
            }
        }
    }

    #[test]
    fn simd_and_scalar_reflectors_give_identical_eigenvalues() {
        // Window edges: remainders of the four-column/four-row blocks, deflations in the
        // middle (a graded spectrum) and the nr = 2 last step, at several orders.
        let mut rng = Rng(21);
        for n in [3usize, 4, 5, 6, 7, 8, 9, 13, 30, 57, 100, 144] {
            for graded in [false, true] {
                let a = Mat::<f64>::from_fn(n, n, |i, j| {
                    let g = if graded { 10f64.powi(i as i32 % 7 - j as i32 % 5) } else { 1.0 };
                    g * rng.normal()
                });
                let mut eig = Eigenvalues::new(n);
                eig.solve(a.as_ref()).unwrap();
                let (simd_re, simd_im) = (eig.re.clone(), eig.im.clone());
                eig.solve(a.as_ref()).unwrap();
                assert_eq!((&simd_re, &simd_im), (&eig.re, &eig.im), "repeatable");
                // The same Hessenberg matrix through the scalar kernel.
                eig.reduce(a.as_ref());
                let (mut re, mut im) = (vec![0.0; n], vec![0.0; n]);
                hessenberg_eigenvalues_with(&mut eig.h, n, &mut re, &mut im, simd::Scalar).unwrap();
                assert_eq!((&simd_re, &simd_im), (&re, &im), "n = {n}, graded = {graded}");
            }
        }
    }

    #[test]
    fn structured_and_graded_spectra() {
        // Lightly damped modes spanning eight decades behind a similarity, a Jordan-like
        // block, a zero matrix, repeated eigenvalues and a companion matrix.
        let mut rng = Rng(3);
        let n = 40;
        let mut modal = Mat::<f64>::zeros(n, n);
        for k in 0..n / 2 {
            let w = 10f64.powf(-4.0 + 8.0 * k as f64 / (n / 2) as f64);
            let zeta = 1e-4;
            modal[(2 * k, 2 * k)] = -zeta * w;
            modal[(2 * k + 1, 2 * k + 1)] = -zeta * w;
            modal[(2 * k, 2 * k + 1)] = w;
            modal[(2 * k + 1, 2 * k)] = -w;
        }
        let q = rng.mat(n, n).qr().compute_Q();
        let a = &q * &modal * q.transpose();
        let mut eig = Eigenvalues::new(n);
        eig.solve(a.as_ref()).unwrap();
        assert_same_spectrum(&a, &eig, 1e-12);
        let jordan = Mat::<f64>::from_fn(6, 6, |i, j| {
            if i == j {
                -2.0
            } else if j == i + 1 {
                1.0
            } else {
                0.0
            }
        });
        let zero = Mat::<f64>::zeros(5, 5);
        let repeated = Mat::<f64>::from_fn(8, 8, |i, j| if i == j { 3.0 } else { 0.0 });
        let companion = Mat::<f64>::from_fn(6, 6, |i, j| {
            if i == 0 {
                [1.0, -2.0, 3.0, -4.0, 5.0, -6.0][j]
            } else if j + 1 == i {
                1.0
            } else {
                0.0
            }
        });
        for (a, tol) in [(jordan, 1e-2), (zero, 0.0), (repeated, 1e-15), (companion, 1e-10f64)] {
            let mut eig = Eigenvalues::new(a.nrows());
            eig.solve(a.as_ref()).unwrap();
            assert_same_spectrum(&a, &eig, tol.max(1e-15));
        }
    }

    #[test]
    fn exactly_repeated_diagonal_deflates() {
        // A Jordan-like block (equal diagonal, full upper triangle) with subdiagonal
        // entries far below ε but far above underflow: eigenvalues −0.75 to ~(1e-200)^(1/8).
        let mut rng = Rng(9);
        let n = 8;
        let mut h = Mat::<f64>::from_fn(n, n, |i, j| {
            if i == j {
                -0.75
            } else if j > i {
                rng.normal()
            } else {
                0.0
            }
        });
        for i in 1..n {
            h[(i, i - 1)] = -6.0e-195 * i as f64;
        }
        let (mut re, mut im) = (vec![0.0; n], vec![0.0; n]);
        hessenberg_eigenvalues(h.as_ref(), &mut re, &mut im).unwrap();
        for k in 0..n {
            assert!((re[k] + 0.75).abs() <= 1e-14 && im[k].abs() <= 1e-14, "{} {}", re[k], im[k]);
        }
    }
}
