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
//! CPU has them (four columns or rows per instruction; [`crate::simd`] dispatches), with
//! the scalar loop's operations in the scalar loop's order, so the eigenvalues are
//! bit-identical either way.
//!
//! [`hessenberg_eigenvalues`] works on a Hessenberg matrix in place (e.g. the one of
//! [`crate::freq::HessenbergSystem`], or Van Loan's square-reduced form in
//! [`crate::hamiltonian`]); [`product_eigenvalues`] finds those of a product `S T`
//! (Hessenberg times triangular, from the symplectic URV form of [`crate::urv`]).
//!
//! | module | owns |
//! | --- | --- |
//! | `condition` | the condition number `κ(λ)` of a computed eigenvalue, [`eigenvalue_condition`] |
//! | `francis` | the Francis driver: deflation, the double-shift step on a Hessenberg matrix, [`hessenberg_eigenvalues`] |
//! | `shifts` | the 2×2 algebra: the (exceptional) shifts, the bulge's first column, a deflated block's eigenvalues |
//! | `periodic` | the periodic QR step on a Hessenberg-triangular product, [`product_eigenvalues`] |
//! | `kernels` | the 2×2, 3×3 and paired reflectors of the bulge chases (scalar and AVX2) |
//! | `chain` | the left reflectors of consecutive bulge positions, applied to the far columns in one pass |

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

mod chain;
mod condition;
mod francis;
mod kernels;
mod periodic;
mod shifts;

pub use condition::eigenvalue_condition;
pub use francis::hessenberg_eigenvalues;
pub use periodic::product_eigenvalues;
pub(crate) use periodic::product_eigenvalues_with;

/// Sets the entries of the column-major `n × n` matrix `hs` below its subdiagonal to zero.
fn zero_below_subdiagonal(hs: &mut [f64], n: usize) {
    for j in 0..n {
        hs[(j + 2).min(n) + j * n..(j + 1) * n].fill(0.0);
    }
}
