//! The scan matcher's Rust parts (`smg_core::scan`), float64 in and out, with the GIL released:
//! `mgnav._core.score_scan_seeds` (seed scoring) and `mgnav._core.ScanIndex` (ICP on the scan map).

use numpy::{PyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;
use smg_core::scan::{self, IcpConfig, LikelihoodField, PointIndex};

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

fn points2<'a>(array: &'a PyReadonlyArray2<'_, f64>, what: &str) -> PyResult<&'a [[f64; 2]]> {
    if array.shape()[1] != 2 {
        return Err(invalid(format!("{what} must be (N, 2) (x, z) points, got shape {:?}", array.shape())));
    }
    let data = array.as_slice().map_err(|_| invalid(format!("{what} must be a C-contiguous float64 array")))?;
    pairs(data, what)
}

/// The scan map's points (M, 2) float64 bucketed for exact nearest-point queries within `bucket` metres;
/// `icp` refines poses of robot-frame scans on them (`mgnav.scan_match.ScanLocalizer._icp_numpy`'s numbers).
#[pyclass(name = "ScanIndex", module = "mgnav._core", frozen)]
pub struct PyScanIndex {
    inner: PointIndex,
}

#[pymethods]
impl PyScanIndex {
    #[new]
    fn new(points: PyReadonlyArray2<'_, f64>, bucket: f64) -> PyResult<Self> {
        Ok(Self { inner: PointIndex::new(points2(&points, "points")?, bucket).py()? })
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// ICP of `scan` (N, 2) robot-frame (forward, left) points from map pose `pose` (x, z, yaw):
    /// ((x, z, yaw), inlier fraction). Pairs farther than `match_radius` are not matched, fewer than
    /// `min_matches` pairs end it early; `inlier_m` is the inlier distance of the final pose.
    #[pyo3(signature = (scan, pose, iterations, match_radius, inlier_m, min_matches = 20))]
    fn icp(
        &self,
        py: Python<'_>,
        scan: PyReadonlyArray2<'_, f64>,
        pose: (f64, f64, f64),
        iterations: usize,
        match_radius: f64,
        inlier_m: f64,
        min_matches: usize,
    ) -> PyResult<((f64, f64, f64), f64)> {
        let scan = points2(&scan, "scan")?;
        let config = IcpConfig { iterations, match_radius, min_matches, inlier_m };
        let (p, inliers) = py.detach(|| scan::icp(&self.inner, scan, [pose.0, pose.1, pose.2], &config)).py()?;
        Ok(((p[0], p[1], p[2]), inliers))
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(score_scan_seeds, m)?)?;
    m.add_class::<PyScanIndex>()?;
    Ok(())
}
