//! The reflectors of the bulge chases, applied to a column-major `n × n` matrix:
//!
//! ```text
//!   from the left,   rows k..k+r:      H ← (I − τ w wᵀ) H,   w = (1, v₂[, v₃]),
//!   from the right,  columns k..k+r:   H ← H (I − τ w wᵀ),
//!   paired (periodic QR):              H ← Z₂ Z₁ H  or  H ← H Z₁ Z₂  in one pass,
//! ```
//!
//! in scalar loops, or in AVX2 registers (four columns or rows per instruction, with an
//! AVX2/FMA token of [`crate::simd`]) with the scalar loop's operations in the scalar
//! loop's order, so both give bit-identical eigenvalues. From the right the AVX2 kernels
//! take the rows from the bottom up: the rows next to the diagonal, whose new entries the
//! chase's next reflector is made of, are ready first, while the rows above still stream.

use crate::simd::Simd;

/// Where [`apply_reflector`] acts: `Rows(j0, j1)` — from the left on rows `k..k+len`,
/// columns `j0..=j1`; `Cols(r0, r1)` — from the right on columns `k..k+len`, rows `r0..=r1`.
#[derive(Clone, Copy)]
pub(super) enum Side {
    Rows(usize, usize),
    Cols(usize, usize),
}

/// Applies the 2×2 or 3×3 reflector `I − τ w wᵀ`, `w = (1, v[1..])`, at offset `k`.
pub(super) fn apply_reflector<S: Simd>(simd: S, hs: &mut [f64], n: usize, k: usize, side: Side, v: &[f64], tau: f64) {
    match (side, v.len()) {
        (Side::Rows(j0, j1), 3) => apply(simd, &REFLECT3_ROWS, hs, n, k, (j0, j1), ([v[1], v[2]], tau)),
        (Side::Cols(r0, r1), 3) => apply(simd, &REFLECT3_COLS, hs, n, k, (r0, r1), ([v[1], v[2]], tau)),
        (Side::Rows(j0, j1), 2) => reflect2_rows(hs, n, k, (j0, j1), v[1], tau),
        (Side::Cols(r0, r1), 2) => reflect2_cols(hs, n, k, (r0, r1), v[1], tau),
        _ => unreachable!("reflectors of order 2 or 3"),
    }
}

/// Runs `kernels` (the AVX2 one with an AVX2/FMA token, the scalar one otherwise: the
/// same operations in the same order, no FMA contraction, so both give bit-identical
/// eigenvalues up to the sign of zeros) on the window `range` of the column-major
/// `n × n` matrix `hs` at offset `k` (`k + 2 < n`, `range.1 < n`).
#[inline]
pub(super) fn apply<S: Simd, R>(
    _simd: S,
    kernels: &Kernels<R>,
    hs: &mut [f64],
    n: usize,
    k: usize,
    range: (usize, usize),
    r: R,
) {
    assert!(k + 2 < n && range.1 < n && hs.len() == n * n, "reflector window");
    #[cfg(target_arch = "x86_64")]
    if S::AVX2_FMA {
        // SAFETY: a token with `AVX2_FMA` exists only on a CPU with AVX2 (and FMA); the
        // window was checked above.
        return unsafe { (kernels.avx2)(hs, n, k, range, r) };
    }
    (kernels.scalar)(hs, n, k, range, r)
}

/// A 3×3 reflector `I − τ w wᵀ`, `w = (1, v₂, v₃)`, as `([v₂, v₃], τ)`.
pub(super) type Reflector3 = ([f64; 2], f64);
/// A 2×2 reflector `I − τ w wᵀ`, `w = (1, w₂)`, as `(w₂, τ)`.
pub(super) type Reflector2 = (f64, f64);

/// The scalar and AVX2 versions of one reflector kernel `(hs, n, k, range, reflector)`.
pub(super) struct Kernels<R> {
    scalar: fn(&mut [f64], usize, usize, (usize, usize), R),
    #[cfg(target_arch = "x86_64")]
    avx2: unsafe fn(&mut [f64], usize, usize, (usize, usize), R),
}

/// `H ← P H`, `P` a 3×3 reflector on rows `k..k+3`, columns `range` (inclusive).
pub(super) const REFLECT3_ROWS: Kernels<Reflector3> = Kernels {
    scalar: reflect3_rows_scalar,
    #[cfg(target_arch = "x86_64")]
    avx2: reflect3_rows_avx2,
};
/// `H ← H P`, `P` a 3×3 reflector on columns `k..k+3`, rows `range` (inclusive).
pub(super) const REFLECT3_COLS: Kernels<Reflector3> = Kernels {
    scalar: reflect3_cols_scalar,
    #[cfg(target_arch = "x86_64")]
    avx2: reflect3_cols_avx2,
};
/// `H ← Z₂ Z₁ H` ([`reflect32_rows_scalar`]).
pub(super) const REFLECT32_ROWS: Kernels<(Reflector3, Reflector2)> = Kernels {
    scalar: reflect32_rows_scalar,
    #[cfg(target_arch = "x86_64")]
    avx2: reflect32_rows_avx2,
};
/// `H ← H Z₁ Z₂` ([`reflect32_cols_scalar`]).
pub(super) const REFLECT32_COLS: Kernels<(Reflector3, Reflector2)> = Kernels {
    scalar: reflect32_cols_scalar,
    #[cfg(target_arch = "x86_64")]
    avx2: reflect32_cols_avx2,
};

/// `H ← Z₂ Z₁ H` on rows `k..k+3`, columns `j0..=j1`: `Z₁` the 3×3 reflector
/// `(v = (v₂, v₃), τ₁)` on rows `k..k+3`, then `Z₂` the 2×2 reflector `(w₂, τ₂)` on rows
/// `k+1, k+2` (one pass over the columns).
pub(super) fn reflect32_rows_scalar(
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
pub(super) fn reflect32_cols_scalar(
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
pub(super) unsafe fn reflect32_cols_avx2(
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
        let (vv2, vv3, tt1, tt2) = (_mm256_set1_pd(v2), _mm256_set1_pd(v3), _mm256_set1_pd(t1), _mm256_set1_pd(t2));
        let (tt3, ww2, uu1, uu2) = (_mm256_set1_pd(t3), _mm256_set1_pd(w2), _mm256_set1_pd(u1), _mm256_set1_pd(u2));
        // From the bottom up: the rows next to the diagonal, which the chase reads next,
        // come first (every row's operations are independent of the others').
        let mut r = r1 + 1;
        while r >= r0 + 4 {
            r -= 4;
            let (x0, x1, x2) = (_mm256_loadu_pd(c0.add(r)), _mm256_loadu_pd(c1.add(r)), _mm256_loadu_pd(c2.add(r)));
            let sum = _mm256_add_pd(_mm256_add_pd(x0, _mm256_mul_pd(vv2, x1)), _mm256_mul_pd(vv3, x2));
            _mm256_storeu_pd(c0.add(r), _mm256_sub_pd(x0, _mm256_mul_pd(sum, tt1)));
            let (x1, x2) = (_mm256_sub_pd(x1, _mm256_mul_pd(sum, tt2)), _mm256_sub_pd(x2, _mm256_mul_pd(sum, tt3)));
            let sum = _mm256_add_pd(x1, _mm256_mul_pd(ww2, x2));
            _mm256_storeu_pd(c1.add(r), _mm256_sub_pd(x1, _mm256_mul_pd(sum, uu1)));
            _mm256_storeu_pd(c2.add(r), _mm256_sub_pd(x2, _mm256_mul_pd(sum, uu2)));
        }
        if r > r0 {
            reflect32_cols_scalar(hs, n, k, (r0, r - 1), (z1, z2));
        }
    }
}

/// [`REFLECT3_ROWS`] with scalar loops (also the reference the AVX2 kernel matches).
pub(super) fn reflect3_rows_scalar(
    hs: &mut [f64],
    n: usize,
    k: usize,
    (j0, j1): (usize, usize),
    ([v2, v3], t1): Reflector3,
) {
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
pub(super) fn reflect3_cols_scalar(
    hs: &mut [f64],
    n: usize,
    k: usize,
    (r0, r1): (usize, usize),
    ([v2, v3], t1): Reflector3,
) {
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
pub(super) fn reflect_column_triples(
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
    [
        _mm256_sub_pd(x[0], _mm256_mul_pd(s[0], t)),
        _mm256_sub_pd(x[1], _mm256_mul_pd(s[1], t)),
        _mm256_sub_pd(x[2], _mm256_mul_pd(s[2], t)),
        _mm256_sub_pd(x[3], _mm256_mul_pd(s[3], t)),
    ]
}

/// The triples `(x₀, x₁, x₂, 0)` at `at[c]` (rows `k..k+3` of four columns) and what
/// [`store_triples`] writes back in the fourth lane: with `whole` (row `k + 3` exists) one
/// plain load per column, its fourth entry zeroed in the triple and kept aside; otherwise
/// masked loads. Masked stores are microcoded on AMD Zen (several times the cost of a
/// plain one): the plain path is what the bulge chases take except at the last row.
///
/// # Safety
/// The CPU must support AVX2; `at[c]..at[c] + 3` (with `whole`, `..at[c] + 4`) are readable.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn load_triples(
    at: [*mut f64; 4],
    whole: bool,
) -> ([std::arch::x86_64::__m256d; 4], Option<[std::arch::x86_64::__m256d; 4]>) {
    use std::arch::x86_64::*;
    // SAFETY: the caller's.
    unsafe {
        if whole {
            let first_three = _mm256_castsi256_pd(_mm256_setr_epi64x(-1, -1, -1, 0));
            let full = [_mm256_loadu_pd(at[0]), _mm256_loadu_pd(at[1]), _mm256_loadu_pd(at[2]), _mm256_loadu_pd(at[3])];
            let mut triples = full;
            for v in &mut triples {
                *v = _mm256_and_pd(*v, first_three);
            }
            (triples, Some(full))
        } else {
            let mask = _mm256_setr_epi64x(-1, -1, -1, 0);
            let masked = [
                _mm256_maskload_pd(at[0], mask),
                _mm256_maskload_pd(at[1], mask),
                _mm256_maskload_pd(at[2], mask),
                _mm256_maskload_pd(at[3], mask),
            ];
            (masked, None)
        }
    }
}

/// Writes the first three lanes of `x[c]` to `at[c]..at[c] + 3`, and the fourth entry of
/// `kept[c]` (the one read, unchanged) back to `at[c] + 3` when [`load_triples`] read it.
///
/// # Safety
/// As for [`load_triples`], writable.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn store_triples(
    at: [*mut f64; 4],
    x: [std::arch::x86_64::__m256d; 4],
    kept: Option<[std::arch::x86_64::__m256d; 4]>,
) {
    use std::arch::x86_64::*;
    // SAFETY: the caller's.
    unsafe {
        for c in 0..4 {
            match kept {
                Some(full) => _mm256_storeu_pd(at[c], _mm256_blend_pd(x[c], full[c], 0b1000)),
                None => _mm256_maskstore_pd(at[c], _mm256_setr_epi64x(-1, -1, -1, 0), x[c]),
            }
        }
    }
}

/// [`reflect32_rows_scalar`] in AVX2 registers, four columns at a time (the two reflectors in
/// turn on each column triple while it is in registers).
///
/// # Safety
/// The CPU must support AVX2; `k + 2 < n`, `j1 < n` and `hs.len() = n²`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn reflect32_rows_avx2(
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
        let (w, t) = (_mm256_setr_pd(1.0, v2, v3, 0.0), _mm256_setr_pd(t1, t1 * v2, t1 * v3, 0.0));
        let (w_2, u) = (_mm256_setr_pd(0.0, 1.0, w2, 0.0), _mm256_setr_pd(0.0, u1, u1 * w2, 0.0));
        let mut j = j0;
        while j + 4 <= j1 + 1 {
            let at = [p.add(k + j * n), p.add(k + (j + 1) * n), p.add(k + (j + 2) * n), p.add(k + (j + 3) * n)];
            let (x, kept) = load_triples(at, k + 3 < n);
            let x = reflect_column_triples(reflect_column_triples(x, w, t), w_2, u);
            store_triples(at, x, kept);
            j += 4;
        }
        if j <= j1 {
            reflect32_rows_scalar(hs, n, k, (j, j1), (z1, z2));
        }
    }
}

/// [`reflect3_rows_scalar`] in AVX2 registers, four columns at a time: each column's
/// three rows are one load ([`load_triples`]), the four sums `x₀ + v₂x₁ + v₃x₂` come from
/// horizontal adds (the scalar association).
///
/// # Safety
/// The CPU must support AVX2; `k + 2 < n`, `j1 < n` and `hs.len() = n²`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn reflect3_rows_avx2(
    hs: &mut [f64],
    n: usize,
    k: usize,
    (j0, j1): (usize, usize),
    ([v2, v3], t1): Reflector3,
) {
    use std::arch::x86_64::*;
    let (t2, t3) = (t1 * v2, t1 * v3);
    let p = hs.as_mut_ptr();
    // SAFETY (whole body): every pointer is `p + r + j·n` with `r ≤ k + 2 < n`,
    // `j ≤ j1 < n`, or `r = k + 3 < n` for the lane that is written back unchanged.
    unsafe {
        let w = _mm256_setr_pd(1.0, v2, v3, 0.0);
        let t = _mm256_setr_pd(t1, t2, t3, 0.0);
        let mut j = j0;
        while j + 4 <= j1 + 1 {
            let at = [p.add(k + j * n), p.add(k + (j + 1) * n), p.add(k + (j + 2) * n), p.add(k + (j + 3) * n)];
            let (x, kept) = load_triples(at, k + 3 < n);
            store_triples(at, reflect_column_triples(x, w, t), kept);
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
pub(super) unsafe fn reflect3_cols_avx2(
    hs: &mut [f64],
    n: usize,
    k: usize,
    (r0, r1): (usize, usize),
    ([v2, v3], t1): Reflector3,
) {
    use std::arch::x86_64::*;
    let (t2, t3) = (t1 * v2, t1 * v3);
    let p = hs.as_mut_ptr();
    // SAFETY (whole body): every pointer is `p + r + j·n` with `r ≤ r1 < n`, `j ≤ k + 2 < n`.
    unsafe {
        let (c0, c1, c2) = (p.add(k * n), p.add((k + 1) * n), p.add((k + 2) * n));
        let (vv2, vv3) = (_mm256_set1_pd(v2), _mm256_set1_pd(v3));
        let (tt1, tt2, tt3) = (_mm256_set1_pd(t1), _mm256_set1_pd(t2), _mm256_set1_pd(t3));
        // From the bottom up, as in reflect32_cols_avx2.
        let mut r = r1 + 1;
        while r >= r0 + 4 {
            r -= 4;
            let (x0, x1, x2) = (_mm256_loadu_pd(c0.add(r)), _mm256_loadu_pd(c1.add(r)), _mm256_loadu_pd(c2.add(r)));
            let sum = _mm256_add_pd(_mm256_add_pd(x0, _mm256_mul_pd(vv2, x1)), _mm256_mul_pd(vv3, x2));
            _mm256_storeu_pd(c0.add(r), _mm256_sub_pd(x0, _mm256_mul_pd(sum, tt1)));
            _mm256_storeu_pd(c1.add(r), _mm256_sub_pd(x1, _mm256_mul_pd(sum, tt2)));
            _mm256_storeu_pd(c2.add(r), _mm256_sub_pd(x2, _mm256_mul_pd(sum, tt3)));
        }
        if r > r0 {
            reflect3_cols_scalar(hs, n, k, (r0, r - 1), ([v2, v3], t1));
        }
    }
}

/// `H ← P H` for the 2×2 reflector `P = I − τ w wᵀ`, `w = (1, v₂)`, on rows `k, k + 1`
/// and columns `j0..=j1` of the column-major `n × n` matrix `hs`.
pub(super) fn reflect2_rows(hs: &mut [f64], n: usize, k: usize, (j0, j1): (usize, usize), v2: f64, t1: f64) {
    let t2 = t1 * v2;
    for j in j0..=j1 {
        let sum = hs[k + j * n] + v2 * hs[k + 1 + j * n];
        hs[k + j * n] -= sum * t1;
        hs[k + 1 + j * n] -= sum * t2;
    }
}

/// `H ← H P` for the `P` of [`reflect2_rows`] on columns `k, k + 1` and rows `r0..=r1`.
pub(super) fn reflect2_cols(hs: &mut [f64], n: usize, k: usize, (r0, r1): (usize, usize), v2: f64, t1: f64) {
    let t2 = t1 * v2;
    let (c0, c1) = hs[k * n..(k + 2) * n].split_at_mut(n);
    for r in r0..=r1 {
        let sum = c0[r] + v2 * c1[r];
        c0[r] -= sum * t1;
        c1[r] -= sum * t2;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Rng;

    #[test]
    #[cfg(target_arch = "x86_64")]
    fn avx2_and_scalar_kernels_give_the_same_matrices_on_every_window() {
        if !is_x86_feature_detected!("avx2") {
            return;
        }
        let mut rng = Rng(91);
        let n = 14;
        let hs: Vec<f64> = (0..n * n).map(|_| rng.normal()).collect();
        let (z1, z2) = (([rng.normal(), rng.normal()], 1.4), (rng.normal(), 0.7));
        for k in [0, 5, n - 3] {
            for lo in 0..n {
                for hi in lo..n {
                    let run = |avx2: bool, paired: bool| {
                        let mut m = hs.clone();
                        // SAFETY: AVX2 detected; k + 2 < n and hi < n.
                        match (avx2, paired) {
                            (false, false) => reflect3_cols_scalar(&mut m, n, k, (lo, hi), z1),
                            (true, false) => unsafe { reflect3_cols_avx2(&mut m, n, k, (lo, hi), z1) },
                            (false, true) => reflect32_cols_scalar(&mut m, n, k, (lo, hi), (z1, z2)),
                            (true, true) => unsafe { reflect32_cols_avx2(&mut m, n, k, (lo, hi), (z1, z2)) },
                        }
                        m
                    };
                    for paired in [false, true] {
                        assert_eq!(run(true, paired), run(false, paired), "k = {k}, rows {lo}..={hi}");
                    }
                }
            }
        }
    }
}
