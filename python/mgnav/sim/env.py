"""`NavEnv`: the gymnasium environment of the built-in ImageNav and InstanceImageNav tasks.

Observations (Habitat keys): rgb uint8 (H, W, 3), depth float32 (H, W, 1) metres, `imagegoal` or
`instance_imagegoal` uint8 (H, W, 3), gps float32 (2,), compass float32 (1,), plus `instance` and
`goal_instance` int32 (H, W) for the ground-truth segmenter only. Actions: Discrete(4) = stop, move_forward,
turn_left, turn_right. An episode ends (terminated) when the agent calls stop, and is truncated at `max_steps`.
`info` carries Habitat's measures (success, spl, soft_spl, distance_to_goal, ...) and the collision count.

The reward is Habitat's navigation reward: decrease of geodesic distance to the goal, minus a 0.01 slack per
step, plus 2.5 on success.

`reset(seed=..., options={"episode": Episode, "world": World, "obstacles": K})` runs an explicit episode in a
pre-built world (evaluation reuses one World per scene); without options an episode is generated on a scene
drawn from `scene_seeds` with the env's seeded generator.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from mgnav.embodiment import DEFAULT as _ROBOT
from mgnav.embodiment import Embodiment
from mgnav.errors import ConfigError, EpisodeError, InvalidInputError, SceneError
from mgnav.sim.episodes import Episode, check_task, imagenav_episode, instance_imagenav_episode, render_goal, _bin_for
from mgnav.sim.generate import generate_scene
from mgnav.sim.raster import DEFAULT_RENDERER, check_renderer
from mgnav.sim.metrics import MAX_STEPS, SUCCESS_DISTANCE, EpisodeTracker
from mgnav.sim.sensors import OdometryNoise, PoseSensors
from mgnav.sim.world import STOP, AgentState, World
from mgnav.sim.world_effects import NO_EFFECTS, episode_effects  # world-profile hook
from mgnav.sim.profile import DEFAULT as _CLEAN_WORLD
from mgnav.sim.profile import WorldProfile

INSTANCE_HIGH = 2**31 - 1
GPS_RANGE = 100.0  # metres; generated apartments are far smaller, so gps never leaves the box


class NavEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        task: str = "imagenav",
        scene_seeds: Sequence[int] = (0,),
        resolution: int | None = None,
        hfov: float | None = None,
        max_steps: int = MAX_STEPS,
        success_distance: float = SUCCESS_DISTANCE,
        obstacles: int = 0,
        odometry_noise: OdometryNoise | None = None,
        render_mode: str | None = None,
        embodiment: Embodiment | None = None,
        renderer: str = DEFAULT_RENDERER,
        world_profile: WorldProfile | str | dict | None = None,
    ) -> None:
        """`embodiment` (default the built-in robot) is the cameras the worlds render with (RGB and depth each its
        own) and the body they move; `resolution` (a square side) and `hfov` override both cameras with one. Depth
        is delivered as the embodiment's sensor delivers it: normalised to [0, 1] over its range when
        `normalized_depth`. `renderer` ("rust" or "pybullet") renders the worlds the env builds itself.
        `world_profile` (mgnav.sim.profile; default the clean world) adds actuation, sensor and lighting noise to
        episodes."""
        self.task = check_task(task)
        self.renderer = check_renderer(renderer)
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode {render_mode!r} is not supported; use None or 'rgb_array'")
        if not len(scene_seeds):
            raise ConfigError("scene_seeds is empty")
        if max_steps < 1 or success_distance <= 0 or obstacles < 0:
            raise ConfigError(f"max_steps >= 1, success_distance > 0 and obstacles >= 0 needed, got {max_steps}, {success_distance}, {obstacles}")
        self.scene_seeds = [int(s) for s in scene_seeds]
        e = embodiment or _ROBOT
        if resolution is not None or hfov is not None:
            side = e.depth_width if resolution is None else int(resolution)
            h_side = e.depth_height if resolution is None else int(resolution)
            e = e.replace(rgb_width=side, rgb_height=h_side, depth_width=side, depth_height=h_side,
                          rgb_hfov=e.rgb_hfov if hfov is None else float(hfov),
                          depth_hfov=e.depth_hfov if hfov is None else float(hfov))
        self.embodiment = e  # RGB and depth each with its own camera (`World.rgb_camera`, `World.camera`)
        self.resolution, self.hfov = e.depth_width, e.depth_hfov  # kept for callers that read them
        self.max_steps, self.success_distance, self.obstacles = int(max_steps), float(success_distance), int(obstacles)
        self.render_mode = render_mode
        self.goal_key = "imagegoal" if self.task == "imagenav" else "instance_imagegoal"
        h, w = e.rgb_height, e.rgb_width
        self._max_depth = e.max_depth
        self.observation_space = spaces.Dict(
            {
                "rgb": spaces.Box(0, 255, (h, w, 3), np.uint8),
                "depth": spaces.Box(0.0, 1.0 if e.normalized_depth else self._max_depth,
                                    (e.depth_height, e.depth_width, 1), np.float32),
                self.goal_key: spaces.Box(0, 255, (h, w, 3), np.uint8),
                "gps": spaces.Box(-GPS_RANGE, GPS_RANGE, (2,), np.float32),
                "compass": spaces.Box(-np.pi, np.pi, (1,), np.float32),
                "instance": spaces.Box(-1, INSTANCE_HIGH, (h, w), np.int32),
                "goal_instance": spaces.Box(-1, INSTANCE_HIGH, (h, w), np.int32),
            }
        )
        self.action_space = spaces.Discrete(4)
        self._noise = odometry_noise
        # world-profile hook: the profile's per-episode effects (NO_EFFECTS for the clean world)
        self.world_profile = _CLEAN_WORLD if world_profile is None else WorldProfile.resolve(world_profile)
        self._effects = NO_EFFECTS
        self._own_worlds: dict[int, World] = {}
        self.world: World | None = None
        self.episode: Episode | None = None
        self.state: AgentState | None = None
        self._obs: dict[str, np.ndarray] | None = None

    # ---- episode set-up ------------------------------------------------------------------------------------

    def _world_for(self, seed: int) -> World:
        if seed not in self._own_worlds:
            for old in self._own_worlds.values():  # one owned world at a time: worlds hold a renderer each
                old.close()
            self._own_worlds = {seed: World(generate_scene(seed), embodiment=self.embodiment, renderer=self.renderer)}
        return self._own_worlds[seed]

    def _new_episode(self) -> tuple[World, Episode]:
        make = imagenav_episode if self.task == "imagenav" else instance_imagenav_episode
        for _ in range(20):
            seed = self.scene_seeds[int(self.np_random.integers(len(self.scene_seeds)))]
            world = self._world_for(seed)
            ep = make(world, self.np_random, str(int(self.np_random.integers(2**31))), _bin_for(int(self.np_random.integers(3))))
            if ep is not None:
                return world, ep
        raise EpisodeError(f"could not generate a {self.task} episode on scenes {self.scene_seeds}")

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        episode, world = options.get("episode"), options.get("world")
        if world is not None and not isinstance(world, World):
            raise InvalidInputError(f"options['world'] must be a World, got {type(world).__name__}")
        if episode is not None:
            if not isinstance(episode, Episode):
                raise InvalidInputError(f"options['episode'] must be an Episode, got {type(episode).__name__}")
            if episode.task != self.task:
                raise ConfigError(f"episode {episode.episode_id} is a {episode.task} episode; this env runs {self.task}")
            world = world or self._world_for(episode.scene_seed)
            if world.scene.scene_id != episode.scene_id:
                raise EpisodeError(f"episode {episode.episode_id} is on scene {episode.scene_id}, the world holds {world.scene.scene_id}")
        else:
            if world is not None:
                raise InvalidInputError("options['world'] needs options['episode'] too")
            world, episode = self._new_episode()
        e = self.embodiment
        for what, cam, want in (("depth", world.camera, (e.depth_width, e.depth_height)),
                                ("RGB", world.rgb_camera, (e.rgb_width, e.rgb_height))):
            if (cam.width, cam.height) != want:
                raise ConfigError(f"world renders {what} {cam.width}x{cam.height}, env expects {want[0]}x{want[1]}")
        if self.world is not None and self.world is not world:
            self.world.clear_obstacles()
        self.world, self.episode = world, episode
        start = AgentState(np.asarray(episode.start_position), episode.start_yaw)
        if not world.is_navigable(start.position):
            raise SceneError(f"episode {episode.episode_id}: start {episode.start_position} is off the navigable space")
        goals = episode.success_points()
        if not any(world.is_navigable(g) for g in goals):
            # the grid would snap such a goal to the nearest free cell; an episode must not rely on that
            raise EpisodeError(f"episode {episode.episode_id}: the goal cannot be reached (no goal point lies on the navigable space)")
        world.clear_obstacles()
        k = int(options.get("obstacles", self.obstacles))
        if k:
            world.add_obstacles(k, self.np_random, keep_reachable=[(start.position, goals)])
        self.tracker = EpisodeTracker(lambda p: world.distance_to_goals(p, goals), start.position, self.success_distance, self.max_steps)
        if not np.isfinite(self.tracker.d0):
            raise EpisodeError(f"episode {episode.episode_id}: the goal cannot be reached from the start")
        self.sensors = PoseSensors(self._noise, np.random.default_rng(int(self.np_random.integers(2**31))))
        self.sensors.reset(start)
        self._effects = episode_effects(self.world_profile, world, self.np_random, start)  # world-profile hook
        self.state = start
        goal_view = self._effects.goal(render_goal(world, episode))  # world-profile hook
        self._goal = {self.goal_key: goal_view["rgb"], "goal_instance": goal_view["instance"]}
        self._last_distance = self.tracker.d0
        return self._observe(), self._info()

    # ---- stepping ----------------------------------------------------------------------------------------------

    def _observe(self) -> dict[str, np.ndarray]:
        assert self.world is not None and self.state is not None
        view = self._effects.observe(self.world.observe(self.state))  # world-profile hook
        goal = {k: v.copy() for k, v in self._goal.items()}  # callers keep observations: never hand out shared arrays
        depth = view["depth"]
        e = self.embodiment
        if e.normalized_depth:  # as habitat-lab's depth sensor: (d - min) / (max - min), clipped to [0, 1]
            depth = np.clip((depth - e.min_depth) / (e.max_depth - e.min_depth), 0.0, 1.0).astype(np.float32)
        obs = {"rgb": view["rgb"], "depth": depth, "instance": view["instance"], **goal, **self._effects.pose(self.state, self.sensors)}
        self._obs = obs
        return obs

    def _info(self) -> dict[str, Any]:
        assert self.episode is not None
        return {**self.tracker.metrics(), "episode_id": self.episode.episode_id, "scene_id": self.episode.scene_id}

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self.world is None or self.state is None:
            raise InvalidInputError("call reset() before step()")
        if self.tracker.done:
            raise InvalidInputError("the episode is over; call reset()")
        a = int(np.asarray(action).item()) if np.ndim(action) == 0 else action
        self.state, collided = self._effects.step(self.world, self.state, a)  # world-profile hook
        self.tracker.update(self.state.position, stop=a == STOP, collided=collided)
        obs = self._observe()
        info = self._info()
        d = self.tracker.distance_to_goal
        reward = (self._last_distance - d if np.isfinite(d) and np.isfinite(self._last_distance) else 0.0) - 0.01
        self._last_distance = d
        if a == STOP:
            reward += 2.5 * info["success"]
        terminated = bool(self.tracker.called_stop)
        truncated = bool(not terminated and self.tracker.steps >= self.max_steps)
        return obs, float(reward), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array" or self._obs is None:
            return None
        return np.concatenate([self._obs["rgb"], self._obs[self.goal_key]], axis=1)

    def close(self) -> None:
        for w in self._own_worlds.values():
            w.close()
        self._own_worlds = {}
        self.world = None


def register_envs() -> None:
    """Register MGNav/ImageNav-v0 and MGNav/InstanceImageNav-v0 (idempotent)."""
    for env_id, task in (("MGNav/ImageNav-v0", "imagenav"), ("MGNav/InstanceImageNav-v0", "instance-imagenav")):
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="mgnav.sim.env:NavEnv", kwargs={"task": task}, max_episode_steps=None)
