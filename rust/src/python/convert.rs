//! Array conversions shared by the bindings: NumPy ⇄ faer and flat buffers → NumPy.

use faer::Mat;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;

/// Copies a 2-D NumPy array into a faer matrix.
pub fn to_mat(array: &PyReadonlyArray2<'_, f64>) -> Mat<f64> {
    let view = array.as_array();
    Mat::from_fn(view.nrows(), view.ncols(), |i, j| view[[i, j]])
}

/// Copies a faer matrix into a new NumPy array.
pub fn to_pyarray<'py>(py: Python<'py>, m: &Mat<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]).into_pyarray(py)
}

/// Four matrices `(A, B, C, D)` of a state-space model as NumPy arrays.
pub type StateSpaceArrays<'py> =
    (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

/// Copies `(A, B, C, D)` into new NumPy arrays.
pub fn state_space_to_pyarrays<'py>(py: Python<'py>, [a, b, c, d]: [&Mat<f64>; 4]) -> StateSpaceArrays<'py> {
    (to_pyarray(py, a), to_pyarray(py, b), to_pyarray(py, c), to_pyarray(py, d))
}

/// Wraps a row-major buffer of `rows × cols` values as a NumPy array, without a copy.
pub fn rows_to_pyarray<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    data: Vec<f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let array = Array2::from_shape_vec((rows, cols), data)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    Ok(array.into_pyarray(py))
}
