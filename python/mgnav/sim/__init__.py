"""The built-in simulator: procedural apartments, a pybullet + Rust world, sensors, tours, episodes, metrics and
a gymnasium environment. Conventions (frames, actions, shapes) are those of docs/interfaces.md."""

from __future__ import annotations

import os as _os
import sys as _sys


def _import_pybullet_quietly() -> None:
    """pybullet prints its build date to the C-level stderr on import; keep the commands' output clean."""
    _sys.stderr.flush()
    saved, devnull = _os.dup(2), _os.open(_os.devnull, _os.O_WRONLY)
    try:
        _os.dup2(devnull, 2)
        import pybullet  # noqa: F401
    finally:
        _os.dup2(saved, 2)
        _os.close(saved)
        _os.close(devnull)


_import_pybullet_quietly()

from mgnav.sim.categories import CATEGORIES, ROOM_TYPES, category_id, category_name
from mgnav.sim.generate import SceneConfig, generate_scene
from mgnav.sim.render import CameraConfig, yaw_quaternion
from mgnav.sim.scene import SCENE_VERSION, Door, Material, Part, Room, Scene, SceneObject
from mgnav.sim.env import NavEnv, register_envs
from mgnav.sim.episodes import (
    DIFFICULTY_BINS,
    TASKS,
    Episode,
    EpisodeConfig,
    Goal,
    ImageGoal,
    ViewPoint,
    generate_episodes,
    load_episodes,
    render_goal,
    save_episodes,
)
from mgnav.sim.metrics import MAX_STEPS, SUCCESS_DISTANCE, EpisodeTracker, soft_spl, spl, success
from mgnav.sim.sensors import OdometryNoise, PoseSensors
from mgnav.sim.topdown import MapFrame, category_color, map_frame, topdown_map, tour_picture
from mgnav.sim.tour import Tour, TourConfig, plan_tour, record_tour
from mgnav.sim.world import (
    ACTIONS,
    MOVE_FORWARD,
    STOP,
    TURN_LEFT,
    TURN_RIGHT,
    AgentConfig,
    AgentState,
    GridConfig,
    World,
    wrap_angle,
    yaw_from_quaternion,
)

register_envs()

__all__ = [
    "DIFFICULTY_BINS",
    "MAX_STEPS",
    "SUCCESS_DISTANCE",
    "TASKS",
    "Episode",
    "EpisodeConfig",
    "EpisodeTracker",
    "Goal",
    "ImageGoal",
    "NavEnv",
    "OdometryNoise",
    "PoseSensors",
    "Tour",
    "TourConfig",
    "ViewPoint",
    "MapFrame",
    "category_color",
    "map_frame",
    "topdown_map",
    "tour_picture",
    "generate_episodes",
    "load_episodes",
    "plan_tour",
    "record_tour",
    "register_envs",
    "render_goal",
    "save_episodes",
    "soft_spl",
    "spl",
    "success",
    "ACTIONS",
    "CATEGORIES",
    "MOVE_FORWARD",
    "ROOM_TYPES",
    "SCENE_VERSION",
    "STOP",
    "TURN_LEFT",
    "TURN_RIGHT",
    "AgentConfig",
    "AgentState",
    "CameraConfig",
    "Door",
    "GridConfig",
    "Material",
    "Part",
    "Room",
    "Scene",
    "SceneConfig",
    "SceneObject",
    "World",
    "category_id",
    "category_name",
    "generate_scene",
    "wrap_angle",
    "yaw_from_quaternion",
    "yaw_quaternion",
]
