"""`HabitatEnv`: the tour -> memory -> episodes flow of `mgnav eval` on habitat-sim (a sketch: it needs
habitat-sim, which has no wheel for this project's Python, so it has not run here; see docs/habitat.md).

One `HabitatEnv` holds one scene of a habitat-sim scene dataset (HM3D, MP3D, or one exported by
`mgnav export habitat`): `record_tour` walks the navmesh through sampled points and writes a tour folder in the
project's layout (then `mgnav build --tour` makes its memory), `reset(episode)` / `step(action)` run an episode
of our `Episode` type with the project's observation keys, metric depth and GPS / compass.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from mgnav.embodiment import Embodiment
from mgnav.errors import InvalidInputError
from mgnav.habitat import require
from mgnav.habitat.observations import ACTION_NAMES, tour_poses_from_path, write_tour
from mgnav.sim.sensors import PoseSensors
from mgnav.sim.world import AgentState


def _sim_config(habitat_sim: Any, scene_id: str, scene_dataset_config: str, e: Embodiment) -> Any:
    """habitat-sim configuration of one RGB-D agent described by the embodiment (metric depth)."""
    sensors = []
    for uuid, kind, (w, h), hfov in (("rgb", habitat_sim.SensorType.COLOR, (e.rgb_width, e.rgb_height), e.rgb_hfov),
                                     ("depth", habitat_sim.SensorType.DEPTH, (e.depth_width, e.depth_height), e.depth_hfov)):
        spec = habitat_sim.CameraSensorSpec()
        spec.uuid, spec.sensor_type, spec.resolution, spec.hfov = uuid, kind, [h, w], hfov
        spec.position = [0.0, e.sensor_height, -e.sensor_forward]
        sensors.append(spec)
    sem = habitat_sim.CameraSensorSpec()
    sem.uuid, sem.sensor_type, sem.resolution, sem.hfov = "instance", habitat_sim.SensorType.SEMANTIC, [e.rgb_height, e.rgb_width], e.rgb_hfov
    sem.position = [0.0, e.sensor_height, -e.sensor_forward]
    sensors.append(sem)
    agent = habitat_sim.agent.AgentConfiguration(
        height=e.height, radius=e.radius, sensor_specifications=sensors,
        action_space={
            "move_forward": habitat_sim.agent.ActionSpec("move_forward", habitat_sim.agent.ActuationSpec(amount=e.forward_step)),
            "turn_left": habitat_sim.agent.ActionSpec("turn_left", habitat_sim.agent.ActuationSpec(amount=e.turn_angle)),
            "turn_right": habitat_sim.agent.ActionSpec("turn_right", habitat_sim.agent.ActuationSpec(amount=e.turn_angle)),
        })
    backend = habitat_sim.SimulatorConfiguration()
    backend.scene_id, backend.scene_dataset_config_file = scene_id, scene_dataset_config
    backend.allow_sliding = e.sliding
    return habitat_sim.Configuration(backend, [agent])


class HabitatEnv:
    """habitat-sim behind the project's episode interface (observations as `NavEnv`'s, metres, 0..3 actions)."""

    def __init__(self, scene_id: str, scene_dataset_config: str = "default", embodiment: str | Embodiment = "mgnav") -> None:
        self._hs = require("habitat_sim")
        self.embodiment = Embodiment.resolve(embodiment)
        self.scene_id = scene_id
        self.sim = self._hs.Simulator(_sim_config(self._hs, scene_id, scene_dataset_config, self.embodiment))
        self.sensors = PoseSensors()
        self.episode = None
        self.steps = 0

    # ---- tour -----------------------------------------------------------------------------------------------

    def record_tour(self, out: str | os.PathLike[str], points: int = 12, seed: int = 0) -> Any:
        """A tour through `points` sampled navigable points (greedy nearest order), rendered into `out`."""
        pf = self.sim.pathfinder
        pf.seed(seed)
        todo = [np.asarray(pf.get_random_navigable_point()) for _ in range(points)]
        path = [todo.pop(0)]
        stops = []
        while todo:
            best = None
            for k, q in enumerate(todo):
                sp = self._hs.ShortestPath()
                sp.requested_start, sp.requested_end = path[-1], q
                if pf.find_path(sp) and (best is None or sp.geodesic_distance < best[0]):
                    best = (sp.geodesic_distance, k, [np.asarray(p) for p in sp.points])
            if best is None:
                break
            todo.pop(best[1])
            path += best[2][1:]
            stops.append(len(path) - 1)
        e = self.embodiment
        positions, yaws, at_stop = tour_poses_from_path(np.array(path), e.forward_step, e.turn_angle, round(360 / e.turn_angle), stops)
        return write_tour(out, positions, yaws, self.render, e, scene_id=self.scene_id, at_stop=at_stop)

    def render(self, position: np.ndarray, yaw: float) -> dict[str, np.ndarray]:
        agent = self.sim.get_agent(0)
        state = self._hs.AgentState()
        state.position = np.asarray(position, dtype=np.float32)
        state.rotation = self._hs.utils.common.quat_from_coeffs([0.0, math.sin(yaw / 2), 0.0, math.cos(yaw / 2)])
        agent.set_state(state)
        obs = self.sim.get_sensor_observations()
        return {"rgb": obs["rgb"][:, :, :3], "depth": obs["depth"][:, :, None].astype(np.float32),
                "instance": obs["instance"].astype(np.int32) - 1}  # semantic id - 1 = object id (0: stage -> -1)

    # ---- episodes -------------------------------------------------------------------------------------------

    def _state(self) -> AgentState:
        s = self.sim.get_agent(0).get_state()
        q = s.rotation
        return AgentState(np.asarray(s.position, dtype=np.float64), 2 * math.atan2(q.y, q.w))

    def reset(self, episode: Any) -> dict[str, np.ndarray]:
        self.episode, self.steps = episode, 0
        start = AgentState(np.asarray(episode.start_position), episode.start_yaw)
        ig = episode.image_goal
        goal = self.render(np.asarray(ig.position) - [0.0, self.embodiment.sensor_height, 0.0], 2 * math.atan2(ig.rotation[1], ig.rotation[3]))
        view = self.render(start.position, start.yaw)  # last: the agent stands at the start
        self._goal = goal
        self.sensors.reset(start)
        key = "imagegoal" if episode.task == "imagenav" else "instance_imagegoal"
        self._goal_key = key
        return {**view, key: goal["rgb"], "goal_instance": goal["instance"], **self.sensors.read(start)}

    def step(self, action: int) -> dict[str, np.ndarray]:
        if self.episode is None:
            raise InvalidInputError("call reset(episode) before step()")
        a = int(action)
        if a:
            self.sim.step(ACTION_NAMES[a])
        self.steps += 1
        state = self._state()
        obs = self.sim.get_sensor_observations()
        return {"rgb": obs["rgb"][:, :, :3], "depth": obs["depth"][:, :, None].astype(np.float32),
                "instance": obs["instance"].astype(np.int32) - 1, self._goal_key: self._goal["rgb"],
                "goal_instance": self._goal["instance"], **self.sensors.read(state)}

    def geodesic(self, a: np.ndarray, points: np.ndarray) -> float:
        sp = self._hs.MultiGoalShortestPath()
        sp.requested_start, sp.requested_ends = np.asarray(a, np.float32), [np.asarray(p, np.float32) for p in points]
        return float(sp.geodesic_distance) if self.sim.pathfinder.find_path(sp) else math.inf

    def close(self) -> None:
        self.sim.close()


__all__ = ["HabitatEnv"]
