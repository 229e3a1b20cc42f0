//! The parameters a graph is built with, stored in its file and read back by retrieval (`top_k`). Its own module
//! so the graph, the builder, the file format and retrieval all depend on it and not on each other.

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::invalid;

/// Build parameters; defaults are the paper's best setting (`d = 1.0`, `r = 0.5`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BuildConfig {
    /// FPS spacing `d` (m): every tour frame ends within `spacing` of a node.
    pub spacing: f32,
    /// Region radius `r` (m) around a node centre.
    pub radius: f32,
    /// Keyframes kept per node, `N_f`.
    pub keyframes: usize,
    /// Diversity pool the keyframes are chosen from, `N_f'` (>= `keyframes`).
    pub keyframe_pool: usize,
    /// Cosine above which two same-category objects are one instance, `tau`.
    pub object_tau: f32,
    /// Candidate nodes kept after keyframe retrieval for object verification, `N_o` in the paper.
    pub top_k: usize,
}

impl Default for BuildConfig {
    fn default() -> Self {
        Self { spacing: 1.0, radius: 0.5, keyframes: 4, keyframe_pool: 8, object_tau: 0.75, top_k: 5 }
    }
}

impl BuildConfig {
    pub fn validate(&self) -> Result<()> {
        if !(self.spacing.is_finite() && self.spacing > 0.0) {
            return Err(invalid!("spacing must be a positive finite distance in metres, got {}", self.spacing));
        }
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return Err(invalid!("radius must be a positive finite distance in metres, got {}", self.radius));
        }
        if self.keyframes == 0 {
            return Err(invalid!("keyframes must be at least 1, got 0"));
        }
        if self.keyframe_pool < self.keyframes {
            return Err(invalid!(
                "keyframe_pool must be >= keyframes ({}), got {}",
                self.keyframes,
                self.keyframe_pool
            ));
        }
        if !(self.object_tau.is_finite() && (-1.0..=1.0).contains(&self.object_tau)) {
            return Err(invalid!("object_tau must be a cosine in [-1, 1], got {}", self.object_tau));
        }
        if self.top_k == 0 {
            return Err(invalid!("top_k must be at least 1, got 0"));
        }
        Ok(())
    }
}
