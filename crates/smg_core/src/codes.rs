//! The 8-bit copy of a graph's keyframes that retrieval's coarse pass scores first, and the error bound that
//! makes the pass exact.
//!
//! The bound. With a row x, its codes c and scale s (x' = s c), the query q, its codes d and scale t (q' = t d):
//!   x.q - x'.q' = (x - x').q + x'.(q - q'),  so  |x.q - x'.q'| <= ||x - x'|| ||q|| + ||x'|| ||q - q'||
//! (Cauchy-Schwarz). The exact kernel's own rounding adds at most gamma ||x|| ||q|| with gamma = m u / (1 - m u),
//! m the longest rounding chain of a dot (< C + 64 for both kernels), u = 2^-24; `code_gamma` doubles that. The
//! f32 arithmetic of the estimate and of the bound themselves is covered by `BOUND_SLACK`.

use crate::alloc::try_with_capacity;
use crate::error::Result;
use crate::kernels::{max_abs, CodeKernel};

/// Absolute slack for the f32 rounding of the estimate `s t (c.d)` and of the bound arithmetic (each well
/// below 1e-7 for scores of magnitude <= ~1.05).
pub(crate) const BOUND_SLACK: f32 = 1e-6;

/// `2 (C + 64) u`: twice the dot kernels' worst-case relative rounding error (see the bound above).
pub(crate) fn code_gamma(dim: usize) -> f64 {
    (dim as f64 + 64.0) * f32::EPSILON as f64
}

/// `v` rounded up to f32 with room to spare (f64 -> f32 rounding is off by at most 2^-24 relative).
pub(crate) fn up(v: f64) -> f32 {
    (v * (1.0 + 1e-6)) as f32
}

/// The 8-bit copy of a keyframe matrix, with the per-row terms of the error bound. Derived when a graph is
/// made (built or loaded), never stored in a file.
#[derive(Debug, Clone, Default)]
pub struct KeyframeCodes {
    /// Bytes per row: `C` rounded up to 32 (padding codes are 128, i.e. 0, and meet query code 0).
    pub(crate) stride: usize,
    /// `(K, stride)` codes `round(x / scale) + 128`, the rounded value in `[-127, 127]`.
    pub(crate) codes: Vec<u8>,
    /// Per row: `scale = max |x_i| / 127`.
    pub(crate) scale: Vec<f32>,
    /// Per row, rounded up: `||x - x'|| + gamma ||x||` (multiplies `||q||` in the bound).
    pub(crate) residual: Vec<f32>,
    /// Per row, rounded up: `||x'||` (multiplies `||q - q'||` in the bound).
    pub(crate) norm: Vec<f32>,
}

impl KeyframeCodes {
    /// Quantises unit rows of width `dim > 0`.
    pub(crate) fn new(keyframes: &[f32], dim: usize) -> Result<Self> {
        let stride = dim.div_ceil(32) * 32;
        let rows = keyframes.len() / dim;
        let gamma = code_gamma(dim);
        let what = "the keyframes' 8-bit codes";
        let mut out = Self {
            stride,
            codes: try_with_capacity(rows * stride, what)?,
            scale: try_with_capacity(rows, what)?,
            residual: try_with_capacity(rows, what)?,
            norm: try_with_capacity(rows, what)?,
        };
        for row in keyframes.chunks_exact(dim) {
            let max = max_abs(row);
            // A graph's rows are unit and finite; a zero row (impossible) would get scale 1 and codes 0.
            let (scale, inv) = if max > 0.0 { (max / 127.0, 127.0 / max) } else { (1.0, 0.0) };
            let (mut residual, mut norm, mut length) = (0.0f64, 0.0f64, 0.0f64);
            for &v in row {
                // Any rounding will do (the bound uses the codes chosen); half away from zero without libm.
                let c = ((v * inv + 0.5f32.copysign(v)) as i32).clamp(-127, 127);
                out.codes.push((c + 128) as u8);
                let approx = scale as f64 * c as f64;
                residual += (v as f64 - approx).powi(2);
                norm += approx * approx;
                length += v as f64 * v as f64;
            }
            out.codes.resize(out.codes.len() + stride - dim, 128);
            out.scale.push(scale);
            out.residual.push(up(residual.sqrt() + gamma * length.sqrt()));
            out.norm.push(up(norm.sqrt()));
        }
        Ok(out)
    }
}

/// A quantised query: codes `d` with `q' = t d`, and its terms of the bound.
#[derive(Debug, Clone, Copy)]
pub(crate) struct QueryCode {
    t: f32,
    /// `128 sum(d)`: stored row codes are `c + 128`, so `c.d = stored.d - bias`.
    bias: i32,
    /// `||q||` and `||q - q'||`, rounded up.
    norm: f32,
    residual: f32,
}

impl QueryCode {
    /// Quantises `unit` into `codes` (`stride` long, zero-padded); None if `unit` is zero (never for a unit
    /// query). Any rounding will do, the bound uses the codes actually chosen: half away from zero by hand, as
    /// `f32::round` is a libm call on the x86-64 baseline.
    #[inline(always)]
    pub(crate) fn new(unit: &[f32], kernel: CodeKernel, codes: &mut [i8]) -> Option<Self> {
        let max = max_abs(unit);
        if max <= 0.0 {
            return None;
        }
        let code_max = kernel.query_code_max();
        let (t, inv) = (max / code_max, code_max / max);
        codes.fill(0);
        for (d, &v) in codes.iter_mut().zip(unit) {
            *d = ((v * inv + 0.5f32.copysign(v)) as i32).clamp(-(code_max as i32), code_max as i32) as i8;
        }
        // ||q|| and ||q - q'|| in f64 (4 partial sums, for speed), rounded up.
        // ||q|| and ||q - q'|| in f64, 4 partial sums wide so the loop vectorises.
        let (mut code_sum, mut residual, mut length) = (0i32, [0.0f64; 4], [0.0f64; 4]);
        let (whole, rest) = (unit.len() / 4 * 4, unit.len() % 4);
        for (d, v) in codes[..whole].chunks_exact(4).zip(unit[..whole].chunks_exact(4)) {
            for k in 0..4 {
                code_sum += d[k] as i32;
                residual[k] += (v[k] as f64 - t as f64 * d[k] as f64).powi(2);
                length[k] += v[k] as f64 * v[k] as f64;
            }
        }
        for (&d, &v) in codes[whole..whole + rest].iter().zip(&unit[whole..]) {
            code_sum += d as i32;
            residual[0] += (v as f64 - t as f64 * d as f64).powi(2);
            length[0] += v as f64 * v as f64;
        }
        Some(Self {
            t,
            bias: 128 * code_sum,
            norm: up(length.iter().sum::<f64>().sqrt()),
            residual: up(residual.iter().sum::<f64>().sqrt()),
        })
    }

    /// Estimate of row `r`'s exact score from its integer dot, and the most the two can differ by.
    #[inline(always)]
    pub(crate) fn bounds(&self, scale: f32, residual: f32, norm: f32, dot: i32) -> (f32, f32) {
        let estimate = (scale * self.t) * (dot - self.bias) as f32;
        (estimate, residual * self.norm + norm * self.residual + BOUND_SLACK)
    }
}
