//! Eigenvalues of a real Hamiltonian matrix by the symplectic URV decomposition and the
//! periodic QR algorithm (Benner, Mehrmann & Xu 1998; SLICOT `MB04TS`/`MB03XD`).
//!
//! Any real `2n × 2n` matrix `H` has orthogonal symplectic `U`, `V` (`UJ = JU`,
//! `J = [[0, I], [−I, 0]]`) with
//!
//! ```text
//!   Uᵀ H V = R = ⎡ T   R₁₂ ⎤ ,   T upper triangular,  S upper Hessenberg.
//!                ⎣ 0   Sᵀ  ⎦
//! ```
//!
//! For a Hamiltonian `H` (`H = J Hᵀ J`) also `Vᵀ H U = J Rᵀ J`, so
//! `Uᵀ H² U = R (J Rᵀ J) = [[−T S, ×], [0, −Sᵀ Tᵀ]]`: the eigenvalues of `H` are `±√(−ν)`
//! for the `n` eigenvalues `ν` of the product `S T`, which the periodic QR algorithm
//! ([`crate::eig::product_eigenvalues`]) finds without forming it. The computed `±λ` are
//! exact eigenvalues of `[[0, H + E₁], [H + E₂, 0]]` with `‖Eᵢ‖ ≈ ε‖H‖`: unlike Van Loan's
//! squared spectrum ([`crate::hamiltonian`]) the error does not grow with `‖H‖²`, and
//! unlike an unstructured eigen-solve the spectrum comes out exactly symmetric about the
//! imaginary axis, with a simple imaginary pair `±jω` (a real `ν = ω² > 0`) computed
//! exactly on it.
//!
//! **The reduction** (`MB04TS`), for `i = 0, …, n−1`, each step a product of
//! `diag(P, P)` Householder reflectors and one rotation in the plane `(k, n + k)`, all
//! orthogonal symplectic:
//! - from the left on rows `i..n` and `n+i..2n`: `P_h` zeroes `H[n+i+1.., i]`, a rotation
//!   zeroes `H[n+i, i]` against `H[i, i]`, `P_f` zeroes `H[i+1..n, i]` (column `i` done);
//! - from the right on columns `i+1..n` and `n+i+1..2n`: `P_h` zeroes `H[n+i, i+2..n]`, a
//!   rotation zeroes `H[n+i, i+1]` against `H[n+i, n+i+1]`, `P_f` zeroes
//!   `H[n+i, n+i+2..]` (row `n + i` done).
//!
//! The three transformations of each half-step are known from one column (row) before any
//! other is touched, so they are applied together: a vector pair `(x, y)` (the two halves
//! of a column, or of a row) becomes `x + a_x h + b_x f + δ_x e₀`, `y + a_y h + b_y f + δ_y e₀`,
//! with the coefficients from `hᵀx`, `fᵀx`, `hᵀy`, `fᵀy` (one pass to read, one to write).
//! The work is `80/3 n³` flops, as for the Hessenberg form of `H`, and the periodic QR on
//! order `n` costs about a quarter of the QR on order `2n`. Both half-steps run in AVX2/FMA
//! registers where the CPU has them (plain loops otherwise; the two differ only by the
//! rounding of the fused multiply-adds). Their work per column (row) is short, so what
//! waits between reading and writing it is hidden: the left half-step updates one pair of
//! columns in the loop that reads the next pair, the right one takes twelve rows at a time
//! and computes their coefficients four rows per instruction.

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use crate::eig::product_eigenvalues_with;
use crate::error::Result;
use crate::reflector::householder;
use crate::simd::{self, Simd, WithSimd};
use faer::{c64, MatRef};

thread_local! {
    static SPARE: std::cell::RefCell<Option<UrvEigenvalues>> = const { std::cell::RefCell::new(None) };
}

/// Reusable workspace for the eigenvalues of `2n × 2n` Hamiltonian matrices.
pub struct UrvEigenvalues {
    n: usize,
    /// `H`, reduced in place to `R` (`2n × 2n`, column-major, leading dimension `2n`).
    x: Vec<f64>,
    /// `S` and `T` (`n × n`, column-major).
    s: Vec<f64>,
    t: Vec<f64>,
    /// The Householder vectors `h`, `f` of the current half-step.
    h: Vec<f64>,
    f: Vec<f64>,
    /// Eigenvalues `ν` of `S T`.
    nu_re: Vec<f64>,
    nu_im: Vec<f64>,
    /// The `2n` eigenvalues of `H`.
    re: Vec<f64>,
    im: Vec<f64>,
}

/// The three transformations of a half-step: `P_h`, the rotation `[[c, s], [−s, c]]` on
/// the leading entries of the pair, `P_f`; `hf = hᵀf`.
#[derive(Clone, Copy)]
struct Triple {
    tau_h: f64,
    c: f64,
    s: f64,
    tau_f: f64,
    hf: f64,
}

impl Triple {
    /// `[a_x, b_x, δ_x, a_y, b_y, δ_y]` for the pair `(x, y)` from `hᵀx`, `fᵀx`, `x₀`
    /// and the same of `y`: `P_h` gives `x₁ = x + a_x h`, the rotation changes `x₁[0]` by
    /// `δ_x`, `P_f` adds `b_x f` with `b_x = −τ_f fᵀx₂ = −τ_f (fᵀx + a_x hᵀf + δ_x)`.
    #[inline(always)]
    fn coefficients(&self, [xh, xf, x0]: [f64; 3], [yh, yf, y0]: [f64; 3]) -> [f64; 6] {
        let (ax, ay) = (-self.tau_h * xh, -self.tau_h * yh);
        let (x1, y1) = (x0 + ax, y0 + ay);
        let (x2, y2) = (self.c * x1 + self.s * y1, self.c * y1 - self.s * x1);
        let (dx, dy) = (x2 - x1, y2 - y1);
        let bx = -self.tau_f * (xf + ax * self.hf + dx);
        let by = -self.tau_f * (yf + ay * self.hf + dy);
        [ax, bx, dx, ay, by, dy]
    }
}

/// `(hᵀx, fᵀx)` in four lanes, summed as the AVX2 kernel's lanes are.
#[inline(always)]
fn dot2(h: &[f64], f: &[f64], x: &[f64]) -> (f64, f64) {
    let (mut ah, mut af) = ([0.0f64; 4], [0.0f64; 4]);
    let split = x.len() / 4 * 4;
    for ((hc, fc), xc) in h[..split].chunks_exact(4).zip(f[..split].chunks_exact(4)).zip(x[..split].chunks_exact(4)) {
        for q in 0..4 {
            ah[q] += hc[q] * xc[q];
            af[q] += fc[q] * xc[q];
        }
    }
    let (mut sh, mut sf) = ((ah[0] + ah[1]) + (ah[2] + ah[3]), (af[0] + af[1]) + (af[2] + af[3]));
    for r in split..x.len() {
        sh += h[r] * x[r];
        sf += f[r] * x[r];
    }
    (sh, sf)
}

/// `x ← x + a h + b f`, then `x₀ += δ`.
#[inline(always)]
fn update(x: &mut [f64], [a, b, delta]: [f64; 3], h: &[f64], f: &[f64]) {
    for ((xi, hi), fi) in x.iter_mut().zip(h).zip(f) {
        *xi += a * hi + b * fi;
    }
    x[0] += delta;
}

/// The rotation `(c, s)` with `c a + s b = r = √(a² + b²)`, `c b − s a = 0`.
fn rotation(a: f64, b: f64) -> (f64, f64, f64) {
    let r = a.hypot(b);
    if r == 0.0 {
        (1.0, 0.0, 0.0)
    } else {
        (a / r, b / r, r)
    }
}

/// The left half-step on `P` columns, each the pair `(xs, ys)` of its rows `i..n` and
/// `n+i..2n` (plain loops, or AVX2 registers with fused multiply-adds under an AVX2/FMA
/// token: four rows or entries per instruction, rounding different from the plain loops by
/// the fusion only). Each column's operations are the same whatever `P`; with `P = 2` the
/// dot products of both columns are in flight together (those of one would wait on the
/// latency of their fused multiply-adds).
fn column_pairs<S: Simd, const P: usize>(
    _simd: S,
    h: &[f64],
    f: &[f64],
    pairs: [(&mut [f64], &mut [f64]); P],
    tr: &Triple,
) {
    let len = h.len();
    assert!(f.len() == len && pairs.iter().all(|(x, y)| x.len() == len && y.len() == len), "column pairs");
    #[cfg(target_arch = "x86_64")]
    if S::AVX2_FMA {
        // SAFETY: a token with `AVX2_FMA` exists only on a CPU with AVX2 and FMA; the
        // lengths were checked above.
        unsafe { columns_avx2(h, f, pairs.map(|(x, y)| [x.as_mut_ptr(), y.as_mut_ptr()]), tr) };
        return;
    }
    for (xs, ys) in pairs {
        let (xh, xf) = dot2(h, f, xs);
        let (yh, yf) = dot2(h, f, ys);
        let [ax, bx, dx, ay, by, dy] = tr.coefficients([xh, xf, xs[0]], [yh, yf, ys[0]]);
        update(xs, [ax, bx, dx], h, f);
        update(ys, [ay, by, dy], h, f);
    }
}

/// The right half-step on the rows `start..end` of each range in `ranges` of the row pairs
/// at columns `first_l..` and `first_r..` (`h.len()` each). Under an AVX2/FMA token the
/// whole blocks of eight rows of each range go through [`row_block_avx2`] (fused
/// multiply-adds), the rest through [`plain_rows_avx2`]; otherwise all through plain loops.
#[allow(clippy::too_many_arguments)]
fn row_blocks<S: Simd>(
    _simd: S,
    x: &mut [f64],
    ld: usize,
    ranges: [(usize, usize); 2],
    (first_l, first_r): (usize, usize),
    h: &[f64],
    f: &[f64],
    tr: &Triple,
) {
    let len = h.len();
    assert!(
        f.len() == len
            && ranges.iter().all(|&(_, end)| end <= ld)
            && first_l + len <= first_r
            && (first_r + len) * ld <= x.len(),
        "rows"
    );
    #[cfg(target_arch = "x86_64")]
    if S::AVX2_FMA {
        // The whole blocks of eight rows take the fused kernel (in blocks of twelve while
        // they last), the rest the plain loops.
        let whole = ranges.map(|(start, end)| start + (end - start) / 8 * 8);
        for (&(start, _), stop) in ranges.iter().zip(whole) {
            let mut r = start;
            // SAFETY (each call): the token exists only on a CPU with AVX2 and FMA; the rows
            // lie below end ≤ ld in columns below first_r + len, checked above.
            while r + 12 <= stop {
                unsafe { row_block_avx2::<3>(x, ld, r, (first_l, first_r), h, f, tr) };
                r += 12;
            }
            while r + 8 <= stop {
                unsafe { row_block_avx2::<2>(x, ld, r, (first_l, first_r), h, f, tr) };
                r += 8;
            }
            if r + 4 <= stop {
                unsafe { row_block_avx2::<1>(x, ld, r, (first_l, first_r), h, f, tr) };
            }
        }
        for (start, end) in [(whole[0], ranges[0].1), (whole[1], ranges[1].1)] {
            for r in (start..end).step_by(4) {
                // SAFETY: as above (AVX2).
                unsafe { plain_rows_avx2(x, ld, r, (end - r).min(4), (first_l, first_r), h, f, tr) };
            }
        }
        return;
    }
    for (start, end) in ranges {
        let mut r = start;
        while r + 4 <= end {
            right_rows::<4>(x, ld, r, (first_l, first_r), h, f, tr);
            r += 4;
        }
        while r < end {
            right_rows::<1>(x, ld, r, (first_l, first_r), h, f, tr);
            r += 1;
        }
    }
}

/// Horizontal sum `(v₀ + v₁) + (v₂ + v₃)` (the association of [`dot2`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn hsum(v: std::arch::x86_64::__m256d) -> f64 {
    let a: [f64; 4] = unsafe { std::mem::transmute(v) };
    (a[0] + a[1]) + (a[2] + a[3])
}

/// [`column_pairs`] in AVX2/FMA registers, on the columns' sides `[x, y]`: their dot products
/// in one pass of [`columns_pass_avx2`], their coefficients, and their update in another.
///
/// # Safety
/// The CPU must support AVX2 and FMA; every side holds `h.len()` (= `f.len()`) entries.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn columns_avx2<const P: usize>(h: &[f64], f: &[f64], sides: [[*mut f64; 2]; P], tr: &Triple) {
    let none = [[std::ptr::null_mut(); 2]; P];
    // SAFETY (all three): the caller's contract.
    let sums = unsafe { columns_pass_avx2::<P, true, false>(h, f, sides, none, &[[[0.0; 3]; 2]; P]) };
    let coef = unsafe { coefficients_of(tr, &sums, &sides) };
    unsafe { columns_pass_avx2::<P, false, true>(h, f, none, sides, &coef) };
}

/// The coefficients `[[a, b, δ] of x, [a, b, δ] of y]` of each column from its dot products
/// `sums` and the leading entries of its sides.
///
/// # Safety
/// Every pointer of `sides` is readable.
#[cfg(target_arch = "x86_64")]
unsafe fn coefficients_of<const P: usize>(
    tr: &Triple,
    sums: &[[f64; 4]; P],
    sides: &[[*mut f64; 2]; P],
) -> [[[f64; 3]; 2]; P] {
    let mut coef = [[[0.0; 3]; 2]; P];
    for c in 0..P {
        let [xs, ys] = sides[c];
        // SAFETY: the caller's contract.
        let (x0, y0) = unsafe { (*xs, *ys) };
        let [ax, bx, dx, ay, by, dy] = tr.coefficients([sums[c][0], sums[c][1], x0], [sums[c][2], sums[c][3], y0]);
        coef[c] = [[ax, bx, dx], [ay, by, dy]];
    }
    coef
}

/// The left half-step on the columns `columns` of `x` (leading dimension `ld`, rows
/// `i..i+len` and `n+i..n+i+len` of each), in pairs through AVX2/FMA registers: every
/// column's operations are those of [`columns_avx2`], but one loop updates a pair while
/// it reads the next one's dot products, so that the latency of the sums and coefficients of
/// a pair (the horizontal sums, then [`Triple::coefficients`]) overlaps that work.
///
/// # Safety
/// The CPU must support AVX2 and FMA; every column lies inside `x`, `n + i + len ≤ ld`, and
/// `h`, `f` have length `len`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn left_columns_avx2(
    x: &mut [f64],
    ld: usize,
    n: usize,
    i: usize,
    columns: &[usize],
    h: &[f64],
    f: &[f64],
    tr: &Triple,
) {
    let len = h.len();
    assert!(f.len() == len && n + i + len <= ld && columns.iter().all(|&j| (j + 1) * ld <= x.len()), "columns");
    let base = x.as_mut_ptr();
    // SAFETY: column j's sides start at j·ld + i and j·ld + n + i, len entries each, inside x.
    let sides = |j: usize| unsafe { [base.add(j * ld + i), base.add(j * ld + n + i)] };
    let pairs: Vec<[[*mut f64; 2]; 2]> = columns.chunks_exact(2).map(|c| [sides(c[0]), sides(c[1])]).collect();
    let none = [[std::ptr::null_mut(); 2]; 2];
    let mut coef = [[[0.0; 3]; 2]; 2];
    if let Some(&first) = pairs.first() {
        // SAFETY (here and below): the pairs' columns as checked above.
        let mut sums = unsafe { columns_pass_avx2::<2, true, false>(h, f, first, none, &coef) };
        for t in 0..pairs.len() {
            coef = unsafe { coefficients_of(tr, &sums, &pairs[t]) };
            sums = match pairs.get(t + 1) {
                Some(&next) => unsafe { columns_pass_avx2::<2, true, true>(h, f, next, pairs[t], &coef) },
                None => unsafe { columns_pass_avx2::<2, false, true>(h, f, none, pairs[t], &coef) },
            };
        }
    }
    if let [.., last] = columns {
        if columns.len() % 2 == 1 {
            // SAFETY: as above.
            unsafe { columns_avx2(h, f, [sides(*last)], tr) };
        }
    }
}

/// One pass over the entries of `P` columns (each the pair of sides `x`, `y`): `read`'s dot
/// products `[hᵀx, fᵀx, hᵀy, fᵀy]` per column (if `READ`; four lanes, horizontal sums
/// `(v₀ + v₁) + (v₂ + v₃)`, then the tail in order) and `write`'s update
/// `x ← x + a h + b f`, `x₀ += δ` with its coefficients `coef` (if `WRITE`). One pass can
/// write some columns while it reads others ([`left_columns_avx2`]).
///
/// # Safety
/// The CPU must support AVX2 and FMA; the used sides hold `h.len()` entries each.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn columns_pass_avx2<const P: usize, const READ: bool, const WRITE: bool>(
    h: &[f64],
    f: &[f64],
    read: [[*mut f64; 2]; P],
    write: [[*mut f64; 2]; P],
    coef: &[[[f64; 3]; 2]; P],
) -> [[f64; 4]; P] {
    use std::arch::x86_64::*;
    let len = h.len();
    let split = len / 4 * 4;
    let (hp, fp) = (h.as_ptr(), f.as_ptr());
    let mut d = [[0.0f64; 4]; P];
    // SAFETY (whole body): every offset is below `len`.
    unsafe {
        let mut acc = [[_mm256_setzero_pd(); 4]; P];
        let (mut va, mut vb) = ([[_mm256_setzero_pd(); 2]; P], [[_mm256_setzero_pd(); 2]; P]);
        if WRITE {
            for c in 0..P {
                for side in 0..2 {
                    va[c][side] = _mm256_set1_pd(coef[c][side][0]);
                    vb[c][side] = _mm256_set1_pd(coef[c][side][1]);
                }
            }
        }
        let mut k = 0;
        while k < split {
            let (hv, fv) = (_mm256_loadu_pd(hp.add(k)), _mm256_loadu_pd(fp.add(k)));
            if READ {
                for c in 0..P {
                    for side in 0..2 {
                        let v = _mm256_loadu_pd(read[c][side].add(k));
                        acc[c][2 * side] = _mm256_fmadd_pd(hv, v, acc[c][2 * side]);
                        acc[c][2 * side + 1] = _mm256_fmadd_pd(fv, v, acc[c][2 * side + 1]);
                    }
                }
            }
            if WRITE {
                for c in 0..P {
                    for side in 0..2 {
                        let x = write[c][side].add(k);
                        _mm256_storeu_pd(
                            x,
                            _mm256_fmadd_pd(vb[c][side], fv, _mm256_fmadd_pd(va[c][side], hv, _mm256_loadu_pd(x))),
                        );
                    }
                }
            }
            k += 4;
        }
        if READ {
            for c in 0..P {
                for q in 0..4 {
                    d[c][q] = hsum(acc[c][q]);
                }
            }
            for r in split..len {
                for c in 0..P {
                    for side in 0..2 {
                        let v = *read[c][side].add(r);
                        d[c][2 * side] = h[r].mul_add(v, d[c][2 * side]);
                        d[c][2 * side + 1] = f[r].mul_add(v, d[c][2 * side + 1]);
                    }
                }
            }
        }
        if WRITE {
            for r in split..len {
                for c in 0..P {
                    for side in 0..2 {
                        let x = write[c][side].add(r);
                        *x = coef[c][side][1].mul_add(f[r], coef[c][side][0].mul_add(h[r], *x));
                    }
                }
            }
            for c in 0..P {
                for side in 0..2 {
                    *write[c][side] += coef[c][side][2];
                }
            }
        }
    }
    d
}

/// [`Triple::coefficients`] on four rows at once, one per lane, with the same unfused
/// operations: `[a_x, b_x, δ_x, a_y, b_y, δ_y]` from `[hᵀx, fᵀx, x₀]` and `[hᵀy, fᵀy, y₀]`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn coefficients_lanes(
    tr: &Triple,
    [xh, xf, x0]: [std::arch::x86_64::__m256d; 3],
    [yh, yf, y0]: [std::arch::x86_64::__m256d; 3],
) -> [std::arch::x86_64::__m256d; 6] {
    use std::arch::x86_64::*;
    let (tau_h, c, s) = (_mm256_set1_pd(-tr.tau_h), _mm256_set1_pd(tr.c), _mm256_set1_pd(tr.s));
    let (tau_f, hf) = (_mm256_set1_pd(-tr.tau_f), _mm256_set1_pd(tr.hf));
    let (ax, ay) = (_mm256_mul_pd(tau_h, xh), _mm256_mul_pd(tau_h, yh));
    let (x1, y1) = (_mm256_add_pd(x0, ax), _mm256_add_pd(y0, ay));
    let x2 = _mm256_add_pd(_mm256_mul_pd(c, x1), _mm256_mul_pd(s, y1));
    let y2 = _mm256_sub_pd(_mm256_mul_pd(c, y1), _mm256_mul_pd(s, x1));
    let (dx, dy) = (_mm256_sub_pd(x2, x1), _mm256_sub_pd(y2, y1));
    let bx = _mm256_mul_pd(tau_f, _mm256_add_pd(_mm256_add_pd(xf, _mm256_mul_pd(ax, hf)), dx));
    let by = _mm256_mul_pd(tau_f, _mm256_add_pd(_mm256_add_pd(yf, _mm256_mul_pd(ay, hf)), dy));
    [ax, bx, dx, ay, by, dy]
}

/// [`right_rows`] on `count ≤ 4` rows in the lanes of one AVX2 register, with its plain
/// (unfused) arithmetic: lane by lane the same operations, so the same results; the lanes
/// beyond `count` are neither read nor written.
///
/// # Safety
/// The CPU must support AVX2; rows `r..r+count` of columns `first_l..first_l+len` and
/// `first_r..first_r+len` lie inside `x`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn plain_rows_avx2(
    x: &mut [f64],
    ld: usize,
    r: usize,
    count: usize,
    (first_l, first_r): (usize, usize),
    h: &[f64],
    f: &[f64],
    tr: &Triple,
) {
    use std::arch::x86_64::*;
    debug_assert!((1..=4).contains(&count));
    let p = x.as_mut_ptr();
    let mask =
        _mm256_setr_epi64x(-i64::from(count > 0), -i64::from(count > 1), -i64::from(count > 2), -i64::from(count > 3));
    // SAFETY (whole body): the unmasked lanes are rows r..r+count of the stated columns.
    unsafe {
        let (mut lh, mut lf, mut rh, mut rf) =
            (_mm256_setzero_pd(), _mm256_setzero_pd(), _mm256_setzero_pd(), _mm256_setzero_pd());
        for k in 0..h.len() {
            let (hk, fk) = (_mm256_set1_pd(h[k]), _mm256_set1_pd(f[k]));
            let cl = _mm256_maskload_pd(p.add((first_l + k) * ld + r), mask);
            let cr = _mm256_maskload_pd(p.add((first_r + k) * ld + r), mask);
            lh = _mm256_add_pd(lh, _mm256_mul_pd(cl, hk));
            lf = _mm256_add_pd(lf, _mm256_mul_pd(cl, fk));
            rh = _mm256_add_pd(rh, _mm256_mul_pd(cr, hk));
            rf = _mm256_add_pd(rf, _mm256_mul_pd(cr, fk));
        }
        let (x0p, y0p) = (p.add(first_l * ld + r), p.add(first_r * ld + r));
        let (x0, y0) = (_mm256_maskload_pd(x0p, mask), _mm256_maskload_pd(y0p, mask));
        let [ax, bx, dx, ay, by, dy] = coefficients_lanes(tr, [lh, lf, x0], [rh, rf, y0]);
        for k in 0..h.len() {
            let (hk, fk) = (_mm256_set1_pd(h[k]), _mm256_set1_pd(f[k]));
            for (xp, a, b) in [(p.add((first_l + k) * ld + r), ax, bx), (p.add((first_r + k) * ld + r), ay, by)] {
                let step = _mm256_add_pd(_mm256_mul_pd(a, hk), _mm256_mul_pd(b, fk));
                _mm256_maskstore_pd(xp, mask, _mm256_add_pd(_mm256_maskload_pd(xp, mask), step));
            }
        }
        _mm256_maskstore_pd(x0p, mask, _mm256_add_pd(_mm256_maskload_pd(x0p, mask), dx));
        _mm256_maskstore_pd(y0p, mask, _mm256_add_pd(_mm256_maskload_pd(y0p, mask), dy));
    }
}

/// [`right_rows`] on `4V` rows in AVX2/FMA registers (`V` vectors of four rows per column
/// and side; `4V` accumulators per side hide the latency of the fused multiply-adds).
///
/// # Safety
/// The CPU must support AVX2 and FMA; rows `r..r+4V` of columns `first_l..first_l+len`
/// and `first_r..first_r+len` lie inside `x`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn row_block_avx2<const V: usize>(
    x: &mut [f64],
    ld: usize,
    r: usize,
    (first_l, first_r): (usize, usize),
    h: &[f64],
    f: &[f64],
    tr: &Triple,
) {
    use std::arch::x86_64::*;
    let p = x.as_mut_ptr();
    // SAFETY (whole body): the offsets are rows r..r+4V of the stated columns.
    unsafe {
        // acc[side][v][0] = Σ_k x h_k, acc[side][v][1] = Σ_k x f_k (side 0: the left
        // columns, 1: the right ones), in the order of k.
        let mut acc = [[[_mm256_setzero_pd(); 2]; V]; 2];
        for k in 0..h.len() {
            let (hk, fk) = (_mm256_set1_pd(h[k]), _mm256_set1_pd(f[k]));
            let columns = [p.add((first_l + k) * ld + r), p.add((first_r + k) * ld + r)];
            for side in 0..2 {
                for v in 0..V {
                    let xv = _mm256_loadu_pd(columns[side].add(4 * v));
                    acc[side][v][0] = _mm256_fmadd_pd(xv, hk, acc[side][v][0]);
                    acc[side][v][1] = _mm256_fmadd_pd(xv, fk, acc[side][v][1]);
                }
            }
        }
        // Per row (lane): the coefficients (a, b) of h, f and δ of its left and right
        // halves, Triple::coefficients lane by lane (the same operations, unfused).
        let zero = [_mm256_setzero_pd(); V];
        let (mut va, mut vb, mut vd) = ([zero; 2], [zero; 2], [zero; 2]);
        for v in 0..V {
            let x0 = _mm256_loadu_pd(p.add(first_l * ld + r + 4 * v));
            let y0 = _mm256_loadu_pd(p.add(first_r * ld + r + 4 * v));
            let [ax, bx, dx, ay, by, dy] =
                coefficients_lanes(tr, [acc[0][v][0], acc[0][v][1], x0], [acc[1][v][0], acc[1][v][1], y0]);
            (va[0][v], vb[0][v], vd[0][v]) = (ax, bx, dx);
            (va[1][v], vb[1][v], vd[1][v]) = (ay, by, dy);
        }
        for k in 0..h.len() {
            let (hk, fk) = (_mm256_set1_pd(h[k]), _mm256_set1_pd(f[k]));
            let columns = [p.add((first_l + k) * ld + r), p.add((first_r + k) * ld + r)];
            for side in 0..2 {
                for v in 0..V {
                    let xp = columns[side].add(4 * v);
                    let xv = _mm256_fmadd_pd(vb[side][v], fk, _mm256_fmadd_pd(va[side][v], hk, _mm256_loadu_pd(xp)));
                    _mm256_storeu_pd(xp, xv);
                }
            }
        }
        for v in 0..V {
            for (side, first) in [first_l, first_r].into_iter().enumerate() {
                let x0 = p.add(first * ld + r + 4 * v);
                _mm256_storeu_pd(x0, _mm256_add_pd(_mm256_loadu_pd(x0), vd[side][v]));
            }
        }
    }
}

impl UrvEigenvalues {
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
        UrvEigenvalues {
            n,
            x: vec![0.0; 4 * n * n],
            s: vec![0.0; n * n],
            t: vec![0.0; n * n],
            h: vec![0.0; n],
            f: vec![0.0; n],
            nu_re: vec![0.0; n],
            nu_im: vec![0.0; n],
            re: vec![0.0; 2 * n],
            im: vec![0.0; 2 * n],
        }
    }

    /// Computes the `2n` eigenvalues of the Hamiltonian `[[f, g], [q, −fᵀ]]` (`n × n`
    /// blocks; `g`, `q` symmetric is assumed, not checked), read by [`Self::pairs`].
    ///
    /// Errors: [`crate::Error::Numerical`] if the periodic QR iteration does not converge.
    pub fn compute(&mut self, f: MatRef<'_, f64>, g: MatRef<'_, f64>, q: MatRef<'_, f64>) -> Result<()> {
        simd::dispatch(UrvJob { urv: self, f, g, q })
    }

    /// [`Self::compute`] with the kernels of the token `simd`.
    fn compute_with<S: Simd>(
        &mut self,
        f: MatRef<'_, f64>,
        g: MatRef<'_, f64>,
        q: MatRef<'_, f64>,
        simd: S,
    ) -> Result<()> {
        let n = self.n;
        assert!(f.nrows() == n && f.ncols() == n && g.nrows() == n && q.nrows() == n, "shapes");
        let ld = 2 * n;
        // Column j of H: f's over q's; column n + j: g's over row j of f, negated.
        let column = |m: MatRef<'_, f64>, j: usize, to: &mut [f64]| match m.col(j).try_as_col_major() {
            Some(c) => to.copy_from_slice(c.as_slice()),
            None => to.iter_mut().enumerate().for_each(|(i, t)| *t = m[(i, j)]),
        };
        for j in 0..n {
            let (upper, lower) = self.x[j * ld..(j + 1) * ld].split_at_mut(n);
            column(f, j, upper);
            column(q, j, lower);
            let (upper, lower) = self.x[(n + j) * ld..(n + j + 1) * ld].split_at_mut(n);
            column(g, j, upper);
            for (i, x) in lower.iter_mut().enumerate() {
                *x = -f[(j, i)];
            }
        }
        self.reduce(simd);
        // T = R₁₁, S = R₂₂ᵀ.
        for j in 0..n {
            for i in 0..n {
                self.t[i + j * n] = self.x[i + j * ld];
                self.s[i + j * n] = self.x[n + j + (n + i) * ld];
            }
        }
        product_eigenvalues_with(&mut self.s, &mut self.t, n, &mut self.nu_re, &mut self.nu_im, simd)?;
        for k in 0..n {
            let lam = c64::new(-self.nu_re[k], -self.nu_im[k]).sqrt();
            (self.re[2 * k], self.im[2 * k]) = (lam.re, lam.im);
            (self.re[2 * k + 1], self.im[2 * k + 1]) = (-lam.re, -lam.im);
        }
        Ok(())
    }

    /// `(re, im)` of the `2n` eigenvalues of the last [`Self::compute`]: each `λ`
    /// (`Re λ ≥ 0`) followed by `−λ`.
    pub fn pairs(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.re.iter().copied().zip(self.im.iter().copied())
    }

    /// The URV reduction of `x`.
    fn reduce<S: Simd>(&mut self, simd: S) {
        for i in 0..self.n {
            self.left_step(i, simd);
            if i + 1 < self.n {
                self.right_step(i, simd);
            }
        }
    }

    /// Column `i`: rows `i..n` and `n+i..2n` from the left.
    fn left_step<S: Simd>(&mut self, i: usize, simd: S) {
        let (n, ld) = (self.n, 2 * self.n);
        let len = n - i;
        let (h, f) = (&mut self.h[..len], &mut self.f[..len]);
        let x = &mut self.x;
        h.copy_from_slice(&x[n + i + i * ld..ld + i * ld]);
        let (beta_h, tau_h) = householder(h);
        h[0] = 1.0;
        let top = &mut x[i + i * ld..n + i * ld];
        let (dh, _) = dot2(h, h, top);
        for (t, hk) in top.iter_mut().zip(h.iter()) {
            *t -= tau_h * dh * hk;
        }
        let (c, s, r) = rotation(top[0], beta_h);
        top[0] = r;
        f.copy_from_slice(top);
        let (beta_f, tau_f) = householder(f);
        f[0] = 1.0;
        top[0] = beta_f;
        top[1..].fill(0.0);
        x[n + i + i * ld..ld + i * ld].fill(0.0);
        let (hf, _) = dot2(h, f, f);
        let tr = Triple { tau_h, c, s, tau_f, hf };
        let columns = (i + 1..n).chain(n..ld);
        #[cfg(target_arch = "x86_64")]
        if S::AVX2_FMA {
            let columns: Vec<usize> = columns.collect();
            // SAFETY: the token exists only on a CPU with AVX2 and FMA; the columns lie in x.
            unsafe { left_columns_avx2(x, ld, n, i, &columns, h, f, &tr) };
            return;
        }
        // Two columns at a time: independent dot products fill the FMA pipelines.
        let mut columns = columns;
        while let Some(j) = columns.next() {
            let Some(j2) = columns.next() else {
                let (upper, lower) = x[j * ld..(j + 1) * ld].split_at_mut(n);
                column_pairs(simd, h, f, [(&mut upper[i..], &mut lower[i..])], &tr);
                break;
            };
            let (head, tail) = x.split_at_mut(j2 * ld);
            let (upper, lower) = head[j * ld..(j + 1) * ld].split_at_mut(n);
            let (upper2, lower2) = tail[..ld].split_at_mut(n);
            let pairs = [(&mut upper[i..], &mut lower[i..]), (&mut upper2[i..], &mut lower2[i..])];
            column_pairs(simd, h, f, pairs, &tr);
        }
    }

    /// Row `n + i`: columns `i+1..n` and `n+i+1..2n` from the right (`i + 1 < n`).
    fn right_step<S: Simd>(&mut self, i: usize, simd: S) {
        let (n, ld) = (self.n, 2 * self.n);
        let len = n - i - 1;
        let pivot = n + i;
        let (first_l, first_r) = (i + 1, n + i + 1);
        let (h, f) = (&mut self.h[..len], &mut self.f[..len]);
        let x = &mut self.x;
        for k in 0..len {
            h[k] = x[pivot + (first_l + k) * ld];
            f[k] = x[pivot + (first_r + k) * ld];
        }
        let (beta_h, tau_h) = householder(h);
        h[0] = 1.0;
        // The pivot row's right half after P_h, then the rotation against β_h.
        let (dh, _) = dot2(h, h, f);
        for (fk, hk) in f.iter_mut().zip(h.iter()) {
            *fk -= tau_h * dh * hk;
        }
        let (c, s, r) = rotation(f[0], beta_h);
        f[0] = r;
        let (beta_f, tau_f) = householder(f);
        f[0] = 1.0;
        let (hf, _) = dot2(h, f, f);
        // From the right the rotation is [[c, −s], [s, c]] on (left, right) entry 0.
        let tr = Triple { tau_h, c, s: -s, tau_f, hf };
        // Pivot row excluded (set below): rows 0..n and n+i+1..2n.
        row_blocks(simd, x, ld, [(0, n), (pivot + 1, ld)], (first_l, first_r), h, f, &tr);
        for k in 0..len {
            x[pivot + (first_l + k) * ld] = 0.0;
            x[pivot + (first_r + k) * ld] = 0.0;
        }
        x[pivot + first_r * ld] = beta_f;
    }
}

/// [`UrvEigenvalues::compute`] as a [`WithSimd`] job.
struct UrvJob<'a, 'm> {
    urv: &'a mut UrvEigenvalues,
    f: MatRef<'m, f64>,
    g: MatRef<'m, f64>,
    q: MatRef<'m, f64>,
}

impl WithSimd for UrvJob<'_, '_> {
    type Output = Result<()>;

    fn with_simd<S: Simd>(self, simd: S) -> Result<()> {
        self.urv.compute_with(self.f, self.g, self.q, simd)
    }
}

/// The right half-step on rows `r..r+W`: the row pairs (columns `first_l..`, columns
/// `first_r..`, `h.len()` each) read once into `W`-wide accumulators, then updated.
#[inline(always)]
fn right_rows<const W: usize>(
    x: &mut [f64],
    ld: usize,
    r: usize,
    (first_l, first_r): (usize, usize),
    h: &[f64],
    f: &[f64],
    tr: &Triple,
) {
    let (mut lh, mut lf, mut rh, mut rf) = ([0.0f64; W], [0.0f64; W], [0.0f64; W], [0.0f64; W]);
    for k in 0..h.len() {
        let (hk, fk) = (h[k], f[k]);
        let cl = &x[(first_l + k) * ld + r..][..W];
        let cr = &x[(first_r + k) * ld + r..][..W];
        for q in 0..W {
            lh[q] += cl[q] * hk;
            lf[q] += cl[q] * fk;
            rh[q] += cr[q] * hk;
            rf[q] += cr[q] * fk;
        }
    }
    let mut coef = [[0.0f64; 6]; W];
    for q in 0..W {
        let (l0, r0) = (x[first_l * ld + r + q], x[first_r * ld + r + q]);
        coef[q] = tr.coefficients([lh[q], lf[q], l0], [rh[q], rf[q], r0]);
    }
    for k in 0..h.len() {
        let (hk, fk) = (h[k], f[k]);
        for q in 0..W {
            let [al, bl, _, ar, br, _] = coef[q];
            x[(first_l + k) * ld + r + q] += al * hk + bl * fk;
            x[(first_r + k) * ld + r + q] += ar * hk + br * fk;
        }
    }
    for q in 0..W {
        x[first_l * ld + r + q] += coef[q][2];
        x[first_r * ld + r + q] += coef[q][5];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Rng;
    use faer::Mat;

    fn hamiltonian(f: &Mat<f64>, g: &Mat<f64>, q: &Mat<f64>) -> Mat<f64> {
        let n = f.nrows();
        Mat::<f64>::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
            (true, true) => f[(i, j)],
            (true, false) => g[(i, j - n)],
            (false, true) => q[(i - n, j)],
            (false, false) => -f[(j - n, i - n)],
        })
    }

    /// Each of `ours` within `tol` of a distinct one of `theirs`.
    fn assert_matched(ours: impl Iterator<Item = (f64, f64)>, mut theirs: Vec<c64>, tol: f64) {
        for (re, im) in ours {
            let z = c64::new(re, im);
            let (k, dist) =
                theirs.iter().enumerate().map(|(k, w)| (k, (w - z).norm())).min_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
            assert!(dist <= tol, "{z:?} off by {dist:e}");
            theirs.swap_remove(k);
        }
        assert!(theirs.is_empty());
    }

    #[test]
    fn plain_and_simd_kernels_agree() {
        // Orders covering the 8- and 4-row blocks and the 4-wide column chunks with tails.
        let mut rng = Rng(8);
        for n in [2usize, 3, 5, 9, 12, 17, 40] {
            let f = rng.mat(n, n);
            let (g0, q0) = (rng.mat(n, n), rng.mat(n, n));
            let (g, q) = (&g0 + g0.transpose(), &q0 + q0.transpose());
            let scale = hamiltonian(&f, &g, &q).norm_l2();
            let mut plain = UrvEigenvalues::new(n);
            plain.compute_with(f.as_ref(), g.as_ref(), q.as_ref(), simd::Scalar).unwrap();
            let mut simd = UrvEigenvalues::new(n);
            simd.compute(f.as_ref(), g.as_ref(), q.as_ref()).unwrap();
            let theirs = simd.pairs().map(|(re, im)| c64::new(re, im)).collect();
            assert_matched(plain.pairs(), theirs, 1e-11 * scale);
        }
    }

    #[test]
    fn two_columns_at_once_are_two_single_calls_bit_for_bit() {
        struct Check;
        impl WithSimd for Check {
            type Output = ();
            fn with_simd<S: Simd>(self, simd: S) {
                let mut rng = Rng(81);
                for len in [1usize, 3, 4, 7, 8, 13, 36] {
                    let mut vector = || (0..len).map(|_| rng.normal()).collect::<Vec<f64>>();
                    let (h, f) = (vector(), vector());
                    let columns = [vector(), vector(), vector(), vector()];
                    let tr = Triple { tau_h: 1.3, c: 0.6, s: 0.8, tau_f: 1.1, hf: 0.2 };
                    let mut single = columns.clone();
                    let [a, b, c, d] = &mut single;
                    column_pairs(simd, &h, &f, [(a, b)], &tr);
                    column_pairs(simd, &h, &f, [(c, d)], &tr);
                    let mut paired = columns.clone();
                    let [a, b, c, d] = &mut paired;
                    column_pairs(simd, &h, &f, [(a, b), (c, d)], &tr);
                    assert_eq!(paired, single, "length {len}");
                }
            }
        }
        simd::dispatch(Check);
        Check.with_simd(simd::Scalar);
    }

    /// A random column-major `ld × cols` matrix, random reflector vectors `h`, `f` of length
    /// `len`, and a triple.
    #[cfg(target_arch = "x86_64")]
    fn random_step(rng: &mut Rng, ld: usize, cols: usize, len: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>, Triple) {
        let x = (0..ld * cols).map(|_| rng.normal()).collect();
        let (h, f) = (0..len).map(|_| (rng.normal(), rng.normal())).unzip();
        (x, h, f, Triple { tau_h: 1.3, c: 0.6, s: 0.8, tau_f: 1.1, hf: 0.2 })
    }

    #[test]
    #[cfg(target_arch = "x86_64")]
    fn the_pipelined_left_step_is_the_column_kernel_column_by_column_bit_for_bit() {
        if !simd::avx2_fma_available() {
            return;
        }
        let mut rng = Rng(83);
        let (n, i) = (9, 2);
        let (ld, len) = (2 * n, n - i);
        for count in 1..=7 {
            let (x, h, f, tr) = random_step(&mut rng, ld, count + 3, len);
            let columns: Vec<usize> = (0..count).map(|c| c + c / 2).collect();
            let mut pipelined = x.clone();
            // SAFETY: AVX2 and FMA detected; the columns lie inside the matrix.
            unsafe { left_columns_avx2(&mut pipelined, ld, n, i, &columns, &h, &f, &tr) };
            let mut single = x;
            for &j in &columns {
                let (upper, lower) = single[j * ld..(j + 1) * ld].split_at_mut(n);
                // SAFETY: as above.
                unsafe { columns_avx2(&h, &f, [[upper[i..].as_mut_ptr(), lower[i..].as_mut_ptr()]], &tr) };
            }
            assert_eq!(pipelined, single, "{count} columns");
        }
    }

    #[test]
    #[cfg(target_arch = "x86_64")]
    fn row_kernels_treat_every_row_alike_bit_for_bit() {
        if !simd::avx2_fma_available() {
            return;
        }
        let mut rng = Rng(84);
        let (ld, len) = (24, 5);
        let (first_l, first_r) = (1, 10);
        let (x, h, f, tr) = random_step(&mut rng, ld, first_r + len, len);
        // Twelve rows at once, or eight then four, or four at a time: the same.
        let (mut twelve, mut eight, mut four) = (x.clone(), x.clone(), x.clone());
        // SAFETY: AVX2 and FMA detected; rows 3..15 < ld of columns below first_r + len.
        unsafe {
            row_block_avx2::<3>(&mut twelve, ld, 3, (first_l, first_r), &h, &f, &tr);
            row_block_avx2::<2>(&mut eight, ld, 3, (first_l, first_r), &h, &f, &tr);
            row_block_avx2::<1>(&mut eight, ld, 11, (first_l, first_r), &h, &f, &tr);
            for r in [3, 7, 11] {
                row_block_avx2::<1>(&mut four, ld, r, (first_l, first_r), &h, &f, &tr);
            }
        }
        assert_eq!(twelve, eight);
        assert_eq!(twelve, four);
        // The masked plain lanes are the plain rows, and leave the other rows alone.
        for count in 1..=4 {
            let (mut lanes, mut plain) = (x.clone(), x.clone());
            // SAFETY: AVX2 detected; rows 20..20+count ≤ ld.
            unsafe { plain_rows_avx2(&mut lanes, ld, 20, count, (first_l, first_r), &h, &f, &tr) };
            for r in 20..20 + count {
                right_rows::<1>(&mut plain, ld, r, (first_l, first_r), &h, &f, &tr);
            }
            assert_eq!(lanes, plain, "{count} rows");
        }
    }

    #[test]
    fn a_recycled_workspace_gives_what_a_fresh_one_gives() {
        let mut rng = Rng(82);
        let n = 11;
        let [f1, g1, q1] = rng.hamiltonian_blocks(n);
        let [f2, g2, q2] = rng.hamiltonian_blocks(n);
        UrvEigenvalues::new(n + 1).recycle();
        let mut spare = UrvEigenvalues::reused(n);
        assert_eq!(spare.n, n);
        spare.compute(f1.as_ref(), g1.as_ref(), q1.as_ref()).unwrap();
        let buffer = spare.x.as_ptr();
        spare.recycle();
        let mut reused = UrvEigenvalues::reused(n);
        assert_eq!(reused.x.as_ptr(), buffer, "the spare is taken");
        reused.compute(f2.as_ref(), g2.as_ref(), q2.as_ref()).unwrap();
        let mut fresh = UrvEigenvalues::new(n);
        fresh.compute(f2.as_ref(), g2.as_ref(), q2.as_ref()).unwrap();
        assert_eq!(reused.pairs().collect::<Vec<_>>(), fresh.pairs().collect::<Vec<_>>());
    }

    #[test]
    fn a_simple_imaginary_pair_is_computed_on_the_axis() {
        // H of G(s) = 1/(s² + 0.2 s + 1) at γ = 3 < ‖G‖∞ ≈ 5.03: a pair ±jω (ω ≈ 1.07 and
        // 0.91), each a real ν = ω² of S T, so Re λ is exactly zero.
        let f = Mat::from_fn(2, 2, |i, j| [[0.0, 1.0], [-1.0, -0.2]][i][j]);
        let g = Mat::from_fn(2, 2, |i, j| if i == 1 && j == 1 { 1.0 / 3.0 } else { 0.0 });
        let q = Mat::from_fn(2, 2, |i, j| if i == 0 && j == 0 { -1.0 / 3.0 } else { 0.0 });
        let mut urv = UrvEigenvalues::new(2);
        urv.compute(f.as_ref(), g.as_ref(), q.as_ref()).unwrap();
        let imaginary: Vec<(f64, f64)> = urv.pairs().filter(|&(_, im)| im > 0.0).collect();
        assert_eq!(imaginary.len(), 2, "{:?}", urv.pairs().collect::<Vec<_>>());
        for (re, w) in imaginary {
            assert_eq!(re.abs(), 0.0);
            // |G(jω)| = 3 ⇔ (1 − ω²)² + 0.04 ω² = 1/9.
            let r = (1.0 - w * w).powi(2) + 0.04 * w * w - 1.0 / 9.0;
            assert!(r.abs() <= 1e-12, "ω = {w}: residual {r}");
        }
    }

    #[test]
    fn random_hamiltonians_match_a_dense_eigenvalue_solve() {
        let mut rng = Rng(5);
        for n in [1usize, 2, 3, 4, 5, 8, 13, 30, 72] {
            for _ in 0..3 {
                let [f, g, q] = rng.hamiltonian_blocks(n);
                let h = hamiltonian(&f, &g, &q);
                let mut urv = UrvEigenvalues::new(n);
                urv.compute(f.as_ref(), g.as_ref(), q.as_ref()).unwrap();
                assert_matched(urv.pairs(), h.eigenvalues().unwrap(), 1e-9 * h.norm_l2());
            }
        }
    }
}
