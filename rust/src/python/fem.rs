//! Bindings of [`crate::fem`].

use crate::fem::{assemble, solve_stiffness as kernel_solve, BeamProperties, Triplets, BAND};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;

type Coo<'py> = (Bound<'py, PyArray1<usize>>, Bound<'py, PyArray1<usize>>, Bound<'py, PyArray1<f64>>);

fn coo<'py>(py: Python<'py>, t: Triplets) -> Coo<'py> {
    (t.rows.into_pyarray(py), t.cols.into_pyarray(py), t.values.into_pyarray(py))
}

fn band<'py>(py: Python<'py>, n: usize, data: Vec<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let array = Array2::from_shape_vec((n, BAND), data)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    Ok(array.into_pyarray(py))
}

/// Assemble the clamped beam: `(mass_band, stiffness_band, actuator_coo, sensor_coo)`.
///
/// Bands are `n_dof × 4` with `band[j, k] = A[j + k, j]`; couplings are
/// `(rows, cols, values)` triplets of `F` (`n_dof × n_patches`) and of the sensor
/// map (`n_patches × n_dof`).
#[pyfunction]
#[pyo3(signature = (*, length, width, thickness, density, youngs_modulus, piezo_d31, piezo_g31,
    piezo_youngs_modulus, piezo_width, piezo_thickness, piezo_density, n_elements, patches))]
#[allow(clippy::too_many_arguments)]
#[allow(clippy::type_complexity)]
pub fn assemble_beam<'py>(
    py: Python<'py>,
    length: f64,
    width: f64,
    thickness: f64,
    density: f64,
    youngs_modulus: f64,
    piezo_d31: f64,
    piezo_g31: f64,
    piezo_youngs_modulus: f64,
    piezo_width: f64,
    piezo_thickness: f64,
    piezo_density: f64,
    n_elements: usize,
    patches: Vec<usize>,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>, Coo<'py>, Coo<'py>)> {
    let props = BeamProperties {
        length,
        width,
        thickness,
        density,
        youngs_modulus,
        piezo_d31,
        piezo_g31,
        piezo_youngs_modulus,
        piezo_width,
        piezo_thickness,
        piezo_density,
    };
    let asm = py.detach(|| assemble(&props, n_elements, &patches))?;
    Ok((
        band(py, asm.n_dof, asm.mass.data)?,
        band(py, asm.n_dof, asm.stiffness.data)?,
        coo(py, asm.actuator),
        coo(py, asm.sensor),
    ))
}

/// Solve `K x = f` (columns of `rhs`, `n_dof × k`) by the flexibility sweeps of
/// [`crate::fem::solve_stiffness`], accurate for meshes of any size.
#[pyfunction]
#[pyo3(signature = (rhs, *, length, width, thickness, density, youngs_modulus, piezo_d31, piezo_g31,
    piezo_youngs_modulus, piezo_width, piezo_thickness, piezo_density, n_elements, patches))]
#[allow(clippy::too_many_arguments)]
pub fn solve_stiffness<'py>(
    py: Python<'py>,
    rhs: PyReadonlyArray2<'py, f64>,
    length: f64,
    width: f64,
    thickness: f64,
    density: f64,
    youngs_modulus: f64,
    piezo_d31: f64,
    piezo_g31: f64,
    piezo_youngs_modulus: f64,
    piezo_width: f64,
    piezo_thickness: f64,
    piezo_density: f64,
    n_elements: usize,
    patches: Vec<usize>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let props = BeamProperties {
        length,
        width,
        thickness,
        density,
        youngs_modulus,
        piezo_d31,
        piezo_g31,
        piezo_youngs_modulus,
        piezo_width,
        piezo_thickness,
        piezo_density,
    };
    let rhs = rhs.as_array();
    let shape = (rhs.shape()[0], rhs.shape()[1]);
    if shape.0 != 2 * n_elements {
        return Err(crate::Error::input(
            "rhs",
            format!("expected {} rows (n_dof), got {}", 2 * n_elements, shape.0),
        )
        .into());
    }
    let mut data: Vec<f64> = rhs.iter().copied().collect();
    py.detach(|| kernel_solve(&props, n_elements, &patches, &mut data))?;
    let array = Array2::from_shape_vec(shape, data)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    Ok(array.into_pyarray(py))
}
