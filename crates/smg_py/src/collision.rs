//! `mgnav._core.CollisionWorld` and `check_trajectories_points`: thin wrappers over `smg_core::spatial::collision`.
//! Arrays are validated here (shape, dtype, finiteness) and copied into contiguous `f32`; heavy batches run with
//! the GIL released. Results come back as `float32` / `int64` numpy arrays.

use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use smg_core::spatial::collision::{self, Agent, CollisionWorld, FloorRect, ObjectId, Point3, PointObstacles};

use crate::errors::{invalid, ToPyResult};
use crate::ints::u32_arg;

/// Array input helpers shared by the collision and grid bindings.
pub(crate) mod input {
    use super::*;

    /// A float array read into a contiguous `f32` buffer, with its shape.
    pub struct Floats {
        pub data: Vec<f32>,
        pub shape: Vec<usize>,
    }

    impl Floats {
        /// Rows of `N` values (the caller checked the last dimension is `N`).
        pub fn rows<const N: usize>(&self) -> Vec<[f32; N]> {
            self.data.chunks_exact(N).map(|c| std::array::from_fn(|i| c[i])).collect()
        }

        /// The `N` values of a `(N,)` array (an error, not a panic, should a caller skip the shape check).
        pub fn fixed<const N: usize>(&self) -> PyResult<[f32; N]> {
            self.data.get(..N).and_then(|d| d.try_into().ok()).ok_or_else(|| {
                invalid(format!("expected {N} values, got {}", self.data.len()))
            })
        }
    }

    fn shape_text(expect: &[Option<usize>], names: &str) -> String {
        let dims: Vec<String> = expect
            .iter()
            .zip(names.split(','))
            .map(|(d, n)| d.map_or_else(|| n.trim().to_string(), |v| v.to_string()))
            .collect();
        format!("({})", dims.join(", "))
    }

    fn check_shape(name: &str, shape: &[usize], expect: &[Option<usize>], names: &str) -> PyResult<()> {
        let ok = shape.len() == expect.len() && shape.iter().zip(expect).all(|(s, e)| e.is_none_or(|e| *s == e));
        if ok {
            Ok(())
        } else {
            Err(invalid(format!("{name} must have shape {}, got {:?}", shape_text(expect, names), shape)))
        }
    }

    fn as_ndarray<'py>(obj: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        obj.py().import("numpy")?.call_method1("asarray", (obj,))
    }

    /// Reads a float32 / float64 / integer array of shape `expect` (`None` = any size; `names` names the axes
    /// for messages, e.g. "N, 3") into `f32`, rejecting NaN and infinities.
    pub fn floats(obj: &Bound<'_, PyAny>, name: &str, expect: &[Option<usize>], names: &str) -> PyResult<Floats> {
        let (data, shape) = if let Ok(a) = obj.cast::<PyArrayDyn<f32>>() {
            let r = a.try_readonly().map_err(|e| invalid(format!("{name}: {e}")))?;
            let shape = r.shape().to_vec();
            let data = match r.as_slice() {
                Ok(s) => s.to_vec(),
                Err(_) => r.as_array().iter().copied().collect(),
            };
            (data, shape)
        } else if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
            let r = a.try_readonly().map_err(|e| invalid(format!("{name}: {e}")))?;
            (r.as_array().iter().map(|&v| v as f32).collect(), r.shape().to_vec())
        } else {
            let arr = as_ndarray(obj).map_err(|_| invalid(format!("{name} must be a float array, got {}", type_name(obj))))?;
            let kind: String = arr.getattr("dtype")?.getattr("kind")?.extract()?;
            if !matches!(kind.as_str(), "b" | "i" | "u" | "f") {
                return Err(invalid(format!("{name} must be a float array, got dtype {}", arr.getattr("dtype")?)));
            }
            let arr = arr.call_method1("astype", ("float64",))?;
            return floats(&arr, name, expect, names);
        };
        check_shape(name, &shape, expect, names)?;
        if let Some(i) = data.iter().position(|v| !v.is_finite()) {
            return Err(invalid(format!("{name} must be finite, found {} at flat index {i}", data[i])));
        }
        Ok(Floats { data, shape })
    }

    /// Reads an integer array of shape `expect` into `i64` (floats are refused: indices must be exact).
    pub fn integers(obj: &Bound<'_, PyAny>, name: &str, expect: &[Option<usize>], names: &str) -> PyResult<(Vec<i64>, Vec<usize>)> {
        let arr = as_ndarray(obj).map_err(|_| invalid(format!("{name} must be an integer array, got {}", type_name(obj))))?;
        let kind: String = arr.getattr("dtype")?.getattr("kind")?.extract()?;
        if !matches!(kind.as_str(), "i" | "u" | "b") {
            return Err(invalid(format!("{name} must be an integer array, got dtype {}", arr.getattr("dtype")?)));
        }
        let arr = arr.call_method1("astype", ("int64",))?;
        let a = arr.cast::<PyArrayDyn<i64>>().map_err(|e| invalid(format!("{name}: {e}")))?;
        let r = a.try_readonly().map_err(|e| invalid(format!("{name}: {e}")))?;
        let shape = r.shape().to_vec();
        check_shape(name, &shape, expect, names)?;
        Ok((r.as_array().iter().copied().collect(), shape))
    }

    /// A Python float that must be finite; ranges are checked by the core, which names the argument too.
    pub fn finite(name: &str, v: f64) -> PyResult<f32> {
        if v.is_finite() {
            Ok(v as f32)
        } else {
            Err(invalid(format!("{name} must be finite, got {v}")))
        }
    }

    fn type_name(obj: &Bound<'_, PyAny>) -> String {
        obj.get_type().name().map_or_else(|_| "an unknown type".into(), |n| n.to_string())
    }
}

use input::{finite, floats, integers};

/// Two corners of a box, float32 (3,) each.
type Corners<'py> = (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>);
/// Per-trajectory (or per-ray) float32 values and int64 indices.
type Checked<'py> = (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<i64>>);

fn point(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Point3<f32>> {
    let p = floats(obj, name, &[Some(3)], "3")?.fixed::<3>()?;
    Ok(Point3::new(p[0], p[1], p[2]))
}

fn vec3_out<'py>(py: Python<'py>, v: [f32; 3]) -> Bound<'py, PyArray1<f32>> {
    PyArray1::from_slice(py, &v)
}

fn agent(radius: f64, height: f64) -> PyResult<Agent> {
    Agent::new(finite("radius", radius)?, finite("height", height)?).py()
}

/// The static scene for agent queries: boxes, vertical cylinders and triangle meshes (Habitat frame, y up).
/// The agent is a vertical cylinder standing on its base position, spanning y .. y + height. The floor is
/// implicit; do not add it as geometry.
#[pyclass(name = "CollisionWorld", module = "mgnav._core")]
pub struct PyCollisionWorld {
    inner: CollisionWorld,
}

#[pymethods]
impl PyCollisionWorld {
    #[new]
    fn new() -> Self {
        Self { inner: CollisionWorld::new() }
    }

    /// Adds a box centred at `center` (3,) with `half_extents` (3,), rotated by `yaw` radians about +y.
    fn add_box(&mut self, center: &Bound<'_, PyAny>, half_extents: &Bound<'_, PyAny>, yaw: f64) -> PyResult<ObjectId> {
        let c = floats(center, "center", &[Some(3)], "3")?.fixed::<3>()?;
        let h = floats(half_extents, "half_extents", &[Some(3)], "3")?.fixed::<3>()?;
        self.inner.add_box(c, h, finite("yaw", yaw)?).py()
    }

    /// Adds boxes from rows `[cx, cy, cz, hx, hy, hz, yaw]` (N, 7); returns their ids.
    fn add_boxes(&mut self, boxes: &Bound<'_, PyAny>) -> PyResult<Vec<ObjectId>> {
        let rows = floats(boxes, "boxes", &[None, Some(7)], "N, 7")?.rows::<7>();
        self.inner.add_boxes(&rows).py()
    }

    /// Adds a vertical cylinder (axis = y) centred at `center` (3,).
    fn add_cylinder(&mut self, center: &Bound<'_, PyAny>, radius: f64, half_height: f64) -> PyResult<ObjectId> {
        let c = floats(center, "center", &[Some(3)], "3")?.fixed::<3>()?;
        self.inner.add_cylinder(c, finite("radius", radius)?, finite("half_height", half_height)?).py()
    }

    /// Adds vertical cylinders from rows `[cx, cy, cz, radius, half_height]` (N, 5); returns their ids.
    fn add_cylinders(&mut self, cylinders: &Bound<'_, PyAny>) -> PyResult<Vec<ObjectId>> {
        let rows = floats(cylinders, "cylinders", &[None, Some(5)], "N, 5")?.rows::<5>();
        self.inner.add_cylinders(&rows).py()
    }

    /// Adds a triangle mesh: `vertices` (V, 3) world coordinates, `triangles` (T, 3) integer vertex indices.
    fn add_mesh(&mut self, vertices: &Bound<'_, PyAny>, triangles: &Bound<'_, PyAny>) -> PyResult<ObjectId> {
        let v = floats(vertices, "vertices", &[None, Some(3)], "V, 3")?.rows::<3>();
        let (t, _) = integers(triangles, "triangles", &[None, Some(3)], "T, 3")?;
        if let Some(bad) = t.iter().find(|&&i| i < 0 || i >= v.len() as i64) {
            return Err(invalid(format!("triangles must index vertices 0..{}, got index {bad}", v.len())));
        }
        let t: Vec<[u32; 3]> = t.chunks_exact(3).map(|c| [c[0] as u32, c[1] as u32, c[2] as u32]).collect();
        self.inner.add_mesh(&v, &t).py()
    }

    /// Removes an object by id (InvalidInputError for an unknown or removed id).
    fn remove(&mut self, id: &Bound<'_, PyAny>) -> PyResult<()> {
        let id = u32_arg(id, "id", 0)?;
        self.inner.remove(id).py()
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    fn __repr__(&self) -> String {
        format!("CollisionWorld({} objects)", self.inner.len())
    }

    /// `(min (3,), max (3,))` corners of the box around every object.
    fn bounds<'py>(&self, py: Python<'py>) -> PyResult<Corners<'py>> {
        let (lo, hi) = self.inner.bounds().ok_or_else(|| invalid("bounds() of an empty CollisionWorld"))?;
        Ok((vec3_out(py, [lo.x, lo.y, lo.z]), vec3_out(py, [hi.x, hi.y, hi.z])))
    }

    /// Whether the agent cylinder (base at `position`, spanning y .. y + height) overlaps any object.
    fn agent_collides(&self, position: &Bound<'_, PyAny>, radius: f64, height: f64) -> PyResult<bool> {
        Ok(self.inner.agent_collides(&agent(radius, height)?, &point(position, "position")?))
    }

    /// Sweeps the agent along `motion`: `(toi in [0, 1], normal (3,))`; `toi = 1` and a zero normal when free.
    fn cast_agent<'py>(
        &self,
        py: Python<'py>,
        position: &Bound<'py, PyAny>,
        motion: &Bound<'py, PyAny>,
        radius: f64,
        height: f64,
    ) -> PyResult<(f32, Bound<'py, PyArray1<f32>>)> {
        let (a, p, m) = (agent(radius, height)?, point(position, "position")?, point(motion, "motion")?.coords);
        Ok(match self.inner.cast_agent(&a, &p, &m) {
            Some(hit) => (hit.toi, vec3_out(py, hit.normal.into())),
            None => (1.0, vec3_out(py, [0.0; 3])),
        })
    }

    /// Habitat-like move: `(new_position (3,), collided)`; sliding along what it meets unless `slide` is false
    /// (then it stops before the contact); never ends inside geometry when starting free.
    #[pyo3(signature = (position, motion, radius, height, slide = true))]
    fn move_agent<'py>(
        &self,
        py: Python<'py>,
        position: &Bound<'py, PyAny>,
        motion: &Bound<'py, PyAny>,
        radius: f64,
        height: f64,
        slide: bool,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, bool)> {
        let (a, p, m) = (agent(radius, height)?, point(position, "position")?, point(motion, "motion")?.coords);
        let (end, collided) = self.inner.move_agent(&a, &p, &m, slide);
        Ok((vec3_out(py, [end.x, end.y, end.z]), collided))
    }

    /// Batch ray casts: `(distances (R,) float32, max_dist where no hit; ids (R,) int64, -1 where no hit)`.
    /// Directions need not be unit. Runs without the GIL.
    fn raycast<'py>(
        &self,
        py: Python<'py>,
        origins: &Bound<'py, PyAny>,
        directions: &Bound<'py, PyAny>,
        max_dist: f64,
    ) -> PyResult<Checked<'py>> {
        let o = floats(origins, "origins", &[None, Some(3)], "R, 3")?;
        let d = floats(directions, "directions", &[None, Some(3)], "R, 3")?;
        if o.shape[0] != d.shape[0] {
            return Err(invalid(format!("origins {:?} and directions {:?} must have the same shape", o.shape, d.shape)));
        }
        let max_dist = finite("max_dist", max_dist)?;
        let (o, d) = (o.rows::<3>(), d.rows::<3>());
        let mut dist = vec![0f32; o.len()];
        let mut ids = vec![0i64; o.len()];
        py.detach(|| self.inner.raycast_batch(&o, &d, max_dist, &mut dist, &mut ids)).py()?;
        Ok((PyArray1::from_vec(py, dist), PyArray1::from_vec(py, ids)))
    }

    /// Agent cylinders at every waypoint of `trajectories` (K, W, 3) world base positions:
    /// `(clearance (K,) float32 = min distance to the scene, 0 when penetrating, inf for an empty world;
    /// first_hit (K,) int64 = index of the first colliding waypoint, -1 if none)`. Runs without the GIL.
    fn check_trajectories<'py>(
        &self,
        py: Python<'py>,
        trajectories: &Bound<'py, PyAny>,
        radius: f64,
        height: f64,
    ) -> PyResult<Checked<'py>> {
        let t = floats(trajectories, "trajectories", &[None, None, Some(3)], "K, W, 3")?;
        let (k, w) = (t.shape[0], t.shape[1]);
        let (a, waypoints) = (agent(radius, height)?, t.rows::<3>());
        let check = py.detach(|| self.inner.check_trajectories(&a, &waypoints, k, w)).py()?;
        Ok((PyArray1::from_vec(py, check.clearance), PyArray1::from_vec(py, check.first_hit)))
    }

    /// Top-down occupancy raster, uint8 (H, W), rows along z, cols along x: cell (i, j) (centre
    /// `(xmin + (j + 0.5) res, zmin + (i + 0.5) res)`) is 1 when an agent of radius `inflate` whose body spans
    /// y in [y_min, y_max] overlaps an object there.
    #[pyo3(signature = (bounds, resolution, y_min, y_max, inflate=0.0))]
    fn occupancy<'py>(
        &self,
        py: Python<'py>,
        bounds: &Bound<'py, PyAny>,
        resolution: f64,
        y_min: f64,
        y_max: f64,
        inflate: f64,
    ) -> PyResult<Bound<'py, PyAny>> {
        let [xmin, zmin, xmax, zmax] = floats(bounds, "bounds (xmin, zmin, xmax, zmax)", &[Some(4)], "4")?.fixed::<4>()?;
        let (res, lo, hi, inf) = (finite("resolution", resolution)?, finite("y_min", y_min)?, finite("y_max", y_max)?, finite("inflate", inflate)?);
        let rect = FloorRect { xmin, zmin, xmax, zmax };
        let raster = py.detach(|| self.inner.occupancy(rect, res, lo, hi, inf)).py()?;
        Ok(PyArray1::from_vec(py, raster.cells).reshape([raster.rows, raster.cols])?.into_any())
    }
}

/// Trajectories (K, W, 3) checked against a point cloud (P, 3) (e.g. back-projected depth, world frame, y up):
/// a point is an obstacle for a waypoint when its height is in [wy + floor_clearance, wy + height]; distance is
/// then the planar (x, z) distance from the waypoint minus `radius`. Returns `(clearance (K,) float32, 0 when a
/// point is inside the cylinder, inf when no point counts; first_hit (K,) int64, -1 if none)`. A uniform grid
/// hash is built once per call; runs without the GIL.
#[pyfunction]
#[pyo3(signature = (points, trajectories, radius, height=0.88, floor_clearance=0.05))]
fn check_trajectories_points<'py>(
    py: Python<'py>,
    points: &Bound<'py, PyAny>,
    trajectories: &Bound<'py, PyAny>,
    radius: f64,
    height: f64,
    floor_clearance: f64,
) -> PyResult<Checked<'py>> {
    let p = floats(points, "points", &[None, Some(3)], "P, 3")?.rows::<3>();
    let t = floats(trajectories, "trajectories", &[None, None, Some(3)], "K, W, 3")?;
    let (k, w) = (t.shape[0], t.shape[1]);
    let body = PointObstacles {
        radius: finite("radius", radius)?,
        height: finite("height", height)?,
        floor_clearance: finite("floor_clearance", floor_clearance)?,
    };
    let waypoints = t.rows::<3>();
    let check = py.detach(|| collision::check_trajectories_points(&p, &waypoints, k, w, body)).py()?;
    Ok((PyArray1::from_vec(py, check.clearance), PyArray1::from_vec(py, check.first_hit)))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyCollisionWorld>()?;
    m.add_function(wrap_pyfunction!(check_trajectories_points, m)?)?;
    Ok(())
}
