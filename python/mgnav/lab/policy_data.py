"""Expert data for the policy: geodesic shortest-path demonstrations on training scenes (seeds 0-999).

Every sample is one observation with its expert future: the agent is put on a shortest path (or up to
`offpath_max_m` beside it, with heading noise), the expert trajectory is the shortest path *from where the agent
actually is* (so off-path and badly-turned starts carry recovery labels), resampled at one forward step per
waypoint. Point-goal samples aim at a point 0.5-4 m away along the path; image-goal samples carry the view
rendered at the goal pose within ~3 m, a stop label (within `stop_distance_m` and facing the goal view), and a
share of samples placed near the goal so that the stop head sees both answers. Each sample also carries a few
candidate trajectories labelled for the critic from the world's clearance field.

One shard per scene seed (`shard_<seed>.npz`, written atomically): generation resumes by skipping shards that
exist, and a shard is either complete or absent.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from mgnav.errors import ConfigError, EpisodeError
from mgnav.io_utils import atomic_write
from mgnav.policy.critic import critic_labels
from mgnav.lab.sim_expert import ExpertWorld, sample_start_goal
from mgnav.policy.navpolicy import depth_tensor, rgb_tensor

POINT, IMAGE = 0, 1
TRAIN_SEEDS = range(0, 1000)


@dataclass(frozen=True)
class ExpertDataConfig:
    horizon: int = 8
    step_m: float = 0.25
    image_size: int = 64
    samples_per_scene: int = 96
    image_goal_fraction: float = 0.5
    near_goal_fraction: float = 0.4  # image-goal samples started within 1.3 m of the goal
    point_goal_range_m: tuple[float, float] = (0.5, 4.0)
    image_goal_range_m: tuple[float, float] = (0.3, 3.0)
    offpath_prob: float = 0.5
    offpath_max_m: float = 0.3
    heading_noise_deg: float = 35.0
    heading_uniform_prob: float = 0.15
    stop_distance_m: float = 1.0
    stop_heading_deg: float = 45.0
    critic_candidates: int = 5
    critic_margin_m: float = 0.15
    camera: str = ""  # the embodiment the views are rendered as, as JSON ("": the built-in robot)

    def __post_init__(self) -> None:
        if not 0.0 <= self.image_goal_fraction <= 1.0:
            raise ConfigError(f"image_goal_fraction must be in [0, 1], got {self.image_goal_fraction}")
        if self.critic_candidates < 2:
            raise ConfigError(f"critic_candidates must be >= 2 (expert + perturbed), got {self.critic_candidates}")


# --- geometry helpers ------------------------------------------------------------------------------------------


def resample_polyline(path: np.ndarray, step: float, count: int) -> np.ndarray:
    """`count` points at arc lengths step, 2 step, ... along `path` (N, 2); the end point repeats past its end."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    q = np.minimum(step * np.arange(1, count + 1), s[-1])
    return np.stack([np.interp(q, s, path[:, 0]), np.interp(q, s, path[:, 1])], axis=1)


def world_to_robot_batch(x: float, z: float, yaw: float, points: np.ndarray) -> np.ndarray:
    """(..., 2) world (x, z) -> (forward, left) seen from pose (x, z, yaw) (docs/interfaces.md frames)."""
    d = np.asarray(points, dtype=np.float64) - np.array([x, z])
    fwd = np.array([-math.sin(yaw), -math.cos(yaw)])
    left = np.array([-math.cos(yaw), math.sin(yaw)])
    return np.stack([d @ fwd, d @ left], axis=-1)


def robot_to_world_batch(x: float, z: float, yaw: float, fl: np.ndarray) -> np.ndarray:
    fwd = np.array([-math.sin(yaw), -math.cos(yaw)])
    left = np.array([-math.cos(yaw), math.sin(yaw)])
    return np.array([x, z]) + fl[..., :1] * fwd + fl[..., 1:2] * left


def yaw_of(direction: np.ndarray) -> float:
    """Heading that looks along the world (x, z) direction."""
    return math.atan2(-float(direction[0]), -float(direction[1]))


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def arc_trajectory(curvature: float, step: float, count: int) -> np.ndarray:
    """Robot-frame points of a constant-curvature arc from the origin, heading forward."""
    s = step * np.arange(1, count + 1)
    if abs(curvature) < 1e-6:
        return np.stack([s, np.zeros_like(s)], axis=1)
    return np.stack([np.sin(curvature * s) / curvature, (1 - np.cos(curvature * s)) / curvature], axis=1)


# --- one sample ------------------------------------------------------------------------------------------------


@dataclass
class ExpertSample:
    rgb: np.ndarray  # (S, S, 3) uint8
    depth: np.ndarray  # (S, S) float16 metres
    goal_rgb: np.ndarray  # (S, S, 3) uint8, zeros in point-goal mode
    mode: int
    goal_fl: np.ndarray  # (2,) point goal (image mode: the goal position, for diagnostics only)
    expert: np.ndarray  # (W, 2) robot frame
    candidates: np.ndarray  # (M, W, 2) robot frame, candidate 0 = expert
    labels: np.ndarray  # (M,) critic labels
    stop: int
    goal_distance: float  # geodesic metres to the goal
    pose: np.ndarray  # (3,) world x, z, yaw of the agent (diagnostics)


def _downsample(rgb: np.ndarray, depth: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """The same resize NavPolicy applies at run time, so training sees what inference sees."""
    r = (rgb_tensor(rgb, size)[0].permute(1, 2, 0) * 255.0).round().clamp(0, 255).to(torch.uint8).numpy()
    d = depth_tensor(np.asarray(depth, dtype=np.float32).reshape(depth.shape[0], depth.shape[1]), size)[0, 0]
    return r, d.numpy().astype(np.float16)


def _candidates(
    rng: np.random.Generator, expert: np.ndarray, config: ExpertDataConfig
) -> np.ndarray:
    w, step = config.horizon, config.step_m
    out = [expert]
    noisy = expert + np.cumsum(rng.normal(0.0, 0.06, expert.shape), axis=0)
    out.append(noisy)
    out.append(arc_trajectory(0.0, step, w))
    while len(out) < config.critic_candidates:
        out.append(arc_trajectory(float(rng.uniform(-2.5, 2.5)), step * float(rng.uniform(0.4, 1.0)), w))
    return np.stack(out[: config.critic_candidates]).astype(np.float32)


def make_sample(
    world: ExpertWorld, rng: np.random.Generator, config: ExpertDataConfig, mode: int, tries: int = 20
) -> ExpertSample | None:
    """One expert sample in `mode`, or None when no valid start/goal pair was found in `tries`."""
    lo, hi = config.image_goal_range_m if mode == IMAGE else config.point_goal_range_m
    for _ in range(tries):
        drawn = sample_start_goal(world, rng, lo, tries=1)  # the episode sampler policy-eval uses too
        if drawn is None:
            continue
        anchor, goal, path, length = drawn.start, drawn.goal, drawn.path, drawn.length
        # The agent stands on the path at a geodesic distance in [lo, hi] from the goal (near the goal for a
        # share of image-goal samples: the stop head needs positives and near misses).
        near = mode == IMAGE and rng.random() < config.near_goal_fraction
        remaining = float(rng.uniform(0.0, 1.3)) if near else float(rng.uniform(lo, min(hi, length)))
        back = path[::-1]
        start = resample_polyline(back, max(remaining, 1e-3), 1)[0] if remaining > 0 else goal.copy()
        if rng.random() < config.offpath_prob:
            offset = rng.normal(0.0, 1.0, 2)
            offset *= rng.uniform(0.0, config.offpath_max_m) / max(np.linalg.norm(offset), 1e-9)
            if world.is_free(start + offset):
                start = start + offset
        sub = world.shortest_path(start, goal)
        if sub is None:
            continue
        sub_len = float(np.linalg.norm(np.diff(sub, axis=0), axis=1).sum()) if len(sub) > 1 else 0.0
        ahead = sub[min(1, len(sub) - 1)] - start if sub_len > 1e-3 else goal - anchor
        yaw = yaw_of(ahead) if np.linalg.norm(ahead) > 1e-6 else float(rng.uniform(-math.pi, math.pi))
        if rng.random() < config.heading_uniform_prob:
            yaw = float(rng.uniform(-math.pi, math.pi))
        else:
            yaw = wrap(yaw + math.radians(float(rng.normal(0.0, config.heading_noise_deg))))
        future = resample_polyline(sub, config.step_m, config.horizon) if len(sub) > 1 else np.repeat(
            start[None], config.horizon, axis=0
        )
        expert = world_to_robot_batch(start[0], start[1], yaw, future).astype(np.float32)
        goal_fl = world_to_robot_batch(start[0], start[1], yaw, goal).astype(np.float32)
        goal_yaw, stop = 0.0, 0
        if mode == IMAGE:
            # The goal view looks the way the path arrives, give or take, as a photo taken at the goal would.
            arrive = path[-1] - path[-2]
            goal_yaw = wrap(yaw_of(arrive) + math.radians(float(rng.normal(0.0, 30.0))))
            facing = abs(wrap(yaw - goal_yaw)) < math.radians(config.stop_heading_deg)
            stop = int(sub_len < config.stop_distance_m and facing)
        cands = _candidates(rng, expert, config)
        world_pts = robot_to_world_batch(start[0], start[1], yaw, cands.reshape(-1, 2))
        clear = world.clearance(world_pts).reshape(cands.shape[0], cands.shape[1])
        labels = critic_labels(clear, radius=world.agent_radius, margin=config.critic_margin_m)
        rgb, depth = world.render(float(start[0]), float(start[1]), yaw)
        rgb_s, depth_s = _downsample(rgb, depth, config.image_size)
        goal_rgb = np.zeros_like(rgb_s)
        if mode == IMAGE:
            g_rgb, g_depth = world.render(float(goal[0]), float(goal[1]), goal_yaw)
            goal_rgb, _ = _downsample(g_rgb, g_depth, config.image_size)
        pose = np.array([start[0], start[1], yaw], dtype=np.float32)
        return ExpertSample(rgb_s, depth_s, goal_rgb, mode, goal_fl, expert, cands, labels, stop, sub_len, pose)
    return None


def generate_scene_samples(world: ExpertWorld, seed: int, config: ExpertDataConfig) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(10_000 + seed)
    samples = []
    for i in range(config.samples_per_scene):
        mode = IMAGE if i < round(config.samples_per_scene * config.image_goal_fraction) else POINT
        s = make_sample(world, rng, config, mode)
        if s is not None:
            samples.append(s)
    if not samples:
        raise EpisodeError(f"scene seed {seed}: no expert sample could be placed (no connected free space?)")
    return {
        "rgb": np.stack([s.rgb for s in samples]),
        "depth": np.stack([s.depth for s in samples]),
        "goal_rgb": np.stack([s.goal_rgb for s in samples]),
        "mode": np.array([s.mode for s in samples], dtype=np.uint8),
        "goal_fl": np.stack([s.goal_fl for s in samples]),
        "expert": np.stack([s.expert for s in samples]),
        "candidates": np.stack([s.candidates for s in samples]),
        "labels": np.stack([s.labels for s in samples]),
        "stop": np.array([s.stop for s in samples], dtype=np.uint8),
        "goal_distance": np.array([s.goal_distance for s in samples], dtype=np.float32),
        "pose": np.stack([s.pose for s in samples]),
    }


# --- shards ----------------------------------------------------------------------------------------------------


def shard_path(folder: Path, seed: int) -> Path:
    return Path(folder) / f"shard_{seed:04d}.npz"


def _config_key(config: ExpertDataConfig) -> str:
    # (the built-in camera is left out, so shards made before cameras were recorded still load)
    return repr(sorted((k, v) for k, v in asdict(config).items() if (k, v) != ("camera", "")))


def write_shard(path: Path, data: dict[str, np.ndarray], config: ExpertDataConfig) -> None:
    meta = np.array(_config_key(config))

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez(fh, config=meta, **data)

    atomic_write(path, write)


def load_shards(folder: Path, seeds: Iterable[int], config: ExpertDataConfig) -> dict[str, np.ndarray]:
    """Concatenates the shards of `seeds`; a shard made with another data configuration is refused."""
    expected = _config_key(config)
    parts: dict[str, list[np.ndarray]] = {}
    for seed in seeds:
        path = shard_path(folder, seed)
        if not path.is_file():
            continue
        with np.load(path) as z:
            if str(z["config"]) != expected:
                raise ConfigError(f"{path} was generated with another expert-data configuration; use a new --data dir")
            for k in z.files:
                if k != "config":
                    parts.setdefault(k, []).append(z[k])
    if not parts:
        raise EpisodeError(f"no expert-data shards under {folder} for the requested seeds")
    return {k: np.concatenate(v) for k, v in parts.items()}
