//! Textures as TinyRenderer reads them: nearest texel, coordinates wrapped to their fractional part, v = 0 at
//! the image's bottom row.

use crate::error::{CoreError, Result};

#[derive(Clone, Debug)]
pub struct Texture {
    width: usize,
    height: usize,
    rgb: Vec<u8>,
}

impl Texture {
    /// An RGB image, rows top to bottom, `width * height * 3` bytes.
    pub fn new(width: usize, height: usize, rgb: Vec<u8>) -> Result<Self> {
        if width == 0 || height == 0 || width > 8192 || height > 8192 || rgb.len() != width * height * 3 {
            return Err(CoreError::InvalidInput(format!(
                "texture must be (H, W, 3) uint8 with 1 <= H, W <= 8192, got {width}x{height} with {} bytes",
                rgb.len()
            )));
        }
        Ok(Self { width, height, rgb })
    }

    /// The texel at (u, v); both wrap.
    #[inline]
    pub fn sample(&self, u: f32, v: f32) -> [u8; 3] {
        let wrap = |t: f32| {
            let f = t - t.trunc();
            if f < 0.0 {
                f + 1.0
            } else {
                f
            }
        };
        let x = ((wrap(u) * self.width as f32) as usize).min(self.width - 1);
        let y = ((wrap(v) * self.height as f32) as usize).min(self.height - 1);
        let i = ((self.height - 1 - y) * self.width + x) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn v_runs_up_from_the_bottom_row_and_wraps() {
        // 2x2: top row red, green; bottom row blue, white
        let t = Texture::new(2, 2, vec![255, 0, 0, 0, 255, 0, 0, 0, 255, 255, 255, 255]).unwrap();
        assert_eq!(t.sample(0.25, 0.25), [0, 0, 255]);
        assert_eq!(t.sample(0.75, 0.75), [0, 255, 0]);
        assert_eq!(t.sample(1.25, -0.75), [0, 0, 255]);
        assert_eq!(t.sample(0.75, 0.25), [255, 255, 255]);
    }

    #[test]
    fn rejects_a_wrong_buffer_size() {
        assert!(Texture::new(2, 2, vec![0; 11]).is_err());
    }
}
