//! Point-to-point ICP of a floor scan on the scan map (`mgnav.scan_match.ScanLocalizer._icp_numpy` is the
//! reference): nearest map points by an exact bucket-grid search, the closed-form 2-D rotation of the matched
//! pairs, and the inlier fraction of the refined pose. The same steps as the reference, so the same poses up
//! to the rounding of its BLAS sums (a few ulps); nearest-point ties, which the k-d tree breaks its own way,
//! have measure zero for measured points.

use crate::error::{CoreError, Result};

/// Map points bucketed on a square grid of `cell` metres, for exact nearest-point queries.
pub struct PointIndex {
    points: Vec<[f64; 2]>,
    origin: [f64; 2],
    cell: f64,
    rows: usize,
    cols: usize,
    /// Points of bucket `b` are `order[starts[b]..starts[b + 1]]`.
    starts: Vec<u32>,
    order: Vec<u32>,
}

impl PointIndex {
    /// An index of `points` (at least one, finite) with buckets of `cell` metres (> 0; about the points'
    /// spacing is fastest).
    pub fn new(points: &[[f64; 2]], cell: f64) -> Result<Self> {
        if points.is_empty() || points.len() >= u32::MAX as usize {
            return Err(CoreError::InvalidInput(format!("a scan map needs 1 to 2^32 - 2 points, got {}", points.len())));
        }
        if !(cell.is_finite() && cell > 0.0) {
            return Err(CoreError::InvalidInput(format!("bucket size must be a finite number > 0, got {cell}")));
        }
        if let Some(p) = points.iter().find(|p| !(p[0].is_finite() && p[1].is_finite())) {
            return Err(CoreError::InvalidInput(format!("scan map points must be finite, got {p:?}")));
        }
        let lo = points.iter().fold([f64::INFINITY; 2], |m, p| [m[0].min(p[0]), m[1].min(p[1])]);
        let hi = points.iter().fold([f64::NEG_INFINITY; 2], |m, p| [m[0].max(p[0]), m[1].max(p[1])]);
        let span = |a: f64, b: f64| ((b - a) / cell).floor() as usize + 1;
        let (rows, cols) = (span(lo[0], hi[0]), span(lo[1], hi[1]));
        if rows.checked_mul(cols).is_none_or(|n| n > 1 << 28) {
            return Err(CoreError::InvalidInput(format!(
                "a scan map of {:.0} x {:.0} m is too large for buckets of {cell} m",
                hi[0] - lo[0],
                hi[1] - lo[1]
            )));
        }
        let mut index = Self { points: points.to_vec(), origin: lo, cell, rows, cols, starts: vec![], order: vec![] };
        // Counting sort of the points by bucket (CSR layout).
        let buckets: Vec<usize> = points.iter().map(|p| index.bucket_of(*p).expect("inside by construction")).collect();
        let mut starts = vec![0u32; rows * cols + 1];
        for &b in &buckets {
            starts[b + 1] += 1;
        }
        for b in 0..rows * cols {
            starts[b + 1] += starts[b];
        }
        let mut fill = starts.clone();
        let mut order = vec![0u32; points.len()];
        for (i, &b) in buckets.iter().enumerate() {
            order[fill[b] as usize] = i as u32;
            fill[b] += 1;
        }
        index.starts = starts;
        index.order = order;
        Ok(index)
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    fn cell_of(&self, p: [f64; 2]) -> (i64, i64) {
        (((p[0] - self.origin[0]) / self.cell).floor() as i64, ((p[1] - self.origin[1]) / self.cell).floor() as i64)
    }

    fn bucket_of(&self, p: [f64; 2]) -> Option<usize> {
        let (i, j) = self.cell_of(p);
        (i >= 0 && j >= 0 && (i as usize) < self.rows && (j as usize) < self.cols).then(|| i as usize * self.cols + j as usize)
    }

    /// The nearest point strictly within `radius` of `q`: (index, distance), lowest index on a tie; None when
    /// there is none. Rings of buckets are searched outward until no nearer point can lie beyond them.
    pub fn nearest(&self, q: [f64; 2], radius: f64) -> Option<(usize, f64)> {
        if !(q[0].is_finite() && q[1].is_finite() && radius > 0.0) {
            return None;
        }
        let (ci, cj) = self.cell_of(q);
        let rings = (radius / self.cell).ceil() as i64;
        let mut best: Option<(usize, f64)> = None;
        let mut best_d2 = radius * radius;
        for r in 0..=rings {
            for i in ci - r..=ci + r {
                if i < 0 || i >= self.rows as i64 {
                    continue;
                }
                // Ring r: the whole first and last rows, only the two end columns between them.
                let step = if i == ci - r || i == ci + r { 1 } else { (2 * r).max(1) };
                let mut j = cj - r;
                while j <= cj + r {
                    if j >= 0 && j < self.cols as i64 {
                        let b = i as usize * self.cols + j as usize;
                        for &k in &self.order[self.starts[b] as usize..self.starts[b + 1] as usize] {
                            let p = self.points[k as usize];
                            let d2 = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
                            let k = k as usize;
                            if d2 < best_d2 || (d2 == best_d2 && best.is_some_and(|(bk, _)| k < bk)) {
                                best = Some((k, d2));
                                best_d2 = d2;
                            }
                        }
                    }
                    j += step;
                }
            }
            // A point of ring r + 1 lies at least r whole buckets away from q's own.
            let reach = r as f64 * self.cell;
            if best.is_some() && best_d2 < reach * reach {
                break;
            }
        }
        best.map(|(k, d2)| (k, d2.sqrt()))
    }
}

/// ICP settings: `iterations` at most; pairs farther apart than `match_radius` are not matched; fewer than
/// `min_matches` pairs end the refinement; a scan point within `inlier_m` of the map counts as an inlier.
#[derive(Clone, Copy, Debug)]
pub struct IcpConfig {
    pub iterations: usize,
    pub match_radius: f64,
    pub min_matches: usize,
    pub inlier_m: f64,
}

/// A robot-frame (forward, left) point seen from map pose (x, z, yaw), in the map frame: forward is
/// (-sin yaw, -cos yaw) and left (-cos yaw, sin yaw) (`mgnav.frames`).
#[inline]
fn to_map(p: [f64; 2], pose: [f64; 3]) -> [f64; 2] {
    let (s, c) = pose[2].sin_cos();
    [pose[0] + p[0] * -s + p[1] * -c, pose[1] + p[0] * -c + p[1] * s]
}

/// Refines the map pose (x, z, yaw) of a robot-frame scan; returns (pose with yaw in (-pi, pi], inlier fraction).
pub fn icp(index: &PointIndex, scan: &[[f64; 2]], pose: [f64; 3], config: &IcpConfig) -> Result<([f64; 3], f64)> {
    if scan.is_empty() {
        return Err(CoreError::InvalidInput("ICP needs at least one scan point".into()));
    }
    if !pose.iter().all(|v| v.is_finite()) {
        return Err(CoreError::InvalidInput(format!("ICP start pose must be finite, got {pose:?}")));
    }
    if !(config.match_radius > 0.0 && config.inlier_m > 0.0) {
        return Err(CoreError::InvalidInput(format!(
            "match radius and inlier distance must be > 0 m, got {} and {}",
            config.match_radius, config.inlier_m
        )));
    }
    let [mut x, mut z, mut yaw] = pose;
    let mut pairs: Vec<([f64; 2], [f64; 2])> = Vec::with_capacity(scan.len());
    for _ in 0..config.iterations {
        pairs.clear();
        for &p in scan {
            let a = to_map(p, [x, z, yaw]);
            if let Some((k, _)) = index.nearest(a, config.match_radius) {
                pairs.push((a, index.points[k]));
            }
        }
        if pairs.len() < config.min_matches {
            break;
        }
        let n = pairs.len() as f64;
        let (mut ca, mut cb) = ([0.0f64; 2], [0.0f64; 2]);
        for (a, b) in &pairs {
            ca = [ca[0] + a[0], ca[1] + a[1]];
            cb = [cb[0] + b[0], cb[1] + b[1]];
        }
        let (ca, cb) = ([ca[0] / n, ca[1] / n], [cb[0] / n, cb[1] / n]);
        let mut hm = [[0.0f64; 2]; 2]; // cross-covariance of the centred pairs
        for (a, b) in &pairs {
            let (da, db) = ([a[0] - ca[0], a[1] - ca[1]], [b[0] - cb[0], b[1] - cb[1]]);
            for (j, row) in hm.iter_mut().enumerate() {
                for (k, v) in row.iter_mut().enumerate() {
                    *v += da[j] * db[k];
                }
            }
        }
        let phi = (hm[0][1] - hm[1][0]).atan2(hm[0][0] + hm[1][1]); // rotation of a onto b in (x, z)
        let (s, c) = phi.sin_cos();
        let rotate = |v: [f64; 2]| [c * v[0] - s * v[1], s * v[0] + c * v[1]];
        let (rp, rca) = (rotate([x, z]), rotate(ca));
        x = rp[0] + (cb[0] - rca[0]);
        z = rp[1] + (cb[1] - rca[1]);
        // A rotation by phi in (x, z) turns the heading by -phi (heading 0 looks along -z, 90 deg along -x).
        yaw -= phi;
    }
    let inliers = scan.iter().filter(|&&p| index.nearest(to_map(p, [x, z, yaw]), config.inlier_m).is_some()).count();
    Ok(([x, z, yaw.sin().atan2(yaw.cos())], inliers as f64 / scan.len() as f64))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_rng::xorshift64;

    fn uniform(rng: &mut impl FnMut() -> u64) -> f64 {
        (rng() >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn nearest_is_the_brute_force_nearest_within_the_radius() {
        let mut rng = xorshift64(7);
        let pts: Vec<[f64; 2]> = (0..500).map(|_| [uniform(&mut rng) * 6.0 - 3.0, uniform(&mut rng) * 4.0]).collect();
        let index = PointIndex::new(&pts, 0.1).unwrap();
        for n in 0..2000 {
            let q = [uniform(&mut rng) * 8.0 - 4.0, uniform(&mut rng) * 6.0 - 1.0];
            let radius = [0.5, 0.08, 0.33][n % 3];
            let brute = pts
                .iter()
                .enumerate()
                .map(|(k, p)| (k, ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt()))
                .filter(|&(_, d)| d < radius)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            let got = index.nearest(q, radius);
            assert_eq!(got.map(|g| g.0), brute.map(|b| b.0), "query {q:?}");
        }
    }

    /// An L-shaped room's walls as points, the scan seen from a known pose, ICP from a perturbed start.
    #[test]
    fn icp_recovers_a_perturbed_pose() {
        let mut map = vec![];
        for i in 0..200 {
            let t = i as f64 * 0.03;
            map.extend([[t, 0.0], [0.0, t], [t, 6.0], [6.0, t * 0.5]]);
        }
        let index = PointIndex::new(&map, 0.1).unwrap();
        let truth: [f64; 3] = [2.5, 2.0, 0.6];
        // The map points seen from `truth`, back in the robot frame (inverse of to_map).
        let (s, c) = truth[2].sin_cos();
        let scan: Vec<[f64; 2]> = map
            .iter()
            .step_by(3)
            .map(|p| {
                let (dx, dz) = (p[0] - truth[0], p[1] - truth[1]);
                [-s * dx - c * dz, -c * dx + s * dz]
            })
            .collect();
        let config = IcpConfig { iterations: 30, match_radius: 0.5, min_matches: 20, inlier_m: 0.08 };
        let (pose, inliers) = icp(&index, &scan, [2.6, 1.9, 0.65], &config).unwrap();
        // Within a spacing of the map's points: matches to discrete points can settle a few millimetres off.
        assert!((pose[0] - truth[0]).abs() < 0.02 && (pose[1] - truth[1]).abs() < 0.02, "{pose:?}");
        assert!((pose[2] - truth[2]).abs() < 0.02, "{pose:?}");
        assert!(inliers > 0.99, "{inliers}");
        for p in &scan {
            let m = to_map(*p, truth);
            assert!(index.nearest(m, 0.01).is_some());
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(PointIndex::new(&[], 0.5).is_err());
        assert!(PointIndex::new(&[[0.0, f64::NAN]], 0.5).is_err());
        assert!(PointIndex::new(&[[0.0, 0.0]], 0.0).is_err());
        let index = PointIndex::new(&[[0.0, 0.0], [1.0, 1.0]], 0.5).unwrap();
        let config = IcpConfig { iterations: 5, match_radius: 0.5, min_matches: 1, inlier_m: 0.08 };
        assert!(icp(&index, &[], [0.0, 0.0, 0.0], &config).is_err());
        assert!(icp(&index, &[[1.0, 0.0]], [f64::NAN, 0.0, 0.0], &config).is_err());
        let none = IcpConfig { match_radius: 0.0, ..config };
        assert!(icp(&index, &[[1.0, 0.0]], [0.0, 0.0, 0.0], &none).is_err());
    }
}
