"""Training pairs for the geometry model: two views of one scene with overlapping fields of view, the pose of
the second camera in the first one's robot frame, and coarse depth of both.

A pair is accepted when enough of the first view's surface points, back-projected with its depth, land
inside the second view and agree with the second view's own depth (so occluded points do not count). Pairs
are cached in per-scene-block shards (`.npz`, written atomically) so an interrupted generation resumes.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from mgnav.embodiment import DEFAULT
from mgnav.errors import ConfigError, InvalidInputError
from mgnav.frames import focal_length, relative
from mgnav.lab.training import render_missing_shards
from mgnav.sim.seeds import parse_seeds  # noqa: F401  (the one parser of seed ranges)

FIELDS = ("obs_rgb", "goal_rgb", "obs_depth", "goal_depth", "pose", "overlap", "seed")


@dataclass(frozen=True)
class PairConfig:
    image_size: int = 64  # stored RGB side (the model's input)
    depth_size: int = 16  # stored depth side (the depth head's output)
    hfov_deg: float = DEFAULT.depth_hfov
    max_depth: float = DEFAULT.max_depth
    min_distance: float = 0.2  # between the two camera centres, metres
    max_distance: float = 2.5
    yaw_noise_deg: float = 25.0  # around the heading that looks at a point the first view sees
    min_overlap: float = 0.2
    overlap_size: int = 32  # resolution of the overlap test
    pairs_per_scene: int = 24
    positions_per_scene: int = 64
    tries_per_pair: int = 6

    def __post_init__(self) -> None:
        if self.image_size % self.depth_size != 0:
            raise ConfigError(f"PairConfig: depth_size={self.depth_size} must divide image_size={self.image_size}")
        if not 0 < self.min_distance < self.max_distance:
            raise ConfigError(f"PairConfig: distance range [{self.min_distance}, {self.max_distance}] is invalid")
        if not 0.0 <= self.min_overlap < 1.0:
            raise ConfigError(f"PairConfig: min_overlap={self.min_overlap} must lie in [0, 1)")


class ViewSource(Protocol):
    """What pair generation needs from a scene: free camera positions and rendering."""

    def sample_positions(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n, 3) world positions of the camera (on navigable floor, at camera height)."""

    def render(self, position: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """rgb uint8 (H, W, 3) and depth float32 (H, W) or (H, W, 1): planar depth along the view axis, metres."""


# ----------------------------------------------------------------------------------------------------------
# Pinhole geometry in the frame of docs/interfaces.md (y up, yaw about +y, yaw 0 looks along -z).


def camera_axes(yaw: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World (forward, right, up) unit vectors of a camera with heading `yaw`."""
    s, c = math.sin(yaw), math.cos(yaw)
    return np.array([-s, 0.0, -c]), np.array([c, 0.0, -s]), np.array([0.0, 1.0, 0.0])


def unproject(depth: np.ndarray, position: np.ndarray, yaw: float, hfov_deg: float) -> np.ndarray:
    """(H*W, 3) world points of a square planar-depth image (pixel centres)."""
    size = depth.shape[0]
    f = focal_length(size, hfov_deg)
    centres = (np.arange(size) + 0.5 - size / 2.0) / f
    right, up = np.meshgrid(centres, -centres)  # rows go down the image
    fwd_w, right_w, up_w = camera_axes(yaw)
    d = depth.reshape(size, size, 1)
    pts = position + d * (fwd_w + right[..., None] * right_w + up[..., None] * up_w)
    return pts.reshape(-1, 3)


def project(points: np.ndarray, position: np.ndarray, yaw: float, size: int, hfov_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel column, row (float, pixel-centre convention) and planar depth of world points."""
    fwd_w, right_w, up_w = camera_axes(yaw)
    rel = points - position
    z = rel @ fwd_w
    f = focal_length(size, hfov_deg)
    safe = np.where(z > 1e-6, z, np.inf)
    col = f * (rel @ right_w) / safe + size / 2.0 - 0.5
    row = -f * (rel @ up_w) / safe + size / 2.0 - 0.5
    return col, row, z


def area_resize(image: np.ndarray, size: int) -> np.ndarray:
    """Block-average a square (S, S[, C]) image to (size, size[, C]); S must be a multiple of size."""
    s = image.shape[0]
    if s == size:
        return image
    if s % size:
        raise InvalidInputError(f"image side {s} is not a multiple of {size}")
    k = s // size
    out = image.reshape(size, k, size, k, *image.shape[2:]).astype(np.float32).mean(axis=(1, 3))
    return out


def view_overlap(
    depth_a: np.ndarray, pose_a: tuple[np.ndarray, float], depth_b: np.ndarray, pose_b: tuple[np.ndarray, float], cfg: PairConfig
) -> float:
    """Fraction of view A's valid pixels whose surface point is visible (in frame, not occluded) in view B."""
    da, db = area_resize(depth_a, cfg.overlap_size), area_resize(depth_b, cfg.overlap_size)
    valid = (da > 0.05) & (da < cfg.max_depth)
    if not valid.any():
        return 0.0
    pts = unproject(da, pose_a[0], pose_a[1], cfg.hfov_deg)[valid.reshape(-1)]
    col, row, z = project(pts, pose_b[0], pose_b[1], cfg.overlap_size, cfg.hfov_deg)
    c, r = np.round(col).astype(np.int64), np.round(row).astype(np.int64)
    inside = (z > 0.05) & (c >= 0) & (c < cfg.overlap_size) & (r >= 0) & (r < cfg.overlap_size)
    seen = np.zeros(len(pts), dtype=bool)
    surface = db[r[inside], c[inside]]
    seen[inside] = np.abs(surface - z[inside]) < 0.1 * z[inside] + 0.05
    return float(seen.mean())


def relative_pose_target(position_a: np.ndarray, yaw_a: float, position_b: np.ndarray, yaw_b: float) -> np.ndarray:
    """(forward, left, sin dyaw, cos dyaw) of camera B in camera A's robot frame."""
    f, l, dyaw = relative((position_a[0], position_a[2], yaw_a), (position_b[0], position_b[2], yaw_b))
    return np.array([f, l, math.sin(dyaw), math.cos(dyaw)], dtype=np.float32)


def swap_pose(pose: np.ndarray) -> np.ndarray:
    """Given B in A's frame (N, 4), A in B's frame: the inverse planar transform."""
    f, l, s, c = pose[..., 0], pose[..., 1], pose[..., 2], pose[..., 3]
    return np.stack((-(f * c + l * s), f * s - l * c, -s, c), axis=-1).astype(pose.dtype)


# ----------------------------------------------------------------------------------------------------------
# Pair generation


def _depth2d(depth: np.ndarray) -> np.ndarray:
    d = np.asarray(depth, dtype=np.float32)
    return d[..., 0] if d.ndim == 3 else d


def _rgb_at(rgb: np.ndarray, size: int) -> np.ndarray:
    return np.clip(np.rint(area_resize(rgb, size)), 0, 255).astype(np.uint8) if rgb.shape[0] != size else rgb


def scene_pairs(source: ViewSource, seed: int, cfg: PairConfig, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Up to `cfg.pairs_per_scene` accepted pairs of one scene, as arrays keyed by FIELDS."""
    positions = np.asarray(source.sample_positions(rng, cfg.positions_per_scene), dtype=np.float64)
    rows: dict[str, list] = {k: [] for k in FIELDS}
    if len(positions) < 2:
        return {k: np.asarray(v) for k, v in rows.items()}
    for _ in range(cfg.pairs_per_scene):
        i = int(rng.integers(len(positions)))
        pos_a, yaw_a = positions[i], float(rng.uniform(-math.pi, math.pi))
        rgb_a, depth_a = source.render(pos_a, yaw_a)
        depth_a = _depth2d(depth_a)
        dist = np.linalg.norm((positions - pos_a)[:, [0, 2]], axis=1)
        near = np.flatnonzero((dist >= cfg.min_distance) & (dist <= cfg.max_distance))
        surface = unproject(area_resize(depth_a, cfg.overlap_size), pos_a, yaw_a, cfg.hfov_deg)
        seen = surface[(area_resize(depth_a, cfg.overlap_size) < cfg.max_depth).reshape(-1)]
        if len(near) == 0 or len(seen) == 0:
            continue
        for _ in range(cfg.tries_per_pair):
            pos_b = positions[int(rng.choice(near))]
            target = seen[int(rng.integers(len(seen)))]
            d = target - pos_b
            yaw_b = math.atan2(-d[0], -d[2]) + math.radians(rng.uniform(-cfg.yaw_noise_deg, cfg.yaw_noise_deg))
            yaw_b = (yaw_b + math.pi) % (2 * math.pi) - math.pi
            rgb_b, depth_b = source.render(pos_b, yaw_b)
            depth_b = _depth2d(depth_b)
            overlap = view_overlap(depth_a, (pos_a, yaw_a), depth_b, (pos_b, yaw_b), cfg)
            if overlap < cfg.min_overlap:
                continue
            rows["obs_rgb"].append(_rgb_at(rgb_a, cfg.image_size))
            rows["goal_rgb"].append(_rgb_at(rgb_b, cfg.image_size))
            rows["obs_depth"].append(area_resize(np.minimum(depth_a, cfg.max_depth), cfg.depth_size).astype(np.float16))
            rows["goal_depth"].append(area_resize(np.minimum(depth_b, cfg.max_depth), cfg.depth_size).astype(np.float16))
            rows["pose"].append(relative_pose_target(pos_a, yaw_a, pos_b, yaw_b))
            rows["overlap"].append(np.float32(overlap))
            rows["seed"].append(np.int32(seed))
            break
    return {k: np.asarray(v) for k, v in rows.items()}


def concat_pairs(parts: Iterable[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    parts = [p for p in parts if len(p["pose"])]
    if not parts:
        raise InvalidInputError("no training pairs: every scene rejected all candidate pairs (min_overlap too high?)")
    return {k: np.concatenate([p[k] for p in parts]) for k in FIELDS}


# ----------------------------------------------------------------------------------------------------------
# Shards on disk


class PairShards:
    """A folder of `pairs_<first>-<last>.npz` files, one per block of consecutive scene seeds."""

    def __init__(self, folder: str | os.PathLike, cfg: PairConfig, seeds_per_shard: int = 10) -> None:
        self.folder = Path(folder)
        self.cfg = cfg
        self.seeds_per_shard = seeds_per_shard

    def _path(self, block: list[int]) -> Path:
        return self.folder / f"pairs_{block[0]:05d}-{block[-1]:05d}.npz"

    def ensure(self, seeds: list[int], make_source: Callable[[int], ViewSource], desc: str = "pairs") -> dict[str, np.ndarray]:
        """Generates the shards that are missing (progress bar per scene), then loads all of them."""
        def render(seed: int) -> dict[str, np.ndarray]:
            rng = np.random.default_rng([seed, 7919])  # pairs depend only on the scene seed
            source = make_source(seed)
            try:
                return scene_pairs(source, seed, self.cfg, rng)
            finally:
                close = getattr(source, "close", None)
                if close is not None:
                    close()

        blocks = render_missing_shards(seeds, self.seeds_per_shard, self._path, render, concat_pairs, desc)
        return concat_pairs(self._load(self._path(b)) for b in blocks)

    @staticmethod
    def _load(path: Path) -> dict[str, np.ndarray]:
        with np.load(path) as fh:
            return {k: fh[k] for k in FIELDS}


# ----------------------------------------------------------------------------------------------------------
# The simulator as a view source


CAMERA_HEIGHT = DEFAULT.sensor_height  # the built-in robot's (mgnav.embodiment)
AGENT_RADIUS = DEFAULT.radius
_CLEARANCE = 0.12  # kept free around the agent's footprint, beyond its radius
_WALL_HALF = 0.1


class WorldViews:
    """A `ViewSource` over a generated training or evaluation scene: the simulator's pybullet renderer at the
    agent's camera (128 px, hfov 90, area-resized to `image_size` as the agent's images are) and free floor
    positions: inside a room, clear of the walls and of every object's footprint by the agent radius plus a
    margin."""

    def __init__(self, seed: int, image_size: int = 64, render_size: int = DEFAULT.depth_width) -> None:
        from mgnav.sim.generate import generate_scene  # imported late: pybullet is only needed here
        from mgnav.sim.render import CameraConfig, SceneRenderer

        self.scene = generate_scene(seed)
        self.renderer = SceneRenderer(self.scene, CameraConfig(width=render_size, height=render_size, hfov=DEFAULT.depth_hfov))
        self.image_size = image_size
        margin = AGENT_RADIUS + _CLEARANCE
        self._keep_out = np.array(
            [o.footprint_aabb() for o in self.scene.objects], dtype=np.float64
        ).reshape(-1, 4) + np.array([-margin, -margin, margin, margin])
        inset = margin + _WALL_HALF
        self._rooms = np.array([r.bounds for r in self.scene.rooms], dtype=np.float64) + np.array([inset, inset, -inset, -inset])

    def _free(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        r = self._rooms
        in_room = ((x[:, None] >= r[:, 0]) & (x[:, None] <= r[:, 2]) & (z[:, None] >= r[:, 1]) & (z[:, None] <= r[:, 3])).any(1)
        k = self._keep_out
        blocked = ((x[:, None] >= k[:, 0]) & (x[:, None] <= k[:, 2]) & (z[:, None] >= k[:, 1]) & (z[:, None] <= k[:, 3])).any(1)
        return in_room & ~blocked

    def sample_positions(self, rng: np.random.Generator, n: int) -> np.ndarray:
        x0, z0, x1, z1 = self.scene.bounds
        found: list[np.ndarray] = []
        for _ in range(50):
            x, z = rng.uniform(x0, x1, 4 * n), rng.uniform(z0, z1, 4 * n)
            ok = self._free(x, z)
            found.append(np.stack((x[ok], np.full(ok.sum(), CAMERA_HEIGHT), z[ok]), axis=1))
            if sum(len(f) for f in found) >= n:
                break
        return np.concatenate(found)[:n]

    def render(self, position: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        views = self.renderer.render(np.asarray(position, dtype=np.float64), float(yaw))
        return views["rgb"], views["depth"]

    def close(self) -> None:
        self.renderer.close()


def world_source(seed: int, image_size: int = 64) -> WorldViews:
    return WorldViews(seed, image_size)


__all__ = [
    "PairConfig",
    "ViewSource",
    "PairShards",
    "scene_pairs",
    "view_overlap",
    "relative_pose_target",
    "swap_pose",
    "unproject",
    "project",
    "parse_seeds",
    "world_source",
]
