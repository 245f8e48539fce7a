//! Bindings of [`crate::fem`].

use super::convert::rows_to_pyarray;
use crate::fem::{
    assemble, assemble_parts as kernel_parts, solve_stiffness as kernel_solve, BeamProperties, Boundary, Layout, Mesh,
    Patch, Role, Side, Span, Triplets, BAND,
};
use crate::Error;
use numpy::ndarray::Array2;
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

/// A patch as Python passes it: an element index (the paper's pair, sized by the
/// properties) or a dict `{start, length, side, role, thickness, width}`.
#[derive(FromPyObject)]
pub enum PatchArgument {
    /// Element of the uniform mesh.
    Element(usize),
    /// A patch by position.
    Placed(PlacedPatch),
}

/// The dict form of [`PatchArgument`].
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub struct PlacedPatch {
    start: f64,
    length: f64,
    side: String,
    role: String,
    thickness: f64,
    width: f64,
}

/// The kernel's [`Layout`] of the Python arguments.
fn layout(
    props: &BeamProperties,
    n_elements: usize,
    patches: Vec<PatchArgument>,
    boundary: &str,
) -> Result<Layout, Error> {
    let boundary = Boundary::parse(boundary)?;
    let patches = patches
        .into_iter()
        .enumerate()
        .map(|(index, patch)| match patch {
            PatchArgument::Element(e) => Ok(Patch::on_element(e, props)),
            PatchArgument::Placed(p) => {
                let side = Side::parse(&p.side).ok_or_else(|| {
                    Error::input(
                        "patches",
                        format!("patch {index}: side must be 'both', 'top' or 'bottom', got {:?}", p.side),
                    )
                })?;
                let role = Role::parse(&p.role).ok_or_else(|| {
                    Error::input(
                        "patches",
                        format!("patch {index}: role must be 'pair', 'actuator' or 'sensor', got {:?}", p.role),
                    )
                })?;
                let span = Span::Interval { start: p.start, length: p.length };
                Ok(Patch { span, side, role, thickness: p.thickness, width: p.width })
            }
        })
        .collect::<Result<Vec<_>, Error>>()?;
    Ok(Layout { n_elements, boundary, patches })
}

type Coo<'py> = (Bound<'py, PyArray1<usize>>, Bound<'py, PyArray1<usize>>, Bound<'py, PyArray1<f64>>);
type Band<'py> = Bound<'py, PyArray2<f64>>;

fn coo<'py>(py: Python<'py>, t: Triplets) -> Coo<'py> {
    (t.rows.into_pyarray(py), t.cols.into_pyarray(py), t.values.into_pyarray(py))
}

/// Assemble the beam: `(mass_band, stiffness_band, actuator_coo, sensor_coo)`.
///
/// Bands are `n_dof × 4` with `band[j, k] = A[j + k, j]`; couplings are
/// `(rows, cols, values)` triplets of `F` (`n_dof × n_actuators`) and of the sensor
/// map (`n_sensors × n_dof`). `boundary` is `"<left>-<right>"` with each end
/// `clamped`, `pinned` or `free`.
#[pyfunction]
#[pyo3(signature = (properties, n_elements, patches, boundary = "clamped-free"))]
pub fn assemble_beam<'py>(
    py: Python<'py>,
    properties: Properties,
    n_elements: usize,
    patches: Vec<PatchArgument>,
    boundary: &str,
) -> PyResult<(Band<'py>, Band<'py>, Coo<'py>, Coo<'py>)> {
    let props = BeamProperties::from(properties);
    let layout = layout(&props, n_elements, patches, boundary)?;
    let asm = py.detach(|| assemble(&props, &layout))?;
    Ok((
        rows_to_pyarray(py, asm.n_dof, BAND, asm.mass.data)?,
        rows_to_pyarray(py, asm.n_dof, BAND, asm.stiffness.data)?,
        coo(py, asm.actuator),
        coo(py, asm.sensor),
    ))
}

type MeshArrays<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<i64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<usize>>,
);

/// The refined mesh: `(positions, lengths, dofs, rigid_modes, spans)`.
///
/// `positions` (N + 1 nodes) and `lengths` (N elements) in m; `dofs[i] = [w, ψ]` free-DOF
/// indices of node `i`, −1 where a support holds it; `rigid_modes` (`n_dof × r`) the
/// rigid-body motions the supports allow (translation `w = 1`, rotation `w = x, ψ = 1`
/// combinations, not normalised); `spans[k] = [first, end)` the elements of patch `k`.
#[pyfunction]
#[pyo3(signature = (properties, n_elements, patches, boundary = "clamped-free"))]
pub fn beam_mesh<'py>(
    py: Python<'py>,
    properties: Properties,
    n_elements: usize,
    patches: Vec<PatchArgument>,
    boundary: &str,
) -> PyResult<MeshArrays<'py>> {
    let props = BeamProperties::from(properties);
    let layout = layout(&props, n_elements, patches, boundary)?;
    let mesh = py.detach(|| Mesh::new(&props, &layout))?;
    let dofs = Array2::from_shape_fn((mesh.positions.len(), 2), |(i, k)| mesh.dof(i, k).map_or(-1, |d| d as i64));
    let rigid = mesh.rigid_modes();
    let rigid = Array2::from_shape_fn((mesh.n_dof, rigid.len()), |(i, j)| rigid[j][i]);
    let spans =
        Array2::from_shape_fn((mesh.spans.len(), 2), |(k, j)| if j == 0 { mesh.spans[k].0 } else { mesh.spans[k].1 });
    Ok((
        mesh.positions.into_pyarray(py),
        mesh.lengths.into_pyarray(py),
        dofs.into_pyarray(py),
        rigid.into_pyarray(py),
        spans.into_pyarray(py),
    ))
}

/// The host and patch parts of `M` and `K`, assembled separately:
/// `(mass_host, mass_patch, stiffness_host, stiffness_patch, stiffness_affine)` (bands as
/// [`assemble_beam`]); `stiffness_affine` is false where a one-sided patch moves the
/// neutral axis with the moduli.
#[pyfunction]
#[pyo3(signature = (properties, n_elements, patches, boundary = "clamped-free"))]
pub fn assemble_parts<'py>(
    py: Python<'py>,
    properties: Properties,
    n_elements: usize,
    patches: Vec<PatchArgument>,
    boundary: &str,
) -> PyResult<(Band<'py>, Band<'py>, Band<'py>, Band<'py>, bool)> {
    let props = BeamProperties::from(properties);
    let layout = layout(&props, n_elements, patches, boundary)?;
    let parts = py.detach(|| kernel_parts(&props, &layout))?;
    let n = parts.mass_host.n;
    Ok((
        rows_to_pyarray(py, n, BAND, parts.mass_host.data)?,
        rows_to_pyarray(py, n, BAND, parts.mass_patch.data)?,
        rows_to_pyarray(py, n, BAND, parts.stiffness_host.data)?,
        rows_to_pyarray(py, n, BAND, parts.stiffness_patch.data)?,
        parts.stiffness_affine,
    ))
}

/// Solve `K x = f` (columns of `rhs`, `n_dof × k`) by the flexibility sweeps and the
/// force method of [`crate::fem::solve_stiffness`], accurate for meshes of any size; in
/// the complement of the rigid-body modes where the supports leave some.
#[pyfunction]
#[pyo3(signature = (rhs, properties, n_elements, patches, boundary = "clamped-free"))]
pub fn solve_stiffness<'py>(
    py: Python<'py>,
    rhs: PyReadonlyArray2<'py, f64>,
    properties: Properties,
    n_elements: usize,
    patches: Vec<PatchArgument>,
    boundary: &str,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let props = BeamProperties::from(properties);
    let layout = layout(&props, n_elements, patches, boundary)?;
    let view = rhs.as_array();
    let (rows, cols) = (view.shape()[0], view.shape()[1]);
    let mut data: Vec<f64> = view.iter().copied().collect();
    py.detach(|| kernel_solve(&props, &layout, &mut data, cols))?;
    rows_to_pyarray(py, rows, cols, data)
}
