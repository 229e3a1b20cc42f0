"""One evaluation episode: the agent of a configuration driven through one episode of a prepared scene in the
built-in world, and the record of what happened (the line `mgnav eval` appends to `episodes.jsonl`).

Episodes are generated for the built-in robot; another body (`--embodiment`) may not fit where one starts (a
taller body under a shelf, a wider one against a wall). Such a start is moved to the nearest point of that body's
navigable space within `START_SNAP_M`, same yaw (`start_moved_m` in the record); an episode whose start finds no
such point, or whose goal that body cannot reach, is recorded as failed with `skipped` saying why, and the run goes
on. Success, SPL and SoftSPL are measured on the evaluated body's own navigable space (its world's grid)."""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Protocol

import numpy as np

from mgnav.embodiment import DEFAULT
from mgnav.errors import EpisodeError, SceneError
from mgnav.eval.config import EvalConfig
from mgnav.scene_setup import PreparedScene


START_SNAP_M = 0.5  # metres a start may move onto the evaluated body's navigable space (a few body radii)


class Models(Protocol):
    """The loaded models an episode's agent uses (an `EpisodeWorker` holds them between episodes)."""

    encoder: Any
    object_embedder: Any
    policy: Any
    depth_model: Any
    goal_check: Any  # None: no learned goal-view check


def make_agent(config: EvalConfig, scene: PreparedScene, models: Models, embodiment=None):
    """The agent of one episode: the one place evaluation constructs it. `embodiment`: what its observations
    come from (default the configuration's robot)."""
    from mgnav.agent import MGNavAgent

    return MGNavAgent(scene.memory, models.encoder, models.policy, segmenter=scene.segmenter,
                      object_embedder=models.object_embedder, localizer=scene.localizer,
                      config=config.agent_config(), depth_model=models.depth_model,
                      embodiment=embodiment or config.robot, goal_check=getattr(models, "goal_check", None))


def run_episode(config: EvalConfig, scene: PreparedScene, index: int, models: Models, recorder=None) -> dict[str, Any]:
    """Episode `index` of `scene`; `recorder(observation, agent, env)` is called after each step when given
    (videos). The world's inserted obstacles are cleared afterwards, so the next episode starts clean."""
    from mgnav.sim import NavEnv

    episode = scene.episodes[index]
    seed = scene.scene.seed
    robot = config.robot
    world = scene.world_for(robot)
    t0 = time.perf_counter()
    moved = 0.0
    if hasattr(scene, "make_env"):  # another simulator's scene brings its env (both are sim.env_protocol.EpisodeEnv)
        env = scene.make_env(config)
    else:
        fitted = fit_start(world, episode)
        if isinstance(fitted, str):
            return skipped_record(config, scene, episode, fitted)
        episode, moved = fitted
        env = NavEnv(task=config.task, scene_seeds=(seed,), resolution=None if robot != DEFAULT else config.resolution,
                     max_steps=config.max_steps, obstacles=config.obstacles, embodiment=robot,
                     world_profile=config.world_profile)
    try:
        obs, info = env.reset(seed=episode_seed(config.seed, seed, index),
                              options={"episode": episode, "world": world})
    except (EpisodeError, SceneError) as exc:  # e.g. the goal is out of this body's reach
        world.clear_obstacles()
        return skipped_record(config, scene, episode, str(exc), moved)
    world_s = time.perf_counter() - t0
    agent = make_agent(config, scene, models, env.embodiment)
    goal_key = env.goal_key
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
    record = _record(config, scene, episode, info, agent, first_plan, obstacles, world_s, positions)
    if moved:
        record["start_moved_m"] = round(moved, 3)
    return record


def nearest_start(world, position, max_shift: float = START_SNAP_M) -> np.ndarray | None:
    """The navigable, collision-free point of `world`'s body nearest to `position` within `max_shift` metres
    (a grid cell centre at the start's floor height), None when there is none. Deterministic: ties go to the
    first cell in row-major order."""
    p = np.asarray(position, dtype=np.float64).reshape(3)
    grid = world.grid
    res = float(grid.resolution)
    centre = np.asarray(grid.to_cell(np.array([[p[0], p[2]]])), dtype=np.int64)[0]
    reach = int(math.ceil(max_shift / res)) + 1
    h, w = world.navigable.shape
    r0, r1 = max(0, centre[0] - reach), min(h, centre[0] + reach + 1)
    c0, c1 = max(0, centre[1] - reach), min(w, centre[1] + reach + 1)
    cells = np.argwhere(world.navigable[r0:r1, c0:c1]) + np.array([r0, c0])
    if not len(cells):
        return None
    xz = np.asarray(grid.to_world(cells.astype(np.int64)), dtype=np.float64)
    dist = np.hypot(xz[:, 0] - p[0], xz[:, 1] - p[2])
    for k in np.argsort(dist, kind="stable"):
        if dist[k] > max_shift:
            break
        q = np.array([xz[k, 0], p[1], xz[k, 1]])
        if world.is_navigable(q) and not world.collides(q):
            return q
    return None


def fit_start(world, episode, max_shift: float = START_SNAP_M):
    """(episode, metres its start moved) for `world`'s body: the episode itself when its start is navigable
    there, else a copy starting at `nearest_start`; a reason (str) when no point is near enough."""
    if world.is_navigable(episode.start_position):
        return episode, 0.0
    q = nearest_start(world, episode.start_position, max_shift)
    if q is None:
        return (f"start {[round(float(v), 3) for v in episode.start_position]} is off the navigable space of "
                f"embodiment {world.embodiment.name!r} and no navigable point lies within {max_shift} m")
    moved = float(np.hypot(q[0] - episode.start_position[0], q[2] - episode.start_position[2]))
    return dataclasses.replace(episode, start_position=[float(v) for v in q]), moved


def skipped_record(config: EvalConfig, scene: PreparedScene, episode, reason: str, moved: float = 0.0) -> dict[str, Any]:
    """The record of an episode the evaluated body cannot run: a failure (success, SPL and SoftSPL 0), its
    reason in `skipped`, the same keys as a run episode's so tables and comparisons read it. It never moved:
    its distances are the episode's own start distance (the built-in robot's; this body has none)."""
    from mgnav.agent import AgentState

    d0 = float(episode.geodesic_distance)
    record = {
        "scene_id": episode.scene_id, "episode_id": episode.episode_id, "task": config.task,
        "variant": config.variant, "success": 0.0, "spl": 0.0, "soft_spl": 0.0, "distance_to_goal": d0,
        "start_distance": d0, "path_length": 0.0, "steps": 0, "collisions": 0, "called_stop": False,
        **_belief(scene, episode, AgentState()), "node_path": [], "memory": scene.memory_key, "obstacles": [],
        "goal_points": _goal_points(episode), "time_s": {},
        "trajectory": [[round(float(episode.start_position[0]), 3), round(float(episode.start_position[2]), 3)]],
        "skipped": reason,
    }
    if moved:
        record["start_moved_m"] = round(moved, 3)
    return record


def _record(config: EvalConfig, scene: PreparedScene, episode, info: dict, agent, first_plan: list[int],
            obstacles: list, world_s: float, positions: list) -> dict[str, Any]:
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
        **_belief(scene, episode, agent.state),
        "node_path": first_plan,
        "memory": scene.memory_key,
        "obstacles": obstacles,
        "goal_points": _goal_points(episode),
        "time_s": {**{k: round(v, 4) for k, v in agent.timings.items()}, "world": round(world_s, 4)},
        "trajectory": positions,
    }


def _belief(scene: PreparedScene, episode, state) -> dict[str, Any]:
    """What the agent believed and did (its `AgentState`) as a record holds it; an empty state for an episode
    that never ran."""
    def rows(values) -> list[list[float]]:
        return [[round(float(v), 3) for v in row] for row in values]

    return {
        "stopped_by": state.stopped_by,
        "goal_node": state.goal_node,
        "goal_node_error": _goal_node_error(scene, episode, state.goal_node),
        "goal_score": round(state.goal_score, 4),
        "goal_placed": state.goal_placed,
        "goal_inliers": round(state.goal_inliers, 4),
        "local_goals": rows(state.local_goals),
        "goal_object": state.goal_object,
        "approaches": rows(state.approaches),
        "view_alignments": rows(state.view_alignments),
        "arrival_checks": rows(state.arrival_checks),
        "rejected": rows(state.rejected),
        "relocalizations": state.relocalizations,
        "replans": state.replans,
        "blocked_edges": [list(e) for e in state.blocked],
        "detours": rows(state.detours),
        "estimated_trajectory": rows(state.trajectory),
    }


def _goal_points(episode) -> list[list[float]]:
    return [[round(float(p[0]), 3), round(float(p[2]), 3)] for p in episode.success_points()]


def _goal_node_error(scene: PreparedScene, episode, node: int | None) -> float | None:
    """Metres (on the floor) from the node the goal image was localized on to the nearest goal point: how well
    retrieval placed the goal, apart from everything after it. None when it was placed on no node."""
    if node is None or scene.memory is None:
        return None
    at = np.asarray(scene.memory.graph.positions)[node, [0, 2]]
    goals = np.asarray(episode.success_points(), dtype=np.float64)[:, [0, 2]]
    return round(float(np.min(np.linalg.norm(goals - at, axis=1))), 3)


def episode_seed(base: int, scene_seed: int, index: int) -> int:
    """The environment's seed of one episode (obstacles, sensor noise): fixed by run seed, scene and index."""
    return int(np.random.SeedSequence([base, scene_seed, index]).generate_state(1)[0])


def _finite(v: Any) -> float | None:
    v = float(v)
    return v if np.isfinite(v) else None
