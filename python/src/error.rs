//! Rust errors as the Python exceptions a caller expects: bad arguments are
//! `ValueError`, unreadable files `OSError`.

use pyo3::PyErr;
use pyo3::exceptions::{PyOSError, PyValueError};
use tandem_models::ModelError;

/// A configuration, layout or action the rules refuse.
pub fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A model that cannot be read or does not fit.
pub fn model_error(e: ModelError) -> PyErr {
    match e {
        ModelError::Io { .. } => PyOSError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}
