"""A test double of habitat-sim, backed by the project's built-in World: only the API surface
`mgnav.habitat.env.HabitatEnv` uses, with habitat-sim's names, signatures, units and array layouts (checked
against habitat-sim's source: `src_python/habitat_sim/simulator.py`, `agent/agent.py`, the `nav` bindings'
documentation; the list is in docs/habitat.md). It is put on sys.path by tests/test_habitat_sim_flow.py only.

A scene id is a built-in scene: `mgnav_01000`, or any path whose name maps back to a seed
(`.../mgnav_01000.scene_instance.json`), or a key of `SCENES` (a hand-made `mgnav.sim.Scene`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from habitat_sim import agent, nav, utils  # noqa: F401  (habitat_sim exposes these as attributes)
from habitat_sim.agent import AgentConfiguration, AgentState
from habitat_sim.nav import MultiGoalShortestPath, PathFinder, ShortestPath
from habitat_sim.utils.common import quat_from_coeffs

__version__ = "0.0.0-fake"
SCENES: dict[str, Any] = {}  # scene id -> mgnav.sim.Scene, for tests that bring their own scene
LOG: list[tuple[str, Any]] = []  # ("step", action name) / ("set_state", position) of every simulator, for tests


class SensorType:
    NONE, COLOR, DEPTH, SEMANTIC = 0, 1, 2, 4


class CameraSensorSpec:
    """habitat_sim.CameraSensorSpec: uuid, sensor_type, resolution [rows, cols], hfov (degrees, magnum Deg in
    the real one), position relative to the agent body."""

    def __init__(self) -> None:
        self.uuid = ""
        self.sensor_type = SensorType.COLOR
        self.resolution = [128, 128]
        self.hfov = 90.0
        self.position = [0.0, 1.5, 0.0]
        self.orientation = [0.0, 0.0, 0.0]
        self.channels = 4


class SimulatorConfiguration:
    def __init__(self) -> None:
        self.scene_id = ""
        self.scene_dataset_config_file = "default"
        self.allow_sliding = True
        self.random_seed = 0
        self.default_agent_id = 0
        self.enable_physics = False


class Configuration:
    def __init__(self, sim_cfg: SimulatorConfiguration, agents: list[AgentConfiguration]) -> None:
        self.sim_cfg = sim_cfg
        self.agents = agents


def _scene(scene_id: str):
    from mgnav.habitat.datasets import scene_seed_of
    from mgnav.sim import generate_scene

    if scene_id in SCENES:
        return SCENES[scene_id]
    seed = scene_seed_of(scene_id)
    if seed is None:
        raise RuntimeError(f"fake habitat_sim: no scene {scene_id!r}")  # the real one fails to load it too
    return generate_scene(seed)


def _yaw(rotation) -> float:
    return 2.0 * math.atan2(rotation.y, rotation.w)


class _Category:
    def __init__(self, name: str) -> None:
        self._name = name

    def name(self, mapping: str = "") -> str:
        return self._name


class _SemanticObject:
    def __init__(self, semantic_id: int, category: str) -> None:
        self.semantic_id, self.id, self.category = semantic_id, f"obj_{semantic_id}", _Category(category)


class _SemanticScene:
    """habitat_sim's SemanticScene: `objects`, each with `semantic_id` and `category.name()` (semantic id =
    object id + 1 in the fake, as in scenes `mgnav export habitat` writes)."""

    def __init__(self, scene) -> None:
        from mgnav.sim.categories import CATEGORIES

        self.objects = [_SemanticObject(o.id + 1, CATEGORIES[o.category_id]) for o in scene.objects]


class _Agent:
    """habitat_sim.Agent: get_state / set_state / act over the built-in world's motion."""

    def __init__(self, cfg: AgentConfiguration, sim: Simulator) -> None:
        self.agent_config = cfg
        self._sim = sim
        self._position = np.zeros(3)
        self._rotation = quat_from_coeffs([0.0, 0.0, 0.0, 1.0])
        self.initial_state = None

    def get_state(self) -> AgentState:
        return AgentState(np.array(self._position, dtype=np.float32), self._rotation)

    def set_state(self, state: AgentState, reset_sensors: bool = True, infer_sensor_states: bool = True,
                  is_initial: bool = False) -> None:
        rot = state.rotation if hasattr(state.rotation, "w") else quat_from_coeffs(state.rotation)
        pos = np.asarray(state.position, dtype=np.float64).reshape(3)
        norm = math.sqrt(rot.w ** 2 + rot.x ** 2 + rot.y ** 2 + rot.z ** 2)
        if not np.isfinite(pos).all() or abs(norm - 1.0) > 1e-3:  # the real AgentState's validators
            raise ValueError(f"AgentState must have a finite position and a unit rotation, got {pos}, {rot}")
        self._position, self._rotation = pos, rot
        LOG.append(("set_state", pos.round(4).tolist()))
        if is_initial:
            self.initial_state = state

    def act(self, action_id: Any) -> bool:
        from mgnav.sim.world import AgentState as MState

        assert action_id in self.agent_config.action_space, f"No action {action_id} in action space"
        spec = self.agent_config.action_space[action_id]
        index = {"move_forward": 1, "turn_left": 2, "turn_right": 3}[spec.name]
        new, collided = self._sim._body.step_action(MState(self._position.copy(), _yaw(self._rotation)), index)
        self._position = np.asarray(new.position, dtype=np.float64)
        self._rotation = quat_from_coeffs([0.0, math.sin(new.yaw / 2), 0.0, math.cos(new.yaw / 2)])
        return bool(collided)


class Simulator:
    """habitat_sim.Simulator(config): agents, pathfinder, step(action, dt), get_sensor_observations(agent_ids),
    get_agent(id), close(destroy). Each camera spec renders through a built-in World with that camera."""

    def __init__(self, config: Configuration) -> None:
        from mgnav.embodiment import Embodiment
        from mgnav.sim import World

        if not config.agents:
            raise RuntimeError("Config has no agents specified.  Must specify at least 1 agent")
        self.config = config
        scene = _scene(config.sim_cfg.scene_id)
        LOG.append(("scene", config.sim_cfg.scene_id))
        cfg = config.agents[config.sim_cfg.default_agent_id]
        space = cfg.action_space
        step = space["move_forward"].actuation.amount if "move_forward" in space else 0.25
        turn = space["turn_left"].actuation.amount if "turn_left" in space else 10.0
        self._worlds: dict[tuple, Any] = {}
        self._specs = list(cfg.sensor_specifications)
        for spec in self._specs or [CameraSensorSpec()]:
            h, w = int(spec.resolution[0]), int(spec.resolution[1])
            key = (w, h, float(spec.hfov), float(spec.position[1]), float(spec.position[2]))
            if key not in self._worlds:
                e = Embodiment(name="fake-habitat", rgb_width=w, rgb_height=h, rgb_hfov=key[2], depth_width=w, depth_height=h,
                               depth_hfov=key[2], sensor_height=key[3], sensor_forward=-key[4], max_depth=10.0,
                               radius=cfg.radius, height=cfg.height, forward_step=step, turn_angle=turn,
                               sliding=config.sim_cfg.allow_sliding)
                self._worlds[key] = World(scene, embodiment=e)
            spec._fake_world = key
        self._body = next(iter(self._worlds.values()))
        self.pathfinder = PathFinder(self._body)
        self.pathfinder.seed(config.sim_cfg.random_seed)
        self.agents = [_Agent(a, self) for a in config.agents]
        self.semantic_scene = _SemanticScene(scene)
        self.closed = False

    def get_agent(self, agent_id: int) -> _Agent:
        return self.agents[agent_id]

    def get_sensor_observations(self, agent_ids: int | list[int] = 0) -> dict[str, Any]:
        if not isinstance(agent_ids, int):
            raise NotImplementedError("the fake habitat_sim renders agent 0 only")
        if self.closed:
            raise RuntimeError("the simulator is closed")
        a = self.agents[agent_ids]
        views = {key: world.render(a._position, _yaw(a._rotation)) for key, world in self._worlds.items()}
        out: dict[str, Any] = {}
        for spec in self._specs:
            v = views[spec._fake_world]
            if spec.sensor_type == SensorType.COLOR:
                rgba = np.full(v["rgb"].shape[:2] + (4,), 255, dtype=np.uint8)
                rgba[:, :, :3] = v["rgb"]
                out[spec.uuid] = rgba
            elif spec.sensor_type == SensorType.DEPTH:
                out[spec.uuid] = v["depth"][:, :, 0].astype(np.float32)  # metres, (rows, cols)
            elif spec.sensor_type == SensorType.SEMANTIC:
                out[spec.uuid] = (v["instance"].astype(np.int64) + 1).astype(np.uint32)  # 0: the stage
        return out

    def step(self, action: Any, dt: float = 1.0 / 60.0) -> dict[str, Any]:
        if isinstance(action, dict):
            raise NotImplementedError("the fake habitat_sim steps agent 0 only")
        LOG.append(("step", action))
        collided = self.agents[0].act(action)
        obs = self.get_sensor_observations()
        obs["collided"] = collided
        return obs

    def close(self, destroy: bool = True) -> None:
        if not self.closed:
            for w in self._worlds.values():
                w.close()
            self.closed = True


__all__ = ["AgentState", "CameraSensorSpec", "Configuration", "MultiGoalShortestPath", "PathFinder", "SensorType",
           "ShortestPath", "Simulator", "SimulatorConfiguration"]
