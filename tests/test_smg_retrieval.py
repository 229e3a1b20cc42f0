"""Hybrid retrieval through the Python face: the paper's formula (checked against a numpy reference), the
modes, batch = one-by-one, and bad queries."""

from __future__ import annotations

import numpy as np
import pytest

from mgnav.errors import InvalidInputError
from mgnav.smg import SmgConfig, SparseMemoryGraph

from test_smg_graph import DIM, loop_tour, objects_for


@pytest.fixture(scope="module")
def graph() -> SparseMemoryGraph:
    p, r, e = loop_tour(160, seed=3)
    return SparseMemoryGraph.build(p, r, e, objects=objects_for(len(p), seed=4), config=SmgConfig(top_k=6))


def reference_scores(g: SparseMemoryGraph, q, categories, embeddings, top_k):
    """The paper's formula in plain numpy: returns {node: final score} of the top-k keyframe candidates."""
    q = q / np.linalg.norm(q)
    sims = g.keyframes.astype(np.float64) @ q
    kf = np.full(g.num_nodes, -np.inf)
    np.maximum.at(kf, g.keyframe_node, sims)
    order = np.lexsort((np.arange(g.num_nodes), -kf))[:top_k]
    out = {}
    for n in order:
        if len(categories) == 0:
            out[int(n)] = kf[n]
            continue
        total = 0.0
        for c, o in zip(categories, embeddings):
            mask = (g.object_node == n) & (g.object_category == c)
            total += (g.objects[mask] @ (o / np.linalg.norm(o))).max() if mask.any() else 0.0
        out[int(n)] = 0.5 * (kf[n] + total / len(categories))
    return out


def test_hybrid_matches_the_formula(graph):
    rng = np.random.default_rng(0)
    for i in range(10):
        q = graph.keyframes[rng.integers(len(graph.keyframes))] + 0.3 * rng.standard_normal(DIM)
        cats = rng.integers(0, 4, i % 4)
        objs = rng.standard_normal((len(cats), DIM))
        loc = graph.localize(q, objects=(cats, objs))
        ref = reference_scores(graph, q, cats, objs, 6)
        assert set(loc.candidates.tolist()) == set(ref)
        for n, s in zip(loc.candidates, loc.candidate_scores):
            assert s == pytest.approx(ref[int(n)], abs=1e-5)
        assert loc.score == pytest.approx(max(ref.values()), abs=1e-5)
        assert (np.diff(loc.candidate_scores) <= 0).all()


def test_a_keyframe_retrieves_its_own_node(graph):
    hits = [graph.localize(graph.keyframes[k], mode="keyframe").node == graph.keyframe_node[k]
            for k in range(len(graph.keyframes))]
    assert all(hits)
    loc = graph.localize(graph.keyframes[0].astype(np.float64) * 7.0)  # float64 and any norm are fine
    assert loc.score == pytest.approx(1.0, abs=1e-5) and loc.node == graph.keyframe_node[0]


def test_objects_decide_between_similar_keyframes():
    # two nodes with identical keyframes; only the object of category 2 tells them apart
    positions = np.array([[0, 0, 0], [0.25, 0, 0], [2.0, 0, 0], [2.25, 0, 0]])
    rotations = np.tile([0, 0, 0, 1.0], (4, 1))
    embeddings = np.tile(np.eye(DIM)[0], (4, 1))
    special = np.eye(DIM)[5]
    from mgnav.smg import ObjectRows

    objects = ObjectRows(np.array([0, 2]), np.array([2, 2]), np.stack([np.eye(DIM)[4], special]))
    g = SparseMemoryGraph.build(positions, rotations, embeddings, objects=objects)
    far = g.nearest_node(np.array([2.0, 0, 0]))
    loc = g.localize(np.eye(DIM)[0], objects=(np.array([2]), special[None]))
    assert loc.node == far and loc.object_scores[0] == pytest.approx(1.0)
    assert g.localize(np.eye(DIM)[0], objects=(np.array([2]), special[None]), mode="object").node == far
    # without objects: hybrid equals keyframe mode, ties go to the lower node id
    plain = g.localize(np.eye(DIM)[0])
    assert plain.node == 0 and (plain.object_scores == 0).all()
    np.testing.assert_array_equal(plain.candidate_scores, plain.keyframe_scores)


def test_batch_equals_one_by_one(graph):
    rng = np.random.default_rng(5)
    queries = rng.standard_normal((7, DIM))
    objects = [None if i % 3 == 0 else (rng.integers(0, 4, i % 4 + 1), rng.standard_normal((i % 4 + 1, DIM)))
               for i in range(7)]
    for mode in ("hybrid", "keyframe", "object"):
        batch = graph.localize_batch(queries, objects, mode=mode, top_k=4)
        for q, o, b in zip(queries, objects, batch):
            single = graph.localize(q, objects=o, mode=mode, top_k=4)
            assert single.node == b.node
            np.testing.assert_array_equal(single.candidates, b.candidates)
            np.testing.assert_array_equal(single.candidate_scores, b.candidate_scores)
            np.testing.assert_array_equal(single.object_scores, b.object_scores)


def test_top_k_larger_than_the_graph(graph):
    loc = graph.localize(graph.keyframes[0], top_k=10_000)
    assert len(loc.candidates) == graph.num_nodes


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"embedding": np.ones(DIM + 1)}, rf"embedding must have shape \({DIM},\)"),
        ({"embedding": np.zeros(DIM)}, "zero norm"),
        ({"embedding": np.full(DIM, np.nan)}, "NaN"),
        ({"embedding": np.ones(DIM, np.int32)}, "float32 or float64"),
        ({"embedding": np.ones(DIM), "mode": "fancy"}, "mode must be one of"),
        ({"embedding": np.ones(DIM), "top_k": 0}, "top_k"),
        ({"embedding": np.ones(DIM), "objects": (np.array([1]), np.ones((1, 3)))}, "objects embeddings must have shape"),
        ({"embedding": np.ones(DIM), "objects": (np.array([1]), np.zeros((1, DIM)))}, "zero norm"),
        ({"embedding": np.ones(DIM), "objects": (np.array([-1]), np.ones((1, DIM)))}, "ids in"),
        ({"embedding": np.ones(DIM), "objects": np.ones((1, DIM))}, "pair"),
    ],
)
def test_bad_queries_are_rejected(graph, kwargs, message):
    with pytest.raises(InvalidInputError, match=message):
        graph.localize(**kwargs)


def test_bad_batches_are_rejected(graph):
    with pytest.raises(InvalidInputError, match="one entry per query"):
        graph.localize_batch(np.ones((3, DIM)), [None])
    with pytest.raises(InvalidInputError, match="embeddings must have shape"):
        graph.localize_batch(np.ones((3, DIM + 2)))
    with pytest.raises(InvalidInputError, match="query 1"):
        graph.localize_batch(np.stack([np.ones(DIM), np.zeros(DIM)]))
