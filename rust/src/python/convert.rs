//! Array conversions shared by the bindings: NumPy ⇄ faer and flat buffers → NumPy.

use faer::Mat;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::sim::buffers;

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
    Ok(shaped(rows, cols, data)?.into_pyarray(py))
}

/// A row-major buffer of `rows × cols` values as an array, without a copy.
fn shaped(rows: usize, cols: usize, data: Vec<f64>) -> PyResult<Array2<f64>> {
    Array2::from_shape_vec((rows, cols), data).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))
}

/// The owner of the memory of a kept-samples array ([`samples_to_pyarray`]): when NumPy lets
/// go of the array, its buffer goes back to [`buffers`] for a later run.
#[pyclass(frozen)]
pub struct SampleBuffer {
    rows: Array2<f64>,
}

impl Drop for SampleBuffer {
    fn drop(&mut self) {
        let (values, _) = std::mem::take(&mut self.rows).into_raw_vec_and_offset();
        buffers::give(values);
    }
}

/// Wraps a row-major buffer of `rows × cols` kept samples as a NumPy array, without a copy;
/// a buffer large enough to be pooled ([`buffers::MIN_POOLED_VALUES`]) is owned by a
/// [`SampleBuffer`], so that it is reused once the array is dropped.
pub fn samples_to_pyarray<'py>(
    py: Python<'py>,
    rows: usize,
    cols: usize,
    data: Vec<f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    if data.capacity() < buffers::MIN_POOLED_VALUES {
        return rows_to_pyarray(py, rows, cols, data);
    }
    let owner = Bound::new(py, SampleBuffer { rows: shaped(rows, cols, data)? })?;
    // SAFETY: `owner` becomes the array's base object, so it lives as long as the array, and
    // its `rows` is never modified (frozen), so their memory is neither moved nor freed.
    Ok(unsafe { PyArray2::borrow_from_array(&owner.get().rows, owner.clone().into_any()) })
}
