"""One evaluation episode: the agent of a configuration driven through one episode of a prepared scene in the
built-in world, and the record of what happened (the line `mgnav eval` appends to `episodes.jsonl`)."""

from __future__ import annotations

import time
from typing import Any, Protocol

import numpy as np

from mgnav.embodiment import DEFAULT
from mgnav.eval.config import EvalConfig
from mgnav.scene_setup import PreparedScene


class Models(Protocol):
    """The loaded models an episode's agent uses (an `EpisodeWorker` holds them between episodes)."""

    encoder: Any
    object_embedder: Any
    policy: Any
    depth_model: Any


def make_agent(config: EvalConfig, scene: PreparedScene, models: Models, embodiment=None):
    """The agent of one episode: the one place evaluation constructs it. `embodiment`: what its observations
    come from (default the configuration's robot)."""
    from mgnav.agent import MGNavAgent

    return MGNavAgent(scene.memory, models.encoder, models.policy, segmenter=scene.segmenter,
                      object_embedder=models.object_embedder, localizer=scene.localizer,
                      config=config.agent_config(), depth_model=models.depth_model,
                      embodiment=embodiment or config.robot)


def run_episode(config: EvalConfig, scene: PreparedScene, index: int, models: Models, recorder=None) -> dict[str, Any]:
    """Episode `index` of `scene`; `recorder(observation, agent, env)` is called after each step when given
    (videos). The world's inserted obstacles are cleared afterwards, so the next episode starts clean."""
    from mgnav.sim import NavEnv

    episode = scene.episodes[index]
    seed = scene.scene.seed
    robot = config.robot
    world = scene.world_for(robot)
    env = NavEnv(task=config.task, scene_seeds=(seed,), resolution=None if robot != DEFAULT else config.resolution,
                 max_steps=config.max_steps, obstacles=config.obstacles, embodiment=robot,
                 world_profile=config.world_profile)
    agent = make_agent(config, scene, models, env.embodiment)
    goal_key = env.goal_key
    t0 = time.perf_counter()
    obs, info = env.reset(seed=episode_seed(config.seed, seed, index),
                          options={"episode": episode, "world": world})
    world_s = time.perf_counter() - t0
    start_pose = None
    if config.localization == "start-pose":
        start_pose = (episode.start_position[0], episode.start_position[2], episode.start_yaw)
    agent.reset(obs[goal_key], goal_instances=obs["goal_instance"], start_pose=start_pose)
    positions = [env.state.position[[0, 2]].round(3).tolist()]
    first_plan: list[int] = []
    done = False
    while not done:
        action = agent.act(obs)
        if not first_plan and agent.state.current_node is not None:
            first_plan = [agent.state.current_node, *agent.state.path]
        if recorder is not None:
            recorder(obs, agent, env)
        t1 = time.perf_counter()
        obs, _, terminated, truncated, info = env.step(action)
        world_s += time.perf_counter() - t1
        positions.append(env.state.position[[0, 2]].round(3).tolist())
        done = terminated or truncated
    obstacles = [[round(v, 3) for v in part.footprint_aabb()] for parts in world.obstacles for part in parts]
    world.clear_obstacles()
    return _record(config, scene, episode, info, agent, first_plan, obstacles, world_s, positions)


def _record(config: EvalConfig, scene: PreparedScene, episode, info: dict, agent, first_plan: list[int],
            obstacles: list, world_s: float, positions: list) -> dict[str, Any]:
    state = agent.state
    return {
        "scene_id": episode.scene_id,
        "episode_id": episode.episode_id,
        "task": config.task,
        "variant": config.variant,
        "success": float(info["success"]),
        "spl": float(info["spl"]),
        "soft_spl": float(info["soft_spl"]),
        "distance_to_goal": _finite(info["distance_to_goal"]),
        "start_distance": _finite(info["start_distance"]),
        "path_length": float(info["path_length"]),
        "steps": int(info["steps"]),
        "collisions": int(info["collisions"]),
        "called_stop": bool(info["called_stop"]),
        "goal_node": state.goal_node,
        "goal_score": round(state.goal_score, 4),
        "goal_placed": state.goal_placed,
        "goal_inliers": round(state.goal_inliers, 4),
        "local_goals": [[round(float(v), 3) for v in g] for g in state.local_goals],
        "goal_object": state.goal_object,
        "approaches": [[round(float(v), 3) for v in g] for g in state.approaches],
        "view_alignments": [[round(float(v), 3) for v in g] for g in state.view_alignments],
        "relocalizations": state.relocalizations,
        "replans": state.replans,
        "blocked_edges": [list(e) for e in state.blocked],
        "detours": [[round(float(v), 3) for v in d] for d in state.detours],
        "node_path": first_plan,
        "memory": scene.memory_key,
        "obstacles": obstacles,
        "goal_points": [[round(float(p[0]), 3), round(float(p[2]), 3)] for p in episode.success_points()],
        "time_s": {**{k: round(v, 4) for k, v in agent.timings.items()}, "world": round(world_s, 4)},
        "trajectory": positions,
        "estimated_trajectory": [[round(float(x), 3), round(float(z), 3)] for x, z in state.trajectory],
    }


def episode_seed(base: int, scene_seed: int, index: int) -> int:
    """The environment's seed of one episode (obstacles, sensor noise): fixed by run seed, scene and index."""
    return int(np.random.SeedSequence([base, scene_seed, index]).generate_state(1)[0])


def _finite(v: Any) -> float | None:
    v = float(v)
    return v if np.isfinite(v) else None
