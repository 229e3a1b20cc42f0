"""Image-to-node localization recall on evaluation scenes.

For each scene a tour is recorded and an SMG built from it with each encoder; then query images are
localized on it and a query counts as correct when the retrieved node's region contains the query camera:
its centre is within the region radius `r` of the camera. A camera inside no region (possible since
`r` < `d`) counts the nearest node as its region, so every query has at least one correct node.

Two query sets: random observations (navigable poses, random heading) and goal images (InstanceImageNav goal
views of one object instance, made as the simulator's episode generator makes them).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mgnav.errors import InvalidInputError
from mgnav.perception.encoder import Encoder
from mgnav.perception.objects import ObjectEmbedder
from mgnav.perception.segment import Segmenter
from mgnav.perception.tour_cache import TourLike, embed_tour

MODES = ("hybrid", "keyframe", "object")


@dataclass
class Queries:
    """Query images: rgb (Q, H, W, 3), instance (Q, H, W), agent floor positions (Q, 3), headings (Q,)."""

    rgb: np.ndarray
    instance: np.ndarray
    positions: np.ndarray
    yaws: np.ndarray

    def __len__(self) -> int:
        return len(self.rgb)


def observation_queries(world, n: int, rng: np.random.Generator) -> Queries:
    """`n` views from navigable points of `world` (a `mgnav.sim.World`), headings uniform."""
    views = [(world.sample_navigable(rng, min_clearance=0.1), float(rng.uniform(-math.pi, math.pi))) for _ in range(n)]
    return _render_all(world, views)


def goal_queries(world, n: int, rng: np.random.Generator, min_cover: float = 0.01) -> Queries:
    """Up to `n` InstanceImageNav goal images, made as the simulator's episode generator makes them: a random
    object, one of its view points (`mgnav.sim.episodes.object_view_points`: navigable, facing it, in line of
    sight), kept when the object covers `min_cover` of the image."""
    from mgnav.sim.episodes import object_view_points
    from mgnav.sim.world import yaw_from_quaternion

    objects = list(world.scene.objects)
    if not objects:
        raise InvalidInputError(f"scene {world.scene.scene_id}: has no objects to make goal images of")
    frames, views = [], []
    for _ in range(4 * n):
        if len(frames) == n:
            break
        obj = objects[int(rng.integers(len(objects)))]
        vps = object_view_points(world, obj.id)
        if not vps:
            continue
        vp = vps[int(rng.integers(len(vps)))]
        p, yaw = np.asarray(vp.position, np.float64), yaw_from_quaternion(vp.rotation)
        frame = world.render(p, yaw)
        if (frame["instance"] == obj.id).mean() >= min_cover:
            frames.append(frame)
            views.append((p, yaw))
    return _stack(frames, views)


def _render_all(world, views: list[tuple[np.ndarray, float]]) -> Queries:
    return _stack([world.render(p, yaw) for p, yaw in views], views)


def _stack(frames: list[dict], views: list[tuple[np.ndarray, float]]) -> Queries:
    if not frames:
        return Queries(np.zeros((0, 1, 1, 3), np.uint8), np.zeros((0, 1, 1), np.int32), np.zeros((0, 3)), np.zeros(0))
    return Queries(
        rgb=np.stack([f["rgb"] for f in frames]),
        instance=np.stack([np.asarray(f["instance"]).reshape(f["rgb"].shape[:2]) for f in frames]).astype(np.int32),
        positions=np.array([v[0] for v in views], np.float64),
        yaws=np.array([v[1] for v in views], np.float64),
    )


def relit(queries: Queries, lighting, rng: np.random.Generator, num_instances: int) -> Queries:
    """The same queries, each under its own draw of `lighting` (a `mgnav.sim.photometric.LightingChange`), as an
    episode of a world profile sees them against a tour taken under the scene's own light."""
    rgb = np.stack([lighting.draw(rng, num_instances).apply(im, ins) for im, ins in zip(queries.rgb, queries.instance)])
    return Queries(rgb, queries.instance, queries.positions, queries.yaws)


def correct_nodes(node_positions: np.ndarray, cameras: np.ndarray, radius: float) -> np.ndarray:
    """Bool (Q, N): node n is correct for query q when its centre lies within `radius` of the camera on the
    floor plane, or when it is the nearest node and no centre is that close."""
    d = np.linalg.norm(cameras[:, None, [0, 2]] - node_positions[None, :, [0, 2]], axis=-1)
    ok = d <= radius
    ok[np.arange(len(d)), d.argmin(1)] = True
    return ok


@dataclass
class SceneResult:
    """Hits and totals per (encoder name, mode, query set)."""

    hits: dict[tuple[str, str, str], int] = field(default_factory=dict)
    totals: dict[tuple[str, str, str], int] = field(default_factory=dict)
    nodes: dict[str, int] = field(default_factory=dict)

    def add(self, other: SceneResult) -> None:
        for k, v in other.hits.items():
            self.hits[k] = self.hits.get(k, 0) + v
            self.totals[k] = self.totals.get(k, 0) + other.totals[k]
        for k, v in other.nodes.items():
            self.nodes[k] = self.nodes.get(k, 0) + v

    def recall(self, key: tuple[str, str, str]) -> float:
        return self.hits.get(key, 0) / max(self.totals.get(key, 0), 1)


def embed_queries(queries: Queries, encoder: Encoder, segmenter: Segmenter | None, cls_weight: float = 0.5):
    """CLS (Q, C) and per query (categories, embeddings) of its segmented objects."""
    encoded = encoder.encode(queries.rgb)
    objects: list[tuple[np.ndarray, np.ndarray] | None] = []
    embedder = ObjectEmbedder(encoder, cls_weight=cls_weight)
    for i in range(len(queries)):
        if segmenter is None:
            objects.append(None)
            continue
        instances = segmenter.segment(queries.rgb[i], queries.instance[i])
        cats, emb = embedder.embed(queries.rgb[i], instances, patches=encoded.patches[i])
        objects.append((cats, emb) if len(cats) else None)
    return encoded.cls, objects


def scene_recall(
    tour: TourLike,
    query_sets: dict[str, Queries],
    encoders: Sequence[Encoder],
    segmenter: Segmenter | None,
    smg_config,
    modes: Sequence[str] = MODES,
    cache_dir=None,
) -> SceneResult:
    """Build one SMG per encoder from `tour`, localize every query set in every mode, count hits."""
    from mgnav.smg import ObjectRows, SparseMemoryGraph

    result = SceneResult()
    for enc in encoders:
        emb = embed_tour(tour, enc, segmenter, cache_dir=cache_dir)
        rows = ObjectRows(emb.object_frame, emb.object_category, emb.object_embedding) if len(emb.object_frame) else None
        graph = SparseMemoryGraph.build(tour.positions, tour.rotations, emb.cls, objects=rows, config=smg_config,
                                        metadata={"encoder": enc.name})
        result.nodes[enc.name] = graph.num_nodes
        for set_name, q in query_sets.items():
            if not len(q):
                continue
            ok = correct_nodes(np.asarray(graph.positions), q.positions, smg_config.radius)
            cls, objects = embed_queries(q, enc, segmenter)
            for mode in modes:
                found = graph.localize_batch(cls, objects=objects, mode=mode)
                hits = int(sum(ok[i, loc.node] for i, loc in enumerate(found)))
                result.hits[(enc.name, mode, set_name)] = hits
                result.totals[(enc.name, mode, set_name)] = len(q)
    return result
