//! A CPU z-buffer rasterizer for the built-in world's scenes (boxes and vertical cylinders with procedural
//! textures), made to reproduce pybullet's TinyRenderer images: the same meshes ([`mesh`]), the same
//! nearest-texel lookup ([`texture`]), the same sample positions, ambient + diffuse shading and perspective-
//! correct interpolation ([`raster`]), and conservative per-part culling ([`cull`]). One call fills RGB,
//! metric (planar) depth and instance ids of a caller-owned frame. Uses nothing but `error`.

pub mod cull;
pub mod mesh;
pub mod raster;
pub mod texture;

use crate::error::{CoreError, Result};

pub use mesh::{Mesh, Vertex};
pub use raster::{Camera, Frame, Pose, Shading};
pub use texture::Texture;

/// Surface look of a part: an RGB tint in [0, 1] multiplied with an optional texture.
#[derive(Clone, Copy, Debug)]
pub struct Look {
    pub color: [f32; 3],
    pub texture: Option<usize>,
}

/// One drawable part: its world-space mesh, look, instance id (-1 = structure) and room (-1 = any room).
#[derive(Clone, Debug)]
pub struct Part {
    pub mesh: Mesh,
    pub look: Look,
    pub instance: i32,
    pub room: i32,
}

/// Parts and textures of a scene; parts are drawn in insertion order (ties in depth keep the first).
#[derive(Default)]
pub struct RenderScene {
    textures: Vec<Texture>,
    parts: Vec<Option<Part>>,
    live: usize,
}

impl RenderScene {
    pub fn new() -> Self {
        Self::default()
    }

    /// Stores a texture and returns its id.
    pub fn add_texture(&mut self, texture: Texture) -> usize {
        self.textures.push(texture);
        self.textures.len() - 1
    }

    pub fn texture_count(&self) -> usize {
        self.textures.len()
    }

    /// Adds a part and returns its handle (handles are never reused).
    pub fn add_part(&mut self, part: Part) -> Result<usize> {
        if let Some(t) = part.look.texture {
            if t >= self.textures.len() {
                return Err(CoreError::InvalidInput(format!("texture id {t} is unknown ({} textures)", self.textures.len())));
            }
        }
        if !part.look.color.iter().all(|c| c.is_finite() && (0.0..=1.0).contains(c)) {
            return Err(CoreError::InvalidInput(format!("colour must be 3 values in [0, 1], got {:?}", part.look.color)));
        }
        self.parts.push(Some(part));
        self.live += 1;
        Ok(self.parts.len() - 1)
    }

    pub fn remove(&mut self, handle: usize) -> Result<()> {
        match self.parts.get_mut(handle) {
            Some(slot @ Some(_)) => {
                *slot = None;
                self.live -= 1;
                Ok(())
            }
            _ => Err(CoreError::InvalidInput(format!("render part {handle} does not exist or was removed"))),
        }
    }

    pub fn len(&self) -> usize {
        self.live
    }

    pub fn is_empty(&self) -> bool {
        self.live == 0
    }

    /// Renders one view into `frame` (depth in metres, clipped at the camera's `max_depth`). `visible_rooms[r]` false hides parts of room `r` (portal culling done by
    /// the caller); `cull` off draws every part (the images are the same, only slower).
    pub fn render(&self, camera: &Camera, pose: &Pose, shading: &Shading, visible_rooms: Option<&[bool]>, cull: bool, frame: &mut Frame<'_>) -> Result<()> {
        camera.check()?;
        frame.check(camera)?;
        frame.clear(camera);
        let frustum = cull::Frustum::new(camera, pose);
        let mut scratch = raster::Scratch::default();
        for part in self.parts.iter().flatten() {
            if cull {
                let hidden_room = visible_rooms.is_some_and(|v| part.room >= 0 && !v.get(part.room as usize).copied().unwrap_or(false));
                if hidden_room || !frustum.may_see(&part.mesh.lo, &part.mesh.hi) {
                    continue;
                }
            }
            let tex = part.look.texture.map(|t| &self.textures[t]);
            raster::draw_mesh(&part.mesh, &part.look, tex, part.instance, camera, pose, shading, frame, &mut scratch);
        }
        frame.finish(camera.max_depth);
        Ok(())
    }
}
