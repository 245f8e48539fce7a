//! Householder reflectors `P = I − τ v vᵀ` (`v₀ = 1`): generating one that maps a
//! vector onto `β e₁` ([`householder`]), and applying one to column-major blocks:
//!
//! ```text
//!   from the left,  one column x:          x ← P x = x − τ (vᵀx) v,
//!   from the right, columns j₀..j₀+len:    M ← M P = M − τ (M v) vᵀ,
//! ```
//!
//! the two updates of the unblocked Householder reductions in [`crate::freq`] (Hessenberg
//! form of `A`) and [`crate::hamiltonian`] (PVL reduction of `H²`), each written once.
//! The bulge chases of [`crate::eig`] and the symplectic URV reduction of [`crate::urv`]
//! generate theirs with [`householder`] and apply them with kernels of their own.

/// Householder reflector `I − τ w wᵀ`, `w = [1; v[1..]]`, mapping `v` to `β e₁`:
/// returns `(β, τ)` and overwrites `v[1..]` with the tail of `w` (`τ = 0`: identity).
pub fn householder(v: &mut [f64]) -> (f64, f64) {
    let alpha = v[0];
    let tail2 = v[1..].iter().map(|x| x * x).sum::<f64>();
    if tail2 == 0.0 {
        return (alpha, 0.0);
    }
    // √(α² + ‖tail‖²) directly (no libm `hypot`: this sits in every bulge-chase step);
    // the tail's sum of squares already bounds the range to |v| < 1e154.
    let beta = -(alpha * alpha + tail2).sqrt().copysign(alpha);
    let tau = (beta - alpha) / beta;
    let scale = 1.0 / (alpha - beta);
    for x in &mut v[1..] {
        *x *= scale;
    }
    (beta, tau)
}

/// [`householder`] of the three entries of a bulge, by value: `(β, τ, [v₂, v₃])` with the
/// same operations, the tail returned in registers (a chase that stores it and reloads the
/// pair as one vector waits on a failed store-to-load forward at every position).
#[inline(always)]
pub fn householder3(v: [f64; 3]) -> (f64, f64, [f64; 2]) {
    let mut w = v;
    let (beta, tau) = householder(&mut w);
    (beta, tau, [w[1], w[2]])
}

/// `x ← (I − τ v vᵀ) x` for one column `x` of the length of `v`.
#[inline(always)]
pub fn reflect_column(x: &mut [f64], v: &[f64], tau: f64) {
    let t = tau * dot(x, v);
    for (xi, vi) in x.iter_mut().zip(v) {
        *xi -= t * vi;
    }
}

/// Lanes of [`dot`]: independent partial sums, so that the additions do not wait on one
/// another (a single running sum is bound by the latency of each addition; eight lanes
/// fill two AVX or four SSE2 registers).
const DOT_LANES: usize = 8;

/// `xᵀv` (equal lengths) in `DOT_LANES` (8) interleaved partial sums, added pairwise at the end.
#[inline(always)]
pub fn dot(x: &[f64], v: &[f64]) -> f64 {
    debug_assert_eq!(x.len(), v.len());
    let mut lanes = [0.0; DOT_LANES];
    let (xs, vs) = (x.chunks_exact(DOT_LANES), v.chunks_exact(DOT_LANES));
    let tail: f64 = xs.remainder().iter().zip(vs.remainder()).map(|(a, b)| a * b).sum();
    for (xc, vc) in xs.zip(vs) {
        for k in 0..DOT_LANES {
            lanes[k] += xc[k] * vc[k];
        }
    }
    let [a, b, c, d, e, f, g, h] = lanes;
    ((a + e) + (b + f)) + ((c + g) + (d + h)) + tail
}

/// `M ← M (I − τ v vᵀ)` on the columns `first..first + v.len()` of the column-major
/// `m` (column `j` at `m[j·stride..]`), rows `0..w.len()`; `w` is scratch for `M v`.
#[inline(always)]
pub fn reflect_columns(m: &mut [f64], stride: usize, first: usize, v: &[f64], tau: f64, w: &mut [f64]) {
    let rows = w.len();
    w.fill(0.0);
    for (i, &vi) in v.iter().enumerate() {
        let column = &m[(first + i) * stride..(first + i) * stride + rows];
        for (wr, x) in w.iter_mut().zip(column) {
            *wr += x * vi;
        }
    }
    for (i, &vi) in v.iter().enumerate() {
        let t = tau * vi;
        let column = &mut m[(first + i) * stride..(first + i) * stride + rows];
        for (x, wr) in column.iter_mut().zip(w.iter()) {
            *x -= t * wr;
        }
    }
}
