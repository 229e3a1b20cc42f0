//! Conservative frustum culling: a part is skipped only when all eight corners of its world bounding box lie
//! outside one plane of the view frustum (widened a little, so rounding never drops a pixel).

use crate::render::raster::{Camera, Pose};

pub struct Frustum {
    eye: [f32; 3],
    fwd: [f32; 3],
    up: [f32; 3],
    right: [f32; 3],
    tx: f32,
    ty: f32,
    near: f32,
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl Frustum {
    pub fn new(camera: &Camera, pose: &Pose) -> Self {
        let (tx, ty) = camera.tangents();
        Self { eye: pose.eye, fwd: pose.fwd, up: pose.up, right: pose.right, tx: tx * 1.02, ty: ty * 1.02, near: camera.near * 0.5 }
    }

    /// False only when the box `lo..hi` cannot cover a pixel.
    pub fn may_see(&self, lo: &[f32; 3], hi: &[f32; 3]) -> bool {
        let mut out = [true; 5];
        for i in 0..8 {
            let c = [if i & 1 == 0 { lo[0] } else { hi[0] }, if i & 2 == 0 { lo[1] } else { hi[1] }, if i & 4 == 0 { lo[2] } else { hi[2] }];
            let r = [c[0] - self.eye[0], c[1] - self.eye[1], c[2] - self.eye[2]];
            let (z, x, y) = (dot(r, self.fwd), dot(r, self.right), dot(r, self.up));
            out[0] &= z < self.near;
            out[1] &= x > self.tx * z;
            out[2] &= x < -self.tx * z;
            out[3] &= y > self.ty * z;
            out[4] &= y < -self.ty * z;
        }
        !out.iter().any(|&o| o)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boxes_behind_or_beside_the_camera_are_culled() {
        let cam = Camera::new(64, 64, 90.0, 0.05, 40.0, 10.0);
        let f = Frustum::new(&cam, &Pose::new([0.0; 3], 0.0, 0.0));
        assert!(f.may_see(&[-0.5, -0.5, -3.0], &[0.5, 0.5, -2.0]));
        assert!(!f.may_see(&[-0.5, -0.5, 2.0], &[0.5, 0.5, 3.0]));
        assert!(!f.may_see(&[5.0, -0.5, -3.0], &[6.0, 0.5, -2.0]));
        // straddling the side plane stays
        assert!(f.may_see(&[2.5, -0.5, -3.0], &[3.5, 0.5, -2.0]));
    }
}
