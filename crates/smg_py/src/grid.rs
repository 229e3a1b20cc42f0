//! `mgnav._core.NavGrid`: occupancy-grid geodesics, shortest paths and clearance over `smg_core::spatial::grid`.
//! Points are world `(x, z)` pairs; cells are `(row, col)` pairs, rows along z and columns along x.

use numpy::{PyArray1, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyType;
use smg_core::spatial::grid::NavGrid;
use smg_core::CoreError;

use crate::collision::input::{finite, floats, integers};
use crate::errors::{invalid, ToPyResult};

fn xz(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<[f32; 2]> {
    floats(obj, name, &[Some(2)], "2")?.fixed::<2>()
}

fn xz_rows(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<[f32; 2]>> {
    Ok(floats(obj, name, &[None, Some(2)], "N, 2")?.rows::<2>())
}

/// Goals as (G, 2), or one goal as (2,).
fn goals(obj: &Bound<'_, PyAny>) -> PyResult<Vec<[f32; 2]>> {
    let one = floats(obj, "goals", &[Some(2)], "2");
    match one {
        Ok(g) => Ok(vec![g.fixed::<2>()?]),
        Err(_) => xz_rows(obj, "goals"),
    }
}

fn no_path(py: Python<'_>, start: [f32; 2], goal: [f32; 2]) -> PyErr {
    let msg = format!("no free path on the grid from {start:?} to {goal:?}");
    match py.import("mgnav.errors").and_then(|m| m.getattr("NoPathError")).and_then(|c| Ok(c.cast_into::<PyType>()?)) {
        Ok(cls) => PyErr::from_type(cls, msg),
        Err(e) => e,
    }
}

/// An occupancy grid on the floor plane: `occupied` (H, W) bool/uint8 (nonzero = blocked), `origin` the world
/// `(x0, z0)` of the corner of cell (0, 0), `resolution` metres per cell. Cell (i, j) has centre
/// `(x0 + (j + 0.5) res, z0 + (i + 0.5) res)`. Geodesics are Dijkstra on a 16-neighbourhood of straight
/// segments, so never below the Euclidean distance and at most ~3% above the true geodesic on open ground.
#[pyclass(name = "NavGrid", module = "mgnav._core", frozen)]
pub struct PyNavGrid {
    inner: NavGrid,
}

#[pymethods]
impl PyNavGrid {
    #[new]
    fn new(occupied: &Bound<'_, PyAny>, origin: &Bound<'_, PyAny>, resolution: f64) -> PyResult<Self> {
        let mask = floats(occupied, "occupied", &[None, None], "H, W")?;
        let origin = xz(origin, "origin")?;
        let cells = mask.data.iter().map(|&c| c != 0.0).collect();
        let grid = NavGrid::new(mask.shape[0], mask.shape[1], cells, origin, finite("resolution", resolution)?);
        Ok(Self { inner: grid.py()? })
    }

    /// `(H, W)`.
    #[getter]
    fn shape(&self) -> (usize, usize) {
        (self.inner.rows(), self.inner.cols())
    }

    /// `(x0, z0)`.
    #[getter]
    fn origin(&self) -> (f32, f32) {
        let o = self.inner.origin();
        (o[0], o[1])
    }

    #[getter]
    fn resolution(&self) -> f32 {
        self.inner.resolution()
    }

    /// The occupancy mask, bool (H, W).
    #[getter]
    fn occupied<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let mask = PyArray1::from_slice(py, self.inner.occupied());
        Ok(mask.reshape([self.inner.rows(), self.inner.cols()])?.into_any())
    }

    fn __repr__(&self) -> String {
        let o = self.inner.origin();
        format!("NavGrid(shape=({}, {}), origin=({}, {}), resolution={})", self.inner.rows(), self.inner.cols(), o[0], o[1], self.inner.resolution())
    }

    /// World points (N, 2) xz -> cells (N, 2) int64 `(row, col)`; cells off the grid are returned as they are
    /// (negative or >= shape), so callers can test them.
    fn to_cell<'py>(&self, py: Python<'py>, points: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let pts = xz_rows(points, "points")?;
        let cells: Vec<i64> = pts.iter().flat_map(|p| {
            let (i, j) = self.inner.to_cell_unbounded(*p);
            [i, j]
        }).collect();
        Ok(PyArray1::from_vec(py, cells).reshape([pts.len(), 2])?.into_any())
    }

    /// Cells (N, 2) `(row, col)` integers -> world centres (N, 2) xz float32.
    fn to_world<'py>(&self, py: Python<'py>, cells: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let (c, shape) = integers(cells, "cells", &[None, Some(2)], "N, 2")?;
        let out: Vec<f32> = c.chunks_exact(2).flat_map(|rc| self.inner.to_world(rc[0], rc[1])).collect();
        Ok(PyArray1::from_vec(py, out).reshape([shape[0], 2])?.into_any())
    }

    /// bool (N,): the point's cell is on the grid and free.
    fn is_free<'py>(&self, py: Python<'py>, points: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<bool>>> {
        let pts = xz_rows(points, "points")?;
        Ok(PyArray1::from_vec(py, pts.iter().map(|p| self.inner.is_free(*p)).collect()))
    }

    /// The point itself when its cell is free, else the centre of the nearest free cell, (2,) float32.
    fn nearest_free<'py>(&self, py: Python<'py>, point: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let p = self.inner.nearest_free(xz(point, "point")?).py()?;
        Ok(PyArray1::from_slice(py, &p))
    }

    /// Geodesic distance (metres) from every cell centre to the nearest of `goals` (G, 2) xz, float32 (H, W),
    /// inf where unreachable. Goals on occupied cells are snapped to the nearest free cell (distance added).
    /// Runs without the GIL.
    fn distance_field<'py>(&self, py: Python<'py>, goals: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let g = self::goals(goals)?;
        let field = py.detach(|| self.inner.distance_field(&g)).py()?;
        Ok(PyArray1::from_vec(py, field).reshape([self.inner.rows(), self.inner.cols()])?.into_any())
    }

    /// Geodesic distance from `start` (2,) to the nearest of `goals` (G, 2); inf if unreachable.
    /// A start or goal off the grid is an InvalidInputError. Runs without the GIL.
    fn geodesic(&self, py: Python<'_>, start: &Bound<'_, PyAny>, goals: &Bound<'_, PyAny>) -> PyResult<f64> {
        let (s, g) = (xz(start, "start")?, self::goals(goals)?);
        py.detach(|| self.inner.geodesic(s, &g)).py()
    }

    /// Samples `field` (H, W) at world `points` (N, 2): bilinear between the four surrounding cell centres when
    /// all are finite, else the value of the point's cell; inf off the grid. float32 (N,).
    fn lookup<'py>(&self, py: Python<'py>, field: &Bound<'py, PyAny>, points: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let (h, w) = (self.inner.rows(), self.inner.cols());
        // The field may legitimately hold inf (unreachable cells): read it without the finiteness check.
        let f = read_field(field, h, w)?;
        let pts = xz_rows(points, "points")?;
        let out = pts.iter().map(|p| self.inner.lookup(&f, *p)).collect::<smg_core::Result<Vec<f32>>>().py()?;
        Ok(PyArray1::from_vec(py, out))
    }

    /// World waypoints (P, 2) float32 from `start` to `goal` (both included), pulled taut; NoPathError when the
    /// goal cannot be reached. Runs without the GIL.
    fn shortest_path<'py>(&self, py: Python<'py>, start: &Bound<'py, PyAny>, goal: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let (s, g) = (xz(start, "start")?, xz(goal, "goal")?);
        let path = match py.detach(|| self.inner.shortest_path(s, g)) {
            Ok(p) => p,
            Err(CoreError::NoPath { .. }) => return Err(no_path(py, s, g)),
            Err(e) => return Err(crate::errors::to_py(e)),
        };
        let n = path.len();
        let flat: Vec<f32> = path.into_iter().flatten().collect();
        Ok(PyArray1::from_vec(py, flat).reshape([n, 2])?.into_any())
    }

    /// Metres from every cell centre to the nearest occupied cell centre (exact Euclidean distance transform),
    /// float32 (H, W); inf everywhere when nothing is occupied.
    fn clearance<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let c = py.detach(|| self.inner.clearance());
        Ok(PyArray1::from_vec(py, c).reshape([self.inner.rows(), self.inner.cols()])?.into_any())
    }
}

/// A float (H, W) field that may contain inf (not NaN).
fn read_field(field: &Bound<'_, PyAny>, h: usize, w: usize) -> PyResult<Vec<f32>> {
    let np = field.py().import("numpy")?;
    let arr = np.call_method1("asarray", (field,)).map_err(|_| invalid("field must be a float array of shape (H, W)"))?;
    let kind: String = arr.getattr("dtype")?.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "f" | "i" | "u") {
        return Err(invalid(format!("field must be a float array, got dtype {}", arr.getattr("dtype")?)));
    }
    let arr = np.call_method1("ascontiguousarray", (arr, "float32"))?;
    let a = arr.cast::<numpy::PyArrayDyn<f32>>().map_err(|e| invalid(format!("field: {e}")))?;
    let r = a.try_readonly().map_err(|e| invalid(format!("field: {e}")))?;
    if r.shape() != [h, w] {
        return Err(invalid(format!("field must have the grid's shape ({h}, {w}), got {:?}", r.shape())));
    }
    let v = r.as_slice().map_err(|e| invalid(format!("field: {e}")))?.to_vec();
    if v.iter().any(|x| x.is_nan()) {
        return Err(invalid("field must not contain NaN (inf marks unreachable cells)"));
    }
    Ok(v)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyNavGrid>()?;
    Ok(())
}
