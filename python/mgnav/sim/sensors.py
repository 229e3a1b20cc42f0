"""Pose sensors relative to the episode start, as Habitat's EpisodicGPSSensor and EpisodicCompassSensor.

- gps (2,) float32: the agent's position in the start frame, as `(forward, right)` metres: Habitat rotates
  `position - start` by the inverse start rotation and returns `[-z, x]` of the result (2-D GPS).
- compass (1,) float32: heading relative to the start heading, radians in [-pi, pi), positive = turned left.

Optional odometry noise (`OdometryNoise`) makes both readings drift like wheel odometry: each step adds
Gaussian error proportional to the distance moved and the angle turned, accumulated over the episode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mgnav.errors import InvalidInputError
from mgnav.sim.world import AgentState, wrap_angle


@dataclass(frozen=True)
class OdometryNoise:
    translation: float = 0.0  # std of position error per metre moved (metres)
    rotation: float = 0.0  # std of heading error per radian turned (radians)

    def __post_init__(self) -> None:
        if self.translation < 0 or self.rotation < 0:
            raise InvalidInputError(f"odometry noise std must be >= 0, got {self}")

    @property
    def enabled(self) -> bool:
        return self.translation > 0 or self.rotation > 0


def to_start_frame(start: AgentState, position: np.ndarray) -> np.ndarray:
    """(forward, right) of `position` in the frame of `start`: Habitat's 2-D episodic GPS."""
    d = np.asarray(position, dtype=np.float64).reshape(3) - start.position
    c, s = math.cos(start.yaw), math.sin(start.yaw)
    x = d[0] * c - d[2] * s  # inverse yaw rotation about +y
    z = d[0] * s + d[2] * c
    return np.array([-z, x], dtype=np.float32)


class PoseSensors:
    """GPS and compass for one episode; call `reset(start)` then `read(state)` after every step."""

    def __init__(self, noise: OdometryNoise | None = None, rng: np.random.Generator | None = None) -> None:
        self.noise = noise or OdometryNoise()
        self.rng = rng or np.random.default_rng(0)
        self.start: AgentState | None = None

    def reset(self, start: AgentState) -> None:
        self.start = start.copy()
        self._last = start.copy()
        self._drift_xz = np.zeros(2)
        self._drift_yaw = 0.0

    def read(self, state: AgentState) -> dict[str, np.ndarray]:
        if self.start is None:
            raise InvalidInputError("PoseSensors.read called before reset(start)")
        if self.noise.enabled:
            moved = float(np.linalg.norm((state.position - self._last.position)[[0, 2]]))
            turned = abs(wrap_angle(state.yaw - self._last.yaw))
            self._drift_xz += self.rng.normal(0.0, self.noise.translation * math.sqrt(moved) + 1e-12, 2) * (moved > 0)
            self._drift_yaw += float(self.rng.normal(0.0, self.noise.rotation * math.sqrt(turned) + 1e-12)) * (turned > 0)
        self._last = state.copy()
        noisy = state.position + np.array([self._drift_xz[0], 0.0, self._drift_xz[1]])
        gps = to_start_frame(self.start, noisy)
        compass = np.array([wrap_angle(state.yaw + self._drift_yaw - self.start.yaw)], dtype=np.float32)
        return {"gps": gps, "compass": compass}
