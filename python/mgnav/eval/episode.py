"""One evaluation worker: prepares a scene once (tour, scene memory, episodes; all cached on disk, keyed by
everything that changes them) and runs single episodes of the agent in the built-in world."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from mgnav.eval.config import EvalConfig


def scene_id(seed: int) -> str:
    """The simulator's id of a generated scene (`Scene.name`), known without generating it."""
    return f"mgnav_{seed:05d}"


def episode_id(index: int) -> str:
    return str(index)


def tour_dir(cache: Path, seed: int) -> Path:
    from mgnav.sim.tour import TOUR_VERSION

    return cache / "tours" / f"{scene_id(seed)}-v{TOUR_VERSION}"


class EpisodeWorker:
    """Holds the models once and the current scene's world and memory between episodes."""

    def __init__(self, config: EvalConfig, cache: Path) -> None:
        from mgnav.perception import ObjectEmbedder, load_encoder

        self.config = config
        self.cache = Path(cache)
        self.encoder = load_encoder(config.encoder)
        self.object_embedder = ObjectEmbedder(self.encoder)
        self.agent_config = config.agent_config()
        self._policy = None
        self.depth_model = None
        if config.uses_depth:
            from mgnav.perception.depth import load_depth

            self.depth_model = load_depth()
        self._scene: dict[str, Any] | None = None

    # ---- models --------------------------------------------------------------------------------------------
    @property
    def policy(self):
        if self._policy is None:
            from mgnav.policy import load_policy
            from mgnav.policy.geometry import load_geometry

            adapter = self.config.variant != "no-adapter"
            path = None if self.config.policy == "shipped" else self.config.policy
            self._policy = load_policy(path, adapter=adapter, geometry=load_geometry() if adapter else None)
        return self._policy

    # ---- scenes --------------------------------------------------------------------------------------------
    def _segmenter_spec(self) -> str:
        # Every variant perceives objects (keyframe-only retrieval ignores them, the last leg may not).
        return self.config.segmenter if self.config.segmenter != "default" else "gt"

    def memory_dir(self, seed: int) -> Path:
        c = self.config
        key = f"{self.encoder.name}-{self._segmenter_spec()}-d{c.spacing:g}-r{c.radius:g}".replace("/", "_")
        return self.cache / "memory" / scene_id(seed) / key

    def prepare(self, seed: int) -> None:
        """Tour, memory and episodes of scene `seed`, built once and cached (safe to call from many workers)."""
        self._load_scene(seed)

    def _load_scene(self, seed: int) -> dict[str, Any]:
        if self._scene is not None and self._scene["seed"] == seed:
            return self._scene
        from mgnav.memory import SceneMemory, build_memory
        from mgnav.perception import make_segmenter
        from mgnav.sim import Tour, World, generate_scene, record_tour
        from mgnav.smg import SmgConfig

        if self._scene is not None:
            self._scene["world"].close()
        c = self.config
        world = World(generate_scene(seed), resolution=c.resolution)
        segmenter = make_segmenter(self._segmenter_spec(), categories=world.instance_categories, seed=seed)
        memory = None
        if c.variant != "policy-only":
            mdir = self.memory_dir(seed)
            if (mdir / "graph.smg").exists():
                memory = SceneMemory.load(mdir)
            else:
                tdir = tour_dir(self.cache, seed)
                tour = Tour.load(tdir) if (tdir / "meta.json").exists() else record_tour(world, tdir, progress=False)
                memory = build_memory(tour, self.encoder, segmenter, SmgConfig(spacing=c.spacing, radius=c.radius),
                                      cache_dir=self.cache / "embeddings",
                                      metadata={"scene_id": world.scene.scene_id})
                memory.save(mdir)
        from mgnav.scan_match import ScanLocalizer

        localizer = ScanLocalizer.for_memory(memory)  # once per scene, not per episode
        self._scene = {"seed": seed, "world": world, "memory": memory, "segmenter": segmenter,
                       "localizer": localizer, "episodes": self._episodes(world, seed)}
        return self._scene

    def _episodes(self, world, seed: int) -> list:
        """The scene's episodes: generated from fixed seeds (cached as Habitat JSON), or from --episodes-file."""
        from mgnav.sim import generate_episodes, load_episodes, save_episodes

        c = self.config
        if c.episodes_file:
            from mgnav.habitat.datasets import load_episode_file  # the project's layout or habitat-lab's
            return [e for e in load_episode_file(c.episodes_file) if e.scene_id == world.scene.scene_id]
        from mgnav.eval.runner import plan_tasks

        count = sum(1 for t in plan_tasks(c) if t.scene_seed == seed)
        path = self.cache / "episodes" / f"{c.task}-{scene_id(seed)}-seed{c.seed}-n{count}.json"
        if path.exists():
            return load_episodes(path)
        episodes = generate_episodes(c.task, [world], count, seed=c.seed, progress=False)
        save_episodes(path, episodes)
        return episodes

    # ---- one episode ---------------------------------------------------------------------------------------
    def run(self, seed: int, index: int, recorder=None) -> dict[str, Any]:
        """One episode; `recorder(observation, agent, env)` is called after each step when given (videos)."""
        from mgnav.agent import MGNavAgent
        from mgnav.sim import NavEnv

        scene = self._load_scene(seed)
        episode = scene["episodes"][index]
        c = self.config
        env = NavEnv(task=c.task, scene_seeds=(seed,), resolution=c.resolution, max_steps=c.max_steps,
                     obstacles=c.obstacles)
        agent = MGNavAgent(scene["memory"], self.encoder, self.policy, segmenter=scene["segmenter"],
                           object_embedder=self.object_embedder, localizer=scene["localizer"],
                           config=self.agent_config, depth_model=self.depth_model)
        goal_key = env.goal_key
        t0 = time.perf_counter()
        obs, info = env.reset(seed=_episode_seed(c.seed, seed, index),
                              options={"episode": episode, "world": scene["world"]})
        world_s = time.perf_counter() - t0
        start_pose = None
        if c.localization == "start-pose":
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
        obstacles = [[round(v, 3) for v in part.footprint_aabb()] for parts in scene["world"].obstacles for part in parts]
        scene["world"].clear_obstacles()
        record = {
            "scene_id": episode.scene_id,
            "episode_id": episode.episode_id,
            "task": c.task,
            "variant": c.variant,
            "success": float(info["success"]),
            "spl": float(info["spl"]),
            "soft_spl": float(info["soft_spl"]),
            "distance_to_goal": _finite(info["distance_to_goal"]),
            "start_distance": _finite(info["start_distance"]),
            "path_length": float(info["path_length"]),
            "steps": int(info["steps"]),
            "collisions": int(info["collisions"]),
            "called_stop": bool(info["called_stop"]),
            "goal_node": agent.state.goal_node,
            "goal_score": round(agent.state.goal_score, 4),
            "goal_placed": agent.state.goal_placed,
            "goal_inliers": round(agent.state.goal_inliers, 4),
            "local_goals": [[round(float(v), 3) for v in g] for g in agent.state.local_goals],
            "goal_object": agent.state.goal_object,
            "approaches": [[round(float(v), 3) for v in g] for g in agent.state.approaches],
            "view_alignments": [[round(float(v), 3) for v in g] for g in agent.state.view_alignments],
            "relocalizations": agent.state.relocalizations,
            "replans": agent.state.replans,
            "blocked_edges": [list(e) for e in agent.state.blocked],
            "detours": [[round(float(v), 3) for v in d] for d in agent.state.detours],
            "node_path": first_plan,
            "memory": str(self.memory_dir(seed).relative_to(self.cache)) if scene["memory"] is not None else None,
            "obstacles": obstacles,
            "goal_points": [[round(float(p[0]), 3), round(float(p[2]), 3)] for p in episode.success_points()],
            "time_s": {**{k: round(v, 4) for k, v in agent.timings.items()}, "world": round(world_s, 4)},
            "trajectory": positions,
            "estimated_trajectory": [[round(float(x), 3), round(float(z), 3)] for x, z in agent.state.trajectory],
        }
        return record


def _episode_seed(base: int, scene_seed: int, index: int) -> int:
    return int(np.random.SeedSequence([base, scene_seed, index]).generate_state(1)[0])


def _finite(v: Any) -> float | None:
    v = float(v)
    return v if np.isfinite(v) else None

