//! Pure-Rust core of MG-Nav: the Sparse Spatial Memory Graph (paper section 3.2), hybrid retrieval (3.3.1),
//! A* node planning (3.3.2), the dual-frequency scheduler (3.5), and, apart from the graph in [`spatial`],
//! collision queries and navigation grids. Nothing here knows about Python, torch or the simulator.
//!
//! Modules depend on each other one way only (`tests/module_graph.rs` fails on a cycle):
//! `error` <- `alloc`, `config`, `rows`, `kernels` <- `codes` <- `graph` <- `build`, `io`, `plan`, `retrieval`;
//! `schedule`, `spatial`, `render` (the world's rasterizer) and `scan` (the scan matcher's seed scoring) use
//! nothing but `error`.

pub mod alloc;
pub mod error;

pub mod config;
pub mod kernels;
pub mod rows;

pub mod codes;
pub mod graph;

pub mod build;
pub mod io;
pub mod plan;
pub mod retrieval;
pub mod schedule;
pub mod scan;

pub mod render;
pub mod spatial;

pub use error::{CoreError, Result};

#[cfg(test)]
pub(crate) mod test_rng {
    /// Marsaglia's xorshift64 stream from `seed` (non-zero): deterministic randomized unit tests without a
    /// dependency.
    pub fn xorshift64(mut x: u64) -> impl FnMut() -> u64 {
        move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        }
    }
}
