"""Rendered (view, goal image) pairs for the goal-view check, cached per shard of scenes on disk.

Per goal (a pose at the end of a 1-3 m expert path, looking along its last segment give or take 30 degrees, as
`mgnav policy-eval` draws image-goal approaches), the views are the cases a stop decision meets: near the goal
facing its way (the positives), on the approach path 0.5-3 m back facing the goal (stopping short), near it
but turned away, anywhere else in the scene, half of those facing the goal's way (look-alike places), and with
`around` set, 1.2-2.5 m from the goal on any side, half of those facing its way: the same room from past or
beside the goal camera, where a policy that stops once the goal view fills its image stands. With `camera` set,
every image is that robot's view as the agent hands it to the check (`mgnav.lab.training.delivered_camera`).
Each view carries its geodesic distance to the goal, its turn from the goal's heading and the goal camera's
pose in its robot frame; `labels` turns those into the check's targets.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mgnav.embodiment import Embodiment
from mgnav.lab.training import render_missing_shards

SEEDS_PER_SHARD = 20
KINDS = ("near", "approach", "turned", "elsewhere", "around")


@dataclass(frozen=True)
class PairPlan:
    goals_per_scene: int = 8
    near: int = 3  # views per goal of each kind
    approach: int = 3
    turned: int = 1
    elsewhere: int = 3
    around: int = 0  # (0: the shipped network's pairs, drawn exactly as before the kind existed)
    near_radius: float = 0.8  # metres around the goal the "near" and "turned" views stand in
    near_turn_deg: float = 45.0  # ...and how far the "near" ones turn from the goal's heading
    approach_max: float = 3.0  # metres back along the approach path
    around_range: tuple[float, float] = (1.2, 2.5)  # metres from the goal the "around" views stand
    size: int = 64  # stored side of every image (area resize of the 128 px render)
    camera: str = ""  # the camera the pairs are rendered with, as Embodiment JSON ("": the built-in robot's)

    @property
    def per_goal(self) -> int:
        return self.near + self.approach + self.turned + self.elsewhere + self.around

    @property
    def counts(self) -> tuple[int, ...]:
        return self.near, self.approach, self.turned, self.elsewhere, self.around


def _resize(image: np.ndarray, size: int) -> np.ndarray:
    import cv2

    return cv2.resize(np.ascontiguousarray(image), (size, size), interpolation=cv2.INTER_AREA)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _half_facing(rng: np.random.Generator, goal_yaw: float) -> float:
    """A heading within 30 degrees of the goal's half the time (a look-alike view), else any heading."""
    if rng.random() < 0.5:
        yaw = _wrap(goal_yaw + math.radians(rng.uniform(-30, 30)))
    else:
        yaw = float(rng.uniform(-math.pi, math.pi))
    return yaw


def _yaw_toward(d: np.ndarray) -> float:
    return math.atan2(-float(d[0]), -float(d[1]))


def _point_back(path: np.ndarray, back: float) -> tuple[np.ndarray, np.ndarray]:
    """The point `back` metres before the end of `path` (N, 2) along it, and the path's direction there."""
    for i in range(len(path) - 1, 0, -1):
        seg = path[i] - path[i - 1]
        length = float(np.linalg.norm(seg))
        if back <= length or i == 1:
            t = max(0.0, 1.0 - back / max(length, 1e-9))
            return path[i - 1] + t * seg, seg
        back -= length
    return path[0], path[-1] - path[0]


def scene_pairs(seed: int, plan: PairPlan) -> dict[str, np.ndarray]:
    """Every pair of one scene (depends only on the seed): views, goal images, and per view the goal index,
    kind, geodesic distance, turn from the goal's heading and the goal camera's (forward, left)."""
    from mgnav.lab.policy_data import world_to_robot_batch
    from mgnav.lab.sim_expert import WorldExpert, sample_start_goal

    rng = np.random.default_rng([seed, 7919])
    camera = Embodiment.from_dict(json.loads(plan.camera)) if plan.camera else None
    world = WorldExpert.from_seed(seed, embodiment=camera)
    goals, views, meta = [], [], []
    try:
        while len(goals) < plan.goals_per_scene:
            drawn = sample_start_goal(world, rng, 1.0, plan.approach_max)
            if drawn is None:
                break
            path = np.asarray(drawn.path, dtype=np.float64)
            goal = path[-1]
            goal_yaw = _wrap(_yaw_toward(path[-1] - path[-2]) + math.radians(float(rng.normal(0, 30))))
            g = len(goals)
            goals.append(_resize(world.render(float(goal[0]), float(goal[1]), goal_yaw)[0], plan.size))
            poses = []
            for kind, count in zip(KINDS, plan.counts):
                for _ in range(count):
                    for _try in range(50):
                        if kind in ("near", "turned"):
                            r, a = plan.near_radius * math.sqrt(rng.random()), rng.uniform(-math.pi, math.pi)
                            p = goal + r * np.array([math.cos(a), math.sin(a)])
                            turn = (math.radians(rng.uniform(-plan.near_turn_deg, plan.near_turn_deg)) if kind == "near"
                                    else math.radians(rng.uniform(90, 180)) * rng.choice([-1.0, 1.0]))
                            yaw = _wrap(goal_yaw + turn)
                        elif kind == "around":
                            r, a = rng.uniform(*plan.around_range), rng.uniform(-math.pi, math.pi)
                            p = goal + r * np.array([math.cos(a), math.sin(a)])
                            yaw = _half_facing(rng, goal_yaw)
                        elif kind == "approach":
                            p, _ = _point_back(path, float(rng.uniform(0.5, plan.approach_max)))
                            yaw = _wrap(_yaw_toward(goal - p) + math.radians(rng.uniform(-30, 30)))
                        else:
                            p = world.random_free_point(rng)
                            yaw = _half_facing(rng, goal_yaw)
                        if world.is_free(p):
                            poses.append((kind, p, yaw))
                            break
            for kind, p, yaw in poses:
                distance = world.geodesic(p, goal)
                fl = world_to_robot_batch(float(p[0]), float(p[1]), yaw, goal)
                views.append(_resize(world.render(float(p[0]), float(p[1]), yaw)[0], plan.size))
                meta.append((g, KINDS.index(kind), distance, _wrap(goal_yaw - yaw), fl[0], fl[1]))
    finally:
        world.close()
    m = np.asarray(meta, dtype=np.float64).reshape(-1, 6)
    return {"view": np.stack(views), "goal": np.stack(goals), "goal_index": m[:, 0].astype(np.int32),
            "kind": m[:, 1].astype(np.int8), "distance": m[:, 2].astype(np.float32),
            "turn": m[:, 3].astype(np.float32), "goal_fl": m[:, 4:6].astype(np.float32)}


def ensure_pairs(folder: Path, seeds: list[int], plan: PairPlan, desc: str) -> dict[str, np.ndarray]:
    """Renders the missing shards (written atomically: an interrupted run resumes), then loads all of them,
    with goal indices made global."""
    tag = f"g{plan.goals_per_scene}-v{plan.per_goal}-s{plan.size}" + (f"-a{plan.around}" if plan.around else "") \
        + (f"-c{hashlib.sha256(plan.camera.encode()).hexdigest()[:10]}" if plan.camera else "")
    path = lambda b: folder / f"pairs_{b[0]:05d}-{b[-1]:05d}-{tag}.npz"  # noqa: E731
    blocks = render_missing_shards(seeds, SEEDS_PER_SHARD, path, lambda seed: scene_pairs(seed, plan), _concat, desc)
    loaded = []
    for b in blocks:
        with np.load(path(b)) as fh:
            loaded.append({k: fh[k] for k in fh.files})
    return _concat(loaded)


def _concat(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    offsets = np.cumsum([0] + [len(p["goal"]) for p in parts[:-1]])
    out = {k: np.concatenate([p[k] for p in parts]) for k in parts[0] if k != "goal_index"}
    out["goal_index"] = np.concatenate([p["goal_index"] + o for p, o in zip(parts, offsets)]).astype(np.int32)
    return out


def labels(data: dict[str, np.ndarray], near_m: float = 1.0, margin_m: float = 0.3, facing_deg: float = 45.0,
           away_deg: float = 90.0) -> tuple[np.ndarray, np.ndarray]:
    """(target, weight) per view: 1 within `near_m` (geodesic) facing within `facing_deg` of the goal's heading,
    0 beyond `near_m + margin_m` or turned past `away_deg`; the views in between weigh nothing (a stop there
    is neither clearly right nor clearly wrong)."""
    d, turn = data["distance"], np.degrees(np.abs(data["turn"]))
    positive = (d < near_m) & (turn <= facing_deg)
    negative = ~np.isfinite(d) | (d > near_m + margin_m) | (turn > away_deg)
    return positive.astype(np.float32), (positive | negative).astype(np.float32)
