//! The one bridge from `CoreError` to Python. The exception classes live in `mgnav.errors` (pure Python, so
//! they can inherit from both `MGNavError` and the matching builtin such as `ValueError`).

use pyo3::prelude::*;
use smg_core::CoreError;

fn raise(py: Python<'_>, class: &str, msg: String) -> PyErr {
    match py.import("mgnav.errors").and_then(|m| m.getattr(class)) {
        Ok(cls) => PyErr::from_type(cls.cast_into().expect("mgnav.errors holds exception classes"), msg),
        Err(e) => e,
    }
}

/// Converts a core error into the matching `mgnav.errors` exception.
pub fn to_py(err: CoreError) -> PyErr {
    Python::attach(|py| match err {
        CoreError::InvalidInput(m) => raise(py, "InvalidInputError", m),
        e @ CoreError::NoPath { .. } => raise(py, "NoPathError", e.to_string()),
        CoreError::GraphFile(m) => raise(py, "GraphFileError", m),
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
