"""Frames for place-recognition training: camera poses sampled in the free space of training-split scenes,
rendered in pairs of nearby, overlapping views, and cached per scene on disk.

Poses are drawn from the scene description itself (room interiors minus a margin, outside every object's
footprint), so training data needs the renderer only, not the agent's motion model.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from mgnav.embodiment import DEFAULT
from mgnav.errors import ConfigError
from mgnav.io_utils import atomic_write

CAMERA_HEIGHT = DEFAULT.sensor_height  # the built-in robot's (mgnav.embodiment)
TRAIN_SEEDS = range(0, 1000)


@dataclass(frozen=True)
class PairConfig:
    places: int = 24  # places per scene; two views each
    wall_margin: float = 0.45  # metres kept from room walls
    object_margin: float = 0.3  # metres kept from object footprints
    max_offset: float = 1.0  # the second view is within this distance of the first...
    max_turn_deg: float = 45.0  # ...and turned by at most this much
    resolution: int = DEFAULT.depth_width  # rendered side (the simulator's default camera)


@dataclass(frozen=True)
class PositiveRule:
    """Two frames of one scene show the same place when their cameras are this close in position and heading.

    Frames that are not positives but still close (within `ignore_distance` and `ignore_turn_deg`) see much of
    the same scene: they are left out of the loss instead of being pushed apart, so the encoder is not taught
    to separate views a localizer must find alike (the "grey zone" of place-recognition training)."""

    max_distance: float = 1.0
    max_turn_deg: float = 50.0
    ignore_distance: float = 2.5
    ignore_turn_deg: float = 90.0

    def _geometry(self, positions: np.ndarray, yaws: np.ndarray, scene: np.ndarray):
        d = np.linalg.norm(positions[:, None, [0, 2]] - positions[None, :, [0, 2]], axis=-1)
        turn = np.abs((yaws[:, None] - yaws[None, :] + math.pi) % (2 * math.pi) - math.pi)
        return d, turn, scene[:, None] == scene[None, :]

    def mask(self, positions: np.ndarray, yaws: np.ndarray, scene: np.ndarray) -> np.ndarray:
        d, turn, same_scene = self._geometry(positions, yaws, scene)
        same = same_scene & (d <= self.max_distance) & (turn <= math.radians(self.max_turn_deg))
        np.fill_diagonal(same, False)
        return same

    def ignore_mask(self, positions: np.ndarray, yaws: np.ndarray, scene: np.ndarray) -> np.ndarray:
        """Pairs neither positive nor negative (the diagonal included)."""
        d, turn, same_scene = self._geometry(positions, yaws, scene)
        grey = same_scene & (d <= self.ignore_distance) & (turn <= math.radians(self.ignore_turn_deg))
        grey &= ~self.mask(positions, yaws, scene)
        np.fill_diagonal(grey, True)
        return grey


def free_positions(scene, rng: np.random.Generator, n: int, cfg: PairConfig, tries: int = 200) -> np.ndarray:
    """`n` floor points (x, z) inside rooms and clear of objects; fewer if the scene is too crowded."""
    rooms = [r for r in scene.rooms if (r.bounds[2] - r.bounds[0]) > 2 * cfg.wall_margin and (r.bounds[3] - r.bounds[1]) > 2 * cfg.wall_margin]
    if not rooms:
        raise ConfigError(f"scene {scene.scene_id}: no room is wider than twice the wall margin {cfg.wall_margin} m")
    area = np.array([r.area for r in rooms])
    boxes = np.array([o.footprint_aabb() for o in scene.objects]).reshape(-1, 4)
    out: list[tuple[float, float]] = []
    for _ in range(n * tries):
        if len(out) == n:
            break
        r = rooms[rng.choice(len(rooms), p=area / area.sum())]
        x0, z0, x1, z1 = r.bounds
        x = rng.uniform(x0 + cfg.wall_margin, x1 - cfg.wall_margin)
        z = rng.uniform(z0 + cfg.wall_margin, z1 - cfg.wall_margin)
        m = cfg.object_margin
        if len(boxes) and np.any((boxes[:, 0] - m <= x) & (x <= boxes[:, 2] + m) & (boxes[:, 1] - m <= z) & (z <= boxes[:, 3] + m)):
            continue
        out.append((x, z))
    return np.array(out, np.float64).reshape(-1, 2)


def render_scene_pairs(seed: int, cfg: PairConfig = PairConfig()) -> dict[str, np.ndarray]:
    """Two views per place of scene `seed`: rgb (2P, S, S, 3) uint8, positions (2P, 3), yaws (2P,)."""
    from mgnav.sim.generate import generate_scene
    from mgnav.sim.render import CameraConfig, SceneRenderer

    scene = generate_scene(seed)
    rng = np.random.default_rng([seed, 7919])
    renderer = SceneRenderer(scene, CameraConfig(width=cfg.resolution, height=cfg.resolution))
    try:
        anchors = free_positions(scene, rng, cfg.places, cfg)
        rgb, positions, yaws = [], [], []
        for x, z in anchors:
            yaw = rng.uniform(-math.pi, math.pi)
            # the second view: a short step in any direction, kept only if it is free space too
            for _ in range(20):
                step, direction = rng.uniform(0, cfg.max_offset), rng.uniform(-math.pi, math.pi)
                x2, z2 = x + step * math.cos(direction), z + step * math.sin(direction)
                if scene.room_at(x2, z2) is not None:
                    break
            else:
                x2, z2 = x, z
            yaw2 = yaw + math.radians(rng.uniform(-cfg.max_turn_deg, cfg.max_turn_deg))
            for px, pz, pyaw in ((x, z, yaw), (x2, z2, yaw2)):
                eye = np.array([px, CAMERA_HEIGHT, pz])
                rgb.append(renderer.render(eye, pyaw)["rgb"])
                positions.append(eye)
                yaws.append((pyaw + math.pi) % (2 * math.pi) - math.pi)
    finally:
        renderer.close()
    return {"rgb": np.stack(rgb), "positions": np.array(positions, np.float32), "yaws": np.array(yaws, np.float32)}


@dataclass
class PlaceFrames:
    rgb: np.ndarray  # (N, S, S, 3) uint8
    positions: np.ndarray  # (N, 3)
    yaws: np.ndarray  # (N,)
    scene: np.ndarray  # (N,) scene seed of each frame

    def __len__(self) -> int:
        return len(self.rgb)


def load_place_frames(seeds: list[int], folder: str | os.PathLike, cfg: PairConfig = PairConfig(), desc: str = "rendering scenes") -> PlaceFrames:
    """Render (or read back) the pairs of every scene in `seeds`; one cached file per scene, so an interrupted
    run resumes where it stopped."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    parts = []
    for seed in tqdm(seeds, desc=desc, unit="scene"):
        path = folder / f"scene_{seed:05d}_p{cfg.places}_r{cfg.resolution}_o{cfg.max_offset:g}_t{cfg.max_turn_deg:g}.npz"
        data = None
        if path.is_file():
            try:
                with np.load(path) as f:
                    data = {k: f[k] for k in ("rgb", "positions", "yaws")}
            except (OSError, KeyError, ValueError, EOFError):
                data = None
        if data is None:
            data = render_scene_pairs(seed, cfg)

            def write(tmp: Path, d: dict = data) -> None:
                with open(tmp, "wb") as fh:
                    np.savez(fh, **d)

            atomic_write(path, write)
        parts.append((seed, data))
    return PlaceFrames(
        rgb=np.concatenate([d["rgb"] for _, d in parts]),
        positions=np.concatenate([d["positions"] for _, d in parts]),
        yaws=np.concatenate([d["yaws"] for _, d in parts]),
        scene=np.concatenate([np.full(len(d["rgb"]), s, np.int64) for s, d in parts]),
    )
