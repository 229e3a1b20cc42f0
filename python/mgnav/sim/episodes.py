"""ImageNav and InstanceImageNav episodes: generation, Habitat's JSON layout, validated loading.

File layout (`.json` or `.json.gz`), following habitat-lab's datasets::

    {"version": 1, "task": "imagenav" | "instance-imagenav", "episodes": [
      {"episode_id": "3", "scene_id": "mgnav_01000", "scene_seed": 1000,
       "start_position": [x, y, z], "start_rotation": [x, y, z, w],
       "info": {"geodesic_distance": d0, "euclidean_distance": e, "difficulty": "easy" | "medium" | "hard"},
       "goals": [{"position": [x, y, z], "radius": null, "object_id": 12 | null, "object_category": "bed" | null,
                  "view_points": [{"agent_state": {"position": [...], "rotation": [...]}}],
                  "image_goals": [{"position": [...], "rotation": [...], "hfov": 90, "image_dimensions": [W, H],
                                   "frame_coverage": f, "object_coverage": c}]}],
       "goal_object_id": 12, "goal_image_id": 0, "object_category": "bed"}   # InstanceImageNav only
    ]}

`image_goals[].position` is the camera position (agent base + camera height). Goal images are not stored: they
are rendered from these camera parameters (`render_goal`), as Habitat's sensors do.

Difficulty bins on the geodesic start distance d0 (those of the ImageNav benchmarks on Gibson):
easy 1.5 <= d0 < 3 m, medium 3 <= d0 < 5 m, hard 5 <= d0 <= 20 m; generation cycles the bins so a set is
balanced. Success is measured to the goal position (ImageNav) or to the nearest view point (InstanceImageNav).
"""

from __future__ import annotations

import gzip
import json
import math
import os
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from mgnav.errors import ConfigError, EpisodeError
from mgnav.sim.categories import CATEGORIES
from mgnav.sim.render import yaw_quaternion
from mgnav.io_utils import atomic_write_bytes
from mgnav.sim.world import World, yaw_from_quaternion

EPISODE_VERSION = 1
TASKS = ("imagenav", "instance-imagenav")
DIFFICULTY_BINS: dict[str, tuple[float, float]] = {"easy": (1.5, 3.0), "medium": (3.0, 5.0), "hard": (5.0, 20.0)}


def check_task(task: str) -> str:
    if task not in TASKS:
        raise ConfigError(f"unknown task {task!r}; expected one of {', '.join(TASKS)}")
    return task


def difficulty_of(d0: float) -> str | None:
    for name, (lo, hi) in DIFFICULTY_BINS.items():
        if lo <= d0 < hi or (name == "hard" and d0 == hi):
            return name
    return None


@dataclass
class ImageGoal:
    """Camera that renders the goal image: camera position (3,), rotation xyzw, hfov degrees, (W, H)."""

    position: list[float]
    rotation: list[float]
    hfov: float
    image_dimensions: list[int]
    frame_coverage: float = 0.0
    object_coverage: float = 0.0


@dataclass
class ViewPoint:
    position: list[float]
    rotation: list[float]


@dataclass
class Goal:
    position: list[float]
    radius: float | None = None
    object_id: int | None = None
    object_category: str | None = None
    view_points: list[ViewPoint] = field(default_factory=list)
    image_goals: list[ImageGoal] = field(default_factory=list)


@dataclass
class Episode:
    episode_id: str
    scene_id: str
    scene_seed: int
    task: str
    start_position: list[float]
    start_rotation: list[float]
    goals: list[Goal]
    geodesic_distance: float
    euclidean_distance: float
    difficulty: str
    goal_image_id: int = 0

    @property
    def start_yaw(self) -> float:
        return yaw_from_quaternion(self.start_rotation)

    @property
    def goal(self) -> Goal:
        return self.goals[0]

    @property
    def image_goal(self) -> ImageGoal:
        return self.goal.image_goals[self.goal_image_id]

    def success_points(self) -> np.ndarray:
        """(G, 3) points the success distance is measured to: view points (InstanceImageNav) or goal positions."""
        if self.task == "instance-imagenav":
            return np.array([vp.position for g in self.goals for vp in g.view_points], dtype=np.float64)
        return np.array([g.position for g in self.goals], dtype=np.float64)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "episode_id": self.episode_id,
            "scene_id": self.scene_id,
            "scene_seed": self.scene_seed,
            "start_position": list(self.start_position),
            "start_rotation": list(self.start_rotation),
            "info": {"geodesic_distance": self.geodesic_distance, "euclidean_distance": self.euclidean_distance, "difficulty": self.difficulty},
            "goals": [
                {
                    "position": g.position,
                    "radius": g.radius,
                    "object_id": g.object_id,
                    "object_category": g.object_category,
                    "view_points": [{"agent_state": {"position": v.position, "rotation": v.rotation}} for v in g.view_points],
                    "image_goals": [vars(ig).copy() for ig in g.image_goals],
                }
                for g in self.goals
            ],
            "goal_image_id": self.goal_image_id,
        }
        if self.task == "instance-imagenav":
            d["goal_object_id"] = self.goal.object_id
            d["object_category"] = self.goal.object_category
        return d

    @classmethod
    def from_dict(cls, d: Any, task: str) -> Episode:
        try:
            if not isinstance(d, dict):
                raise TypeError(f"episode is a {type(d).__name__}, not an object")
            goals = []
            for g in d["goals"]:
                goals.append(
                    Goal(
                        position=_vec(g["position"], 3, "goal position"),
                        radius=None if g.get("radius") is None else float(g["radius"]),
                        object_id=None if g.get("object_id") is None else int(g["object_id"]),
                        object_category=g.get("object_category"),
                        view_points=[ViewPoint(_vec(v["agent_state"]["position"], 3, "view point"), _vec(v["agent_state"]["rotation"], 4, "view rotation")) for v in g.get("view_points", [])],
                        image_goals=[
                            ImageGoal(
                                position=_vec(ig["position"], 3, "image goal position"),
                                rotation=_vec(ig["rotation"], 4, "image goal rotation"),
                                hfov=float(ig["hfov"]),
                                image_dimensions=[int(v) for v in ig["image_dimensions"]],
                                frame_coverage=float(ig.get("frame_coverage", 0.0)),
                                object_coverage=float(ig.get("object_coverage", 0.0)),
                            )
                            for ig in g["image_goals"]
                        ],
                    )
                )
            info = d["info"]
            ep = cls(
                episode_id=str(d["episode_id"]),
                scene_id=str(d["scene_id"]),
                scene_seed=int(d["scene_seed"]),
                task=task,
                start_position=_vec(d["start_position"], 3, "start_position"),
                start_rotation=_vec(d["start_rotation"], 4, "start_rotation"),
                goals=goals,
                geodesic_distance=float(info["geodesic_distance"]),
                euclidean_distance=float(info["euclidean_distance"]),
                difficulty=str(info["difficulty"]),
                goal_image_id=int(d.get("goal_image_id", 0)),
            )
        except EpisodeError:
            raise
        except (KeyError, TypeError, ValueError, IndexError, OverflowError) as exc:
            raise EpisodeError(f"malformed episode {d.get('episode_id', '?') if isinstance(d, dict) else '?'}: {exc!r}") from exc
        ep.validate()
        return ep

    def validate(self) -> None:
        if not self.goals:
            raise EpisodeError(f"episode {self.episode_id} has no goals")
        if not all(g.image_goals for g in self.goals) or not 0 <= self.goal_image_id < len(self.goal.image_goals):
            raise EpisodeError(f"episode {self.episode_id}: goal_image_id {self.goal_image_id} has no image goal")
        if abs(np.linalg.norm(self.start_rotation) - 1) > 1e-3:
            raise EpisodeError(f"episode {self.episode_id}: start_rotation {self.start_rotation} is not a unit quaternion")
        if not math.isfinite(self.geodesic_distance) or self.geodesic_distance < 0:
            raise EpisodeError(f"episode {self.episode_id}: geodesic_distance {self.geodesic_distance} is not a finite distance")
        if self.task == "instance-imagenav":
            g = self.goal
            if g.object_id is None or g.object_category not in CATEGORIES or not g.view_points:
                raise EpisodeError(f"episode {self.episode_id}: an InstanceImageNav goal needs object_id, a known object_category and view points")


def _vec(v: Any, n: int, what: str) -> list[float]:
    out = [float(x) for x in v]
    if len(out) != n or not all(math.isfinite(x) for x in out):
        raise EpisodeError(f"{what} must be {n} finite numbers, got {v!r}")
    return out


# ---- files ---------------------------------------------------------------------------------------------------


def save_episodes(path: str | os.PathLike[str], episodes: Sequence[Episode]) -> None:
    """Write episodes atomically; gzip when the name ends in .gz."""
    tasks = {e.task for e in episodes}
    if len(tasks) > 1:
        raise EpisodeError(f"one file holds one task, got {sorted(tasks)}")
    task = tasks.pop() if tasks else "imagenav"
    data = json.dumps({"version": EPISODE_VERSION, "task": task, "episodes": [e.to_dict() for e in episodes]}).encode()
    path = Path(path)
    atomic_write_bytes(path, gzip.compress(data, mtime=0) if path.suffix == ".gz" else data)


def read_episode_json(path: str | os.PathLike[str]) -> Any:
    """The JSON of an episode file, gzipped or not, in any layout; `EpisodeError` when it cannot be read."""
    path = Path(path)
    try:
        raw = path.read_bytes()
        return json.loads(gzip.decompress(raw) if raw[:2] == b"\x1f\x8b" else raw)
    except FileNotFoundError as exc:
        raise EpisodeError(f"episode file {str(path)!r} does not exist") from exc
    except (OSError, EOFError, UnicodeDecodeError, json.JSONDecodeError, gzip.BadGzipFile, zlib.error,
            RecursionError) as exc:
        raise EpisodeError(f"episode file {str(path)!r} does not parse: {exc}") from exc


def episodes_from_json(data: Any, path: str | os.PathLike[str]) -> list[Episode]:
    """The episodes of a file in the project's layout, already read (`read_episode_json`)."""
    path = Path(path)
    if not isinstance(data, dict) or "episodes" not in data or not isinstance(data["episodes"], list):
        raise EpisodeError(f"episode file {str(path)!r} has no 'episodes' list")
    if data.get("version") != EPISODE_VERSION:
        raise EpisodeError(f"episode file {str(path)!r} has version {data.get('version')!r}, expected {EPISODE_VERSION}")
    task = data.get("task")
    if task not in TASKS:
        raise EpisodeError(f"episode file {str(path)!r} has unknown task {task!r}")
    return [Episode.from_dict(e, task) for e in data["episodes"]]


def load_episodes(path: str | os.PathLike[str]) -> list[Episode]:
    return episodes_from_json(read_episode_json(path), path)


# ---- generation ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EpisodeConfig:
    min_goal_depth: float = 0.8  # an ImageNav goal view whose median depth is smaller shows a bare wall
    min_object_coverage: float = 0.01  # fraction of the goal image the goal instance must cover
    view_distances: tuple[float, ...] = (0.4, 0.7, 1.0, 1.3)  # from the object's footprint edge
    view_angles: int = 16
    tries: int = 200


def render_goal(world: World, episode: Episode) -> dict[str, np.ndarray]:
    """Render the goal image of `episode` (rgb, depth, instance) with `world`'s camera from the stored pose. An
    ImageNav goal is a place, and its image is what the evaluated robot sees there (habitat-lab's
    ImageGoalSensor renders it with the agent's own sensor): its camera height above the goal. An InstanceImageNav
    goal image is a fixed photograph of the object: it keeps its stored camera position."""
    ig = episode.image_goal
    cam = np.asarray(ig.position)
    if episode.task == "imagenav":
        floor = np.asarray(episode.goals[0].position)
        cam = np.array([cam[0], floor[1] + world.agent.camera_height, cam[2]])
    base = cam - np.array([0.0, world.agent.camera_height, 0.0])
    return world.render(base, yaw_from_quaternion(ig.rotation))


def _bin_for(index: int) -> str:
    return tuple(DIFFICULTY_BINS)[index % len(DIFFICULTY_BINS)]


def _image_goal(world: World, base: np.ndarray, yaw: float, coverage: float = 0.0) -> ImageGoal:
    cam = base + np.array([0.0, world.agent.camera_height, 0.0])
    rgb = world.rgb_camera  # goal images are RGB: the RGB camera's intrinsics (the depth camera's may differ)
    return ImageGoal(cam.tolist(), list(yaw_quaternion(yaw)), rgb.hfov, [rgb.width, rgb.height], 1.0, coverage)


def _start_for(world: World, rng: np.random.Generator, targets: np.ndarray, want: str, tries: int) -> tuple[np.ndarray, float] | None:
    lo, hi = DIFFICULTY_BINS[want]
    field_ = world.goal_field(targets)
    for _ in range(tries):
        start = world.sample_navigable(rng)
        d0 = float(world.grid.lookup(field_, start[[0, 2]][None])[0])
        if lo <= d0 < hi:
            d0 = world.geodesic_to_goals(start, targets)  # the exact query the tests re-run
            if lo <= d0 < hi:
                return start, d0
    return None


def imagenav_episode(world: World, rng: np.random.Generator, episode_id: str, difficulty: str, config: EpisodeConfig = EpisodeConfig()) -> Episode | None:
    """An ImageNav episode of the given difficulty, or None when this scene offers none after `config.tries`."""
    for _ in range(max(1, config.tries // 20)):
        goal = world.sample_navigable(rng, min_clearance=0.1)
        yaw = float(rng.uniform(-math.pi, math.pi))
        view = world.render(goal, yaw)
        if float(np.median(view["depth"])) < config.min_goal_depth:
            continue
        found = _start_for(world, rng, goal[None], difficulty, 20)
        if found is None:
            continue
        start, d0 = found
        return Episode(
            episode_id=episode_id, scene_id=world.scene.scene_id, scene_seed=world.scene.seed, task="imagenav",
            start_position=start.tolist(), start_rotation=list(yaw_quaternion(float(rng.uniform(-math.pi, math.pi)))),
            goals=[Goal(position=goal.tolist(), image_goals=[_image_goal(world, goal, yaw)])],
            geodesic_distance=d0, euclidean_distance=float(np.linalg.norm(start - goal)), difficulty=difficulty,
        )
    return None


def object_view_points(world: World, obj_id: int, config: EpisodeConfig = EpisodeConfig()) -> list[ViewPoint]:
    """Navigable poses around object `obj_id` facing it, from which a ray to its centre hits it first."""
    obj = world.scene.objects[obj_id]
    x0, z0, x1, z1 = obj.footprint_aabb()
    cx, cy, cz = obj.center
    reach = 0.5 * math.hypot(x1 - x0, z1 - z0)
    out = []
    for d in config.view_distances:
        for k in range(config.view_angles):
            a = 2 * math.pi * k / config.view_angles
            p = np.array([cx + (reach + d) * math.cos(a), 0.0, cz + (reach + d) * math.sin(a)])
            if not world.is_navigable(p) or world.collides(p):
                continue
            eye = p + np.array([0.0, world.agent.camera_height, 0.0])
            if not world.visible_object(eye, obj_id, np.array([[cx, cy, cz]]))[0]:
                continue
            yaw = math.atan2(-(cx - p[0]), -(cz - p[2]))  # forward (-sin, -cos) points at the object
            out.append(ViewPoint(p.tolist(), list(yaw_quaternion(yaw))))
    return out


def instance_imagenav_episode(world: World, rng: np.random.Generator, episode_id: str, difficulty: str, config: EpisodeConfig = EpisodeConfig()) -> Episode | None:
    """An InstanceImageNav episode: a random object instance, its view points, one goal image of it."""
    candidates = [o.id for o in world.scene.objects]
    for _ in range(max(1, config.tries // 20)):
        obj = world.scene.objects[candidates[int(rng.integers(len(candidates)))]]
        vps = object_view_points(world, obj.id, config)
        if not vps:
            continue
        image_goal = None
        for k in rng.permutation(len(vps))[:4]:
            vp = vps[int(k)]
            view = world.render(vp.position, yaw_from_quaternion(vp.rotation))
            coverage = float((view["instance"] == obj.id).mean())
            if coverage >= config.min_object_coverage:
                image_goal = _image_goal(world, np.asarray(vp.position), yaw_from_quaternion(vp.rotation), coverage)
                break
        if image_goal is None:
            continue
        targets = np.array([v.position for v in vps])
        found = _start_for(world, rng, targets, difficulty, 20)
        if found is None:
            continue
        start, d0 = found
        return Episode(
            episode_id=episode_id, scene_id=world.scene.scene_id, scene_seed=world.scene.seed, task="instance-imagenav",
            start_position=start.tolist(), start_rotation=list(yaw_quaternion(float(rng.uniform(-math.pi, math.pi)))),
            goals=[Goal(position=list(obj.center), object_id=obj.id, object_category=obj.category, view_points=vps, image_goals=[image_goal])],
            geodesic_distance=d0, euclidean_distance=float(np.min(np.linalg.norm(targets - start, axis=1))), difficulty=difficulty,
        )
    return None


def generate_episodes(
    task: str,
    worlds: Iterable[World],
    episodes_per_scene: int,
    seed: int = 0,
    config: EpisodeConfig = EpisodeConfig(),
    progress: bool = True,
) -> list[Episode]:
    """Episodes for each world, difficulty bins cycled; episode ids are unique within the returned list."""
    make = imagenav_episode if check_task(task) == "imagenav" else instance_imagenav_episode
    out: list[Episode] = []
    worlds = list(worlds)
    bar = tqdm(total=len(worlds) * episodes_per_scene, desc=f"{task} episodes", disable=not progress)
    for world in worlds:
        # hand-made scenes have seed -1: their name keys the stream instead
        scene_key = world.scene.seed if world.scene.seed >= 0 else zlib.crc32(world.scene.scene_id.encode())
        rng = np.random.default_rng([seed, scene_key, TASKS.index(task)])
        made = 0
        for k in range(episodes_per_scene * 6):  # a bin a small scene cannot offer is skipped, not fatal
            if made == episodes_per_scene:
                break
            ep = make(world, rng, str(len(out)), _bin_for(made + k), config)
            if ep is not None:
                out.append(ep)
                made += 1
                bar.update(1)
    bar.close()
    return out
