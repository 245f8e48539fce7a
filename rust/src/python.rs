//! PyO3 bindings: the `smartbeam_rs._core` extension module.
//!
//! Thin wrappers over the pure kernels: convert NumPy arrays in, release the
//! interpreter for the work, convert results out. Kernel errors become
//! `InputError` (a `ValueError`) or `NumericalError` (an `ArithmeticError`).

mod batch;
mod convert;
mod fem;
mod fixed_order;
mod hinf;
mod multi;
mod sim;

use crate::error::Error;
use pyo3::create_exception;
use pyo3::exceptions::{PyArithmeticError, PyValueError};
use pyo3::PyErr;

// Declared in module `smartbeam_rs.errors` (which re-exports them), so that they pickle by
// reference and an error raised in a worker process arrives as the same class.
create_exception!(smartbeam_rs.errors, InputError, PyValueError, "An argument is malformed (shape, value, range).");
create_exception!(
    smartbeam_rs.errors,
    NumericalError,
    PyArithmeticError,
    "A computation could not be carried out reliably."
);

impl From<Error> for PyErr {
    fn from(err: Error) -> PyErr {
        match err {
            Error::InvalidInput { .. } => InputError::new_err(err.to_string()),
            Error::Numerical(_) => NumericalError::new_err(err.to_string()),
        }
    }
}

/// The extension module `smartbeam_rs._core`.
#[pyo3::pymodule]
mod _core {
    #[pymodule_export]
    use super::InputError;
    #[pymodule_export]
    use super::NumericalError;

    #[pymodule_export]
    use super::batch::{hinf_norm_batch, spectral_abscissa_batch};
    #[pymodule_export]
    use super::fem::{assemble_beam, assemble_parts, beam_mesh};

    #[pymodule_export]
    use super::sim::{discretize, expm, noise_stream, simulate_batch, whole_loop, ClosedLoop};

    #[pymodule_export]
    use super::fem::solve_stiffness;
    #[pymodule_export]
    use super::fixed_order::{spectral_abscissa, FixedOrderObjective};
    #[pymodule_export]
    use super::multi::FamilyObjective;

    #[pymodule_export]
    use super::hinf::frequency_response;
    #[pymodule_export]
    use super::hinf::hinf_gradient;
    #[pymodule_export]
    use super::hinf::hinf_norm;
    #[pymodule_export]
    use super::hinf::sigma_max;
}
