//! Eigenvalues of small dense real matrices: Francis double-shift QR on the upper
//! Hessenberg form, or on a Hessenberg-triangular product (periodic QR), eigenvalues only.
//!
//! For `H` upper Hessenberg, one implicit double-shift QR step with the shifts
//! `σ₁, σ₂` (the eigenvalues of the trailing 2×2 block) replaces
//!
//! ```text
//!   H  ←  Qᵀ H Q,     Q R = (H − σ₁I)(H − σ₂I) = H² − s H + t I,   s = σ₁ + σ₂, t = σ₁σ₂,
//! ```
//!
//! without forming the product: a 3×3 reflector built from the first column
//! `(H² − sH + tI) e₁` creates a bulge that further 3×3 reflectors chase down the
//! subdiagonal (Francis 1961). Subdiagonal entries are set to zero by the conservative
//! criterion of Ahues & Kressner (2004), deflating 1×1 and 2×2 blocks at the bottom of
//! the active window; a 2×2 block's eigenvalues come from its standardised Schur form.
//! Because only eigenvalues are wanted, each step transforms only the active window
//! (rows and columns `l..=i`), which roughly halves the work of a Schur form. This is
//! the small-matrix algorithm of LAPACK (`dlahqr` with `dlanv2`, used by `dhseqr` below
//! order 75), written out here because an eigenvalues-only solve of the orders met in
//! this crate (up to a few hundred) is dominated by fixed costs in general-purpose
//! drivers. The computed eigenvalues are exact for `H + E` with `‖E‖ ≈ ε‖H‖`.
//!
//! The 3×3 reflectors, nearly all of the work, are applied in AVX2 registers where the
//! CPU has them (four columns or rows per instruction), with the scalar loop's
//! operations in the scalar loop's order, so the eigenvalues are bit-identical either way.
//!
//! [`hessenberg_eigenvalues`] works on a Hessenberg matrix in place (e.g. the one of
//! [`crate::freq::HessenbergSystem`], or Van Loan's square-reduced form in
//! [`crate::hamiltonian`]); [`product_eigenvalues`] finds those of a product `S T`
//! (Hessenberg times triangular, from the symplectic URV form of [`crate::urv`]).

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use crate::error::{Error, Result};
use crate::reflector::householder;
use faer::MatRef;

/// Exceptional shifts every `EXCEPTIONAL` iterations without deflation.
const EXCEPTIONAL: usize = 10;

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
fn hessenberg_eigenvalues_in_place(hs: &mut [f64], n: usize, wr: &mut [f64], wi: &mut [f64]) -> Result<()> {
    hessenberg_eigenvalues_with(hs, n, wr, wi, Kernel::detect())
}

/// [`hessenberg_eigenvalues_in_place`] with the given reflector kernel.
fn hessenberg_eigenvalues_with(hs: &mut [f64], n: usize, wr: &mut [f64], wi: &mut [f64], kernel: Kernel) -> Result<()> {
    assert!(hs.len() == n * n && wr.len() == n && wi.len() == n, "shapes");
    zero_below_subdiagonal(hs, n);
    francis_iteration(&mut Single { hs, n }, wr, wi, kernel)
}

/// Sets the entries of the column-major `n × n` matrix `hs` below its subdiagonal to zero.
fn zero_below_subdiagonal(hs: &mut [f64], n: usize) {
    for j in 0..n {
        hs[(j + 2).min(n) + j * n..(j + 1) * n].fill(0.0);
    }
}

/// A matrix the Francis iteration runs on: a Hessenberg matrix ([`Single`]) or the
/// product of a Hessenberg and a triangular factor ([`Product`]).
trait FrancisProblem {
    /// The order `n`.
    fn order(&self) -> usize;
    /// The Hessenberg factor (column-major `n × n`), whose negligible subdiagonal entries
    /// split the problem.
    fn hessenberg(&mut self) -> &mut [f64];
    /// One implicit double-shift step on the window `l..=i` (`i ≥ l + 2`).
    fn step(&mut self, l: usize, i: usize, since_deflation: usize, kernel: Kernel);
    /// The 2×2 block of the matrix (or of the product) at rows and columns `k, k + 1`
    /// of a split-off window, `[[a, b], [c, d]]` (`a` alone for a 1×1 block).
    fn block(&self, k: usize) -> [f64; 4];
}

/// The Francis double-shift iteration on `p` until every 1×1 and 2×2 diagonal block has
/// split off, with the eigenvalues written to `wr`, `wi` (pairs adjacent, positive
/// imaginary part first).
fn francis_iteration(p: &mut impl FrancisProblem, wr: &mut [f64], wi: &mut [f64], kernel: Kernel) -> Result<()> {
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
            p.step(l, iu, since_deflation, kernel);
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

    fn step(&mut self, l: usize, i: usize, since_deflation: usize, kernel: Kernel) {
        double_shift_step(self.hs, self.n, l, i, since_deflation, kernel);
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

/// Eigenvalues of the product `S T` of an upper Hessenberg `s` and an upper triangular
/// `t` (both `n × n`, column-major, contiguous; overwritten, entries outside the two
/// shapes are set to zero first), written to `wr`, `wi` as in [`hessenberg_eigenvalues`],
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
/// Errors: [`Error::Numerical`] as for [`hessenberg_eigenvalues`].
pub fn product_eigenvalues(s: &mut [f64], t: &mut [f64], n: usize, wr: &mut [f64], wi: &mut [f64]) -> Result<()> {
    product_eigenvalues_with(s, t, n, wr, wi, Kernel::detect())
}

/// [`product_eigenvalues`] with the given reflector kernel.
fn product_eigenvalues_with(
    s: &mut [f64],
    t: &mut [f64],
    n: usize,
    wr: &mut [f64],
    wi: &mut [f64],
    kernel: Kernel,
) -> Result<()> {
    assert!(s.len() == n * n && t.len() == n * n && wr.len() == n && wi.len() == n, "shapes");
    zero_below_subdiagonal(s, n);
    for j in 0..n {
        t[j + 1 + j * n..(j + 1) * n].fill(0.0);
    }
    francis_iteration(&mut Product { s, t, n }, wr, wi, kernel)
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

    fn step(&mut self, l: usize, i: usize, since_deflation: usize, kernel: Kernel) {
        let n = self.n;
        let shifts = francis_shifts(|r, c| self.entry(l, r, c), l, i, since_deflation);
        let mut v = shift_vector(|r, c| self.entry(l, r, c), l, shifts);
        let (s, t) = (&mut *self.s, &mut *self.t);
        for k in l..i {
            let nr = 3.min(i - k + 1);
            if k > l {
                for r in 0..nr {
                    v[r] = s[k + r + (k - 1) * n];
                }
            }
            // Q_k: the bulge of S (rows k..k+nr), and the columns k..k+nr of T.
            let (beta, tau) = householder(&mut v[..nr]);
            if k > l {
                s[k + (k - 1) * n] = beta;
                for r in 1..nr {
                    s[k + r + (k - 1) * n] = 0.0;
                }
            }
            let last = k + nr - 1;
            apply_reflector(kernel, s, n, k, Side::Rows(k, i), &v[..nr], tau);
            apply_reflector(kernel, t, n, k, Side::Cols(l, last), &v[..nr], tau);
            // Z_k: make T upper triangular again from the left, column k then k + 1.
            let mut w = [0.0; 3];
            w[..nr].copy_from_slice(&t[k + k * n..k + nr + k * n]);
            let (beta, tau) = householder(&mut w[..nr]);
            t[k + k * n] = beta;
            t[k + 1 + k * n..k + nr + k * n].fill(0.0);
            if nr == 2 {
                apply_reflector(kernel, t, n, k, Side::Rows(k + 1, i), &w[..2], tau);
                apply_reflector(kernel, s, n, k, Side::Cols(l, i), &w[..2], tau);
                continue;
            }
            // Column k + 1 of T through the 3×3 reflector gives the 2×2 one; both then
            // act together on the rest of T's rows and on S's columns.
            let z1 = ([w[1], w[2]], tau);
            reflect3_rows_scalar(t, n, k, (k + 1, k + 1), z1);
            let mut w2 = [t[k + 1 + (k + 1) * n], t[k + 2 + (k + 1) * n]];
            let (beta, tau2) = householder(&mut w2);
            t[k + 1 + (k + 1) * n] = beta;
            t[k + 2 + (k + 1) * n] = 0.0;
            let z2 = (w2[1], tau2);
            kernel.apply(&REFLECT32_ROWS, t, n, k, (k + 2, i), (z1, z2));
            kernel.apply(&REFLECT32_COLS, s, n, k, (l, (k + 3).min(i)), (z1, z2));
        }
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

/// Where [`apply_reflector`] acts: `Rows(j0, j1)` — from the left on rows `k..k+len`,
/// columns `j0..=j1`; `Cols(r0, r1)` — from the right on columns `k..k+len`, rows `r0..=r1`.
#[derive(Clone, Copy)]
enum Side {
    Rows(usize, usize),
    Cols(usize, usize),
}

/// Applies the 2×2 or 3×3 reflector `I − τ w wᵀ`, `w = (1, v[1..])`, at offset `k`.
fn apply_reflector(kernel: Kernel, hs: &mut [f64], n: usize, k: usize, side: Side, v: &[f64], tau: f64) {
    match (side, v.len()) {
        (Side::Rows(j0, j1), 3) => kernel.apply(&REFLECT3_ROWS, hs, n, k, (j0, j1), ([v[1], v[2]], tau)),
        (Side::Cols(r0, r1), 3) => kernel.apply(&REFLECT3_COLS, hs, n, k, (r0, r1), ([v[1], v[2]], tau)),
        (Side::Rows(j0, j1), 2) => reflect2_rows(hs, n, k, (j0, j1), v[1], tau),
        (Side::Cols(r0, r1), 2) => reflect2_cols(hs, n, k, (r0, r1), v[1], tau),
        _ => unreachable!("reflectors of order 2 or 3"),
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

/// The two shifts `(rt1r, rt1i, rt2r, rt2i)` of a double-shift step on the window
/// `l..=i` of the matrix with entries `h(r, c)`: the eigenvalues of the trailing 2×2
/// block, or (after `EXCEPTIONAL` steps without deflation) LAPACK's exceptional ones.
fn francis_shifts(h: impl Fn(usize, usize) -> f64, l: usize, i: usize, since_deflation: usize) -> [f64; 4] {
    const DAT1: f64 = 0.75;
    const DAT2: f64 = -0.4375;
    let (h11, h12, h21, h22) = if since_deflation % (2 * EXCEPTIONAL) == 0 {
        let s = h(i, i - 1).abs() + h(i - 1, i - 2).abs();
        (DAT1 * s + h(i, i), DAT2 * s, s, DAT1 * s + h(i, i))
    } else if since_deflation % EXCEPTIONAL == 0 {
        let s = h(l + 1, l).abs() + h(l + 2, l + 1).abs();
        (DAT1 * s + h(l, l), DAT2 * s, s, DAT1 * s + h(l, l))
    } else {
        (h(i - 1, i - 1), h(i - 1, i), h(i, i - 1), h(i, i))
    };
    let s = h11.abs() + h12.abs() + h21.abs() + h22.abs();
    if s == 0.0 {
        return [0.0; 4];
    }
    let (h11, h12, h21, h22) = (h11 / s, h12 / s, h21 / s, h22 / s);
    let tr = 0.5 * (h11 + h22);
    let det = (h11 - tr) * (h22 - tr) - h12 * h21;
    let rtdisc = det.abs().sqrt();
    if det >= 0.0 {
        [tr * s, rtdisc * s, tr * s, -rtdisc * s]
    } else {
        // Two real shifts: use the one closer to h22 twice.
        let (a, b) = (tr + rtdisc, tr - rtdisc);
        let r = if (a - h22).abs() <= (b - h22).abs() { a } else { b } * s;
        [r, 0.0, r, 0.0]
    }
}

/// The first column `(H − σ₁I)(H − σ₂I) e_m` (rows `m..m+3`) of the shift polynomial,
/// scaled to unit 1-norm, from the entries `h(r, c)` and the shifts of [`francis_shifts`].
/// The differences `h(m, m) − σ` are formed first (LAPACK `dlahqr`), so shifts close to
/// an eigenvalue cluster do not cancel catastrophically as the expanded `H² − sH + tI` would.
fn shift_vector(h: impl Fn(usize, usize) -> f64, m: usize, [rt1r, rt1i, rt2r, rt2i]: [f64; 4]) -> [f64; 3] {
    let h21s = h(m + 1, m);
    let s = (h(m, m) - rt2r).abs() + rt2i.abs() + h21s.abs();
    let h21s = h21s / s;
    let v = [
        h21s * h(m, m + 1) + (h(m, m) - rt1r) * ((h(m, m) - rt2r) / s) - rt1i * (rt2i / s),
        h21s * (h(m, m) + h(m + 1, m + 1) - rt1r - rt2r),
        h21s * h(m + 2, m + 1),
    ];
    let s = v[0].abs() + v[1].abs() + v[2].abs();
    [v[0] / s, v[1] / s, v[2] / s]
}

/// One implicit double-shift QR step on the window `l..=i` (`i ≥ l + 2`).
fn double_shift_step(hs: &mut [f64], n: usize, l: usize, i: usize, since_deflation: usize, kernel: Kernel) {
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
    // Chase the bulge down to row i (only the window l..=i is transformed).
    for k in m..i {
        let nr = 3.min(i - k + 1);
        if k > m {
            for r in 0..nr {
                v[r] = at!(k + r, k - 1);
            }
        }
        let (beta, tau) = householder(&mut v[..nr]);
        if k > m {
            at!(k, k - 1) = beta;
            at!(k + 1, k - 1) = 0.0;
            if k + 2 < i + 1 {
                at!(k + 2, k - 1) = 0.0;
            }
        } else if m > l {
            at!(k, k - 1) *= 1.0 - tau;
        }
        apply_reflector(kernel, hs, n, k, Side::Rows(k, i), &v[..nr], tau);
        apply_reflector(kernel, hs, n, k, Side::Cols(l, (k + 3).min(i)), &v[..nr], tau);
    }
}

/// How the 3×3 reflectors of a bulge chase are applied: plain scalar loops, or AVX2
/// registers with the same operations in the same order (no FMA contraction), so both
/// give bit-identical eigenvalues (up to the sign of zeros).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kernel {
    Scalar,
    #[cfg(target_arch = "x86_64")]
    Avx2,
}

impl Kernel {
    /// The fastest kernel this CPU runs.
    fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return Kernel::Avx2;
        }
        Kernel::Scalar
    }

    /// Runs `kernels` (the scalar or the AVX2 one) on the window `range` of the
    /// column-major `n × n` matrix `hs` at offset `k` (`k + 2 < n`, `range.1 < n`).
    fn apply<R>(self, kernels: &Kernels<R>, hs: &mut [f64], n: usize, k: usize, range: (usize, usize), r: R) {
        assert!(k + 2 < n && range.1 < n && hs.len() == n * n, "reflector window");
        match self {
            Kernel::Scalar => (kernels.scalar)(hs, n, k, range, r),
            // SAFETY: `Avx2` is only made by `detect` after the CPU check; the window was
            // checked above.
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => unsafe { (kernels.avx2)(hs, n, k, range, r) },
        }
    }
}

/// A 3×3 reflector `I − τ w wᵀ`, `w = (1, v₂, v₃)`, as `([v₂, v₃], τ)`.
type Reflector3 = ([f64; 2], f64);
/// A 2×2 reflector `I − τ w wᵀ`, `w = (1, w₂)`, as `(w₂, τ)`.
type Reflector2 = (f64, f64);

/// The scalar and AVX2 versions of one reflector kernel `(hs, n, k, range, reflector)`.
struct Kernels<R> {
    scalar: fn(&mut [f64], usize, usize, (usize, usize), R),
    #[cfg(target_arch = "x86_64")]
    avx2: unsafe fn(&mut [f64], usize, usize, (usize, usize), R),
}

/// `H ← P H`, `P` a 3×3 reflector on rows `k..k+3`, columns `range` (inclusive).
const REFLECT3_ROWS: Kernels<Reflector3> = Kernels {
    scalar: reflect3_rows_scalar,
    #[cfg(target_arch = "x86_64")]
    avx2: reflect3_rows_avx2,
};
/// `H ← H P`, `P` a 3×3 reflector on columns `k..k+3`, rows `range` (inclusive).
const REFLECT3_COLS: Kernels<Reflector3> = Kernels {
    scalar: reflect3_cols_scalar,
    #[cfg(target_arch = "x86_64")]
    avx2: reflect3_cols_avx2,
};
/// `H ← Z₂ Z₁ H` ([`reflect32_rows_scalar`]).
const REFLECT32_ROWS: Kernels<(Reflector3, Reflector2)> = Kernels {
    scalar: reflect32_rows_scalar,
    #[cfg(target_arch = "x86_64")]
    avx2: reflect32_rows_avx2,
};
/// `H ← H Z₁ Z₂` ([`reflect32_cols_scalar`]).
const REFLECT32_COLS: Kernels<(Reflector3, Reflector2)> = Kernels {
    scalar: reflect32_cols_scalar,
    #[cfg(target_arch = "x86_64")]
    avx2: reflect32_cols_avx2,
};

/// `H ← Z₂ Z₁ H` on rows `k..k+3`, columns `j0..=j1`: `Z₁` the 3×3 reflector
/// `(v = (v₂, v₃), τ₁)` on rows `k..k+3`, then `Z₂` the 2×2 reflector `(w₂, τ₂)` on rows
/// `k+1, k+2` (one pass over the columns).
fn reflect32_rows_scalar(
    hs: &mut [f64],
    n: usize,
    k: usize,
    (j0, j1): (usize, usize),
    (z1, z2): (Reflector3, Reflector2),
) {
    let ([v2, v3], t1) = z1;
    let (w2, u1) = z2;
    let (t2, t3, u2) = (t1 * v2, t1 * v3, u1 * w2);
    for j in j0..=j1 {
        let x = &mut hs[k + j * n..k + j * n + 3];
        let sum = x[0] + v2 * x[1] + v3 * x[2];
        x[0] -= sum * t1;
        x[1] -= sum * t2;
        x[2] -= sum * t3;
        let sum = x[1] + w2 * x[2];
        x[1] -= sum * u1;
        x[2] -= sum * u2;
    }
}

/// `H ← H Z₁ Z₂` on columns `k..k+3`, rows `r0..=r1` (the reflectors of [`reflect32_rows_scalar`]).
fn reflect32_cols_scalar(
    hs: &mut [f64],
    n: usize,
    k: usize,
    (r0, r1): (usize, usize),
    (z1, z2): (Reflector3, Reflector2),
) {
    let ([v2, v3], t1) = z1;
    let (w2, u1) = z2;
    let (t2, t3, u2) = (t1 * v2, t1 * v3, u1 * w2);
    let (c0, rest) = hs[k * n..(k + 3) * n].split_at_mut(n);
    let (c1, c2) = rest.split_at_mut(n);
    for r in r0..=r1 {
        let sum = c0[r] + v2 * c1[r] + v3 * c2[r];
        c0[r] -= sum * t1;
        let (x1, x2) = (c1[r] - sum * t2, c2[r] - sum * t3);
        let sum = x1 + w2 * x2;
        c1[r] = x1 - sum * u1;
        c2[r] = x2 - sum * u2;
    }
}

/// [`reflect32_cols_scalar`] in AVX2 registers, four rows at a time (same operations,
/// same order).
///
/// # Safety
/// The CPU must support AVX2; `k + 2 < n`, `r1 < n` and `hs.len() = n²`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn reflect32_cols_avx2(
    hs: &mut [f64],
    n: usize,
    k: usize,
    (r0, r1): (usize, usize),
    (z1, z2): (Reflector3, Reflector2),
) {
    use std::arch::x86_64::*;
    let ([v2, v3], t1) = z1;
    let (w2, u1) = z2;
    let (t2, t3, u2) = (t1 * v2, t1 * v3, u1 * w2);
    let p = hs.as_mut_ptr();
    // SAFETY (whole body): every pointer is `p + r + j·n` with `r ≤ r1 < n`, `j ≤ k + 2 < n`.
    unsafe {
        let (c0, c1, c2) = (p.add(k * n), p.add((k + 1) * n), p.add((k + 2) * n));
        let [vv2, vv3, tt1, tt2, tt3, ww2, uu1, uu2] = [v2, v3, t1, t2, t3, w2, u1, u2].map(|x| _mm256_set1_pd(x));
        let end = r1 + 1;
        let mut r = r0;
        while r + 4 <= end {
            let (x0, x1, x2) = (_mm256_loadu_pd(c0.add(r)), _mm256_loadu_pd(c1.add(r)), _mm256_loadu_pd(c2.add(r)));
            let sum = _mm256_add_pd(_mm256_add_pd(x0, _mm256_mul_pd(vv2, x1)), _mm256_mul_pd(vv3, x2));
            _mm256_storeu_pd(c0.add(r), _mm256_sub_pd(x0, _mm256_mul_pd(sum, tt1)));
            let (x1, x2) = (_mm256_sub_pd(x1, _mm256_mul_pd(sum, tt2)), _mm256_sub_pd(x2, _mm256_mul_pd(sum, tt3)));
            let sum = _mm256_add_pd(x1, _mm256_mul_pd(ww2, x2));
            _mm256_storeu_pd(c1.add(r), _mm256_sub_pd(x1, _mm256_mul_pd(sum, uu1)));
            _mm256_storeu_pd(c2.add(r), _mm256_sub_pd(x2, _mm256_mul_pd(sum, uu2)));
            r += 4;
        }
        if r < end {
            reflect32_cols_scalar(hs, n, k, (r, r1), (z1, z2));
        }
    }
}

/// [`REFLECT3_ROWS`] with scalar loops (also the reference the AVX2 kernel matches).
fn reflect3_rows_scalar(hs: &mut [f64], n: usize, k: usize, (j0, j1): (usize, usize), ([v2, v3], t1): Reflector3) {
    let (t2, t3) = (t1 * v2, t1 * v3);
    for j in j0..=j1 {
        let x = &mut hs[k + j * n..k + j * n + 3];
        let sum = x[0] + v2 * x[1] + v3 * x[2];
        x[0] -= sum * t1;
        x[1] -= sum * t2;
        x[2] -= sum * t3;
    }
}

/// [`REFLECT3_COLS`] with scalar loops.
fn reflect3_cols_scalar(hs: &mut [f64], n: usize, k: usize, (r0, r1): (usize, usize), ([v2, v3], t1): Reflector3) {
    let (t2, t3) = (t1 * v2, t1 * v3);
    let (c0, rest) = hs[k * n..(k + 3) * n].split_at_mut(n);
    let (c1, c2) = rest.split_at_mut(n);
    for r in r0..=r1 {
        let sum = c0[r] + v2 * c1[r] + v3 * c2[r];
        c0[r] -= sum * t1;
        c1[r] -= sum * t2;
        c2[r] -= sum * t3;
    }
}

/// `x_c − (wᵀx_c) t` for four column triples `x_c = (x₀, x₁, x₂, 0)`: the sums come
/// from horizontal adds as `(w₀x₀ + w₁x₁) + (w₂x₂ + 0)`, the scalar association of
/// `x₀ + v₂x₁ + v₃x₂` for `w = (1, v₂, v₃, 0)` (and of `x₁ + w₂x₂` for `w = (0, 1, w₂, 0)`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn reflect_column_triples(
    x: [std::arch::x86_64::__m256d; 4],
    w: std::arch::x86_64::__m256d,
    t: std::arch::x86_64::__m256d,
) -> [std::arch::x86_64::__m256d; 4] {
    use std::arch::x86_64::*;
    // hadd: [w·x of columns 0, 1 (first two lanes) | (last two lanes)], likewise 2, 3.
    let h01 = _mm256_hadd_pd(_mm256_mul_pd(x[0], w), _mm256_mul_pd(x[1], w));
    let h23 = _mm256_hadd_pd(_mm256_mul_pd(x[2], w), _mm256_mul_pd(x[3], w));
    let sums = _mm256_add_pd(_mm256_permute2f128_pd(h01, h23, 0x20), _mm256_permute2f128_pd(h01, h23, 0x31));
    let s = [
        _mm256_permute4x64_pd(sums, 0x00),
        _mm256_permute4x64_pd(sums, 0x55),
        _mm256_permute4x64_pd(sums, 0xAA),
        _mm256_permute4x64_pd(sums, 0xFF),
    ];
    [0, 1, 2, 3].map(|c| _mm256_sub_pd(x[c], _mm256_mul_pd(s[c], t)))
}

/// [`reflect32_rows_scalar`] in AVX2 registers, four columns at a time (the two reflectors in
/// turn on each column triple while it is in registers).
///
/// # Safety
/// The CPU must support AVX2; `k + 2 < n`, `j1 < n` and `hs.len() = n²`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn reflect32_rows_avx2(
    hs: &mut [f64],
    n: usize,
    k: usize,
    (j0, j1): (usize, usize),
    (z1, z2): (Reflector3, Reflector2),
) {
    use std::arch::x86_64::*;
    let ([v2, v3], t1) = z1;
    let (w2, u1) = z2;
    let p = hs.as_mut_ptr();
    // SAFETY (whole body): as in `reflect3_rows_avx2`.
    unsafe {
        let mask = _mm256_setr_epi64x(-1, -1, -1, 0);
        let (w, t) = (_mm256_setr_pd(1.0, v2, v3, 0.0), _mm256_setr_pd(t1, t1 * v2, t1 * v3, 0.0));
        let (w_2, u) = (_mm256_setr_pd(0.0, 1.0, w2, 0.0), _mm256_setr_pd(0.0, u1, u1 * w2, 0.0));
        let mut j = j0;
        while j + 4 <= j1 + 1 {
            let at = |c: usize| p.add(k + (j + c) * n);
            let x = [0, 1, 2, 3].map(|c| _mm256_maskload_pd(at(c), mask));
            let x = reflect_column_triples(reflect_column_triples(x, w, t), w_2, u);
            for c in 0..4 {
                _mm256_maskstore_pd(at(c), mask, x[c]);
            }
            j += 4;
        }
        if j <= j1 {
            reflect32_rows_scalar(hs, n, k, (j, j1), (z1, z2));
        }
    }
}

/// [`reflect3_rows_scalar`] in AVX2 registers, four columns at a time: each column's
/// three rows are one masked load, the four sums `x₀ + v₂x₁ + v₃x₂` come from
/// horizontal adds (the scalar association).
///
/// # Safety
/// The CPU must support AVX2; `k + 2 < n`, `j1 < n` and `hs.len() = n²`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn reflect3_rows_avx2(hs: &mut [f64], n: usize, k: usize, (j0, j1): (usize, usize), ([v2, v3], t1): Reflector3) {
    use std::arch::x86_64::*;
    let (t2, t3) = (t1 * v2, t1 * v3);
    let p = hs.as_mut_ptr();
    // SAFETY (whole body): every pointer is `p + r + j·n` with `r ≤ k + 2 < n`,
    // `j ≤ j1 < n`; masked lanes (row k + 3) are neither read nor written.
    unsafe {
        let mask = _mm256_setr_epi64x(-1, -1, -1, 0);
        let w = _mm256_setr_pd(1.0, v2, v3, 0.0);
        let t = _mm256_setr_pd(t1, t2, t3, 0.0);
        let mut j = j0;
        while j + 4 <= j1 + 1 {
            let at = |c: usize| p.add(k + (j + c) * n);
            let x = [
                _mm256_maskload_pd(at(0), mask),
                _mm256_maskload_pd(at(1), mask),
                _mm256_maskload_pd(at(2), mask),
                _mm256_maskload_pd(at(3), mask),
            ];
            let x = reflect_column_triples(x, w, t);
            for c in 0..4 {
                _mm256_maskstore_pd(at(c), mask, x[c]);
            }
            j += 4;
        }
        if j <= j1 {
            reflect3_rows_scalar(hs, n, k, (j, j1), ([v2, v3], t1));
        }
    }
}

/// [`reflect3_cols_scalar`] in AVX2 registers, four rows at a time.
///
/// # Safety
/// The CPU must support AVX2; `k + 2 < n`, `r1 < n` and `hs.len() = n²`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn reflect3_cols_avx2(hs: &mut [f64], n: usize, k: usize, (r0, r1): (usize, usize), ([v2, v3], t1): Reflector3) {
    use std::arch::x86_64::*;
    let (t2, t3) = (t1 * v2, t1 * v3);
    let p = hs.as_mut_ptr();
    // SAFETY (whole body): every pointer is `p + r + j·n` with `r ≤ r1 < n`, `j ≤ k + 2 < n`.
    unsafe {
        let (c0, c1, c2) = (p.add(k * n), p.add((k + 1) * n), p.add((k + 2) * n));
        let (vv2, vv3) = (_mm256_set1_pd(v2), _mm256_set1_pd(v3));
        let (tt1, tt2, tt3) = (_mm256_set1_pd(t1), _mm256_set1_pd(t2), _mm256_set1_pd(t3));
        let end = r1 + 1;
        let mut r = r0;
        while r + 4 <= end {
            let (x0, x1, x2) = (_mm256_loadu_pd(c0.add(r)), _mm256_loadu_pd(c1.add(r)), _mm256_loadu_pd(c2.add(r)));
            let sum = _mm256_add_pd(_mm256_add_pd(x0, _mm256_mul_pd(vv2, x1)), _mm256_mul_pd(vv3, x2));
            _mm256_storeu_pd(c0.add(r), _mm256_sub_pd(x0, _mm256_mul_pd(sum, tt1)));
            _mm256_storeu_pd(c1.add(r), _mm256_sub_pd(x1, _mm256_mul_pd(sum, tt2)));
            _mm256_storeu_pd(c2.add(r), _mm256_sub_pd(x2, _mm256_mul_pd(sum, tt3)));
            r += 4;
        }
        if r < end {
            reflect3_cols_scalar(hs, n, k, (r, r1), ([v2, v3], t1));
        }
    }
}

/// `H ← P H` for the 2×2 reflector `P = I − τ w wᵀ`, `w = (1, v₂)`, on rows `k, k + 1`
/// and columns `j0..=j1` of the column-major `n × n` matrix `hs`.
fn reflect2_rows(hs: &mut [f64], n: usize, k: usize, (j0, j1): (usize, usize), v2: f64, t1: f64) {
    let t2 = t1 * v2;
    for j in j0..=j1 {
        let sum = hs[k + j * n] + v2 * hs[k + 1 + j * n];
        hs[k + j * n] -= sum * t1;
        hs[k + 1 + j * n] -= sum * t2;
    }
}

/// `H ← H P` for the `P` of [`reflect2_rows`] on columns `k, k + 1` and rows `r0..=r1`.
fn reflect2_cols(hs: &mut [f64], n: usize, k: usize, (r0, r1): (usize, usize), v2: f64, t1: f64) {
    let t2 = t1 * v2;
    let (c0, c1) = hs[k * n..(k + 2) * n].split_at_mut(n);
    for r in r0..=r1 {
        let sum = c0[r] + v2 * c1[r];
        c0[r] -= sum * t1;
        c1[r] -= sum * t2;
    }
}

/// Eigenvalues `[(re₁, im₁), (re₂, im₂)]` of the real 2×2 block `[[a, b], [c, d]]`
/// through its standardised Schur form (LAPACK `dlanv2`): a complex pair has equal
/// real parts and `im₁ = −im₂ > 0`; nearly equal real eigenvalues are not turned
/// into a spurious complex pair.
fn standard_2x2(mut a: f64, mut b: f64, mut c: f64, mut d: f64) -> [(f64, f64); 2] {
    const MULTPL: f64 = 4.0;
    let eps = f64::EPSILON;
    if c == 0.0 {
    } else if b == 0.0 {
        std::mem::swap(&mut a, &mut d);
        b = -c;
        c = 0.0;
    } else if a - d == 0.0 && b.signum() != c.signum() {
    } else {
        let temp = a - d;
        let p = 0.5 * temp;
        let bcmax = b.abs().max(c.abs());
        let bcmis = b.abs().min(c.abs()) * b.signum() * c.signum();
        let scale = p.abs().max(bcmax);
        let z = (p / scale) * p + (bcmax / scale) * bcmis;
        if z >= MULTPL * eps {
            // Real eigenvalues.
            let z = p + (scale.sqrt() * z.sqrt()).copysign(p);
            a = d + z;
            d -= (bcmax / z) * bcmis;
            b -= c;
            c = 0.0;
        } else {
            // Complex or nearly equal real eigenvalues: equalise the diagonal.
            let sigma = b + c;
            let tau = sigma.hypot(temp);
            let cs = (0.5 * (1.0 + sigma.abs() / tau)).sqrt();
            let sn = -(p / (tau * cs)) * sigma.signum();
            let (aa, bb) = (a * cs + b * sn, -a * sn + b * cs);
            let (cc, dd) = (c * cs + d * sn, -c * sn + d * cs);
            b = bb * cs + dd * sn;
            c = -aa * sn + cc * cs;
            let mean = 0.5 * ((aa * cs + cc * sn) + (-bb * sn + dd * cs));
            a = mean;
            d = mean;
            if c != 0.0 {
                if b != 0.0 {
                    if b.signum() == c.signum() {
                        // Real eigenvalues after all.
                        let p = (b.abs().sqrt() * c.abs().sqrt()).copysign(c);
                        a = mean + p;
                        d = mean - p;
                        b -= c;
                        c = 0.0;
                    }
                } else {
                    b = -c;
                    c = 0.0;
                }
            }
        }
    }
    if c == 0.0 {
        [(a, 0.0), (d, 0.0)]
    } else {
        let im = b.abs().sqrt() * c.abs().sqrt();
        [(a, im), (d, -im)]
    }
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
            let run = |kernel: Kernel| {
                let (mut sv, mut tv) = (vec![0.0; n * n], vec![0.0; n * n]);
                for j in 0..n {
                    for i in 0..n {
                        (sv[i + j * n], tv[i + j * n]) = (s[(i, j)], t[(i, j)]);
                    }
                }
                let (mut re, mut im) = (vec![0.0; n], vec![0.0; n]);
                product_eigenvalues_with(&mut sv, &mut tv, n, &mut re, &mut im, kernel).unwrap();
                (re, im)
            };
            assert_eq!(run(Kernel::detect()), run(Kernel::Scalar), "n = {n}");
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
                hessenberg_eigenvalues_with(&mut eig.h, n, &mut re, &mut im, Kernel::Scalar).unwrap();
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

    #[test]
    fn two_by_two_blocks_in_standard_form() {
        for (a, b, c, d) in [
            (1.0, 2.0, -3.0, 1.0),
            (1.0, 1e-20, 1.0, 1.0),
            (0.0, 1.0, -1.0, 0.0),
            (2.0, 0.0, 5.0, -1.0),
            (1.0, 4.0, 1.0, 1.0),
            (1e8, 1.0, -1e-8, 1e8),
        ] {
            let [(r1, i1), (r2, i2)] = standard_2x2(a, b, c, d);
            let (tr, det) = (a + d, a * d - b * c);
            let (str_, sdet) = (r1 + r2, if i1 == 0.0 { r1 * r2 } else { r1 * r1 + i1 * i1 });
            let scale = a.abs() + b.abs() + c.abs() + d.abs();
            assert!((tr - str_).abs() <= 1e-14 * scale, "trace {a} {b} {c} {d}");
            assert!((det - sdet).abs() <= 1e-13 * scale * scale, "det {a} {b} {c} {d}");
            assert!(i1 == -i2 && (i1 == 0.0 || r1 == r2));
        }
    }
}
