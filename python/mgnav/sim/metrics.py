"""Navigation metrics exactly as Habitat defines them, as pure functions plus a per-episode tracker.

- success: the agent called stop and its geodesic distance to the goal is below the success distance (1.0 m);
  the goal is the goal position (ImageNav) or the nearest view point of the goal object (InstanceImageNav).
- SPL = S * d0 / max(d0, L) with d0 the geodesic start distance and L the Euclidean length of the path walked.
- SoftSPL = max(0, 1 - dT / d0) * d0 / max(d0, L), dT the final geodesic distance.

Edge cases Habitat trips over (habitat-lab #1139) are defined here instead of raising: d0 = 0 with L = 0 gives
a path ratio of 1; an unreachable goal (d0 or dT infinite) gives SPL and SoftSPL 0 and a finite, large
`distance_to_goal` is never invented - it stays inf and is reported as such.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mgnav.embodiment import DEFAULT
from mgnav.errors import InvalidInputError

SUCCESS_DISTANCE = 1.0
MAX_STEPS = DEFAULT.max_steps


def path_ratio(d0: float, path_length: float) -> float:
    """d0 / max(d0, L), with 0/0 defined as 1 (already at the goal and did not move)."""
    if not math.isfinite(d0) or d0 < 0 or path_length < 0 or not math.isfinite(path_length):
        return 0.0
    denom = max(d0, path_length)
    return 1.0 if denom == 0 else d0 / denom


def success(called_stop: bool, distance_to_goal: float, success_distance: float = SUCCESS_DISTANCE) -> float:
    return 1.0 if called_stop and math.isfinite(distance_to_goal) and distance_to_goal < success_distance else 0.0


def spl(is_success: float, d0: float, path_length: float) -> float:
    return float(is_success) * path_ratio(d0, path_length)


def soft_spl(d0: float, final_distance: float, path_length: float) -> float:
    if not (math.isfinite(d0) and math.isfinite(final_distance)):
        return 0.0
    progress = (1.0 if final_distance <= 0 else 0.0) if d0 <= 0 else max(0.0, 1.0 - final_distance / d0)
    return progress * path_ratio(d0, path_length)


@dataclass
class EpisodeTracker:
    """Accumulates one episode's path and produces Habitat's measures.

    `distance_fn(position) -> geodesic distance to the goal` is usually `lambda p: world.distance_to_goals(p, goals)`.
    """

    distance_fn: Callable[[np.ndarray], float]
    start_position: np.ndarray
    success_distance: float = SUCCESS_DISTANCE
    max_steps: int = MAX_STEPS
    d0: float = field(init=False)
    path_length: float = field(init=False, default=0.0)
    steps: int = field(init=False, default=0)
    collisions: int = field(init=False, default=0)
    called_stop: bool = field(init=False, default=False)
    distance_to_goal: float = field(init=False)

    def __post_init__(self) -> None:
        if self.success_distance <= 0 or self.max_steps <= 0:
            raise InvalidInputError(f"success_distance and max_steps must be positive, got {self.success_distance}, {self.max_steps}")
        self.start_position = np.asarray(self.start_position, dtype=np.float64).reshape(3)
        self._last = self.start_position.copy()
        self.d0 = float(self.distance_fn(self.start_position))
        self.distance_to_goal = self.d0

    @property
    def done(self) -> bool:
        return self.called_stop or self.steps >= self.max_steps

    def update(self, position: np.ndarray, stop: bool = False, collided: bool = False) -> None:
        """Record one step that ended at `position`."""
        if self.done:
            raise InvalidInputError("the episode is over (stop called or step limit reached); reset before stepping")
        p = np.asarray(position, dtype=np.float64).reshape(3)
        self.path_length += float(np.linalg.norm(p - self._last))
        self._last = p
        self.steps += 1
        self.collisions += int(bool(collided))
        self.called_stop = self.called_stop or bool(stop)
        self.distance_to_goal = float(self.distance_fn(p))

    def metrics(self) -> dict[str, float]:
        s = success(self.called_stop, self.distance_to_goal, self.success_distance)
        return {
            "success": s,
            "spl": spl(s, self.d0, self.path_length),
            "soft_spl": soft_spl(self.d0, self.distance_to_goal, self.path_length),
            "distance_to_goal": self.distance_to_goal,
            "start_distance": self.d0,
            "path_length": self.path_length,
            "steps": float(self.steps),
            "collisions": float(self.collisions),
            "called_stop": float(self.called_stop),
        }
