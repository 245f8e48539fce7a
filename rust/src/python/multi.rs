//! Bindings of [`crate::multi_model`]: the multi-model HIFOO objective as a reusable object.

use crate::error::Error;
use crate::fixed_order::{FixedOrderPlant, HinfOptions};
use crate::multi_model::{evaluate_family, evaluate_family_batch, family_peaks, PlantFamily};
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use super::convert::to_mat;
use super::fixed_order::{hinf_options, phase_of};

fn plant_of(j: usize, matrices: &[PyReadonlyArray2<'_, f64>]) -> Result<FixedOrderPlant, Error> {
    let [a, b1, b2, c1, c2, d11, d12, d21, d22] = matrices else {
        return Err(Error::input(
            "plants",
            format!("plants[{j}] has {} matrices, expected 9 (A, B1, B2, C1, C2, D11, D12, D21, D22)", matrices.len()),
        ));
    };
    let m = |x: &PyReadonlyArray2<'_, f64>| to_mat(x);
    FixedOrderPlant::new(
        m(a).as_ref(),
        m(b1).as_ref(),
        m(b2).as_ref(),
        m(c1).as_ref(),
        m(c2).as_ref(),
        m(d11).as_ref(),
        m(d12).as_ref(),
        m(d21).as_ref(),
        m(d22).as_ref(),
    )
    .map_err(|e| Error::input("plants", format!("plants[{j}]: {e}")))
}

/// The fixed-order objective `max_j f_j(x)` of a family of generalized plants (`D22 = 0`)
/// sharing one controller of the given order; the plants are evaluated on `threads` threads
/// (0: every core) with the interpreter released.
///
/// `evaluate(x, phase, warm_frequencies=None) -> (value, gradient, peak_frequencies)`: the
/// maximum, the active plant's gradient and every plant's peak frequency (warm starts of the
/// next call). `peaks(x, plants, frequencies) -> (frequencies, values, gradients)`: the phase-2
/// pieces (local maxima of `σ_max` over `ω`) of `plants[i]` polished from `frequencies[i]`.
#[pyclass(frozen, module = "smartbeam_rs._core")]
pub struct FamilyObjective {
    family: PlantFamily,
    order: usize,
    options: HinfOptions,
    threads: usize,
}

#[pymethods]
impl FamilyObjective {
    #[new]
    #[pyo3(signature = (plants, *, order, eps=0.0, tol=1e-10, stable_controller=true, controller_scaling=None, threads=0))]
    fn new(
        plants: Vec<Vec<PyReadonlyArray2<'_, f64>>>,
        order: usize,
        eps: f64,
        tol: f64,
        stable_controller: bool,
        controller_scaling: Option<(Vec<f64>, Vec<f64>)>,
        threads: usize,
    ) -> PyResult<Self> {
        let plants = plants.iter().enumerate().map(|(j, m)| plant_of(j, m)).collect::<Result<Vec<_>, _>>()?;
        let family = PlantFamily::new(plants)?;
        let options = hinf_options(eps, tol, stable_controller, controller_scaling, family.nu(), family.ny())?;
        Ok(Self { family, order, options, threads })
    }

    /// Number of optimisation variables `(order + nu)(order + ny)`.
    #[getter]
    fn n_variables(&self) -> usize {
        self.family.n_variables(self.order)
    }

    /// Number of plants.
    #[getter]
    fn n_plants(&self) -> usize {
        self.family.len()
    }

    /// `(value, gradient, peak_frequencies)` at `x`; with `stop_above`, phase 2 may stop at
    /// an attained value `≥ stop_above` instead of the maximum (its gradient is then not that
    /// of the maximum: zero, or another plant's).
    #[pyo3(signature = (x, phase, warm_frequencies=None, stop_above=None))]
    #[allow(clippy::type_complexity)]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        phase: &str,
        warm_frequencies: Option<Vec<f64>>,
        stop_above: Option<f64>,
    ) -> PyResult<(f64, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>)> {
        let phase = phase_of(phase)?;
        let x = x.as_slice()?.to_vec();
        let warm = warm_frequencies.unwrap_or_default();
        let options = HinfOptions { stop_above, ..self.options.clone() };
        let e = py.detach(|| evaluate_family(&self.family, self.order, &x, phase, &options, &warm, self.threads))?;
        Ok((e.value, e.gradient.into_pyarray(py), e.peak_frequencies.into_pyarray(py)))
    }

    /// `(values, gradients, peak_frequencies)` at every row of `xs` (one row per point; the
    /// peaks `points × plants`).
    #[pyo3(signature = (xs, phase, warm_frequencies=None))]
    #[allow(clippy::type_complexity)]
    fn evaluate_batch<'py>(
        &self,
        py: Python<'py>,
        xs: PyReadonlyArray2<'py, f64>,
        phase: &str,
        warm_frequencies: Option<Vec<f64>>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>)> {
        let phase = phase_of(phase)?;
        let xs = to_mat(&xs);
        let warm = warm_frequencies.unwrap_or_default();
        let evals = py.detach(|| {
            evaluate_family_batch(&self.family, self.order, xs.as_ref(), phase, &self.options, &warm, self.threads)
        })?;
        let (nv, m) = (self.family.n_variables(self.order), self.family.len());
        let values = Array1::from_iter(evals.iter().map(|e| e.value));
        let grads = Array2::from_shape_fn((evals.len(), nv), |(i, j)| evals[i].gradient[j]);
        let peaks = Array2::from_shape_fn((evals.len(), m), |(i, j)| evals[i].peak_frequencies[j]);
        Ok((values.into_pyarray(py), grads.into_pyarray(py), peaks.into_pyarray(py)))
    }

    /// Every plant's objective `f_j(x)` (the vector whose maximum [`evaluate`] returns).
    fn plant_values<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        phase: &str,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let phase = phase_of(phase)?;
        let x = x.as_slice()?.to_vec();
        let e = py.detach(|| evaluate_family(&self.family, self.order, &x, phase, &self.options, &[], self.threads))?;
        Ok(e.values.into_pyarray(py))
    }

    /// `(frequencies, values, gradients)` of the phase-2 pieces of plant `plants[i]` polished
    /// from `frequencies[i]` (one gradient row per piece).
    #[allow(clippy::type_complexity)]
    fn peaks<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        plants: Vec<usize>,
        frequencies: Vec<f64>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>)> {
        let x = x.as_slice()?.to_vec();
        let tol = self.options.tol;
        let peaks =
            py.detach(|| family_peaks(&self.family, self.order, &x, &plants, &frequencies, tol, self.threads))?;
        let nv = self.family.n_variables(self.order);
        let omegas = Array1::from_iter(peaks.iter().map(|p| p.frequency));
        let values = Array1::from_iter(peaks.iter().map(|p| p.value));
        let grads = Array2::from_shape_fn((peaks.len(), nv), |(i, j)| peaks[i].gradient[j]);
        Ok((omegas.into_pyarray(py), values.into_pyarray(py), grads.into_pyarray(py)))
    }
}
