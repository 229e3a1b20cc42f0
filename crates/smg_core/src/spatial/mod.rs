//! The geometry of the scene, apart from the memory graph: collision queries against obstacles
//! ([`collision`]) and occupancy grids with their distance fields and paths ([`grid`]). Neither module knows
//! the graph; both use only the crate's error type.

pub mod collision;
pub mod grid;
