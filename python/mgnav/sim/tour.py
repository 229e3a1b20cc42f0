"""Posed demonstration tours: a walk through every room, looking around at a stop in each, recorded to a folder.

Folder layout (written to a temporary sibling folder, then renamed, so a killed run never leaves half a tour)::

    meta.json        version, scene id and seed, frame count, camera (resolution, hfov, camera height, K, and
                     max_depth, the sensor's range) of the depth images, and under "rgb" the RGB camera's when
                     the embodiment has its own
                     (absent: RGB is the same camera), room id and stop flag per frame
    poses.npy        (T, 7) float64: agent base position x y z (floor, y = 0) + rotation quaternion x y z w;
                     the camera sits `camera_height` above the base
    rgb/%06d.png     uint8 RGB
    depth/%06d.png   uint16, millimetres (0 .. 65535 mm)
    instance/%06d.npy int32 instance ids, -1 = none

`Tour.load(dir)` reads poses and metadata and images lazily.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from mgnav.errors import InvalidInputError, SceneError
from mgnav.io_utils import clean_stale_temps, current_umask, replace_dir
from mgnav.sim.render import yaw_quaternion
from mgnav.sim.world import AgentState, World, wrap_angle

TOUR_VERSION = 1


@dataclass(frozen=True)
class TourConfig:
    step: float = 0.25  # metres between frames while walking
    look_around: int = 12  # views per stop (360 / 12 = 30 degrees apart)
    turn_step: float = math.radians(30.0)  # the walk turns on the spot in steps no larger than this
    stops_per_large_room: int = 2
    large_room_area: float = 16.0

    def __post_init__(self) -> None:
        if not 0.05 <= self.step <= 2.0 or self.look_around < 1:
            raise InvalidInputError(f"tour step must be in [0.05, 2] m and look_around >= 1, got {self}")


def _room_stops(world: World, config: TourConfig) -> list[tuple[int, np.ndarray]]:
    """The most open navigable point of each room (two for large rooms, one per half)."""
    clearance = np.asarray(world.grid.clearance())
    rows, cols = np.nonzero(world.navigable)
    xz = world.grid.to_world(np.stack([rows, cols], 1).astype(np.int64)).astype(np.float64)
    clear = clearance[rows, cols]
    stops = []
    for room in world.scene.rooms:
        x0, z0, x1, z1 = room.bounds
        halves = [(x0, z0, x1, z1)]
        if room.area >= config.large_room_area and config.stops_per_large_room > 1:
            if x1 - x0 >= z1 - z0:
                halves = [(x0, z0, (x0 + x1) / 2, z1), ((x0 + x1) / 2, z0, x1, z1)]
            else:
                halves = [(x0, z0, x1, (z0 + z1) / 2), (x0, (z0 + z1) / 2, x1, z1)]
        for hx0, hz0, hx1, hz1 in halves:
            inside = (xz[:, 0] > hx0) & (xz[:, 0] < hx1) & (xz[:, 1] > hz0) & (xz[:, 1] < hz1)
            if inside.any():
                k = int(np.argmax(np.where(inside, clear, -1.0)))
                stops.append((room.id, np.array([xz[k, 0], 0.0, xz[k, 1]])))
    if not stops:
        raise SceneError(f"scene {world.scene.scene_id} has no navigable room to tour")
    return stops


def _order(world: World, stops: list[tuple[int, np.ndarray]]) -> list[tuple[int, np.ndarray]]:
    """Greedy nearest-next order by geodesic distance, starting in the living room when there is one."""
    first = next((i for i, (r, _) in enumerate(stops) if world.scene.rooms[r].type == "living_room"), 0)
    order, left = [stops[first]], [s for i, s in enumerate(stops) if i != first]
    while left:
        field_ = world.goal_field(order[-1][1][None])
        d = world.grid.lookup(field_, np.array([p[[0, 2]] for _, p in left]))
        k = int(np.argmin(d))
        order.append(left.pop(k))
    return order


def plan_tour(world: World, config: TourConfig | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Poses of a tour: positions (T, 3), yaws (T,), room id (T,), stop flag (T,) (True while looking around)."""
    config = config or TourConfig()
    stops = _order(world, _room_stops(world, config))
    positions: list[np.ndarray] = []
    yaws: list[float] = []
    rooms: list[int] = []
    at_stop: list[bool] = []

    def room_of(p: np.ndarray) -> int:
        r = world.scene.room_at(float(p[0]), float(p[2]))
        return -1 if r is None else r.id

    def emit(p: np.ndarray, yaw: float, stop: bool) -> None:
        positions.append(p.copy())
        yaws.append(wrap_angle(yaw))
        rooms.append(room_of(p))
        at_stop.append(stop)

    def turn_to(p: np.ndarray, target: float) -> None:
        cur = yaws[-1]
        delta = wrap_angle(target - cur)
        n = int(math.ceil(abs(delta) / config.turn_step - 1e-9))
        for k in range(1, n + 1):
            emit(p, cur + delta * k / n, False)

    def look_around(p: np.ndarray) -> None:
        base = yaws[-1] if yaws else 0.0
        for k in range(config.look_around):
            emit(p, base + 2 * math.pi * k / config.look_around, True)

    look_around(stops[0][1])
    for (_, a), (_, b) in zip(stops, stops[1:]):
        path = world.shortest_path(a, b)
        for p, q in zip(path[:-1], path[1:]):
            seg = q - p
            length = float(np.linalg.norm(seg))
            if length < 1e-6:
                continue
            heading = math.atan2(-seg[0], -seg[2])
            turn_to(p, heading)
            n = max(1, int(math.ceil(length / config.step)))
            for k in range(1, n + 1):
                emit(p + seg * k / n, heading, False)
        look_around(b)
    return np.array(positions), np.array(yaws), np.array(rooms, dtype=np.int32), np.array(at_stop)


def record_tour(world: World, out: str | os.PathLike[str], config: TourConfig | None = None, progress: bool = True) -> Tour:
    """Plan a tour of `world`, render every frame and write the folder `out` atomically."""
    positions, yaws, rooms, at_stop = plan_tour(world, config)

    def frame(i: int):
        obs = world.render(positions[i], yaws[i])
        return obs["rgb"], obs["depth"][:, :, 0], obs["instance"]

    cam = world.camera
    camera = {"width": cam.width, "height": cam.height, "hfov": cam.hfov, "camera_height": world.agent.camera_height,
              "intrinsics": cam.intrinsics().tolist(), "max_depth": world.embodiment.max_depth}
    if world.rgb_camera != cam:  # an embodiment with its own RGB camera: depth is `camera`'s, RGB this one's
        rc = world.rgb_camera
        camera["rgb"] = {"width": rc.width, "height": rc.height, "hfov": rc.hfov, "intrinsics": rc.intrinsics().tolist()}
    return write_tour_folder(out, positions, yaws, frame, camera, rooms.tolist(), at_stop,
                             world.scene.scene_id, world.scene.seed, progress)


def write_tour_folder(out: str | os.PathLike[str], positions: np.ndarray, yaws: np.ndarray, frame, camera: dict,
                      rooms: list[int], at_stop, scene_id: str, scene_seed: int, progress: bool = True) -> Tour:
    """Write a tour folder atomically: `frame(i) -> (rgb uint8 (H, W, 3+), depth metres (H, W), instance ids
    (H, W))` for each pose, `camera` the meta's width, height, hfov, camera_height and intrinsics (optionally
    max_depth and an "rgb" camera of its own). Used by
    `record_tour` and by tours recorded in other simulators (`mgnav.habitat.observations.write_tour`)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    clean_stale_temps(out.parent)  # folders of recordings killed hours ago (younger ones may be live)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp"))
    try:
        os.chmod(tmp, 0o777 & ~current_umask())  # mkdtemp's 0700 would hide a shared cache from other users
        for sub in ("rgb", "depth", "instance"):
            (tmp / sub).mkdir()
        for i in tqdm(range(len(positions)), desc="tour frames", disable=not progress):
            rgb, depth, instance = frame(i)
            cv2.imwrite(str(tmp / "rgb" / f"{i:06d}.png"), np.ascontiguousarray(rgb[:, :, 2::-1]))
            mm = np.clip(np.round(depth * 1000.0), 0, 65535).astype(np.uint16)
            cv2.imwrite(str(tmp / "depth" / f"{i:06d}.png"), mm)
            np.save(tmp / "instance" / f"{i:06d}.npy", np.asarray(instance).astype(np.int32))
        poses = np.concatenate([positions, np.array([yaw_quaternion(y) for y in yaws])], axis=1)
        np.save(tmp / "poses.npy", poses)
        meta = {
            "version": TOUR_VERSION,
            "scene_id": scene_id,
            "scene_seed": int(scene_seed),
            "frames": int(len(positions)),
            **{k: camera[k] for k in ("width", "height", "hfov", "camera_height", "intrinsics")},
            **({"rgb": camera["rgb"]} if "rgb" in camera else {}),  # RGB's own camera, when it has one
            # the depth camera's range: farther returns were clipped by the sensor (absent in older tours)
            **({"max_depth": float(camera["max_depth"])} if "max_depth" in camera else {}),
            "depth_scale": 1000.0,
            "rooms": list(rooms),
            "at_stop": [bool(s) for s in at_stop],
        }
        (tmp / "meta.json").write_text(json.dumps(meta))
        _replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return Tour.load(out)


def _replace_dir(tmp: Path, out: Path) -> None:
    replace_dir(tmp, out, fault="tour.replace")  # one-step swap: a kill never leaves the cache without a tour


class Tour:
    """A recorded tour, read lazily: `positions (T, 3)`, `rotations (T, 4)`, `rgb(i)`, `depth(i)`, `instance(i)`."""

    def __init__(self, root: Path, meta: dict, poses: np.ndarray) -> None:
        self.root = root
        self.meta = meta
        self.poses = poses

    @classmethod
    def load(cls, root: str | os.PathLike[str]) -> Tour:
        root = Path(root)
        try:
            meta = json.loads((root / "meta.json").read_text())
            poses = np.load(root / "poses.npy")
        except (OSError, ValueError) as exc:
            raise SceneError(f"{str(root)!r} is not a tour folder (meta.json + poses.npy): {exc}") from exc
        if meta.get("version") != TOUR_VERSION or poses.ndim != 2 or poses.shape != (meta.get("frames"), 7):
            raise SceneError(f"tour {str(root)!r} has version {meta.get('version')!r} / poses {poses.shape}; expected version {TOUR_VERSION}, ({meta.get('frames')}, 7)")
        return cls(root, meta, poses)

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    @property
    def positions(self) -> np.ndarray:
        return self.poses[:, :3]

    @property
    def camera_positions(self) -> np.ndarray:
        return self.positions + np.array([0.0, self.meta["camera_height"], 0.0])

    @property
    def rotations(self) -> np.ndarray:
        return self.poses[:, 3:]

    @property
    def yaws(self) -> np.ndarray:
        return np.array([wrap_angle(2 * math.atan2(q[1], q[3])) for q in self.rotations])

    @property
    def rooms(self) -> np.ndarray:
        return np.asarray(self.meta["rooms"], dtype=np.int32)

    def _index(self, i: int) -> int:
        if not -len(self) <= i < len(self):
            raise InvalidInputError(f"frame {i} out of range for a tour of {len(self)} frames")
        return i % len(self)

    def rgb(self, i: int) -> np.ndarray:
        img = cv2.imread(str(self.root / "rgb" / f"{self._index(i):06d}.png"), cv2.IMREAD_COLOR)
        if img is None:
            raise SceneError(f"tour frame {i} rgb is missing under {self.root}")
        return np.ascontiguousarray(img[:, :, ::-1])

    def depth(self, i: int) -> np.ndarray:
        mm = cv2.imread(str(self.root / "depth" / f"{self._index(i):06d}.png"), cv2.IMREAD_UNCHANGED)
        if mm is None:
            raise SceneError(f"tour frame {i} depth is missing under {self.root}")
        return (mm.astype(np.float32) / float(self.meta["depth_scale"]))[:, :, None]

    def instance(self, i: int) -> np.ndarray:
        return np.load(self.root / "instance" / f"{self._index(i):06d}.npy")

    def state(self, i: int) -> AgentState:
        i = self._index(i)
        return AgentState(self.positions[i], float(self.yaws[i]))

    def batches(self, batch_size: int = 32, with_depth: bool = True, with_instance: bool = True) -> Iterator[dict[str, np.ndarray]]:
        """Yields dicts of stacked frames: index (B,), rgb (B, H, W, 3), depth, instance, positions, rotations."""
        if batch_size < 1:
            raise InvalidInputError(f"batch_size must be >= 1, got {batch_size}")
        for start in range(0, len(self), batch_size):
            idx = np.arange(start, min(start + batch_size, len(self)))
            batch = {"index": idx, "rgb": np.stack([self.rgb(int(i)) for i in idx]), "positions": self.positions[idx], "rotations": self.rotations[idx]}
            if with_depth:
                batch["depth"] = np.stack([self.depth(int(i)) for i in idx])
            if with_instance:
                batch["instance"] = np.stack([self.instance(int(i)) for i in idx])
            yield batch
