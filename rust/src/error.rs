//! Errors returned by every kernel of the crate.
//!
//! Two kinds, mirrored by the Python exceptions `smartbeam_rs.InputError`
//! (a `ValueError`) and `smartbeam_rs.NumericalError` (an `ArithmeticError`):
//! bad arguments, detected before any work, and numerical failures found
//! during the work. Messages always name the argument concerned.

use std::fmt;

/// The error type of the crate.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// An argument is malformed: wrong shape, not finite, out of range.
    InvalidInput {
        /// The argument's name, as the caller spells it.
        argument: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The computation could not be carried out reliably.
    Numerical(String),
}

impl Error {
    /// Shorthand for [`Error::InvalidInput`].
    pub fn input(argument: &'static str, reason: impl Into<String>) -> Self {
        Error::InvalidInput { argument, reason: reason.into() }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidInput { argument, reason } => write!(f, "{argument}: {reason}"),
            Error::Numerical(msg) => write!(f, "{msg}"),
        }
    }
}

impl std::error::Error for Error {}

/// Result alias used throughout the crate.
pub type Result<T> = std::result::Result<T, Error>;

/// Checks that every value of `values` is finite.
pub fn ensure_finite(argument: &'static str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(Error::input(argument, format!("entry {i} is not finite ({})", values[i]))),
    }
}

/// Checks that `value` is finite and strictly positive.
pub fn ensure_positive(argument: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::input(argument, format!("must be finite and > 0, got {value}")))
    }
}
