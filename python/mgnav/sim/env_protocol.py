"""`EpisodeEnv`: what `mgnav eval` drives an episode through, whatever simulates it.

The built-in `mgnav.sim.NavEnv` and habitat-sim's `mgnav.habitat.env.HabitatEnv` both satisfy it, so the
evaluation's episode loop (`mgnav.eval.episode.run_episode`) runs either unchanged:

- `reset(seed=..., options={"episode": Episode, "world": ...})` -> (observation, info): the episode's start,
  its goal image under `goal_key`;
- `step(action)` -> (observation, reward, terminated, truncated, info), actions 0..3 = stop, move_forward,
  turn_left, turn_right; `info` carries Habitat's measures (success, spl, soft_spl, distance_to_goal,
  start_distance, path_length, steps, collisions, called_stop);
- `state`: the agent's true pose (`mgnav.sim.world.AgentState`) for the record's trajectory;
- `embodiment`: the robot whose frames the observations are (sizes, depth units), which the agent reads with.

Observations hold rgb uint8 (H, W, 3), depth float32 (H, W, 1) as the embodiment's sensor delivers it (metres,
or normalised to [0, 1] over its range), gps (2,), compass (1,), `instance` / `goal_instance` int32 (H, W).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from mgnav.embodiment import Embodiment
from mgnav.sim.world import AgentState

Observation = dict[str, np.ndarray]


@runtime_checkable
class EpisodeEnv(Protocol):
    task: str
    goal_key: str
    embodiment: Embodiment
    state: AgentState | None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Observation, dict[str, Any]]: ...

    def step(self, action: Any) -> tuple[Observation, float, bool, bool, dict[str, Any]]: ...

    def close(self) -> None: ...


__all__ = ["EpisodeEnv", "Observation"]
