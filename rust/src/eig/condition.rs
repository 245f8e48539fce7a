//! Condition number of a computed eigenvalue of a real matrix,
//!
//! ```text
//!   κ(λ) = ‖x‖ ‖y‖ / |yᴴ x|,     H x = λ x,   yᴴ H = λ yᴴ,
//! ```
//!
//! the first-order bound `|δλ| ≤ κ(λ) ‖E‖` for the eigenvalue of `H + E` nearest `λ`
//! (Wilkinson). A backward-stable eigen-solve returns eigenvalues exact for some
//! `‖E‖ ≈ ε‖H‖`, so `κ(λ) ε ‖H‖` is how far a computed eigenvalue may sit from the true one.
//!
//! Both vectors come from inverse iteration at the computed eigenvalue: `x` from
//! `(H − λI) x₊ = x`, and `y` from the transposed system, since for real `H`
//! `w = ȳ` solves `(H − λI)ᵀ w = 0` and `yᴴ x = wᵀ x`. The shifted matrix is nearly
//! singular on purpose; one LU factorisation serves both vectors and two steps each, from
//! a start vector of unit components at golden-angle phases (an all-ones start can be
//! exactly orthogonal to a left eigenvector of a real matrix).

use faer::linalg::solvers::Solve;
use faer::{c64, Mat, MatRef};

/// Inverse-iteration steps per vector (the first step already points along the
/// eigenvector unless `λ` is badly separated from the rest of the spectrum).
const STEPS: usize = 2;

/// The golden angle `π(3 − √5)` (rad): the phase step of the start vector's components.
const GOLDEN_ANGLE: f64 = 2.399_963_229_728_653;

/// `κ(λ)` of the eigenvalue `λ` of `h` (any real square matrix), or `f64::INFINITY` when the
/// eigenvectors cannot be told apart from each other's orthogonal complement (a defective or
/// nearly defective `λ`, or a factorisation that broke down).
pub fn eigenvalue_condition(h: MatRef<'_, f64>, lambda: c64) -> f64 {
    let n = h.nrows();
    if n == 0 {
        return f64::INFINITY;
    }
    // A shift off λ by a few ulps of ‖H‖ keeps the factors finite when λ is exact.
    let largest = (0..n).flat_map(|j| (0..n).map(move |i| h[(i, j)].abs())).fold(lambda.norm(), f64::max);
    let scale = if largest > 0.0 { largest } else { 1.0 };
    let shift = lambda + c64::new(0.0, 4.0 * f64::EPSILON * scale);
    let shifted = Mat::<c64>::from_fn(n, n, |i, j| {
        let diagonal = if i == j { shift } else { c64::new(0.0, 0.0) };
        c64::new(h[(i, j)], 0.0) - diagonal
    });
    let lu = shifted.partial_piv_lu();
    // Unit components at golden-angle phases: no real structure of `H` can be orthogonal to it.
    let start = Mat::<c64>::from_fn(n, 1, |i, _| c64::from_polar(1.0, GOLDEN_ANGLE * i as f64));
    let (mut x, mut w) = (start.clone(), start);
    for _ in 0..STEPS {
        x = normalised(lu.solve(&x));
        w = normalised(lu.solve_transpose(&w));
    }
    let overlap = (0..n).map(|i| w[(i, 0)] * x[(i, 0)]).fold(c64::new(0.0, 0.0), |acc, z| acc + z).norm();
    let kappa = 1.0 / overlap;
    if kappa.is_finite() {
        kappa
    } else {
        f64::INFINITY
    }
}

/// `v / ‖v‖₂` (a vector of NaN when `v` is zero or not finite; [`eigenvalue_condition`]
/// maps that to an infinite condition).
fn normalised(v: Mat<c64>) -> Mat<c64> {
    let norm = (0..v.nrows()).map(|i| v[(i, 0)].norm_sqr()).sum::<f64>().sqrt();
    let inv = if norm > 0.0 && norm.is_finite() { 1.0 / norm } else { f64::NAN };
    Mat::from_fn(v.nrows(), 1, |i, _| v[(i, 0)] * inv)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Rng;
    use faer::linalg::solvers::DenseSolveCore;

    #[test]
    fn normal_matrices_have_condition_one() {
        // a rotation-scaled block and a symmetric matrix: orthogonal eigenvectors
        let h = Mat::from_fn(2, 2, |i, j| [[-0.1, 1.0], [-1.0, -0.1]][i][j]);
        let k = eigenvalue_condition(h.as_ref(), c64::new(-0.1, 1.0));
        assert!((k - 1.0).abs() < 1e-10, "{k}");
        let s = Mat::from_fn(3, 3, |i, j| [[2.0, 1.0, 0.0], [1.0, 3.0, 1.0], [0.0, 1.0, 4.0]][i][j]);
        let lambda = 3.0; // the middle eigenvalue of this tridiagonal matrix
        assert!((eigenvalue_condition(s.as_ref(), c64::new(lambda, 0.0)) - 1.0).abs() < 1e-8);
    }

    #[test]
    fn a_similarity_transform_raises_the_condition_to_its_closed_form() {
        // the upper-triangular H = [[λ₁, c], [0, λ₂]]: κ(λ₁) = κ(λ₂) = √(1 + c²/(λ₁ − λ₂)²)
        for c in [0.0f64, 1.0, 1e3, 1e6] {
            let (l1, l2) = (-1.0f64, -2.0);
            let h = Mat::from_fn(2, 2, |i, j| [[l1, c], [0.0, l2]][i][j]);
            let expected = (1.0 + c * c / ((l1 - l2) * (l1 - l2))).sqrt();
            for lambda in [l1, l2] {
                let k = eigenvalue_condition(h.as_ref(), c64::new(lambda, 0.0));
                assert!((k / expected - 1.0).abs() < 1e-8, "c = {c}: {k} vs {expected}");
            }
        }
    }

    #[test]
    fn defective_eigenvalues_are_infinitely_or_hugely_ill_conditioned() {
        let jordan = Mat::from_fn(2, 2, |i, j| [[0.0, 1.0], [0.0, 0.0]][i][j]);
        assert!(eigenvalue_condition(jordan.as_ref(), c64::new(0.0, 0.0)) > 1e7);
    }

    #[test]
    fn random_similarities_match_the_eigenvector_formula() {
        // H = T Λ T⁻¹: x_k = T e_k, y_kᴴ = e_kᵀ T⁻¹ (so yᴴx = 1) and κ_k = ‖T e_k‖ ‖e_kᵀ T⁻¹‖.
        let mut rng = Rng(11);
        for n in [3, 6, 10] {
            let t = rng.mat(n, n);
            let t_inv = t.partial_piv_lu().inverse();
            let lambdas: Vec<f64> = (0..n).map(|k| -1.0 - k as f64).collect();
            let h = &t * Mat::from_fn(n, n, |i, j| if i == j { lambdas[i] } else { 0.0 }) * &t_inv;
            for (k, &lambda) in lambdas.iter().enumerate() {
                let x_norm = (0..n).map(|i| t[(i, k)].powi(2)).sum::<f64>().sqrt();
                let y_norm = (0..n).map(|j| t_inv[(k, j)].powi(2)).sum::<f64>().sqrt();
                let got = eigenvalue_condition(h.as_ref(), c64::new(lambda, 0.0));
                assert!((got / (x_norm * y_norm) - 1.0).abs() < 1e-6, "n = {n}, λ = {lambda}: {got}");
            }
        }
    }
}
