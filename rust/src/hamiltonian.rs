//! Eigenvalues of a real Hamiltonian matrix by Van Loan's square-reduced method.
//!
//! For `H = [[F, G], [Q, −Fᵀ]]` with `G = Gᵀ`, `Q = Qᵀ` (`HJ` symmetric,
//! `J = [[0, I], [−I, 0]]`), the square
//!
//! ```text
//!   H² = ⎡ W   X  ⎤ ,   W = F² + G Q,   X = F G − (F G)ᵀ,   Y = Q F − (Q F)ᵀ,
//!        ⎣ Y   Wᵀ ⎦
//! ```
//!
//! is skew-Hamiltonian (`X`, `Y` skew-symmetric). A symplectic orthogonal similarity
//! `U = [[U₁, U₂], [−U₂, U₁]]` — the Paige–Van Loan (PVL) reduction: for each column
//! `j` a Householder reflector `diag(P, P)` zeroes `Y(j+2:n, j)`, a Givens rotation in
//! the plane `(j+1, n+j+1)` zeroes `Y(j+1, j)` and a second `diag(P, P)` zeroes
//! `W(j+2:n, j)` — brings it to
//!
//! ```text
//!   Uᵀ H² U = ⎡ W̃   X̃  ⎤ ,   W̃ upper Hessenberg,
//!             ⎣ 0   W̃ᵀ ⎦
//! ```
//!
//! so the `n` eigenvalues `μ` of `W̃` are the squares `λ²` of the eigenvalues `±λ` of
//! `H`, each pair once (Van Loan 1984; SLICOT `MB03XD`, used by `AB13DD`). The work is
//! one `n × n` eigenvalue problem instead of a `2n × 2n` one. The computed `μ` are
//! exact for `H² + E` with `‖E‖ ≈ ε‖H‖²`, so `λ = √μ` has an absolute error of about
//! `ε‖H‖²/|λ|`: excellent for `|λ| ≈ ‖H‖`, degraded for `|λ| ≪ ‖H‖`
//! ([`SquareReduced::error_bound`] returns that scale so callers can decide when to
//! fall back to the backward-stable URV solve of [`crate::urv`]). An eigenvalue `λ = jω` of `H` appears as a
//! real negative `μ = −ω²`.

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use crate::eig::hessenberg_eigenvalues;
use crate::error::Result;
use crate::reflector::{householder, reflect_column, reflect_columns};
use crate::simd::{dispatch, Simd, WithSimd};
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

thread_local! {
    static SPARE: std::cell::RefCell<Option<SquareReduced>> = const { std::cell::RefCell::new(None) };
}

/// Reusable workspace for the eigenvalues of `2n × 2n` Hamiltonian matrices.
pub struct SquareReduced {
    n: usize,
    /// `H²` (`2n × 2n`, column-major, leading dimension `2n`), reduced in place.
    s: Vec<f64>,
    /// `F G`, `Q F` and `F² + G Q` (three `n × n` column-major blocks).
    prods: Vec<f64>,
    /// Householder vector and the `2n` products of the right-hand application.
    v: Vec<f64>,
    work: Vec<f64>,
    re: Vec<f64>,
    im: Vec<f64>,
    err: f64,
}

impl SquareReduced {
    /// A workspace for order `2n`: the one this thread last [recycled](Self::recycle) if it
    /// has that order (its contents are overwritten by every compute), else a new one. A
    /// workspace of a few hundred kilobytes, allocated and freed per norm, would otherwise
    /// be handed back to the system and faulted in again on every call of a batch.
    pub fn reused(n: usize) -> Self {
        SPARE.with(|spare| spare.borrow_mut().take().filter(|w| w.n == n)).unwrap_or_else(|| Self::new(n))
    }

    /// Keeps `self` for this thread's next [`Self::reused`] (one spare per thread).
    pub fn recycle(self) {
        SPARE.with(|spare| *spare.borrow_mut() = Some(self));
    }

    /// A workspace for Hamiltonians of order `2n`.
    pub fn new(n: usize) -> Self {
        SquareReduced {
            n,
            s: vec![0.0; 4 * n * n],
            prods: vec![0.0; 3 * n * n],
            v: vec![0.0; n],
            work: vec![0.0; 2 * n],
            re: vec![0.0; n],
            im: vec![0.0; n],
            err: 0.0,
        }
    }

    /// Computes the eigenvalues `μ = λ²` of the Hamiltonian `[[f, g], [q, −fᵀ]]`
    /// (`g`, `q` symmetric `n × n`; only that structure is assumed, not checked).
    ///
    /// Errors: [`crate::Error::Numerical`] if the Hessenberg QR iteration does not converge.
    pub fn compute(&mut self, f: MatRef<'_, f64>, g: MatRef<'_, f64>, q: MatRef<'_, f64>) -> Result<()> {
        let n = self.n;
        debug_assert!(f.nrows() == n && g.nrows() == n && q.nrows() == n);
        let hnorm2 = f.squared_norm_l2() * 2.0 + g.squared_norm_l2() + q.squared_norm_l2();
        self.err = Self::error_scale(n, hnorm2);
        if n == 0 {
            return Ok(());
        }
        // H² by blocks: W = F² + GQ, X = FG − (FG)ᵀ, Y = QF − (QF)ᵀ (the lower right
        // block Wᵀ is implied: the reduction below never stores it).
        let nn = n * n;
        {
            let (fg, rest) = self.prods.split_at_mut(nn);
            let (qf, ff) = rest.split_at_mut(nn);
            fn mat(x: &mut [f64], n: usize) -> MatMut<'_, f64> {
                MatMut::from_column_major_slice_mut(x, n, n)
            }
            matmul(mat(fg, n), Accum::Replace, f, g, 1.0, Par::Seq);
            matmul(mat(qf, n), Accum::Replace, q, f, 1.0, Par::Seq);
            matmul(mat(&mut ff[..], n), Accum::Replace, f, f, 1.0, Par::Seq);
            matmul(mat(ff, n), Accum::Add, g, q, 1.0, Par::Seq);
        }
        let ld = 2 * n;
        let s = &mut self.s;
        let (fg, qf, ff) = (&self.prods[..nn], &self.prods[nn..2 * nn], &self.prods[2 * nn..]);
        for j in 0..n {
            for i in 0..n {
                s[i + j * ld] = ff[i + j * n];
                s[i + (n + j) * ld] = fg[i + j * n] - fg[j + i * n];
                s[n + i + j * ld] = qf[i + j * n] - qf[j + i * n];
            }
        }
        dispatch(Pvl(self));
        let w = MatRef::from_column_major_slice_with_stride(&self.s, n, n, ld);
        hessenberg_eigenvalues(w, &mut self.re, &mut self.im)
    }

    /// The PVL reduction of the `H²` in [`Self::s`], column by column (see the module docs).
    ///
    /// Generic over the SIMD token only so that, under [`dispatch`], the reflector loops
    /// it inlines are compiled with AVX2 (same operations, same order: the token changes
    /// the vector width, not the result).
    #[inline(always)]
    fn pvl<S: Simd>(&mut self, _simd: S) {
        let n = self.n;
        let ld = 2 * n;
        for j in 0..n.saturating_sub(1) {
            // Zero Y(j+2:n, j).
            self.reflect(n, j + 1, j);
            // Zero Y(j+1, j) against W(j+1, j): a symplectic Givens rotation in the
            // plane (k, n + k).
            let k = j + 1;
            let s = &mut self.s;
            let (a, b) = (s[k + j * ld], s[n + k + j * ld]);
            if b != 0.0 {
                let r = a.hypot(b);
                let (c, sn) = (a / r, b / r);
                // The lower right block is Wᵀ before the rotation: its row k is W's
                // column k and its column k is W's row k (read before they change).
                let (wrow, wcol) = self.work.split_at_mut(n);
                for i in 0..n {
                    wrow[i] = s[k + i * ld];
                }
                wcol.copy_from_slice(&s[k * ld..k * ld + n]);
                // Left: rows k and n + k.
                for col in j..n {
                    let (x, y) = (s[k + col * ld], s[n + k + col * ld]);
                    s[k + col * ld] = c * x + sn * y;
                    s[n + k + col * ld] = -sn * x + c * y;
                }
                for col in 0..n {
                    let x = &mut s[k + (n + col) * ld];
                    *x = c * *x + sn * wcol[col];
                }
                // Right: columns k and n + k; after the left rotation the lower right
                // block's column k is W's old row k with its entry k scaled by c.
                wrow[k] *= c;
                let (left, right) = s.split_at_mut((n + k) * ld);
                let col_k = &mut left[k * ld..(k + 1) * ld];
                let col_nk = &mut right[..n];
                for (x, y) in col_k[..n].iter_mut().zip(col_nk.iter_mut()) {
                    let (p, r) = (*x, *y);
                    *x = c * p + sn * r;
                    *y = -sn * p + c * r;
                }
                for (y, l) in col_k[n..].iter_mut().zip(wrow.iter()) {
                    *y = c * *y + sn * l;
                }
            }
            // Zero W(j+2:n, j).
            self.reflect(0, j + 1, j);
        }
    }

    /// Applies `diag(P, P)` as a similarity, `P` the Householder reflector that maps
    /// rows `half + k0 .. half + n` of column `col` onto their first entry.
    ///
    /// Columns before `col` are already reduced: their rows `k0..` are zero in both
    /// halves, so the left-hand application starts at column `col`.
    #[inline(always)]
    fn reflect(&mut self, half: usize, k0: usize, col: usize) {
        let n = self.n;
        let ld = 2 * n;
        let len = n - k0;
        if len < 2 {
            return;
        }
        let s = &mut self.s;
        let v = &mut self.v[..len];
        v.copy_from_slice(&s[col * ld + half + k0..col * ld + half + n]);
        let (_, tau) = householder(v);
        if tau == 0.0 {
            return;
        }
        v[0] = 1.0;
        // Left: rows k0.. of both halves in the left columns (W, Y), of the upper half
        // in the right ones (X; the lower right block, Wᵀ, is implied and never formed).
        for c in col..ld {
            let halves: &[usize] = if c < n { &[0, n] } else { &[0] };
            for &h0 in halves {
                let base = h0 + k0;
                reflect_column(&mut s[c * ld + base..c * ld + base + len], v, tau);
            }
        }
        // Right: columns k0.. of both halves; all rows of the left ones, the upper
        // rows (X) of the right ones.
        reflect_columns(s, ld, k0, v, tau, &mut self.work[..ld]);
        reflect_columns(s, ld, n + k0, v, tau, &mut self.work[..n]);
    }

    /// The eigenvalues `μ = λ²` of the last [`Self::compute`], as `(Re μ, Im μ)`.
    pub fn squares(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.re.iter().copied().zip(self.im.iter().copied())
    }

    /// The absolute error scale `≈ 8nε‖H‖_F²` of the computed `μ`.
    pub fn error_bound(&self) -> f64 {
        self.err
    }

    /// The error scale `8nε‖H‖_F²` of [`Self::error_bound`] for a Hamiltonian of order
    /// `2n` with `‖H‖_F² = hnorm2`, known before any reduction.
    pub fn error_scale(n: usize, hnorm2: f64) -> f64 {
        8.0 * (n as f64) * f64::EPSILON * hnorm2
    }
}

/// The PVL reduction of one [`SquareReduced::compute`] as a [`WithSimd`] job.
struct Pvl<'a>(&'a mut SquareReduced);

impl WithSimd for Pvl<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        self.0.pvl(simd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Rng;
    use faer::Mat;

    #[test]
    fn squares_match_a_dense_eigenvalue_solve() {
        let mut rng = Rng(77);
        for n in [1usize, 2, 3, 5, 12, 30] {
            let [f, g, q] = rng.hamiltonian_blocks(n);
            let h = Mat::<f64>::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
                (true, true) => f[(i, j)],
                (true, false) => g[(i, j - n)],
                (false, true) => q[(i - n, j)],
                (false, false) => -f[(j - n, i - n)],
            });
            let lam = h.eigenvalues().unwrap();
            let mut sr = SquareReduced::new(n);
            sr.compute(f.as_ref(), g.as_ref(), q.as_ref()).unwrap();
            let scale = h.norm_l2().powi(2);
            // Each μ is λ² for some λ, and each λ² (λ with Re λ ≥ 0) is some μ.
            for (re, im) in sr.squares() {
                let mu = faer::c64::new(re, im);
                let best = lam.iter().map(|l| (l * l - mu).norm()).fold(f64::INFINITY, f64::min);
                assert!(best <= 1e-9 * scale, "n={n}: μ={mu:?} off by {best}");
            }
            for l in lam.iter().filter(|l| l.re >= 0.0) {
                let best =
                    sr.squares().map(|(re, im)| (l * l - faer::c64::new(re, im)).norm()).fold(f64::INFINITY, f64::min);
                assert!(best <= 1e-9 * scale, "n={n}: λ={l:?} off by {best}");
            }
        }
    }

    #[test]
    fn a_recycled_workspace_gives_what_a_fresh_one_gives() {
        // The spare of a larger model first (it must not be taken), then one of this order,
        // whose contents from another Hamiltonian must not leak into the next compute.
        let mut rng = Rng(78);
        let n = 9;
        let [f1, g1, q1] = rng.hamiltonian_blocks(n);
        let [f2, g2, q2] = rng.hamiltonian_blocks(n);
        SquareReduced::new(n + 1).recycle();
        let mut spare = SquareReduced::reused(n);
        assert_eq!(spare.n, n);
        spare.compute(f1.as_ref(), g1.as_ref(), q1.as_ref()).unwrap();
        let buffer = spare.s.as_ptr();
        spare.recycle();
        let mut reused = SquareReduced::reused(n);
        assert_eq!(reused.s.as_ptr(), buffer, "the spare is taken");
        reused.compute(f2.as_ref(), g2.as_ref(), q2.as_ref()).unwrap();
        let mut fresh = SquareReduced::new(n);
        fresh.compute(f2.as_ref(), g2.as_ref(), q2.as_ref()).unwrap();
        assert_eq!(reused.squares().collect::<Vec<_>>(), fresh.squares().collect::<Vec<_>>());
        assert_eq!(reused.error_bound(), fresh.error_bound());
    }

    #[test]
    fn imaginary_eigenvalues_become_negative_reals() {
        // H of G(s) = 1/(s² + 0.2 s + 1) at γ = 3 < ‖G‖∞ ≈ 5.03: a pair ±jω, ω ≈ 1.
        let (f, g, q) = (
            Mat::from_fn(2, 2, |i, j| [[0.0, 1.0], [-1.0, -0.2]][i][j]),
            Mat::from_fn(2, 2, |i, j| if i == 1 && j == 1 { 1.0 / 3.0 } else { 0.0 }),
            Mat::from_fn(2, 2, |i, j| if i == 0 && j == 0 { -1.0 / 3.0 } else { 0.0 }),
        );
        let mut sr = SquareReduced::new(2);
        sr.compute(f.as_ref(), g.as_ref(), q.as_ref()).unwrap();
        let negatives: Vec<(f64, f64)> = sr.squares().filter(|&(re, _)| re < 0.0).collect();
        assert_eq!(negatives.len(), 2, "{negatives:?}");
        for (re, im) in negatives {
            assert!(im.abs() <= 1e-12, "{re} {im}");
            let w = (-re).sqrt();
            // |G(jω)| = 3 ⇔ (1 − ω²)² + 0.04 ω² = 1/9.
            let r = (1.0 - w * w).powi(2) + 0.04 * w * w - 1.0 / 9.0;
            assert!(r.abs() <= 1e-12, "ω = {w}: residual {r}");
        }
    }
}
