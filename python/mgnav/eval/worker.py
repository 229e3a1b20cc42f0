"""An evaluation worker: one process (or Ray actor) that loads the models once and keeps the current prepared
scene between episodes. Both backends drive it through the module-level `init` / `prepare` / `run`, which they
can send to another process by name."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mgnav.embodiment import DEFAULT
from mgnav.eval.config import EvalConfig
from mgnav.eval.episode import run_episode
from mgnav.eval.tasks import EpisodeTask, episodes_per_scene
from mgnav.scene_setup import PreparedScene, SceneSetup, prepare_scene


class EpisodeWorker:
    """Holds the models once and the current scene's world and memory between episodes."""

    def __init__(self, config: EvalConfig, cache: Path) -> None:
        from mgnav.perception import ObjectEmbedder, load_encoder

        self.config = config
        self.cache = Path(cache)
        self.encoder = load_encoder(config.encoder)
        self.object_embedder = ObjectEmbedder(self.encoder)
        self._policy = None
        self.depth_model = None
        if config.uses_depth:
            from mgnav.perception.depth import load_depth

            self.depth_model = load_depth(None if config.depth_model == "shipped" else config.depth_model,
                                          camera_height=config.robot.sensor_height)
        self.goal_check = None
        if config.goal_check != "none":
            from mgnav.perception.goal_check import load_goal_check

            self.goal_check = load_goal_check(None if config.goal_check == "shipped" else config.goal_check)
        self._scene: PreparedScene | None = None

    @property
    def policy(self):
        # loaded at the first episode, not at start-up: preparing scenes does not need it
        if self._policy is None:
            from mgnav.policy import load_policy
            from mgnav.policy.geometry import load_geometry

            adapter = self.config.variant != "no-adapter"
            path = None if self.config.policy == "shipped" else self.config.policy
            self._policy = load_policy(path, adapter=adapter, geometry=load_geometry() if adapter else None,
                                       denoise_steps=self.config.denoise_steps, samples=self.config.policy_samples)
        return self._policy

    def setup(self, seed: int) -> SceneSetup:
        """What scene `seed` is prepared with under this configuration."""
        c = self.config
        return SceneSetup(
            task=c.task,
            episodes=episodes_per_scene(c, seed),
            episode_seed=c.seed,
            episodes_file=c.episodes_file,
            resolution=c.resolution,
            # every variant perceives objects (keyframe-only retrieval ignores them, the last leg may not)
            segmenter=c.segmenter if c.segmenter != "default" else c.world_profile.segmenter,
            spacing=c.spacing,
            radius=c.radius,
            memory=c.variant != "policy-only",
            renderer=c.renderer,
            tour_robot=self.tour_camera(),
        )

    def tour_camera(self):
        """The robot that records each scene's tour (`SceneSetup.tour_robot`): the tour robot with its frames as
        the agent hands them to its models (cropped to their field of view, at their input size), so the memory
        holds the views the agent compares with its own; None for the built-in robot."""
        robot = self.config.tour_embodiment
        if robot == DEFAULT or self.config.variant == "policy-only":  # the policy-only row has no memory
            return None
        from mgnav.agent.frames import FramePrep, model_input_hfov, model_input_size

        return FramePrep(robot, model_input_size(self.policy), model_input_hfov(self.policy)).view

    def scene(self, seed: int) -> PreparedScene:
        """Scene `seed` prepared (tour, memory and episodes from the cache, or built there); the previous
        scene's world is closed first."""
        if self._scene is not None and self._scene.scene.seed == seed:
            return self._scene
        if self._scene is not None:
            self._scene.close()
            self._scene = None
        if self.config.simulator == "habitat":  # habitat-sim behind the same scene and env interface
            from mgnav.habitat.evaluation import prepare_habitat_scene

            scene = prepare_habitat_scene(seed, self.setup(seed), self.config, encoder=self.encoder, cache=self.cache)
        else:
            scene = prepare_scene(seed, self.setup(seed), encoder=self.encoder, cache=self.cache)
        scene.localizer  # noqa: B018  (built once per scene, not per episode)
        self._scene = scene
        return scene

    def prepare(self, seed: int) -> None:
        """Tour, memory and episodes of scene `seed`, built once and cached (safe to call from many workers)."""
        self.scene(seed)

    def run(self, seed: int, index: int, recorder=None) -> dict[str, Any]:
        """One episode's record; `recorder(observation, agent, env)` is called after each step when given."""
        return run_episode(self.config, self.scene(seed), index, self, recorder=recorder)


# The process's worker, for backends that send `init` / `prepare` / `run` to other processes --------------------
_WORKER: dict[str, Any] = {}


def init(config_json: dict, cache: str, threads: int) -> None:
    """Makes this process's worker (once: in-process runs call it once per phase)."""
    if _WORKER.get("args") == (config_json, cache, threads):
        return
    import torch

    torch.set_num_threads(max(1, threads))
    _WORKER["worker"] = EpisodeWorker(EvalConfig.from_json(config_json), Path(cache))
    _WORKER["args"] = (config_json, cache, threads)


def prepare(seed: int) -> int:
    _WORKER["worker"].prepare(seed)
    return seed


def run(task: EpisodeTask) -> dict[str, Any]:
    return _WORKER["worker"].run(task.scene_seed, task.episode_index)
