//! Every integer argument of the bindings goes through here. pyo3's own conversion of a Python int into
//! `usize` / `u32` raises a bare `OverflowError` for a negative value or one past the type (`2**64`,
//! `keyframes=-1`); these read any Python integer (or `__index__` object, as numpy's) and raise
//! `InvalidInputError` naming the parameter, its valid range and the value given.

use pyo3::prelude::*;
use pyo3::types::{PyBool, PyInt};

use crate::errors::invalid;

/// `value` as an integer in `[min, max]`.
fn in_range(value: &Bound<'_, PyAny>, name: &str, min: u64, max: u64) -> PyResult<u64> {
    let wrong = |shown: String| invalid(format!("{name} must be an integer in [{min}, {max}], got {shown}"));
    // A bool is an int to Python, but as a count or an id it is a slip.
    if value.is_instance_of::<PyBool>() {
        return Err(wrong(repr(value)));
    }
    let int = match value.cast::<PyInt>() {
        Ok(i) => i.clone(),
        // numpy integers and other `__index__` types; not floats or strings.
        Err(_) => match value.call_method0("__index__").and_then(|i| Ok(i.cast_into::<PyInt>()?)) {
            Ok(i) => i,
            Err(_) => return Err(wrong(format!("{} {}", type_of(value), repr(value)))),
        },
    };
    match int.extract::<u64>() {
        Ok(v) if (min..=max).contains(&v) => Ok(v),
        // Negative or past u64, the extraction fails: out of range either way.
        _ => Err(wrong(repr(int.as_any()))),
    }
}

fn type_of(value: &Bound<'_, PyAny>) -> String {
    value.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "an object".into())
}

/// The value as Python shows it, shortened (a 10,000-digit int is not a message).
fn repr(value: &Bound<'_, PyAny>) -> String {
    let text = match value.repr() {
        Ok(r) => r.to_string(),
        // Python refuses to print an int of more than 4300 digits; say how big it is instead.
        Err(_) => match value.call_method0("bit_length").and_then(|b| b.extract::<u64>()) {
            Ok(bits) => return format!("an integer of {bits} bits"),
            Err(_) => return "a value that cannot be shown".into(),
        },
    };
    if text.chars().count() > 40 {
        let head: String = text.chars().take(20).collect();
        format!("{head}... ({} digits)", text.chars().count())
    } else {
        text
    }
}

/// A count or an id held in `usize`, at least `min`.
pub fn usize_arg(value: &Bound<'_, PyAny>, name: &str, min: usize) -> PyResult<usize> {
    in_range(value, name, min as u64, usize::MAX as u64).map(|v| v as usize)
}

/// An integer held in `u32`, at least `min`.
pub fn u32_arg(value: &Bound<'_, PyAny>, name: &str, min: u32) -> PyResult<u32> {
    in_range(value, name, min as u64, u32::MAX as u64).map(|v| v as u32)
}

/// An optional `usize` (None stays None).
pub fn opt_usize_arg(value: Option<&Bound<'_, PyAny>>, name: &str, min: usize) -> PyResult<Option<usize>> {
    value.filter(|v| !v.is_none()).map(|v| usize_arg(v, name, min)).transpose()
}

/// A sequence of `usize` ids, each named `name[i]` in an error.
pub fn usize_list(value: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<usize>> {
    let items = value.try_iter().map_err(|_| invalid(format!("{name} must be a sequence of integers, got {}", type_of(value))))?;
    items.enumerate().map(|(i, item)| usize_arg(&item?, &format!("{name}[{i}]"), 0)).collect()
}

/// A sequence of `u32` values, each named `name[i]` in an error.
pub fn u32_list(value: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<u32>> {
    let items = value.try_iter().map_err(|_| invalid(format!("{name} must be a sequence of integers, got {}", type_of(value))))?;
    items.enumerate().map(|(i, item)| u32_arg(&item?, &format!("{name}[{i}]"), 0)).collect()
}
