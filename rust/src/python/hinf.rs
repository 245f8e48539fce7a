//! Bindings of [`crate::hinf`] and [`crate::freq`].

use crate::freq::{frequency_response_in as freq_response, sigma_max_in as freq_sigma_max, Domain};
use crate::hinf::discrete::{discrete_hinf_gradient, discrete_hinf_norm};
use crate::hinf::{hinf_gradient as grad_kernel, hinf_norm as norm_kernel, NormMethod, NormOptions};
use crate::Error;
use numpy::ndarray::Array3;
use numpy::{Complex64, IntoPyArray, PyArray1, PyArray3, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use super::convert::{state_space_to_pyarrays, to_mat, StateSpaceArrays};

/// The frequency domain of a model: continuous for `dt = None`, else discrete with sample time `dt`.
fn domain(dt: Option<f64>) -> Domain {
    dt.map_or(Domain::Continuous, |dt| Domain::Discrete { dt })
}

/// `(value, peak_frequency, iterations, stability)` of `‖C(sI − A)⁻¹B + D‖∞` (or, with `dt`,
/// of the discrete model on the unit circle); `value = inf` for unstable or marginal `a`,
/// `stability` one of `"stable"`, `"marginal"`, `"unstable"`.
#[pyfunction]
#[pyo3(signature = (a, b, c, d, *, tol=1e-10, method="levelset", warm_frequency=None, dt=None))]
#[allow(clippy::too_many_arguments)]
pub fn hinf_norm(
    py: Python<'_>,
    a: PyReadonlyArray2<'_, f64>,
    b: PyReadonlyArray2<'_, f64>,
    c: PyReadonlyArray2<'_, f64>,
    d: PyReadonlyArray2<'_, f64>,
    tol: f64,
    method: &str,
    warm_frequency: Option<f64>,
    dt: Option<f64>,
) -> PyResult<(f64, f64, usize, &'static str)> {
    let method = match method {
        "levelset" => NormMethod::LevelSet,
        "bisection" => NormMethod::Bisection,
        other => return Err(Error::input("method", format!("must be 'levelset' or 'bisection', got {other:?}")).into()),
    };
    let (a, b, c, d) = (to_mat(&a), to_mat(&b), to_mat(&c), to_mat(&d));
    let opts = NormOptions { tol, method, warm_frequency, ..NormOptions::default() };
    let r = py.detach(|| match dt {
        None => norm_kernel(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &opts),
        Some(dt) => discrete_hinf_norm(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), dt, &opts),
    })?;
    Ok((r.value, r.peak_frequency, r.iterations, r.stability.name()))
}

/// `(dA, dB, dC, dD)`: the gradient of σ_max(G(jω)) at `ω = peak_frequency` (with `dt`: of
/// σ_max(G(e^{jω dt}))).
#[pyfunction]
#[pyo3(signature = (a, b, c, d, peak_frequency, *, dt=None))]
pub fn hinf_gradient<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
    c: PyReadonlyArray2<'py, f64>,
    d: PyReadonlyArray2<'py, f64>,
    peak_frequency: f64,
    dt: Option<f64>,
) -> PyResult<StateSpaceArrays<'py>> {
    let (a, b, c, d) = (to_mat(&a), to_mat(&b), to_mat(&c), to_mat(&d));
    let g = py.detach(|| match dt {
        None => grad_kernel(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), peak_frequency),
        Some(dt) => discrete_hinf_gradient(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), dt, peak_frequency),
    })?;
    Ok(state_space_to_pyarrays(py, [&g.a, &g.b, &g.c, &g.d]))
}

/// `G(jω_k)` (with `dt`: `G(e^{jω_k dt})`) as a complex array of shape `(len(omega), p, m)`.
#[pyfunction]
#[pyo3(signature = (a, b, c, d, omega, *, dt=None))]
pub fn frequency_response<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
    c: PyReadonlyArray2<'py, f64>,
    d: PyReadonlyArray2<'py, f64>,
    omega: PyReadonlyArray1<'py, f64>,
    dt: Option<f64>,
) -> PyResult<Bound<'py, PyArray3<Complex64>>> {
    let (a, b, c, d) = (to_mat(&a), to_mat(&b), to_mat(&c), to_mat(&d));
    let (p, m) = (d.nrows(), d.ncols());
    let omega = omega.as_array().to_vec();
    let out = py.detach(|| -> crate::Result<Array3<Complex64>> {
        let g = freq_response(domain(dt), a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &omega)?;
        Ok(Array3::from_shape_fn((omega.len(), p, m), |(k, i, j)| g[k][(i, j)]))
    })?;
    Ok(out.into_pyarray(py))
}

/// σ_max(G(jω_k)) (with `dt`: of `G(e^{jω_k dt})`) for every `ω_k`, shape `(len(omega),)`.
#[pyfunction]
#[pyo3(signature = (a, b, c, d, omega, *, dt=None))]
pub fn sigma_max<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
    c: PyReadonlyArray2<'py, f64>,
    d: PyReadonlyArray2<'py, f64>,
    omega: PyReadonlyArray1<'py, f64>,
    dt: Option<f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (a, b, c, d) = (to_mat(&a), to_mat(&b), to_mat(&c), to_mat(&d));
    let omega = omega.as_array().to_vec();
    let s = py.detach(|| freq_sigma_max(domain(dt), a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &omega))?;
    Ok(s.into_pyarray(py))
}
