//! The rasterizer: camera-space transform, near-plane clipping, TinyRenderer's sample grid (pixel column j
//! samples x_ndc = (j - W/2) / (W/2), row i samples y_ndc = (H - 1 - i - H/2) / (H/2), edges inclusive),
//! perspective-correct interpolation, a strict z-test (the first part drawn wins a tie) and TinyRenderer's
//! shading: texel * tint truncated to a byte, times ambient + diffuse * max(0, n . light), truncated.

use crate::error::{CoreError, Result};
use crate::render::mesh::Mesh;
use crate::render::texture::Texture;
use crate::render::Look;

/// A pinhole camera as `CameraConfig`: horizontal field of view in degrees, square pixels.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    pub width: usize,
    pub height: usize,
    pub hfov: f32,
    pub near: f32,
    pub far: f32,
    pub max_depth: f32,
}

impl Camera {
    pub fn new(width: usize, height: usize, hfov: f32, near: f32, far: f32, max_depth: f32) -> Self {
        Self { width, height, hfov, near, far, max_depth }
    }

    pub fn check(&self) -> Result<()> {
        let ok = (1..=4096).contains(&self.width)
            && (1..=4096).contains(&self.height)
            && self.hfov.is_finite()
            && (1.0..=179.0).contains(&self.hfov)
            && self.near > 0.0
            && self.near < self.far
            && self.far.is_finite()
            && self.max_depth > 0.0;
        if ok {
            Ok(())
        } else {
            Err(CoreError::InvalidInput(format!("camera needs 1..4096 pixels, hfov in [1, 179] degrees and 0 < near < far, got {self:?}")))
        }
    }

    /// tan of the half field of view, horizontally and vertically.
    pub fn tangents(&self) -> (f32, f32) {
        let tx = ((self.hfov as f64).to_radians() / 2.0).tan();
        (tx as f32, (tx * self.height as f64 / self.width as f64) as f32)
    }
}

/// Camera position and orthonormal axes (forward, up, right) in the world frame.
#[derive(Clone, Copy, Debug)]
pub struct Pose {
    pub eye: [f32; 3],
    pub fwd: [f32; 3],
    pub up: [f32; 3],
    pub right: [f32; 3],
}

impl Pose {
    /// Looking along -z at yaw 0; `yaw` turns left about +y, `pitch` tilts up (radians), as render.py.
    pub fn new(eye: [f32; 3], yaw: f32, pitch: f32) -> Self {
        let (sy, cy) = (yaw as f64).sin_cos();
        let (sp, cp) = (pitch as f64).sin_cos();
        let fwd = [-sy * cp, sp, -cy * cp];
        let up = [sy * sp, cp, cy * sp];
        let right = [fwd[1] * up[2] - fwd[2] * up[1], fwd[2] * up[0] - fwd[0] * up[2], fwd[0] * up[1] - fwd[1] * up[0]];
        let f = |v: [f64; 3]| v.map(|x| x as f32);
        Self { eye, fwd: f(fwd), up: f(up), right: f(right) }
    }
}

/// TinyRenderer's light: a direction (normalised here), ambient and diffuse coefficients (no specular, no
/// shadows), and the background colour.
#[derive(Clone, Copy, Debug)]
pub struct Shading {
    pub light: [f32; 3],
    pub ambient: f32,
    pub diffuse: f32,
    pub background: [u8; 3],
}

impl Default for Shading {
    fn default() -> Self {
        Self::new([0.4, 1.0, 0.3], 0.62, 0.42)
    }
}

impl Shading {
    pub fn new(light: [f32; 3], ambient: f32, diffuse: f32) -> Self {
        let l = light.map(f64::from);
        let n = (l[0] * l[0] + l[1] * l[1] + l[2] * l[2]).sqrt().max(1e-12);
        Self { light: l.map(|v| (v / n) as f32), ambient, diffuse, background: [255, 255, 255] }
    }
}

/// Caller-owned output: rgb (H * W * 3), planar depth in metres (H * W) and instance ids (H * W), row-major.
pub struct Frame<'a> {
    pub rgb: &'a mut [u8],
    pub depth: &'a mut [f32],
    pub instance: &'a mut [i32],
}

impl Frame<'_> {
    pub fn check(&self, camera: &Camera) -> Result<()> {
        let n = camera.width * camera.height;
        if self.rgb.len() != 3 * n || self.depth.len() != n || self.instance.len() != n {
            return Err(CoreError::InvalidInput(format!(
                "frame buffers must hold {}x{} pixels (rgb {}, depth {}, instance {} values), got {}, {}, {}",
                camera.width, camera.height, 3 * n, n, n, self.rgb.len(), self.depth.len(), self.instance.len()
            )));
        }
        Ok(())
    }

    /// While drawing, `depth` holds 1 / depth (0 = nothing drawn), so rejected fragments cost no division.
    pub(crate) fn clear(&mut self, camera: &Camera) {
        let _ = camera;
        self.rgb.fill(255);
        self.depth.fill(0.0);
        self.instance.fill(-1);
    }

    /// Metric depth from the drawn 1 / depth, clipped at the sensor's range (background included), as
    /// render.py does.
    pub(crate) fn finish(&mut self, max_depth: f32) {
        for d in self.depth.iter_mut() {
            *d = if *d > 0.0 { (1.0 / *d).min(max_depth) } else { max_depth };
        }
    }
}

/// A vertex in camera space: x right, y up, z forward (metres), with its attributes.
#[derive(Clone, Copy, Debug, Default)]
struct CamVertex {
    p: [f32; 3],
    n: [f32; 3],
    uv: [f32; 2],
}

impl CamVertex {
    fn lerp(a: &Self, b: &Self, t: f32) -> Self {
        let l = |x: f32, y: f32| x + (y - x) * t;
        Self {
            p: [l(a.p[0], b.p[0]), l(a.p[1], b.p[1]), l(a.p[2], b.p[2])],
            n: [l(a.n[0], b.n[0]), l(a.n[1], b.n[1]), l(a.n[2], b.n[2])],
            uv: [l(a.uv[0], b.uv[0]), l(a.uv[1], b.uv[1])],
        }
    }
}

/// Reused buffers: one mesh's camera-space vertices and a clipped polygon.
#[derive(Default)]
pub struct Scratch {
    cam: Vec<CamVertex>,
    poly: Vec<CamVertex>,
    clipped: Vec<CamVertex>,
}

/// Everything a triangle's pixels need besides its vertices.
struct Target<'f, 'a> {
    frame: &'f mut Frame<'a>,
    width: usize,
    height: usize,
    sx: f32,
    sy: f32,
    inv_far: f32,
    look: Look,
    texture: Option<&'f Texture>,
    instance: i32,
    shading: Shading,
}

#[allow(clippy::too_many_arguments)]
pub fn draw_mesh(mesh: &Mesh, look: &Look, texture: Option<&Texture>, instance: i32, camera: &Camera, pose: &Pose, shading: &Shading, frame: &mut Frame<'_>, scratch: &mut Scratch) {
    let (tx, ty) = camera.tangents();
    let dot = |a: [f32; 3], b: [f32; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    scratch.cam.clear();
    for v in &mesh.vertices {
        let r = [v.pos[0] - pose.eye[0], v.pos[1] - pose.eye[1], v.pos[2] - pose.eye[2]];
        // x and y are kept divided by the half-field tangents, so x / z is already the NDC coordinate
        scratch.cam.push(CamVertex { p: [dot(r, pose.right) / tx, dot(r, pose.up) / ty, dot(r, pose.fwd)], n: v.normal, uv: v.uv });
    }
    let mut target = Target {
        frame,
        width: camera.width,
        height: camera.height,
        sx: camera.width as f32 / 2.0,
        sy: camera.height as f32 / 2.0,
        inv_far: 1.0 / camera.far,
        look: *look,
        texture,
        instance,
        shading: *shading,
    };
    let near = camera.near;
    for t in &mesh.triangles {
        let v = [scratch.cam[t[0] as usize], scratch.cam[t[1] as usize], scratch.cam[t[2] as usize]];
        let inside = v.iter().filter(|c| c.p[2] >= near).count();
        if inside == 0 {
            continue;
        }
        if inside == 3 {
            draw_triangle(&v, &mut target);
            continue;
        }
        // Sutherland-Hodgman against z = near; attributes are linear in camera space along an edge
        scratch.poly.clear();
        scratch.poly.extend_from_slice(&v);
        scratch.clipped.clear();
        for i in 0..scratch.poly.len() {
            let a = scratch.poly[i];
            let b = scratch.poly[(i + 1) % scratch.poly.len()];
            let (ia, ib) = (a.p[2] >= near, b.p[2] >= near);
            if ia {
                scratch.clipped.push(a);
            }
            if ia != ib {
                scratch.clipped.push(CamVertex::lerp(&a, &b, (near - a.p[2]) / (b.p[2] - a.p[2])));
            }
        }
        for k in 1..scratch.clipped.len().saturating_sub(1) {
            let tri = [scratch.clipped[0], scratch.clipped[k], scratch.clipped[k + 1]];
            draw_triangle(&tri, &mut target);
        }
    }
}

#[inline]
fn draw_triangle(v: &[CamVertex; 3], t: &mut Target<'_, '_>) {
    // screen positions; y counts sample rows from the bottom
    let mut x = [0f32; 3];
    let mut y = [0f32; 3];
    let mut iz = [0f32; 3];
    for k in 0..3 {
        iz[k] = 1.0 / v[k].p[2];
        x[k] = (v[k].p[0] * iz[k] + 1.0) * t.sx;
        y[k] = (v[k].p[1] * iz[k] + 1.0) * t.sy;
    }
    let area = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]);
    // Meshes are closed (or open only where no camera can look in) and wound counter-clockwise seen from
    // outside, so a triangle turned away is always behind a front face: skipping it changes no pixel.
    if !(area > 1e-2) {
        return; // back-facing, or degenerate on screen as TinyRenderer skips it
    }
    let min_x = x[0].min(x[1]).min(x[2]).ceil().max(0.0);
    let max_x = x[0].max(x[1]).max(x[2]).floor().min(t.width as f32 - 1.0);
    let min_y = y[0].min(y[1]).min(y[2]).ceil().max(0.0);
    let max_y = y[0].max(y[1]).max(y[2]).floor().min(t.height as f32 - 1.0);
    if min_x > max_x || min_y > max_y {
        return;
    }
    let inv = 1.0 / area;
    // barycentric weights of vertices 1 and 2 as affine functions of the sample position
    let (a1, b1, c1) = ((y[2] - y[0]) * inv, (x[0] - x[2]) * inv, (x[2] * y[0] - x[0] * y[2]) * inv);
    let (a2, b2, c2) = ((y[0] - y[1]) * inv, (x[1] - x[0]) * inv, (x[0] * y[1] - x[1] * y[0]) * inv);
    let l = t.shading.light;
    let tint = t.look.color;
    let edges = [(-a1 - a2, -b1 - b2, 1.0 - c1 - c2), (a1, b1, c1), (a2, b2, c2)];
    // a flat face (every box face) has one normal: its light term is the same at every pixel
    let flat = v[0].n == v[1].n && v[1].n == v[2].n;
    let flat_diffuse = {
        let n = v[0].n;
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if len > 0.0 { ((n[0] * l[0] + n[1] * l[1] + n[2] * l[2]) / len).max(0.0) } else { 0.0 }
    };
    for py in (min_y as usize)..=(max_y as usize) {
        let fy = py as f32;
        let row = t.height - 1 - py;
        let base = row * t.width;
        // the row's span where every weight is >= 0, widened by a pixel: the exact test below decides
        let (mut lo, mut hi) = (min_x, max_x);
        for &(a, b, c) in &edges {
            let off = b * fy + c;
            if a > 1e-12 {
                lo = lo.max((-off / a).floor() - 1.0);
            } else if a < -1e-12 {
                hi = hi.min((-off / a).ceil() + 1.0);
            } else if off < -1e-6 {
                hi = -1.0;
            }
        }
        if lo > hi {
            continue;
        }
        for px in (lo as usize)..=(hi as usize) {
            let fx = px as f32;
            let w1 = a1 * fx + b1 * fy + c1;
            let w2 = a2 * fx + b2 * fy + c2;
            let w0 = 1.0 - w1 - w2;
            if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                continue;
            }
            let (q0, q1, q2) = (w0 * iz[0], w1 * iz[1], w2 * iz[2]);
            let s = q0 + q1 + q2;
            let idx = base + px;
            // nearer means a larger 1 / depth; ties keep the part drawn first
            if s <= t.frame.depth[idx] || s < t.inv_far {
                continue;
            }
            t.frame.depth[idx] = s;
            let z = 1.0 / s;
            t.frame.instance[idx] = t.instance;
            let (b0, b1, b2) = (q0 * z, q1 * z, q2 * z);
            let diffuse = if flat {
                flat_diffuse
            } else {
                let mut n = [0f32; 3];
                for k in 0..3 {
                    n[k] = b0 * v[0].n[k] + b1 * v[1].n[k] + b2 * v[2].n[k];
                }
                let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                if len > 0.0 { ((n[0] * l[0] + n[1] * l[1] + n[2] * l[2]) / len).max(0.0) } else { 0.0 }
            };
            let texel = match t.texture {
                Some(tex) => {
                    let u = b0 * v[0].uv[0] + b1 * v[1].uv[0] + b2 * v[2].uv[0];
                    let w = b0 * v[0].uv[1] + b1 * v[1].uv[1] + b2 * v[2].uv[1];
                    tex.sample(u, w)
                }
                None => [255, 255, 255],
            };
            let k = t.shading.diffuse * diffuse;
            let out = &mut t.frame.rgb[3 * idx..3 * idx + 3];
            for c in 0..3 {
                let base_c = (texel[c] as f32 * tint[c]) as u8 as f32;
                out[c] = ((t.shading.ambient * base_c + k * base_c) as i32).min(255) as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::mesh::{box_mesh, cylinder_mesh};
    use crate::render::{Part, RenderScene};

    const W: usize = 32;

    fn render(scene: &RenderScene, pose: &Pose) -> (Vec<u8>, Vec<f32>, Vec<i32>) {
        let cam = Camera::new(W, W, 90.0, 0.05, 40.0, 10.0);
        let (mut rgb, mut depth, mut inst) = (vec![0u8; W * W * 3], vec![0f32; W * W], vec![0i32; W * W]);
        let mut frame = Frame { rgb: &mut rgb, depth: &mut depth, instance: &mut inst };
        scene.render(&cam, pose, &Shading::default(), None, true, &mut frame).unwrap();
        (rgb, depth, inst)
    }

    fn part(mesh: Mesh, color: [f32; 3], texture: Option<usize>, instance: i32) -> Part {
        Part { mesh, look: Look { color, texture }, instance, room: -1 }
    }

    #[test]
    fn a_face_on_quad_has_its_planar_depth_everywhere() {
        let mut s = RenderScene::new();
        s.add_part(part(box_mesh([0.0, 0.0, -3.0], [5.0, 5.0, 1.0], 0.0, 1.0, 0).unwrap(), [1.0; 3], None, 7)).unwrap();
        let (rgb, depth, inst) = render(&s, &Pose::new([0.0; 3], 0.0, 0.0));
        assert!(depth.iter().all(|&d| (d - 2.0).abs() < 1e-5), "{:?}", &depth[..4]);
        assert!(inst.iter().all(|&i| i == 7));
        // white, +z normal: 255 * (0.62 + 0.42 * 0.3 / |(0.4, 1, 0.3)|) = 186.8
        assert_eq!(&rgb[..3], &[186, 186, 186]);
    }

    #[test]
    fn the_nearer_part_wins_whatever_the_drawing_order() {
        for order in [[0, 1], [1, 0]] {
            let mut s = RenderScene::new();
            let boxes = [([0.0, 0.0, -3.0], 1), ([0.0, 0.0, -6.0], 2)];
            for k in order {
                let (c, id) = boxes[k];
                s.add_part(part(box_mesh(c, [0.5, 0.5, 0.5], 0.0, 1.0, 0).unwrap(), [0.5; 3], None, id)).unwrap();
            }
            let (_, depth, inst) = render(&s, &Pose::new([0.0; 3], 0.0, 0.0));
            let centre = (W / 2) * W + W / 2;
            assert_eq!(inst[centre], 1);
            assert!((depth[centre] - 2.5).abs() < 1e-5);
            assert_eq!(inst[0], -1);
            assert_eq!(depth[0], 10.0);
        }
    }

    #[test]
    fn texture_coordinates_are_perspective_correct_metres_over_tile() {
        // a floor seen at a slant; its top face runs v along world x (render.py's face axes), and the 1x2
        // texture is white on its top row (v >= 0.5), so the colour flips at every half metre of x, however
        // far the floor is
        let mut s = RenderScene::new();
        let tex = s.add_texture(Texture::new(1, 2, vec![255, 255, 255, 0, 0, 0]).unwrap());
        s.add_part(part(box_mesh([0.0, -0.5, -5.0], [5.0, 0.5, 5.0], 0.0, 1.0, 0).unwrap(), [1.0; 3], Some(tex), 0)).unwrap();
        let pose = Pose::new([0.3, 1.0, 0.0], 0.0, -0.6);
        let (rgb, depth, inst) = render(&s, &pose);
        let (tx, ty) = Camera::new(W, W, 90.0, 0.05, 40.0, 10.0).tangents();
        let mut checked = 0;
        for i in 0..W {
            for j in 0..W {
                let idx = i * W + j;
                if inst[idx] != 0 {
                    continue;
                }
                // back-project the sample to the floor (y = 0) and predict the texel from its world x
                let xn = (j as f32 - W as f32 / 2.0) / (W as f32 / 2.0) * tx;
                let yn = ((W - 1 - i) as f32 - W as f32 / 2.0) / (W as f32 / 2.0) * ty;
                let d = [0, 1, 2].map(|k| pose.fwd[k] + xn * pose.right[k] + yn * pose.up[k]);
                let t = -pose.eye[1] / d[1];
                let wx = pose.eye[0] + t * d[0];
                assert!((t - depth[idx]).abs() < 1e-3 * t.max(1.0), "depth {} vs {t}", depth[idx]);
                let u = (wx + 5.0).rem_euclid(1.0);
                if (u - 0.5).abs() < 0.02 || u < 0.02 || u > 0.98 {
                    continue; // too close to a texel edge for float rounding
                }
                let white = rgb[3 * idx] > 100;
                assert_eq!(white, u >= 0.5, "pixel ({i}, {j}) u {u}");
                checked += 1;
            }
        }
        assert!(checked > 200, "{checked}");
    }

    #[test]
    fn a_cylinder_is_drawn_where_it_stands() {
        let mut s = RenderScene::new();
        s.add_part(part(cylinder_mesh([0.0, 0.0, -3.0], 0.5, 1.0).unwrap(), [1.0, 0.0, 0.0], None, 3)).unwrap();
        let (rgb, depth, inst) = render(&s, &Pose::new([0.0; 3], 0.0, 0.0));
        let centre = (W / 2) * W + W / 2;
        assert_eq!(inst[centre], 3);
        assert!((depth[centre] - 2.5).abs() < 0.01, "{}", depth[centre]);
        assert_eq!((rgb[3 * centre + 1], rgb[3 * centre + 2]), (0, 0));
    }

    #[test]
    fn parts_behind_the_near_plane_are_clipped_not_dropped() {
        // a floor under the camera reaching behind it still covers the lower half of the image
        let mut s = RenderScene::new();
        s.add_part(part(box_mesh([0.0, -0.5, 0.0], [5.0, 0.5, 5.0], 0.0, 1.0, 0).unwrap(), [1.0; 3], None, 4)).unwrap();
        let (_, _, inst) = render(&s, &Pose::new([0.0, 1.0, 0.0], 0.0, 0.0));
        assert_eq!(inst[(W - 1) * W], 4);
        assert_eq!(inst[0], -1);
    }

    #[test]
    fn bad_buffers_are_an_error() {
        let s = RenderScene::new();
        let cam = Camera::new(W, W, 90.0, 0.05, 40.0, 10.0);
        let (mut rgb, mut depth, mut inst) = (vec![0u8; 5], vec![0f32; W * W], vec![0i32; W * W]);
        let mut frame = Frame { rgb: &mut rgb, depth: &mut depth, instance: &mut inst };
        assert!(s.render(&cam, &Pose::new([0.0; 3], 0.0, 0.0), &Shading::default(), None, true, &mut frame).is_err());
    }
}
