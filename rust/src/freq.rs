//! Batched frequency responses through one Hessenberg reduction.
//!
//! For `G(s) = C (sI − A)⁻¹ B + D` the state matrix is balanced
//! ([`crate::balance`]) and reduced once to upper Hessenberg form by an
//! orthogonal similarity,
//!
//! ```text
//!   A = S H S⁻¹ (S = T·Q, T diagonal, Q orthogonal),   G(jω) = C̃ (jωI − H)⁻¹ B̃ + D,
//!   B̃ = S⁻¹ B,  C̃ = C S,
//! ```
//!
//! so that each frequency costs one `O(n²)` LU factorisation of the Hessenberg matrix
//! `jωI − H` (Gaussian elimination with partial pivoting between neighbouring rows;
//! `U` stays upper triangular) and `O(n² m)` triangular solves, instead of the
//! `O(n³)` of a dense solve. σ_max(G(jω)) is the largest singular value.

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use crate::balance::balance;
use crate::error::{Error, Result};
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
        return Err(Error::input(
            "a",
            format!("must be square, got {}×{}", a.nrows(), a.ncols()),
        ));
    }
    if b.nrows() != n {
        return Err(Error::input(
            "b",
            format!("must have {n} rows (the order of a), got {}", b.nrows()),
        ));
    }
    if c.ncols() != n {
        return Err(Error::input(
            "c",
            format!("must have {n} columns (the order of a), got {}", c.ncols()),
        ));
    }
    let (m, p) = (b.ncols(), c.nrows());
    if d.nrows() != p || d.ncols() != m {
        return Err(Error::input(
            "d",
            format!(
                "must be {p}×{m} (outputs of c × inputs of b), got {}×{}",
                d.nrows(),
                d.ncols()
            ),
        ));
    }
    for (name, mat) in [("a", a), ("b", b), ("c", c), ("d", d)] {
        for j in 0..mat.ncols() {
            for i in 0..mat.nrows() {
                let v = mat[(i, j)];
                if !v.is_finite() {
                    return Err(Error::input(
                        name,
                        format!("entry ({i}, {j}) is not finite ({v})"),
                    ));
                }
            }
        }
    }
    Ok((n, m, p))
}

/// A model in balanced upper Hessenberg coordinates, ready for fast frequency sweeps.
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
}

/// Scratch space for [`HessenbergSystem::response_into`]; reuse it across frequencies.
///
/// Complex numbers are stored as separate real and imaginary arrays (so the inner loops
/// vectorise), matrices column-major.
#[derive(Debug, Clone)]
pub struct FreqWorkspace {
    n: usize,
    /// LU factors of `jωI − H`: `U` on and above the diagonal, the multiplier of step
    /// `k` at `(k + 1, k)`.
    ur: Vec<f64>,
    ui: Vec<f64>,
    /// Whether rows `k` and `k + 1` were swapped at step `k`.
    swapped: Vec<bool>,
    /// The `n × m` solution `(jωI − H)⁻¹ B̃`.
    xr: Vec<f64>,
    xi: Vec<f64>,
}

impl FreqWorkspace {
    /// Workspace for a model of order `n` with `m` inputs.
    pub fn new(n: usize, m: usize) -> Self {
        FreqWorkspace {
            n,
            ur: vec![0.0; n * n],
            ui: vec![0.0; n * n],
            swapped: vec![false; n],
            xr: vec![0.0; n * m],
            xi: vec![0.0; n * m],
        }
    }

    /// Entry `(i, q)` of the last solution `X = (jωI − H)⁻¹ B̃`.
    pub fn solution(&self, i: usize, q: usize) -> c64 {
        c64::new(self.xr[q * self.n + i], self.xi[q * self.n + i])
    }

    /// Solves `(jωI − H) y = rhs` in place with the factors of the last
    /// [`HessenbergSystem::response_into`] call.
    pub fn solve_vector(&self, y: &mut [c64]) {
        let n = self.n;
        let u = |r: usize, c: usize| c64::new(self.ur[c * n + r], self.ui[c * n + r]);
        for k in 0..n.saturating_sub(1) {
            if self.swapped[k] {
                y.swap(k, k + 1);
            }
            let yk = y[k];
            y[k + 1] -= u(k + 1, k) * yk;
        }
        for i in (0..n).rev() {
            let mut s = y[i];
            for j in i + 1..n {
                s -= u(i, j) * y[j];
            }
            y[i] = s / u(i, i);
        }
    }

    /// Factors `jωI − H` and overwrites `X` (holding `B̃`) with `(jωI − H)⁻¹ B̃`.
    fn factor_and_solve(&mut self, h: MatRef<'_, f64>, omega: f64, m: usize) -> Result<()> {
        let n = self.n;
        let (ur, ui) = (&mut self.ur, &mut self.ui);
        for c in 0..n {
            let col = h.col(c);
            for r in 0..(c + 2).min(n) {
                ur[c * n + r] = -col[r];
                ui[c * n + r] = 0.0;
            }
            ui[c * n + c] = omega;
        }
        let singular = || Error::Numerical(format!("jω = {omega}j is an eigenvalue of a"));
        // Hessenberg LU with partial pivoting between rows k and k + 1.
        for k in 0..n - 1 {
            let (akr, aki) = (ur[k * n + k], ui[k * n + k]);
            let (skr, ski) = (ur[k * n + k + 1], ui[k * n + k + 1]);
            let swap = skr * skr + ski * ski > akr * akr + aki * aki;
            self.swapped[k] = swap;
            if swap {
                for c in k..n {
                    ur.swap(c * n + k, c * n + k + 1);
                    ui.swap(c * n + k, c * n + k + 1);
                }
                for q in 0..m {
                    self.xr.swap(q * n + k, q * n + k + 1);
                    self.xi.swap(q * n + k, q * n + k + 1);
                }
            }
            let pivot = c64::new(ur[k * n + k], ui[k * n + k]);
            if pivot == c64::new(0.0, 0.0) {
                return Err(singular());
            }
            let l = c64::new(ur[k * n + k + 1], ui[k * n + k + 1]) / pivot;
            ur[k * n + k + 1] = l.re;
            ui[k * n + k + 1] = l.im;
            for c in k + 1..n {
                let (vr, vi) = (ur[c * n + k], ui[c * n + k]);
                ur[c * n + k + 1] -= l.re * vr - l.im * vi;
                ui[c * n + k + 1] -= l.re * vi + l.im * vr;
            }
            for q in 0..m {
                let (vr, vi) = (self.xr[q * n + k], self.xi[q * n + k]);
                self.xr[q * n + k + 1] -= l.re * vr - l.im * vi;
                self.xi[q * n + k + 1] -= l.re * vi + l.im * vr;
            }
        }
        if ur[n * n - 1] == 0.0 && ui[n * n - 1] == 0.0 {
            return Err(singular());
        }
        // Column-oriented back substitution: contiguous axpys on the columns of U.
        for q in 0..m {
            let xr = &mut self.xr[q * n..(q + 1) * n];
            let xi = &mut self.xi[q * n..(q + 1) * n];
            for i in (0..n).rev() {
                let v = c64::new(xr[i], xi[i]) / c64::new(ur[i * n + i], ui[i * n + i]);
                xr[i] = v.re;
                xi[i] = v.im;
                let (cr, ci) = (&ur[i * n..i * n + i], &ui[i * n..i * n + i]);
                for (((yr, yi), &a), &b) in
                    xr[..i].iter_mut().zip(xi[..i].iter_mut()).zip(cr).zip(ci)
                {
                    *yr -= a * v.re - b * v.im;
                    *yi -= a * v.im + b * v.re;
                }
            }
        }
        Ok(())
    }
}

impl HessenbergSystem {
    /// Validates, balances and reduces `(A, B, C, D)`.
    pub fn new(
        a: MatRef<'_, f64>,
        b: MatRef<'_, f64>,
        c: MatRef<'_, f64>,
        d: MatRef<'_, f64>,
    ) -> Result<Self> {
        check_system(a, b, c, d)?;
        let bal = balance(a, b, c);
        Ok(Self::from_balanced(bal.a, bal.b, bal.c, d.to_owned()))
    }

    /// Reduces an already validated (and typically balanced) model.
    pub fn from_balanced(a: Mat<f64>, b: Mat<f64>, c: Mat<f64>, d: Mat<f64>) -> Self {
        let n = a.nrows();
        let (mut h, mut b, mut c) = (a, b, c);
        if n > 2 {
            let par = Par::Seq;
            let bs =
                faer::linalg::qr::no_pivoting::factor::recommended_block_size::<f64>(n - 1, n - 1);
            let mut factor = Mat::<f64>::zeros(bs, n - 1);
            let req = StackReq::any_of(&[
                hessenberg::hessenberg_in_place_scratch::<f64>(n, bs, par, Default::default()),
                householder::apply_block_householder_sequence_transpose_on_the_left_in_place_scratch::<f64>(
                    n - 1,
                    bs,
                    b.ncols(),
                ),
                householder::apply_block_householder_sequence_on_the_right_in_place_scratch::<f64>(
                    n - 1,
                    bs,
                    c.nrows(),
                ),
            ]);
            let mut buf = MemBuffer::new(req);
            let stack = MemStack::new(&mut buf);
            hessenberg::hessenberg_in_place(
                h.as_mut(),
                factor.as_mut(),
                par,
                stack,
                Default::default(),
            );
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
        HessenbergSystem { h, b, c, d }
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
    pub fn response_into(
        &self,
        omega: f64,
        ws: &mut FreqWorkspace,
        mut g: MatMut<'_, c64>,
    ) -> Result<()> {
        let (n, m, p) = (self.n_states(), self.n_inputs(), self.n_outputs());
        for j in 0..m {
            for i in 0..p {
                g[(i, j)] = c64::new(self.d[(i, j)], 0.0);
            }
        }
        if omega.is_infinite() || n == 0 {
            return Ok(());
        }
        for q in 0..m {
            for i in 0..n {
                ws.xr[q * n + i] = self.b[(i, q)];
                ws.xi[q * n + i] = 0.0;
            }
        }
        ws.factor_and_solve(self.h.as_ref(), omega, m)?;
        for q in 0..m {
            let (xr, xi) = (&ws.xr[q * n..(q + 1) * n], &ws.xi[q * n..(q + 1) * n]);
            for r in 0..p {
                let (mut sr, mut si) = (0.0, 0.0);
                for i in 0..n {
                    let cri = self.c[(r, i)];
                    sr += cri * xr[i];
                    si += cri * xi[i];
                }
                g[(r, q)] += c64::new(sr, si);
            }
        }
        Ok(())
    }
}

/// Largest singular value of a complex matrix (vector norm for a single row or column).
pub fn largest_singular_value(g: MatRef<'_, c64>) -> Result<f64> {
    if g.nrows() == 0 || g.ncols() == 0 {
        return Ok(0.0);
    }
    if g.nrows() == 1 || g.ncols() == 1 {
        let mut s = 0.0;
        for j in 0..g.ncols() {
            for i in 0..g.nrows() {
                s += g[(i, j)].norm_sqr();
            }
        }
        return Ok(s.sqrt());
    }
    let sv = g
        .singular_values()
        .map_err(|e| Error::Numerical(format!("singular values did not converge: {e:?}")))?;
    Ok(sv.into_iter().fold(0.0, f64::max))
}

fn check_omega(omega: &[f64]) -> Result<()> {
    match omega.iter().position(|w| w.is_nan() || *w < 0.0) {
        None => Ok(()),
        Some(i) => Err(Error::input(
            "omega",
            format!("entry {i} must be ≥ 0 (∞ allowed), got {}", omega[i]),
        )),
    }
}

/// `G(jω_k)` for every `ω_k` of `omega` (rad/s, `≥ 0`, `∞` gives `D`): one p×m matrix each.
pub fn frequency_response(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
    d: MatRef<'_, f64>,
    omega: &[f64],
) -> Result<Vec<Mat<c64>>> {
    check_omega(omega)?;
    let sys = HessenbergSystem::new(a, b, c, d)?;
    let mut ws = sys.workspace();
    omega
        .iter()
        .map(|&w| {
            let mut g = Mat::<c64>::zeros(sys.n_outputs(), sys.n_inputs());
            sys.response_into(w, &mut ws, g.as_mut())?;
            Ok(g)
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
    let sys = HessenbergSystem::new(a, b, c, d)?;
    let mut ws = sys.workspace();
    let mut g = Mat::<c64>::zeros(sys.n_outputs(), sys.n_inputs());
    omega
        .iter()
        .map(|&w| {
            sys.response_into(w, &mut ws, g.as_mut())?;
            largest_singular_value(g.as_ref())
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
    pub(crate) fn random_stable(
        rng: &mut Rng,
        n: usize,
        m: usize,
        p: usize,
        zeta_min: f64,
    ) -> [Mat<f64>; 4] {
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
                + if i == j {
                    c64::new(-a[(i, i)], w)
                } else {
                    c64::new(0.0, 0.0)
                }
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
        for &(n, m, p) in &[
            (1usize, 1usize, 1usize),
            (2, 2, 1),
            (5, 3, 2),
            (20, 2, 4),
            (60, 4, 3),
        ] {
            let [a, b, c, d] = random_stable(&mut rng, n, m, p, 1e-3);
            let omega = [0.0, 0.3, 1.0, 7.5, 120.0, f64::INFINITY];
            let g =
                frequency_response(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &omega).unwrap();
            let s = sigma_max(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &omega).unwrap();
            for (k, &w) in omega.iter().enumerate() {
                let want = if w.is_infinite() {
                    Mat::<c64>::from_fn(p, m, |i, j| c64::new(d[(i, j)], 0.0))
                } else {
                    dense_response(&a, &b, &c, &d, w)
                };
                let err = (&g[k] - &want).norm_l2();
                assert!(
                    err <= 1e-9 * want.norm_l2().max(1.0),
                    "n={n} ω={w}: {err} of {}",
                    want.norm_l2()
                );
                let sv = largest_singular_value(want.as_ref()).unwrap();
                assert!((s[k] - sv).abs() <= 1e-9 * sv.max(1.0), "n={n} ω={w}");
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
        assert!(matches!(
            e,
            Error::InvalidInput {
                argument: "omega",
                ..
            }
        ));
    }
}
