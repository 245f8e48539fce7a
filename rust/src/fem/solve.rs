//! `K x = f` without factoring `K`: flexibility sweeps for the cantilever, the force
//! method on top of them for every other pair of supports.
//!
//! The assembled `K` of a fine mesh is too ill-conditioned to factor (`κ(K) ~ n³`, so
//! at 10⁵ elements a banded Cholesky keeps no correct digit). The cantilever clamped
//! at `x = 0` (nodes `1..=N` free) instead factors exactly in deformation modes,
//!
//! ```text
//!   K_c = Gᵀ W G,   θ_e = [ψ₁ − (w₂ − w₁)/l_e,  ψ₂ − (w₂ − w₁)/l_e]ᵀ = G_e q_e,   W_e = EI_e/l_e [4 2; 2 4],
//! ```
//!
//! where `G` is square and block lower-bidiagonal. `Gᵀ z = f` is the equilibrium of the
//! element end moments swept from the tip, `W⁻¹` the element flexibilities and
//! `G x = W⁻¹ z` the integration of the rotations from the clamp: three O(n) sweeps
//! whose rounding errors stay at the level of the solution itself.
//!
//! Any other beam is that cantilever plus a rigid motion `a·t + b·r` (translation `t`,
//! rotation `r` about `x = 0`) loaded by `f` and by the reactions `λ_j` at its held DOFs
//! `d_j` (force method):
//!
//! ```text
//!   x = a t + b r + K_c⁻¹ (f + Σ_j λ_j e_{d_j}),
//!   tᵀ (f + Σ_j λ_j e_{d_j}) = 0,   rᵀ (f + Σ_j λ_j e_{d_j}) = 0          (overall equilibrium),
//!   x_{d_i} = 0                                                           (the supports),
//! ```
//!
//! a system of `2 + c` unknowns (`c ≤ 4` held DOFs) whose matrix needs one extra sweep
//! per held DOF (loads at node 0 go straight into the cantilever's clamp). The supports'
//! reactions cancel part of the cantilever's (larger) deflection, so a load shaped like
//! mode `k` of the supported beam loses about `log10(λ_k / λ_1,cantilever)` digits more than
//! the cantilever sweeps: at 2·10⁴ elements the first six clamped-clamped frequencies
//! from shift-invert stay within 1.3·10⁻⁸ of beam theory (the cantilever's within 2·10⁻¹¹).
//!
//! Where the supports leave rigid-body modes `R` (free-free: translation and rotation;
//! pinned-free: rotation about the pin), `K` is singular and the solve is taken in the
//! complement of those modes, like an inertia-relief analysis: the load loses the part
//! that accelerates the beam rigidly and the deflection is made `M`-orthogonal to `R`,
//!
//! ```text
//!   K x = f − M R (Rᵀ M R)⁻¹ Rᵀ f,    Rᵀ M x = 0,
//! ```
//!
//! so that shift-invert about 0 finds the elastic modes (the rigid ones map to 0).

use super::{BeamProperties, Boundary, Layout, Model};
use crate::error::{ensure_finite, Error, Result};
use nalgebra::{DMatrix, DVector};

/// Solves `K x = f` for the `n_rhs` columns of `rhs` (row-major `n_dof × n_rhs`, overwritten by `x`).
///
/// Clamped-free beams take the three sweeps directly; other supports add the force
/// method, and supports that leave rigid-body modes solve in their complement (see the
/// module docs).
///
/// # Errors
/// As [`super::assemble`], plus a `rhs` that is not `n_dof × n_rhs` or not finite.
pub fn solve_stiffness(props: &BeamProperties, layout: &Layout, rhs: &mut [f64], n_rhs: usize) -> Result<()> {
    let model = Model::new(props, layout)?;
    let n_dof = model.mesh.n_dof;
    if rhs.len() != n_dof * n_rhs {
        return Err(Error::input(
            "rhs",
            format!("{} values do not form {n_rhs} columns of length n_dof = {n_dof}", rhs.len()),
        ));
    }
    ensure_finite("rhs", rhs)?;
    let ei = model.bending_stiffness();
    if layout.boundary == Boundary::CLAMPED_FREE {
        cantilever(&model.mesh.lengths, &ei, rhs, n_rhs);
        return Ok(());
    }
    let rigid = RigidModes::new(&model)?;
    if let Some(modes) = &rigid {
        modes.remove_from_loads(rhs, n_rhs);
    }
    force_method(&model, &ei, rigid.as_ref().map_or(0, |m| m.modes.len()), rhs, n_rhs)?;
    if let Some(modes) = &rigid {
        modes.remove_from_solution(rhs, n_rhs);
    }
    Ok(())
}

/// `K_c⁻¹` of the cantilever clamped at node 0, in place on `rhs` (rows `2(i−1) + k`
/// for nodes `i = 1..=N`, row-major with `n_rhs` columns).
fn cantilever(lengths: &[f64], ei: &[f64], rhs: &mut [f64], n_rhs: usize) {
    let n = lengths.len();
    let at = |node: usize, k: usize, c: usize| (2 * (node - 1) + k) * n_rhs + c;
    let mut z = vec![0.0; 2 * n];
    for c in 0..n_rhs {
        // Gᵀ z = f, from the tip: D_{j−1}ᵀ z_{j−1} = f_j − E_jᵀ z_j with
        // D_e = [−1/l_e 0; −1/l_e 1] (node e+1 of element e), E_e = [1/l_e 1; 1/l_e 0] (node e).
        for j in (1..=n).rev() {
            let (mut fw, mut fpsi) = (rhs[at(j, 0, c)], rhs[at(j, 1, c)]);
            if j < n {
                let (za, zb) = (z[2 * j], z[2 * j + 1]);
                fw -= (za + zb) / lengths[j];
                fpsi -= za;
            }
            // z_{j−1} = D⁻ᵀ [fw; fpsi],  D⁻ᵀ = [−l −1; 0 1].
            let l = lengths[j - 1];
            z[2 * (j - 1)] = -l * fw - fpsi;
            z[2 * (j - 1) + 1] = fpsi;
        }
        // m = W⁻¹ z,  W_e⁻¹ = l_e/(12 EI_e) [4 −2; −2 4]; then G x = m from the clamp:
        // x_{e+1} = D_e⁻¹ (m_e − E_e x_e),  D⁻¹ = [−l 0; −1 1].
        let (mut w, mut psi) = (0.0, 0.0);
        for (e, (&ei_e, &l)) in ei.iter().zip(lengths).enumerate() {
            let f = l / (12.0 * ei_e);
            let (za, zb) = (z[2 * e], z[2 * e + 1]);
            let ma = f * (4.0 * za - 2.0 * zb) - (w / l + psi);
            let mb = f * (-2.0 * za + 4.0 * zb) - w / l;
            (w, psi) = (-l * ma, -ma + mb);
            rhs[at(e + 1, 0, c)] = w;
            rhs[at(e + 1, 1, c)] = psi;
        }
    }
}

/// The force method of the module docs, in place on `rhs` (free DOFs × `n_rhs`).
fn force_method(model: &Model, ei: &[f64], n_rigid: usize, rhs: &mut [f64], n_rhs: usize) -> Result<()> {
    let mesh = &model.mesh;
    let nodes = mesh.positions.len();
    let held: Vec<(usize, usize)> = [0, nodes - 1]
        .into_iter()
        .flat_map(|node| (0..2).map(move |k| (node, k)))
        .filter(|&(node, k)| mesh.dof(node, k).is_none())
        .collect();
    let free: Vec<(usize, usize, usize)> =
        (0..nodes).flat_map(|node| (0..2).filter_map(move |k| mesh.dof(node, k).map(|d| (node, k, d)))).collect();

    // Cantilever responses to the loads (columns 0..n_rhs) and to a unit load at each held DOF.
    let cols = n_rhs + held.len();
    let row = |node: usize, k: usize| 2 * (node - 1) + k;
    let mut work = vec![0.0; 2 * (nodes - 1) * cols];
    for &(node, k, d) in &free {
        if node > 0 {
            work[row(node, k) * cols..][..n_rhs].copy_from_slice(&rhs[d * n_rhs..][..n_rhs]);
        }
    }
    for (j, &(node, k)) in held.iter().enumerate() {
        if node > 0 {
            work[row(node, k) * cols + n_rhs + j] = 1.0;
        }
    }
    cantilever(&mesh.lengths, ei, &mut work, cols);
    let response = |node: usize, k: usize, col: usize| if node == 0 { 0.0 } else { work[row(node, k) * cols + col] };

    // Unknowns [a, b, λ_1..λ_c]; rows: force and moment equilibrium, then each support.
    let size = 2 + held.len();
    let mut system = DMatrix::<f64>::zeros(size, size);
    for (j, &(node, k)) in held.iter().enumerate() {
        let [t, r] = mesh.rigid_values(node, k);
        system[(0, 2 + j)] = t;
        system[(1, 2 + j)] = r;
        system[(2 + j, 0)] = t;
        system[(2 + j, 1)] = r;
        for (i, &(node_i, k_i)) in held.iter().enumerate() {
            system[(2 + i, 2 + j)] = response(node_i, k_i, n_rhs + j);
        }
    }
    let elimination = Elimination::new(system, size - n_rigid)?;
    let mut known = vec![0.0; size];
    for col in 0..n_rhs {
        let (mut force, mut moment) = (0.0, 0.0);
        for &(node, k, d) in &free {
            let [t, r] = mesh.rigid_values(node, k);
            force += t * rhs[d * n_rhs + col];
            moment += r * rhs[d * n_rhs + col];
        }
        known[0] = -force;
        known[1] = -moment;
        for (i, &(node, k)) in held.iter().enumerate() {
            known[2 + i] = -response(node, k, col);
        }
        let u = elimination.solve(&known);
        for &(node, k, d) in &free {
            let [t, r] = mesh.rigid_values(node, k);
            let reactions: f64 = (0..held.len()).map(|j| u[2 + j] * response(node, k, n_rhs + j)).sum();
            rhs[d * n_rhs + col] = u[0] * t + u[1] * r + response(node, k, col) + reactions;
        }
    }
    Ok(())
}

/// Gaussian elimination with complete pivoting stopped after `rank` steps: a solution of
/// a consistent `A u = b` with the unknowns of the non-pivot columns set to zero.
///
/// Elimination, not an orthogonal factorisation: the unknowns mix metres, radians and
/// newtons, and the rows that pin `a` and `b` to a support must not smear their unit
/// entries over the small flexibilities of the other rows. Pivots are chosen by their
/// size relative to their row's and column's largest entry.
struct Elimination {
    lu: DMatrix<f64>,
    rows: Vec<usize>,
    cols: Vec<usize>,
    rank: usize,
}

impl Elimination {
    fn new(mut a: DMatrix<f64>, rank: usize) -> Result<Self> {
        let n = a.nrows();
        let inverse_max = |m: f64| if m > 0.0 { 1.0 / m } else { 1.0 };
        let row_scale: Vec<f64> = (0..n).map(|i| inverse_max(a.row(i).amax())).collect();
        let col_scale: Vec<f64> = (0..n).map(|j| inverse_max(a.column(j).amax())).collect();
        let (mut rows, mut cols): (Vec<usize>, Vec<usize>) = ((0..n).collect(), (0..n).collect());
        for k in 0..rank {
            let mut best = (k, k, 0.0);
            for i in k..n {
                for j in k..n {
                    let size = a[(i, j)].abs() * row_scale[rows[i]] * col_scale[cols[j]];
                    if size > best.2 {
                        best = (i, j, size);
                    }
                }
            }
            let (p, q, size) = best;
            if size == 0.0 {
                return Err(Error::Numerical("solve_stiffness: the supports do not determine the reactions".into()));
            }
            a.swap_rows(k, p);
            a.swap_columns(k, q);
            rows.swap(k, p);
            cols.swap(k, q);
            for i in k + 1..n {
                let l = a[(i, k)] / a[(k, k)];
                a[(i, k)] = l;
                for j in k + 1..n {
                    a[(i, j)] -= l * a[(k, j)];
                }
            }
        }
        Ok(Elimination { lu: a, rows, cols, rank })
    }

    fn solve(&self, b: &[f64]) -> Vec<f64> {
        let n = b.len();
        let mut y: Vec<f64> = self.rows.iter().map(|&i| b[i]).collect();
        for k in 0..self.rank {
            for i in k + 1..n {
                y[i] -= self.lu[(i, k)] * y[k];
            }
        }
        let mut u = vec![0.0; n];
        for k in (0..self.rank).rev() {
            let tail: f64 = (k + 1..self.rank).map(|j| self.lu[(k, j)] * u[self.cols[j]]).sum();
            u[self.cols[k]] = (y[k] - tail) / self.lu[(k, k)];
        }
        u
    }
}

/// The rigid-body modes `R` the supports leave, with `M R` and `(Rᵀ M R)⁻¹`.
struct RigidModes {
    modes: Vec<Vec<f64>>,
    mass_modes: Vec<Vec<f64>>,
    gram_inverse: DMatrix<f64>,
}

impl RigidModes {
    fn new(model: &Model) -> Result<Option<Self>> {
        let modes = model.mesh.rigid_modes();
        if modes.is_empty() {
            return Ok(None);
        }
        let mass_modes: Vec<Vec<f64>> = modes.iter().map(|r| model.mass_times(r)).collect();
        let gram = DMatrix::from_fn(modes.len(), modes.len(), |i, j| dot(&modes[i], &mass_modes[j]));
        let gram_inverse = gram
            .try_inverse()
            .ok_or_else(|| Error::Numerical("solve_stiffness: the rigid-body modes have no mass".into()))?;
        Ok(Some(RigidModes { modes, mass_modes, gram_inverse }))
    }

    /// `f ← f − M R (Rᵀ M R)⁻¹ Rᵀ f` for each column.
    fn remove_from_loads(&self, rhs: &mut [f64], n_rhs: usize) {
        project(rhs, n_rhs, &self.modes, &self.mass_modes, &self.gram_inverse);
    }

    /// `x ← x − R (Rᵀ M R)⁻¹ Rᵀ M x` for each column.
    fn remove_from_solution(&self, rhs: &mut [f64], n_rhs: usize) {
        project(rhs, n_rhs, &self.mass_modes, &self.modes, &self.gram_inverse);
    }
}

/// `v ← v − Σ_ij out_i G_ij (in_jᵀ v)` for each column `v` of `rhs`.
fn project(rhs: &mut [f64], n_rhs: usize, inner: &[Vec<f64>], outer: &[Vec<f64>], gram_inverse: &DMatrix<f64>) {
    let n = inner[0].len();
    for col in 0..n_rhs {
        let column: Vec<f64> = (0..n).map(|i| rhs[i * n_rhs + col]).collect();
        let products = DVector::from_iterator(inner.len(), inner.iter().map(|v| dot(v, &column)));
        let coefficients = gram_inverse * products;
        for (i, value) in column.iter().enumerate() {
            let removed: f64 = outer.iter().zip(coefficients.iter()).map(|(o, c)| o[i] * c).sum();
            rhs[i * n_rhs + col] = value - removed;
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
