//! Batched frequency responses through one Hessenberg reduction.
//!
//! For `G(s) = C (sI − A)⁻¹ B + D` the state matrix is balanced
//! ([`crate::balance`]) and reduced once to upper Hessenberg form by an
//! orthogonal similarity (Householder reflectors: unblocked up to order
//! [`UNBLOCKED_MAX`], faer's blocked reduction beyond),
//!
//! ```text
//!   A = S H S⁻¹ (S = T·Q, T diagonal, Q orthogonal),   G(jω) = C̃ (jωI − H)⁻¹ B̃ + D,
//!   B̃ = S⁻¹ B,  C̃ = C S,
//! ```
//!
//! so that each frequency costs one `O(n²)` LU factorisation of the Hessenberg matrix
//! `jωI − H` (Gaussian elimination with partial pivoting between neighbouring rows;
//! `U` stays upper triangular) and `O(n² m)` triangular solves, instead of the
//! `O(n³)` of a dense solve. The elimination reads row `k + 1` of `−H` only when step
//! `k` needs it (one streaming pass, no copy of `H`) and applies itself to `B̃` on the
//! fly; the back substitution updates all `m` right-hand sides from one pass over `U`
//! (`X` row-major, blocks of four columns per AVX2 register when the CPU has it). `U`
//! and `X` are stored in split real/imaginary arrays so that every loop runs on
//! contiguous memory. With fewer outputs than inputs the sweeps solve the transposed
//! model `G(jω)ᵀ = B̃ᵀ (jωI − Hᵀ)⁻¹ C̃ᵀ + Dᵀ`, whose state matrix `J Hᵀ J` (`J` the
//! flip) is again upper Hessenberg: `min(m, p)` right-hand sides per frequency.
//! σ_max(G(jω)) is `√λ_max` of the small Gram matrix `GᴴG` or `GGᴴ` (Householder
//! tridiagonalisation and implicit QL, [`TopSingular`]).

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use crate::balance::balance;
use crate::error::{Error, Result};
use crate::reflector::{reflect_column, reflect_columns};
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::evd::hessenberg;
use faer::linalg::householder;
use faer::{c64, Conj, Mat, MatMut, MatRef, Par};

/// Checks the shapes and entries of `(A, B, C, D)`; returns `(n, m, p)`.
pub fn check_system(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
    d: MatRef<'_, f64>,
) -> Result<(usize, usize, usize)> {
    let n = a.nrows();
    if a.ncols() != n {
        return Err(Error::input("a", format!("must be square, got {}×{}", a.nrows(), a.ncols())));
    }
    if b.nrows() != n {
        return Err(Error::input("b", format!("must have {n} rows (the order of a), got {}", b.nrows())));
    }
    if c.ncols() != n {
        return Err(Error::input("c", format!("must have {n} columns (the order of a), got {}", c.ncols())));
    }
    let (m, p) = (b.ncols(), c.nrows());
    if d.nrows() != p || d.ncols() != m {
        return Err(Error::input(
            "d",
            format!("must be {p}×{m} (outputs of c × inputs of b), got {}×{}", d.nrows(), d.ncols()),
        ));
    }
    for (name, mat) in [("a", a), ("b", b), ("c", c), ("d", d)] {
        for j in 0..mat.ncols() {
            for i in 0..mat.nrows() {
                let v = mat[(i, j)];
                if !v.is_finite() {
                    return Err(Error::input(name, format!("entry ({i}, {j}) is not finite ({v})")));
                }
            }
        }
    }
    Ok((n, m, p))
}

/// A model in balanced upper Hessenberg coordinates, ready for fast frequency sweeps.
///
/// The fields are read-only results of [`HessenbergSystem::new`] /
/// [`HessenbergSystem::from_balanced`] (row-major copies of `H` and `C̃` are kept
/// for the per-frequency kernel).
#[derive(Debug, Clone)]
pub struct HessenbergSystem {
    /// `H = S⁻¹ A S`, upper Hessenberg (entries below the subdiagonal are zero).
    pub h: Mat<f64>,
    /// `B̃ = S⁻¹ B`.
    pub b: Mat<f64>,
    /// `C̃ = C S`.
    pub c: Mat<f64>,
    /// `D`.
    pub d: Mat<f64>,
    /// `−H`, row-major (`n × n`).
    neg_h_rows: Vec<f64>,
    /// `B̃`, row-major with the zero-padded stride [`row_stride`]`(m)`.
    b_rows: Vec<f64>,
    /// `C̃`, row-major (`p × n`).
    c_rows: Vec<f64>,
}

/// Scratch space for [`HessenbergSystem::response_into`]; reuse it across frequencies.
///
/// Complex numbers are stored as separate real and imaginary arrays so that the inner
/// loops vectorise: `U` is row-major; the solution `X` is row-major too (`n × s` with
/// the row stride `s` = `m` rounded up to a multiple of 4, or 1 for a single input), so
/// that every right-hand side is updated from one load of each `U_ij`.
#[derive(Debug, Clone)]
pub struct FreqWorkspace {
    n: usize,
    m: usize,
    /// Row stride of `X` and `C̃X` ([`row_stride`]`(m)`); padding columns stay zero.
    s: usize,
    /// `U` of the LU factors of `jωI − H`, row-major (on and above the diagonal).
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
    /// The `n × m` solution `(jωI − H)⁻¹ B̃`, row-major with stride `s`.
    xr: Vec<f64>,
    xi: Vec<f64>,
    /// `C̃ X` (`p × m`, row-major with stride `s`), grown on first use.
    gr: Vec<f64>,
    gi: Vec<f64>,
}

/// Lane count of the unrolled loops (one AVX2 register of `f64`).
const LANES: usize = 4;

/// Row stride of the right-hand sides for `m` inputs: 1, or `m` rounded up to whole
/// [`LANES`] blocks (zero padding costs less than a scalar remainder loop).
fn row_stride(m: usize) -> usize {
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
    let load = |x: &[f64], at: usize| -> __m256d {
        debug_assert!(at + LANES <= x.len());
        // SAFETY: `at + LANES ≤ len` at every call below (unaligned load).
        unsafe { _mm256_loadu_pd(x.as_ptr().add(at)) }
    };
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

/// `1 / z` (no overflow protection: the entries of a balanced `jωI − H` are moderate).
#[inline(always)]
fn recip(re: f64, im: f64) -> c64 {
    let d = 1.0 / (re * re + im * im);
    c64::new(re * d, -im * d)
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

    /// Entry `(i, q)` of the last solution `X = (jωI − H)⁻¹ B̃`.
    pub fn solution(&self, i: usize, q: usize) -> c64 {
        debug_assert!(q < self.m);
        c64::new(self.xr[i * self.s + q], self.xi[i * self.s + q])
    }

    /// Solves `(jωI − H) y = rhs` in place with the factors of the last
    /// [`HessenbergSystem::response_into`] call.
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

    /// Factors `jωI − H`, computes `X = (jωI − H)⁻¹ B̃` and writes `C̃ X` into `gr, gi`
    /// (`neg_h_rows`: `−H` row-major; `b_rows`: `B̃` row-major with stride `s`;
    /// `c_rows`: `C̃` row-major, `p` rows).
    ///
    /// Dispatches to an AVX2 build of [`Self::factor_and_solve_generic`] when the CPU
    /// has it (same operations, wider registers).
    fn factor_and_solve(&mut self, neg_h_rows: &[f64], b_rows: &[f64], c_rows: &[f64], omega: f64) -> Result<()> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports AVX2 and FMA (checked just above).
            return unsafe { self.factor_and_solve_avx2(neg_h_rows, b_rows, c_rows, omega) };
        }
        self.factor_and_solve_generic::<false>(neg_h_rows, b_rows, c_rows, omega)
    }

    /// # Safety
    /// The CPU must support AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn factor_and_solve_avx2(
        &mut self,
        neg_h_rows: &[f64],
        b_rows: &[f64],
        c_rows: &[f64],
        omega: f64,
    ) -> Result<()> {
        self.factor_and_solve_generic::<true>(neg_h_rows, b_rows, c_rows, omega)
    }

    /// The kernel; `AVX` selects the explicit AVX2 loops (only instantiated as `true`
    /// inside [`Self::factor_and_solve_avx2`], i.e. after the CPU check).
    #[inline(always)]
    fn factor_and_solve_generic<const AVX: bool>(
        &mut self,
        neg_h_rows: &[f64],
        b_rows: &[f64],
        c_rows: &[f64],
        omega: f64,
    ) -> Result<()> {
        self.factor(neg_h_rows, b_rows, omega)?;
        self.back_substitute::<AVX>();
        self.output(c_rows);
        Ok(())
    }

    /// Hessenberg LU of `jωI − H` with partial pivoting between rows `k` and `k + 1`,
    /// applied to `B̃` on the fly (`X ← L⁻¹ P B̃`).
    ///
    /// Row `k + 1` of `jωI − H` is read from `−H` when step `k` needs it, so the
    /// elimination is a single streaming pass: without a swap, row `k` (already in
    /// `U`) is the pivot and `row_{k+1} ← f − l row_k`; with a swap the fresh row `f`
    /// becomes row `k` of `U` and `row_{k+1} ← row_k − l f`.
    #[inline(always)]
    fn factor(&mut self, neg_h_rows: &[f64], b_rows: &[f64], omega: f64) -> Result<()> {
        let (n, s) = (self.n, self.s);
        let (ur, ui) = (&mut self.ur[..n * n], &mut self.ui[..n * n]);
        let (xr, xi) = (&mut self.xr[..n * s], &mut self.xi[..n * s]);
        ur[..n].copy_from_slice(&neg_h_rows[..n]);
        ui[..n].fill(0.0);
        ui[0] = omega;
        xr[..s].copy_from_slice(&b_rows[..s]);
        xi[..s].fill(0.0);
        let singular = || Error::Numerical(format!("jω = {omega}j is an eigenvalue of a"));
        for k in 0..n - 1 {
            // The fresh row k + 1 of jωI − H: f_k = −H_{k+1,k} (real), then columns k + 1...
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
            let swap = f_k * f_k > c_k.re * c_k.re + c_k.im * c_k.im;
            self.swapped[k] = swap;
            let l = if swap {
                // f_k ≠ 0 here (it is larger than |c_k|).
                let l = c_k * (1.0 / f_k);
                swap_minus_scaled(rn_r, rn_i, &mut rk_r[1..], &mut rk_i[1..], f, l);
                // The jω of column k + 1 of f: row_{k+1} −= l jω, row_k gains jω.
                rn_r[0] += l.im * omega;
                rn_i[0] -= l.re * omega;
                rk_i[1] = omega;
                (rk_r[0], rk_i[0]) = (f_k, 0.0);
                swap_minus_scaled(xn_r, xn_i, xk_r, xk_i, fb, l);
                l
            } else {
                if c_k == c64::new(0.0, 0.0) {
                    return Err(singular());
                }
                let l = recip(c_k.re, c_k.im) * f_k;
                real_minus_scaled(rn_r, rn_i, f, &rk_r[1..], &rk_i[1..], l);
                rn_i[0] += omega;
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
    fn back_substitute<const AVX: bool>(&mut self) {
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
            if AVX {
                // SAFETY: `AVX` is true only after the CPU check of `factor_and_solve`.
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
            let (sr, si) = if AVX {
                // SAFETY: `AVX` is true only after the CPU check of `factor_and_solve`.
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
        for r in 0..p {
            let c = &c_rows[r * n..(r + 1) * n];
            let (gr, gi) = (&mut self.gr[r * s..(r + 1) * s], &mut self.gi[r * s..(r + 1) * s]);
            if s == 1 {
                (gr[0], gi[0]) = dot_real_complex(c, xr, xi);
                continue;
            }
            for q0 in (0..s).step_by(LANES) {
                // Local accumulators: the compiler keeps them in (vector) registers.
                let (mut ar, mut ai) = ([0.0; LANES], [0.0; LANES]);
                for ((&c, yr), yi) in c.iter().zip(xr.chunks_exact(s)).zip(xi.chunks_exact(s)) {
                    let (yr, yi) = (&yr[q0..q0 + LANES], &yi[q0..q0 + LANES]);
                    for l in 0..LANES {
                        ar[l] += c * yr[l];
                        ai[l] += c * yi[l];
                    }
                }
                gr[q0..q0 + LANES].copy_from_slice(&ar);
                gi[q0..q0 + LANES].copy_from_slice(&ai);
            }
        }
    }
}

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
fn reduce_unblocked(mut a: Mat<f64>, mut b: Mat<f64>, mut c: Mat<f64>) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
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
fn reduce_blocked(a: Mat<f64>, b: Mat<f64>, c: Mat<f64>) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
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

impl HessenbergSystem {
    /// Validates, balances and reduces `(A, B, C, D)`.
    pub fn new(a: MatRef<'_, f64>, b: MatRef<'_, f64>, c: MatRef<'_, f64>, d: MatRef<'_, f64>) -> Result<Self> {
        check_system(a, b, c, d)?;
        let bal = balance(a, b, c);
        Ok(Self::from_balanced(bal.a, bal.b, bal.c, d.to_owned()))
    }

    /// Reduces an already validated (and typically balanced) model.
    ///
    /// Up to order [`UNBLOCKED_MAX`] an unblocked Householder reduction
    /// ([`hessenberg_unblocked`], LAPACK `dgehd2`); beyond it faer's blocked one.
    pub fn from_balanced(a: Mat<f64>, b: Mat<f64>, c: Mat<f64>, d: Mat<f64>) -> Self {
        let (h, b, c) = if a.nrows() <= UNBLOCKED_MAX { reduce_unblocked(a, b, c) } else { reduce_blocked(a, b, c) };
        Self::from_hessenberg(h, b, c, d)
    }

    /// Wraps a model whose `h` is already upper Hessenberg (row-major copies for the
    /// per-frequency kernel).
    fn from_hessenberg(h: Mat<f64>, b: Mat<f64>, c: Mat<f64>, d: Mat<f64>) -> Self {
        let n = h.nrows();
        let neg_h_rows = (0..n * n).map(|k| -h[(k / n, k % n)]).collect();
        let c_rows = (0..c.nrows() * n).map(|k| c[(k / n, k % n)]).collect();
        let s = row_stride(b.ncols());
        let b_rows = (0..n * s).map(|k| if k % s < b.ncols() { b[(k / s, k % s)] } else { 0.0 }).collect();
        HessenbergSystem { h, b, c, d, neg_h_rows, b_rows, c_rows }
    }

    /// The transposed model `Gᵀ(s) = B̃ᵀ (sI − Hᵀ)⁻¹ C̃ᵀ + Dᵀ`, again in Hessenberg form.
    ///
    /// With the flip `J` (`J_ij = δ_{i, n−1−j}`), `H' = J Hᵀ J` is upper Hessenberg;
    /// `B' = J C̃ᵀ`, `C' = B̃ᵀ J`, `D' = Dᵀ` give `G'(jω) = G(jω)ᵀ`, so a sweep of the
    /// transposed model solves `p` right-hand sides per frequency instead of `m`.
    pub fn transposed(&self) -> Self {
        let n = self.n_states();
        let flip = |i: usize| n - 1 - i;
        let h = Mat::from_fn(n, n, |i, j| self.h[(flip(j), flip(i))]);
        let b = Mat::from_fn(n, self.n_outputs(), |i, r| self.c[(r, flip(i))]);
        let c = Mat::from_fn(self.n_inputs(), n, |q, j| self.b[(flip(j), q)]);
        Self::from_hessenberg(h, b, c, self.d.transpose().to_owned())
    }

    /// The model itself, or its [`Self::transposed`] one when that has fewer right-hand
    /// sides (`p < m`); the flag says which.
    fn with_fewer_inputs(self) -> (Self, bool) {
        if self.n_outputs() < self.n_inputs() {
            (self.transposed(), true)
        } else {
            (self, false)
        }
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.h.nrows()
    }

    /// Number of inputs.
    pub fn n_inputs(&self) -> usize {
        self.b.ncols()
    }

    /// Number of outputs.
    pub fn n_outputs(&self) -> usize {
        self.c.nrows()
    }

    /// A workspace sized for this model.
    pub fn workspace(&self) -> FreqWorkspace {
        FreqWorkspace::new(self.n_states(), self.n_inputs())
    }

    /// Writes `G(jω)` into `g` (p × m). `ω = ∞` gives `D`.
    ///
    /// Fails with [`Error::Numerical`] if `jω` is an eigenvalue of `A` (a zero pivot).
    pub fn response_into(&self, omega: f64, ws: &mut FreqWorkspace, mut g: MatMut<'_, c64>) -> Result<()> {
        let (n, m, p) = (self.n_states(), self.n_inputs(), self.n_outputs());
        for j in 0..m {
            for i in 0..p {
                g[(i, j)] = c64::new(self.d[(i, j)], 0.0);
            }
        }
        if omega.is_infinite() || n == 0 {
            return Ok(());
        }
        if ws.n != n || ws.m != m {
            *ws = self.workspace();
        }
        ws.factor_and_solve(&self.neg_h_rows, &self.b_rows, &self.c_rows, omega)?;
        let s = ws.s;
        for q in 0..m {
            for r in 0..p {
                g[(r, q)] += c64::new(ws.gr[r * s + q], ws.gi[r * s + q]);
            }
        }
        Ok(())
    }
}

/// Largest singular value (and optionally its vectors) of small complex matrices.
///
/// With `k = min(p, m)`, the `k × k` Gram matrix `M = GᴴG` (or `GGᴴ`) is reduced to a
/// real symmetric tridiagonal `T = Qᴴ M Q` by Householder reflectors (LAPACK `zhetd2`)
/// whose eigenvalues come from the implicit QL iteration with Wilkinson shifts
/// (`tql2`, EISPACK; the rotations are accumulated into `Q` only when vectors are
/// asked for, which leaves the eigenvalues bit-for-bit the same). Both steps are
/// backward stable, so `σ_max = √λ_max(M)` has a relative error of a few ulps (Weyl:
/// the perturbation of `λ_max` is at most `c k ε‖M‖ = c k ε σ_max²`). The vectors
/// satisfy `G v = σ u`. The scratch space is reused across calls.
#[derive(Debug, Clone, Default)]
pub struct TopSingular {
    gram: Vec<c64>,
    q: Vec<c64>,
    /// Diagonal and subdiagonal of the tridiagonal form (`e[k − 1]` is scratch).
    d: Vec<f64>,
    e: Vec<f64>,
    /// Householder scratch (`τ M w`, then the rank-2 update vector).
    work: Vec<c64>,
    /// Left singular vector of the last [`TopSingular::compute`] with `vectors = true`.
    pub u: Vec<c64>,
    /// Right singular vector (`G v = σ u`).
    pub v: Vec<c64>,
}

impl TopSingular {
    /// `σ_max(g)`; with `vectors`, also fills [`Self::u`] and [`Self::v`].
    pub fn compute(&mut self, g: MatRef<'_, c64>, vectors: bool) -> f64 {
        let (p, m) = (g.nrows(), g.ncols());
        let mut scale = 0.0f64;
        for j in 0..m {
            for i in 0..p {
                scale = scale.max(g[(i, j)].re.abs()).max(g[(i, j)].im.abs());
            }
        }
        if vectors {
            self.u.clear();
            self.u.resize(p, c64::new(0.0, 0.0));
            self.v.clear();
            self.v.resize(m, c64::new(0.0, 0.0));
        }
        if scale == 0.0 || !scale.is_finite() {
            return if scale == 0.0 { 0.0 } else { f64::INFINITY };
        }
        let tall = m <= p;
        let k = m.min(p);
        let inv = 1.0 / scale;
        // M = GᴴG (tall) or GGᴴ, of the scaled G, row-major.
        self.gram.clear();
        self.gram.resize(k * k, c64::new(0.0, 0.0));
        for i in 0..k {
            for j in i..k {
                let mut acc = c64::new(0.0, 0.0);
                if tall {
                    for r in 0..p {
                        acc += g[(r, i)].conj() * g[(r, j)];
                    }
                } else {
                    for c in 0..m {
                        acc += g[(i, c)] * g[(j, c)].conj();
                    }
                }
                acc *= inv * inv;
                self.gram[i * k + j] = acc;
                self.gram[j * k + i] = acc.conj();
            }
        }
        self.d.clear();
        self.d.resize(k, 0.0);
        self.e.clear();
        self.e.resize(k, 0.0);
        self.work.resize(k, c64::new(0.0, 0.0));
        let q = if vectors {
            self.q.clear();
            self.q.resize(k * k, c64::new(0.0, 0.0));
            for i in 0..k {
                self.q[i * k + i] = c64::new(1.0, 0.0);
            }
            Some(&mut self.q[..])
        } else {
            None
        };
        let (d, e) = (&mut self.d[..], &mut self.e[..]);
        let q = tridiagonalize(k, &mut self.gram, d, e, &mut self.work, q);
        tridiagonal_ql(k, d, e, q);
        let mut top = 0;
        for i in 1..k {
            if d[i] > d[top] {
                top = i;
            }
        }
        let sigma_scaled = d[top].max(0.0).sqrt();
        let sigma = sigma_scaled * scale;
        if vectors && sigma_scaled > 0.0 {
            let w = 1.0 / sigma_scaled;
            if tall {
                for i in 0..m {
                    self.v[i] = self.q[i * k + top];
                }
                for r in 0..p {
                    let mut acc = c64::new(0.0, 0.0);
                    for c in 0..m {
                        acc += g[(r, c)] * self.v[c];
                    }
                    self.u[r] = acc * (w * inv);
                }
            } else {
                for i in 0..p {
                    self.u[i] = self.q[i * k + top];
                }
                for c in 0..m {
                    let mut acc = c64::new(0.0, 0.0);
                    for r in 0..p {
                        acc += g[(r, c)].conj() * self.u[r];
                    }
                    self.v[c] = acc * (w * inv);
                }
            }
        }
        sigma
    }
}

/// Reduces the Hermitian `k × k` matrix `a` (row-major, both triangles; overwritten) to
/// the real tridiagonal `T = Qᴴ A Q` (diagonal `d`, subdiagonal `e[..k − 1]`) by the
/// reflectors `H_j = I − τ w wᴴ` of LAPACK `zhetd2`/`zlarfg`, `Q = H₀ H₁ ⋯ H_{k−2}`;
/// with `q` (the identity on entry, row-major) also forms `Q` in it and returns it.
fn tridiagonalize<'q>(
    k: usize,
    a: &mut [c64],
    d: &mut [f64],
    e: &mut [f64],
    work: &mut [c64],
    mut q: Option<&'q mut [c64]>,
) -> Option<&'q mut [c64]> {
    let zero = c64::new(0.0, 0.0);
    for j in 0..k.saturating_sub(1) {
        let t = j + 1;
        // Column j below the subdiagonal: x = a[t + 1.., j]; w = [1, x / (α − β)].
        let alpha = a[t * k + j];
        let xnorm2: f64 = (t + 1..k).map(|r| a[r * k + j].norm_sqr()).sum();
        d[j] = a[j * k + j].re;
        if xnorm2 == 0.0 && alpha.im == 0.0 {
            e[j] = alpha.re;
            continue;
        }
        let beta = -(alpha.norm_sqr() + xnorm2).sqrt().copysign(alpha.re);
        let tau = c64::new((beta - alpha.re) / beta, -alpha.im / beta);
        let shift = alpha - beta;
        let scale = shift.conj() * (1.0 / shift.norm_sqr());
        a[t * k + j] = c64::new(1.0, 0.0);
        for r in t + 1..k {
            a[r * k + j] *= scale;
        }
        e[j] = beta;
        // p = τ A₂₂ w, then p ← p − ½ τ (pᴴ w) w, then A₂₂ ← A₂₂ − w pᴴ − p wᴴ.
        let w = |r: usize, a: &[c64]| a[r * k + j];
        let mut dot = zero;
        for r in t..k {
            let mut acc = zero;
            for c in t..k {
                acc += a[r * k + c] * w(c, a);
            }
            work[r] = tau * acc;
            dot += work[r].conj() * w(r, a);
        }
        let coef = tau * dot * (-0.5);
        for r in t..k {
            work[r] += coef * w(r, a);
        }
        for r in t..k {
            let (wr, pr) = (w(r, a), work[r]);
            for c in t..k {
                let (wc, pc) = (w(c, a), work[c]);
                a[r * k + c] -= wr * pc.conj() + pr * wc.conj();
            }
        }
        if let Some(q) = q.as_deref_mut() {
            // Q ← Q H_j = Q − τ (Q w) wᴴ on columns t...
            for r in 0..k {
                let mut acc = zero;
                for c in t..k {
                    acc += q[r * k + c] * w(c, a);
                }
                let acc = acc * tau;
                for c in t..k {
                    q[r * k + c] -= acc * w(c, a).conj();
                }
            }
        }
    }
    if k > 0 {
        d[k - 1] = a[(k - 1) * k + k - 1].re;
    }
    q
}

/// Eigenvalues (into `d`) of the real symmetric tridiagonal `(d, e[..k − 1])` by the
/// implicit QL iteration with Wilkinson shifts (EISPACK `tql2`); each rotation is also
/// applied to the columns of `q` (row-major `k × k`) when given. `e` is destroyed.
fn tridiagonal_ql(k: usize, d: &mut [f64], e: &mut [f64], mut q: Option<&mut [c64]>) {
    if k == 0 {
        return;
    }
    e[k - 1] = 0.0;
    // Global convergence of the Wilkinson-shifted QL is guaranteed; the cap only bounds
    // the work on pathological rounding.
    let mut budget = 30 * k;
    for l in 0..k {
        loop {
            let mut m = l;
            while m + 1 < k {
                let dd = d[m].abs() + d[m + 1].abs();
                if e[m].abs() <= f64::EPSILON * dd {
                    break;
                }
                m += 1;
            }
            if m == l || budget == 0 {
                break;
            }
            budget -= 1;
            let mut g = (d[l + 1] - d[l]) / (2.0 * e[l]);
            let mut r = (g * g + 1.0).sqrt();
            g = d[m] - d[l] + e[l] / (g + r.copysign(g));
            let (mut s, mut c, mut p) = (1.0, 1.0, 0.0);
            let mut underflow = false;
            for i in (l..m).rev() {
                let f = s * e[i];
                let b = c * e[i];
                r = (f * f + g * g).sqrt();
                e[i + 1] = r;
                if r == 0.0 {
                    // f and g underflowed: deflate here (an absolute change far below ε‖T‖).
                    d[i + 1] -= p;
                    e[m] = 0.0;
                    underflow = true;
                    break;
                }
                s = f / r;
                c = g / r;
                g = d[i + 1] - p;
                r = (d[i] - g) * s + 2.0 * c * b;
                p = s * r;
                d[i + 1] = g + p;
                g = c * r - b;
                if let Some(q) = q.as_deref_mut() {
                    for row in q.chunks_exact_mut(k) {
                        let f = row[i + 1];
                        row[i + 1] = row[i] * s + f * c;
                        row[i] = row[i] * c - f * s;
                    }
                }
            }
            if underflow {
                continue;
            }
            d[l] -= p;
            e[l] = g;
            e[m] = 0.0;
        }
    }
}

/// Largest singular value of a complex matrix (see [`TopSingular`]).
pub fn largest_singular_value(g: MatRef<'_, c64>) -> Result<f64> {
    Ok(TopSingular::default().compute(g, false))
}

fn check_omega(omega: &[f64]) -> Result<()> {
    match omega.iter().position(|w| w.is_nan() || *w < 0.0) {
        None => Ok(()),
        Some(i) => Err(Error::input("omega", format!("entry {i} must be ≥ 0 (∞ allowed), got {}", omega[i]))),
    }
}

/// `G(jω_k)` for every `ω_k` of `omega` (rad/s, `≥ 0`, `∞` gives `D`): one p×m matrix each.
///
/// With fewer outputs than inputs the [`HessenbergSystem::transposed`] model is solved.
pub fn frequency_response(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
    d: MatRef<'_, f64>,
    omega: &[f64],
) -> Result<Vec<Mat<c64>>> {
    check_omega(omega)?;
    let (sys, transposed) = HessenbergSystem::new(a, b, c, d)?.with_fewer_inputs();
    let mut ws = sys.workspace();
    let mut g = Mat::<c64>::zeros(sys.n_outputs(), sys.n_inputs());
    omega
        .iter()
        .map(|&w| {
            sys.response_into(w, &mut ws, g.as_mut())?;
            Ok(if transposed { g.transpose().to_owned() } else { g.clone() })
        })
        .collect()
}

/// σ_max(G(jω_k)) for every `ω_k` of `omega`.
pub fn sigma_max(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
    d: MatRef<'_, f64>,
    omega: &[f64],
) -> Result<Vec<f64>> {
    check_omega(omega)?;
    // σ_max(Gᵀ) = σ_max(G): sweep whichever has fewer right-hand sides.
    let (sys, _) = HessenbergSystem::new(a, b, c, d)?.with_fewer_inputs();
    let mut ws = sys.workspace();
    let mut top = TopSingular::default();
    let mut g = Mat::<c64>::zeros(sys.n_outputs(), sys.n_inputs());
    omega
        .iter()
        .map(|&w| {
            sys.response_into(w, &mut ws, g.as_mut())?;
            Ok(top.compute(g.as_ref(), false))
        })
        .collect()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use faer::linalg::solvers::Solve;

    /// SplitMix64: a tiny seeded generator for test inputs.
    pub(crate) struct Rng(pub u64);

    impl Rng {
        pub(crate) fn uniform(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 53) as f64
        }

        pub(crate) fn normal(&mut self) -> f64 {
            let (u1, u2) = (self.uniform().max(1e-300), self.uniform());
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        }

        pub(crate) fn mat(&mut self, r: usize, c: usize) -> Mat<f64> {
            Mat::from_fn(r, c, |_, _| self.normal())
        }
    }

    /// A random stable model in modal form (complex pairs with damping down to `zeta_min`),
    /// hidden by a random similarity.
    pub(crate) fn random_stable(rng: &mut Rng, n: usize, m: usize, p: usize, zeta_min: f64) -> [Mat<f64>; 4] {
        let mut modal = Mat::<f64>::zeros(n, n);
        let mut i = 0;
        while i < n {
            let w = 10f64.powf(3.0 * rng.uniform() - 1.0);
            if i + 1 < n && rng.uniform() < 0.8 {
                let zeta = zeta_min * (0.5f64 / zeta_min).powf(rng.uniform());
                let (re, im) = (-zeta * w, w * (1.0 - zeta * zeta).sqrt());
                modal[(i, i)] = re;
                modal[(i + 1, i + 1)] = re;
                modal[(i, i + 1)] = im;
                modal[(i + 1, i)] = -im;
                i += 2;
            } else {
                modal[(i, i)] = -w;
                i += 1;
            }
        }
        let t = Mat::<f64>::from_fn(n, n, |r, c| if r == c { 1.0 } else { 0.0 })
            + rng.mat(n, n) * faer::Scale(0.3 / (n as f64).sqrt());
        let lu = t.partial_piv_lu();
        let a = lu.solve(&modal * &t);
        [a, rng.mat(n, m), rng.mat(p, n), rng.mat(p, m)]
    }

    fn dense_response(a: &Mat<f64>, b: &Mat<f64>, c: &Mat<f64>, d: &Mat<f64>, w: f64) -> Mat<c64> {
        let n = a.nrows();
        let z = Mat::<c64>::from_fn(n, n, |i, j| {
            c64::new(if i == j { 0.0 } else { -a[(i, j)] }, 0.0)
                + if i == j { c64::new(-a[(i, i)], w) } else { c64::new(0.0, 0.0) }
        });
        let bc = Mat::<c64>::from_fn(n, b.ncols(), |i, j| c64::new(b[(i, j)], 0.0));
        let x = z.partial_piv_lu().solve(&bc);
        Mat::<c64>::from_fn(c.nrows(), b.ncols(), |i, j| {
            let mut s = c64::new(d[(i, j)], 0.0);
            for k in 0..n {
                s += x[(k, j)] * c[(i, k)];
            }
            s
        })
    }

    #[test]
    fn hessenberg_response_matches_dense_solves() {
        let mut rng = Rng(7);
        for &(n, m, p) in &[(1usize, 1usize, 1usize), (2, 2, 1), (5, 3, 2), (20, 2, 4), (60, 4, 3)] {
            let [a, b, c, d] = random_stable(&mut rng, n, m, p, 1e-3);
            let omega = [0.0, 0.3, 1.0, 7.5, 120.0, f64::INFINITY];
            let g = frequency_response(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &omega).unwrap();
            let s = sigma_max(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &omega).unwrap();
            for (k, &w) in omega.iter().enumerate() {
                let want = if w.is_infinite() {
                    Mat::<c64>::from_fn(p, m, |i, j| c64::new(d[(i, j)], 0.0))
                } else {
                    dense_response(&a, &b, &c, &d, w)
                };
                let err = (&g[k] - &want).norm_l2();
                assert!(err <= 1e-9 * want.norm_l2().max(1.0), "n={n} ω={w}: {err} of {}", want.norm_l2());
                let sv = largest_singular_value(want.as_ref()).unwrap();
                assert!((s[k] - sv).abs() <= 1e-9 * sv.max(1.0), "n={n} ω={w}");
            }
        }
    }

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
            let mut kernels: Vec<bool> = vec![false];
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                kernels.push(true);
            }
            for &w in &[0.0, 0.37, 2.0, 55.0] {
                // Dense reference in the Hessenberg coordinates: X = (jωI − H)⁻¹ B̃.
                let z = Mat::<c64>::from_fn(n, n, |i, j| c64::new(-sys.h[(i, j)], if i == j { w } else { 0.0 }));
                let bc = Mat::<c64>::from_fn(n, m, |i, j| c64::new(sys.b[(i, j)], 0.0));
                let x = z.partial_piv_lu().solve(&bc);
                let want = dense_response(&a, &b, &c, &d, w);
                for &avx in &kernels {
                    let mut ws = sys.workspace();
                    if avx {
                        #[cfg(target_arch = "x86_64")]
                        // SAFETY: AVX2 and FMA were detected above.
                        unsafe {
                            ws.factor_and_solve_avx2(&sys.neg_h_rows, &sys.b_rows, &sys.c_rows, w).unwrap()
                        };
                    } else {
                        ws.factor_and_solve_generic::<false>(&sys.neg_h_rows, &sys.b_rows, &sys.c_rows, w).unwrap();
                    }
                    let got_x = Mat::<c64>::from_fn(n, m, |i, q| ws.solution(i, q));
                    let err = (&got_x - &x).norm_l2();
                    assert!(
                        err <= 1e-12 * x.norm_l2(),
                        "X: n={n} m={m} p={p} ω={w} avx={avx}: {err:e} of {:e}",
                        x.norm_l2()
                    );
                    let got_g = Mat::<c64>::from_fn(p, m, |r, q| {
                        c64::new(ws.gr[r * ws.s + q] + d[(r, q)], ws.gi[r * ws.s + q])
                    });
                    let err = (&got_g - &want).norm_l2();
                    assert!(
                        err <= 1e-11 * want.norm_l2(),
                        "G: n={n} m={m} p={p} ω={w} avx={avx}: {err:e} of {:e}",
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
                sys.response_into(w, &mut sys.workspace(), g.as_mut()).unwrap();
                assert!((&g - &want).norm_l2() <= 1e-11 * want.norm_l2());
            }
        }
    }

    #[test]
    fn transposed_model_gives_the_transposed_response() {
        let mut rng = Rng(13);
        for &(n, m, p) in &[(1usize, 3usize, 1usize), (2, 5, 2), (3, 7, 1), (9, 6, 2), (30, 12, 4)] {
            let [a, b, c, d] = random_stable(&mut rng, n, m, p, 1e-3);
            let sys = HessenbergSystem::new(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref()).unwrap();
            let t = sys.transposed();
            assert_eq!((t.n_states(), t.n_inputs(), t.n_outputs()), (n, p, m));
            for j in 0..n {
                for i in j + 2..n {
                    assert_eq!(t.h[(i, j)], 0.0, "J Hᵀ J must be upper Hessenberg");
                }
            }
            let (mut ws, mut tws) = (sys.workspace(), t.workspace());
            let (mut g, mut gt) = (Mat::<c64>::zeros(p, m), Mat::<c64>::zeros(m, p));
            for &w in &[0.0, 0.8, 13.0] {
                sys.response_into(w, &mut ws, g.as_mut()).unwrap();
                t.response_into(w, &mut tws, gt.as_mut()).unwrap();
                let want = dense_response(&a, &b, &c, &d, w);
                assert!((&g - &want).norm_l2() <= 1e-11 * want.norm_l2());
                assert!((gt.transpose() - &want).norm_l2() <= 1e-11 * want.norm_l2());
            }
        }
    }

    /// σ_max and its vectors against faer's SVD: random shapes, a graded matrix (column
    /// scales down to 1e-160) and a repeated top singular value.
    #[test]
    fn top_singular_matches_the_svd() {
        let mut rng = Rng(17);
        let mut cases: Vec<Mat<c64>> = [(1usize, 1usize), (1, 5), (5, 1), (3, 3), (4, 4), (7, 3), (2, 9)]
            .iter()
            .map(|&(p, m)| Mat::from_fn(p, m, |_, _| c64::new(rng.normal(), rng.normal())))
            .collect();
        let scales = [1.0, 1e-8, 1e-160, 0.3];
        cases.push(Mat::from_fn(5, 4, |_, j| c64::new(rng.normal(), rng.normal()) * scales[j]));
        // U diag(2, 2, 1) Vᴴ with unitary U, V from QR of random matrices.
        let q = |rng: &mut Rng| Mat::<c64>::from_fn(3, 3, |_, _| c64::new(rng.normal(), rng.normal())).qr().compute_Q();
        let (u, v) = (q(&mut rng), q(&mut rng));
        let sig = Mat::<c64>::from_fn(3, 3, |i, j| c64::new(if i == j { [2.0, 2.0, 1.0][i] } else { 0.0 }, 0.0));
        cases.push(&u * &sig * v.adjoint());
        let mut top = TopSingular::default();
        for g in &cases {
            let want = g.singular_values().unwrap()[0];
            let got = top.compute(g.as_ref(), true);
            assert!((got - want).abs() <= 1e-14 * want, "{got} vs {want}");
            // G v = σ u with unit vectors.
            let (uu, vv) = (
                Mat::<c64>::from_fn(g.nrows(), 1, |i, _| top.u[i]),
                Mat::<c64>::from_fn(g.ncols(), 1, |i, _| top.v[i]),
            );
            assert!((vv.norm_l2() - 1.0).abs() <= 1e-13);
            assert!((g * &vv - &uu * faer::Scale(c64::new(got, 0.0))).norm_l2() <= 1e-13 * want);
            assert_eq!(top.compute(g.as_ref(), false), got);
        }
    }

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

    /// The top vectors are singular vectors (`Gᴴu = σ v` as well as `G v = σ u`) on wide,
    /// tall, nearly rank-deficient and widely graded matrices of orders up to 8.
    #[test]
    fn top_vectors_are_singular_vectors() {
        let mut rng = Rng(31);
        let mut top = TopSingular::default();
        for trial in 0..60 {
            let (p, m) = (1 + trial % 8, 1 + (trial / 3) % 8);
            let mut g = Mat::from_fn(p, m, |_, _| c64::new(rng.normal(), rng.normal()));
            match trial % 3 {
                // Nearly rank one: a dominant outer product plus 1e-9 noise.
                1 => {
                    let (x, y): (Vec<c64>, Vec<c64>) = (
                        (0..p).map(|_| c64::new(rng.normal(), rng.normal())).collect(),
                        (0..m).map(|_| c64::new(rng.normal(), rng.normal())).collect(),
                    );
                    g = Mat::from_fn(p, m, |i, j| x[i] * y[j] + g[(i, j)] * 1e-9);
                }
                // Columns graded over 60 decades.
                2 => g = Mat::from_fn(p, m, |i, j| g[(i, j)] * 10f64.powi(-(60 * j as i32) / m as i32)),
                _ => {}
            }
            let want = g.singular_values().unwrap()[0];
            let s = top.compute(g.as_ref(), true);
            assert!((s - want).abs() <= 1e-14 * want, "trial {trial}: {s} vs {want}");
            let (u, v) = (Mat::<c64>::from_fn(p, 1, |i, _| top.u[i]), Mat::<c64>::from_fn(m, 1, |i, _| top.v[i]));
            let sc = faer::Scale(c64::new(s, 0.0));
            assert!((g.adjoint() * &u - &v * sc).norm_l2() <= 1e-12 * s, "trial {trial}");
            assert!((&g * &v - &u * sc).norm_l2() <= 1e-12 * s, "trial {trial}");
            assert_eq!(top.compute(g.as_ref(), false), s);
        }
    }

    #[test]
    fn a_workspace_of_another_size_is_resized() {
        let mut rng = Rng(5);
        let [a, b, c, d] = random_stable(&mut rng, 6, 3, 2, 1e-2);
        let sys = HessenbergSystem::new(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref()).unwrap();
        let mut ws = FreqWorkspace::new(2, 1);
        let mut g = Mat::<c64>::zeros(2, 3);
        sys.response_into(1.5, &mut ws, g.as_mut()).unwrap();
        let want = dense_response(&a, &b, &c, &d, 1.5);
        assert!((&g - &want).norm_l2() <= 1e-11 * want.norm_l2());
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

    #[test]
    fn bad_inputs_name_the_argument() {
        let a = Mat::<f64>::zeros(3, 2);
        let ok = Mat::<f64>::zeros(3, 3);
        let b = Mat::<f64>::zeros(3, 1);
        let c = Mat::<f64>::zeros(1, 3);
        let d = Mat::<f64>::zeros(1, 1);
        let e = sigma_max(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &[1.0]).unwrap_err();
        assert!(matches!(e, Error::InvalidInput { argument: "a", .. }));
        let e = sigma_max(ok.as_ref(), c.as_ref(), c.as_ref(), d.as_ref(), &[1.0]).unwrap_err();
        assert!(matches!(e, Error::InvalidInput { argument: "b", .. }));
        let e = sigma_max(ok.as_ref(), b.as_ref(), b.as_ref(), d.as_ref(), &[1.0]).unwrap_err();
        assert!(matches!(e, Error::InvalidInput { argument: "c", .. }));
        let e = sigma_max(ok.as_ref(), b.as_ref(), c.as_ref(), b.as_ref(), &[1.0]).unwrap_err();
        assert!(matches!(e, Error::InvalidInput { argument: "d", .. }));
        let mut bad = ok.clone();
        bad[(1, 2)] = f64::NAN;
        let e = sigma_max(bad.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &[1.0]).unwrap_err();
        assert!(matches!(e, Error::InvalidInput { argument: "a", .. }));
        let e = sigma_max(ok.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &[-1.0]).unwrap_err();
        assert!(matches!(e, Error::InvalidInput { argument: "omega", .. }));
    }
}
