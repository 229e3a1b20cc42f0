"""The core benchmark's baselines compute the same thing as the core (speed itself is never asserted)."""

from __future__ import annotations

import numpy as np

from mgnav.bench import core
from mgnav.smg import SmgConfig, SparseMemoryGraph, farthest_point_sampling


def test_numpy_hybrid_baseline_agrees_with_the_core():
    rng = np.random.default_rng(0)
    positions, rotations, embeddings, objects = core.clustered_tour(12, rng)
    g = SparseMemoryGraph.build(positions, rotations, embeddings, objects,
                                SmgConfig(keyframes=core.KEYFRAMES, keyframe_pool=core.KEYFRAMES))
    assert g.num_nodes == 12 and len(g.keyframes) == 12 * core.KEYFRAMES
    arrays = core.numpy_arrays(g)
    for i in range(5):
        q = embeddings[i * 9] + 0.3 * rng.standard_normal(core.DIM)
        cats = rng.integers(0, core.CATEGORIES, core.QUERY_OBJECTS)
        objs = rng.standard_normal((core.QUERY_OBJECTS, core.DIM))
        ours = g.localize(q, objects=(cats, objs))
        node, score = core.numpy_hybrid(arrays, q, cats, objs, 5)
        assert ours.node == node and abs(ours.score - score) < 1e-4


def test_numpy_fps_baseline_agrees_with_the_core():
    rng = np.random.default_rng(1)
    positions = (rng.uniform(-4, 4, (500, 3)) * [1, 0, 1]).astype(np.float32)
    assert farthest_point_sampling(positions, 1.0).tolist() == core.numpy_fps(positions, 1.0)


def test_grid_graph_corners_are_connected():
    rng = np.random.default_rng(2)
    positions, edges = core.grid_edges(400, rng, drop=0.5)
    g = SparseMemoryGraph.from_arrays(positions, np.ones((400, 1)), np.arange(400), edges=edges,
                                      config=SmgConfig(keyframes=1, keyframe_pool=1))
    path = g.plan(0, 399)
    assert g.path_length(path) == g.path_length(g.dijkstra(0, 399))
