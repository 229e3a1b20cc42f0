//! The one bridge from `CoreError` to Python. The exception classes live in `mgnav.errors` (pure Python, so
//! they can inherit from both `MGNavError` and the matching builtin such as `ValueError`).

use pyo3::exceptions::{PyMemoryError, PyRuntimeError};
use pyo3::prelude::*;
use pyo3::types::PyType;
use smg_core::CoreError;

fn raise(py: Python<'_>, class: &str, msg: String) -> PyErr {
    let found = py.import("mgnav.errors").and_then(|m| m.getattr(class)).and_then(|c| Ok(c.cast_into::<PyType>()?));
    match found {
        Ok(cls) => PyErr::from_type(cls, msg),
        // mgnav.errors missing or broken: still raise, with the message, rather than panic.
        Err(e) => PyRuntimeError::new_err(format!("{msg} (and mgnav.errors.{class} is unavailable: {e})")),
    }
}

/// Converts a core error into the matching `mgnav.errors` exception.
pub fn to_py(err: CoreError) -> PyErr {
    Python::attach(|py| match err {
        CoreError::InvalidInput(m) => raise(py, "InvalidInputError", m),
        e @ CoreError::NoPath { .. } => raise(py, "NoPathError", e.to_string()),
        CoreError::GraphFile(m) => raise(py, "GraphFileError", m),
        CoreError::OutOfMemory(m) => PyMemoryError::new_err(m),
    })
}

/// A Python `InvalidInputError` with a message, for checks done in the bindings themselves.
pub fn invalid(msg: impl Into<String>) -> PyErr {
    Python::attach(|py| raise(py, "InvalidInputError", msg.into()))
}

/// `Result<T, CoreError>` -> `PyResult<T>`.
pub trait ToPyResult<T> {
    fn py(self) -> PyResult<T>;
}

impl<T> ToPyResult<T> for smg_core::Result<T> {
    fn py(self) -> PyResult<T> {
        self.map_err(to_py)
    }
}
