//! Bindings of [`crate::fem`].

use super::convert::rows_to_pyarray;
use crate::fem::{assemble, solve_stiffness as kernel_solve, BeamProperties, Triplets, BAND};
use crate::Error;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;

/// The beam properties as Python passes them: a dict with one key per field of
/// [`BeamProperties`] (`length`, `width`, …, `piezo_density`).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct Properties {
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
}

impl From<Properties> for BeamProperties {
    fn from(p: Properties) -> Self {
        BeamProperties {
            length: p.length,
            width: p.width,
            thickness: p.thickness,
            density: p.density,
            youngs_modulus: p.youngs_modulus,
            piezo_d31: p.piezo_d31,
            piezo_g31: p.piezo_g31,
            piezo_youngs_modulus: p.piezo_youngs_modulus,
            piezo_width: p.piezo_width,
            piezo_thickness: p.piezo_thickness,
            piezo_density: p.piezo_density,
        }
    }
}

type Coo<'py> = (Bound<'py, PyArray1<usize>>, Bound<'py, PyArray1<usize>>, Bound<'py, PyArray1<f64>>);

fn coo<'py>(py: Python<'py>, t: Triplets) -> Coo<'py> {
    (t.rows.into_pyarray(py), t.cols.into_pyarray(py), t.values.into_pyarray(py))
}

/// Assemble the clamped beam: `(mass_band, stiffness_band, actuator_coo, sensor_coo)`.
///
/// Bands are `n_dof × 4` with `band[j, k] = A[j + k, j]`; couplings are
/// `(rows, cols, values)` triplets of `F` (`n_dof × n_patches`) and of the sensor
/// map (`n_patches × n_dof`).
#[pyfunction]
#[allow(clippy::type_complexity)]
pub fn assemble_beam<'py>(
    py: Python<'py>,
    properties: Properties,
    n_elements: usize,
    patches: Vec<usize>,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>, Coo<'py>, Coo<'py>)> {
    let props = BeamProperties::from(properties);
    let asm = py.detach(|| assemble(&props, n_elements, &patches))?;
    Ok((
        rows_to_pyarray(py, asm.n_dof, BAND, asm.mass.data)?,
        rows_to_pyarray(py, asm.n_dof, BAND, asm.stiffness.data)?,
        coo(py, asm.actuator),
        coo(py, asm.sensor),
    ))
}

/// Solve `K x = f` (columns of `rhs`, `n_dof × k`) by the flexibility sweeps of
/// [`crate::fem::solve_stiffness`], accurate for meshes of any size.
#[pyfunction]
pub fn solve_stiffness<'py>(
    py: Python<'py>,
    rhs: PyReadonlyArray2<'py, f64>,
    properties: Properties,
    n_elements: usize,
    patches: Vec<usize>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let props = BeamProperties::from(properties);
    let view = rhs.as_array();
    let (rows, cols) = (view.shape()[0], view.shape()[1]);
    if rows != 2 * n_elements {
        let reason = format!("expected {} rows (n_dof), got {rows}", 2 * n_elements);
        return Err(Error::input("rhs", reason).into());
    }
    let mut data: Vec<f64> = view.iter().copied().collect();
    py.detach(|| kernel_solve(&props, n_elements, &patches, &mut data))?;
    rows_to_pyarray(py, rows, cols, data)
}
