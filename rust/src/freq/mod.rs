//! Batched frequency responses through one Hessenberg reduction.
//!
//! For `G(s) = C (sI − A)⁻¹ B + D` the state matrix is balanced
//! ([`crate::balance`]) and reduced once to upper Hessenberg form by an
//! orthogonal similarity ([`reduction`]: Householder reflectors, unblocked up to order
//! [`UNBLOCKED_MAX`], faer's blocked reduction beyond; block by block when `A` is block
//! triangular up to a permutation, as the weights make a generalized plant's loops),
//!
//! ```text
//!   A = S H S⁻¹ (S = T·Q, T diagonal, Q orthogonal),   G(jω) = C̃ (jωI − H)⁻¹ B̃ + D,
//!   B̃ = S⁻¹ B,  C̃ = C S,
//! ```
//!
//! so that each frequency costs one `O(n²)` LU factorisation of the Hessenberg matrix
//! `jωI − H` and `O(n² m)` triangular solves ([`solve`]), instead of the `O(n³)` of a
//! dense solve. With fewer outputs than inputs the sweeps solve the transposed model
//! `G(jω)ᵀ = B̃ᵀ (jωI − Hᵀ)⁻¹ C̃ᵀ + Dᵀ`, whose state matrix `J Hᵀ J` (`J` the flip) is
//! again upper Hessenberg ([`HessenbergSystem::transposed`]): `min(m, p)` right-hand
//! sides per frequency. σ_max(G(jω)) is that of the small response matrix
//! ([`crate::singular`]).
//!
//! A discrete model (sample time `T`) is evaluated on the unit circle in its *delta form*
//! ([`Domain::Discrete`]): the Hessenberg model is made of `N = A − I` and evaluated at
//! `w = z − 1 = −2 sin²(ωT/2) + j sin ωT`,
//!
//! ```text
//!   G(e^{jωT}) = C̃ (wI − H_N)⁻¹ B̃ + D,   H_N = S⁻¹ (A − I) S,
//! ```
//!
//! the same Hessenberg LU at a complex instead of an imaginary shift. At fast sampling the
//! poles crowd `z = 1` (`λ = e^{pT} ≈ 1 + pT`): `zI − A` is then a small difference of
//! numbers near 1, and both the rounding of `cos ωT` and the backward error `ε‖A‖` of the
//! reduction of `A` are of the size of `ε` *absolute*, i.e. `ε/|pT|` relative to the
//! quantities that set the response. In the delta form `A − I` is formed exactly (the
//! diagonal subtraction is exact for entries in `[½, 2]`), the reduction's error is
//! `ε‖A − I‖`, and `w` is computed without cancellation, so the response keeps its
//! relative accuracy however fast the sampling.
//!
//! | module | owns |
//! | --- | --- |
//! | [`system`] | [`HessenbergSystem`]: the reduced model, its transpose, `G(jω)` into a caller's matrix |
//! | [`reduction`] | the orthogonal Hessenberg similarity of `(A, B, C)`, block by block where `A`'s graph splits |
//! | [`solve`] | [`FreqWorkspace`]: the per-frequency Hessenberg LU and the multi-right-hand-side solves |

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

pub mod reduction;
pub mod solve;
pub mod system;

pub use reduction::{hessenberg_unblocked, UNBLOCKED_MAX};
pub use solve::FreqWorkspace;
pub use system::HessenbergSystem;

use crate::error::{Error, Result};
use crate::singular::TopSingular;
use faer::{c64, Mat, MatRef};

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

/// Where a model's frequency response lives.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Domain {
    /// Continuous time: `G(s)` at `s = jω`.
    #[default]
    Continuous,
    /// Discrete time with sample time `dt` (s): `G(z)` at `z = e^{jω·dt}` (periodic in ω
    /// with period `2π/dt`; the Nyquist frequency is `π/dt`), evaluated in the delta form
    /// of the module docs (the Hessenberg model holds `A − I`).
    Discrete {
        /// Sample time (s), `> 0`.
        dt: f64,
    },
}

impl Domain {
    /// The shift of frequency `omega` (rad/s) for the Hessenberg model of this domain:
    /// `jω`, or `z − 1 = −2 sin²(ω·dt/2) + j sin(ω·dt)` (the delta form); `None` for `ω = ∞`
    /// of a continuous model (where `G = D`).
    pub fn point(self, omega: f64) -> Option<c64> {
        match self {
            Domain::Continuous => omega.is_finite().then_some(c64::new(0.0, omega)),
            Domain::Discrete { dt } => {
                let theta = omega * dt;
                let half = (0.5 * theta).sin();
                Some(c64::new(-2.0 * half * half, theta.sin()))
            }
        }
    }

    /// The state matrix the Hessenberg model of this domain is made of: `A`, or `A − I`.
    pub fn state_matrix(self, a: MatRef<'_, f64>) -> Mat<f64> {
        match self {
            Domain::Continuous => a.to_owned(),
            Domain::Discrete { .. } => delta_form(a),
        }
    }

    /// Checks the sample time and the frequencies (`≥ 0`; `∞` only for a continuous model).
    pub fn check(self, omega: &[f64]) -> Result<()> {
        if let Domain::Discrete { dt } = self {
            crate::error::ensure_positive("dt", dt)?;
            if let Some(i) = omega.iter().position(|w| w.is_infinite()) {
                return Err(Error::input("omega", format!("entry {i} is infinite: a discrete model needs finite ω")));
            }
        }
        match omega.iter().position(|w| w.is_nan() || *w < 0.0) {
            None => Ok(()),
            Some(i) => Err(Error::input("omega", format!("entry {i} must be ≥ 0 (∞ allowed), got {}", omega[i]))),
        }
    }
}

/// `A − I`: the state matrix of the delta form of a discrete model (see the module docs).
pub fn delta_form(a: MatRef<'_, f64>) -> Mat<f64> {
    Mat::from_fn(a.nrows(), a.ncols(), |i, j| if i == j { a[(i, j)] - 1.0 } else { a[(i, j)] })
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
    frequency_response_in(Domain::Continuous, a, b, c, d, omega)
}

/// The frequency response of `domain` at every `ω_k` (rad/s): `G(jω_k)` or `G(e^{jω_k T})`.
pub fn frequency_response_in(
    domain: Domain,
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
    d: MatRef<'_, f64>,
    omega: &[f64],
) -> Result<Vec<Mat<c64>>> {
    domain.check(omega)?;
    let (sys, transposed) = HessenbergSystem::new(domain.state_matrix(a).as_ref(), b, c, d)?.with_fewer_inputs();
    let mut ws = sys.workspace();
    let mut g = Mat::<c64>::zeros(sys.n_outputs(), sys.n_inputs());
    omega
        .iter()
        .map(|&w| {
            sys.response_in(domain, w, &mut ws, g.as_mut())?;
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
    sigma_max_in(Domain::Continuous, a, b, c, d, omega)
}

/// σ_max of the frequency response of `domain` at every `ω_k` of `omega`.
pub fn sigma_max_in(
    domain: Domain,
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
    d: MatRef<'_, f64>,
    omega: &[f64],
) -> Result<Vec<f64>> {
    domain.check(omega)?;
    // σ_max(Gᵀ) = σ_max(G): sweep whichever has fewer right-hand sides.
    let (sys, _) = HessenbergSystem::new(domain.state_matrix(a).as_ref(), b, c, d)?.with_fewer_inputs();
    let mut ws = sys.workspace();
    let mut top = TopSingular::default();
    let mut g = Mat::<c64>::zeros(sys.n_outputs(), sys.n_inputs());
    omega
        .iter()
        .map(|&w| {
            sys.response_in(domain, w, &mut ws, g.as_mut())?;
            Ok(top.compute(g.as_ref(), false))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::singular::largest_singular_value;
    use crate::testing::{dense_response, dense_response_at, random_stable, Rng};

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

    #[test]
    fn discrete_responses_are_on_the_unit_circle() {
        let mut rng = Rng(17);
        let dt = 1e-3;
        for &(n, m, p) in &[(1usize, 1usize, 1usize), (4, 3, 2), (12, 2, 5), (40, 4, 4)] {
            let [a, b, c, d] = random_stable(&mut rng, n, m, p, 1e-3);
            let omega = [0.0, 150.0, 1000.0, std::f64::consts::PI / dt, 9000.0];
            let domain = Domain::Discrete { dt };
            let g = frequency_response_in(domain, a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &omega).unwrap();
            let s = sigma_max_in(domain, a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &omega).unwrap();
            for (k, &w) in omega.iter().enumerate() {
                let want = dense_response_at(&a, &b, &c, &d, c64::new((w * dt).cos(), (w * dt).sin()));
                let err = (&g[k] - &want).norm_l2();
                assert!(err <= 1e-9 * want.norm_l2().max(1.0), "n={n} ω={w}: {err} of {}", want.norm_l2());
                let sv = largest_singular_value(want.as_ref()).unwrap();
                assert!((s[k] - sv).abs() <= 1e-9 * sv.max(1.0), "n={n} ω={w}");
            }
        }
        let [a, b, c, d] = random_stable(&mut rng, 3, 1, 1, 1e-2);
        let (a, b, c, d) = (a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref());
        let e = sigma_max_in(Domain::Discrete { dt }, a, b, c, d, &[f64::INFINITY]).unwrap_err();
        assert!(matches!(e, Error::InvalidInput { argument: "omega", .. }), "{e}");
        let e = sigma_max_in(Domain::Discrete { dt: 0.0 }, a, b, c, d, &[1.0]).unwrap_err();
        assert!(matches!(e, Error::InvalidInput { argument: "dt", .. }), "{e}");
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
