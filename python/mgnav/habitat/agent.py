"""`HabitatAgent`: the MG-Nav agent behind habitat-lab's `Agent` face (`reset()`, `act(observations)`).

habitat-lab's benchmark (`habitat.Benchmark`, the challenge's `evaluate`) calls `reset()` with no goal and then
`act(observations)` every step; the goal arrives inside the observations (`imagegoal` for ImageNav,
`instance_imagegoal` for InstanceImageNav). The wrapper converts each observation with the robot's embodiment
(`mgnav.habitat.observations.habitat_to_mgnav`), starts the MG-Nav agent on the first observation of an episode,
and turns its actions into habitat-lab's (`{"action": "turn_left"}`), repeating a turn when the robot's turn
angle is a fraction of the agent's.

The MG-Nav agent needs the memory of the scene (a tour built into a graph, `mgnav build`): one `HabitatAgent` per
scene, as `mgnav.habitat.env.HabitatEnv` runs it. `as_habitat_lab_agent` returns the same wrapper as an instance
of `habitat.Agent` for code that checks the type (habitat-lab needed; one-line ImportError otherwise).
"""

from __future__ import annotations

from typing import Any

from mgnav.embodiment import Embodiment
from mgnav.errors import InvalidInputError
from mgnav.habitat.observations import GOAL_KEYS, ActionAdapter, habitat_to_mgnav, to_habitat_action


class HabitatAgent:
    """`agent` is an `mgnav.agent.MGNavAgent` (anything with `reset(goal_image)` and `act(observation) -> int`);
    `embodiment` the robot habitat simulates (a preset name, a JSON file or an Embodiment), `agent_embodiment`
    the one the agent's models were trained for (the built-in robot)."""

    def __init__(self, agent: Any, embodiment: str | Embodiment = "habitat-hm3d-iin", agent_embodiment: str | Embodiment = "mgnav") -> None:
        if not (callable(getattr(agent, "reset", None)) and callable(getattr(agent, "act", None))):
            raise InvalidInputError(f"HabitatAgent wraps an agent with reset() and act(), got {type(agent).__name__}")
        self.agent = agent
        self.embodiment = Embodiment.resolve(embodiment)
        self.agent_embodiment = Embodiment.resolve(agent_embodiment)
        self.adapter = ActionAdapter(self.agent_embodiment, self.embodiment)
        self._pending: list[int] = []
        self._started = False
        self.last_observation: dict[str, Any] | None = None

    def reset(self) -> None:
        """A new episode: the goal is read from the next observation."""
        self._pending = []
        self._started = False

    def act(self, observations: dict[str, Any]) -> dict[str, str]:
        if self._pending:  # the rest of a turn the robot makes in smaller steps
            return to_habitat_action(self._pending.pop(0))
        obs = habitat_to_mgnav(observations, self.embodiment, self.agent_embodiment)
        self.last_observation = obs
        if not self._started:
            goal = next((obs[k] for k in GOAL_KEYS if k in obs), None)
            if goal is None:
                raise InvalidInputError(f"the first observation of an episode carries no goal image ({' or '.join(GOAL_KEYS)}); "
                                        f"keys: {', '.join(sorted(observations))}")
            self.agent.reset(goal)
            self._started = True
        actions = self.adapter.expand(int(self.agent.act(obs)))
        self._pending = actions[1:]
        return to_habitat_action(actions[0])


def as_habitat_lab_agent(agent: HabitatAgent) -> Any:
    """`agent` as an instance of habitat-lab's `habitat.Agent` (needs habitat-lab)."""
    from mgnav.habitat import require

    habitat = require("habitat")

    class _LabAgent(habitat.Agent):  # type: ignore[misc, name-defined]
        def reset(self) -> None:
            agent.reset()

        def act(self, observations: Any) -> dict[str, str]:
            return agent.act(observations)

    return _LabAgent()


def _get(cfg: Any, path: str, default: Any = None) -> Any:
    cur = cfg
    for key in path.split("."):
        if cur is None:
            return default
        cur = cur.get(key) if hasattr(cur, "get") else getattr(cur, key, None)
    return default if cur is None else cur


def embodiment_from_habitat_config(cfg: Any, name: str = "habitat-config", agent: str = "main_agent") -> Embodiment:
    """The embodiment a habitat-lab config describes (an OmegaConf config from `habitat.get_config`, or the same
    as nested dicts): its RGB and depth sensors, agent body, actions, sliding and step limit. Defaults are
    habitat-lab 0.3's structured-config defaults."""
    sim = _get(cfg, "habitat.simulator")
    if sim is None:
        raise InvalidInputError("not a habitat-lab config: it has no habitat.simulator")
    a = _get(sim, f"agents.{agent}") or {}
    rgb = _get(a, "sim_sensors.rgb_sensor") or {}
    depth = _get(a, "sim_sensors.depth_sensor") or {}
    rgb_pos = list(_get(rgb, "position", [0.0, 1.25, 0.0]))
    return Embodiment(
        name=name,
        rgb_width=int(_get(rgb, "width", 640)), rgb_height=int(_get(rgb, "height", 480)), rgb_hfov=float(_get(rgb, "hfov", 90)),
        depth_width=int(_get(depth, "width", 640)), depth_height=int(_get(depth, "height", 480)), depth_hfov=float(_get(depth, "hfov", 90)),
        sensor_height=float(rgb_pos[1]), sensor_forward=float(-rgb_pos[2]),
        min_depth=float(_get(depth, "min_depth", 0.0)), max_depth=float(_get(depth, "max_depth", 10.0)),
        normalized_depth=bool(_get(depth, "normalize_depth", True)),
        radius=float(_get(a, "radius", 0.1)), height=float(_get(a, "height", 1.5)),
        forward_step=float(_get(sim, "forward_step_size", 0.25)), turn_angle=float(_get(sim, "turn_angle", 10)),
        sliding=bool(_get(sim, "habitat_sim_v0.allow_sliding", True)),
        max_steps=int(_get(cfg, "habitat.environment.max_episode_steps", 1000)),
    )


__all__ = ["HabitatAgent", "as_habitat_lab_agent", "embodiment_from_habitat_config"]
