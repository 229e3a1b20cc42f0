use thiserror::Error;

/// Every fallible call of the core returns this; the bindings map each variant to one Python exception.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CoreError {
    /// Bad caller input: wrong shape, non-finite value, id out of range, zero-norm embedding...
    #[error("{0}")]
    InvalidInput(String),
    /// A* found no path between two nodes (graph disconnected or edges blocked).
    #[error("no path from node {start} to node {goal}")]
    NoPath { start: usize, goal: usize },
    /// A graph file that is truncated, corrupted or of another version.
    #[error("{0}")]
    GraphFile(String),
    /// A buffer sized by the input could not be allocated (see `alloc`).
    #[error("{0}")]
    OutOfMemory(String),
}

pub type Result<T> = std::result::Result<T, CoreError>;

/// Shorthand for an `InvalidInput` error built with `format!`.
#[macro_export]
macro_rules! invalid {
    ($($arg:tt)*) => { $crate::error::CoreError::InvalidInput(format!($($arg)*)) };
}
