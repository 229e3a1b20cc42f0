//! `mgnav._core`: thin pyo3 bindings over `smg_core`. Each area lives in its own module with a `register`
//! function; errors cross the boundary only through `errors::to_py`.

use pyo3::prelude::*;

mod errors;
mod ints;

mod graph;
mod schedule;

mod collision;
mod grid;
mod render;
mod scan;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    graph::register(m)?;
    schedule::register(m)?;
    collision::register(m)?;
    grid::register(m)?;
    render::register(m)?;
    scan::register(m)?;
    Ok(())
}
