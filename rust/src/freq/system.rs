//! The model in balanced upper Hessenberg coordinates and its frequency response:
//!
//! ```text
//!   A = S H S⁻¹,  B̃ = S⁻¹ B,  C̃ = C S:   G(jω) = C̃ (jωI − H)⁻¹ B̃ + D,
//!   transposed (J the flip, J² = I):    G(jω)ᵀ = (B̃ᵀ J) (jωI − J Hᵀ J)⁻¹ (J C̃ᵀ) + Dᵀ.
//! ```

use super::reduction::reduce;
use super::solve::{row_stride, FreqWorkspace};
use super::{check_system, Domain};
use crate::balance::balance;
use crate::error::Result;
use faer::{c64, Mat, MatMut, MatRef};

/// A model in balanced upper Hessenberg coordinates, ready for fast frequency sweeps.
///
/// The fields are read-only results of [`HessenbergSystem::new`] /
/// [`HessenbergSystem::from_balanced`] (row-major copies of `H` and `C̃` are kept
/// for the per-frequency kernel).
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
    /// `−H`, row-major (`n × n`).
    pub(super) neg_h_rows: Vec<f64>,
    /// `B̃`, row-major with the zero-padded stride [`row_stride`]`(m)`.
    pub(super) b_rows: Vec<f64>,
    /// `C̃`, row-major (`p × n`).
    pub(super) c_rows: Vec<f64>,
}

impl HessenbergSystem {
    /// Validates, balances and reduces `(A, B, C, D)`.
    pub fn new(a: MatRef<'_, f64>, b: MatRef<'_, f64>, c: MatRef<'_, f64>, d: MatRef<'_, f64>) -> Result<Self> {
        check_system(a, b, c, d)?;
        let bal = balance(a, b, c);
        Ok(Self::from_balanced(bal.a, bal.b, bal.c, d.to_owned()))
    }

    /// Reduces an already validated (and typically balanced) model.
    ///
    /// Up to order [`UNBLOCKED_MAX`](super::UNBLOCKED_MAX) an unblocked Householder
    /// reduction ([`hessenberg_unblocked`](super::hessenberg_unblocked), LAPACK `dgehd2`),
    /// beyond it faer's blocked one; a block-triangular `A` (up to a permutation) block by
    /// block ([`reduction`](super::reduction)).
    pub fn from_balanced(a: Mat<f64>, b: Mat<f64>, c: Mat<f64>, d: Mat<f64>) -> Self {
        let (h, b, c) = reduce(a, b, c);
        Self::from_hessenberg(h, b, c, d)
    }

    /// Wraps a model whose `h` is already upper Hessenberg (row-major copies for the
    /// per-frequency kernel).
    pub(crate) fn from_hessenberg(h: Mat<f64>, b: Mat<f64>, c: Mat<f64>, d: Mat<f64>) -> Self {
        let n = h.nrows();
        let s = row_stride(b.ncols());
        let (mut neg_h_rows, mut c_rows, mut b_rows) = (vec![0.0; n * n], vec![0.0; c.nrows() * n], vec![0.0; n * s]);
        for j in 0..n {
            for (i, &x) in h.col_as_slice(j).iter().enumerate() {
                neg_h_rows[i * n + j] = -x;
            }
            for (r, &x) in c.col_as_slice(j).iter().enumerate() {
                c_rows[r * n + j] = x;
            }
        }
        for q in 0..b.ncols() {
            for (i, &x) in b.col_as_slice(q).iter().enumerate() {
                b_rows[i * s + q] = x;
            }
        }
        HessenbergSystem { h, b, c, d, neg_h_rows, b_rows, c_rows }
    }

    /// The transposed model `Gᵀ(s) = B̃ᵀ (sI − Hᵀ)⁻¹ C̃ᵀ + Dᵀ`, again in Hessenberg form.
    ///
    /// With the flip `J` (`J_ij = δ_{i, n−1−j}`), `H' = J Hᵀ J` is upper Hessenberg;
    /// `B' = J C̃ᵀ`, `C' = B̃ᵀ J`, `D' = Dᵀ` give `G'(jω) = G(jω)ᵀ`, so a sweep of the
    /// transposed model solves `p` right-hand sides per frequency instead of `m`.
    pub fn transposed(&self) -> Self {
        let (n, m, p) = (self.n_states(), self.n_inputs(), self.n_outputs());
        let stride = row_stride(m);
        let (mut h, mut b, mut c) = (Mat::zeros(n, n), Mat::zeros(n, p), Mat::zeros(m, n));
        // H'_ij = H_{n−1−j, n−1−i}: column j of H' is row n − 1 − j of H reversed, read from
        // the row-major −H; likewise B' from the rows of C̃ and C' from those of B̃.
        for j in 0..n {
            let row = &self.neg_h_rows[(n - 1 - j) * n..(n - j) * n];
            h.col_as_slice_mut(j).iter_mut().zip(row.iter().rev()).for_each(|(x, &y)| *x = -y);
            let b_row = &self.b_rows[(n - 1 - j) * stride..(n - 1 - j) * stride + m];
            c.col_as_slice_mut(j).copy_from_slice(b_row);
        }
        for r in 0..p {
            let c_row = &self.c_rows[r * n..(r + 1) * n];
            b.col_as_slice_mut(r).iter_mut().zip(c_row.iter().rev()).for_each(|(x, &y)| *x = y);
        }
        Self::from_hessenberg(h, b, c, self.d.transpose().to_owned())
    }

    /// The model itself, or its [`Self::transposed`] one when that has fewer right-hand
    /// sides (`p < m`); the flag says which.
    pub(super) fn with_fewer_inputs(self) -> (Self, bool) {
        if self.n_outputs() < self.n_inputs() {
            (self.transposed(), true)
        } else {
            (self, false)
        }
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
    /// Fails with [`Error::Numerical`](crate::Error::Numerical) if `jω` is an eigenvalue of `A` (a zero pivot).
    pub fn response_into(&self, omega: f64, ws: &mut FreqWorkspace, g: MatMut<'_, c64>) -> Result<()> {
        self.response_in(Domain::Continuous, omega, ws, g)
    }

    /// Writes the response at frequency `omega` (rad/s) of `domain` into `g`: `G(jω)`, or
    /// `G(e^{jωT})` for a discrete model with sample time `T` whose Hessenberg form was
    /// made of [`Domain::state_matrix`] (`A − I`, evaluated at [`Domain::point`] `z − 1`).
    pub fn response_in(
        &self,
        domain: Domain,
        omega: f64,
        ws: &mut FreqWorkspace,
        mut g: MatMut<'_, c64>,
    ) -> Result<()> {
        match domain.point(omega) {
            Some(point) => self.response_at_into(point, ws, g),
            None => {
                g.copy_from(self.d.map(|&x| c64::new(x, 0.0)));
                Ok(())
            }
        }
    }

    /// Writes `G(s) = C̃ (sI − H)⁻¹ B̃ + D` at a complex point `s` into `g` (p × m).
    ///
    /// Fails with [`Error::Numerical`](crate::Error::Numerical) if `s` is an eigenvalue of `A` (a zero pivot).
    pub fn response_at_into(&self, point: c64, ws: &mut FreqWorkspace, mut g: MatMut<'_, c64>) -> Result<()> {
        let (n, m, p) = (self.n_states(), self.n_inputs(), self.n_outputs());
        for j in 0..m {
            for i in 0..p {
                g[(i, j)] = c64::new(self.d[(i, j)], 0.0);
            }
        }
        if n == 0 {
            return Ok(());
        }
        if ws.n != n || ws.m != m {
            *ws = self.workspace();
        }
        ws.factor_and_solve(&self.neg_h_rows, &self.b_rows, &self.c_rows, point)?;
        let s = ws.s;
        for q in 0..m {
            for r in 0..p {
                g[(r, q)] += c64::new(ws.gr[r * s + q], ws.gi[r * s + q]);
            }
        }
        Ok(())
    }
}
