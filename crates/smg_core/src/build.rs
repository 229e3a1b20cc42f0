//! Tour -> Sparse Spatial Memory Graph (paper section 3.2).
//!
//! 1. **Nodes**: farthest-point sampling over the frame positions, seeded with frame 0: repeatedly take the frame
//!    farthest from every node so far, until the farthest one is within `spacing` of a node. Every frame then
//!    lies within `spacing` of a node (checked by a property test).
//! 2. **Regions**: a node owns every frame within `radius` of its centre; a frame may belong to several regions.
//!    A frame in no region (possible when `radius < spacing`) gives no keyframe or object, but still counts for
//!    the temporal adjacency of step 3 through its nearest node.
//! 3. **Edges**: walking the tour in order, each frame goes to its nearest node; two consecutive frames whose
//!    nodes differ join those nodes. Length = Euclidean distance of the centres.
//! 4. **Keyframes** of a node, from its region's frames in tour order:
//!    (a) a diversity pool of up to `keyframe_pool` frames by greedy max-min feature diversity: start from the
//!    node's own sampled frame, then repeatedly add the frame whose highest cosine to the pool is lowest;
//!    (b) from the pool, `keyframes` frames by greedy max-min rotation spread: start from the pool's first
//!    frame, then repeatedly add the frame whose smallest rotation angle (`2 acos |q1 . q2|`) to the chosen
//!    ones is largest. Ties go to the earlier frame, so a build is deterministic.
//! 5. **Objects** of a node: the object rows of its region's frames, in row order, are clustered greedily per
//!    category: a row joins the existing cluster of its category with the highest cosine to the cluster's mean
//!    if that cosine exceeds `object_tau`, else it starts a cluster. Means are re-normalised.
//!
//! A one-frame tour gives a one-node graph without edges; an empty tour is an error.

use std::collections::{BTreeMap, HashMap};

use crate::alloc::{try_copy, try_filled};
use crate::config::BuildConfig;
use crate::error::Result;
use crate::graph::{GraphArrays, SmgGraph};
use crate::invalid;
use crate::kernels::dot;
use crate::rows::{normalise_rows, squared_distance};

/// Quaternions must have `| |q| - 1 | <= QUATERNION_TOLERANCE`.
pub const QUATERNION_TOLERANCE: f32 = 1e-3;

/// A posed tour: `T` frames with positions `(T, 3)`, unit quaternions `(T, 4)` in `x y z w` order, and CLS
/// embeddings `(T, dim)`, all row-major.
#[derive(Debug, Clone, Copy)]
pub struct Tour<'a> {
    pub positions: &'a [f32],
    pub rotations: &'a [f32],
    pub embeddings: &'a [f32],
    pub dim: usize,
}

/// Object detections of the tour, one row each: the frame it was seen in, its category, its embedding.
#[derive(Debug, Clone, Copy)]
pub struct ObjectRows<'a> {
    pub frame: &'a [u32],
    pub category: &'a [u32],
    pub embedding: &'a [f32],
}

impl Tour<'_> {
    fn len(&self) -> usize {
        self.positions.len() / 3
    }

    fn validate(&self) -> Result<usize> {
        if self.positions.len() % 3 != 0 {
            return Err(invalid!("positions must be (T, 3), got {} values", self.positions.len()));
        }
        let t = self.len();
        if t == 0 {
            return Err(invalid!("the tour is empty: positions has no frame, expected at least one"));
        }
        if self.dim == 0 {
            return Err(invalid!("embedding width must be positive, got 0"));
        }
        if self.rotations.len() != 4 * t {
            return Err(invalid!("rotations must be (T, 4) = ({t}, 4), got {} values", self.rotations.len()));
        }
        if self.embeddings.len() != self.dim * t {
            return Err(invalid!(
                "embeddings must be (T, C) = ({t}, {}), got {} values",
                self.dim,
                self.embeddings.len()
            ));
        }
        for (i, p) in self.positions.chunks_exact(3).enumerate() {
            if p.iter().any(|v| !v.is_finite()) {
                return Err(invalid!("positions[{i}] = {p:?} is not finite"));
            }
        }
        for (i, q) in self.rotations.chunks_exact(4).enumerate() {
            let norm = q.iter().map(|v| v * v).sum::<f32>().sqrt();
            if !norm.is_finite() || (norm - 1.0).abs() > QUATERNION_TOLERANCE {
                return Err(invalid!(
                    "rotations[{i}] = {q:?} has norm {norm}, expected a unit quaternion (x y z w, tolerance \
                     {QUATERNION_TOLERANCE})"
                ));
            }
        }
        Ok(t)
    }
}

/// Builds the graph from a tour and optional object rows.
pub fn build_graph(
    tour: Tour<'_>,
    objects: Option<ObjectRows<'_>>,
    config: BuildConfig,
    metadata: BTreeMap<String, String>,
) -> Result<SmgGraph> {
    config.validate()?;
    let t = tour.validate()?;
    let dim = tour.dim;
    let mut embeddings = try_copy(tour.embeddings, "the tour's embeddings")?;
    normalise_rows(&mut embeddings, dim, "embeddings")?;
    let objects = objects.map(|o| normalised_objects(o, t, dim)).transpose()?;

    let centres = farthest_point_sampling(tour.positions, config.spacing)?;
    let index = CentreIndex::new(tour.positions, &centres, config.spacing.max(config.radius));
    let regions = index.regions(tour.positions, config.radius);
    let (edges, edge_lengths) = temporal_edges(tour.positions, &centres, &index);

    let mut arrays = GraphArrays {
        dim,
        positions: centres.iter().flat_map(|&f| frame_position(tour.positions, f)).collect(),
        edge_blocked: vec![false; edges.len()],
        edges,
        edge_lengths,
        ..Default::default()
    };
    let rows_by_frame = objects.as_ref().map(|o| o.rows_by_frame(t));
    for (node, frames) in regions.iter().enumerate() {
        let pool = diversity_pool(frames, centres[node], &embeddings, dim, config.keyframe_pool);
        for frame in rotation_spread(&pool, tour.rotations, config.keyframes) {
            arrays.keyframes.extend_from_slice(&embeddings[frame * dim..(frame + 1) * dim]);
            arrays.keyframe_node.push(node as u32);
            arrays.keyframe_frame.push(frame as u32);
        }
        if let (Some(obj), Some(by_frame)) = (&objects, &rows_by_frame) {
            for (category, mean) in merge_objects(obj, by_frame, frames, config.object_tau) {
                arrays.objects.extend_from_slice(&mean);
                arrays.object_node.push(node as u32);
                arrays.object_category.push(category);
            }
        }
    }
    SmgGraph::from_normalised(arrays, config, metadata)
}

fn frame_position(positions: &[f32], frame: usize) -> [f32; 3] {
    [positions[3 * frame], positions[3 * frame + 1], positions[3 * frame + 2]]
}

/// Farthest-point sampling seeded with frame 0; returns the chosen frame indices in the order picked.
/// Stops once every frame is within `spacing` of a chosen one.
pub fn farthest_point_sampling(positions: &[f32], spacing: f32) -> Result<Vec<usize>> {
    if !(spacing.is_finite() && spacing > 0.0) {
        return Err(invalid!("spacing must be a positive finite distance in metres, got {spacing}"));
    }
    if positions.len() % 3 != 0 {
        return Err(invalid!("positions must be (T, 3), got {} values", positions.len()));
    }
    let t = positions.len() / 3;
    if t == 0 {
        return Err(invalid!("farthest-point sampling needs at least one position, got none"));
    }
    let limit = spacing * spacing;
    // Squared distance of every frame to its nearest centre so far; updated after each pick.
    let mut nearest = try_filled(t, f32::INFINITY, "farthest-point sampling")?;
    let mut centres = vec![0usize];
    loop {
        let c = frame_position(positions, *centres.last().expect("seeded with frame 0"));
        let (mut far_d, mut far_i) = (f32::NEG_INFINITY, 0usize);
        for (i, (p, d)) in positions.chunks_exact(3).zip(nearest.iter_mut()).enumerate() {
            let to_c = squared_distance(p, &c);
            if to_c < *d {
                *d = to_c;
            }
            if *d > far_d {
                far_d = *d;
                far_i = i;
            }
        }
        if far_d <= limit {
            return Ok(centres);
        }
        centres.push(far_i);
    }
}

/// A uniform hash grid over the node centres, with cells at least as large as any query radius, so a query
/// only looks at the 27 cells around a point.
struct CentreIndex {
    cell: f32,
    cells: HashMap<[i32; 3], Vec<u32>>,
    centres: Vec<[f32; 3]>,
}

impl CentreIndex {
    fn new(positions: &[f32], centres: &[usize], cell: f32) -> Self {
        let centres: Vec<[f32; 3]> = centres.iter().map(|&f| frame_position(positions, f)).collect();
        let mut cells: HashMap<[i32; 3], Vec<u32>> = HashMap::new();
        for (n, c) in centres.iter().enumerate() {
            cells.entry(Self::key(c, cell)).or_default().push(n as u32);
        }
        Self { cell, cells, centres }
    }

    /// Cell of a point; `as` saturates, so absurdly far points share an edge cell instead of overflowing.
    fn key(p: &[f32; 3], cell: f32) -> [i32; 3] {
        [(p[0] / cell).floor() as i32, (p[1] / cell).floor() as i32, (p[2] / cell).floor() as i32]
    }

    /// Calls `f(node, squared distance)` for every centre in the 27 cells around `p`, ascending node id.
    fn around(&self, p: &[f32; 3], mut f: impl FnMut(usize, f32)) {
        let k = Self::key(p, self.cell);
        let mut found: Vec<u32> = Vec::new();
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let cell = [k[0].saturating_add(dx), k[1].saturating_add(dy), k[2].saturating_add(dz)];
                    if let Some(nodes) = self.cells.get(&cell) {
                        found.extend_from_slice(nodes);
                    }
                }
            }
        }
        found.sort_unstable();
        for n in found {
            f(n as usize, squared_distance(&self.centres[n as usize], p));
        }
    }

    /// The nearest centre of a frame (ties to the lower id). After FPS every frame is within `spacing <= cell` of a
    /// centre, so the 27 cells always hold it; the full scan is only a guard.
    fn nearest(&self, p: &[f32; 3]) -> usize {
        let mut best = (f32::INFINITY, usize::MAX);
        self.around(p, |n, d| {
            if d < best.0 {
                best = (d, n);
            }
        });
        if best.1 == usize::MAX {
            for (n, c) in self.centres.iter().enumerate() {
                let d = squared_distance(c, p);
                if d < best.0 {
                    best = (d, n);
                }
            }
        }
        best.1
    }

    /// Frames within `radius` of each centre, ascending frame index.
    fn regions(&self, positions: &[f32], radius: f32) -> Vec<Vec<usize>> {
        let mut regions = vec![Vec::new(); self.centres.len()];
        let r2 = radius * radius;
        for frame in 0..positions.len() / 3 {
            self.around(&frame_position(positions, frame), |n, d| {
                if d <= r2 {
                    regions[n].push(frame);
                }
            });
        }
        regions
    }
}

/// Edges between the nearest nodes of consecutive tour frames, each pair once, in order of first traversal.
fn temporal_edges(positions: &[f32], centres: &[usize], index: &CentreIndex) -> (Vec<[u32; 2]>, Vec<f32>) {
    let mut seen = std::collections::HashSet::new();
    let (mut edges, mut lengths) = (Vec::new(), Vec::new());
    let mut previous: Option<usize> = None;
    for frame in 0..positions.len() / 3 {
        let node = index.nearest(&frame_position(positions, frame));
        if let Some(prev) = previous.filter(|&p| p != node) {
            let key = [prev.min(node) as u32, prev.max(node) as u32];
            if seen.insert(key) {
                let a = frame_position(positions, centres[prev]);
                lengths.push(squared_distance(&a, &frame_position(positions, centres[node])).sqrt());
                edges.push(key);
            }
        }
        previous = Some(node);
    }
    (edges, lengths)
}

/// Greedy max-min feature diversity (step 4a): the node's own frame first, then the frame least similar to the
/// pool so far. `frames` is ascending; ties keep the earlier frame.
fn diversity_pool(frames: &[usize], centre: usize, embeddings: &[f32], dim: usize, size: usize) -> Vec<usize> {
    let row = |f: usize| &embeddings[f * dim..(f + 1) * dim];
    if frames.is_empty() {
        return Vec::new(); // cannot happen (a centre is in its own region); the graph check reports it if it does
    }
    let first = if frames.contains(&centre) { centre } else { frames[0] };
    let mut pool = vec![first];
    // Highest cosine of each region frame to the pool.
    let mut closest: Vec<f32> = frames.iter().map(|&f| dot(row(f), row(first))).collect();
    while pool.len() < size.min(frames.len()) {
        let mut best: Option<(f32, usize)> = None;
        for (i, &f) in frames.iter().enumerate() {
            if pool.contains(&f) {
                continue;
            }
            if best.map_or(true, |(s, _)| closest[i] < s) {
                best = Some((closest[i], i));
            }
        }
        let Some((_, i)) = best else { break };
        let chosen = frames[i];
        pool.push(chosen);
        for (j, &f) in frames.iter().enumerate() {
            closest[j] = closest[j].max(dot(row(f), row(chosen)));
        }
    }
    pool
}

/// Rotation angle (radians) between two unit quaternions, sign-invariant.
pub fn rotation_angle(a: &[f32], b: &[f32]) -> f32 {
    let cos: f32 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    2.0 * cos.abs().min(1.0).acos()
}

/// Greedy max-min rotation spread (step 4b): the pool's first frame, then the frame whose smallest angle to the
/// chosen ones is largest.
fn rotation_spread(pool: &[usize], rotations: &[f32], count: usize) -> Vec<usize> {
    let quat = |f: usize| &rotations[4 * f..4 * f + 4];
    let Some(&first) = pool.first() else { return Vec::new() };
    let mut chosen = vec![first];
    let mut spread: Vec<f32> = pool.iter().map(|&f| rotation_angle(quat(f), quat(pool[0]))).collect();
    while chosen.len() < count.min(pool.len()) {
        let mut best: Option<(f32, usize)> = None;
        for (i, &f) in pool.iter().enumerate() {
            if chosen.contains(&f) {
                continue;
            }
            if best.map_or(true, |(s, _)| spread[i] > s) {
                best = Some((spread[i], i));
            }
        }
        let Some((_, i)) = best else { break };
        let pick = pool[i];
        chosen.push(pick);
        for (j, &f) in pool.iter().enumerate() {
            spread[j] = spread[j].min(rotation_angle(quat(f), quat(pick)));
        }
    }
    chosen
}

/// Object rows validated and with unit embeddings.
struct NormalisedObjects {
    frame: Vec<u32>,
    category: Vec<u32>,
    embedding: Vec<f32>,
    dim: usize,
}

impl NormalisedObjects {
    /// Row indices of each frame, in row order.
    fn rows_by_frame(&self, frames: usize) -> Vec<Vec<u32>> {
        let mut by_frame = vec![Vec::new(); frames];
        for (row, &f) in self.frame.iter().enumerate() {
            by_frame[f as usize].push(row as u32);
        }
        by_frame
    }
}

fn normalised_objects(o: ObjectRows<'_>, frames: usize, dim: usize) -> Result<NormalisedObjects> {
    let m = o.frame.len();
    if o.category.len() != m {
        return Err(invalid!("object category has {} rows, expected one per object frame ({m})", o.category.len()));
    }
    if o.embedding.len() != m * dim {
        return Err(invalid!(
            "object embeddings must be (M, C) = ({m}, {dim}) to match the tour embeddings, got {} values",
            o.embedding.len()
        ));
    }
    if let Some((i, f)) = o.frame.iter().enumerate().find(|(_, &f)| f as usize >= frames) {
        return Err(invalid!("object frame[{i}] = {f} is out of range: the tour has {frames} frames"));
    }
    let mut embedding = try_copy(o.embedding, "the object embeddings")?;
    normalise_rows(&mut embedding, dim, "object embeddings")?;
    let (frame, category) = (try_copy(o.frame, "the object rows")?, try_copy(o.category, "the object rows")?);
    Ok(NormalisedObjects { frame, category, embedding, dim })
}

/// Greedy per-category clustering of the object rows seen in `frames` (step 5); returns `(category, unit mean)`
/// per instance, in order of first sighting.
fn merge_objects(
    objects: &NormalisedObjects,
    rows_by_frame: &[Vec<u32>],
    frames: &[usize],
    tau: f32,
) -> Vec<(u32, Vec<f32>)> {
    let dim = objects.dim;
    // Each cluster keeps its running sum and its normalised mean.
    let mut clusters: Vec<(u32, Vec<f32>, Vec<f32>)> = Vec::new();
    for &frame in frames {
        for &row in &rows_by_frame[frame] {
            let row = row as usize;
            let category = objects.category[row];
            let e = &objects.embedding[row * dim..(row + 1) * dim];
            let mut best: Option<(f32, usize)> = None;
            for (i, (c, _, mean)) in clusters.iter().enumerate() {
                if *c != category {
                    continue;
                }
                let cos = dot(mean, e);
                if cos > tau && best.map_or(true, |(s, _)| cos > s) {
                    best = Some((cos, i));
                }
            }
            match best {
                Some((_, i)) => {
                    let (_, sum, mean) = &mut clusters[i];
                    sum.iter_mut().zip(e).for_each(|(s, v)| *s += v);
                    let norm = sum.iter().map(|v| v * v).sum::<f32>().sqrt();
                    // Opposite unit vectors cannot both exceed tau > -1 against the same mean, so norm > 0.
                    mean.iter_mut().zip(sum.iter()).for_each(|(m, s)| *m = s / norm.max(f32::MIN_POSITIVE));
                }
                None => clusters.push((category, e.to_vec(), e.to_vec())),
            }
        }
    }
    clusters.into_iter().map(|(c, _, mean)| (c, mean)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn yaw(theta: f32) -> [f32; 4] {
        [0.0, (theta / 2.0).sin(), 0.0, (theta / 2.0).cos()]
    }

    /// A straight corridor walk along x, 0.25 m per frame, with embeddings that change with position.
    fn corridor(frames: usize) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        let positions = (0..frames).flat_map(|i| [0.25 * i as f32, 0.0, 0.0]).collect();
        let rotations = (0..frames).flat_map(|i| yaw(0.5 * i as f32)).collect();
        let embeddings = (0..frames).flat_map(|i| [1.0, (i as f32 * 0.3).sin(), (i as f32 * 0.3).cos()]).collect();
        (positions, rotations, embeddings)
    }

    #[test]
    fn corridor_gives_a_chain() {
        let (p, r, e) = corridor(41); // 10 m
        let tour = Tour { positions: &p, rotations: &r, embeddings: &e, dim: 3 };
        let g = build_graph(tour, None, BuildConfig::default(), BTreeMap::new()).unwrap();
        assert!(g.num_nodes() >= 6 && g.num_nodes() <= 11, "{} nodes", g.num_nodes());
        // A chain: every node has one or two neighbours, and the edge count is nodes - 1.
        assert_eq!(g.num_edges(), g.num_nodes() - 1);
        let kf = g.keyframe_offsets();
        assert!((0..g.num_nodes()).all(|n| kf[n + 1] - kf[n] <= 4 && kf[n + 1] > kf[n]));
    }

    #[test]
    fn one_frame_is_one_node_and_empty_is_an_error() {
        let tour = Tour { positions: &[0.0, 0.0, 0.0], rotations: &[0.0, 0.0, 0.0, 1.0], embeddings: &[1.0, 0.0], dim: 2 };
        let g = build_graph(tour, None, BuildConfig::default(), BTreeMap::new()).unwrap();
        assert_eq!((g.num_nodes(), g.num_edges()), (1, 0));
        let empty = Tour { positions: &[], rotations: &[], embeddings: &[], dim: 2 };
        assert!(build_graph(empty, None, BuildConfig::default(), BTreeMap::new()).is_err());
    }

    #[test]
    fn rejects_non_unit_quaternions() {
        let tour = Tour { positions: &[0.0; 3], rotations: &[0.0, 0.0, 0.0, 1.01], embeddings: &[1.0, 0.0], dim: 2 };
        let err = build_graph(tour, None, BuildConfig::default(), BTreeMap::new()).unwrap_err();
        assert!(err.to_string().contains("unit quaternion"), "{err}");
    }

    #[test]
    fn same_category_close_objects_merge() {
        let (p, r, e) = corridor(3);
        let tour = Tour { positions: &p, rotations: &r, embeddings: &e, dim: 3 };
        let rows = ObjectRows {
            frame: &[0, 1, 1, 2],
            category: &[7, 7, 8, 7],
            embedding: &[1.0, 0.0, 0.0, 0.99, 0.1, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        };
        let g = build_graph(tour, Some(rows), BuildConfig::default(), BTreeMap::new()).unwrap();
        assert_eq!(g.num_nodes(), 1);
        // Rows 0 and 1 merge (category 7, cos ~0.995); row 2 is another category; row 3 is orthogonal.
        assert_eq!(g.arrays().object_category, vec![7, 8, 7]);
    }

    #[test]
    fn rotation_spread_prefers_opposite_headings() {
        let rotations: Vec<f32> = [0.0f32, 0.1, 3.1, 1.5].iter().flat_map(|&t| yaw(t)).collect();
        assert_eq!(rotation_spread(&[0, 1, 2, 3], &rotations, 2), vec![0, 2]);
    }
}
