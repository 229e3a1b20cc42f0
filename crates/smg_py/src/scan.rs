//! `mgnav._core.score_scan_seeds`: the scan matcher's seed scoring (`smg_core::scan`), float64 in and out,
//! with the GIL released.

use numpy::{PyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;
use smg_core::scan::{self, LikelihoodField};

use crate::errors::{invalid, ToPyResult};

fn pairs<'a>(data: &'a [f64], what: &str) -> PyResult<&'a [[f64; 2]]> {
    let (chunks, rest) = data.as_chunks::<2>();
    if !rest.is_empty() {
        return Err(invalid(format!("{what} must hold (x, z) pairs")));
    }
    Ok(chunks)
}

/// Mean field value under every seed (S, 2) + heading's points (Y, N, 2): scores (S * Y,) seed-major, the
/// numbers of `mgnav.scan_match.ScanLocalizer._score_numpy`. `field` (rows, cols) float64, cell (0, 0) at
/// `origin` (x, z), `cell` metres a side.
#[pyfunction]
fn score_scan_seeds<'py>(
    py: Python<'py>,
    field: PyReadonlyArray2<'py, f64>,
    origin: (f64, f64),
    cell: f64,
    seeds: PyReadonlyArray2<'py, f64>,
    rotated: PyReadonlyArray3<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (rows, cols) = (field.shape()[0], field.shape()[1]);
    if seeds.shape()[1] != 2 || rotated.shape()[2] != 2 {
        return Err(invalid(format!(
            "seeds must be (S, 2) and rotated (Y, N, 2), got {:?} and {:?}",
            seeds.shape(),
            rotated.shape()
        )));
    }
    let points = rotated.shape()[1];
    let values = field.as_slice().map_err(|_| invalid("field must be a C-contiguous float64 array"))?;
    let seed_data = seeds.as_slice().map_err(|_| invalid("seeds must be a C-contiguous float64 array"))?;
    let rot_data = rotated.as_slice().map_err(|_| invalid("rotated must be a C-contiguous float64 array"))?;
    let (s, r) = (pairs(seed_data, "seeds")?, pairs(rot_data, "rotated")?);
    let grid = LikelihoodField { values, rows, cols, origin: [origin.0, origin.1], cell };
    let scores = py.detach(|| scan::score_seeds(&grid, s, r, points)).py()?;
    Ok(PyArray1::from_vec(py, scores))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(score_scan_seeds, m)?)?;
    Ok(())
}
