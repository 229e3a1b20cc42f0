"""The graph through its Python face: build, read access, planning, edges, files, and every bad input."""

from __future__ import annotations

import numpy as np
import pytest
import safetensors.numpy

from mgnav import _core
from mgnav.errors import GraphFileError, InvalidInputError, NoPathError
from mgnav.smg import ObjectRows, SmgConfig, SparseMemoryGraph

DIM = 16


def loop_tour(frames: int = 120, seed: int = 0):
    """A closed loop of radius 3 m walked once, heading along the path, with position-dependent embeddings."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 2 * np.pi, frames, endpoint=False)
    positions = np.stack([3 * np.cos(t), np.zeros_like(t), 3 * np.sin(t)], axis=1)
    yaw = t + np.pi / 2
    rotations = np.stack([np.zeros_like(t), np.sin(yaw / 2), np.zeros_like(t), np.cos(yaw / 2)], axis=1)
    basis = rng.standard_normal((8, DIM))
    weights = np.stack([np.cos(t * k) for k in range(1, 5)] + [np.sin(t * k) for k in range(1, 5)], axis=1)
    embeddings = weights @ basis + 0.05 * rng.standard_normal((frames, DIM))
    return positions, rotations, embeddings


def objects_for(frames: int, seed: int = 1) -> ObjectRows:
    rng = np.random.default_rng(seed)
    frame = np.repeat(np.arange(frames), 2)
    category = rng.integers(0, 4, len(frame))
    embedding = rng.standard_normal((len(frame), DIM))
    return ObjectRows(frame, category, embedding)


@pytest.fixture(scope="module")
def graph() -> SparseMemoryGraph:
    p, r, e = loop_tour()
    return SparseMemoryGraph.build(p, r, e, objects=objects_for(len(p)), metadata={"encoder": "test-enc", "k": 3})


def test_build_shapes_and_invariants(graph):
    p, _, _ = loop_tour()
    n = graph.num_nodes
    assert 10 <= n <= 25  # an 18.8 m loop at spacing 1 m
    assert graph.positions.shape == (n, 3) and graph.positions.dtype == np.float32
    assert graph.edges.shape == (graph.num_edges, 2) and (graph.edges[:, 0] < graph.edges[:, 1]).all()
    # every frame is within the spacing of a node centre
    d = np.linalg.norm(p[:, None, :] - graph.positions[None], axis=2).min(axis=1)
    assert d.max() <= 1.0 + 1e-5
    # keyframes: unit rows, grouped by node, at most N_f per node, each from a frame of the node's region
    kf = graph.keyframes
    np.testing.assert_allclose(np.linalg.norm(kf, axis=1), 1.0, atol=1e-5)
    assert (np.diff(graph.keyframe_node) >= 0).all()
    assert np.bincount(graph.keyframe_node, minlength=n).max() <= 4
    dist = np.linalg.norm(p[graph.keyframe_frame] - graph.positions[graph.keyframe_node], axis=1)
    assert dist.max() <= 0.5 + 1e-5
    assert graph.objects.shape[1] == DIM and len(graph.object_node) == len(graph.object_category)
    assert graph.metadata == {"encoder": "test-enc", "k": "3"}
    assert graph.config == SmgConfig()
    assert graph.bytes_per_node > 4 * DIM


def test_loop_closes_into_a_cycle(graph):
    # a loop walked once: every node has exactly two neighbours
    assert all(len(graph.neighbors(v)) == 2 for v in range(graph.num_nodes))


def test_plan_blocked_edges_and_no_path():
    p, r, e = loop_tour()
    g = SparseMemoryGraph.build(p, r, e)
    far = int(np.argmax(np.linalg.norm(g.positions - g.positions[0], axis=1)))
    path = g.plan(0, far)
    assert path[0] == 0 and path[-1] == far
    assert g.path_length(path) == pytest.approx(
        sum(np.linalg.norm(g.positions[a] - g.positions[b]) for a, b in zip(path, path[1:])), rel=1e-5)
    assert g.path_length(path) == pytest.approx(g.path_length(g.dijkstra(0, far)), rel=1e-6)
    g.block_edge(path[0], path[1])
    assert g.blocked_edges == [tuple(sorted((path[0], path[1])))]
    detour = g.plan(0, far)
    assert detour[1] != path[1]  # went the other way round the loop
    other = g.neighbors(0)[0]
    g.block_edge(0, other)
    with pytest.raises(NoPathError):
        g.plan(0, far)
    g.unblock_edge(0, other)
    assert g.plan(0, far)[0] == 0
    with pytest.raises(InvalidInputError, match="no edge"):
        g.block_edge(0, far)
    assert g.nearest_node(g.positions[3] + 0.01) == 3


def test_one_frame_tour_is_one_node():
    g = SparseMemoryGraph.build(np.zeros((1, 3)), np.array([[0, 0, 0, 1.0]]), np.ones((1, 4)))
    assert g.num_nodes == 1 and g.num_edges == 0
    assert g.plan(0, 0) == [0]


def test_save_load_round_trip_and_foreign_reader(graph, tmp_path):
    path = tmp_path / "scene.smg"
    graph.block_edge(*graph.edges[0])
    try:
        graph.save(path)
    finally:
        graph.unblock_edge(*graph.edges[0])
    back = SparseMemoryGraph.load(path, encoder="test-enc")
    for name in ("positions", "edges", "edge_lengths", "keyframes", "keyframe_node", "keyframe_frame", "objects",
                 "object_node", "object_category"):
        np.testing.assert_array_equal(getattr(back, name), getattr(graph, name), err_msg=name)
    assert back.blocked_edges == [tuple(graph.edges[0])]
    assert back.metadata == graph.metadata and back.config == graph.config
    tensors = safetensors.numpy.load_file(str(path))  # any safetensors reader opens it
    np.testing.assert_array_equal(tensors["keyframes"], graph.keyframes)
    assert [p.name for p in tmp_path.iterdir()] == ["scene.smg"]  # no temp file left behind


def test_damaged_files_raise_graph_file_error(graph, tmp_path):
    path = tmp_path / "g.smg"
    graph.save(path)
    data = path.read_bytes()
    cases = {
        "truncated": data[: len(data) // 2],
        "corrupted": data[:-4] + bytes(b ^ 0xFF for b in data[-4:]),
        "not-a-graph": b"just some text, not a graph",
        "wrong-version": data.replace(b'"version":"%d"' % _core.GRAPH_FORMAT_VERSION, b'"version":"9"'),
    }
    assert cases["wrong-version"] != data
    messages = {"truncated": "truncated", "corrupted": "checksum", "not-a-graph": "not a graph",
                "wrong-version": "version"}
    for name, blob in cases.items():
        bad = tmp_path / f"{name}.smg"
        bad.write_bytes(blob)
        with pytest.raises(GraphFileError, match=messages[name]):
            SparseMemoryGraph.load(bad)
    other = tmp_path / "other.safetensors"
    safetensors.numpy.save_file({"x": np.zeros(3, np.float32)}, str(other))
    with pytest.raises(GraphFileError, match="not a graph"):
        SparseMemoryGraph.load(other)
    with pytest.raises(GraphFileError, match="cannot read"):
        SparseMemoryGraph.load(tmp_path / "missing.smg")
    with pytest.raises(GraphFileError, match="encoder"):
        SparseMemoryGraph.load(path, encoder="another-encoder")


def _tour_with(**change):
    p, r, e = loop_tour(20)
    arrays = {"positions": p, "rotations": r, "embeddings": e}
    arrays.update(change)
    return arrays


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"positions": np.zeros((0, 3)), "rotations": np.zeros((0, 4)), "embeddings": np.zeros((0, DIM))}, "empty"),
        ({"positions": np.zeros((20, 2))}, r"positions must have shape \(N, 3\)"),
        ({"positions": np.zeros((20, 3), np.int64)}, "float32 or float64"),
        ({"positions": np.full((20, 3), np.nan)}, "NaN"),
        ({"rotations": np.tile([0, 0, 0, 1.1], (20, 1))}, "unit quaternion"),
        ({"rotations": np.zeros((19, 4))}, r"rotations must have shape \(20, 4\)"),
        ({"embeddings": np.zeros((20, DIM))}, "zero norm"),
        ({"embeddings": np.full((20, DIM), np.inf)}, "NaN or inf"),
        ({"embeddings": np.ones(20)}, r"embeddings must have shape \(T, C\)"),
    ],
)
def test_bad_tours_are_rejected(change, message):
    with pytest.raises(InvalidInputError, match=message):
        SparseMemoryGraph.build(**_tour_with(**change))


def test_bad_objects_and_configs_are_rejected():
    t = _tour_with()
    ok = objects_for(20)
    with pytest.raises(InvalidInputError, match="out of range"):
        SparseMemoryGraph.build(**t, objects=ObjectRows(ok.frame + 100, ok.category, ok.embedding))
    with pytest.raises(InvalidInputError, match="ids in"):
        SparseMemoryGraph.build(**t, objects=ObjectRows(ok.frame, ok.category - 10, ok.embedding))
    with pytest.raises(InvalidInputError, match=r"objects.embedding must have shape"):
        SparseMemoryGraph.build(**t, objects=ObjectRows(ok.frame, ok.category, ok.embedding[:, :3]))
    with pytest.raises(InvalidInputError, match="zero norm"):
        SparseMemoryGraph.build(**t, objects=ObjectRows(ok.frame, ok.category, 0 * ok.embedding))
    for config, message in [(SmgConfig(spacing=0), "spacing"), (SmgConfig(radius=-1), "radius"),
                            (SmgConfig(keyframes=5, keyframe_pool=2), "keyframe_pool"),
                            (SmgConfig(object_tau=2), "object_tau"), (SmgConfig(top_k=0), "top_k")]:
        with pytest.raises(InvalidInputError, match=message):
            SparseMemoryGraph.build(**t, config=config)


def test_bad_node_ids_are_rejected(graph):
    n = graph.num_nodes
    with pytest.raises(InvalidInputError, match=f"goal = {n} is out of range"):
        graph.plan(0, n)
    with pytest.raises(InvalidInputError, match="start = -1"):
        graph.plan(-1, 0)
    with pytest.raises(InvalidInputError, match="integer node id"):
        graph.plan(0.5, 1)
    with pytest.raises(InvalidInputError, match="out of range"):
        graph.neighbors(n + 3)
    with pytest.raises(InvalidInputError, match=r"position must have shape \(3,\)"):
        graph.nearest_node([1.0, 2.0])


def test_from_arrays_validates_and_normalises():
    positions = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], np.float64)
    keyframes = np.array([[3.0, 0], [0, 2.0], [1, 1]])
    g = SparseMemoryGraph.from_arrays(positions, keyframes, [0, 1, 2], edges=[[0, 1], [2, 1]])
    np.testing.assert_allclose(np.linalg.norm(g.keyframes, axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(g.edge_lengths, [1.0, 1.0])
    assert g.plan(0, 2) == [0, 1, 2]
    with pytest.raises(InvalidInputError, match="straight-line distance"):
        SparseMemoryGraph.from_arrays(positions, keyframes, [0, 1, 2], edges=[[0, 2]], edge_lengths=[1.0])
    with pytest.raises(InvalidInputError, match="node 2 has no keyframe"):
        SparseMemoryGraph.from_arrays(positions, keyframes, [0, 1, 1])
    with pytest.raises(InvalidInputError, match="grouped by node"):
        SparseMemoryGraph.from_arrays(positions, keyframes, [1, 0, 2])
    with pytest.raises(InvalidInputError, match="self-loop"):
        SparseMemoryGraph.from_arrays(positions, keyframes, [0, 1, 2], edges=[[1, 1]])
    with pytest.raises(InvalidInputError, match="listed twice"):
        SparseMemoryGraph.from_arrays(positions, keyframes, [0, 1, 2], edges=[[0, 1], [1, 0]])


def test_farthest_point_sampling_covers_every_position():
    from mgnav.smg import farthest_point_sampling

    rng = np.random.default_rng(0)
    positions = rng.uniform(-5, 5, (300, 3))
    chosen = farthest_point_sampling(positions, 1.5)
    assert chosen[0] == 0
    d = np.linalg.norm(positions[:, None] - positions[chosen][None], axis=2).min(axis=1)
    assert d.max() <= 1.5 + 1e-5
    with pytest.raises(InvalidInputError, match="spacing"):
        farthest_point_sampling(positions, 0.0)
    with pytest.raises(InvalidInputError, match="NaN"):
        farthest_point_sampling(np.full((3, 3), np.nan), 1.0)


def test_pickle_round_trip_keeps_blocked_edges(graph):
    import pickle

    a, b = graph.edges[1]
    graph.block_edge(a, b)
    try:
        back = pickle.loads(pickle.dumps(graph))
    finally:
        graph.unblock_edge(a, b)
    assert back.blocked_edges == [(a, b)] and back.metadata == graph.metadata
    np.testing.assert_array_equal(back.keyframes, graph.keyframes)
    with pytest.raises(GraphFileError):
        SparseMemoryGraph.from_bytes(b"\x00" * 64)
