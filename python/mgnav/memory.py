"""A scene's memory: the Sparse Spatial Memory Graph plus what the agent needs of its keyframes at run time
(their tour poses and images, for metric re-localization and for pictures). Built from a tour (or a folder of
posed images) with an encoder and a segmenter; saved as `graph.smg` + `keyframes.npz` in one folder, which is
written beside its place and swapped in as a whole (a kill leaves the old memory or the new one, never a mix)."""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mgnav import frames
from mgnav.errors import GraphFileError, InvalidInputError
from mgnav.faults import point
from mgnav.io_utils import NpzError, clean_stale_temps, current_umask, fsync_dir, read_npz, recover_dir, replace_dir
from mgnav.smg import ObjectRows, SmgConfig, SparseMemoryGraph

GRAPH_FILE = "graph.smg"
KEYFRAMES_FILE = "keyframes.npz"
# What a memory folder may hold; replacing a folder with anything else in it would delete that.
MEMORY_FILES = frozenset({GRAPH_FILE, KEYFRAMES_FILE, "graph.png"})


@dataclass
class SceneMemory:
    graph: SparseMemoryGraph
    keyframe_poses: np.ndarray  # (K, 3) map-frame planar poses (x, z, yaw) of the keyframe cameras
    keyframe_images: np.ndarray  # (K, H, W, 3) uint8
    scan_map: np.ndarray  # (M, 2) float32 floor-plane point map of the tour's depth (empty without depth)
    scan_seeds: np.ndarray  # (S, 2) float32 tour positions 0.5 m apart: where global localization starts looking

    def save(self, folder: str | os.PathLike) -> Path:
        """Writes the memory to `folder`, replacing an older memory there as a whole."""
        folder = Path(folder)
        check_output_folder(folder)
        recover_dir(folder)
        clean_stale_temps(folder.parent)
        try:
            tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}.", suffix=".tmp"))
        except OSError as exc:
            raise InvalidInputError(f"cannot write memory folder {folder}: {exc.strerror}") from None
        try:
            os.chmod(tmp, 0o777 & ~current_umask())  # mkdtemp's 0700 would hide a shared cache from other users
            self.graph.save(tmp / GRAPH_FILE)
            with open(tmp / KEYFRAMES_FILE, "wb") as fh:
                np.savez(fh, poses=self.keyframe_poses, images=self.keyframe_images, scan_map=self.scan_map,
                         scan_seeds=self.scan_seeds)
                fh.flush()
                os.fsync(fh.fileno())
            fsync_dir(tmp)
            point("memory.replace", "written")
            replace_dir(tmp, folder, fault="memory.replace")
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return folder

    @classmethod
    def load(cls, folder: str | os.PathLike) -> SceneMemory:
        folder = Path(folder)
        recover_dir(folder)
        if not folder.is_dir():
            raise GraphFileError(f"memory folder {folder} does not exist")
        graph = SparseMemoryGraph.load(folder / GRAPH_FILE)
        try:
            data = read_npz(folder / KEYFRAMES_FILE, ("poses", "images", "scan_map", "scan_seeds"))
        except NpzError as exc:
            raise GraphFileError(f"{folder / KEYFRAMES_FILE} is missing or unreadable: {exc}") from None
        poses, images, scan_map, scan_seeds = (data[k] for k in ("poses", "images", "scan_map", "scan_seeds"))
        _check_arrays(folder / KEYFRAMES_FILE, poses, images, scan_map, scan_seeds)
        if len(poses) != len(graph.keyframes) or len(images) != len(graph.keyframes):
            raise GraphFileError(
                f"{folder}: {len(poses)} keyframe poses / {len(images)} images for {len(graph.keyframes)} keyframes"
            )
        return cls(graph, poses, images, scan_map, scan_seeds)


def check_output_folder(folder: Path) -> None:
    """A clear error for an output folder that cannot hold a memory, before any work is lost on it."""
    if folder.exists() and not folder.is_dir():
        raise InvalidInputError(f"output {folder} is a file; expected a folder (new, empty or a memory)")
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InvalidInputError(f"cannot create output folder {folder}: {exc.strerror}") from None
    if not os.access(folder.parent, os.W_OK | os.X_OK):
        raise InvalidInputError(f"output folder {folder}: {folder.parent} is not writable")
    if folder.is_dir():
        foreign = sorted(p.name for p in folder.iterdir() if p.name not in MEMORY_FILES)
        if foreign:
            raise InvalidInputError(f"output folder {folder} holds files that are not a memory ({foreign[:3]}); "
                                    "replacing it would delete them: use a new or empty folder")


def _check_arrays(path: Path, poses, images, scan_map, scan_seeds) -> None:
    """Shapes and dtypes the agent relies on, so a damaged file fails here and not in the middle of a run."""
    checks = (
        ("poses", poses, poses.ndim == 2 and poses.shape[1:] == (3,) and poses.dtype.kind == "f"),
        ("images", images, images.ndim == 4 and images.shape[3] == 3 and images.dtype == np.uint8),
        ("scan_map", scan_map, scan_map.ndim == 2 and scan_map.shape[1:] == (2,) and scan_map.dtype.kind == "f"),
        ("scan_seeds", scan_seeds, scan_seeds.ndim == 2 and scan_seeds.shape[1:] == (2,) and scan_seeds.dtype.kind == "f"),
    )
    for name, arr, ok in checks:
        if not ok:
            raise GraphFileError(f"{path}: array {name!r} has shape {arr.shape} and dtype {arr.dtype}, not what a "
                                 "memory holds")
        if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            raise GraphFileError(f"{path}: array {name!r} holds NaN or infinite values")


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
    return build_scan_map((depth_of(i) for i in range(len(tour))), poses, tour_scan_config(tour)), seeds


def tour_scan_config(tour):
    """Scan settings for the tour's depth camera (its meta's field of view, height and range), the built-in
    camera's for posed images that do not say."""
    from mgnav.scan_match import ScanConfig

    meta = getattr(tour, "meta", None) or {}
    config = ScanConfig()
    if "hfov" not in meta or "camera_height" not in meta:
        return config
    return config.for_camera(float(meta["hfov"]), float(meta["camera_height"]), meta.get("max_depth"))
