//! One frequency of a Hessenberg model: factor `sI − H` at a complex point `s` (`jω` for a
//! continuous model, `e^{jωT}` for a discrete one) and solve for all inputs,
//!
//! ```text
//!   P (sI − H) = L U   (L unit lower bidiagonal, U upper triangular),
//!   X = U⁻¹ L⁻¹ P B̃,    G(s) − D = C̃ X,
//! ```
//!
//! by Gaussian elimination with partial pivoting between neighbouring rows (`U` stays
//! upper triangular). The elimination reads row `k + 1` of `−H` only when step `k`
//! needs it (one streaming pass, no copy of `H`) and applies itself to `B̃` on the fly;
//! the back substitution updates all `m` right-hand sides from one pass over `U` (`X`
//! row-major, blocks of four columns per AVX2 register when the CPU has it). `U` and `X`
//! are stored in split real/imaginary arrays so that every loop runs on contiguous
//! memory.

use crate::balance::{binary_exponent, power_of_two};
use crate::error::{Error, Result};
use crate::simd::{self, Simd, WithSimd};
use faer::c64;

/// Scratch space for [`HessenbergSystem::response_into`](super::HessenbergSystem::response_into); reuse it across frequencies.
///
/// Complex numbers are stored as separate real and imaginary arrays so that the inner
/// loops vectorise: `U` is row-major; the solution `X` is row-major too (`n × s` with
/// the row stride `s` = `m` rounded up to a multiple of 4, or 1 for a single input), so
/// that every right-hand side is updated from one load of each `U_ij`.
#[derive(Debug, Clone)]
pub struct FreqWorkspace {
    pub(super) n: usize,
    pub(super) m: usize,
    /// Row stride of `X` and `C̃X` ([`row_stride`]`(m)`); padding columns stay zero.
    pub(super) s: usize,
    /// `U` of the LU factors of `sI − H`, row-major (on and above the diagonal).
    ur: Vec<f64>,
    ui: Vec<f64>,
    /// The multiplier of elimination step `k`.
    lr: Vec<f64>,
    li: Vec<f64>,
    /// `1 / U_kk`.
    dr: Vec<f64>,
    di: Vec<f64>,
    /// Whether rows `k` and `k + 1` were swapped at step `k`.
    swapped: Vec<bool>,
    /// The `n × m` solution `(sI − H)⁻¹ B̃`, row-major with stride `s`.
    xr: Vec<f64>,
    xi: Vec<f64>,
    /// `C̃ X` (`p × m`, row-major with stride `s`), grown on first use.
    pub(super) gr: Vec<f64>,
    pub(super) gi: Vec<f64>,
}

/// Lane count of the unrolled loops (one AVX2 register of `f64`).
const LANES: usize = 4;

/// Rows of `C̃X` that [`FreqWorkspace::output`] forms together.
const OUTPUT_ROWS: usize = 4;

/// Row stride of the right-hand sides for `m` inputs: 1, or `m` rounded up to whole
/// [`LANES`] blocks (zero padding costs less than a scalar remainder loop).
pub(super) fn row_stride(m: usize) -> usize {
    if m <= 1 {
        m
    } else {
        m.div_ceil(LANES) * LANES
    }
}

/// `Σ a_k x_k` for real `a` and complex `x = xr + j xi` (equal lengths).
#[inline(always)]
fn dot_real_complex(a: &[f64], xr: &[f64], xi: &[f64]) -> (f64, f64) {
    let (ac, xrc, xic) = (a.chunks_exact(LANES), xr.chunks_exact(LANES), xi.chunks_exact(LANES));
    let (ta, tr, ti) = (ac.remainder(), xrc.remainder(), xic.remainder());
    let (mut sr, mut si) = ([0.0; LANES], [0.0; LANES]);
    for ((a, xr), xi) in ac.zip(xrc).zip(xic) {
        for l in 0..LANES {
            sr[l] += a[l] * xr[l];
            si[l] += a[l] * xi[l];
        }
    }
    let (mut r, mut i) = (sr.iter().sum::<f64>(), si.iter().sum::<f64>());
    for ((a, xr), xi) in ta.iter().zip(tr).zip(ti) {
        r += a * xr;
        i += a * xi;
    }
    (r, i)
}

/// `Σ a_k x_k` for complex `a = ar + j ai` and `x = xr + j xi` (equal lengths).
#[inline(always)]
fn dot_complex(ar: &[f64], ai: &[f64], xr: &[f64], xi: &[f64]) -> (f64, f64) {
    let (arc, aic, xrc, xic) =
        (ar.chunks_exact(LANES), ai.chunks_exact(LANES), xr.chunks_exact(LANES), xi.chunks_exact(LANES));
    let (tar, tai, txr, txi) = (arc.remainder(), aic.remainder(), xrc.remainder(), xic.remainder());
    // Four independent lane-wise products keep the loop free of shuffles.
    let (mut rr, mut ii, mut ri, mut ir) = ([0.0; LANES], [0.0; LANES], [0.0; LANES], [0.0; LANES]);
    for (((ar, ai), xr), xi) in arc.zip(aic).zip(xrc).zip(xic) {
        for l in 0..LANES {
            rr[l] += ar[l] * xr[l];
            ii[l] += ai[l] * xi[l];
            ri[l] += ar[l] * xi[l];
            ir[l] += ai[l] * xr[l];
        }
    }
    let (mut r, mut i) = (0.0, 0.0);
    for l in 0..LANES {
        r += rr[l] - ii[l];
        i += ri[l] + ir[l];
    }
    for (((ar, ai), xr), xi) in tar.iter().zip(tai).zip(txr).zip(txi) {
        r += ar * xr - ai * xi;
        i += ar * xi + ai * xr;
    }
    (r, i)
}

/// Lane-wise sums of a complex dot product `Σ a·x` as its four real products,
/// `rr = Σ aᵣxᵣ`, `ii = Σ aᵢxᵢ`, `ri = Σ aᵣxᵢ`, `ir = Σ aᵢxᵣ`, so that
/// `Σ a·x = (rr − ii) + j(ri + ir)`: four independent FMA chains per set of sums.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct ComplexSums {
    rr: std::arch::x86_64::__m256d,
    ii: std::arch::x86_64::__m256d,
    ri: std::arch::x86_64::__m256d,
    ir: std::arch::x86_64::__m256d,
}

#[cfg(target_arch = "x86_64")]
impl ComplexSums {
    /// All sums zero.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA (inlined into the `avx2,fma` kernels below).
    #[inline(always)]
    unsafe fn zero() -> Self {
        // SAFETY: AVX (the caller's contract).
        let z = unsafe { std::arch::x86_64::_mm256_setzero_pd() };
        ComplexSums { rr: z, ii: z, ri: z, ir: z }
    }

    /// Adds `a·x` lane by lane (`a = ar + j ai`, `x = xr + j xi`).
    ///
    /// # Safety
    /// As [`ComplexSums::zero`].
    #[inline(always)]
    unsafe fn add(
        &mut self,
        ar: std::arch::x86_64::__m256d,
        ai: std::arch::x86_64::__m256d,
        xr: std::arch::x86_64::__m256d,
        xi: std::arch::x86_64::__m256d,
    ) {
        use std::arch::x86_64::_mm256_fmadd_pd as fmadd;
        // SAFETY: FMA (the caller's contract).
        unsafe {
            self.rr = fmadd(ar, xr, self.rr);
            self.ii = fmadd(ai, xi, self.ii);
            self.ri = fmadd(ar, xi, self.ri);
            self.ir = fmadd(ai, xr, self.ir);
        }
    }

    /// `(Re, Im)` of the two sets together, lane by lane: `((rr₀ + rr₁) − (ii₀ + ii₁),
    /// (ri₀ + ri₁) + (ir₀ + ir₁))`.
    ///
    /// # Safety
    /// As [`ComplexSums::zero`].
    #[inline(always)]
    unsafe fn merge(self, other: Self) -> (std::arch::x86_64::__m256d, std::arch::x86_64::__m256d) {
        use std::arch::x86_64::{_mm256_add_pd as add, _mm256_sub_pd as sub};
        // SAFETY: AVX (the caller's contract).
        unsafe {
            (sub(add(self.rr, other.rr), add(self.ii, other.ii)), add(add(self.ri, other.ri), add(self.ir, other.ir)))
        }
    }
}

/// [`dot_complex`] with explicit AVX2/FMA registers (LLVM's auto-vectoriser picks
/// 128-bit shuffles for the lane-wise loop); eight elements per step into two sets of
/// accumulators, so that the FMA latency does not serialise the short rows.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn dot_complex_avx2(ar: &[f64], ai: &[f64], xr: &[f64], xi: &[f64]) -> (f64, f64) {
    use std::arch::x86_64::{__m256d, _mm256_loadu_pd, _mm256_storeu_pd};
    let len = ar.len();
    assert!(ai.len() == len && xr.len() == len && xi.len() == len);
    /// Four entries from `at` (no closure: one does not inherit the target features).
    #[target_feature(enable = "avx2")]
    #[inline]
    fn load(x: &[f64], at: usize) -> __m256d {
        assert!(at + LANES <= x.len());
        // SAFETY: checked above (unaligned load).
        unsafe { _mm256_loadu_pd(x.as_ptr().add(at)) }
    }
    // SAFETY: AVX2 + FMA (this function's target features).
    let (mut sums0, mut sums1) = unsafe { (ComplexSums::zero(), ComplexSums::zero()) };
    // From the end of the row towards its head: in a back substitution the head holds
    // the unknown solved just before, so it enters the sums last.
    let mut k = len;
    while k >= 2 * LANES {
        k -= 2 * LANES;
        let l = k + LANES;
        // SAFETY: as above.
        unsafe {
            sums0.add(load(ar, k), load(ai, k), load(xr, k), load(xi, k));
            sums1.add(load(ar, l), load(ai, l), load(xr, l), load(xi, l));
        }
    }
    if k >= LANES {
        k -= LANES;
        // SAFETY: as above.
        unsafe { sums0.add(load(ar, k), load(ai, k), load(xr, k), load(xi, k)) };
    }
    let (mut re, mut im) = ([0.0; LANES], [0.0; LANES]);
    // SAFETY: `re` and `im` are writable arrays of four f64 (unaligned store).
    unsafe {
        let (sum_re, sum_im) = sums0.merge(sums1);
        _mm256_storeu_pd(re.as_mut_ptr(), sum_re);
        _mm256_storeu_pd(im.as_mut_ptr(), sum_im);
    }
    let (mut r, mut i) = (re.iter().sum::<f64>(), im.iter().sum::<f64>());
    for t in (0..k).rev() {
        r += ar[t] * xr[t] - ai[t] * xi[t];
        i += ar[t] * xi[t] + ai[t] * xr[t];
    }
    (r, i)
}

/// `1 / z = z̄ / |z|²`, directly while `|z|²` is a normal number (the entries of a
/// balanced `sI − H` are moderate), otherwise by [`recip_scaled`].
#[inline(always)]
fn recip(re: f64, im: f64) -> c64 {
    let norm2 = re * re + im * im;
    if norm2.is_normal() {
        let d = 1.0 / norm2;
        return c64::new(re * d, -im * d);
    }
    recip_scaled(re, im)
}

/// `1 / z = (s z̄) s / |s z|²` with the power of two `s` that brings `max(|Re z|, |Im z|)`
/// near 1 (exact), so that `|z|²` can neither overflow nor underflow (`z = 0`: `∞`/NaN).
#[cold]
fn recip_scaled(re: f64, im: f64) -> c64 {
    let big = re.abs().max(im.abs());
    let s = if big > 0.0 && big.is_finite() { power_of_two(-binary_exponent(big)) } else { 1.0 };
    let (a, b) = (re * s, im * s);
    let d = 1.0 / (a * a + b * b);
    c64::new(a * d * s, -b * d * s)
}

/// Whether the fresh row's entry `f` (real) is larger in magnitude than the pivot `c`:
/// never for `f = 0` (the zero subdiagonal between the diagonal blocks of a block-triangular
/// model), by their squares while both are normal numbers, otherwise by `|f|` and `hypot`.
#[inline(always)]
fn fresh_row_is_larger(f: f64, c: c64) -> bool {
    if f == 0.0 {
        return false;
    }
    let (f2, c2) = (f * f, c.re * c.re + c.im * c.im);
    if f2.is_normal() && c2.is_normal() {
        f2 > c2
    } else {
        f.abs() > c.re.hypot(c.im)
    }
}

/// `y ← f − l x` for real `f` and complex `l`, `x`, `y` in split storage (equal lengths).
#[inline(always)]
fn real_minus_scaled(yr: &mut [f64], yi: &mut [f64], f: &[f64], xr: &[f64], xi: &[f64], l: c64) {
    for ((((yr, yi), f), xr), xi) in yr.iter_mut().zip(yi.iter_mut()).zip(f).zip(xr).zip(xi) {
        *yr = f - (l.re * xr - l.im * xi);
        *yi = -(l.re * xi + l.im * xr);
    }
}

/// `y ← x − l f`, then `x ← f`, for real `f` and complex `l`, `x`, `y` (the swapped
/// elimination step: the fresh row `f` becomes the pivot row).
#[inline(always)]
fn swap_minus_scaled(yr: &mut [f64], yi: &mut [f64], xr: &mut [f64], xi: &mut [f64], f: &[f64], l: c64) {
    for ((((yr, yi), xr), xi), f) in yr.iter_mut().zip(yi.iter_mut()).zip(xr.iter_mut()).zip(xi.iter_mut()).zip(f) {
        *yr = *xr - l.re * f;
        *yi = *xi - l.im * f;
        *xr = *f;
        *xi = 0.0;
    }
}

/// Back substitution `x_i ← (x_i − Σ_{j>i} U_ij x_j) / U_ii` for `X` with row stride
/// `s` (a multiple of [`LANES`]): one pass over `U`, each `U_ij` loaded once per block
/// of four right-hand sides.
#[inline(always)]
fn back_substitute_blocks(
    n: usize,
    s: usize,
    (ur, ui): (&[f64], &[f64]),
    (dr, di): (&[f64], &[f64]),
    xr: &mut [f64],
    xi: &mut [f64],
) {
    for i in (0..n).rev() {
        let (row_r, row_i) = (&ur[i * n..(i + 1) * n], &ui[i * n..(i + 1) * n]);
        let (lo, hi) = (i * s, (i + 1) * s);
        let (xr_i, xr_below) = xr[lo..].split_at_mut(s);
        let (xi_i, xi_below) = xi[lo..].split_at_mut(s);
        debug_assert_eq!(hi - lo, s);
        for q0 in (0..s).step_by(LANES) {
            let (mut sr, mut si) = ([0.0; LANES], [0.0; LANES]);
            for (t, j) in (i + 1..n).enumerate() {
                let (a, b) = (row_r[j], row_i[j]);
                let (yr, yi) = (&xr_below[t * s + q0..t * s + q0 + LANES], &xi_below[t * s + q0..t * s + q0 + LANES]);
                for l in 0..LANES {
                    sr[l] += a * yr[l] - b * yi[l];
                    si[l] += a * yi[l] + b * yr[l];
                }
            }
            let d = c64::new(dr[i], di[i]);
            for l in 0..LANES {
                let (vr, vi) = (xr_i[q0 + l] - sr[l], xi_i[q0 + l] - si[l]);
                xr_i[q0 + l] = vr * d.re - vi * d.im;
                xi_i[q0 + l] = vr * d.im + vi * d.re;
            }
        }
    }
}

/// [`back_substitute_blocks`] with explicit AVX2/FMA registers: per `U_ij` two
/// broadcasts, two loads and four FMAs into two alternating sets of accumulators
/// (eight independent chains hide the FMA latency).
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn back_substitute_blocks_avx2(
    n: usize,
    s: usize,
    (ur, ui): (&[f64], &[f64]),
    (dr, di): (&[f64], &[f64]),
    xr: &mut [f64],
    xi: &mut [f64],
) {
    use std::arch::x86_64::{
        _mm256_fmadd_pd, _mm256_fmsub_pd, _mm256_loadu_pd, _mm256_mul_pd, _mm256_set1_pd, _mm256_storeu_pd,
        _mm256_sub_pd,
    };
    assert!(s % LANES == 0 && ur.len() >= n * n && ui.len() >= n * n);
    assert!(dr.len() >= n && di.len() >= n && xr.len() >= n * s && xi.len() >= n * s);
    let (ur, ui, xr, xi) = (ur.as_ptr(), ui.as_ptr(), xr.as_mut_ptr(), xi.as_mut_ptr());
    for i in (0..n).rev() {
        for q0 in (0..s).step_by(LANES) {
            // SAFETY: all offsets are below n·n (U) and n·s (X), checked by the asserts:
            // j < n, q0 + LANES ≤ s.
            unsafe {
                let (mut sums0, mut sums1) = (ComplexSums::zero(), ComplexSums::zero());
                // j from n − 1 down: x_{i+1}, solved just before, enters the sums last.
                let mut j = n;
                while j >= i + 3 {
                    j -= 2;
                    let (a0, b0) = (_mm256_set1_pd(*ur.add(i * n + j)), _mm256_set1_pd(*ui.add(i * n + j)));
                    let (y0r, y0i) = (_mm256_loadu_pd(xr.add(j * s + q0)), _mm256_loadu_pd(xi.add(j * s + q0)));
                    let (a1, b1) = (_mm256_set1_pd(*ur.add(i * n + j + 1)), _mm256_set1_pd(*ui.add(i * n + j + 1)));
                    let (y1r, y1i) =
                        (_mm256_loadu_pd(xr.add((j + 1) * s + q0)), _mm256_loadu_pd(xi.add((j + 1) * s + q0)));
                    sums0.add(a0, b0, y0r, y0i);
                    sums1.add(a1, b1, y1r, y1i);
                }
                if j == i + 2 {
                    j -= 1;
                    let (a0, b0) = (_mm256_set1_pd(*ur.add(i * n + j)), _mm256_set1_pd(*ui.add(i * n + j)));
                    let (y0r, y0i) = (_mm256_loadu_pd(xr.add(j * s + q0)), _mm256_loadu_pd(xi.add(j * s + q0)));
                    sums0.add(a0, b0, y0r, y0i);
                }
                // Σ U_ij x_j = (rr − ii) + j (ri + ir), summed over both sets.
                let (sr, si) = sums0.merge(sums1);
                let (pr, pi) = (xr.add(i * s + q0), xi.add(i * s + q0));
                let vr = _mm256_sub_pd(_mm256_loadu_pd(pr), sr);
                let vi = _mm256_sub_pd(_mm256_loadu_pd(pi), si);
                let (d_re, d_im) = (_mm256_set1_pd(dr[i]), _mm256_set1_pd(di[i]));
                // (vr + j vi)(d_re + j d_im)
                _mm256_storeu_pd(pr, _mm256_fmsub_pd(vr, d_re, _mm256_mul_pd(vi, d_im)));
                _mm256_storeu_pd(pi, _mm256_fmadd_pd(vr, d_im, _mm256_mul_pd(vi, d_re)));
            }
        }
    }
}

impl FreqWorkspace {
    /// Workspace for a model of order `n` with `m` inputs.
    pub fn new(n: usize, m: usize) -> Self {
        let s = row_stride(m);
        FreqWorkspace {
            n,
            m,
            s,
            ur: vec![0.0; n * n],
            ui: vec![0.0; n * n],
            lr: vec![0.0; n],
            li: vec![0.0; n],
            dr: vec![0.0; n],
            di: vec![0.0; n],
            swapped: vec![false; n],
            xr: vec![0.0; n * s],
            xi: vec![0.0; n * s],
            gr: Vec::new(),
            gi: Vec::new(),
        }
    }

    /// Entry `(i, q)` of the last solution `X = (sI − H)⁻¹ B̃`.
    pub fn solution(&self, i: usize, q: usize) -> c64 {
        debug_assert!(q < self.m);
        c64::new(self.xr[i * self.s + q], self.xi[i * self.s + q])
    }

    /// Solves `(sI − H) y = rhs` in place with the factors of the last
    /// [`HessenbergSystem::response_into`](super::HessenbergSystem::response_into) call.
    pub fn solve_vector(&self, y: &mut [c64]) {
        let n = self.n;
        for k in 0..n.saturating_sub(1) {
            if self.swapped[k] {
                y.swap(k, k + 1);
            }
            let yk = y[k];
            y[k + 1] -= c64::new(self.lr[k], self.li[k]) * yk;
        }
        for i in (0..n).rev() {
            let mut s = y[i];
            let (ur, ui) = (&self.ur[i * n..(i + 1) * n], &self.ui[i * n..(i + 1) * n]);
            for j in i + 1..n {
                s -= c64::new(ur[j], ui[j]) * y[j];
            }
            y[i] = s * c64::new(self.dr[i], self.di[i]);
        }
    }

    /// Solves `(sI − H)ᴴ y = rhs` in place with the factors of the last response call.
    ///
    /// With `sI − H = (M_{n−2} ⋯ M_0)⁻¹ U` (`M_k`: the swap of rows `k, k + 1`, then
    /// `row_{k+1} −= l_k row_k`): `Uᴴ w = rhs` by forward substitution along the rows of `U`,
    /// then `y = M_0ᴴ ⋯ M_{n−2}ᴴ w` (`w_k −= l̄_k w_{k+1}`, then the swap), last step first.
    pub fn solve_adjoint_vector(&self, y: &mut [c64]) {
        let n = self.n;
        for j in 0..n {
            let yj = y[j] * c64::new(self.dr[j], -self.di[j]);
            y[j] = yj;
            let (ur, ui) = (&self.ur[j * n..(j + 1) * n], &self.ui[j * n..(j + 1) * n]);
            for i in j + 1..n {
                y[i] -= c64::new(ur[i], -ui[i]) * yj;
            }
        }
        for k in (0..n.saturating_sub(1)).rev() {
            let next = y[k + 1];
            y[k] -= c64::new(self.lr[k], -self.li[k]) * next;
            if self.swapped[k] {
                y.swap(k, k + 1);
            }
        }
    }

    /// Factors `sI − H` at the point `shift = s`, computes `X = (sI − H)⁻¹ B̃` and writes
    /// `C̃ X` into `gr, gi` (`neg_h_rows`: `−H` row-major; `b_rows`: `B̃` row-major with
    /// stride `s`; `c_rows`: `C̃` row-major, `p` rows), with the AVX2/FMA back substitution
    /// when the CPU has it ([`simd::dispatch`]; same operations, wider registers).
    pub(super) fn factor_and_solve(
        &mut self,
        neg_h_rows: &[f64],
        b_rows: &[f64],
        c_rows: &[f64],
        shift: c64,
    ) -> Result<()> {
        simd::dispatch(FactorAndSolve { ws: self, neg_h_rows, b_rows, c_rows, shift })
    }

    /// Hessenberg LU of `sI − H` (`s = shift`) with partial pivoting between rows `k` and
    /// `k + 1`, applied to `B̃` on the fly (`X ← L⁻¹ P B̃`).
    ///
    /// Row `k + 1` of `sI − H` is read from `−H` when step `k` needs it, so the
    /// elimination is a single streaming pass: without a swap, row `k` (already in
    /// `U`) is the pivot and `row_{k+1} ← f − l row_k`; with a swap the fresh row `f`
    /// becomes row `k` of `U` and `row_{k+1} ← row_k − l f`. (For `s = jω` the real part
    /// adds exact zeros: the continuous responses are those of a purely imaginary shift.)
    #[inline(always)]
    fn factor(&mut self, neg_h_rows: &[f64], b_rows: &[f64], shift: c64) -> Result<()> {
        let (n, s) = (self.n, self.s);
        let (ur, ui) = (&mut self.ur[..n * n], &mut self.ui[..n * n]);
        let (xr, xi) = (&mut self.xr[..n * s], &mut self.xi[..n * s]);
        ur[..n].copy_from_slice(&neg_h_rows[..n]);
        ur[0] += shift.re;
        ui[..n].fill(0.0);
        ui[0] = shift.im;
        xr[..s].copy_from_slice(&b_rows[..s]);
        xi[..s].fill(0.0);
        let singular = || {
            Error::Numerical(if shift.re == 0.0 {
                format!("jω = {}j is an eigenvalue of a", shift.im)
            } else {
                format!("z = {} + {}j is an eigenvalue of a", shift.re, shift.im)
            })
        };
        for k in 0..n - 1 {
            // The fresh row k + 1 of sI − H: f_k = −H_{k+1,k} (real), then columns k + 1...
            let f_k = neg_h_rows[(k + 1) * n + k];
            let f = &neg_h_rows[(k + 1) * n + k + 1..(k + 2) * n];
            let fb = &b_rows[(k + 1) * s..(k + 2) * s];
            let (top_r, bot_r) = ur.split_at_mut((k + 1) * n);
            let (top_i, bot_i) = ui.split_at_mut((k + 1) * n);
            let (rk_r, rk_i) = (&mut top_r[k * n + k..], &mut top_i[k * n + k..]);
            let (rn_r, rn_i) = (&mut bot_r[k + 1..n], &mut bot_i[k + 1..n]);
            let (xk_r, xn_r) = xr[k * s..(k + 2) * s].split_at_mut(s);
            let (xk_i, xn_i) = xi[k * s..(k + 2) * s].split_at_mut(s);
            let c_k = c64::new(rk_r[0], rk_i[0]);
            let swap = fresh_row_is_larger(f_k, c_k);
            self.swapped[k] = swap;
            let l = if swap {
                // f_k ≠ 0 here (it is larger than |c_k|).
                let l = c_k * (1.0 / f_k);
                swap_minus_scaled(rn_r, rn_i, &mut rk_r[1..], &mut rk_i[1..], f, l);
                // The shift s of column k + 1 of f: row_{k+1} −= l s, row_k gains s.
                rn_r[0] -= l.re * shift.re - l.im * shift.im;
                rn_i[0] -= l.re * shift.im + l.im * shift.re;
                rk_r[1] += shift.re;
                rk_i[1] = shift.im;
                (rk_r[0], rk_i[0]) = (f_k, 0.0);
                swap_minus_scaled(xn_r, xn_i, xk_r, xk_i, fb, l);
                l
            } else {
                if c_k == c64::new(0.0, 0.0) {
                    return Err(singular());
                }
                let l = recip(c_k.re, c_k.im) * f_k;
                real_minus_scaled(rn_r, rn_i, f, &rk_r[1..], &rk_i[1..], l);
                rn_r[0] += shift.re;
                rn_i[0] += shift.im;
                real_minus_scaled(xn_r, xn_i, fb, xk_r, xk_i, l);
                l
            };
            (self.lr[k], self.li[k]) = (l.re, l.im);
        }
        let last = n * n - 1;
        if ur[last] == 0.0 && ui[last] == 0.0 {
            return Err(singular());
        }
        Ok(())
    }

    /// `X ← U⁻¹ X` (all right-hand sides in one pass over `U`) and `d_i = 1 / U_ii`.
    #[inline(always)]
    fn back_substitute<S: Simd>(&mut self, _simd: S) {
        let (n, s) = (self.n, self.s);
        let (ur, ui) = (&self.ur[..n * n], &self.ui[..n * n]);
        for i in 0..n {
            (self.dr[i], self.di[i]) = {
                let r = recip(ur[i * n + i], ui[i * n + i]);
                (r.re, r.im)
            };
        }
        let (dr, di) = (&self.dr[..n], &self.di[..n]);
        let (xr, xi) = (&mut self.xr[..n * s], &mut self.xi[..n * s]);
        if s != 1 {
            #[cfg(target_arch = "x86_64")]
            if S::AVX2_FMA {
                // SAFETY: a token with `AVX2_FMA` exists only on a CPU with AVX2 and FMA.
                unsafe { back_substitute_blocks_avx2(n, s, (ur, ui), (dr, di), xr, xi) };
                return;
            }
            back_substitute_blocks(n, s, (ur, ui), (dr, di), xr, xi);
            return;
        }
        // One right-hand side: row-wise dot products, vectorised along the row.
        for i in (0..n).rev() {
            let (row_r, row_i) = (&ur[i * n..(i + 1) * n], &ui[i * n..(i + 1) * n]);
            let (ar, ai) = (&row_r[i + 1..], &row_i[i + 1..]);
            let (br, bi) = (&xr[i + 1..], &xi[i + 1..]);
            #[cfg(target_arch = "x86_64")]
            let (sr, si) = if S::AVX2_FMA {
                // SAFETY: a token with `AVX2_FMA` exists only on a CPU with AVX2 and FMA.
                unsafe { dot_complex_avx2(ar, ai, br, bi) }
            } else {
                dot_complex(ar, ai, br, bi)
            };
            #[cfg(not(target_arch = "x86_64"))]
            let (sr, si) = dot_complex(ar, ai, br, bi);
            let v = c64::new(xr[i] - sr, xi[i] - si) * c64::new(dr[i], di[i]);
            xr[i] = v.re;
            xi[i] = v.im;
        }
    }

    /// `C̃ X` into `gr, gi` (`p × s`, row-major).
    #[inline(always)]
    fn output(&mut self, c_rows: &[f64]) {
        let (n, s) = (self.n, self.s);
        let p = c_rows.len() / n;
        self.gr.resize(p * s, 0.0);
        self.gi.resize(p * s, 0.0);
        let (xr, xi) = (&self.xr[..n * s], &self.xi[..n * s]);
        if s == 1 {
            for r in 0..p {
                (self.gr[r], self.gi[r]) = dot_real_complex(&c_rows[r * n..(r + 1) * n], xr, xi);
            }
            return;
        }
        // Four rows at a time, then one: eight independent sums per entry of X instead of two
        // (each sum still adds its terms in the order of the states, so the values are those
        // of one row at a time).
        let whole = p / OUTPUT_ROWS * OUTPUT_ROWS;
        for r in (0..whole).step_by(OUTPUT_ROWS) {
            output_rows::<OUTPUT_ROWS>(
                n,
                s,
                &c_rows[r * n..],
                (xr, xi),
                (&mut self.gr[r * s..], &mut self.gi[r * s..]),
            );
        }
        for r in whole..p {
            output_rows::<1>(n, s, &c_rows[r * n..], (xr, xi), (&mut self.gr[r * s..], &mut self.gi[r * s..]));
        }
    }
}

/// Rows `0..R` of `C̃ X` (`c`: those rows of `C̃`, row-major, `n` each; `X` row-major with
/// stride `s`, a multiple of [`LANES`]) into `gr`, `gi` (row-major, stride `s`): every entry
/// a sum over the states in their order, `R` rows' sums side by side.
#[inline(always)]
fn output_rows<const R: usize>(
    n: usize,
    s: usize,
    c: &[f64],
    (xr, xi): (&[f64], &[f64]),
    (gr, gi): (&mut [f64], &mut [f64]),
) {
    for q0 in (0..s).step_by(LANES) {
        // Local accumulators: the compiler keeps them in (vector) registers.
        let (mut ar, mut ai) = ([[0.0; LANES]; R], [[0.0; LANES]; R]);
        for (k, (yr, yi)) in xr.chunks_exact(s).zip(xi.chunks_exact(s)).enumerate() {
            let (yr, yi) = (&yr[q0..q0 + LANES], &yi[q0..q0 + LANES]);
            for t in 0..R {
                let ct = c[t * n + k];
                for l in 0..LANES {
                    ar[t][l] += ct * yr[l];
                    ai[t][l] += ct * yi[l];
                }
            }
        }
        for t in 0..R {
            gr[t * s + q0..t * s + q0 + LANES].copy_from_slice(&ar[t]);
            gi[t * s + q0..t * s + q0 + LANES].copy_from_slice(&ai[t]);
        }
    }
}

/// One frequency of [`FreqWorkspace::factor_and_solve`] as a [`WithSimd`] job.
struct FactorAndSolve<'a> {
    ws: &'a mut FreqWorkspace,
    neg_h_rows: &'a [f64],
    b_rows: &'a [f64],
    c_rows: &'a [f64],
    shift: c64,
}

impl WithSimd for FactorAndSolve<'_> {
    type Output = Result<()>;

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> Result<()> {
        let FactorAndSolve { ws, neg_h_rows, b_rows, c_rows, shift } = self;
        ws.factor(neg_h_rows, b_rows, shift)?;
        ws.back_substitute(simd);
        ws.output(c_rows);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::freq::HessenbergSystem;
    use crate::testing::{dense_response_at, random_stable, Rng};
    use faer::linalg::solvers::Solve;
    use faer::Mat;

    /// Every right-hand-side layout (m = 1, padded blocks, two blocks) and tiny orders,
    /// through both kernels (the portable one and, where the CPU has it, AVX2), against
    /// dense complex solves; `solution` and `solve_vector` agree with the dense `X`.
    #[test]
    fn multi_rhs_kernels_match_dense_solves() {
        let mut rng = Rng(11);
        for &(n, m, p) in &[
            (1usize, 1usize, 1usize),
            (1, 7, 2),
            (2, 3, 1),
            (2, 1, 5),
            (3, 7, 3),
            (3, 4, 6),
            (9, 2, 7),
            (17, 7, 1),
            (40, 5, 4),
            (72, 4, 4),
            (72, 8, 3),
        ] {
            let [a, b, c, d] = random_stable(&mut rng, n, m, p, 1e-3);
            let sys = HessenbergSystem::new(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref()).unwrap();
            let kernels: &[bool] = if simd::avx2_fma_available() { &[false, true] } else { &[false] };
            // Imaginary points jω (continuous) and points e^{jθ} of the unit circle (discrete).
            let points = [0.0, 0.37, 2.0, 55.0]
                .map(|w| c64::new(0.0, w))
                .into_iter()
                .chain([0.0, 0.4, 2.0, std::f64::consts::PI].map(|theta: f64| c64::new(theta.cos(), theta.sin())));
            for point in points {
                // Dense reference in the Hessenberg coordinates: X = (sI − H)⁻¹ B̃.
                let z = Mat::<c64>::from_fn(n, n, |i, j| if i == j { point } else { c64::new(0.0, 0.0) })
                    - Mat::<c64>::from_fn(n, n, |i, j| c64::new(sys.h[(i, j)], 0.0));
                let bc = Mat::<c64>::from_fn(n, m, |i, j| c64::new(sys.b[(i, j)], 0.0));
                let x = z.partial_piv_lu().solve(&bc);
                let want = dense_response_at(&a, &b, &c, &d, point);
                for &avx in kernels {
                    let mut ws = sys.workspace();
                    let job = FactorAndSolve {
                        ws: &mut ws,
                        neg_h_rows: &sys.neg_h_rows,
                        b_rows: &sys.b_rows,
                        c_rows: &sys.c_rows,
                        shift: point,
                    };
                    if avx { simd::dispatch(job) } else { simd::scalar(job) }.unwrap();
                    let got_x = Mat::<c64>::from_fn(n, m, |i, q| ws.solution(i, q));
                    let err = (&got_x - &x).norm_l2();
                    assert!(
                        err <= 1e-12 * x.norm_l2(),
                        "X: n={n} m={m} p={p} s={point} avx={avx}: {err:e} of {:e}",
                        x.norm_l2()
                    );
                    let got_g = Mat::<c64>::from_fn(p, m, |r, q| {
                        c64::new(ws.gr[r * ws.s + q] + d[(r, q)], ws.gi[r * ws.s + q])
                    });
                    let err = (&got_g - &want).norm_l2();
                    assert!(
                        err <= 1e-11 * want.norm_l2(),
                        "G: n={n} m={m} p={p} s={point} avx={avx}: {err:e} of {:e}",
                        want.norm_l2()
                    );
                    for q in 0..m {
                        let mut y: Vec<c64> = (0..n).map(|i| bc[(i, q)]).collect();
                        ws.solve_vector(&mut y);
                        for i in 0..n {
                            assert!((y[i] - x[(i, q)]).norm() <= 1e-12 * x.norm_l2());
                        }
                    }
                }
                // The public path (with the CPU dispatch) gives the same G.
                let mut g = Mat::<c64>::zeros(p, m);
                sys.response_at_into(point, &mut sys.workspace(), g.as_mut()).unwrap();
                assert!((&g - &want).norm_l2() <= 1e-11 * want.norm_l2());
            }
        }
    }

    #[test]
    fn solve_vector_reuses_the_factorisation() {
        let mut rng = Rng(3);
        let [a, b, c, d] = random_stable(&mut rng, 12, 2, 2, 1e-2);
        let sys = HessenbergSystem::new(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref()).unwrap();
        let mut ws = sys.workspace();
        let mut g = Mat::<c64>::zeros(2, 2);
        sys.response_into(2.0, &mut ws, g.as_mut()).unwrap();
        let mut y: Vec<c64> = (0..12).map(|i| c64::new(sys.b[(i, 1)], 0.0)).collect();
        ws.solve_vector(&mut y);
        for (i, yi) in y.iter().enumerate() {
            assert!((yi - ws.solution(i, 1)).norm() <= 1e-12 * yi.norm().max(1.0));
        }
    }
}
