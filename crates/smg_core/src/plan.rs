//! Node-level path planning over the graph's edges (paper section 3.3.2): A* with the Euclidean distance between
//! node centres as heuristic, and Dijkstra as its reference. Blocked edges are skipped.
//!
//! The heuristic is admissible and consistent because every edge is at least as long as the straight line between
//! its nodes (the graph checks it when it is made), so A* returns a shortest path. A [`Planner`] keeps its search
//! buffers between calls and resets them lazily with a generation stamp, so a plan on a big graph touches only
//! the nodes it visits.

use crate::error::{CoreError, Result};
use crate::graph::SmgGraph;

/// Reusable A* / Dijkstra state.
#[derive(Debug, Default, Clone)]
pub struct Planner {
    nodes: Vec<NodeState>,
    /// This search's stamps are `2 * generation` (seen) and `2 * generation + 1` (settled).
    generation: u32,
    heap: MinHeap,
}

/// Search state of one node, kept together (24 bytes) so a relaxation touches one cache line. `cost`,
/// `heuristic` and `parent` are valid when `stamp` is this search's seen or settled stamp. The heuristic is
/// computed once per node, not once per push.
#[derive(Debug, Default, Clone, Copy)]
struct NodeState {
    cost: f64,
    heuristic: f64,
    parent: u32,
    stamp: u32,
}

impl Planner {
    pub fn new() -> Self {
        Self::default()
    }

    /// Shortest node path from `start` to `goal` (both included) by A*.
    pub fn astar(&mut self, graph: &SmgGraph, start: usize, goal: usize) -> Result<Vec<usize>> {
        let g = graph.position(goal.min(graph.num_nodes().saturating_sub(1)));
        self.search(graph, start, goal, |p| {
            let (dx, dy, dz) = ((p[0] - g[0]) as f64, (p[1] - g[1]) as f64, (p[2] - g[2]) as f64);
            (dx * dx + dy * dy + dz * dz).sqrt()
        })
    }

    /// Shortest node path by Dijkstra (A* with a zero heuristic); the reference the tests compare A* with.
    pub fn dijkstra(&mut self, graph: &SmgGraph, start: usize, goal: usize) -> Result<Vec<usize>> {
        self.search(graph, start, goal, |_| 0.0)
    }

    fn reset(&mut self, n: usize) {
        if self.nodes.len() != n {
            self.nodes = vec![NodeState::default(); n];
            self.generation = 0;
        }
        self.generation += 1;
        if self.generation >= 1 << 31 {
            // The stamps would wrap around and old ones could look current, so clear them once.
            self.nodes.iter_mut().for_each(|s| *s = NodeState::default());
            self.generation = 1;
        }
        self.heap.keys.clear();
    }

    fn search(
        &mut self,
        graph: &SmgGraph,
        start: usize,
        goal: usize,
        heuristic: impl Fn([f32; 3]) -> f64,
    ) -> Result<Vec<usize>> {
        graph.check_node(start, "start")?;
        graph.check_node(goal, "goal")?;
        self.reset(graph.num_nodes());
        let (seen, settled) = (2 * self.generation, 2 * self.generation + 1);
        let h = heuristic(graph.position(start));
        self.nodes[start] = NodeState { cost: 0.0, heuristic: h, parent: start as u32, stamp: seen };
        self.heap.push(h, start as u32);
        while let Some(node) = self.heap.pop() {
            let node = node as usize;
            if self.nodes[node].stamp == settled {
                continue; // a stale heap entry
            }
            if node == goal {
                return Ok(self.unwind(start, goal));
            }
            self.nodes[node].stamp = settled;
            let base = self.nodes[node].cost;
            for link in graph.links(node) {
                let state = &mut self.nodes[link.node as usize];
                // A blocked edge's link length is +inf: skipped without a lookup of its flag.
                if state.stamp == settled || link.length == f32::INFINITY {
                    continue;
                }
                let cost = base + link.length as f64;
                if state.stamp != seen {
                    let h = heuristic(graph.position(link.node as usize));
                    *state = NodeState { cost, heuristic: h, parent: node as u32, stamp: seen };
                    self.heap.push(cost + h, link.node);
                } else if cost < state.cost {
                    (state.cost, state.parent) = (cost, node as u32);
                    self.heap.push(cost + state.heuristic, link.node);
                }
            }
        }
        Err(CoreError::NoPath { start, goal })
    }

    fn unwind(&self, start: usize, goal: usize) -> Vec<usize> {
        let mut path = vec![goal];
        let mut node = goal;
        while node != start {
            node = self.nodes[node].parent as usize;
            path.push(node);
        }
        path.reverse();
        path
    }
}

/// A 4-ary min-heap of `(priority, node)` packed into one `u128` key, so a comparison is one integer compare
/// and a pop picks the least of four children without branches (`std`'s binary heap, with its unpredictable
/// branch per level, took half of a plan's time). Any exact priority queue pops the same sequence: by
/// priority (`f64::total_cmp` order), ties to the lower node id.
#[derive(Debug, Default, Clone)]
struct MinHeap {
    keys: Vec<u128>,
}

impl MinHeap {
    fn push(&mut self, priority: f64, node: u32) {
        let bits = priority.to_bits();
        // `total_cmp` order as unsigned order: flip every bit of a negative value, the sign bit of the others.
        let ordered = bits ^ ((((bits as i64) >> 63) as u64) | 1 << 63);
        let key = (ordered as u128) << 32 | node as u128;
        let mut i = self.keys.len();
        self.keys.push(key);
        while i > 0 {
            let parent = (i - 1) / 4;
            if key >= self.keys[parent] {
                break;
            }
            self.keys[i] = self.keys[parent];
            i = parent;
        }
        self.keys[i] = key;
    }

    fn pop(&mut self) -> Option<u32> {
        let top = *self.keys.first()?;
        let last = self.keys.pop()?;
        let keys = &mut self.keys[..];
        let n = keys.len();
        if n > 0 {
            // Move the hole at the root down along the least child until `last` fits in it. The least of four
            // is picked with index arithmetic the compiler turns into conditional moves.
            let mut i = 0;
            loop {
                let c = 4 * i + 1;
                let child = if c + 4 <= n {
                    let a = c + (keys[c + 1] < keys[c]) as usize;
                    let b = c + 2 + (keys[c + 3] < keys[c + 2]) as usize;
                    if keys[b] < keys[a] { b } else { a }
                } else if c < n {
                    (c + 1..n).fold(c, |m, j| if keys[j] < keys[m] { j } else { m })
                } else {
                    break;
                };
                if keys[child] >= last {
                    break;
                }
                keys[i] = keys[child];
                i = child;
            }
            keys[i] = last;
        }
        Some(top as u32)
    }
}

/// One-shot A* with fresh buffers.
pub fn astar(graph: &SmgGraph, start: usize, goal: usize) -> Result<Vec<usize>> {
    Planner::new().astar(graph, start, goal)
}

/// One-shot Dijkstra with fresh buffers.
pub fn dijkstra(graph: &SmgGraph, start: usize, goal: usize) -> Result<Vec<usize>> {
    Planner::new().dijkstra(graph, start, goal)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::BuildConfig;
    use crate::graph::GraphArrays;
    use std::collections::BTreeMap;

    /// A square 0-1-2-3 with a long diagonal 0-2, and an isolated node 4.
    fn square() -> SmgGraph {
        let arrays = GraphArrays {
            dim: 1,
            positions: vec![0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 5.0, 0.0, 5.0],
            keyframes: vec![1.0; 5],
            keyframe_node: vec![0, 1, 2, 3, 4],
            keyframe_frame: vec![0, 1, 2, 3, 4],
            edges: vec![[0, 1], [1, 2], [2, 3], [3, 0], [0, 2]],
            edge_lengths: vec![1.0, 1.0, 1.0, 1.0, 1.5],
            edge_blocked: vec![false; 5],
            ..Default::default()
        };
        SmgGraph::from_arrays(arrays, BuildConfig::default(), BTreeMap::new()).unwrap()
    }

    #[test]
    fn takes_the_diagonal_and_detours_when_blocked() {
        let mut g = square();
        assert_eq!(astar(&g, 0, 2).unwrap(), vec![0, 2]);
        g.set_blocked(0, 2, true).unwrap();
        let path = astar(&g, 0, 2).unwrap();
        assert_eq!(path.len(), 3);
        assert!((g.path_length(&path).unwrap() - 2.0).abs() < 1e-9);
        assert_eq!(astar(&g, 3, 3).unwrap(), vec![3]);
    }

    #[test]
    fn heap_pops_by_total_order_then_node() {
        // Interleaved pushes and pops against a sorted reference; negative values, both zeros and exact ties.
        let mut next = crate::test_rng::xorshift64(0x9E37_79B9_7F4A_7C15u64);
        let (mut heap, mut reference) = (MinHeap::default(), Vec::<(f64, u32)>::new());
        for round in 0..4000 {
            if next() % 3 != 0 || reference.is_empty() {
                let priority = match next() % 6 {
                    0 => -0.0,
                    1 => 0.0,
                    2 => -((next() % 7) as f64),
                    _ => (next() % 50) as f64 * 0.25 + 1e-9 * (round % 2) as f64,
                };
                let node = (next() % 9) as u32;
                heap.push(priority, node);
                reference.push((priority, node));
            } else {
                reference.sort_by(|a, b| b.0.total_cmp(&a.0).then(b.1.cmp(&a.1)));
                assert_eq!(heap.pop(), reference.pop().map(|(_, node)| node), "round {round}");
            }
        }
        reference.sort_by(|a, b| b.0.total_cmp(&a.0).then(b.1.cmp(&a.1)));
        while let Some((_, node)) = reference.pop() {
            assert_eq!(heap.pop(), Some(node));
        }
        assert_eq!(heap.pop(), None);
    }

    /// Nodes 0 and 1 apart by more than `f32::MAX` can express (their f32 squared distance overflows to inf),
    /// a short false edge between them, and a long honest way round through node 2.
    fn overflowing_arrays(false_length: f32) -> GraphArrays {
        let far = 2.0e19f32; // squared: 4e38 > f32::MAX
        GraphArrays {
            dim: 1,
            positions: vec![0.0, 0.0, 0.0, far, 0.0, 0.0, far / 2.0, far, 0.0, far, 1.0, 0.0],
            keyframes: vec![1.0; 4],
            keyframe_node: vec![0, 1, 2, 3],
            keyframe_frame: vec![0, 1, 2, 3],
            edges: vec![[0, 1], [0, 2], [2, 3], [1, 3]],
            edge_lengths: vec![false_length, 3.0e19, 3.0e19, 1.0],
            edge_blocked: vec![false; 4],
            ..Default::default()
        }
    }

    #[test]
    fn edges_shorter_than_an_overflowing_distance_are_refused() {
        // Before the check ran in f64, `inf - inf` (NaN) let this edge in, and A* (its heuristic already in
        // f64) then returned 0-2-3-1 where Dijkstra found the false 0-1.
        let err = SmgGraph::from_arrays(overflowing_arrays(1.0), BuildConfig::default(), BTreeMap::new()).unwrap_err();
        assert!(err.to_string().contains("edge 0 = (0, 1)"), "{err}");
        // An honest length (the f32 just above the true distance) is accepted, and A* agrees with Dijkstra.
        let true_length = (2.0e19f64 * 2.0e19f64).sqrt() as f32;
        let g = SmgGraph::from_arrays(overflowing_arrays(true_length), BuildConfig::default(), BTreeMap::new()).unwrap();
        for (s, e) in [(0, 1), (0, 3), (2, 1), (3, 0)] {
            let (a, d) = (astar(&g, s, e).unwrap(), dijkstra(&g, s, e).unwrap());
            let (la, ld) = (g.path_length(&a).unwrap(), g.path_length(&d).unwrap());
            assert!(la <= ld * (1.0 + 1e-6), "{s} -> {e}: A* {a:?} ({la}) vs Dijkstra {d:?} ({ld})");
        }
    }

    #[test]
    fn unreachable_and_out_of_range_are_typed_errors() {
        let g = square();
        assert_eq!(astar(&g, 0, 4), Err(CoreError::NoPath { start: 0, goal: 4 }));
        assert!(matches!(astar(&g, 0, 9), Err(CoreError::InvalidInput(_))));
        let mut p = Planner::new();
        for _ in 0..3 {
            assert_eq!(p.dijkstra(&g, 1, 3).unwrap().len(), 3); // reused buffers stay correct
        }
    }
}
