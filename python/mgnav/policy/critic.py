"""How sampled trajectories are scored: the critic's training labels from the world's distance field, the
run-time check of every sample against the depth point cloud, and the selection rule.

Labels follow NavDP: waypoints that come within `margin` of an obstacle are penalised (-5 x their fraction),
a trajectory that runs into one is penalised again, and moving away from obstacles is rewarded
(0.5 x the clearance gained, telescoped sum of its differences, capped at 1 m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mgnav.embodiment import DEFAULT as _ROBOT
from mgnav.errors import InvalidInputError
from mgnav.frames import focal_length
from mgnav.native import core_attr

# The built-in robot's numbers (mgnav.embodiment); a policy serving another robot passes its own.
AGENT_RADIUS_M = _ROBOT.radius
CAMERA_HEIGHT_M = _ROBOT.sensor_height
AGENT_HEIGHT_M = _ROBOT.height
HFOV_DEG = _ROBOT.depth_hfov  # read by mgnav.serve.camera


def critic_labels(
    clearance: np.ndarray, radius: float = AGENT_RADIUS_M, margin: float = 0.15, cap: float = 1.0
) -> np.ndarray:
    """clearance (M, W) metres from each waypoint's centre to the nearest obstacle -> label (M,)."""
    c = np.asarray(clearance, dtype=np.float64)
    if c.ndim != 2:
        raise InvalidInputError(f"clearance must be (M, W), got shape {c.shape}")
    near = (c < radius + margin).mean(axis=1)
    hit = (c < radius).any(axis=1)
    capped = np.clip(c, 0.0, cap)
    gain = capped[:, -1] - capped[:, 0]
    return (-5.0 * near - 5.0 * hit + 0.5 * gain).astype(np.float32)


# --- run-time obstacle check ------------------------------------------------------------------------------------


def depth_to_points(
    depth: np.ndarray,
    hfov_deg: float = _ROBOT.depth_hfov,
    camera_height: float = CAMERA_HEIGHT_M,
    stride: int = 2,
    max_range: float = 4.9,
    min_height: float = 0.05,
    max_height: float = AGENT_HEIGHT_M + 0.1,
) -> np.ndarray:
    """Back-projects a z-depth image (H, W, 1) to obstacle points (P, 3) in the agent's frame at heading 0
    (Habitat axes: x right, y up from the floor, -z forward). Floor, ceiling and no-return pixels are dropped."""
    d = np.asarray(depth, dtype=np.float32)
    if d.ndim == 3:
        d = d[..., 0]
    h, w = d.shape
    f = focal_length(w, hfov_deg)
    rows = np.arange(0, h, stride)
    cols = np.arange(0, w, stride)
    z = d[np.ix_(rows, cols)]
    u = (cols[None, :] + 0.5 - w / 2.0) / f
    v = (rows[:, None] + 0.5 - h / 2.0) / f
    x = u * z
    y = camera_height - v * z
    keep = (z > 0.05) & (z < max_range) & (y > min_height) & (y < max_height)
    return np.stack([x[keep], y[keep], -z[keep]], axis=1).astype(np.float32)


def robot_to_local_xyz(waypoints_fl: np.ndarray) -> np.ndarray:
    """(..., 2) (forward, left) -> (..., 3) in the same frame as `depth_to_points`, on the floor."""
    fl = np.asarray(waypoints_fl, dtype=np.float32)
    out = np.zeros(fl.shape[:-1] + (3,), dtype=np.float32)
    out[..., 0] = -fl[..., 1]
    out[..., 2] = -fl[..., 0]
    return out


def check_trajectories_numpy(points: np.ndarray, trajs: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Reference of `mgnav._core.check_trajectories_points` for points already filtered by height: planar
    clearance of each trajectory (min over waypoints of distance minus radius, floored at 0) and the index of the
    first waypoint whose cylinder holds a point (-1: none)."""
    k, wn, _ = trajs.shape
    if len(points) == 0:
        return np.full(k, np.inf, dtype=np.float32), np.full(k, -1, dtype=np.int64)
    diff = trajs[:, :, None, [0, 2]] - points[None, None, :, [0, 2]]
    gap = np.sqrt((diff**2).sum(-1)).min(axis=2) - radius  # (K, W)
    hits = gap <= 0.0
    first = np.where(hits.any(axis=1), hits.argmax(axis=1), -1)
    return np.maximum(gap, 0.0).min(axis=1).astype(np.float32), first.astype(np.int64)


def check_trajectories(points: np.ndarray, trajs: np.ndarray, radius: float,
                       height: float = AGENT_HEIGHT_M) -> tuple[np.ndarray, np.ndarray]:
    """The Rust query when the extension has it (GIL released, parry3d), else the numpy reference. Points
    above `height` (the body's) are ignored by both."""
    fn = core_attr("check_trajectories_points")
    points = np.ascontiguousarray(points, dtype=np.float32)
    trajs = np.ascontiguousarray(trajs, dtype=np.float32)
    if fn is None:
        return check_trajectories_numpy(points[points[:, 1] < height], trajs, radius)
    clearance, first = fn(points, trajs, float(radius), float(height))
    return np.asarray(clearance, dtype=np.float32), np.asarray(first, dtype=np.int64)


# --- selection ---------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SelectionConfig:
    progress_weight: float = 4.0  # critic units per metre of point-goal progress
    collision_radius: float = AGENT_RADIUS_M
    collision_height: float = AGENT_HEIGHT_M  # points above the body pass over it
    # Waypoints beyond this index are not checked: the policy re-plans long before reaching them.
    check_waypoints: int = 6


def goal_progress(samples: np.ndarray, goal_fl: np.ndarray) -> np.ndarray:
    """Metres each sample brings the agent closer to the point goal (its closest waypoint to the goal)."""
    dist = np.linalg.norm(samples - goal_fl[None, None, :], axis=-1).min(axis=1)
    return float(np.linalg.norm(goal_fl)) - dist


def select_sample(
    samples: np.ndarray,
    critic: np.ndarray,
    points: np.ndarray | None,
    goal_fl: np.ndarray | None,
    config: SelectionConfig = SelectionConfig(),
) -> tuple[int, np.ndarray, np.ndarray]:
    """Index of the chosen sample, the selection scores (K,), and the collision flags (K,).

    Colliding samples are rejected; if every sample collides the one that hits latest wins (it buys time to turn).
    """
    score = np.asarray(critic, dtype=np.float64).copy()
    if goal_fl is not None:
        score += config.progress_weight * goal_progress(samples, goal_fl)
    colliding = np.zeros(len(samples), dtype=bool)
    if points is not None and len(points):
        trajs = robot_to_local_xyz(samples[:, : config.check_waypoints])
        _, first = check_trajectories(points, trajs, config.collision_radius, config.collision_height)
        colliding = first >= 0
        if colliding.all():
            return int(np.argmax(first * 1000.0 + score)), score, colliding
        score[colliding] = -np.inf
    return int(np.argmax(score)), score, colliding
