//! Row-major float arrays: the norms and normalisation of embedding rows, the distance of two points.

use crate::error::Result;
use crate::invalid;

pub(crate) fn squared_distance(a: &[f32], b: &[f32; 3]) -> f32 {
    let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    dx * dx + dy * dy + dz * dz
}

/// L2-normalises each `dim`-wide row in place; a non-finite or zero-norm row is an error naming it.
pub(crate) fn normalise_rows(rows: &mut [f32], dim: usize, what: &str) -> Result<()> {
    if dim == 0 {
        return Err(invalid!("embedding width must be positive, got 0"));
    }
    for (i, row) in rows.chunks_exact_mut(dim).enumerate() {
        let norm = row_norm(row, what, i)?;
        row.iter_mut().for_each(|v| *v = (*v as f64 / norm) as f32);
    }
    Ok(())
}

/// The L2 norm of one embedding row (in f64, so huge finite values do not overflow), or an error if it holds
/// NaN / inf or is (numerically) zero.
pub(crate) fn row_norm(row: &[f32], what: &str, index: usize) -> Result<f64> {
    if let Some(bad) = row.iter().find(|v| !v.is_finite()) {
        return Err(invalid!("{what} row {index} holds a non-finite value ({bad}); embeddings must be finite"));
    }
    // Finite entries (checked above) give a finite norm, so a plain comparison is enough.
    let norm = row.iter().map(|v| (*v as f64) * (*v as f64)).sum::<f64>().sqrt();
    if norm <= 1e-12 {
        return Err(invalid!("{what} row {index} has zero norm; an embedding must be a non-zero vector"));
    }
    Ok(norm)
}
