//! Criterion benches of the core's hot paths: hybrid retrieval (200 and 20,000 nodes, with the bandwidth
//! reference of summing the same keyframe buffer), A* on a 100,000-node grid-like graph, FPS over 100,000 poses.
//! `cargo bench -p smg_core`.

use std::collections::BTreeMap;
use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use smg_core::build::farthest_point_sampling;
use smg_core::config::BuildConfig;
use smg_core::graph::{GraphArrays, SmgGraph};
use smg_core::plan::Planner;
use smg_core::kernels::sum;
use smg_core::retrieval::{localize_batch, Mode, Query, Retriever};

const DIM: usize = 384;
const KEYFRAMES: usize = 8;
const OBJECTS: usize = 16;
const CATEGORIES: u32 = 20;

/// A small deterministic generator (xorshift), so the benches need no extra dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    }
    fn vec(&mut self, n: usize) -> Vec<f32> {
        (0..n).map(|_| self.next()).collect()
    }
}

/// `nodes` nodes on a jittered square grid of 1 m pitch, joined to their right and lower neighbours.
fn grid_graph(nodes: usize, keyframes: usize, objects: usize, rng: &mut Rng) -> SmgGraph {
    let side = (nodes as f64).sqrt().ceil() as usize;
    let positions: Vec<f32> = (0..nodes)
        .flat_map(|i| [(i % side) as f32 + 0.2 * rng.next(), 0.0, (i / side) as f32 + 0.2 * rng.next()])
        .collect();
    let mut edges = Vec::new();
    for i in 0..nodes {
        if (i + 1) % side != 0 && i + 1 < nodes {
            edges.push([i as u32, i as u32 + 1]);
        }
        if i + side < nodes {
            edges.push([i as u32, (i + side) as u32]);
        }
    }
    let edge_lengths = edges
        .iter()
        .map(|[a, b]| {
            let (p, q) = (&positions[3 * *a as usize..][..3], &positions[3 * *b as usize..][..3]);
            ((p[0] - q[0]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
        })
        .collect();
    let arrays = GraphArrays {
        dim: DIM,
        keyframes: rng.vec(nodes * keyframes * DIM),
        keyframe_node: (0..nodes * keyframes).map(|k| (k / keyframes) as u32).collect(),
        keyframe_frame: (0..(nodes * keyframes) as u32).collect(),
        objects: rng.vec(nodes * objects * DIM),
        object_node: (0..nodes * objects).map(|k| (k / objects) as u32).collect(),
        object_category: (0..nodes * objects).map(|k| k as u32 % CATEGORIES).collect(),
        edge_blocked: vec![false; edges.len()],
        edges,
        edge_lengths,
        positions,
    };
    SmgGraph::from_arrays(arrays, BuildConfig::default(), BTreeMap::new()).expect("valid bench graph")
}

fn retrieval(c: &mut Criterion) {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let query = rng.vec(DIM);
    let categories: Vec<u32> = (0..5).map(|i| i * 3 % CATEGORIES).collect();
    let objects = rng.vec(5 * DIM);
    let q = Query { embedding: &query, object_categories: &categories, object_embeddings: &objects };
    let mut group = c.benchmark_group("retrieval");
    group.sample_size(20).measurement_time(Duration::from_secs(3)).warm_up_time(Duration::from_millis(500));
    for nodes in [200usize, 20_000] {
        let g = grid_graph(nodes, KEYFRAMES, if nodes > 1000 { 2 } else { OBJECTS }, &mut rng);
        let mut r = Retriever::new();
        let mut out = Vec::new();
        group.bench_function(format!("hybrid_{nodes}_nodes"), |b| {
            b.iter(|| r.localize_into(&g, black_box(&q), Mode::Hybrid, 5, &mut out).expect("valid query"))
        });
        group.bench_function(format!("keyframe_sum_{nodes}_nodes (bandwidth reference)"), |b| {
            b.iter(|| sum(black_box(&g.arrays().keyframes)))
        });
        if nodes > 1000 {
            let batch: Vec<Query> = (0..64).map(|_| q).collect();
            group.bench_function(format!("hybrid_batch64_{nodes}_nodes"), |b| {
                b.iter(|| localize_batch(&g, black_box(&batch), Mode::Hybrid, 5).expect("valid queries"))
            });
        }
    }
    group.finish();
}

fn astar(c: &mut Criterion) {
    let mut rng = Rng(7);
    let g = grid_graph(100_000, 1, 0, &mut rng);
    let mut planner = Planner::new();
    let mut group = c.benchmark_group("plan");
    group.sample_size(10).measurement_time(Duration::from_secs(3));
    group.bench_function("astar_100k_nodes_corner_to_corner", |b| {
        b.iter(|| planner.astar(&g, 0, g.num_nodes() - 1).expect("connected"))
    });
    group.finish();
}

fn fps(c: &mut Criterion) {
    let mut rng = Rng(11);
    // 100,000 poses over a 30 m x 30 m floor: about a thousand nodes at 1 m spacing.
    let poses: Vec<f32> = (0..100_000).flat_map(|_| [15.0 * rng.next(), 0.0, 15.0 * rng.next()]).collect();
    let mut group = c.benchmark_group("build");
    group.sample_size(10).measurement_time(Duration::from_secs(5));
    group.bench_function("fps_100k_poses", |b| b.iter(|| farthest_point_sampling(black_box(&poses), 1.0)));
    group.finish();
}

criterion_group!(benches, retrieval, astar, fps);
criterion_main!(benches);
