//! Bindings of [`crate::fixed_order`]: the HIFOO objective as a reusable object.

use crate::error::Error;
use crate::fixed_order::{
    closed_loop, evaluate, evaluate_batch, spectral_abscissa as sa_kernel, ControllerMatrices, FixedOrderPlant,
    HinfOptions, Phase,
};
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use super::convert::{state_space_to_pyarrays, to_mat, to_pyarray, StateSpaceArrays};

pub(super) fn phase_of(phase: &str) -> Result<Phase, Error> {
    match phase {
        "stabilize" => Ok(Phase::Stabilize),
        "hinf" => Ok(Phase::Hinf),
        other => Err(Error::input("phase", format!("must be 'stabilize' or 'hinf', got {other:?}"))),
    }
}

/// The objective's options, checked: `eps >= 0`, `tol > 0`, one scale per input and measurement.
pub(super) fn hinf_options(
    eps: f64,
    tol: f64,
    stable_controller: bool,
    controller_scaling: Option<(Vec<f64>, Vec<f64>)>,
    nu: usize,
    ny: usize,
) -> Result<HinfOptions, Error> {
    if !(eps.is_finite() && eps >= 0.0) {
        return Err(Error::input("eps", format!("must be finite and >= 0, got {eps}")));
    }
    crate::error::ensure_positive("tol", tol)?;
    let scaling = controller_scaling.unwrap_or_default();
    if !scaling.0.is_empty() && (scaling.0.len() != nu || scaling.1.len() != ny) {
        return Err(Error::input("controller_scaling", format!("expected ({nu} input, {ny} output) scales")));
    }
    Ok(HinfOptions { eps, tol, warm_frequency: None, stable_controller, controller_scaling: scaling, stop_above: None })
}

/// The fixed-order objective of one generalized plant (`D22 = 0`) and controller order.
///
/// `evaluate(x, phase, warm_frequency=None) -> (value, gradient, peak_frequency)` with
/// `x = [vec(A_K), vec(B_K), vec(C_K), vec(D_K)]` (row-major blocks) and `phase` one of
/// `"stabilize"` (`max(α(A_cl), α(A_K))`) or `"hinf"` (`max(‖T_zw‖∞, ε‖K‖∞)`, `inf` if unstable).
#[pyclass(frozen, module = "smartbeam_rs._core")]
pub struct FixedOrderObjective {
    plant: FixedOrderPlant,
    order: usize,
    options: HinfOptions,
}

impl FixedOrderObjective {
    fn opts(&self, warm_frequency: Option<f64>) -> HinfOptions {
        HinfOptions { warm_frequency: warm_frequency.filter(|w| w.is_finite() && *w >= 0.0), ..self.options.clone() }
    }
}

#[pymethods]
impl FixedOrderObjective {
    #[new]
    #[pyo3(signature = (a, b1, b2, c1, c2, d11, d12, d21, d22, *, order, eps=0.0, tol=1e-10, stable_controller=true, controller_scaling=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        a: PyReadonlyArray2<'_, f64>,
        b1: PyReadonlyArray2<'_, f64>,
        b2: PyReadonlyArray2<'_, f64>,
        c1: PyReadonlyArray2<'_, f64>,
        c2: PyReadonlyArray2<'_, f64>,
        d11: PyReadonlyArray2<'_, f64>,
        d12: PyReadonlyArray2<'_, f64>,
        d21: PyReadonlyArray2<'_, f64>,
        d22: PyReadonlyArray2<'_, f64>,
        order: usize,
        eps: f64,
        tol: f64,
        stable_controller: bool,
        controller_scaling: Option<(Vec<f64>, Vec<f64>)>,
    ) -> PyResult<Self> {
        let plant = FixedOrderPlant::new(
            to_mat(&a).as_ref(),
            to_mat(&b1).as_ref(),
            to_mat(&b2).as_ref(),
            to_mat(&c1).as_ref(),
            to_mat(&c2).as_ref(),
            to_mat(&d11).as_ref(),
            to_mat(&d12).as_ref(),
            to_mat(&d21).as_ref(),
            to_mat(&d22).as_ref(),
        )?;
        let options = hinf_options(eps, tol, stable_controller, controller_scaling, plant.nu(), plant.ny())?;
        Ok(Self { plant, order, options })
    }

    /// Number of optimisation variables `(order + nu)(order + ny)`.
    #[getter]
    fn n_variables(&self) -> usize {
        self.plant.n_variables(self.order)
    }

    /// Controller order.
    #[getter]
    fn order(&self) -> usize {
        self.order
    }

    /// `(value, gradient, peak_frequency)` at `x`.
    #[pyo3(signature = (x, phase, warm_frequency=None))]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        phase: &str,
        warm_frequency: Option<f64>,
    ) -> PyResult<(f64, Bound<'py, PyArray1<f64>>, f64)> {
        let phase = phase_of(phase)?;
        let x = x.as_slice()?.to_vec();
        let opts = self.opts(warm_frequency);
        let e = py.detach(|| evaluate(&self.plant, self.order, &x, phase, &opts))?;
        Ok((e.value, e.gradient.into_pyarray(py), e.peak_frequency))
    }

    /// `(values, gradients, peak_frequencies)` at every row of `xs`.
    #[pyo3(signature = (xs, phase, warm_frequency=None))]
    #[allow(clippy::type_complexity)]
    fn evaluate_batch<'py>(
        &self,
        py: Python<'py>,
        xs: PyReadonlyArray2<'py, f64>,
        phase: &str,
        warm_frequency: Option<f64>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>)> {
        let phase = phase_of(phase)?;
        let xs = to_mat(&xs);
        let opts = self.opts(warm_frequency);
        let evals = py.detach(|| evaluate_batch(&self.plant, self.order, xs.as_ref(), phase, &opts))?;
        let nv = self.plant.n_variables(self.order);
        let values = Array1::from_iter(evals.iter().map(|e| e.value));
        let peaks = Array1::from_iter(evals.iter().map(|e| e.peak_frequency));
        let grads = Array2::from_shape_fn((evals.len(), nv), |(i, j)| evals[i].gradient[j]);
        Ok((values.into_pyarray(py), grads.into_pyarray(py), peaks.into_pyarray(py)))
    }

    /// Closed-loop `(A, B, C, D)` at `x`.
    fn closed_loop<'py>(&self, py: Python<'py>, x: PyReadonlyArray1<'py, f64>) -> PyResult<StateSpaceArrays<'py>> {
        let k = ControllerMatrices::from_vector(self.order, self.plant.nu(), self.plant.ny(), x.as_slice()?)?;
        let cl = closed_loop(&self.plant, &k)?;
        Ok(state_space_to_pyarrays(py, [&cl.a, &cl.b, &cl.c, &cl.d]))
    }
}

/// `(α(A), ∂α/∂A)`: the spectral abscissa and its gradient.
#[pyfunction]
pub fn spectral_abscissa<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
) -> PyResult<(f64, Bound<'py, PyArray2<f64>>)> {
    let a = to_mat(&a);
    let sa = py.detach(|| sa_kernel(a.as_ref()))?;
    Ok((sa.value, to_pyarray(py, &sa.gradient)))
}
