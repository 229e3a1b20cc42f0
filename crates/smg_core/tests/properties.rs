//! Property tests of the graph invariants: sampling coverage, edge provenance, A* optimality, batch equality,
//! file round trips.

use std::collections::{BTreeMap, HashSet};

use proptest::prelude::*;
use smg_core::build::{build_graph, farthest_point_sampling, ObjectRows, Tour};
use smg_core::config::BuildConfig;
use smg_core::graph::{GraphArrays, SmgGraph};
use smg_core::io;
use smg_core::plan::{astar, dijkstra};
use smg_core::retrieval::{localize_batch, Mode, Query, Retriever};
use smg_core::CoreError;

const DIM: usize = 6;

/// A random walk tour: steps of at most 0.4 m on the floor, headings and embeddings from the seed values.
#[derive(Debug, Clone)]
struct RandomTour {
    positions: Vec<f32>,
    rotations: Vec<f32>,
    embeddings: Vec<f32>,
    object_frame: Vec<u32>,
    object_category: Vec<u32>,
    object_embedding: Vec<f32>,
}

fn random_tour() -> impl Strategy<Value = RandomTour> {
    (2usize..80).prop_flat_map(|t| {
        (
            prop::collection::vec((-0.4f32..0.4, -0.4f32..0.4, -3.2f32..3.2), t),
            prop::collection::vec(-1.0f32..1.0, t * DIM),
            prop::collection::vec((0..t as u32, 0u32..3, prop::collection::vec(-1.0f32..1.0, DIM)), 0..2 * t),
        )
            .prop_map(|(steps, mut embeddings, objects)| {
                let (mut x, mut z) = (0.0f32, 0.0f32);
                let mut positions = Vec::new();
                let mut rotations = Vec::new();
                for (dx, dz, yaw) in steps {
                    positions.extend([x, 0.0, z]);
                    rotations.extend([0.0, (yaw / 2.0).sin(), 0.0, (yaw / 2.0).cos()]);
                    x += dx;
                    z += dz;
                }
                // No zero rows: a bias on the first coordinate.
                embeddings.iter_mut().step_by(DIM).for_each(|v| *v += 2.0);
                let mut object_frame = Vec::new();
                let mut object_category = Vec::new();
                let mut object_embedding = Vec::new();
                for (f, c, mut e) in objects {
                    e[0] += 2.0;
                    object_frame.push(f);
                    object_category.push(c);
                    object_embedding.extend(e);
                }
                RandomTour { positions, rotations, embeddings, object_frame, object_category, object_embedding }
            })
    })
}

fn config() -> impl Strategy<Value = BuildConfig> {
    (0.3f32..2.0, 0.2f32..1.5, 1usize..5, 0usize..4).prop_map(|(spacing, radius, keyframes, extra)| BuildConfig {
        spacing,
        radius,
        keyframes,
        keyframe_pool: keyframes + extra,
        ..BuildConfig::default()
    })
}

fn build(t: &RandomTour, config: BuildConfig) -> SmgGraph {
    let tour = Tour { positions: &t.positions, rotations: &t.rotations, embeddings: &t.embeddings, dim: DIM };
    let objects = ObjectRows { frame: &t.object_frame, category: &t.object_category, embedding: &t.object_embedding };
    build_graph(tour, Some(objects), config, BTreeMap::new()).expect("valid random tour")
}

fn dist(a: &[f32], b: &[f32]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Naive reference of hybrid retrieval, written from the formula (f64, no shared code with the core).
fn naive_hybrid(g: &SmgGraph, q: &[f32], cats: &[u32], objs: &[f32], top_k: usize) -> Vec<(u32, f64)> {
    let a = g.arrays();
    let unit = |v: &[f32]| {
        let n = v.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
        v.iter().map(|x| *x as f64 / n).collect::<Vec<f64>>()
    };
    let cos = |row: &[f32], u: &[f64]| row.iter().zip(u).map(|(x, y)| *x as f64 * y).sum::<f64>();
    let qu = unit(q);
    let mut kf = vec![f64::NEG_INFINITY; g.num_nodes()];
    for (row, &n) in a.keyframes.chunks(DIM).zip(&a.keyframe_node) {
        kf[n as usize] = kf[n as usize].max(cos(row, &qu));
    }
    let mut order: Vec<usize> = (0..g.num_nodes()).collect();
    order.sort_by(|&x, &y| kf[y].partial_cmp(&kf[x]).unwrap().then(x.cmp(&y)));
    order.truncate(top_k);
    let mut out: Vec<(u32, f64)> = order
        .iter()
        .map(|&n| {
            if cats.is_empty() {
                return (n as u32, kf[n]);
            }
            let mut total = 0.0;
            for (c, o) in cats.iter().zip(objs.chunks(DIM)) {
                let ou = unit(o);
                let best = (0..a.object_node.len())
                    .filter(|&j| a.object_node[j] as usize == n && a.object_category[j] == *c)
                    .map(|j| cos(&a.objects[j * DIM..(j + 1) * DIM], &ou))
                    .fold(None, |b: Option<f64>, s| Some(b.map_or(s, |b| b.max(s))));
                total += best.unwrap_or(0.0);
            }
            (n as u32, 0.5 * (kf[n] + total / cats.len() as f64))
        })
        .collect();
    out.sort_by(|x, y| y.1.partial_cmp(&x.1).unwrap());
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, .. ProptestConfig::default() })]

    #[test]
    fn every_frame_is_within_spacing_of_a_node(t in random_tour(), spacing in 0.2f32..2.0) {
        let centres = farthest_point_sampling(&t.positions, spacing).unwrap();
        for p in t.positions.chunks(3) {
            let near = centres.iter().map(|&c| dist(p, &t.positions[3 * c..3 * c + 3])).fold(f32::INFINITY, f32::min);
            prop_assert!(near <= spacing * (1.0 + 1e-5));
        }
        // Centres are pairwise farther apart than the spacing (each was the farthest frame when picked).
        for (i, &a) in centres.iter().enumerate() {
            for &b in &centres[..i] {
                prop_assert!(dist(&t.positions[3 * a..3 * a + 3], &t.positions[3 * b..3 * b + 3]) > spacing * (1.0 - 1e-5));
            }
        }
    }

    #[test]
    fn edges_join_only_nodes_visited_consecutively(t in random_tour(), cfg in config()) {
        let g = build(&t, cfg);
        let a = g.arrays();
        // Recompute each frame's nearest node by brute force; every edge must appear as a consecutive pair.
        let nearest: Vec<usize> = t.positions.chunks(3).map(|p| {
            let mut best = (f32::INFINITY, 0);
            for (n, c) in a.positions.chunks(3).enumerate() {
                let d = dist(p, c);
                if d < best.0 { best = (d, n); }
            }
            best.1
        }).collect();
        let visited: HashSet<[u32; 2]> = nearest.windows(2).filter(|w| w[0] != w[1])
            .map(|w| [w[0].min(w[1]) as u32, w[0].max(w[1]) as u32]).collect();
        let edges: HashSet<[u32; 2]> = a.edges.iter().copied().collect();
        prop_assert_eq!(edges, visited);
        for (e, len) in a.edges.iter().zip(&a.edge_lengths) {
            let (p, q) = (&a.positions[3 * e[0] as usize..][..3], &a.positions[3 * e[1] as usize..][..3]);
            prop_assert!((dist(p, q) - len).abs() < 1e-5);
        }
        // The tour is one connected walk, so the graph is connected.
        for n in 1..g.num_nodes() {
            prop_assert!(astar(&g, 0, n).is_ok());
        }
    }

    #[test]
    fn keyframes_come_from_the_region(t in random_tour(), cfg in config()) {
        let g = build(&t, cfg);
        let a = g.arrays();
        for (&n, &f) in a.keyframe_node.iter().zip(&a.keyframe_frame) {
            let d = dist(&a.positions[3 * n as usize..][..3], &t.positions[3 * f as usize..][..3]);
            prop_assert!(d <= cfg.radius * (1.0 + 1e-5));
        }
        let offsets = g.keyframe_offsets();
        for n in 0..g.num_nodes() {
            prop_assert!(offsets[n + 1] - offsets[n] >= 1 && offsets[n + 1] - offsets[n] <= cfg.keyframes);
        }
    }

    #[test]
    fn astar_cost_equals_dijkstra(t in random_tour(), cfg in config(), block in prop::collection::vec(any::<prop::sample::Index>(), 0..4)) {
        let mut g = build(&t, cfg);
        let edges = g.arrays().edges.clone();
        if !edges.is_empty() {
            for b in block {
                let [x, y] = edges[b.index(edges.len())];
                g.set_blocked(x as usize, y as usize, true).unwrap();
            }
        }
        let n = g.num_nodes();
        for s in 0..n.min(4) {
            for goal in 0..n {
                match (astar(&g, s, goal), dijkstra(&g, s, goal)) {
                    (Ok(p), Ok(q)) => {
                        let (lp, lq) = (g.path_length(&p).unwrap(), g.path_length(&q).unwrap());
                        prop_assert!((lp - lq).abs() <= 1e-6 * (1.0 + lq), "{} vs {}", lp, lq);
                        prop_assert_eq!((p[0], *p.last().unwrap()), (s, goal));
                        for w in p.windows(2) {
                            let e = g.find_edge(w[0], w[1]).unwrap();
                            prop_assert!(!g.is_blocked(e));
                        }
                    }
                    (Err(CoreError::NoPath { .. }), Err(CoreError::NoPath { .. })) => {}
                    (x, y) => prop_assert!(false, "A* {:?} vs Dijkstra {:?}", x, y),
                }
            }
        }
    }

    #[test]
    fn batch_equals_single_and_the_naive_reference(
        t in random_tour(), cfg in config(),
        queries in prop::collection::vec((prop::collection::vec(-1.0f32..1.0, DIM), prop::collection::vec((0u32..3, prop::collection::vec(-1.0f32..1.0, DIM)), 0..4)), 1..6),
        top_k in 1usize..6,
    ) {
        let g = build(&t, cfg);
        let owned: Vec<(Vec<f32>, Vec<u32>, Vec<f32>)> = queries.into_iter().map(|(mut e, objs)| {
            e[0] += 2.0;
            let cats = objs.iter().map(|(c, _)| *c).collect();
            let embs = objs.into_iter().flat_map(|(_, mut o)| { o[0] += 2.0; o }).collect();
            (e, cats, embs)
        }).collect();
        let qs: Vec<Query> = owned.iter().map(|(e, c, o)| Query { embedding: e, object_categories: c, object_embeddings: o }).collect();
        for mode in [Mode::Hybrid, Mode::Keyframe, Mode::Object] {
            let batch = localize_batch(&g, &qs, mode, top_k).unwrap();
            let mut r = Retriever::new();
            for (q, b) in qs.iter().zip(&batch) {
                prop_assert_eq!(&r.localize(&g, q, mode, top_k).unwrap(), b);
            }
        }
        let mut r = Retriever::new();
        for (q, (e, c, o)) in qs.iter().zip(&owned) {
            let ours = r.localize(&g, q, Mode::Hybrid, top_k).unwrap();
            let reference = naive_hybrid(&g, e, c, o, top_k);
            prop_assert_eq!(ours.len(), reference.len());
            for (x, y) in ours.iter().zip(&reference) {
                prop_assert!((x.score as f64 - y.1).abs() < 1e-4, "{:?} vs {:?}", x, y);
            }
            // The winner is a node with the best reference score (up to float noise).
            prop_assert!((ours[0].score as f64 - reference[0].1).abs() < 1e-4);
        }
    }

    #[test]
    fn save_load_round_trip(t in random_tour(), cfg in config(), key in "[a-z]{1,8}", value in "\\PC{0,12}") {
        let mut g = build(&t, cfg);
        g.metadata_mut().insert(key, value);
        if let Some(&[x, y]) = g.arrays().edges.first() {
            g.set_blocked(x as usize, y as usize, true).unwrap();
        }
        let back = io::from_bytes(&io::to_bytes(&g).unwrap()).unwrap();
        prop_assert_eq!(back.arrays(), g.arrays());
        prop_assert_eq!(back.metadata(), g.metadata());
        prop_assert_eq!(back.config(), g.config());
    }
}

#[test]
fn graph_from_foreign_arrays_is_validated() {
    let arrays = GraphArrays {
        dim: 2,
        positions: vec![0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
        keyframes: vec![1.0, 0.0, 0.0, 1.0],
        keyframe_node: vec![1, 0],
        keyframe_frame: vec![0, 1],
        ..Default::default()
    };
    let err = SmgGraph::from_arrays(arrays, BuildConfig::default(), BTreeMap::new()).unwrap_err();
    assert!(err.to_string().contains("grouped by node"), "{err}");
}
