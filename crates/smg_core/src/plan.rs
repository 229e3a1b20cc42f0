//! Node-level path planning over the graph's edges (paper section 3.3.2): A* with the Euclidean distance between
//! node centres as heuristic, and Dijkstra as its reference. Blocked edges are skipped.
//!
//! The heuristic is admissible and consistent because every edge is at least as long as the straight line between
//! its nodes (the graph checks it when it is made), so A* returns a shortest path. A [`Planner`] keeps its search
//! buffers between calls and resets them lazily with a generation stamp, so a plan on a big graph touches only
//! the nodes it visits.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::error::{CoreError, Result};
use crate::graph::SmgGraph;

/// Reusable A* / Dijkstra state.
#[derive(Debug, Default, Clone)]
pub struct Planner {
    nodes: Vec<NodeState>,
    generation: u32,
    heap: BinaryHeap<Entry>,
}

/// Search state of one node, kept together so a relaxation touches one cache line. `cost` and `parent` are valid
/// when `seen == generation`; the node is settled when `closed == generation`.
#[derive(Debug, Default, Clone, Copy)]
struct NodeState {
    cost: f64,
    parent: u32,
    seen: u32,
    closed: u32,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Entry {
    priority: f64,
    node: u32,
}

impl Eq for Entry {}

impl Ord for Entry {
    // BinaryHeap is a max-heap: the smallest priority must compare greatest. Ties pop the lower node id first.
    fn cmp(&self, other: &Self) -> Ordering {
        other.priority.total_cmp(&self.priority).then_with(|| other.node.cmp(&self.node))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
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
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            // The stamp wrapped around: old stamps could look current, so clear them once.
            self.nodes.iter_mut().for_each(|s| *s = NodeState::default());
            self.generation = 1;
        }
        self.heap.clear();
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
        let generation = self.generation;
        self.nodes[start] = NodeState { cost: 0.0, parent: start as u32, seen: generation, closed: 0 };
        self.heap.push(Entry { priority: heuristic(graph.position(start)), node: start as u32 });
        while let Some(Entry { node, .. }) = self.heap.pop() {
            let node = node as usize;
            if self.nodes[node].closed == generation {
                continue; // a stale heap entry
            }
            if node == goal {
                return Ok(self.unwind(start, goal));
            }
            self.nodes[node].closed = generation;
            let base = self.nodes[node].cost;
            for &(next, edge) in graph.adjacent(node) {
                let (next, edge) = (next as usize, edge as usize);
                let state = &mut self.nodes[next];
                if state.closed == generation || graph.is_blocked(edge) {
                    continue;
                }
                let cost = base + graph.edge_length(edge) as f64;
                if state.seen != generation || cost < state.cost {
                    *state = NodeState { cost, parent: node as u32, seen: generation, closed: state.closed };
                    self.heap.push(Entry { priority: cost + heuristic(graph.position(next)), node: next as u32 });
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
    use crate::build::BuildConfig;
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
