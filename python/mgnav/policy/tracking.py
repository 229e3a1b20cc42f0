"""From a chosen trajectory (robot frame (forward, left)) to a command: Habitat's discrete actions or (v, w)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mgnav.errors import InvalidInputError

STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2, 3


@dataclass(frozen=True)
class TrackingConfig:
    lookahead_m: float = 0.25  # aim at the first waypoint at least this far (one forward step)
    turn_threshold_deg: float = 15.0  # half of a 30 degree turn: turning closer would overshoot
    max_v: float = 0.5  # m/s, continuous form
    max_w: float = 1.0  # rad/s, continuous form


def _check(waypoints: np.ndarray) -> np.ndarray:
    w = np.asarray(waypoints, dtype=np.float64)
    if w.ndim != 2 or w.shape[1] < 2 or len(w) == 0:
        raise InvalidInputError(f"waypoints must be (W, 2) (forward, left), got shape {w.shape}")
    if not np.isfinite(w).all():
        raise InvalidInputError("waypoints contain NaN or infinite values")
    return w[:, :2]


def target_waypoint(waypoints: np.ndarray, lookahead_m: float = 0.25) -> np.ndarray | None:
    """The first waypoint at least `lookahead_m` away; None when the whole trajectory stays closer."""
    w = _check(waypoints)
    far = np.linalg.norm(w, axis=1) >= lookahead_m
    return w[int(np.argmax(far))] if far.any() else None


def heading_error(point_fl: np.ndarray) -> float:
    """Radians to turn (counter-clockwise positive, i.e. towards +left) to face the point."""
    return math.atan2(float(point_fl[1]), float(point_fl[0]))


def waypoints_to_action(waypoints: np.ndarray, config: TrackingConfig = TrackingConfig()) -> int:
    """Turn toward the first waypoint beyond the lookahead if its bearing is off by more than the threshold,
    else step forward. A trajectory that stays within the lookahead means 'hold': it turns toward its end
    point, never stops (stopping is the caller's decision: arrival or the stop head)."""
    target = target_waypoint(waypoints, config.lookahead_m)
    if target is None:
        end = _check(waypoints)[-1]
        if np.linalg.norm(end) < 1e-3:
            return TURN_LEFT  # no direction at all: rotate in place to look for one
        target = end
    err = heading_error(target)
    if abs(err) > math.radians(config.turn_threshold_deg):
        return TURN_LEFT if err > 0 else TURN_RIGHT
    return MOVE_FORWARD


def waypoints_to_velocity(
    waypoints: np.ndarray, dt: float = 1.0, config: TrackingConfig = TrackingConfig()
) -> tuple[float, float]:
    """Pure pursuit on the lookahead waypoint: (v m/s, w rad/s) along the arc through it, clipped to limits."""
    if not dt > 0:
        raise InvalidInputError(f"dt must be > 0 seconds, got {dt}")
    target = target_waypoint(waypoints, config.lookahead_m)
    if target is None:
        return 0.0, 0.0
    dist = float(np.linalg.norm(target))
    err = heading_error(target)
    curvature = 2.0 * math.sin(err) / dist
    v = min(config.max_v, dist / dt) * max(0.0, math.cos(err))
    w = curvature * v if v > 1e-6 else math.copysign(config.max_w, err)
    return float(v), float(np.clip(w, -config.max_w, config.max_w))
