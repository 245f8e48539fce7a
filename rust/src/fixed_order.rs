//! # Fixed-order H∞ objective (HIFOO style)
//!
//! The generalized plant (with `D22 = 0`)
//!
//! ```text
//!   ẋ = A x + B1 w + B2 u,   z = C1 x + D11 w + D12 u,   y = C2 x + D21 w
//! ```
//!
//! closed by the order-`k` controller `ẋ_K = A_K x_K + B_K y`, `u = C_K x_K + D_K y`
//! (the LFT sign convention) gives the closed loop `w → z`
//!
//! ```text
//!   A_cl = [A + B2 D_K C2, B2 C_K; B_K C2, A_K],   B_cl = [B1 + B2 D_K D21; B_K D21],
//!   C_cl = [C1 + D12 D_K C2, D12 C_K],             D_cl = D11 + D12 D_K D21.
//! ```
//!
//! The optimisation variables are the `(k + nu)(k + ny)` entries of the controller, stored as
//! one vector `x = [vec(A_K); vec(B_K); vec(C_K); vec(D_K)]` (each block row-major).
//! Two objectives, both with their gradient with respect to `x`:
//!
//! * phase 1 (stabilisation): `f(x) = max(α(A_cl), α(A_K))`, the spectral abscissa
//!   `α(M) = max Re λ(M)`. For a simple active eigenvalue `λ` with right and left
//!   eigenvectors `M v = λ v`, `uᴴ M = λ uᴴ`, `∂α/∂M = Re(ū vᵀ) / Re… = Re(ū vᵀ / (uᴴ v))`;
//! * phase 2 (performance): `f(x) = max(‖T_zw‖∞, ε‖K‖∞)`, `+∞` when `A_cl` or `A_K` is not
//!   stable (with a bound `stop_above`: any attained σ_max at or above it, gradient zero).
//!   The gradient of `σ_max(G(jω))` at the peak frequency with respect to the closed-loop
//!   matrices comes from [`crate::hinf::hinf_gradient`].
//!
//! The norm is the maximum of smooth pieces, the local maxima over frequency
//! `f_i(x) = max_{ω near ω_i} σ_max(T_zw(x, jω))`, whose gradient is that of σ_max at the
//! maximiser (envelope theorem): [`hinf_peaks`] follows each piece from a start frequency, for
//! the SQP on the peaks of the Python driver.
//!
//! Closed-loop gradients `(G_A, G_B, G_C, G_D)` chain to the controller through the
//! affine maps above (blocks `G_A = [G11, G12; G21, G22]`, `G_B = [G_B1; G_B2]`,
//! `G_C = [G_C1, G_C2]`):
//!
//! ```text
//!   ∂f/∂D_K = B2ᵀ (G11 C2ᵀ + G_B1 D21ᵀ) + D12ᵀ (G_C1 C2ᵀ + G_D D21ᵀ),
//!   ∂f/∂C_K = B2ᵀ G12 + D12ᵀ G_C2,   ∂f/∂B_K = G21 C2ᵀ + G_B2 D21ᵀ,   ∂f/∂A_K = G22.
//! ```
//!
//! A plant with `D22 ≠ 0` is reduced to this case by the loop transformation
//! `K̃ = K (I − D22 K)⁻¹` (done by the Python driver); the kernel rejects it.

use crate::error::{ensure_finite, Error, Result};
use crate::hinf::{hinf_gradient, hinf_norm, local_peaks, HamiltonianSolve, NormOptions};
use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{evd_real, evd_scratch, ComputeEigenvectors};
use faer::{Mat, MatRef, Par};

/// The generalized plant's matrices (`D22 = 0`).
#[derive(Debug, Clone)]
pub struct FixedOrderPlant {
    /// State matrix, `n × n`.
    pub a: Mat<f64>,
    /// Exogenous input map, `n × nw`.
    pub b1: Mat<f64>,
    /// Control input map, `n × nu`.
    pub b2: Mat<f64>,
    /// Performance output map, `nz × n`.
    pub c1: Mat<f64>,
    /// Measurement map, `ny × n`.
    pub c2: Mat<f64>,
    /// `w → z` feedthrough, `nz × nw`.
    pub d11: Mat<f64>,
    /// `u → z` feedthrough, `nz × nu`.
    pub d12: Mat<f64>,
    /// `w → y` feedthrough, `ny × nw`.
    pub d21: Mat<f64>,
}

fn check_shape(name: &'static str, m: MatRef<'_, f64>, rows: usize, cols: usize) -> Result<()> {
    if m.nrows() != rows || m.ncols() != cols {
        return Err(Error::input(name, format!("expected shape ({rows}, {cols}), got ({}, {})", m.nrows(), m.ncols())));
    }
    let values: Vec<f64> = (0..cols).flat_map(|j| (0..rows).map(move |i| m[(i, j)])).collect();
    ensure_finite(name, &values)
}

impl FixedOrderPlant {
    /// Validates the nine matrices; `d22` must be zero (see the module docs).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        a: MatRef<'_, f64>,
        b1: MatRef<'_, f64>,
        b2: MatRef<'_, f64>,
        c1: MatRef<'_, f64>,
        c2: MatRef<'_, f64>,
        d11: MatRef<'_, f64>,
        d12: MatRef<'_, f64>,
        d21: MatRef<'_, f64>,
        d22: MatRef<'_, f64>,
    ) -> Result<Self> {
        let n = a.nrows();
        check_shape("A", a, n, n)?;
        let (nw, nu, nz, ny) = (b1.ncols(), b2.ncols(), c1.nrows(), c2.nrows());
        if n == 0 || nw == 0 || nu == 0 || nz == 0 || ny == 0 {
            return Err(Error::input(
                "A",
                format!("every dimension must be nonzero, got n={n}, nw={nw}, nu={nu}, nz={nz}, ny={ny}"),
            ));
        }
        check_shape("B1", b1, n, nw)?;
        check_shape("B2", b2, n, nu)?;
        check_shape("C1", c1, nz, n)?;
        check_shape("C2", c2, ny, n)?;
        check_shape("D11", d11, nz, nw)?;
        check_shape("D12", d12, nz, nu)?;
        check_shape("D21", d21, ny, nw)?;
        check_shape("D22", d22, ny, nu)?;
        if (0..nu).any(|j| (0..ny).any(|i| d22[(i, j)] != 0.0)) {
            return Err(Error::input(
                "D22",
                "must be zero for the fixed-order objective; transform the loop first \
                 (K̃ = K (I − D22 K)⁻¹, as smartbeam_rs.hifoo does)",
            ));
        }
        Ok(Self {
            a: a.to_owned(),
            b1: b1.to_owned(),
            b2: b2.to_owned(),
            c1: c1.to_owned(),
            c2: c2.to_owned(),
            d11: d11.to_owned(),
            d12: d12.to_owned(),
            d21: d21.to_owned(),
        })
    }

    /// Number of plant states.
    pub fn n_states(&self) -> usize {
        self.a.nrows()
    }
    /// Number of control inputs.
    pub fn nu(&self) -> usize {
        self.b2.ncols()
    }
    /// Number of measurements.
    pub fn ny(&self) -> usize {
        self.c2.nrows()
    }
    /// Number of optimisation variables of an order-`order` controller.
    pub fn n_variables(&self, order: usize) -> usize {
        (order + self.nu()) * (order + self.ny())
    }
}

/// The four matrices of a controller `u = C_K x_K + D_K y`, `ẋ_K = A_K x_K + B_K y`.
#[derive(Debug, Clone)]
pub struct ControllerMatrices {
    /// `k × k`.
    pub a: Mat<f64>,
    /// `k × ny`.
    pub b: Mat<f64>,
    /// `nu × k`.
    pub c: Mat<f64>,
    /// `nu × ny`.
    pub d: Mat<f64>,
}

impl ControllerMatrices {
    /// Unpacks `x = [vec(A_K); vec(B_K); vec(C_K); vec(D_K)]` (row-major blocks).
    pub fn from_vector(order: usize, nu: usize, ny: usize, x: &[f64]) -> Result<Self> {
        let expected = (order + nu) * (order + ny);
        if x.len() != expected {
            return Err(Error::input(
                "x",
                format!("an order-{order} controller with nu={nu}, ny={ny} has {expected} entries, got {}", x.len()),
            ));
        }
        ensure_finite("x", x)?;
        let mut offset = 0;
        let mut block = |rows: usize, cols: usize| {
            let m = Mat::from_fn(rows, cols, |i, j| x[offset + i * cols + j]);
            offset += rows * cols;
            m
        };
        let a = block(order, order);
        let b = block(order, ny);
        let c = block(nu, order);
        let d = block(nu, ny);
        Ok(Self { a, b, c, d })
    }

    /// Packs the matrices into the vector layout of [`ControllerMatrices::from_vector`].
    pub fn to_vector(&self) -> Vec<f64> {
        let mut x = Vec::with_capacity(
            self.a.nrows() * self.a.ncols()
                + self.b.nrows() * self.b.ncols()
                + self.c.nrows() * self.c.ncols()
                + self.d.nrows() * self.d.ncols(),
        );
        for m in [&self.a, &self.b, &self.c, &self.d] {
            for i in 0..m.nrows() {
                for j in 0..m.ncols() {
                    x.push(m[(i, j)]);
                }
            }
        }
        x
    }

    /// Controller order `k`.
    pub fn order(&self) -> usize {
        self.a.nrows()
    }
}

/// The closed loop `w → z` (see the module docs).
#[derive(Debug, Clone)]
pub struct ClosedLoop {
    /// `(n + k) × (n + k)`.
    pub a: Mat<f64>,
    /// `(n + k) × nw`.
    pub b: Mat<f64>,
    /// `nz × (n + k)`.
    pub c: Mat<f64>,
    /// `nz × nw`.
    pub d: Mat<f64>,
}

fn check_controller(plant: &FixedOrderPlant, k: &ControllerMatrices) -> Result<()> {
    let (order, nu, ny) = (k.order(), plant.nu(), plant.ny());
    let ok = k.a.ncols() == order
        && (k.b.nrows(), k.b.ncols()) == (order, ny)
        && (k.c.nrows(), k.c.ncols()) == (nu, order)
        && (k.d.nrows(), k.d.ncols()) == (nu, ny);
    if ok {
        Ok(())
    } else {
        Err(Error::input("controller", format!("must map {ny} measurements to {nu} inputs with square A_K")))
    }
}

/// Assembles the closed-loop matrices of the lower LFT.
pub fn closed_loop(plant: &FixedOrderPlant, k: &ControllerMatrices) -> Result<ClosedLoop> {
    check_controller(plant, k)?;
    let (n, order) = (plant.n_states(), k.order());
    let m = n + order;
    let b2dk = &plant.b2 * &k.d;
    let d12dk = &plant.d12 * &k.d;
    let a11 = &plant.a + &b2dk * &plant.c2;
    let a12 = &plant.b2 * &k.c;
    let a21 = &k.b * &plant.c2;
    let mut a = Mat::zeros(m, m);
    a.submatrix_mut(0, 0, n, n).copy_from(&a11);
    a.submatrix_mut(0, n, n, order).copy_from(&a12);
    a.submatrix_mut(n, 0, order, n).copy_from(&a21);
    a.submatrix_mut(n, n, order, order).copy_from(&k.a);
    let nw = plant.b1.ncols();
    let nz = plant.c1.nrows();
    let mut b = Mat::zeros(m, nw);
    b.submatrix_mut(0, 0, n, nw).copy_from(&plant.b1 + &b2dk * &plant.d21);
    b.submatrix_mut(n, 0, order, nw).copy_from(&k.b * &plant.d21);
    let mut c = Mat::zeros(nz, m);
    c.submatrix_mut(0, 0, nz, n).copy_from(&plant.c1 + &d12dk * &plant.c2);
    c.submatrix_mut(0, n, nz, order).copy_from(&plant.d12 * &k.c);
    let d = &plant.d11 + &d12dk * &plant.d21;
    Ok(ClosedLoop { a, b, c, d })
}

/// Chains closed-loop gradients `(G_A, G_B, G_C, G_D)` to the controller matrices.
/// `g_b`, `g_c`, `g_d` may be `None` (zero), as for the spectral abscissa.
pub fn chain_gradient(
    plant: &FixedOrderPlant,
    order: usize,
    g_a: MatRef<'_, f64>,
    g_bcd: Option<(MatRef<'_, f64>, MatRef<'_, f64>, MatRef<'_, f64>)>,
) -> ControllerMatrices {
    let n = plant.n_states();
    let g11 = g_a.submatrix(0, 0, n, n);
    let g12 = g_a.submatrix(0, n, n, order);
    let g21 = g_a.submatrix(n, 0, order, n);
    let g22 = g_a.submatrix(n, n, order, order);
    let b2t = plant.b2.transpose();
    let c2t = plant.c2.transpose();
    let mut dd = b2t * (g11 * c2t);
    let mut dc = b2t * g12;
    let mut db = g21 * c2t;
    if let Some((g_b, g_c, g_d)) = g_bcd {
        let d12t = plant.d12.transpose();
        let d21t = plant.d21.transpose();
        let gb1 = g_b.submatrix(0, 0, n, g_b.ncols());
        let gb2 = g_b.submatrix(n, 0, order, g_b.ncols());
        let gc1 = g_c.submatrix(0, 0, g_c.nrows(), n);
        let gc2 = g_c.submatrix(0, n, g_c.nrows(), order);
        dd += b2t * (gb1 * d21t) + d12t * (gc1 * c2t + g_d * d21t);
        dc += d12t * gc2;
        db += gb2 * d21t;
    }
    ControllerMatrices { a: g22.to_owned(), b: db, c: dc, d: dd }
}

/// The spectral abscissa `α(M) = max Re λ(M)` and its gradient `Re(ū vᵀ / (uᴴ v))`.
#[derive(Debug, Clone)]
pub struct SpectralAbscissa {
    /// `α(M)`.
    pub value: f64,
    /// `∂α/∂M` (valid where the active eigenvalue is simple; one element of the
    /// Clarke subdifferential otherwise).
    pub gradient: Mat<f64>,
}

/// Computes the spectral abscissa of a real square matrix and its gradient.
pub fn spectral_abscissa(m: MatRef<'_, f64>) -> Result<SpectralAbscissa> {
    let n = m.nrows();
    if m.ncols() != n {
        return Err(Error::input("a", format!("must be square, got ({n}, {})", m.ncols())));
    }
    if n == 0 {
        return Ok(SpectralAbscissa { value: f64::NEG_INFINITY, gradient: Mat::zeros(0, 0) });
    }
    let mut s_re = Diag::<f64>::zeros(n);
    let mut s_im = Diag::<f64>::zeros(n);
    let mut ul = Mat::<f64>::zeros(n, n);
    let mut ur = Mat::<f64>::zeros(n, n);
    let par = Par::Seq;
    let mut buf = MemBuffer::new(evd_scratch::<f64>(
        n,
        ComputeEigenvectors::Yes,
        ComputeEigenvectors::Yes,
        par,
        Default::default(),
    ));
    evd_real(
        m,
        s_re.as_mut(),
        s_im.as_mut(),
        Some(ul.as_mut()),
        Some(ur.as_mut()),
        par,
        MemStack::new(&mut buf),
        Default::default(),
    )
    .map_err(|_| Error::Numerical("spectral abscissa: the eigenvalue iteration did not converge".into()))?;
    // The active eigenvalue: largest real part; of a conjugate pair, the first column
    // (LAPACK packing: vectors re + i·im in columns j, j+1, eigenvalue s_re[j] + i s_im[j]).
    let mut j = 0;
    let mut best: Option<(usize, bool)> = None;
    let mut value = f64::NEG_INFINITY;
    while j < n {
        let pair = s_im[j] != 0.0 && j + 1 < n;
        if s_re[j] > value {
            value = s_re[j];
            best = Some((j, pair));
        }
        j += if pair { 2 } else { 1 };
    }
    let (j, pair) = best.ok_or_else(|| Error::Numerical("spectral abscissa: no finite eigenvalue".into()))?;
    // v = right vector, u = left vector (uᴴ M = λ uᴴ); gradient Re(ū vᵀ / (uᴴ v)).
    let (vr, vi, ur_, ui) = if pair {
        (ur.col(j), Some(ur.col(j + 1)), ul.col(j), Some(ul.col(j + 1)))
    } else {
        (ur.col(j), None, ul.col(j), None)
    };
    let im = |c: Option<faer::ColRef<'_, f64>>, i: usize| c.map_or(0.0, |c| c[i]);
    // uᴴ v = Σ (ur − i ui)(vr + i vi)
    let (mut den_re, mut den_im) = (0.0, 0.0);
    for i in 0..n {
        let (a, b) = (ur_[i], im(ui, i));
        let (c, d) = (vr[i], im(vi, i));
        den_re += a * c + b * d;
        den_im += a * d - b * c;
    }
    let den2 = den_re * den_re + den_im * den_im;
    if den2 == 0.0 || !den2.is_finite() {
        return Err(Error::Numerical("spectral abscissa: defective active eigenvalue".into()));
    }
    // ū_i v_k / (uᴴ v): ū_i = ur_i − i ui_i.
    let gradient = Mat::from_fn(n, n, |i, k| {
        let (a, b) = (ur_[i], -im(ui, i));
        let (c, d) = (vr[k], im(vi, k));
        let (p_re, p_im) = (a * c - b * d, a * d + b * c);
        (p_re * den_re + p_im * den_im) / den2
    });
    Ok(SpectralAbscissa { value, gradient })
}

/// Which objective to evaluate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// `max(α(A_cl), α(A_K))`.
    Stabilize,
    /// `max(‖T_zw‖∞, ε‖K‖∞)`, `+∞` when unstable.
    Hinf,
}

/// One objective value with its gradient.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// The objective value (`+∞` when phase 2 meets an unstable loop).
    pub value: f64,
    /// Gradient in the layout of [`ControllerMatrices::to_vector`] (zero when `value` is infinite).
    pub gradient: Vec<f64>,
    /// Peak frequency of the active H∞ norm (rad/s, `INFINITY` at ω = ∞, `NAN` in phase 1).
    pub peak_frequency: f64,
}

/// Phase-1 objective `max(α(A_cl), α(A_K))` (just `α(A_cl)` when `stable_controller` is
/// false) and its gradient.
pub fn stability_objective(
    plant: &FixedOrderPlant,
    k: &ControllerMatrices,
    stable_controller: bool,
) -> Result<Evaluation> {
    let order = k.order();
    let cl = closed_loop(plant, k)?;
    let sa_cl = spectral_abscissa(cl.a.as_ref())?;
    let sa_k = if stable_controller {
        spectral_abscissa(k.a.as_ref())?
    } else {
        SpectralAbscissa { value: f64::NEG_INFINITY, gradient: Mat::zeros(order, order) }
    };
    let gradient = if order > 0 && sa_k.value > sa_cl.value {
        ControllerMatrices {
            a: sa_k.gradient,
            b: Mat::zeros(order, plant.ny()),
            c: Mat::zeros(plant.nu(), order),
            d: Mat::zeros(plant.nu(), plant.ny()),
        }
    } else {
        chain_gradient(plant, order, sa_cl.gradient.as_ref(), None)
    };
    Ok(Evaluation { value: sa_cl.value.max(sa_k.value), gradient: gradient.to_vector(), peak_frequency: f64::NAN })
}

/// Options of the performance objective.
#[derive(Debug, Clone)]
pub struct HinfOptions {
    /// Weight `ε ≥ 0` of the controller's own norm.
    pub eps: f64,
    /// Relative tolerance of the H∞ norms.
    pub tol: f64,
    /// Last peak frequency of the closed loop (warm start), if known.
    pub warm_frequency: Option<f64>,
    /// Require a stable controller: `A_K` enters both objectives (phase 2 is `+∞` when `A_K`
    /// is not stable). Without it only the closed loop must be stable.
    pub stable_controller: bool,
    /// Diagonal scalings `(s_u, s_y)` under which `‖K‖∞` is measured: the norm is that of
    /// `diag(s_u) K diag(s_y)` (the physical controller of a normalised plant). Empty: none.
    pub controller_scaling: (Vec<f64>, Vec<f64>),
    /// Phase 2 stops at the first attained σ_max at or above this bound
    /// ([`NormOptions::stop_above`]): the value is then that lower bound, with a zero
    /// gradient (a line search's rejected trial point needs neither the norm nor its gradient).
    pub stop_above: Option<f64>,
}

impl Default for HinfOptions {
    fn default() -> Self {
        Self {
            eps: 0.0,
            tol: 1e-10,
            warm_frequency: None,
            stable_controller: true,
            controller_scaling: (Vec::new(), Vec::new()),
            stop_above: None,
        }
    }
}

fn scale_rows(m: &Mat<f64>, s: &[f64]) -> Mat<f64> {
    if s.is_empty() {
        return m.clone();
    }
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| s[i] * m[(i, j)])
}

fn scale_cols(m: &Mat<f64>, s: &[f64]) -> Mat<f64> {
    if s.is_empty() {
        return m.clone();
    }
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)] * s[j])
}

fn controller_norm(k: &ControllerMatrices, opts: &HinfOptions) -> Result<(f64, ControllerMatrices)> {
    let (su, sy) = (&opts.controller_scaling.0, &opts.controller_scaling.1);
    let b = scale_cols(&k.b, sy);
    let c = scale_rows(&k.c, su);
    let d = scale_cols(&scale_rows(&k.d, su), sy);
    let nopts = NormOptions { tol: opts.tol, ..NormOptions::default() };
    let res = hinf_norm(k.a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &nopts)?;
    if !res.value.is_finite() {
        return Ok((res.value, k.clone()));
    }
    let g = hinf_gradient(k.a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), res.peak_frequency)?;
    let grad = ControllerMatrices {
        a: g.a,
        b: scale_cols(&g.b, sy),
        c: scale_rows(&g.c, su),
        d: scale_cols(&scale_rows(&g.d, su), sy),
    };
    Ok((res.value, grad))
}

/// Phase-2 objective `max(‖T_zw‖∞, ε‖K‖∞)` and its gradient (`+∞` when unstable).
pub fn hinf_objective(plant: &FixedOrderPlant, k: &ControllerMatrices, opts: &HinfOptions) -> Result<Evaluation> {
    let order = k.order();
    let (nu, ny) = (plant.nu(), plant.ny());
    let unstable =
        Evaluation { value: f64::INFINITY, gradient: vec![0.0; (order + nu) * (order + ny)], peak_frequency: f64::NAN };
    if opts.stable_controller && order > 0 && spectral_abscissa(k.a.as_ref())?.value >= 0.0 {
        return Ok(unstable);
    }
    let cl = closed_loop(plant, k)?;
    // An optimiser's loops approach all-pass responses (σ_max near the level over wide
    // bands): their squared spectra were in doubt in 45 % of the tests of the paper-plant
    // and 8-element searches, each costing a square-reduced solve on top of the structured
    // one; always structured, an evaluation of the 12-element loop took 24 instead of 37 ms.
    let nopts = NormOptions {
        tol: opts.tol,
        warm_frequency: opts.warm_frequency,
        stop_above: opts.stop_above,
        hamiltonian: HamiltonianSolve::Structured,
        ..NormOptions::default()
    };
    let res = hinf_norm(cl.a.as_ref(), cl.b.as_ref(), cl.c.as_ref(), cl.d.as_ref(), &nopts)?;
    if !res.value.is_finite() {
        return Ok(unstable);
    }
    if opts.stop_above.is_some_and(|bound| res.value >= bound) {
        return Ok(Evaluation { value: res.value, gradient: unstable.gradient, peak_frequency: res.peak_frequency });
    }
    if opts.eps > 0.0 {
        let (k_norm, k_grad) = controller_norm(k, opts)?;
        if opts.eps * k_norm > res.value {
            let gradient = k_grad.to_vector().into_iter().map(|g| opts.eps * g).collect();
            return Ok(Evaluation { value: opts.eps * k_norm, gradient, peak_frequency: res.peak_frequency });
        }
    }
    let g = hinf_gradient(cl.a.as_ref(), cl.b.as_ref(), cl.c.as_ref(), cl.d.as_ref(), res.peak_frequency)?;
    let grad = chain_gradient(plant, order, g.a.as_ref(), Some((g.b.as_ref(), g.c.as_ref(), g.d.as_ref())));
    Ok(Evaluation { value: res.value, gradient: grad.to_vector(), peak_frequency: res.peak_frequency })
}

/// One smooth piece of the phase-2 objective: a local maximum of `σ_max(T_zw(jω))` over `ω`.
#[derive(Debug, Clone)]
pub struct Peak {
    /// The frequency of the local maximum (normalised units of the plant).
    pub frequency: f64,
    /// `σ_max(T_zw(j·frequency))`.
    pub value: f64,
    /// Its gradient in the layout of [`ControllerMatrices::to_vector`].
    pub gradient: Vec<f64>,
}

/// The pieces `f_i(x) = max_{ω near ω_i} σ_max(T_zw(x, jω))` of `‖T_zw‖∞ = max_i f_i` reached
/// from each start frequency `ω_i` ([`crate::hinf::local_peaks`]), with their gradients chained
/// to the controller. The closed loop's stability is not decided here (that is
/// [`hinf_objective`]'s, which a caller evaluates at the same point); the `ε‖K‖∞` term is not
/// a piece.
pub fn hinf_peaks(plant: &FixedOrderPlant, k: &ControllerMatrices, starts: &[f64], gain_tol: f64) -> Result<Vec<Peak>> {
    let cl = closed_loop(plant, k)?;
    let peaks = local_peaks(cl.a.as_ref(), cl.b.as_ref(), cl.c.as_ref(), cl.d.as_ref(), starts, gain_tol)?;
    Ok(peaks
        .into_iter()
        .map(|p| {
            let g = &p.gradient;
            let grad = chain_gradient(plant, k.order(), g.a.as_ref(), Some((g.b.as_ref(), g.c.as_ref(), g.d.as_ref())));
            Peak { frequency: p.frequency, value: p.value, gradient: grad.to_vector() }
        })
        .collect())
}

/// Evaluates the objective of `phase` at the packed controller `x`.
pub fn evaluate(
    plant: &FixedOrderPlant,
    order: usize,
    x: &[f64],
    phase: Phase,
    opts: &HinfOptions,
) -> Result<Evaluation> {
    if opts.stop_above.is_some_and(f64::is_nan) {
        return Err(Error::input("stop_above", "must not be NaN"));
    }
    let k = ControllerMatrices::from_vector(order, plant.nu(), plant.ny(), x)?;
    match phase {
        Phase::Stabilize => stability_objective(plant, &k, opts.stable_controller),
        Phase::Hinf => hinf_objective(plant, &k, opts),
    }
}

/// Evaluates the objective at every row of `xs` (all warm-started from `opts.warm_frequency`).
pub fn evaluate_batch(
    plant: &FixedOrderPlant,
    order: usize,
    xs: MatRef<'_, f64>,
    phase: Phase,
    opts: &HinfOptions,
) -> Result<Vec<Evaluation>> {
    (0..xs.nrows())
        .map(|i| {
            let x: Vec<f64> = (0..xs.ncols()).map(|j| xs[(i, j)]).collect();
            evaluate(plant, order, &x, phase, opts)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SplitMix64: a tiny seeded generator for test inputs.
    struct Rng(u64);
    impl Rng {
        fn uniform(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn normal(&mut self) -> f64 {
            let (u, v) = (self.uniform().max(1e-300), self.uniform());
            (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
        }
        fn mat(&mut self, r: usize, c: usize) -> Mat<f64> {
            Mat::from_fn(r, c, |_, _| self.normal())
        }
    }

    fn random_plant(rng: &mut Rng, n: usize, nw: usize, nu: usize, nz: usize, ny: usize) -> FixedOrderPlant {
        let a = rng.mat(n, n) - Mat::<f64>::identity(n, n) * faer::Scale(2.0);
        FixedOrderPlant::new(
            a.as_ref(),
            rng.mat(n, nw).as_ref(),
            rng.mat(n, nu).as_ref(),
            rng.mat(nz, n).as_ref(),
            rng.mat(ny, n).as_ref(),
            rng.mat(nz, nw).as_ref(),
            rng.mat(nz, nu).as_ref(),
            rng.mat(ny, nw).as_ref(),
            Mat::<f64>::zeros(ny, nu).as_ref(),
        )
        .unwrap()
    }

    #[test]
    fn vector_round_trip() {
        let x: Vec<f64> = (0..20).map(f64::from).collect();
        let k = ControllerMatrices::from_vector(2, 3, 2, &x).unwrap();
        assert_eq!(k.a[(1, 0)], 2.0);
        assert_eq!(k.b[(0, 1)], 5.0);
        assert_eq!(k.c[(2, 1)], 13.0);
        assert_eq!(k.d[(2, 1)], 19.0);
        assert_eq!(k.to_vector(), x);
        assert!(ControllerMatrices::from_vector(2, 3, 2, &x[..19]).is_err());
    }

    #[test]
    fn rejects_nonzero_d22() {
        let mut rng = Rng(3);
        let p = random_plant(&mut rng, 3, 1, 1, 1, 1);
        let err = FixedOrderPlant::new(
            p.a.as_ref(),
            p.b1.as_ref(),
            p.b2.as_ref(),
            p.c1.as_ref(),
            p.c2.as_ref(),
            p.d11.as_ref(),
            p.d12.as_ref(),
            p.d21.as_ref(),
            Mat::<f64>::identity(1, 1).as_ref(),
        )
        .unwrap_err();
        assert!(err.to_string().starts_with("D22"));
    }

    #[test]
    fn closed_loop_matches_explicit_feedback() {
        // Static gain: A_cl = A + B2 D_K C2.
        let mut rng = Rng(7);
        let p = random_plant(&mut rng, 4, 2, 2, 3, 2);
        let x: Vec<f64> = (0..4).map(|_| rng.normal()).collect();
        let k = ControllerMatrices::from_vector(0, 2, 2, &x).unwrap();
        let cl = closed_loop(&p, &k).unwrap();
        let expected = &p.a + &p.b2 * &k.d * &p.c2;
        assert!((&cl.a - &expected).norm_max() < 1e-12);
        let expected_d = &p.d11 + &p.d12 * &k.d * &p.d21;
        assert!((&cl.d - &expected_d).norm_max() < 1e-12);
    }

    #[test]
    fn spectral_abscissa_gradient_matches_finite_differences() {
        for seed in 0..20 {
            let mut rng = Rng(seed);
            let n = 2 + (seed as usize % 5);
            let m = rng.mat(n, n);
            let sa = spectral_abscissa(m.as_ref()).unwrap();
            let eig = m.eigenvalues().unwrap();
            let alpha = eig.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
            assert!((sa.value - alpha).abs() < 1e-12 * (1.0 + alpha.abs()));
            let h = 1e-6;
            for i in 0..n {
                for j in 0..n {
                    let mut mp = m.clone();
                    mp[(i, j)] += h;
                    let mut mm = m.clone();
                    mm[(i, j)] -= h;
                    let fd = (spectral_abscissa(mp.as_ref()).unwrap().value
                        - spectral_abscissa(mm.as_ref()).unwrap().value)
                        / (2.0 * h);
                    assert!(
                        (fd - sa.gradient[(i, j)]).abs() < 1e-5 * (1.0 + fd.abs()),
                        "seed {seed} ({i},{j}): fd {fd} vs {}",
                        sa.gradient[(i, j)]
                    );
                }
            }
        }
    }

    #[test]
    fn stability_objective_gradient_matches_finite_differences() {
        for seed in 0..10 {
            let mut rng = Rng(100 + seed);
            let order = seed as usize % 3;
            let p = random_plant(&mut rng, 4, 2, 2, 2, 3);
            let nv = p.n_variables(order);
            let x: Vec<f64> = (0..nv).map(|_| 0.5 * rng.normal()).collect();
            let e = evaluate(&p, order, &x, Phase::Stabilize, &HinfOptions::default()).unwrap();
            let h = 1e-6;
            for i in 0..nv {
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[i] += h;
                xm[i] -= h;
                let fd = (evaluate(&p, order, &xp, Phase::Stabilize, &HinfOptions::default()).unwrap().value
                    - evaluate(&p, order, &xm, Phase::Stabilize, &HinfOptions::default()).unwrap().value)
                    / (2.0 * h);
                assert!(
                    (fd - e.gradient[i]).abs() < 1e-5 * (1.0 + fd.abs()),
                    "seed {seed} var {i}: fd {fd} vs {}",
                    e.gradient[i]
                );
            }
        }
    }

    fn stable_plant(rng: &mut Rng) -> FixedOrderPlant {
        let p = random_plant(rng, 4, 2, 2, 2, 3);
        let shift = spectral_abscissa(p.a.as_ref()).unwrap().value + 1.0;
        let mut p = p;
        for i in 0..4 {
            p.a[(i, i)] -= shift;
        }
        p
    }

    fn check_gradient(p: &FixedOrderPlant, order: usize, x: &[f64], opts: &HinfOptions, tag: &str) {
        let e = evaluate(p, order, x, Phase::Hinf, opts).unwrap();
        assert!(e.value.is_finite(), "{tag}: unstable point");
        let h = 1e-6;
        for i in 0..x.len() {
            let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
            xp[i] += h;
            xm[i] -= h;
            let fd = (evaluate(p, order, &xp, Phase::Hinf, opts).unwrap().value
                - evaluate(p, order, &xm, Phase::Hinf, opts).unwrap().value)
                / (2.0 * h);
            assert!(
                (fd - e.gradient[i]).abs() < 1e-4 * (1.0 + fd.abs()),
                "{tag} var {i}: fd {fd} vs {}",
                e.gradient[i]
            );
        }
    }

    #[test]
    fn hinf_objective_gradient_matches_finite_differences() {
        for seed in 0..12 {
            let mut rng = Rng(200 + seed);
            let order = seed as usize % 3;
            let p = stable_plant(&mut rng);
            let nv = p.n_variables(order);
            let mut x: Vec<f64> = (0..nv).map(|_| 0.1 * rng.normal()).collect();
            for i in 0..order {
                x[i * order + i] -= 2.0; // stable A_K
            }
            if !evaluate(&p, order, &x, Phase::Hinf, &HinfOptions::default()).unwrap().value.is_finite() {
                continue;
            }
            check_gradient(&p, order, &x, &HinfOptions::default(), &format!("seed {seed}"));
        }
    }

    #[test]
    fn controller_norm_term_and_its_gradient() {
        let mut rng = Rng(300);
        let p = stable_plant(&mut rng);
        let order = 1;
        let nv = p.n_variables(order);
        let mut x: Vec<f64> = (0..nv).map(|_| 0.1 * rng.normal()).collect();
        x[0] = -1.5;
        let opts =
            HinfOptions { eps: 1e3, controller_scaling: (vec![2.0, 0.5], vec![1.0, 3.0, 0.2]), ..Default::default() };
        let e = evaluate(&p, order, &x, Phase::Hinf, &opts).unwrap();
        let k = ControllerMatrices::from_vector(order, 2, 3, &x).unwrap();
        let b = scale_cols(&k.b, &opts.controller_scaling.1);
        let c = scale_rows(&k.c, &opts.controller_scaling.0);
        let d = scale_cols(&scale_rows(&k.d, &opts.controller_scaling.0), &opts.controller_scaling.1);
        let kn = hinf_norm(k.a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &NormOptions::default()).unwrap().value;
        assert!((e.value - 1e3 * kn).abs() < 1e-8 * e.value);
        check_gradient(&p, order, &x, &opts, "eps");
    }

    #[test]
    fn unstable_points_are_infinite() {
        let mut rng = Rng(400);
        let p = stable_plant(&mut rng);
        let x = vec![1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let e = evaluate(&p, 1, &x, Phase::Hinf, &HinfOptions::default()).unwrap();
        assert!(e.value.is_infinite());
        let s = evaluate(&p, 1, &x, Phase::Stabilize, &HinfOptions::default()).unwrap();
        assert!((s.value - 1.0).abs() < 1e-12);
    }
}
