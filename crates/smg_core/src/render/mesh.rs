//! World-space triangle meshes of the scene's two primitives, built exactly as pybullet builds them for
//! TinyRenderer:
//! - a box is the project's own mesh (render.py `_box_mesh`): four vertices per face, face normals, texture
//!   coordinates in metres / tile, faces listed in `hidden` left out;
//! - a cylinder is pybullet's visual cylinder: 32 points on each rim, reduced by Bullet's shape hull to the
//!   support points in 42 directions (a once-subdivided icosahedron) pushed out by a 1 mm margin, then
//!   their convex hull; vertex normals are the normalised local positions and texture coordinates come from
//!   those normals (a spherical mapping), all in the cylinder's local frame whose z axis is the world's -y.

use nalgebra::Point3;

use crate::error::{CoreError, Result};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Vertex {
    pub pos: [f32; 3],
    pub normal: [f32; 3],
    pub uv: [f32; 2],
}

#[derive(Clone, Debug)]
pub struct Mesh {
    pub vertices: Vec<Vertex>,
    pub triangles: Vec<[u32; 3]>,
    /// World-space bounding box, for culling.
    pub lo: [f32; 3],
    pub hi: [f32; 3],
}

impl Mesh {
    fn new(vertices: Vec<Vertex>, triangles: Vec<[u32; 3]>) -> Self {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for v in &vertices {
            for k in 0..3 {
                lo[k] = lo[k].min(v.pos[k]);
                hi[k] = hi[k].max(v.pos[k]);
            }
        }
        Self { vertices, triangles, lo, hi }
    }
}

fn check(name: &str, values: &[f32], positive: bool) -> Result<()> {
    if values.iter().all(|v| v.is_finite() && (!positive || *v > 0.0)) {
        Ok(())
    } else {
        let what = if positive { "finite and > 0" } else { "finite" };
        Err(CoreError::InvalidInput(format!("{name} must be {what}, got {values:?}")))
    }
}

/// Bit of face `+x, -x, +y, -y, +z, -z` in a box's `hidden` mask.
pub fn face_bit(axis: usize, negative: bool) -> u8 {
    1 << (2 * axis + negative as usize)
}

/// A box centred at `center` with half extents `half`, turned by `yaw` about +y; texture coordinates are
/// metres / `tile`; faces whose bit (`face_bit`) is set in `hidden` are left out.
pub fn box_mesh(center: [f32; 3], half: [f32; 3], yaw: f32, tile: f32, hidden: u8) -> Result<Mesh> {
    check("box center", &center, false)?;
    check("box half extents", &half, true)?;
    check("box yaw", &[yaw], false)?;
    check("texture tile", &[tile], true)?;
    let (s, c) = (yaw as f64).sin_cos();
    let to_world = |p: [f64; 3]| [p[0] * c + p[2] * s, p[1], -p[0] * s + p[2] * c];
    let h = half.map(f64::from);
    let tile = f64::from(tile);
    let mut vertices = Vec::with_capacity(24);
    let mut triangles = Vec::with_capacity(12);
    for k in 0..3 {
        for negative in [false, true] {
            if hidden & face_bit(k, negative) != 0 {
                continue;
            }
            let sign = if negative { -1.0 } else { 1.0 };
            let (mut a, mut b) = ((k + 1) % 3, (k + 2) % 3);
            if negative {
                std::mem::swap(&mut a, &mut b);
            }
            let mut n = [0.0; 3];
            n[k] = sign;
            let normal = to_world(n).map(|v| v as f32);
            let base = vertices.len() as u32;
            for (sa, sb) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let mut p = [0.0; 3];
                p[k] = sign * h[k];
                p[a] = sa * h[a];
                p[b] = sb * h[b];
                let w = to_world(p);
                vertices.push(Vertex {
                    pos: [(w[0] + center[0] as f64) as f32, (w[1] + center[1] as f64) as f32, (w[2] + center[2] as f64) as f32],
                    normal,
                    uv: [((sa * h[a] + h[a]) / tile) as f32, ((sb * h[b] + h[b]) / tile) as f32],
                });
            }
            triangles.push([base, base + 1, base + 2]);
            triangles.push([base, base + 2, base + 3]);
        }
    }
    Ok(Mesh::new(vertices, triangles))
}

const RIM_POINTS: usize = 32;
const HULL_MARGIN: f64 = 0.001;

/// The 42 unit directions Bullet's shape hull samples: an icosahedron with poles on z (upper ring at
/// azimuths 0, 72, ..., lower ring at 36, 108, ...) and the midpoints of its 30 edges.
fn hull_directions() -> Vec<[f64; 3]> {
    let z = 1.0 / 5f64.sqrt();
    let r = 2.0 * z;
    let ring = |az0: f64, zz: f64| -> Vec<[f64; 3]> {
        (0..5).map(|i| {
            let a = (az0 + 72.0 * i as f64).to_radians();
            [r * a.cos(), r * a.sin(), zz]
        }).collect()
    };
    let (top, bottom) = ([0.0, 0.0, 1.0], [0.0, 0.0, -1.0]);
    let upper = ring(0.0, z);
    let lower = ring(36.0, -z);
    let mut out = vec![top, bottom];
    out.extend(&upper);
    out.extend(&lower);
    let mid = |p: [f64; 3], q: [f64; 3]| {
        let m = [p[0] + q[0], p[1] + q[1], p[2] + q[2]];
        let l = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
        [m[0] / l, m[1] / l, m[2] / l]
    };
    for i in 0..5 {
        let j = (i + 1) % 5;
        out.push(mid(top, upper[i]));
        out.push(mid(bottom, lower[i]));
        out.push(mid(upper[i], upper[j]));
        out.push(mid(lower[i], lower[j]));
        out.push(mid(upper[i], lower[i])); // lower[i] sits at +36 degrees from upper[i]
        out.push(mid(upper[j], lower[i]));
    }
    out
}

/// The hull vertices of pybullet's visual cylinder in its local frame (axis z).
fn cylinder_hull_points(radius: f64, half_height: f64) -> Vec<[f64; 3]> {
    let mut rim = Vec::with_capacity(2 * RIM_POINTS);
    for i in 0..RIM_POINTS {
        let t = std::f64::consts::TAU * (i as f32 / RIM_POINTS as f32) as f64;
        rim.push([radius * t.sin(), radius * t.cos(), half_height]);
        rim.push([radius * t.sin(), radius * t.cos(), -half_height]);
    }
    let mut out: Vec<[f64; 3]> = Vec::new();
    for d in hull_directions() {
        let mut best = 0;
        let mut best_dot = f64::NEG_INFINITY;
        for (i, p) in rim.iter().enumerate() {
            let dot = p[0] * d[0] + p[1] * d[1] + p[2] * d[2];
            if dot > best_dot {
                best_dot = dot;
                best = i;
            }
        }
        let p = rim[best];
        let q = [p[0] + HULL_MARGIN * d[0], p[1] + HULL_MARGIN * d[1], p[2] + HULL_MARGIN * d[2]];
        if !out.iter().any(|o| (0..3).all(|k| (o[k] - q[k]).abs() < 1e-9)) {
            out.push(q);
        }
    }
    out
}

/// pybullet's visual cylinder of `radius` and `half_height`, standing on the world's y axis at `center`.
pub fn cylinder_mesh(center: [f32; 3], radius: f32, half_height: f32) -> Result<Mesh> {
    check("cylinder center", &center, false)?;
    check("cylinder radius and half height", &[radius, half_height], true)?;
    let local = cylinder_hull_points(radius as f64, half_height as f64);
    let pts: Vec<Point3<f32>> = local.iter().map(|p| Point3::new(p[0] as f32, p[1] as f32, p[2] as f32)).collect();
    let (hull, mut triangles) = parry3d::transformation::convex_hull(&pts);
    // wind every face counter-clockwise seen from outside (the rasterizer skips faces turned away)
    for t in triangles.iter_mut() {
        let [a, b, c] = t.map(|i| hull[i as usize].coords);
        if (b - a).cross(&(c - a)).dot(&(a + b + c)) < 0.0 {
            t.swap(1, 2);
        }
    }
    // local (x, y, z) -> world (x, -z, y): the body's +90 degree turn about x that stands pybullet's z-axis
    // cylinder upright
    let to_world = |p: [f32; 3]| [p[0], -p[2], p[1]];
    let vertices = hull
        .iter()
        .map(|p| {
            let l = (p.x * p.x + p.y * p.y + p.z * p.z).sqrt().max(1e-12);
            let n = [p.x / l, p.y / l, p.z / l];
            let u = n[0].atan2(n[2]) / std::f32::consts::TAU + 0.5;
            let v = n[1] * 0.5 + 0.5;
            let w = to_world([p.x, p.y, p.z]);
            Vertex { pos: [w[0] + center[0], w[1] + center[1], w[2] + center[2]], normal: to_world(n), uv: [u, v] }
        })
        .collect();
    Ok(Mesh::new(vertices, triangles))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_has_six_faces_unless_hidden() {
        let m = box_mesh([0.0; 3], [1.0, 2.0, 3.0], 0.0, 1.0, 0).unwrap();
        assert_eq!((m.vertices.len(), m.triangles.len()), (24, 12));
        let m = box_mesh([0.0; 3], [1.0, 2.0, 3.0], 0.0, 1.0, face_bit(1, true) | face_bit(0, false)).unwrap();
        assert_eq!(m.triangles.len(), 8);
        assert!(box_mesh([0.0; 3], [0.0, 1.0, 1.0], 0.0, 1.0, 0).is_err());
    }

    #[test]
    fn box_yaw_turns_about_y_like_the_collision_world() {
        let m = box_mesh([1.0, 0.0, 0.0], [1.0, 0.5, 0.25], std::f32::consts::FRAC_PI_2, 1.0, 0).unwrap();
        // the +x face (normal local +x) points to world -z after a quarter turn
        let n = m.vertices[0].normal;
        assert!((n[2] + 1.0).abs() < 1e-6 && n[0].abs() < 1e-6);
        assert!((m.hi[2] - 1.0).abs() < 1e-5 && (m.hi[0] - 1.25).abs() < 1e-5);
    }

    #[test]
    fn the_hull_samples_42_directions_and_keeps_the_cylinder_bounds() {
        assert_eq!(hull_directions().len(), 42);
        let m = cylinder_mesh([0.0, 0.5, 0.0], 0.3, 0.5).unwrap();
        assert!(m.vertices.len() > 12 && m.vertices.len() <= 42);
        assert!((m.hi[1] - 1.001).abs() < 1e-4 && (m.lo[1] + 0.001).abs() < 1e-4);
        assert!(m.hi[0] <= 0.302 && m.lo[2] >= -0.302);
    }
}
