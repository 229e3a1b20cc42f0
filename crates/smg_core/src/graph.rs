//! The Sparse Spatial Memory Graph data model (paper section 3.2).
//!
//! A node is `(P, F, O)`: a 3-D centre, its keyframe embeddings and its merged object embeddings. Everything
//! is stored contiguously, grouped by node, so retrieval streams one flat `f32` buffer:
//!
//! - `positions`   `(N, 3)`: node centres;
//! - `keyframes`   `(K, C)`: L2-normalised keyframe embeddings, rows of node `n` at
//!   `keyframe_offsets[n]..keyframe_offsets[n + 1]`, with `keyframe_node (K,)` and `keyframe_frame (K,)` (the
//!   tour frame each keyframe came from, so a viewer can show its image);
//! - `objects`     `(M, C)`: L2-normalised object embeddings with `object_node (M,)`, `object_category (M,)`;
//! - undirected edges `(a, b)` with `a < b`, a length each, and a blocked flag the agent can toggle.
//!
//! Embeddings are normalised once, when the graph is made, so every score later is a plain dot product.

use std::collections::{BTreeMap, HashMap};

use crate::codes::KeyframeCodes;
use crate::config::BuildConfig;
use crate::error::Result;
use crate::invalid;
use crate::rows::{normalise_rows, row_norm, squared_distance};
use crate::alloc::{try_filled, try_with_capacity};

/// Norm tolerance when a graph is made from already-normalised rows (a loaded file).
const NORMALISED_TOLERANCE: f32 = 1e-3;
/// Slack on "edge length >= straight-line distance" (f32 rounding of stored lengths).
const EDGE_LENGTH_SLACK: f32 = 1e-4;

/// The flat arrays a graph is made of: what `build` produces and what a graph file stores.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GraphArrays {
    /// Embedding width `C`.
    pub dim: usize,
    /// `(N, 3)` row-major node centres.
    pub positions: Vec<f32>,
    /// `(K, C)` keyframe embeddings, grouped by node (node ids non-decreasing).
    pub keyframes: Vec<f32>,
    pub keyframe_node: Vec<u32>,
    pub keyframe_frame: Vec<u32>,
    /// `(M, C)` object embeddings, grouped by node (node ids non-decreasing).
    pub objects: Vec<f32>,
    pub object_node: Vec<u32>,
    pub object_category: Vec<u32>,
    /// `(E, 2)` node pairs; stored with the smaller id first after validation.
    pub edges: Vec<[u32; 2]>,
    pub edge_lengths: Vec<f32>,
    pub edge_blocked: Vec<bool>,
}

/// One adjacency entry as the planner reads it: the neighbour and the edge's length, `+inf` while the edge is
/// blocked (kept in step by [`SmgGraph::set_blocked`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    pub node: u32,
    pub length: f32,
}

/// The graph: validated arrays plus the indexes derived from them (per-node offsets, adjacency, edge lookup).
#[derive(Debug, Clone)]
pub struct SmgGraph {
    arrays: GraphArrays,
    keyframe_offsets: Vec<usize>,
    object_offsets: Vec<usize>,
    /// CSR adjacency: neighbours of node `n` are `adjacency[adjacency_offsets[n]..adjacency_offsets[n + 1]]`,
    /// each as `(neighbour, edge index)`.
    adjacency_offsets: Vec<usize>,
    adjacency: Vec<(u32, u32)>,
    /// The same entries as the planner reads them (`Link`), so a relaxation touches one array.
    links: Vec<Link>,
    edge_index: HashMap<(u32, u32), u32>,
    /// 8-bit copy of `keyframes` for retrieval's coarse pass; derived here, never stored in a file.
    keyframe_codes: KeyframeCodes,
    config: BuildConfig,
    metadata: BTreeMap<String, String>,
}

impl SmgGraph {
    /// Makes a graph from raw arrays: validates them and L2-normalises every embedding row.
    pub fn from_arrays(
        mut arrays: GraphArrays,
        config: BuildConfig,
        metadata: BTreeMap<String, String>,
    ) -> Result<Self> {
        normalise_rows(&mut arrays.keyframes, arrays.dim, "keyframes")?;
        normalise_rows(&mut arrays.objects, arrays.dim, "objects")?;
        Self::from_normalised(arrays, config, metadata)
    }

    /// Makes a graph from arrays whose embeddings are already unit rows (a graph file): checks the norms instead
    /// of renormalising, so a save / load round trip is bit-exact.
    pub fn from_normalised(
        arrays: GraphArrays,
        config: BuildConfig,
        metadata: BTreeMap<String, String>,
    ) -> Result<Self> {
        config.validate()?;
        let mut arrays = arrays;
        validate_shapes(&arrays)?;
        check_unit_rows(&arrays.keyframes, arrays.dim, "keyframes")?;
        check_unit_rows(&arrays.objects, arrays.dim, "objects")?;
        let n = arrays.positions.len() / 3;
        let keyframe_offsets = group_offsets(&arrays.keyframe_node, n, "keyframe_node")?;
        let object_offsets = group_offsets(&arrays.object_node, n, "object_node")?;
        if let Some(empty) = (0..n).find(|&i| keyframe_offsets[i] == keyframe_offsets[i + 1]) {
            return Err(invalid!("node {empty} has no keyframe; every node needs at least one to be retrieved"));
        }
        let edge_index = canonical_edges(&mut arrays, n)?;
        let (adjacency_offsets, adjacency) = build_adjacency(&arrays.edges, n)?;
        let mut links = try_with_capacity(adjacency.len(), "the adjacency")?;
        links.extend(adjacency.iter().map(|&(node, e)| Link { node, length: link_length(&arrays, e as usize) }));
        let keyframe_codes = KeyframeCodes::new(&arrays.keyframes, arrays.dim)?;
        Ok(Self {
            arrays,
            keyframe_offsets,
            object_offsets,
            adjacency_offsets,
            adjacency,
            links,
            edge_index,
            keyframe_codes,
            config,
            metadata,
        })
    }

    pub fn arrays(&self) -> &GraphArrays {
        &self.arrays
    }
    pub fn config(&self) -> &BuildConfig {
        &self.config
    }
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }
    pub fn metadata_mut(&mut self) -> &mut BTreeMap<String, String> {
        &mut self.metadata
    }
    pub fn num_nodes(&self) -> usize {
        self.arrays.positions.len() / 3
    }
    pub fn num_edges(&self) -> usize {
        self.arrays.edges.len()
    }
    pub fn dim(&self) -> usize {
        self.arrays.dim
    }
    pub fn position(&self, node: usize) -> [f32; 3] {
        let p = &self.arrays.positions[3 * node..3 * node + 3];
        [p[0], p[1], p[2]]
    }
    pub fn keyframe_offsets(&self) -> &[usize] {
        &self.keyframe_offsets
    }
    pub fn object_offsets(&self) -> &[usize] {
        &self.object_offsets
    }
    pub(crate) fn keyframe_codes(&self) -> &KeyframeCodes {
        &self.keyframe_codes
    }

    /// `(neighbour, edge index)` pairs of `node`, blocked edges included.
    pub fn adjacent(&self, node: usize) -> &[(u32, u32)] {
        &self.adjacency[self.adjacency_offsets[node]..self.adjacency_offsets[node + 1]]
    }

    /// Neighbours of `node` with their edge lengths (`+inf` for a blocked edge), in the order of
    /// [`SmgGraph::adjacent`].
    pub fn links(&self, node: usize) -> &[Link] {
        &self.links[self.adjacency_offsets[node]..self.adjacency_offsets[node + 1]]
    }

    pub fn edge_length(&self, edge: usize) -> f32 {
        self.arrays.edge_lengths[edge]
    }
    pub fn is_blocked(&self, edge: usize) -> bool {
        self.arrays.edge_blocked[edge]
    }

    /// Errors unless `node` is a valid node id; `what` names the argument in the message.
    pub fn check_node(&self, node: usize, what: &str) -> Result<()> {
        if node < self.num_nodes() {
            Ok(())
        } else {
            Err(invalid!("{what} = {node} is out of range: the graph has {} nodes (ids 0..{})", self.num_nodes(), self.num_nodes()))
        }
    }

    /// Index of the edge joining `a` and `b`, in either order.
    pub fn find_edge(&self, a: usize, b: usize) -> Result<usize> {
        self.check_node(a, "a")?;
        self.check_node(b, "b")?;
        let key = (a.min(b) as u32, a.max(b) as u32);
        self.edge_index
            .get(&key)
            .map(|&e| e as usize)
            .ok_or_else(|| invalid!("there is no edge between nodes {a} and {b}"))
    }

    /// Marks the edge `a`-`b` as blocked (or clears it); planning skips blocked edges.
    pub fn set_blocked(&mut self, a: usize, b: usize, blocked: bool) -> Result<()> {
        let e = self.find_edge(a, b)?;
        self.arrays.edge_blocked[e] = blocked;
        let length = link_length(&self.arrays, e);
        for node in [a, b] {
            for i in self.adjacency_offsets[node]..self.adjacency_offsets[node + 1] {
                if self.adjacency[i].1 as usize == e {
                    self.links[i].length = length;
                }
            }
        }
        Ok(())
    }

    /// The blocked edges, each as `(a, b)` with `a < b`.
    pub fn blocked_edges(&self) -> Vec<[u32; 2]> {
        self.arrays.edges.iter().zip(&self.arrays.edge_blocked).filter(|(_, &b)| b).map(|(e, _)| *e).collect()
    }

    /// Neighbours of `node` over unblocked edges, ascending.
    pub fn neighbors(&self, node: usize) -> Result<Vec<usize>> {
        self.check_node(node, "node")?;
        let mut out: Vec<usize> =
            self.adjacent(node).iter().filter(|(_, e)| !self.is_blocked(*e as usize)).map(|(m, _)| *m as usize).collect();
        out.sort_unstable();
        Ok(out)
    }

    /// The node whose centre is closest (Euclidean) to `position`; ties go to the lower id.
    pub fn nearest_node(&self, position: [f32; 3]) -> Result<usize> {
        if position.iter().any(|v| !v.is_finite()) {
            return Err(invalid!("position must be finite, got {position:?}"));
        }
        let mut best = (f32::INFINITY, 0usize);
        for (i, p) in self.arrays.positions.chunks_exact(3).enumerate() {
            let d = squared_distance(p, &position);
            if d < best.0 {
                best = (d, i);
            }
        }
        Ok(best.1)
    }

    /// Sum of the edge lengths along `path` (consecutive nodes must be joined by an edge).
    pub fn path_length(&self, path: &[usize]) -> Result<f64> {
        for (i, &n) in path.iter().enumerate() {
            self.check_node(n, &format!("path[{i}]"))?;
        }
        path.windows(2).map(|w| self.find_edge(w[0], w[1]).map(|e| self.edge_length(e) as f64)).sum()
    }

    /// Bytes the graph's arrays take per node (embeddings, positions, ids, edges), the memory-footprint figure.
    pub fn bytes_per_node(&self) -> f64 {
        let a = &self.arrays;
        let bytes = 4 * (a.positions.len() + a.keyframes.len() + a.objects.len())
            + 4 * (a.keyframe_node.len() + a.keyframe_frame.len() + a.object_node.len() + a.object_category.len())
            + a.edges.len() * (8 + 4 + 1);
        bytes as f64 / self.num_nodes().max(1) as f64
    }
}

/// Euclidean distance in f64, exact enough for any two finite f32 points (no overflow).
fn distance(a: [f32; 3], b: [f32; 3]) -> f64 {
    a.iter().zip(&b).map(|(x, y)| (*x as f64 - *y as f64).powi(2)).sum::<f64>().sqrt()
}

fn check_unit_rows(rows: &[f32], dim: usize, what: &str) -> Result<()> {
    for (i, row) in rows.chunks_exact(dim).enumerate() {
        let norm = row_norm(row, what, i)?;
        if (norm - 1.0).abs() > NORMALISED_TOLERANCE as f64 {
            return Err(invalid!("{what} row {i} has norm {norm}, expected a unit vector"));
        }
    }
    Ok(())
}

fn validate_shapes(a: &GraphArrays) -> Result<()> {
    if a.dim == 0 {
        return Err(invalid!("embedding width must be positive, got 0"));
    }
    if a.positions.is_empty() || a.positions.len() % 3 != 0 {
        return Err(invalid!("positions must be a non-empty (N, 3) array, got {} values", a.positions.len()));
    }
    if let Some(bad) = a.positions.iter().find(|v| !v.is_finite()) {
        return Err(invalid!("positions must be finite, got {bad}"));
    }
    let rows = |len: usize, what: &str| -> Result<usize> {
        if len % a.dim != 0 {
            return Err(invalid!("{what} has {len} values, not a multiple of the embedding width {}", a.dim));
        }
        Ok(len / a.dim)
    };
    let k = rows(a.keyframes.len(), "keyframes")?;
    let m = rows(a.objects.len(), "objects")?;
    for (len, what) in [(a.keyframe_node.len(), "keyframe_node"), (a.keyframe_frame.len(), "keyframe_frame")] {
        if len != k {
            return Err(invalid!("{what} has {len} entries, expected one per keyframe ({k})"));
        }
    }
    for (len, what) in [(a.object_node.len(), "object_node"), (a.object_category.len(), "object_category")] {
        if len != m {
            return Err(invalid!("{what} has {len} entries, expected one per object ({m})"));
        }
    }
    let e = a.edges.len();
    for (len, what) in [(a.edge_lengths.len(), "edge_lengths"), (a.edge_blocked.len(), "edge_blocked")] {
        if len != e {
            return Err(invalid!("{what} has {len} entries, expected one per edge ({e})"));
        }
    }
    Ok(())
}

/// Per-node offsets of rows grouped by node; the node ids must be in range and non-decreasing.
fn group_offsets(node_of_row: &[u32], n: usize, what: &str) -> Result<Vec<usize>> {
    let mut offsets = try_filled(n + 1, 0usize, what)?;
    let mut previous = 0u32;
    for (i, &node) in node_of_row.iter().enumerate() {
        if node as usize >= n {
            return Err(invalid!("{what}[{i}] = {node} is out of range: the graph has {n} nodes"));
        }
        if node < previous {
            return Err(invalid!("{what} must be grouped by node (non-decreasing), but [{i}] = {node} follows {previous}"));
        }
        previous = node;
        offsets[node as usize + 1] += 1;
    }
    for i in 0..n {
        offsets[i + 1] += offsets[i];
    }
    Ok(offsets)
}

/// Puts every edge in `(small, large)` order and checks ids, lengths and duplicates; returns the lookup table.
fn canonical_edges(a: &mut GraphArrays, n: usize) -> Result<HashMap<(u32, u32), u32>> {
    let mut index = HashMap::new();
    index.try_reserve(a.edges.len()).map_err(|_| crate::error::CoreError::OutOfMemory(format!("cannot allocate the index of {} edges", a.edges.len())))?;
    for (i, edge) in a.edges.iter_mut().enumerate() {
        let [x, y] = *edge;
        if x as usize >= n || y as usize >= n {
            return Err(invalid!("edge {i} = ({x}, {y}) names a node out of range: the graph has {n} nodes"));
        }
        if x == y {
            return Err(invalid!("edge {i} = ({x}, {y}) is a self-loop"));
        }
        *edge = [x.min(y), x.max(y)];
        let length = a.edge_lengths[i];
        // In f64: the f32 square of two finite far-apart centres can overflow to inf, and `inf - inf` (NaN)
        // would pass any comparison. A length shorter than the true distance would make A*'s heuristic
        // inadmissible and its paths not the shortest.
        let straight = distance(pos(&a.positions, x), pos(&a.positions, y));
        let floor = straight - EDGE_LENGTH_SLACK as f64 * (1.0 + straight);
        if !(length.is_finite() && length as f64 >= floor) {
            return Err(invalid!(
                "edge {i} = ({x}, {y}) has length {length}, expected a finite value >= the straight-line \
                 distance {straight} of its nodes (A*'s heuristic relies on it)"
            ));
        }
        if index.insert((edge[0], edge[1]), i as u32).is_some() {
            return Err(invalid!("edge {i} = ({x}, {y}) is listed twice"));
        }
    }
    Ok(index)
}

fn pos(positions: &[f32], node: u32) -> [f32; 3] {
    let p = &positions[3 * node as usize..3 * node as usize + 3];
    [p[0], p[1], p[2]]
}

/// What a [`Link`] of edge `e` holds as its length: `+inf` while blocked, so the planner needs no flag lookup.
fn link_length(a: &GraphArrays, e: usize) -> f32 {
    if a.edge_blocked[e] {
        f32::INFINITY
    } else {
        a.edge_lengths[e]
    }
}

fn build_adjacency(edges: &[[u32; 2]], n: usize) -> Result<(Vec<usize>, Vec<(u32, u32)>)> {
    let mut offsets = try_filled(n + 1, 0usize, "the adjacency")?;
    for [a, b] in edges {
        offsets[*a as usize + 1] += 1;
        offsets[*b as usize + 1] += 1;
    }
    for i in 0..n {
        offsets[i + 1] += offsets[i];
    }
    let mut fill = offsets.clone();
    let mut adjacency = try_filled(offsets[n], (0u32, 0u32), "the adjacency")?;
    for (e, [a, b]) in edges.iter().enumerate() {
        adjacency[fill[*a as usize]] = (*b, e as u32);
        fill[*a as usize] += 1;
        adjacency[fill[*b as usize]] = (*a, e as u32);
        fill[*b as usize] += 1;
    }
    Ok((offsets, adjacency))
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn line_graph(n: usize) -> SmgGraph {
        let arrays = GraphArrays {
            dim: 2,
            positions: (0..n).flat_map(|i| [i as f32, 0.0, 0.0]).collect(),
            keyframes: (0..n).flat_map(|i| [1.0 + i as f32, 1.0]).collect(),
            keyframe_node: (0..n as u32).collect(),
            keyframe_frame: (0..n as u32).collect(),
            edges: (1..n as u32).map(|i| [i, i - 1]).collect(),
            edge_lengths: vec![1.0; n - 1],
            edge_blocked: vec![false; n - 1],
            ..Default::default()
        };
        SmgGraph::from_arrays(arrays, BuildConfig::default(), BTreeMap::new()).unwrap()
    }

    #[test]
    fn edges_are_canonical_and_keyframes_unit() {
        let g = line_graph(4);
        assert_eq!(g.arrays().edges[0], [0, 1]);
        for row in g.arrays().keyframes.chunks(2) {
            assert!(((row[0] * row[0] + row[1] * row[1]) - 1.0).abs() < 1e-6);
        }
        assert_eq!(g.neighbors(1).unwrap(), vec![0, 2]);
    }

    #[test]
    fn blocking_hides_neighbours() {
        let mut g = line_graph(3);
        g.set_blocked(2, 1, true).unwrap();
        assert_eq!(g.neighbors(1).unwrap(), vec![0]);
        assert_eq!(g.blocked_edges(), vec![[1, 2]]);
        assert!(g.set_blocked(0, 2, true).is_err());
        // The planner's links follow the flag, from both ends.
        let length = |g: &SmgGraph, a: usize, b: u32| g.links(a).iter().find(|l| l.node == b).unwrap().length;
        assert_eq!((length(&g, 1, 2), length(&g, 2, 1), length(&g, 1, 0)), (f32::INFINITY, f32::INFINITY, 1.0));
        g.set_blocked(1, 2, false).unwrap();
        assert_eq!((length(&g, 1, 2), length(&g, 2, 1)), (1.0, 1.0));
    }

    #[test]
    fn rejects_short_edges_and_missing_keyframes() {
        let g = line_graph(3);
        let mut a = g.arrays().clone();
        a.edge_lengths[0] = 0.5;
        assert!(SmgGraph::from_arrays(a, BuildConfig::default(), BTreeMap::new()).is_err());
        let mut a = g.arrays().clone();
        a.keyframe_node[2] = 1;
        let err = SmgGraph::from_arrays(a, BuildConfig::default(), BTreeMap::new()).unwrap_err();
        assert!(err.to_string().contains("node 2 has no keyframe"), "{err}");
    }
}
