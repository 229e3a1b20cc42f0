"""The Sparse Spatial Memory Graph (paper sections 3.2, 3.3, 3.5): the Python face of the Rust core.

    graph = SparseMemoryGraph.build(positions, rotations, cls, objects=ObjectRows(frame, category, emb))
    loc = graph.localize(query_cls, objects=(categories, embeddings))       # hybrid retrieval
    path = graph.plan(loc.node, goal_node)                                   # A* over the edges
    graph.save("scene.smg"); graph = SparseMemoryGraph.load("scene.smg")

Conventions (docs/interfaces.md): positions in metres in Habitat's frame, rotations unit quaternions `x y z w`
(norm within 1e-3 of 1), embeddings any non-zero finite vectors (they are L2-normalised once, on insertion).
Arrays may be float32 or float64 (converted once to float32); anything else, a wrong shape, NaN / inf, a zero
embedding or an id out of range raises `InvalidInputError` naming the value. The build, batch retrieval, big
plans and file I/O run with the GIL released.

How the graph is built, exactly (see `crates/smg_core/src/build.rs`):

1. nodes: farthest-point sampling of the frame positions from frame 0 until every frame is within `spacing`;
2. a node's region is every frame within `radius` of its centre (a frame may be in several; a frame in none
   gives no keyframe or object but still joins its nearest node for the edges);
3. edges: each frame, in tour order, goes to its nearest node; consecutive distinct nodes are joined, with the
   centres' Euclidean distance as length;
4. keyframes: a pool of `keyframe_pool` region frames by greedy max-min feature diversity (starting from the
   node's own frame), then `keyframes` of them by greedy max-min rotation angle;
5. objects: region object rows clustered greedily per category at cosine > `object_tau`; means re-normalised.

A one-frame tour gives a one-node graph; an empty tour is an error.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from mgnav import _core
from mgnav.errors import GraphFileError, InvalidInputError

MODES = ("hybrid", "keyframe", "object")


@dataclass(frozen=True)
class SmgConfig:
    """Build parameters; the defaults are the paper's best setting. Ranges are checked when a graph is built."""

    spacing: float = 1.0  # FPS spacing d (m): every tour frame ends within d of a node
    radius: float = 0.5  # region radius r (m) of a node
    keyframes: int = 4  # N_f keyframes per node
    keyframe_pool: int = 8  # N_f' diversity pool the keyframes are picked from (>= keyframes)
    object_tau: float = 0.75  # cosine above which same-category objects are one instance
    top_k: int = 5  # candidate nodes kept after keyframe retrieval (N_o in the paper)

    def __post_init__(self) -> None:
        # Types and what fits the core's integers; the core checks the finer ranges when a graph is built.
        for name in ("keyframes", "keyframe_pool", "top_k"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= v <= 1 << 20:
                raise InvalidInputError(f"SmgConfig.{name} must be an integer within [0, {1 << 20}], got {v!r}")
        for name in ("spacing", "radius", "object_tau"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not np.isfinite(v):
                raise InvalidInputError(f"SmgConfig.{name} must be a finite number, got {v!r}")

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> SmgConfig:
        # The core stores float32: print-round them back so 0.3 reads 0.3, not 0.30000001192.
        clean = {k: float(f"{v:.7g}") if isinstance(v, float) else v for k, v in values.items()}
        return cls(**{k: clean[k] for k in cls.__dataclass_fields__ if k in clean})


@dataclass
class ObjectRows:
    """Object detections of a tour, one row each: frame index (M,), category id (M,), embedding (M, C)."""

    frame: np.ndarray
    category: np.ndarray
    embedding: np.ndarray


@dataclass
class Localization:
    """A retrieval result. Candidates are best first; `candidate_scores` are the final scores of the mode used
    (hybrid: mean of keyframe and object scores, or the keyframe score when the query has no objects)."""

    node: int
    score: float
    candidates: np.ndarray  # (k,) int64 node ids
    candidate_scores: np.ndarray  # (k,) float32
    keyframe_scores: np.ndarray  # (k,) float32: best keyframe cosine of each candidate
    object_scores: np.ndarray  # (k,) float32: mean best same-category object cosine (0 without objects)
    mode: str = "hybrid"

    @property
    def margin(self) -> float:
        """Score gap between the best and second candidate (inf with one candidate): a confidence cue."""
        return float("inf") if len(self.candidate_scores) < 2 else float(self.candidate_scores[0] - self.candidate_scores[1])


# ---------------------------------------------------------------------------------------------------- input checks


def _shape_text(shape: Sequence[int | None]) -> str:
    return "(" + ", ".join("N" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


# dtype objects made once: comparing an array's dtype with `np.float32` converts the type on every call.
_F32, _F64, _U32, _I64 = np.dtype(np.float32), np.dtype(np.float64), np.dtype(np.uint32), np.dtype(np.int64)


def _floats(value: Any, name: str, shape: Sequence[int | None], check_finite: bool = True) -> np.ndarray:
    """float32/float64 array-like of the given shape (None = any length) -> C-contiguous float32. Query paths skip
    the finiteness scan (`check_finite=False`) because the core checks every value it reads anyway."""
    arr = value if type(value) is np.ndarray else np.asarray(value)
    dtype = arr.dtype
    if dtype not in (_F32, _F64):  # `in` tries identity first: float32 arrays share one dtype object
        raise InvalidInputError(f"{name} must be a float32 or float64 array, got dtype {arr.dtype}")
    # An exact match needs one tuple comparison; otherwise a plain loop (a generator expression here costs more
    # than a small retrieval's core work).
    if arr.shape != shape:
        bad = arr.ndim != len(shape)
        if not bad:
            for s, a in zip(shape, arr.shape):
                if s is not None and s != a:
                    bad = True
        if bad:
            raise InvalidInputError(f"{name} must have shape {_shape_text(shape)}, got {arr.shape}")
    if check_finite and not np.isfinite(arr).all():
        raise InvalidInputError(f"{name} holds NaN or inf; expected finite values")
    return np.ascontiguousarray(arr, dtype=_F32)


_U32_MAX = int(np.iinfo(np.uint32).max)


def _ids(value: Any, name: str, length: int | None = None) -> np.ndarray:
    """Integer array-like of non-negative ids -> C-contiguous uint32."""
    arr = np.asarray(value)
    if arr.ndim != 1 or (arr.size and arr.dtype.kind not in "iu"):
        raise InvalidInputError(f"{name} must be a 1-D integer array, got dtype {arr.dtype} and shape {arr.shape}")
    if length is not None and len(arr) != length:
        raise InvalidInputError(f"{name} must have {length} entries, got {len(arr)}")
    if arr.size and arr.dtype != _U32:
        # A query's few ids are range-checked as Python ints: two numpy reductions would cost more than the
        # retrieval itself on a small graph.
        if arr.size <= 64:
            ids = arr.tolist()
            lo, hi = min(ids), max(ids)
        else:
            lo, hi = arr.min(), arr.max()
        if lo < 0 or hi > _U32_MAX:
            raise InvalidInputError(f"{name} must hold ids in [0, 2**32), got values in [{lo}, {hi}]")
    return np.ascontiguousarray(arr, dtype=_U32)


def _node(value: Any, name: str) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise InvalidInputError(f"{name} must be an integer node id, got {value!r}")
    if value < 0:
        raise InvalidInputError(f"{name} = {value} is out of range: node ids are >= 0")
    return int(value)


def _mode(mode: str) -> str:
    if mode not in MODES:
        raise InvalidInputError(f"mode must be one of {MODES}, got {mode!r}")
    return mode


def _top_k(top_k: int | None) -> int | None:
    if top_k is None:
        return None
    if isinstance(top_k, bool) or not isinstance(top_k, (int, np.integer)) or top_k < 1:
        raise InvalidInputError(f"top_k must be a positive integer or None, got {top_k!r}")
    return int(top_k)


def _query_objects(objects: Any, dim: int, name: str = "objects", int64: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """A query's `(categories, embeddings)` -> uint32 ids and float32 rows. With `int64`, a 1-D int64 categories
    array (numpy's default integer) is passed on as is: the core's `localize` range-checks it while it copies it,
    with `_ids`'s message, which saves a conversion pass here."""
    if objects is None:
        return np.zeros(0, np.uint32), np.zeros((0, dim), np.float32)
    if not isinstance(objects, (tuple, list)) or len(objects) != 2:
        raise InvalidInputError(f"{name} must be a (categories (K,), embeddings (K, C)) pair or None, got {type(objects).__name__}")
    categories = objects[0]
    if not (int64 and type(categories) is np.ndarray and categories.dtype is _I64 and categories.ndim == 1):
        categories = _ids(categories, name + " categories")
    embeddings = _floats(objects[1], name + " embeddings", (len(categories), dim), check_finite=False)
    return categories, embeddings


# ----------------------------------------------------------------------------------------------------- the graph


class SparseMemoryGraph:
    """A Sparse Spatial Memory Graph: nodes (centre P, keyframes F, objects O), undirected edges with lengths
    that can be blocked, and a metadata string map (e.g. the encoder name) saved with it."""

    def __init__(self, core: _core.SmgGraph) -> None:
        self._core = core

    # construction and files ----------------------------------------------------------------------------------

    @classmethod
    def build(
        cls,
        positions: np.ndarray,
        rotations: np.ndarray,
        embeddings: np.ndarray,
        objects: ObjectRows | None = None,
        config: SmgConfig | None = None,
        metadata: Mapping[str, Any] | None = None,
    ) -> SparseMemoryGraph:
        """Builds the graph of a tour: positions (T, 3), rotations (T, 4) unit `x y z w`, CLS embeddings (T, C);
        optional object rows. Metadata values are stored as strings."""
        config = config or SmgConfig()
        if not isinstance(config, SmgConfig):
            raise InvalidInputError(f"config must be an SmgConfig, got {type(config).__name__}")
        pos = _floats(positions, "positions", (None, 3))
        rot = _floats(rotations, "rotations", (len(pos), 4))
        emb = np.asarray(embeddings)
        if emb.ndim != 2:
            raise InvalidInputError(f"embeddings must have shape (T, C), got {emb.shape}")
        emb = _floats(emb, "embeddings", (len(pos), None))
        frame = category = obj_emb = None
        if objects is not None:
            if not isinstance(objects, ObjectRows):
                raise InvalidInputError(f"objects must be ObjectRows or None, got {type(objects).__name__}")
            frame = _ids(objects.frame, "objects.frame")
            category = _ids(objects.category, "objects.category", len(frame))
            obj_emb = _floats(objects.embedding, "objects.embedding", (len(frame), emb.shape[1]))
        meta = {str(k): str(v) for k, v in (metadata or {}).items()}
        c = config
        core = _core.SmgGraph.build(pos, rot, emb, frame, category, obj_emb, float(c.spacing), float(c.radius),
                                    int(c.keyframes), int(c.keyframe_pool), float(c.object_tau), int(c.top_k), meta)
        return cls(core)

    @classmethod
    def from_arrays(
        cls,
        positions: np.ndarray,
        keyframes: np.ndarray,
        keyframe_node: np.ndarray,
        keyframe_frame: np.ndarray | None = None,
        objects: np.ndarray | None = None,
        object_node: np.ndarray | None = None,
        object_category: np.ndarray | None = None,
        edges: np.ndarray | None = None,
        edge_lengths: np.ndarray | None = None,
        config: SmgConfig | None = None,
        metadata: Mapping[str, Any] | None = None,
    ) -> SparseMemoryGraph:
        """A graph from nodes made elsewhere: positions (N, 3); keyframes (K, C) grouped by node with
        keyframe_node (K,) (and keyframe_frame, default -> row index); optional objects (M, C) with object_node and
        object_category (M,); edges (E, 2) with edge_lengths (E,) (default: the centres' distances; a length may
        not be shorter than that, A* relies on it). Embeddings are L2-normalised here."""
        config = config or SmgConfig()
        pos = _floats(positions, "positions", (None, 3))
        kf = _floats(keyframes, "keyframes", (None, None))
        kf_node = _ids(keyframe_node, "keyframe_node", len(kf))
        kf_frame = _ids(np.arange(len(kf)) if keyframe_frame is None else keyframe_frame, "keyframe_frame", len(kf))
        dim = kf.shape[1]
        obj = _floats(np.zeros((0, dim)) if objects is None else objects, "objects", (None, dim))
        obj_node = _ids(np.zeros(0, np.int64) if object_node is None else object_node, "object_node", len(obj))
        obj_cat = _ids(np.zeros(0, np.int64) if object_category is None else object_category, "object_category",
                       len(obj))
        pairs = np.asarray(np.zeros((0, 2), np.int64) if edges is None else edges)
        if pairs.ndim != 2 or pairs.shape[1] != 2:
            raise InvalidInputError(f"edges must have shape (E, 2), got {pairs.shape}")
        e = _ids(pairs.reshape(-1), "edges").reshape(-1, 2)
        if edge_lengths is None:
            if len(e) and e.max() >= len(pos):
                raise InvalidInputError(f"edges name node {e.max()}, but there are {len(pos)} nodes")
            edge_lengths = np.linalg.norm(pos[e[:, 0]] - pos[e[:, 1]], axis=1)
        lengths = _floats(edge_lengths, "edge_lengths", (len(e),))
        meta = {str(k): str(v) for k, v in (metadata or {}).items()}
        c = config
        core = _core.SmgGraph.from_arrays(pos, kf, kf_node, kf_frame, obj, obj_node, obj_cat, e, lengths,
                                          float(c.spacing), float(c.radius), int(c.keyframes), int(c.keyframe_pool),
                                          float(c.object_tau), int(c.top_k), meta)
        return cls(core)

    def save(self, path: str | os.PathLike) -> None:
        """Writes the graph file atomically (safetensors arrays + JSON header with a sha256 checksum)."""
        self._core.save(os.fspath(path))

    @classmethod
    def load(cls, path: str | os.PathLike, encoder: str | None = None) -> SparseMemoryGraph:
        """Reads a graph file; `GraphFileError` if it is missing, truncated, corrupted, of another version, or
        (when `encoder` is given) was built with another encoder."""
        graph = cls(_core.SmgGraph.load(os.fspath(path)))
        built_with = graph.metadata.get("encoder")
        if encoder is not None and built_with != encoder:
            raise GraphFileError(f"{os.fspath(path)} was built with encoder {built_with!r}, not {encoder!r}")
        return graph

    # retrieval -----------------------------------------------------------------------------------------------

    def localize(
        self,
        embedding: np.ndarray,
        objects: tuple[np.ndarray, np.ndarray] | None = None,
        mode: str = "hybrid",
        top_k: int | None = None,
    ) -> Localization:
        """Retrieves the node of one image: CLS embedding (C,), objects `(categories (K,), embeddings (K, C))`.

        mode "hybrid" (paper): top_k nodes by keyframe score, then mean of keyframe and object scores (the
        keyframe score alone when the query has no objects); "keyframe": keyframe score only; "object": object
        score over all nodes, ties by keyframe score. `top_k` defaults to the config's."""
        dim = self.dim
        q = _floats(embedding, "embedding", (dim,), check_finite=False)
        categories, emb = (None, None) if objects is None else _query_objects(objects, dim, int64=True)
        node, score, nodes, kf, ob, sc = self._core.localize(q, categories, emb, _mode(mode), _top_k(top_k))
        return Localization(node, score, nodes, sc, kf, ob, mode)

    def localize_batch(
        self,
        embeddings: np.ndarray,
        objects: Sequence[tuple[np.ndarray, np.ndarray] | None] | None = None,
        mode: str = "hybrid",
        top_k: int | None = None,
    ) -> list[Localization]:
        """`localize` for B queries at once (embeddings (B, C), objects one pair or None per query); the same
        results as one-by-one calls, faster on big graphs because the keyframes are read once per block."""
        emb = _floats(embeddings, "embeddings", (None, self.dim))
        if objects is not None and len(objects) != len(emb):
            raise InvalidInputError(f"objects must hold one entry per query ({len(emb)}), got {len(objects)}")
        pairs = [_query_objects(o, self.dim, f"objects[{i}]") for i, o in enumerate(objects or [None] * len(emb))]
        counts = np.array([len(c) for c, _ in pairs], np.uint32)
        categories = np.concatenate([c for c, _ in pairs]) if pairs else np.zeros(0, np.uint32)
        obj = np.concatenate([e for _, e in pairs]) if pairs else np.zeros((0, self.dim), np.float32)
        nodes, kf, ob, sc = self._core.localize_batch(emb, counts, np.ascontiguousarray(categories, np.uint32),
                                                      np.ascontiguousarray(obj, np.float32), _mode(mode), _top_k(top_k))
        return [Localization(int(nodes[b, 0]), float(sc[b, 0]), nodes[b], sc[b], kf[b], ob[b], mode)
                for b in range(len(emb))]

    # planning ------------------------------------------------------------------------------------------------

    def plan(self, start: int, goal: int) -> list[int]:
        """A* node path from `start` to `goal` (both included) over unblocked edges; `NoPathError` if none."""
        return self._core.plan(_node(start, "start"), _node(goal, "goal"))

    def dijkstra(self, start: int, goal: int) -> list[int]:
        """Dijkstra node path, the reference for `plan`."""
        return self._core.dijkstra(_node(start, "start"), _node(goal, "goal"))

    def path_length(self, path: Sequence[int]) -> float:
        """Sum of edge lengths along a node path (consecutive nodes must share an edge)."""
        return self._core.path_length([_node(n, f"path[{i}]") for i, n in enumerate(path)])

    def block_edge(self, a: int, b: int) -> None:
        """Marks the edge a-b as blocked: plans avoid it until `unblock_edge`."""
        self._core.block_edge(_node(a, "a"), _node(b, "b"))

    def unblock_edge(self, a: int, b: int) -> None:
        self._core.unblock_edge(_node(a, "a"), _node(b, "b"))

    @property
    def blocked_edges(self) -> list[tuple[int, int]]:
        """Blocked edges as (a, b) pairs with a < b."""
        return self._core.blocked_edges()

    def nearest_node(self, position: np.ndarray) -> int:
        """The node whose centre is closest to a 3-D position."""
        p = _floats(position, "position", (3,))
        return self._core.nearest_node(float(p[0]), float(p[1]), float(p[2]))

    def neighbors(self, node: int) -> list[int]:
        """Nodes joined to `node` by unblocked edges, ascending."""
        return self._core.neighbors(_node(node, "node"))

    # read access ---------------------------------------------------------------------------------------------

    @property
    def num_nodes(self) -> int:
        return self._core.num_nodes

    @property
    def num_edges(self) -> int:
        return self._core.num_edges

    @property
    def dim(self) -> int:
        return self._core.dim

    @property
    def config(self) -> SmgConfig:
        return SmgConfig.from_dict(self._core.config)

    @property
    def metadata(self) -> dict[str, str]:
        return self._core.metadata

    @property
    def bytes_per_node(self) -> float:
        """Memory of the graph's arrays divided by its node count."""
        return self._core.bytes_per_node

    @property
    def positions(self) -> np.ndarray:
        """(N, 3) float32 node centres."""
        return self._core.positions

    @property
    def edges(self) -> np.ndarray:
        """(E, 2) int64 node pairs, smaller id first."""
        return self._core.edges

    @property
    def edge_lengths(self) -> np.ndarray:
        return self._core.edge_lengths

    @property
    def keyframes(self) -> np.ndarray:
        """(K, C) float32 unit keyframe embeddings, grouped by node."""
        return self._core.keyframes

    @property
    def keyframe_node(self) -> np.ndarray:
        return self._core.keyframe_node

    @property
    def keyframe_frame(self) -> np.ndarray:
        """(K,) tour frame index of each keyframe (to show its image)."""
        return self._core.keyframe_frame

    @property
    def objects(self) -> np.ndarray:
        """(M, C) float32 unit object embeddings, grouped by node."""
        return self._core.objects

    @property
    def object_node(self) -> np.ndarray:
        return self._core.object_node

    @property
    def object_category(self) -> np.ndarray:
        return self._core.object_category

    def to_bytes(self) -> bytes:
        """The graph file's bytes (what `save` writes)."""
        return self._core.to_bytes()

    @classmethod
    def from_bytes(cls, data: bytes) -> SparseMemoryGraph:
        """A graph from a graph file's bytes; `GraphFileError` if they are not a valid graph."""
        return cls(_core.SmgGraph.from_bytes(bytes(data)))

    def __getstate__(self) -> bytes:  # pickling (worker processes) goes through the checked file format
        return self.to_bytes()

    def __setstate__(self, state: bytes) -> None:
        self._core = _core.SmgGraph.from_bytes(state)

    def __len__(self) -> int:
        return self.num_nodes

    def __repr__(self) -> str:
        return (f"SparseMemoryGraph(nodes={self.num_nodes}, edges={self.num_edges}, dim={self.dim}, "
                f"keyframes={len(self.keyframe_node)}, objects={len(self.object_node)})")


def farthest_point_sampling(positions: np.ndarray, spacing: float) -> np.ndarray:
    """Frame indices chosen by farthest-point sampling from frame 0 until every position is within `spacing`."""
    pos = _floats(positions, "positions", (None, 3))
    return np.asarray(_core.farthest_point_sampling(pos, float(spacing)), dtype=np.int64)


# ------------------------------------------------------------------------------------------------- the scheduler


@dataclass(frozen=True)
class SchedulerConfig:
    t_global: int = 10  # local steps between periodic re-localizations (T_g)
    t_local: int = 1  # simulator steps between local-policy steps (T_l)
    confidence_threshold: float = 0.3  # a confidence report below this re-localizes at once
    hysteresis: float = 0.05  # margin a new node must beat the current one by


class DualFrequencyScheduler:
    """When to re-localize and re-plan (paper section 3.5), and which node to believe.

    Call `tick()` once per simulator step: it returns True when a global update (re-localization + A*) is due,
    with `.reason` one of "start", "periodic" (every `t_global` local steps), "low_confidence" (after
    `report_confidence(score)` below the threshold) or "blocked" (after `report_blocked()`); `.local_due` says
    whether the local policy runs this step (every `t_local` steps). Finish a global update with
    `select(candidates, scores)`: it keeps `current` unless it is not among the candidates or another candidate
    beats it by more than `hysteresis` (no flicker between neighbours while standing still), and restarts the
    periodic count. A due update stays due until `select` is called."""

    def __init__(
        self,
        t_global: int = SchedulerConfig.t_global,
        t_local: int = SchedulerConfig.t_local,
        confidence_threshold: float = SchedulerConfig.confidence_threshold,
        hysteresis: float = SchedulerConfig.hysteresis,
    ) -> None:
        for name, value in (("t_global", t_global), ("t_local", t_local)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise InvalidInputError(f"{name} must be a positive integer, got {value!r}")
        self.config = SchedulerConfig(int(t_global), int(t_local), float(confidence_threshold), float(hysteresis))
        self._core = _core.Scheduler(*asdict(self.config).values())
        self.reason: str | None = None
        self.local_due = False

    def tick(self) -> bool:
        self.local_due, self.reason = self._core.tick()
        return self.reason is not None

    def report_confidence(self, score: float) -> None:
        self._core.report_confidence(float(score))

    def report_blocked(self) -> None:
        self._core.report_blocked()

    def select(self, candidates: Sequence[int] | np.ndarray, scores: Sequence[float] | np.ndarray) -> int:
        """Chooses the node among retrieval candidates (best first) with hysteresis; returns it."""
        nodes = _ids(candidates, "candidates")
        values = np.asarray(scores, dtype=np.float64).ravel()
        node = self._core.select(nodes.tolist(), values.tolist())
        self.reason = None
        return node

    def select_localization(self, loc: Localization) -> int:
        return self.select(loc.candidates, loc.candidate_scores)

    def reset(self) -> None:
        self._core.reset()
        self.reason, self.local_due = None, False

    @property
    def current(self) -> int | None:
        return self._core.current

    @property
    def confidence(self) -> float | None:
        return self._core.confidence

    @property
    def steps(self) -> int:
        return self._core.steps


__all__ = [
    "MODES",
    "DualFrequencyScheduler",
    "Localization",
    "ObjectRows",
    "SchedulerConfig",
    "SmgConfig",
    "SparseMemoryGraph",
    "farthest_point_sampling",
]
