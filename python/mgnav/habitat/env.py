"""`HabitatEnv`: habitat-sim behind the episode interface `mgnav eval` drives (`mgnav.sim.env_protocol.EpisodeEnv`,
which the built-in `NavEnv` satisfies too), and the tour of a habitat-sim scene recorded with the sim's own actions.

One `HabitatEnv` holds one scene of a habitat-sim scene dataset (HM3D, MP3D, or a built-in scene exported by
`mgnav export habitat`) and one agent carrying the robot's RGB, depth and semantic sensors (the embodiment's sizes,
fields of view and mounting), plus the tour camera's when it differs (the memory is built from frames of the camera
the shipped models were trained on, `mgnav` by default).

- `record_tour(out)`: waypoints sampled on the navmesh (`pathfinder.get_random_navigable_point`, snapped), visited
  in greedy geodesic order; between them the agent follows `pathfinder.find_path`'s shortest path with its own
  `turn_left` / `turn_right` / `move_forward` actions and looks around at every waypoint; every frame (RGB, metric
  depth, semantic ids - 1 = object ids) and pose goes into a tour folder (`mgnav.sim.tour.write_tour_folder`).
- `reset(options={"episode": Episode})` / `step(action)`: observations as `NavEnv` returns them: RGB without
  alpha, depth clipped to the embodiment's range and normalised to [0, 1] when its sensor normalises (as
  habitat-lab's depth sensor does; the agent turns it back into metres with the same embodiment), GPS / compass
  from `mgnav.sim.sensors`; actions 0..3 = stop, move_forward, turn_left, turn_right (stop does not step the sim);
  success, SPL and SoftSPL on the geodesic distance of `pathfinder.find_path(MultiGoalShortestPath)`.

Nothing here imports habitat-sim at module level: `HabitatEnv(...)` does, through `mgnav.habitat.require`, which
raises one ImportError line naming the install when it is missing. The mapping helpers are pure numpy.
"""

from __future__ import annotations

import importlib
import math
import os
from typing import Any

import numpy as np

from mgnav.embodiment import DEFAULT, Embodiment
from mgnav.errors import EpisodeError, InvalidInputError, SceneError
from mgnav.habitat import require
from mgnav.habitat.datasets import SEMANTIC_ID_OFFSET, scene_seed_of
from mgnav.habitat.observations import ACTION_NAMES
from mgnav.sim.episodes import Episode, check_task
from mgnav.sim.metrics import SUCCESS_DISTANCE, EpisodeTracker
from mgnav.sim.sensors import PoseSensors
from mgnav.sim.world import AgentState, wrap_angle

TOUR_PREFIX = "tour_"  # uuids of the tour camera's sensors when it is not the robot's


# ---- pure mappings (tested without habitat-sim) -----------------------------------------------------------------


def same_camera(a: Embodiment, b: Embodiment) -> bool:
    """Whether two embodiments' sensors render the same frames (then the tour reuses the robot's sensors)."""
    keys = ("rgb_width", "rgb_height", "rgb_hfov", "depth_width", "depth_height", "depth_hfov", "sensor_height", "sensor_forward")
    return all(getattr(a, k) == getattr(b, k) for k in keys)


def yaw_quaternion_coeffs(yaw: float) -> list[float]:
    """[x, y, z, w] of a rotation by `yaw` about +y (0 looks along -z; + turns left), habitat-sim's convention."""
    return [0.0, math.sin(yaw / 2), 0.0, math.cos(yaw / 2)]


def yaw_of_rotation(rotation: Any) -> float:
    """The yaw of habitat-sim's agent rotation: a numpy-quaternion (w, x, y, z attributes) or [x, y, z, w]."""
    if hasattr(rotation, "w") and hasattr(rotation, "y"):
        x, y, z, w = float(rotation.x), float(rotation.y), float(rotation.z), float(rotation.w)
    else:
        x, y, z, w = (float(v) for v in np.asarray(rotation, dtype=np.float64).reshape(4))
    # the heading of -z rotated by the quaternion: robust to the small pitch / roll a navmesh step may add
    fx, fz = -2.0 * (x * z + w * y), -(1.0 - 2.0 * (x * x + y * y))
    return math.atan2(-fx, -fz)


def map_sensors(raw: dict[str, Any], embodiment: Embodiment, prefix: str = "") -> dict[str, np.ndarray]:
    """habitat-sim sensor observations (`<prefix>rgb` uint8 (H, W, 4), `<prefix>depth` float32 (H, W) metres,
    `<prefix>instance` uint32 semantic ids) as the project's: rgb (H, W, 3), depth (H, W, 1) clipped to the
    embodiment's range and normalised when its sensor normalises, instance int32 object ids (-1: none)."""
    for key in ("rgb", "depth", "instance"):
        if prefix + key not in raw:
            raise InvalidInputError(f"habitat-sim observation has no {prefix + key!r} (keys: {', '.join(sorted(map(str, raw)))})")
    rgb = np.asarray(raw[prefix + "rgb"])
    if rgb.ndim != 3 or rgb.shape[2] not in (3, 4) or rgb.dtype != np.uint8:
        raise InvalidInputError(f"habitat-sim {prefix}rgb must be uint8 (H, W, 3|4), got {rgb.dtype} {rgb.shape}")
    depth = np.nan_to_num(np.asarray(raw[prefix + "depth"], dtype=np.float32), nan=0.0, posinf=0.0)
    depth = depth.reshape(depth.shape[:2])
    e = embodiment
    depth = np.clip(depth, e.min_depth, e.max_depth)
    if e.normalized_depth:  # habitat-lab's DEPTH sensor: (d - min) / (max - min) after clipping
        depth = (depth - e.min_depth) / (e.max_depth - e.min_depth)
    semantic = np.asarray(raw[prefix + "instance"]).astype(np.int64)
    return {"rgb": np.ascontiguousarray(rgb[:, :, :3]), "depth": depth.astype(np.float32)[:, :, None],
            "instance": (semantic - SEMANTIC_ID_OFFSET).astype(np.int32)}


def check_action(action: Any) -> int:
    a = np.asarray(action)
    if a.ndim != 0 or not np.issubdtype(a.dtype, np.integer) or not 0 <= int(a) < len(ACTION_NAMES):
        raise InvalidInputError(f"action {action!r} is not one of 0..3 ({', '.join(ACTION_NAMES)})")
    return int(a)


# ---- habitat-sim configuration ----------------------------------------------------------------------------------


def _deg(hs: Any, value: float) -> Any:
    """habitat-sim takes a field of view as magnum's Deg (it ships with magnum; a float elsewhere)."""
    try:
        return importlib.import_module("magnum").Deg(float(value))
    except ImportError:
        return float(value)


def _sensor_specs(hs: Any, e: Embodiment, prefix: str) -> list[Any]:
    specs = []
    for key, kind, (w, h), hfov in (("rgb", hs.SensorType.COLOR, (e.rgb_width, e.rgb_height), e.rgb_hfov),
                                    ("depth", hs.SensorType.DEPTH, (e.depth_width, e.depth_height), e.depth_hfov),
                                    ("instance", hs.SensorType.SEMANTIC, (e.rgb_width, e.rgb_height), e.rgb_hfov)):
        spec = hs.CameraSensorSpec()
        spec.uuid, spec.sensor_type = prefix + key, kind
        spec.resolution = [h, w]  # habitat-sim: [rows, columns]
        spec.hfov = _deg(hs, hfov)
        spec.position = [0.0, e.sensor_height, -e.sensor_forward]
        specs.append(spec)
    return specs


def sim_configuration(hs: Any, scene_id: str, scene_dataset_config: str, e: Embodiment, tour: Embodiment | None = None,
                      seed: int = 0) -> Any:
    """habitat-sim's `Configuration` of one agent with the robot's body, actions and sensors (and the tour
    camera's under `tour_*` when given)."""
    sensors = _sensor_specs(hs, e, "")
    if tour is not None:
        sensors += _sensor_specs(hs, tour, TOUR_PREFIX)
    agent = hs.agent.AgentConfiguration(
        height=e.height, radius=e.radius, sensor_specifications=sensors,
        action_space={
            "move_forward": hs.agent.ActionSpec("move_forward", hs.agent.ActuationSpec(amount=e.forward_step)),
            "turn_left": hs.agent.ActionSpec("turn_left", hs.agent.ActuationSpec(amount=e.turn_angle)),
            "turn_right": hs.agent.ActionSpec("turn_right", hs.agent.ActuationSpec(amount=e.turn_angle)),
        })
    backend = hs.SimulatorConfiguration()
    backend.scene_id, backend.scene_dataset_config_file = scene_id, scene_dataset_config
    backend.allow_sliding = e.sliding
    backend.random_seed = int(seed)
    return hs.Configuration(backend, [agent])


# ---- the environment --------------------------------------------------------------------------------------------


class HabitatEnv:
    """habitat-sim behind `EpisodeEnv`. `scene_id`: a scene asset path or a handle of `scene_dataset_config`;
    `scene_seed`: the built-in scene it is (default: read from an exported scene's name, else -1)."""

    def __init__(self, scene_id: str, scene_dataset_config: str = "default", embodiment: str | Embodiment = "mgnav",
                 task: str = "instance-imagenav", max_steps: int | None = None, success_distance: float = SUCCESS_DISTANCE,
                 tour_embodiment: str | Embodiment = DEFAULT, scene_seed: int | None = None, seed: int = 0) -> None:
        self._hs = require("habitat_sim")
        self.embodiment = Embodiment.resolve(embodiment)
        self.tour_embodiment = Embodiment.resolve(tour_embodiment)
        self.task = check_task(task)
        self.goal_key = "imagegoal" if self.task == "imagenav" else "instance_imagegoal"
        self.max_steps = int(max_steps or self.embodiment.max_steps)
        self.success_distance = float(success_distance)
        if self.max_steps < 1 or self.success_distance <= 0:
            raise InvalidInputError(f"max_steps >= 1 and success_distance > 0 needed, got {max_steps}, {success_distance}")
        self.scene_id = str(scene_id)
        self.builtin_seed = scene_seed_of(self.scene_id)  # an exported built-in scene (None: HM3D, MP3D, ...)
        found = self.builtin_seed
        self.scene_seed = int(scene_seed if scene_seed is not None else (found if found is not None else -1))
        shared = same_camera(self.embodiment, self.tour_embodiment)
        self._tour_prefix = "" if shared else TOUR_PREFIX
        self.sim = self._hs.Simulator(sim_configuration(self._hs, self.scene_id, scene_dataset_config, self.embodiment,
                                                        None if shared else self.tour_embodiment, seed))
        self.episode: Episode | None = None
        self.sensors = PoseSensors()
        self._raw: dict[str, Any] | None = None

    # ---- poses ------------------------------------------------------------------------------------------------

    @property
    def pathfinder(self) -> Any:
        return self.sim.pathfinder

    @property
    def state(self) -> AgentState:
        s = self.sim.get_agent(0).get_state()
        return AgentState(np.asarray(s.position, dtype=np.float64).reshape(3), yaw_of_rotation(s.rotation))

    def set_pose(self, position: np.ndarray | list[float], yaw: float) -> None:
        state = self._hs.AgentState()
        state.position = np.asarray(position, dtype=np.float32).reshape(3)
        state.rotation = self._hs.utils.common.quat_from_coeffs(yaw_quaternion_coeffs(float(yaw)))
        self.sim.get_agent(0).set_state(state)

    def render(self, position: np.ndarray | list[float], yaw: float, tour: bool = False) -> dict[str, np.ndarray]:
        """The frames at a pose (the agent is moved there): the robot's sensors, or the tour camera's."""
        self.set_pose(position, yaw)
        raw = self.sim.get_sensor_observations()
        if tour:
            return map_sensors(raw, self.tour_embodiment.replace(normalized_depth=False), self._tour_prefix)
        return map_sensors(raw, self.embodiment)

    # ---- tour -------------------------------------------------------------------------------------------------

    def tour_waypoints(self, points: int = 12, seed: int = 0) -> list[np.ndarray]:
        """`points` navigable points (sampled, snapped), ordered greedily by geodesic distance from the first."""
        if points < 1:
            raise InvalidInputError(f"a tour needs at least 1 waypoint, got {points}")
        pf = self.pathfinder
        pf.seed(int(seed))
        todo = []
        for _ in range(points):
            p = np.asarray(pf.snap_point(pf.get_random_navigable_point()), dtype=np.float64)
            if np.isfinite(p).all():
                todo.append(p)
        if not todo:
            raise SceneError(f"scene {self.scene_id}: the navmesh gave no navigable point (is a navmesh loaded?)")
        order = [todo.pop(0)]
        while todo:
            d = [self._path(order[-1], q)[0] for q in todo]
            k = int(np.argmin(d))
            if not np.isfinite(d[k]):
                break  # the rest lie on other islands of the navmesh
            order.append(todo.pop(k))
        return order

    def _path(self, a: np.ndarray, b: np.ndarray) -> tuple[float, list[np.ndarray]]:
        sp = self._hs.ShortestPath()
        sp.requested_start, sp.requested_end = np.asarray(a, np.float32), np.asarray(b, np.float32)
        if not self.pathfinder.find_path(sp):
            return math.inf, []
        return float(sp.geodesic_distance), [np.asarray(p, dtype=np.float64) for p in sp.points]

    def record_tour(self, out: str | os.PathLike[str], points: int = 12, seed: int = 0, progress: bool = False):
        """Walk the navmesh through `points` sampled waypoints with the sim's actions, looking around at each,
        and write every frame into the tour folder `out` (atomically); returns the loaded `Tour`."""
        from mgnav.sim.tour import write_tour_folder

        e, tour_e = self.embodiment, self.tour_embodiment
        waypoints = self.tour_waypoints(points, seed)
        frames: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        poses: list[tuple[np.ndarray, float, bool]] = []
        metric = tour_e.replace(normalized_depth=False, min_depth=0.0, max_depth=65.535)  # the folder's mm range

        def keep(raw: dict[str, Any], stop: bool) -> None:
            view = map_sensors(raw, metric, self._tour_prefix)
            frames.append((view["rgb"], np.round(view["depth"][:, :, 0] * 1000.0).astype(np.uint16), view["instance"]))
            s = self.state
            poses.append((s.position, s.yaw, stop))

        def look_around() -> None:
            for _ in range(max(1, round(360.0 / e.turn_angle))):
                keep(self.sim.step("turn_left"), True)

        self.set_pose(waypoints[0], 0.0)
        keep(self.sim.get_sensor_observations(), True)
        look_around()
        for target in waypoints[1:]:
            _, path = self._path(self.state.position, target)
            for corner in path[1:]:
                self._drive_to(corner, keep)
            look_around()
        positions = np.array([p for p, _, _ in poses])
        yaws = np.array([y for _, y, _ in poses])
        camera = {"width": tour_e.rgb_width, "height": tour_e.rgb_height, "hfov": tour_e.rgb_hfov,
                  "camera_height": tour_e.sensor_height, "intrinsics": tour_e.intrinsics("rgb").matrix().tolist()}

        def frame(i: int):
            rgb, mm, instance = frames[i]
            return rgb, mm.astype(np.float32) / 1000.0, instance

        return write_tour_folder(out, positions, yaws, frame, camera, [-1] * len(poses), [s for _, _, s in poses],
                                 self._scene_name(), self.scene_seed, progress)

    def _drive_to(self, target: np.ndarray, keep) -> None:
        """Turn towards `target` and walk to within half a step of it with the sim's actions (a blocked step
        that gains nothing ends the leg: the navmesh path bends around what blocked it)."""
        e = self.embodiment
        turn = math.radians(e.turn_angle)
        s = self.state
        budget = int(4 * (np.linalg.norm((target - s.position)[[0, 2]]) / e.forward_step + math.pi / turn)) + 8
        for _ in range(budget):
            s = self.state
            d = (target - s.position)[[0, 2]]
            dist = float(np.linalg.norm(d))
            if dist <= e.forward_step / 2:
                return
            delta = wrap_angle(math.atan2(-d[0], -d[1]) - s.yaw)
            if abs(delta) > turn / 2:
                keep(self.sim.step("turn_left" if delta > 0 else "turn_right"), False)
                continue
            raw = self.sim.step("move_forward")
            keep(raw, False)
            moved = float(np.linalg.norm((self.state.position - s.position)[[0, 2]]))
            if raw.get("collided", False) and moved < e.forward_step / 4:
                return

    def _scene_name(self) -> str:
        if self.scene_seed >= 0:
            return f"mgnav_{self.scene_seed:05d}"
        return os.path.basename(self.scene_id).split(".", 1)[0]

    # ---- episodes ---------------------------------------------------------------------------------------------

    def geodesic(self, start: np.ndarray, points: np.ndarray) -> float:
        """Geodesic distance on the navmesh from `start` to the nearest of `points` (inf when none is reachable)."""
        sp = self._hs.MultiGoalShortestPath()
        sp.requested_start = np.asarray(start, np.float32).reshape(3)
        sp.requested_ends = [np.asarray(p, np.float32).reshape(3) for p in np.asarray(points).reshape(-1, 3)]
        return float(sp.geodesic_distance) if self.pathfinder.find_path(sp) else math.inf

    @property
    def instance_categories(self) -> np.ndarray:
        """Category id per object id (the ground-truth segmenter's lookup): the built-in scene's, or from the
        scene's semantic annotation by category name (-1 where the project has no such category)."""
        if self.builtin_seed is not None:
            from mgnav.sim.generate import generate_scene

            return np.asarray(generate_scene(self.builtin_seed).object_categories(), dtype=np.int32)
        from mgnav.sim.categories import CATEGORIES

        objects = getattr(getattr(self.sim, "semantic_scene", None), "objects", None) or []
        ids = {}
        for obj in objects:
            try:
                sid, name = int(obj.semantic_id), obj.category.name().lower().replace(" ", "_")
            except (AttributeError, TypeError, ValueError):
                continue
            ids[sid - SEMANTIC_ID_OFFSET] = CATEGORIES.index(name) if name in CATEGORIES else -1
        out = np.full(max(ids, default=-1) + 1, -1, dtype=np.int32)
        for k, v in ids.items():
            if k >= 0:
                out[k] = v
        return out

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start `options["episode"]` (an `Episode` of this scene; `options["world"]` is ignored: the sim is the
        world). Episodes are not generated here: they come from an episode file or the built-in generator."""
        episode = (options or {}).get("episode")
        if not isinstance(episode, Episode):
            raise InvalidInputError(f"HabitatEnv.reset needs options['episode'] (an Episode), got {type(episode).__name__}")
        if episode.task != self.task:
            raise EpisodeError(f"episode {episode.episode_id} is a {episode.task} episode; this env runs {self.task}")
        if self.scene_seed >= 0 and episode.scene_seed != self.scene_seed:
            raise EpisodeError(f"episode {episode.episode_id} is on scene {episode.scene_id}, the sim holds {self.scene_id}")
        start = AgentState(np.asarray(episode.start_position, dtype=np.float64), episode.start_yaw)
        pf = self.pathfinder
        if not pf.is_navigable(np.asarray(start.position, np.float32)):
            raise SceneError(f"episode {episode.episode_id}: start {episode.start_position} is off the navmesh of {self.scene_id}")
        goals = episode.success_points()
        self.tracker = EpisodeTracker(lambda p: self.geodesic(p, goals), start.position, self.success_distance, self.max_steps)
        if not np.isfinite(self.tracker.d0):
            raise EpisodeError(f"episode {episode.episode_id}: no goal point can be reached from the start on the navmesh")
        self.episode = episode
        self.sensors = PoseSensors(None, np.random.default_rng(0 if seed is None else int(seed)))
        self.sensors.reset(start)
        ig = episode.image_goal
        goal = self.render(np.asarray(ig.position) - [0.0, self.embodiment.sensor_height, 0.0], wrap_angle(
            yaw_of_rotation(ig.rotation)))
        self._goal = {self.goal_key: goal["rgb"], "goal_instance": goal["instance"]}
        self.set_pose(start.position, start.yaw)  # last: the agent stands at the start
        self._raw = self.sim.get_sensor_observations()
        self._last_distance = self.tracker.d0
        return self._observe(start), self._info()

    def _observe(self, state: AgentState) -> dict[str, np.ndarray]:
        assert self._raw is not None
        view = map_sensors(self._raw, self.embodiment)
        goal = {k: v.copy() for k, v in self._goal.items()}
        return {**view, **goal, **self.sensors.read(state)}

    def _info(self) -> dict[str, Any]:
        assert self.episode is not None
        return {**self.tracker.metrics(), "episode_id": self.episode.episode_id, "scene_id": self.episode.scene_id}

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self.episode is None:
            raise InvalidInputError("call reset(options={'episode': ...}) before step()")
        if self.tracker.done:
            raise InvalidInputError("the episode is over; call reset()")
        a = check_action(action)
        collided = False
        if a:  # stop ends the episode where the agent stands: the sim does not step
            self._raw = self.sim.step(ACTION_NAMES[a])
            collided = bool(self._raw.get("collided", False))
        state = self.state
        self.tracker.update(state.position, stop=a == 0, collided=collided)
        obs, info = self._observe(state), self._info()
        d = self.tracker.distance_to_goal
        reward = (self._last_distance - d if np.isfinite(d) and np.isfinite(self._last_distance) else 0.0) - 0.01
        self._last_distance = d
        if a == 0:
            reward += 2.5 * info["success"]
        terminated = bool(self.tracker.called_stop)
        truncated = bool(not terminated and self.tracker.steps >= self.max_steps)
        return obs, float(reward), terminated, truncated, info

    def close(self) -> None:
        self.sim.close()


__all__ = ["HabitatEnv", "check_action", "map_sensors", "same_camera", "sim_configuration", "yaw_of_rotation",
           "yaw_quaternion_coeffs"]
