//! Seed scoring of the scan matcher's global search (`mgnav.scan_match.ScanLocalizer._search`): every position
//! seed x heading is scored by the mean likelihood of the rotated scan's points on a raster. The arithmetic is
//! the numpy reference's, operation for operation (same additions, floor, clamp and numpy's pairwise summation
//! order), so the scores are bit-identical and the seeds rank the same. [`icp`] refines the best seeds.

use crate::error::{CoreError, Result};

pub mod icp;
pub use icp::{icp, IcpConfig, PointIndex};

/// A raster of likelihoods over the map plane: `values[i * cols + j]` at cell (i, j), cell (0, 0) at `origin`.
pub struct LikelihoodField<'a> {
    pub values: &'a [f64],
    pub rows: usize,
    pub cols: usize,
    pub origin: [f64; 2],
    pub cell: f64,
}

impl LikelihoodField<'_> {
    fn check(&self) -> Result<()> {
        if self.rows == 0 || self.cols == 0 || self.values.len() != self.rows * self.cols {
            return Err(CoreError::InvalidInput(format!(
                "likelihood field of {} values does not fill {} x {} cells",
                self.values.len(),
                self.rows,
                self.cols
            )));
        }
        if !(self.cell.is_finite() && self.cell > 0.0) || !self.origin.iter().all(|v| v.is_finite()) {
            return Err(CoreError::InvalidInput(format!(
                "cell size must be > 0 and the origin finite, got cell {} origin {:?}",
                self.cell, self.origin
            )));
        }
        Ok(())
    }

    /// The cell value under a map point, indices clamped to the raster (numpy: floor, int, clip, gather).
    #[inline]
    fn at(&self, x: f64, z: f64) -> f64 {
        let i = floor_index((x - self.origin[0]) / self.cell).clamp(0, self.rows as i64 - 1) as usize;
        let j = floor_index((z - self.origin[1]) / self.cell).clamp(0, self.cols as i64 - 1) as usize;
        self.values[i * self.cols + j]
    }
}

/// `floor(v) as i64` without the libm call the baseline x86-64 target makes for `f64::floor`: truncate, then
/// step down where truncation rounded up (exact for every finite v within i64; NaN gives 0, as numpy's clip
/// of its NaN index does).
#[inline]
fn floor_index(v: f64) -> i64 {
    let t = v as i64;
    if (t as f64) > v { t - 1 } else { t }
}

/// numpy's pairwise summation of a contiguous float64 run (`np.add.reduce` over the last axis): eight
/// accumulators below 128 values, halves (cut at a multiple of eight) above.
pub fn pairwise_sum(a: &[f64]) -> f64 {
    let n = a.len();
    if n < 8 {
        let mut r = 0.0;
        for &v in a {
            r += v;
        }
        r
    } else if n <= 128 {
        let mut r = [0.0f64; 8];
        r.copy_from_slice(&a[..8]);
        let mut i = 8;
        while i < n - n % 8 {
            for (j, acc) in r.iter_mut().enumerate() {
                *acc += a[i + j];
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        while i < n {
            res += a[i];
            i += 1;
        }
        res
    } else {
        let mut n2 = n / 2;
        n2 -= n2 % 8;
        pairwise_sum(&a[..n2]) + pairwise_sum(&a[n2..])
    }
}

/// Scores (S * Y,) seed-major of S position `seeds` x Y headings: `rotated` holds the scan's N points turned to
/// each heading, heading-major ((Y * N) points). Score = mean field value under `seed + point`.
pub fn score_seeds(field: &LikelihoodField<'_>, seeds: &[[f64; 2]], rotated: &[[f64; 2]], points: usize) -> Result<Vec<f64>> {
    field.check()?;
    if points == 0 || rotated.len() % points != 0 {
        return Err(CoreError::InvalidInput(format!(
            "rotated scans of {} points are not whole headings of {points} points",
            rotated.len()
        )));
    }
    let yaws = rotated.len() / points;
    let mut out = Vec::with_capacity(seeds.len() * yaws);
    let mut vals = vec![0.0f64; points];
    for s in seeds {
        for y in 0..yaws {
            for (v, p) in vals.iter_mut().zip(&rotated[y * points..(y + 1) * points]) {
                *v = field.at(s[0] + p[0], s[1] + p[1]);
            }
            out.push(pairwise_sum(&vals) / points as f64);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairwise_sum_keeps_small_runs_exact_and_orders_long_ones() {
        assert_eq!(pairwise_sum(&[]), 0.0);
        assert_eq!(pairwise_sum(&[1.0, 2.0, 3.0]), 6.0);
        let a: Vec<f64> = (0..300).map(|i| 1.0 / (1.0 + i as f64)).collect();
        let plain: f64 = a.iter().sum();
        assert!((pairwise_sum(&a) - plain).abs() < 1e-12);
    }

    #[test]
    fn scores_are_means_under_shifted_points_and_clamp_outside() {
        let values = [0.0, 1.0, 2.0, 3.0]; // 2 x 2 cells of 1 m from (0, 0)
        let field = LikelihoodField { values: &values, rows: 2, cols: 2, origin: [0.0, 0.0], cell: 1.0 };
        let rotated = [[0.5, 0.5], [1.5, 1.5], [-5.0, 0.5], [9.0, 9.0]]; // two headings of two points
        let got = score_seeds(&field, &[[0.0, 0.0], [1.0, 0.0]], &rotated, 2).unwrap();
        assert_eq!(got, vec![1.5, 1.5, 2.5, 1.5]);
    }

    #[test]
    fn floor_index_is_floor() {
        for v in [-2.5, -2.0, -1e-300, -0.0, 0.0, 0.3, 1.0, 7.999999999, 1e15 + 0.5, -1e15 - 0.5] {
            assert_eq!(floor_index(v), v.floor() as i64, "{v}");
        }
    }

    #[test]
    fn bad_shapes_are_errors() {
        let values = [0.0; 3];
        let field = LikelihoodField { values: &values, rows: 2, cols: 2, origin: [0.0, 0.0], cell: 1.0 };
        assert!(score_seeds(&field, &[[0.0, 0.0]], &[[0.0, 0.0]], 1).is_err());
        let values = [0.0; 4];
        let field = LikelihoodField { values: &values, rows: 2, cols: 2, origin: [0.0, 0.0], cell: 0.0 };
        assert!(score_seeds(&field, &[[0.0, 0.0]], &[[0.0, 0.0]], 1).is_err());
    }
}
