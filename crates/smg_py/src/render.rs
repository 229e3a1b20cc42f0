//! `mgnav._core.Rasterizer`: the world's z-buffer renderer over `smg_core::render`. Parts are added once
//! (boxes, cylinders, textures); `render` fills caller-owned numpy buffers (rgb uint8 (H, W, 3), depth float32
//! (H, W) or (H, W, 1), instance int32 (H, W)) with the GIL released, allocating nothing per frame.

use numpy::{PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;
use smg_core::render::{mesh, Camera, Frame, Look, Part, Pose, RenderScene, Shading, Texture};

use crate::collision::input::{finite, floats};
use crate::errors::{invalid, ToPyResult};

fn vec3(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<[f32; 3]> {
    floats(obj, name, &[Some(3)], "3")?.fixed::<3>()
}

const FACES: [&str; 6] = ["+x", "-x", "+y", "-y", "+z", "-z"];

/// A box part's hidden faces ("+x", "-y", ...) as the core's bit mask.
fn hidden_mask(hidden: Vec<String>) -> PyResult<u8> {
    let mut mask = 0u8;
    for f in hidden {
        match FACES.iter().position(|&n| n == f) {
            Some(i) => mask |= 1 << i,
            None => return Err(invalid(format!("hidden face {f:?} is not one of {FACES:?}"))),
        }
    }
    Ok(mask)
}

/// Boxes and vertical cylinders with tints, textures, instance ids and rooms, drawn as pybullet's
/// TinyRenderer draws them (light direction, ambient and diffuse coefficients as given).
#[pyclass(name = "Rasterizer", module = "mgnav._core")]
pub struct PyRasterizer {
    inner: RenderScene,
    shading: Shading,
}

impl PyRasterizer {
    fn look(&self, color: &Bound<'_, PyAny>, texture: i64) -> PyResult<Look> {
        let color = vec3(color, "color")?;
        let texture = match texture {
            -1 => None,
            t if t >= 0 && (t as usize) < self.inner.texture_count() => Some(t as usize),
            t => return Err(invalid(format!("texture must be -1 (none) or a texture id in [0, {}), got {t}", self.inner.texture_count()))),
        };
        Ok(Look { color, texture })
    }

    fn add(&mut self, mesh: mesh::Mesh, look: Look, instance: i64, room: i64) -> PyResult<usize> {
        let id = |v: i64, name: &str| {
            i32::try_from(v).ok().filter(|&v| v >= -1).ok_or_else(|| invalid(format!("{name} must be -1 or a non-negative 32-bit id, got {v}")))
        };
        let part = Part { mesh, look, instance: id(instance, "instance")?, room: id(room, "room")? };
        self.inner.add_part(part).py()
    }
}

#[pymethods]
impl PyRasterizer {
    #[new]
    #[pyo3(signature = (light=(0.4, 1.0, 0.3), ambient=0.62, diffuse=0.42))]
    fn new(light: (f64, f64, f64), ambient: f64, diffuse: f64) -> PyResult<Self> {
        let l = [finite("light", light.0)?, finite("light", light.1)?, finite("light", light.2)?];
        if l.iter().all(|&v| v == 0.0) {
            return Err(invalid("light direction must not be zero"));
        }
        Ok(Self { inner: RenderScene::new(), shading: Shading::new(l, finite("ambient", ambient)?, finite("diffuse", diffuse)?) })
    }

    /// Stores an RGB image (H, W, 3) uint8, rows top to bottom; returns its texture id.
    fn add_texture(&mut self, image: &Bound<'_, PyAny>) -> PyResult<usize> {
        let a = image.cast::<PyArrayDyn<u8>>().map_err(|_| invalid("texture image must be a uint8 numpy array (H, W, 3)"))?;
        let r = a.try_readonly().map_err(|e| invalid(format!("texture image: {e}")))?;
        let shape = r.shape().to_vec();
        if shape.len() != 3 || shape[2] != 3 {
            return Err(invalid(format!("texture image must have shape (H, W, 3), got {shape:?}")));
        }
        let data: Vec<u8> = r.as_array().iter().copied().collect();
        Ok(self.inner.add_texture(Texture::new(shape[1], shape[0], data).py()?))
    }

    /// Adds a box (half extents along its own axes, turned by `yaw` about +y); texture coordinates are metres
    /// / `tile`; `hidden` names faces to leave out. `texture` -1 = none, `instance` / `room` -1 = none.
    #[pyo3(signature = (center, half_extents, yaw, color, texture=-1, tile=1.0, hidden=Vec::new(), instance=-1, room=-1))]
    #[allow(clippy::too_many_arguments)]
    fn add_box(&mut self, center: &Bound<'_, PyAny>, half_extents: &Bound<'_, PyAny>, yaw: f64, color: &Bound<'_, PyAny>, texture: i64, tile: f64, hidden: Vec<String>, instance: i64, room: i64) -> PyResult<usize> {
        let m = mesh::box_mesh(vec3(center, "center")?, vec3(half_extents, "half_extents")?, finite("yaw", yaw)?, finite("tile", tile)?, hidden_mask(hidden)?).py()?;
        let look = self.look(color, texture)?;
        self.add(m, look, instance, room)
    }

    /// Adds a vertical cylinder as pybullet's visual cylinder (its 42-direction shape hull).
    #[pyo3(signature = (center, radius, half_height, color, texture=-1, instance=-1, room=-1))]
    #[allow(clippy::too_many_arguments)]
    fn add_cylinder(&mut self, center: &Bound<'_, PyAny>, radius: f64, half_height: f64, color: &Bound<'_, PyAny>, texture: i64, instance: i64, room: i64) -> PyResult<usize> {
        let m = mesh::cylinder_mesh(vec3(center, "center")?, finite("radius", radius)?, finite("half_height", half_height)?).py()?;
        let look = self.look(color, texture)?;
        self.add(m, look, instance, room)
    }

    /// Removes a part by the handle its add_* returned.
    fn remove(&mut self, handle: usize) -> PyResult<()> {
        self.inner.remove(handle).py()
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Renders from `eye` (3,) with heading `yaw` and `pitch` (radians) through a camera of `width` x `height`
    /// pixels and `hfov` degrees into `rgb` (H, W, 3) uint8, `depth` (H, W[, 1]) float32 (planar metres,
    /// clipped at `max_depth`) and `instance` (H, W) int32 (-1 = none). `visible_rooms` (room ids) hides the
    /// parts of other rooms; `cull` False draws every part.
    #[pyo3(signature = (eye, yaw, pitch, width, height, hfov, near, far, max_depth, rgb, depth, instance, visible_rooms=None, cull=true))]
    #[allow(clippy::too_many_arguments)]
    fn render(
        &self,
        py: Python<'_>,
        eye: &Bound<'_, PyAny>,
        yaw: f64,
        pitch: f64,
        width: usize,
        height: usize,
        hfov: f64,
        near: f64,
        far: f64,
        max_depth: f64,
        rgb: &Bound<'_, PyArrayDyn<u8>>,
        depth: &Bound<'_, PyArrayDyn<f32>>,
        instance: &Bound<'_, PyArrayDyn<i32>>,
        visible_rooms: Option<Vec<i64>>,
        cull: bool,
    ) -> PyResult<()> {
        let camera = Camera::new(width, height, finite("hfov", hfov)? , finite("near", near)?, finite("far", far)?, finite("max_depth", max_depth)?);
        camera.check().py()?;
        let pose = Pose::new(vec3(eye, "eye")?, finite("yaw", yaw)?, finite("pitch", pitch)?);
        let shape_ok = |s: &[usize], want: &[usize]| s == want;
        if !shape_ok(rgb.shape(), &[height, width, 3]) {
            return Err(invalid(format!("rgb must have shape ({height}, {width}, 3), got {:?}", rgb.shape())));
        }
        if !(shape_ok(depth.shape(), &[height, width]) || shape_ok(depth.shape(), &[height, width, 1])) {
            return Err(invalid(format!("depth must have shape ({height}, {width}) or ({height}, {width}, 1), got {:?}", depth.shape())));
        }
        if !shape_ok(instance.shape(), &[height, width]) {
            return Err(invalid(format!("instance must have shape ({height}, {width}), got {:?}", instance.shape())));
        }
        let mask = visible_rooms.map(|rooms| {
            let n = rooms.iter().copied().filter(|&r| r >= 0).max().map_or(0, |m| m as usize + 1);
            let mut m = vec![false; n];
            for r in rooms.into_iter().filter(|&r| r >= 0) {
                m[r as usize] = true;
            }
            m
        });
        let mut rgb = rgb.try_readwrite().map_err(|e| invalid(format!("rgb: {e}")))?;
        let mut depth = depth.try_readwrite().map_err(|e| invalid(format!("depth: {e}")))?;
        let mut instance = instance.try_readwrite().map_err(|e| invalid(format!("instance: {e}")))?;
        let contiguous = || invalid("rgb, depth and instance must be C-contiguous arrays");
        let rgb = rgb.as_slice_mut().map_err(|_| contiguous())?;
        let depth = depth.as_slice_mut().map_err(|_| contiguous())?;
        let instance = instance.as_slice_mut().map_err(|_| contiguous())?;
        let (scene, shading) = (&self.inner, self.shading);
        py.detach(|| {
            let mut frame = Frame { rgb, depth, instance };
            scene.render(&camera, &pose, &shading, mask.as_deref(), cull, &mut frame)
        })
        .py()
    }

    fn __repr__(&self) -> String {
        format!("Rasterizer({} parts)", self.inner.len())
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyRasterizer>()
}
