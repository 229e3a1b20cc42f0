"""The gymnasium environment: env checker, explicit episodes in a shared World, metrics in info, vector envs."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mgnav.sim  # noqa: F401  (registers the env ids)
from mgnav.errors import ConfigError, InvalidInputError
from mgnav.sim import NavEnv, SceneConfig, World, generate_episodes, generate_scene

SEED = 1002


@pytest.fixture(scope="module")
def world():
    w = World(generate_scene(SEED), resolution=32)
    yield w
    w.close()


def test_gymnasium_env_checker_passes() -> None:
    env = NavEnv("imagenav", scene_seeds=[SEED], resolution=32)
    try:
        check_env(env, skip_render_check=True)
    finally:
        env.close()


def test_explicit_episode_in_prebuilt_world(world) -> None:
    ep = generate_episodes("instance-imagenav", [world], 1, progress=False)[0]
    env = NavEnv("instance-imagenav", scene_seeds=[SEED], resolution=32)
    obs, info = env.reset(seed=0, options={"episode": ep, "world": world})
    assert env.observation_space.contains(obs)
    assert set(obs) == {"rgb", "depth", "instance_imagegoal", "gps", "compass", "instance", "goal_instance"}
    assert info["start_distance"] == pytest.approx(ep.geodesic_distance, abs=0.1)
    assert np.allclose(obs["gps"], 0) and obs["compass"][0] == 0
    obs, reward, term, trunc, info = env.step(2)
    assert obs["compass"][0] == pytest.approx(np.radians(30), abs=1e-5)
    obs, reward, term, trunc, info = env.step(0)
    assert term and not trunc and info["success"] == 0.0  # stopped far from the goal
    with pytest.raises(InvalidInputError):
        env.step(1)
    with pytest.raises(ConfigError):
        NavEnv("imagenav").reset(options={"episode": ep, "world": world})
    env.close()


def test_truncation_at_max_steps_and_bad_actions(world) -> None:
    env = NavEnv("imagenav", scene_seeds=[SEED], resolution=32, max_steps=3)
    env.reset(seed=1)
    with pytest.raises(InvalidInputError):
        env.step(7)
    for _ in range(2):
        _, _, term, trunc, _ = env.step(2)
        assert not (term or trunc)
    _, _, term, trunc, info = env.step(3)
    assert trunc and not term and info["steps"] == 3
    env.close()


def test_registered_ids_and_vector_env() -> None:
    envs = gym.make_vec("MGNav/ImageNav-v0", num_envs=2, vectorization_mode="sync", scene_seeds=[SEED], resolution=32)
    try:
        obs, _ = envs.reset(seed=0)
        assert obs["rgb"].shape == (2, 32, 32, 3)
        obs, rew, term, trunc, info = envs.step(np.array([1, 2]))
        assert rew.shape == (2,) and "distance_to_goal" in info
    finally:
        envs.close()
    assert "MGNav/InstanceImageNav-v0" in gym.registry


def test_start_off_navigable_space_and_unreachable_goal(world) -> None:
    import copy

    from mgnav.errors import EpisodeError, SceneError

    ep = generate_episodes("imagenav", [world], 1, progress=False)[0]
    env = NavEnv("imagenav", scene_seeds=[SEED], resolution=32)
    inside_wall = copy.deepcopy(ep)
    wall = world.scene.walls[0]
    inside_wall.start_position = [wall.center[0], 0.0, wall.center[2]]
    with pytest.raises(SceneError, match="off the navigable space"):
        env.reset(options={"episode": inside_wall, "world": world})
    outside = copy.deepcopy(ep)
    x0, z0, _, _ = world.scene.bounds
    outside.goals[0].position = [x0 - 0.3, 0.0, z0 - 0.3]  # on the grid margin, outside the apartment
    with pytest.raises(EpisodeError, match="cannot be reached"):
        env.reset(options={"episode": outside, "world": world})
    env.close()
