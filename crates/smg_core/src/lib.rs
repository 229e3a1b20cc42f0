//! Pure-Rust core of MG-Nav: the Sparse Spatial Memory Graph (paper section 3.2), hybrid retrieval (3.3.1),
//! A* node planning (3.3.2), the dual-frequency scheduler (3.5), collision queries and navigation grids.
//! Nothing here knows about Python, torch or the simulator.

pub mod error;

pub mod build;
pub mod graph;
pub mod io;
pub mod plan;
pub mod retrieval;
pub mod schedule;

pub mod collision;
pub mod grid;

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
