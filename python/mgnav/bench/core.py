"""`mgnav bench core`: the Rust SMG core against plain numpy / networkx implementations of the same work,
measured in the same process:

- hybrid retrieval on 200 nodes x 8 keyframes x 384-d with 5 query objects vs a numpy implementation of the
  paper's formula (target: >= 10x);
- retrieval on 20,000 nodes vs reading the same keyframe bytes once (target: within 2x), and a 64-query batch vs
  64 single calls;
- A* on a 100,000-node grid-like graph vs `networkx.astar_path` on the same graph (target: >= 50x);
- farthest-point sampling of 100,000 poses vs a numpy FPS;
- the build of a 200-node graph from a tour, and its bytes per node;
then the collision rows of `mgnav.bench.core_collision` when that module is present.

Run `OPENBLAS_NUM_THREADS=1 mgnav bench core` for a like-for-like single-thread comparison: with numpy's default
BLAS threads on a busy machine the numpy baseline slows down a lot, which inflates the retrieval ratio. At 200
nodes the keyframes are 2.4 MB, just beyond a 2 MB L2, so both sides are bound by streaming them.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os

import numpy as np
from tqdm import tqdm

from mgnav.bench import Row, add_common_arguments, best_of, report
from mgnav.smg import ObjectRows, SmgConfig, SparseMemoryGraph

HELP = "SMG core speed: retrieval, A*, FPS, graph size (and collision queries) against numpy / networkx"

DIM = 384
KEYFRAMES = 8
QUERY_OBJECTS = 5
CATEGORIES = 20


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic graphs and queries")


# ------------------------------------------------------------------------------------------------- fixtures


def _unit(x: np.ndarray) -> np.ndarray:
    return (x / np.linalg.norm(x, axis=-1, keepdims=True)).astype(np.float32)


def clustered_tour(nodes: int, rng: np.random.Generator, objects_per_frame: int = 2):
    """A tour visiting `nodes` spots 2 m apart on a grid, 8 frames at each (within 0.1 m, 8 headings), so the
    build (d = 1, r = 0.5, N_f = N_f' = 8) gives exactly `nodes` nodes of 8 keyframes."""
    side = math.ceil(math.sqrt(nodes))
    spots = np.array([(2.0 * (i % side), 0.0, 2.0 * (i // side)) for i in range(nodes)])
    positions = np.repeat(spots, KEYFRAMES, axis=0) + rng.uniform(-0.05, 0.05, (nodes * KEYFRAMES, 3)) * [1, 0, 1]
    yaw = np.tile(np.arange(KEYFRAMES) * 2 * np.pi / KEYFRAMES, nodes)
    rotations = np.stack([0 * yaw, np.sin(yaw / 2), 0 * yaw, np.cos(yaw / 2)], axis=1)
    embeddings = rng.standard_normal((len(positions), DIM)).astype(np.float32)
    frame = np.repeat(np.arange(len(positions)), objects_per_frame)
    category = rng.integers(0, CATEGORIES, len(frame))
    object_embedding = rng.standard_normal((len(frame), DIM)).astype(np.float32)
    return positions, rotations, embeddings, ObjectRows(frame, category, object_embedding)


def random_graph(nodes: int, rng: np.random.Generator, objects_per_node: int) -> SparseMemoryGraph:
    """A graph made directly from arrays (no tour): jittered grid nodes, 8 random keyframes each."""
    side = math.ceil(math.sqrt(nodes))
    i = np.arange(nodes)
    positions = np.stack([i % side, 0 * i, i // side], axis=1) + rng.uniform(-0.2, 0.2, (nodes, 3)) * [1, 0, 1]
    keyframes = rng.standard_normal((nodes * KEYFRAMES, DIM), dtype=np.float32)
    objects = rng.standard_normal((nodes * objects_per_node, DIM), dtype=np.float32)
    return SparseMemoryGraph.from_arrays(
        positions,
        keyframes,
        np.repeat(i, KEYFRAMES),
        objects=objects,
        object_node=np.repeat(i, objects_per_node),
        object_category=rng.integers(0, CATEGORIES, len(objects)),
        config=SmgConfig(keyframes=KEYFRAMES, keyframe_pool=KEYFRAMES),
    )


def grid_edges(nodes: int, rng: np.random.Generator, drop: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Jittered-grid positions and 4-neighbour edges with a fraction `drop` removed (detours for the search)."""
    side = math.ceil(math.sqrt(nodes))
    i = np.arange(nodes)
    positions = np.stack([i % side, 0 * i, i // side], axis=1) + rng.uniform(-0.3, 0.3, (nodes, 3)) * [1, 0, 1]
    right = i[((i + 1) % side != 0) & (i + 1 < nodes)]
    down = i[i + side < nodes]
    edges = np.concatenate([np.stack([right, right + 1], 1), np.stack([down, down + side], 1)])
    # Keep the first row and the last column whole, so the corners stay connected whatever is dropped.
    border = ((edges[:, 1] == edges[:, 0] + 1) & (edges[:, 0] < side)) | (
        (edges[:, 1] == edges[:, 0] + side) & (edges[:, 0] % side == side - 1))
    keep = border | (rng.random(len(edges)) >= drop)
    return positions, edges[keep]


# --------------------------------------------------------------------------------------- numpy baselines


def numpy_hybrid(arrays: dict[str, np.ndarray], q: np.ndarray, categories: np.ndarray, objects: np.ndarray,
                 top_k: int) -> tuple[int, float]:
    """The paper's hybrid retrieval written plainly in numpy (keyframes grouped by node, offsets precomputed)."""
    q = q / np.linalg.norm(q)
    objects = objects / np.linalg.norm(objects, axis=1, keepdims=True)
    node_kf = np.maximum.reduceat(arrays["keyframes"] @ q, arrays["kf_offsets"])
    candidates = np.argpartition(-node_kf, top_k - 1)[:top_k]
    best_node, best_score = -1, -np.inf
    obj_offsets = arrays["obj_offsets"]
    for n in candidates:
        lo, hi = obj_offsets[n], obj_offsets[n + 1]
        sims = arrays["objects"][lo:hi] @ objects.T  # (node objects, query objects)
        same = arrays["object_category"][lo:hi, None] == categories[None, :]
        sims = np.where(same, sims, -np.inf).max(axis=0, initial=-np.inf)
        obj_score = np.where(np.isfinite(sims), sims, 0.0).mean()
        score = 0.5 * (node_kf[n] + obj_score)
        if score > best_score:
            best_node, best_score = int(n), float(score)
    return best_node, best_score


def numpy_arrays(g: SparseMemoryGraph) -> dict[str, np.ndarray]:
    kf_counts = np.bincount(g.keyframe_node, minlength=g.num_nodes)
    obj_counts = np.bincount(g.object_node, minlength=g.num_nodes)
    return {
        "keyframes": g.keyframes,
        "kf_offsets": np.concatenate([[0], np.cumsum(kf_counts)[:-1]]),
        "objects": g.objects,
        "obj_offsets": np.concatenate([[0], np.cumsum(obj_counts)]),
        "object_category": g.object_category,
    }


def numpy_fps(positions: np.ndarray, spacing: float) -> list[int]:
    """Farthest-point sampling from frame 0, vectorised over frames, one numpy pass per chosen node."""
    nearest = np.full(len(positions), np.inf, dtype=np.float32)
    chosen = [0]
    while True:
        d = ((positions - positions[chosen[-1]]) ** 2).sum(axis=1)
        np.minimum(nearest, d, out=nearest)
        far = int(np.argmax(nearest))
        if nearest[far] <= spacing * spacing:
            return chosen
        chosen.append(far)


# ------------------------------------------------------------------------------------------------- cases


def _blas_threads() -> str:
    """numpy's BLAS threading, which decides the baseline on a shared machine (set OPENBLAS_NUM_THREADS=1 for a
    single-thread comparison: the core is single-threaded)."""
    return os.environ.get("OPENBLAS_NUM_THREADS") or os.environ.get("OMP_NUM_THREADS") or "default"


def retrieval_rows(rng: np.random.Generator, quick: bool) -> list[Row]:
    nodes = 200
    positions, rotations, embeddings, objects = clustered_tour(nodes, rng)
    config = SmgConfig(keyframes=KEYFRAMES, keyframe_pool=KEYFRAMES)
    build_s = best_of(lambda: SparseMemoryGraph.build(positions, rotations, embeddings, objects, config), repeat=3)
    g = SparseMemoryGraph.build(positions, rotations, embeddings, objects, config)
    assert g.num_nodes == nodes and len(g.keyframes) == nodes * KEYFRAMES, "fixture must give 200 x 8 keyframes"
    arrays = numpy_arrays(g)
    q = embeddings[37] + 0.5 * rng.standard_normal(DIM).astype(np.float32)
    cats = rng.integers(0, CATEGORIES, QUERY_OBJECTS)
    objs = rng.standard_normal((QUERY_OBJECTS, DIM)).astype(np.float32)
    ours = g.localize(q, objects=(cats, objs))
    theirs = numpy_hybrid(arrays, q, cats, objs, 5)
    agree = ours.node == theirs[0] and abs(ours.score - theirs[1]) < 1e-4
    # Many short rounds: on a shared machine the best round is the one least disturbed by other processes.
    repeat = 10 if quick else 40
    rows = [
        Row("hybrid retrieval", f"{nodes} nodes x {KEYFRAMES} kf x {DIM}-d, {QUERY_OBJECTS} objects",
            best_of(lambda: g.localize(q, objects=(cats, objs)), repeat=repeat, number=50),
            "numpy", best_of(lambda: numpy_hybrid(arrays, q, cats, objs, 5), repeat=repeat, number=10),
            ">= 10x", f"same node: {agree}; numpy BLAS threads: {_blas_threads()}"),
        Row("graph build from tour", f"{len(positions)} frames, {len(objects.frame)} objects -> {nodes} nodes",
            build_s, "-", None, "", f"{g.bytes_per_node:.0f} bytes/node ({len(g.objects) // nodes} objects/node)"),
    ]
    big = 2_000 if quick else 20_000
    gb = random_graph(big, rng, objects_per_node=4)
    single = best_of(lambda: gb.localize(q, objects=(cats, objs)), repeat=5)
    rows.append(Row("hybrid retrieval", f"{big} nodes x {KEYFRAMES} kf x {DIM}-d ({gb.keyframes.nbytes / 1e6:.0f} MB)",
                    single, "read keyframe bytes once (sum)", best_of(gb._core.keyframe_sum, repeat=5), "within 2x",
                    "ratio = reference / ours"))
    batch_q = rng.standard_normal((64, DIM)).astype(np.float32)
    batch_o = [(cats, objs)] * 64
    rows.append(Row("batch retrieval (64 queries)", f"{big} nodes",
                    best_of(lambda: gb.localize_batch(batch_q, batch_o), repeat=3),
                    "64 single localize calls",
                    best_of(lambda: [gb.localize(x, objects=o) for x, o in zip(batch_q, batch_o)], repeat=3),
                    "", "bit-identical results"))
    return rows


def astar_rows(rng: np.random.Generator, quick: bool) -> list[Row]:
    import networkx as nx

    nodes = 10_000 if quick else 100_000
    positions, edges = grid_edges(nodes, rng)
    keyframes = np.ones((nodes, 1), np.float32)
    g = SparseMemoryGraph.from_arrays(positions, keyframes, np.arange(nodes), edges=edges,
                                      config=SmgConfig(keyframes=1, keyframe_pool=1))
    lengths = g.edge_lengths
    nxg = nx.Graph()
    nxg.add_nodes_from(range(nodes))
    nxg.add_weighted_edges_from((int(a), int(b), float(w)) for (a, b), w in zip(g.edges, lengths))
    pos = g.positions.astype(np.float64)

    def heuristic(u: int, v: int) -> float:
        return float(np.sqrt(((pos[u] - pos[v]) ** 2).sum()))

    start, goal = 0, nodes - 1
    ours_path = g.plan(start, goal)
    theirs_path = nx.astar_path(nxg, start, goal, heuristic=heuristic, weight="weight")
    same = abs(g.path_length(ours_path) - g.path_length(theirs_path)) < 1e-6 * g.path_length(theirs_path)
    return [Row("A* corner to corner", f"{nodes} nodes, {len(edges)} edges",
                best_of(lambda: g.plan(start, goal), repeat=20),
                "networkx.astar_path",
                best_of(lambda: nx.astar_path(nxg, start, goal, heuristic=heuristic, weight="weight"), repeat=3),
                ">= 50x", f"same cost: {same}, {len(ours_path)} nodes")]


def fps_rows(rng: np.random.Generator, quick: bool) -> list[Row]:
    from mgnav.smg import farthest_point_sampling

    poses = 10_000 if quick else 100_000
    positions = (rng.uniform(-15, 15, (poses, 3)) * [1, 0, 1]).astype(np.float32)
    ours = farthest_point_sampling(positions, 1.0)
    theirs = numpy_fps(positions, 1.0)
    return [Row("farthest-point sampling", f"{poses} poses, 30 m x 30 m, d = 1 m",
                best_of(lambda: farthest_point_sampling(positions, 1.0), repeat=3), "numpy FPS",
                best_of(lambda: numpy_fps(positions, 1.0), repeat=2), "",
                f"{len(ours)} nodes, same as numpy: {list(ours) == theirs}")]


def collision_rows(args: argparse.Namespace) -> list[Row]:
    try:
        module = importlib.import_module("mgnav.bench.core_collision")
    except ModuleNotFoundError as exc:
        if exc.name == "mgnav.bench.core_collision":
            return []
        raise
    return list(module.rows(args))


def run(args: argparse.Namespace) -> int:
    rng = np.random.default_rng(args.seed)
    rows: list[Row] = []
    cases = [("retrieval", retrieval_rows), ("A*", astar_rows), ("FPS", fps_rows)]
    for _, case in tqdm(cases, desc="bench core", unit="case", disable=args.json):
        rows.extend(case(rng, args.quick))
    rows.extend(collision_rows(args))
    print(report(rows, as_json=args.json))
    return 0
