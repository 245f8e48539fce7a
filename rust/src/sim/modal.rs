//! Block-diagonal (modal) coordinates of a one-step map `x⁺ = Φ x + Γ w`.
//!
//! ```text
//!   Φ = V Λ V⁻¹,   z = V⁻¹ x:    z⁺ = Λ z + (V⁻¹Γ) w,    C x = (C V) z,
//!   λ = a ± ib, v = vᵣ + i vᵢ   →  columns [vᵣ, vᵢ],  block ⎡ a  b⎤  (Φ vᵣ = a vᵣ − b vᵢ, Φ vᵢ = b vᵣ + a vᵢ)
//!                                                         ⎣−b  a⎦
//!   real λ₁, λ₂                 →  columns [v₁, v₂],  block diag(λ₁, λ₂)
//! ```
//!
//! The basis is computed for the balanced map `Φ_b = D⁻¹ Φ D` (the diagonal powers of two
//! of [`mod@super::expm`], an exact similarity: structural plants have entries spread over
//! twelve decades, and a normwise test on the raw `Φ` would hide errors in its small
//! entries), so `V = D V_b`. Each complex vector of `Φ_b` is first turned by the phase
//! `e^{−i·arg(vᵀv)/2}` that makes `vᵣ ⟂ vᵢ`, then every column of `V_b` is scaled to
//! unit length; an odd real eigenvalue is paired with an idle slot. The blocks are taken
//! from the computed `V_b⁻¹ Φ_b V_b` (its 2×2 diagonal blocks), so whatever the map is
//! (ZOH or RK4) the form reproduces that map.
//!
//! **Layout.** Block `b` of `h` (a multiple of [`CHUNK`]) owns the slots `b` and `h + b`
//! of `z` (length `2h`), and the update is, with `d₁ = [p; s]`, `d₂ = [q; r]` for the
//! blocks `⎡p q⎤`,
//!        `⎣r s⎦`
//!
//! ```text
//!   z⁺ᵢ = d₁ᵢ zᵢ + d₂ᵢ z_{partner(i)} + fᵢ + Σⱼ Γ̃ᵢⱼ wⱼ,     partner(i) = i ± h,
//! ```
//!
//! `O(n)` for the dynamics instead of `O(n²)`, evaluated [`CHUNK`] slots at a time with
//! `Γ̃` stored chunk by chunk (`CHUNK` rows of column 0, then of column 1, …) so a
//! chunk's inputs are read in one stream.
//!
//! **When.** The form is used only when the basis is well conditioned,
//! `κ₂(V_b) ≤ MAX_CONDITION` (unit columns), and reproduces the map,
//! `‖V_b Λ V_b⁻¹ − Φ_b‖_F ≤ MAX_RESIDUAL·‖Φ_b‖_F`. The error argument: the dense path already
//! stores `Φ` rounded, a relative perturbation `≈ ε` of the map; the modal path stores
//! `Λ`, `V⁻¹Γ`, `C V` rounded and maps back through `V`, a perturbation of the
//! transfer from `w` to `C x` of order `κ₂(V_b)·ε` per step (`κ` bounds how much a rounding
//! of `z` can grow in `x = V z` and in `V⁻¹Γ`, relative to each state's scale `D`). With `κ ≤ 10⁵` that stays below 10⁻¹¹, the
//! dense path's own accuracy on these loops; a defective or nearly defective `Φ`
//! (repeated poles with a Jordan block) fails the test and keeps the dense form.

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use super::kernels::fma;
use crate::simd::Simd;
use faer::linalg::solvers::DenseSolveCore;
use faer::{Mat, MatRef};

/// Slots updated together (one AVX2 register of `f64`).
pub const CHUNK: usize = 4;

/// Inputs applied per pass (zero-padded).
pub const GROUP: usize = 4;

/// Largest `κ₂(V)` (unit columns) for which the modal form is used.
pub const MAX_CONDITION: f64 = 1e5;

/// Largest relative reconstruction residual `‖V Λ V⁻¹ − Φ‖_F / ‖Φ‖_F`.
pub const MAX_RESIDUAL: f64 = 1e-11;

/// A one-step map in block-diagonal coordinates (see the module docs).
#[derive(Debug, Clone)]
pub struct Modal {
    /// Blocks per half, a multiple of [`CHUNK`]; `z` has `2·half` slots.
    half: usize,
    /// Number of inputs `w`.
    pub(super) inputs: usize,
    /// `[p; s]` per slot, [`CHUNK`] slots per entry.
    pub(super) d1: Vec<[f64; CHUNK]>,
    /// `[q; r]` per slot.
    pub(super) d2: Vec<[f64; CHUNK]>,
    /// `V⁻¹Γ` by input group and chunk: `gamma[g·chunks + c][j][l]` is row `c·CHUNK + l`,
    /// column `g·GROUP + j` (zero beyond the inputs; `chunks = 2·half / CHUNK`).
    pub(super) gamma: Vec<[[f64; CHUNK]; GROUP]>,
    /// `V` with columns in slot order (`n × 2·half`, idle slots zero).
    pub to_state: Mat<f64>,
    /// `V⁻¹` with rows in slot order (`2·half × n`, idle slots zero).
    pub from_state: Mat<f64>,
    /// `κ₂(V_b)` of the (balanced) basis.
    pub condition: f64,
}

fn frobenius(m: MatRef<'_, f64>) -> f64 {
    (0..m.ncols()).map(|j| (0..m.nrows()).map(|i| m[(i, j)] * m[(i, j)]).sum::<f64>()).sum::<f64>().sqrt()
}

fn normalize(v: &mut [f64]) -> bool {
    let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if !(norm.is_finite() && norm > 0.0) {
        return false;
    }
    v.iter_mut().for_each(|x| *x /= norm);
    true
}

/// The real basis of the module docs: columns in block order (each block two columns,
/// an odd real eigenvalue last, alone). `None` if a vector degenerates.
fn real_basis(phi: MatRef<'_, f64>) -> Option<Vec<Vec<f64>>> {
    let n = phi.nrows();
    let eig = phi.eigen().ok()?;
    let (u, s) = (eig.U(), eig.S().column_vector());
    let mut complex = vec![];
    let mut real = vec![];
    for j in 0..n {
        let lambda = s[j];
        if lambda.im > 0.0 {
            // Turn v so that vᵣ ⟂ vᵢ: arg of (e^{iθ}v)ᵀ(e^{iθ}v) = arg(vᵀv) + 2θ = 0.
            let (mut sr, mut si) = (0.0, 0.0);
            for i in 0..n {
                let (a, b) = (u[(i, j)].re, u[(i, j)].im);
                sr += a * a - b * b;
                si += 2.0 * a * b;
            }
            let theta = -0.5 * si.atan2(sr);
            let (c, sn) = (theta.cos(), theta.sin());
            let mut re: Vec<f64> = (0..n).map(|i| c * u[(i, j)].re - sn * u[(i, j)].im).collect();
            let mut im: Vec<f64> = (0..n).map(|i| sn * u[(i, j)].re + c * u[(i, j)].im).collect();
            if !(normalize(&mut re) && normalize(&mut im)) {
                return None;
            }
            complex.push(re);
            complex.push(im);
        } else if lambda.im == 0.0 {
            let mut v: Vec<f64> = (0..n).map(|i| u[(i, j)].re).collect();
            if !normalize(&mut v) {
                return None;
            }
            real.push(v);
        }
    }
    complex.extend(real);
    (complex.len() == n).then_some(complex)
}

impl Modal {
    /// The modal form of `(Φ, Γ)`, or `None` when it does not pass the conditioning and
    /// residual tests of the module docs (then the caller keeps the dense map).
    pub fn new(phi: MatRef<'_, f64>, gamma: MatRef<'_, f64>) -> Option<Self> {
        let n = phi.nrows();
        if n == 0 || !(0..n).all(|j| (0..n).all(|i| phi[(i, j)].is_finite())) {
            return None;
        }
        let mut phi_b = phi.to_owned();
        let scale = super::expm::balance(&mut phi_b);
        let phi = phi_b.as_ref();
        let columns = real_basis(phi)?;
        let v = Mat::from_fn(n, n, |i, j| columns[j][i]);
        let sigma = v.singular_values().ok()?;
        let (largest, smallest) = sigma.iter().fold((0.0f64, f64::INFINITY), |(a, b), &s| (a.max(s), b.min(s)));
        let condition = largest / smallest;
        if condition.is_nan() || condition > MAX_CONDITION {
            return None;
        }
        let v_inv = v.partial_piv_lu().inverse();
        let lambda = &v_inv * phi * &v;
        let blocks = n.div_ceil(2);
        let half = blocks.div_ceil(CHUNK) * CHUNK;
        let mut block_diag = Mat::<f64>::zeros(n, n);
        let (mut d1, mut d2) = (vec![0.0; 2 * half], vec![0.0; 2 * half]);
        let mut to_state = Mat::<f64>::zeros(n, 2 * half);
        let mut from_state = Mat::<f64>::zeros(2 * half, n);
        for b in 0..blocks {
            let (c0, c1) = (2 * b, 2 * b + 1);
            let slots = [b, half + b];
            let cols: &[usize] = if c1 < n { &[c0, c1] } else { &[c0] };
            for (a, &ca) in cols.iter().enumerate() {
                for &ce in cols {
                    block_diag[(ca, ce)] = lambda[(ca, ce)];
                }
                let slot = slots[a];
                // Slot a of the block: its own entry and its partner's.
                d1[slot] = lambda[(ca, ca)];
                if cols.len() == 2 {
                    d2[slot] = lambda[(ca, cols[1 - a])];
                }
                // V = D V_b,  V⁻¹ = V_b⁻¹ D⁻¹ (exact: D holds powers of two).
                for i in 0..n {
                    to_state[(i, slot)] = scale[i] * v[(i, ca)];
                    from_state[(slot, i)] = v_inv[(ca, i)] / scale[i];
                }
            }
        }
        let residual = frobenius((&v * &block_diag * &v_inv - phi).as_ref());
        if residual.is_nan() || residual > MAX_RESIDUAL * frobenius(phi) {
            return None;
        }
        let inputs = gamma.ncols();
        let projected = &from_state * gamma;
        let chunks = 2 * half / CHUNK;
        let entry = |row: usize, col: usize| if col < inputs { projected[(row, col)] } else { 0.0 };
        let packed = (0..inputs.div_ceil(GROUP).max(1) * chunks)
            .map(|e| {
                let (g, c) = (e / chunks, e % chunks);
                std::array::from_fn(|j| std::array::from_fn(|l| entry(c * CHUNK + l, g * GROUP + j)))
            })
            .collect();
        let chunked = |d: Vec<f64>| d.chunks_exact(CHUNK).map(|c| std::array::from_fn(|l| c[l])).collect();
        Some(Modal { half, inputs, d1: chunked(d1), d2: chunked(d2), gamma: packed, to_state, from_state, condition })
    }

    /// Number of slots of `z` (`2·half`).
    pub fn len(&self) -> usize {
        2 * self.half
    }

    /// Whether `z` has no slots (never: a modal form has at least one block).
    pub fn is_empty(&self) -> bool {
        self.half == 0
    }

    /// `out = Λ z + Γ̃ w + f` (each of `z`, `f`, `out` with [`Modal::len`] slots, `w`
    /// with the inputs): the first half of the slots, then the second (each with the
    /// other half as partner), each in one pass per [`GROUP`] of inputs.
    #[inline(always)]
    pub fn step<S: Simd>(&self, simd: S, z: &[f64], w: &[f64], f: &[f64], out: &mut [f64]) {
        let (h, chunks) = (self.half, self.half / CHUNK);
        let w = &w[..self.inputs];
        let (z1, z2) = z[..2 * h].split_at(h);
        let (f1, f2) = f[..2 * h].split_at(h);
        let (out1, out2) = out[..2 * h].split_at_mut(h);
        let (d1, d2) = (self.d1.split_at(chunks), self.d2.split_at(chunks));
        for (g, gamma) in self.gamma.chunks_exact(2 * chunks).enumerate() {
            let wg: [f64; GROUP] = match w.get(g * GROUP..(g + 1) * GROUP) {
                Some(full) => full.try_into().expect("GROUP values"),
                None => std::array::from_fn(|j| w.get(g * GROUP + j).copied().unwrap_or(0.0)),
            };
            let (g1, g2) = gamma.split_at(chunks);
            let first = Half { d1: d1.0, d2: d2.0, gamma: g1, own: z1, partner: z2, f: f1, w: &wg };
            let second = Half { d1: d1.1, d2: d2.1, gamma: g2, own: z2, partner: z1, f: f2, w: &wg };
            if g == 0 {
                half_step::<S, true>(simd, &first, out1);
                half_step::<S, true>(simd, &second, out2);
            } else {
                half_step::<S, false>(simd, &first, out1);
                half_step::<S, false>(simd, &second, out2);
            }
        }
    }
}

/// The operands of one half of [`Modal::step`] for one group of inputs.
#[derive(Clone, Copy)]
struct Half<'a> {
    d1: &'a [[f64; CHUNK]],
    d2: &'a [[f64; CHUNK]],
    gamma: &'a [[[f64; CHUNK]; GROUP]],
    own: &'a [f64],
    partner: &'a [f64],
    f: &'a [f64],
    w: &'a [f64; GROUP],
}

/// One half of [`Modal::step`] for one group of inputs `w`, [`CHUNK`] slots at a time:
/// `out = d₁∘own + d₂∘partner + f + Γ̃ w` (`FIRST`) or `out += Γ̃ w` (further groups).
///
/// With an AVX2/FMA token (the step loop under [`crate::simd::dispatch`]) the explicit
/// kernel [`avx2::half_step`]: left to itself the compiler
/// vectorises the 4×4 input block across the inputs and gathers.
#[inline(always)]
fn half_step<S: Simd, const FIRST: bool>(simd: S, half: &Half<'_>, out: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if S::AVX2_FMA {
        // SAFETY: a token with `AVX2_FMA` exists only on a CPU with AVX2 and FMA, inside
        // a function compiled with both (so the kernel's intrinsics inline).
        unsafe { avx2::half_step::<FIRST>(half, out) };
        return;
    }
    let Half { d1, d2, gamma, own, partner, f, w } = *half;
    let slots = out.chunks_exact_mut(CHUNK).zip(own.chunks_exact(CHUNK)).zip(partner.chunks_exact(CHUNK));
    let terms = f.chunks_exact(CHUNK).zip(d1).zip(d2).zip(gamma);
    for (((o, zo), zp), (((fc, a), b), g)) in slots.zip(terms) {
        let mut acc = [0.0; CHUNK];
        for l in 0..CHUNK {
            acc[l] = if FIRST { fma(simd, b[l], zp[l], fma(simd, a[l], zo[l], fc[l])) } else { o[l] };
        }
        for j in 0..GROUP {
            for l in 0..CHUNK {
                acc[l] = fma(simd, g[j][l], w[j], acc[l]);
            }
        }
        o.copy_from_slice(&acc);
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{Half, CHUNK, GROUP};
    use std::arch::x86_64::{
        _mm256_broadcast_sd, _mm256_fmadd_pd, _mm256_loadu_pd, _mm256_setzero_pd, _mm256_storeu_pd,
    };

    /// [`super::half_step`] with one register per chunk and the inputs broadcast once.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA. (Lengths are checked: every slice must cover
    /// the chunks of `out`, else this panics.)
    ///
    /// Always inlined rather than `#[target_feature]`: it is compiled into its only
    /// caller, the step loop under `simd::dispatch` (AVX2 + FMA enabled), so the intrinsics inline
    /// there and the call overhead (a third of the kernel at these sizes) goes away.
    #[inline(always)]
    pub(super) unsafe fn half_step<const FIRST: bool>(half: &Half<'_>, out: &mut [f64]) {
        let Half { d1, d2, gamma, own, partner, f, w } = *half;
        let chunks = out.len() / CHUNK;
        assert!(d1.len() >= chunks && d2.len() >= chunks && gamma.len() >= chunks);
        assert!(own.len() >= chunks * CHUNK && partner.len() >= chunks * CHUNK && f.len() >= chunks * CHUNK);
        // SAFETY: the asserts above keep every load below in bounds; the stores write
        // out[c·CHUNK..(c+1)·CHUNK] with c < chunks = out.len() / CHUNK.
        unsafe {
            // Plain loops and expressions: a closure would not inherit the caller's features.
            let mut wv = [_mm256_setzero_pd(); GROUP];
            for (v, x) in wv.iter_mut().zip(w) {
                *v = _mm256_broadcast_sd(x);
            }
            for c in 0..chunks {
                let at = c * CHUNK;
                let mut acc = if FIRST {
                    let (own, f, partner) = (own.as_ptr().add(at), f.as_ptr().add(at), partner.as_ptr().add(at));
                    let a = _mm256_fmadd_pd(_mm256_loadu_pd(d1[c].as_ptr()), _mm256_loadu_pd(own), _mm256_loadu_pd(f));
                    _mm256_fmadd_pd(_mm256_loadu_pd(d2[c].as_ptr()), _mm256_loadu_pd(partner), a)
                } else {
                    _mm256_loadu_pd(out.as_ptr().add(at))
                };
                let g = &gamma[c];
                for j in 0..GROUP {
                    acc = _mm256_fmadd_pd(_mm256_loadu_pd(g[j].as_ptr()), wv[j], acc);
                }
                _mm256_storeu_pd(out.as_mut_ptr().add(at), acc);
            }
        }
    }
}
