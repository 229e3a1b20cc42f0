"""A scene's memory: the Sparse Spatial Memory Graph plus what the agent needs of its keyframes at run time
(their tour poses and images, for metric re-localization and for pictures). Built from a tour (or a folder of
posed images) with an encoder and a segmenter; saved as `graph.smg` + `keyframes.npz` in one folder."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mgnav import frames
from mgnav.errors import GraphFileError
from mgnav.io_utils import atomic_write
from mgnav.smg import ObjectRows, SmgConfig, SparseMemoryGraph

GRAPH_FILE = "graph.smg"
KEYFRAMES_FILE = "keyframes.npz"


@dataclass
class SceneMemory:
    graph: SparseMemoryGraph
    keyframe_poses: np.ndarray  # (K, 3) map-frame planar poses (x, z, yaw) of the keyframe cameras
    keyframe_images: np.ndarray  # (K, H, W, 3) uint8
    scan_map: np.ndarray  # (M, 2) float32 floor-plane point map of the tour's depth (empty without depth)
    scan_seeds: np.ndarray  # (S, 2) float32 tour positions 0.5 m apart: where global localization starts looking

    def save(self, folder: str | os.PathLike) -> Path:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self.graph.save(folder / GRAPH_FILE)
        def write(tmp: Path) -> None:
            with open(tmp, "wb") as fh:
                np.savez(fh, poses=self.keyframe_poses, images=self.keyframe_images, scan_map=self.scan_map,
                         scan_seeds=self.scan_seeds)

        atomic_write(folder / KEYFRAMES_FILE, write)
        return folder

    @classmethod
    def load(cls, folder: str | os.PathLike) -> SceneMemory:
        folder = Path(folder)
        graph = SparseMemoryGraph.load(folder / GRAPH_FILE)
        try:
            with np.load(folder / KEYFRAMES_FILE) as data:
                poses, images = data["poses"], data["images"]
                scan_map, scan_seeds = data["scan_map"], data["scan_seeds"]
        except (OSError, KeyError, ValueError) as exc:
            raise GraphFileError(f"{folder / KEYFRAMES_FILE} is missing or unreadable: {exc}") from None
        if len(poses) != len(graph.keyframes) or len(images) != len(graph.keyframes):
            raise GraphFileError(
                f"{folder}: {len(poses)} keyframe poses / {len(images)} images for {len(graph.keyframes)} keyframes"
            )
        return cls(graph, poses, images, scan_map, scan_seeds)


def build_memory(
    tour,
    encoder,
    segmenter=None,
    config: SmgConfig | None = None,
    cache_dir: str | os.PathLike | None = None,
    metadata: dict[str, Any] | None = None,
    progress: bool = False,
) -> SceneMemory:
    """Tour (anything with `positions`, `rotations`, `len`, `rgb(i)`, optionally `instance(i)`) -> memory."""
    from mgnav.perception import embed_tour

    emb = embed_tour(tour, encoder, segmenter, cache_dir=cache_dir, progress=progress)
    objects = None
    if len(emb.object_frame):
        objects = ObjectRows(emb.object_frame, emb.object_category, emb.object_embedding)
    meta = {"encoder": encoder.name, "segmenter": getattr(segmenter, "name", "none"), **(metadata or {})}
    graph = SparseMemoryGraph.build(tour.positions, tour.rotations, emb.cls, objects=objects, config=config,
                                    metadata=meta)
    kf = np.asarray(graph.keyframe_frame, dtype=np.int64)
    positions, rotations = np.asarray(tour.positions), np.asarray(tour.rotations)
    poses = np.array([[positions[i, 0], positions[i, 2], frames.yaw_from_quaternion(rotations[i])] for i in kf],
                     dtype=np.float32).reshape(-1, 3)
    images = np.stack([np.asarray(tour.rgb(int(i))) for i in kf]) if len(kf) else np.zeros((0, 1, 1, 3), np.uint8)
    scan_map, seeds = _scan_map(tour, positions, rotations)
    return SceneMemory(graph, poses, images, scan_map, seeds)


def _scan_map(tour, positions: np.ndarray, rotations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The tour's floor-plane point map (from its depth frames) and seed positions 0.5 m apart along it."""
    from mgnav.scan_match import build_scan_map

    xz = positions[:, [0, 2]]
    seeds = [xz[0]]
    for p in xz[1:]:
        if np.linalg.norm(p - seeds[-1]) >= 0.5:
            seeds.append(p)
    seeds = np.asarray(seeds, np.float32)
    depth_of = getattr(tour, "depth", None)
    if depth_of is None:
        return np.zeros((0, 2), np.float32), seeds
    yaws = [frames.yaw_from_quaternion(q) for q in rotations]
    poses = [(float(p[0]), float(p[1]), y) for p, y in zip(xz, yaws)]
    return build_scan_map((depth_of(i) for i in range(len(tour))), poses), seeds
