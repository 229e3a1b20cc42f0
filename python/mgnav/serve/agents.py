"""Models and memories loaded once per server, and a fresh agent per session built on them.

What sessions share: the networks (inference only), the segmenter, the memory's keyframes and scan map and its
scan localizer (read-only). What each session owns: its `MGNavAgent`, a copy of the graph (the agent blocks
and unblocks edges on it during an episode) and its own `NavPolicy` wrapper (memory queue and sampler noise are
per episode), so one robot's episode never leaks into another's."""

from __future__ import annotations

import copy
import dataclasses
import re
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mgnav.errors import ConfigError
from mgnav.serve.errors import FieldError

TASKS = ("imagenav", "instance-imagenav")
PLACEMENTS = ("auto", "depth", "local", "object", "view", "none")


@dataclass(frozen=True)
class ModelConfig:
    encoder: str = "compact"
    policy: str = "shipped"
    variant: str = "full"
    segmenter: str = "auto"  # auto: the ground-truth segmenter for memories of the built-in world (it reads the
    # instance buffer each step sends), none otherwise; or none | gt | gt-perfect | owlv2:DIR,sam:DIR
    goal_check: str = "auto"  # the learned goal-view check: auto (mgnav eval's choice per task and placement),
    # none, shipped, or a `mgnav train goal-check` run folder / weights file

    def __post_init__(self) -> None:
        from mgnav.agent import VARIANTS
        from mgnav.eval.config import check_goal_check

        if self.variant not in VARIANTS:
            raise ConfigError(f"--variant: unknown variant {self.variant!r}; expected one of {', '.join(VARIANTS)}")
        check_goal_check(self.goal_check)


@dataclass
class LoadedMemory:
    name: str
    path: Path
    memory: Any  # mgnav.memory.SceneMemory, shared read-only
    localizer: Any  # ScanLocalizer on its scan map, shared read-only
    segmenter: Any


def builtin_scene_seed(metadata: dict[str, str]) -> int | None:
    """The built-in world's scene seed a memory was built on (its `scene_id` mgnav_NNNNN), else None."""
    m = re.fullmatch(r"mgnav_(\d+)", metadata.get("scene_id", ""))
    return int(m.group(1)) if m else None


class AgentFactory:
    def __init__(self, config: ModelConfig = ModelConfig(), encoder=None, policy=None, depth_model=None,
                 goal_check=None) -> None:
        from mgnav.perception import ObjectEmbedder, load_encoder

        self.config = config
        self.encoder = encoder if encoder is not None else load_encoder(config.encoder)
        self.object_embedder = ObjectEmbedder(self.encoder)
        self._policy = policy
        self._depth = depth_model
        self._goal_check = goal_check
        self._shipped_depth: dict = {}
        self._memories: dict[Path, LoadedMemory] = {}
        self._lock = threading.Lock()

    # ---- shared models, loaded on first use ----------------------------------------------------------------
    @property
    def policy(self):
        with self._lock:
            if self._policy is None:
                from mgnav.policy import load_policy
                from mgnav.policy.geometry import load_geometry

                adapter = self.config.variant != "no-adapter"
                path = None if self.config.policy == "shipped" else self.config.policy
                self._policy = load_policy(path, adapter=adapter, geometry=load_geometry() if adapter else None)
            return self._policy

    def depth_model(self, embodiment=None):
        """The goal-depth network for robot `embodiment`'s camera height (the one given at construction, else
        the shipped one for that height, loaded once)."""
        from mgnav.perception.depth import load_depth, shipped_depth_path

        with self._lock:
            if self._depth is not None:
                return self._depth
            path = shipped_depth_path(None if embodiment is None else embodiment.sensor_height)
            if path not in self._shipped_depth:
                self._shipped_depth[path] = load_depth(path)
            return self._shipped_depth[path]

    def goal_check(self, task: str, placement: str):
        """The goal-view check of a session (None: none), loaded once."""
        from mgnav.eval.config import auto_goal_check

        which = self.config.goal_check
        if which == "auto":
            which = auto_goal_check(task, placement)
        if which == "none":
            return None
        with self._lock:
            if self._goal_check is None:
                from mgnav.perception.goal_check import load_goal_check

                self._goal_check = load_goal_check(None if which == "shipped" else which)
            return self._goal_check

    # ---- memories ------------------------------------------------------------------------------------------
    def load_memory(self, folder: str | Path, name: str | None = None) -> LoadedMemory:
        """Loads a memory folder once (a second call with the same path returns the same object)."""
        from mgnav.memory import SceneMemory
        from mgnav.scan_match import ScanLocalizer

        path = Path(folder).resolve()
        with self._lock:
            if path in self._memories:
                return self._memories[path]
        memory = SceneMemory.load(path)
        used = self.encoder.name
        built = memory.graph.metadata.get("encoder")
        if built and built != used:
            raise ConfigError(f"memory {path} was built with encoder {built!r}, the server runs {used!r}; "
                              f"start it with --encoder matching the memory or rebuild the memory")
        loaded = LoadedMemory(name or path.name, path, memory, ScanLocalizer.for_memory(memory),
                              self._segmenter_for(memory))
        with self._lock:
            return self._memories.setdefault(path, loaded)

    def _segmenter_for(self, memory):
        from mgnav.perception import make_segmenter

        spec = self.config.segmenter
        seed = builtin_scene_seed(memory.graph.metadata)
        built = memory.graph.metadata.get("segmenter", "")
        if spec == "auto":
            if seed is None or not built.startswith("gt-"):
                return None
            from mgnav.perception.segment import RealismProfile

            spec = "gt-perfect" if built.startswith(RealismProfile.perfect().key()) else "gt"
        if spec in ("gt", "gt-perfect"):
            if seed is None:
                raise ConfigError(f"segmenter {spec!r} reads the built-in world's instance buffer; this memory is "
                                  "not of a built-in scene (no scene_id mgnav_NNNNN); use --segmenter none")
            from mgnav.sim import generate_scene

            categories = generate_scene(seed).object_categories()
            return make_segmenter(spec, categories=categories, seed=seed)
        return make_segmenter(spec)

    # ---- one agent per session -----------------------------------------------------------------------------
    def agent_config(self, task: str, goal_placement: str):
        """(AgentConfig, resolved placement) of a session: the server's variant and the last leg named by
        `goal_placement` ("auto": the evaluation's choice for the task, `AUTO_GOAL_PLACEMENT`), the agent's
        defaults otherwise, as `EvalConfig.agent_config()` builds them for `mgnav eval`."""
        from mgnav.agent import AgentConfig, LastLegConfig, LoopConfig
        from mgnav.eval.config import AUTO_GOAL_PLACEMENT

        if task not in TASKS:
            raise FieldError("task", f"{task!r} is not one of {', '.join(TASKS)}")
        if goal_placement not in PLACEMENTS:
            raise FieldError("goal_placement", f"{goal_placement!r} is not one of {', '.join(PLACEMENTS)}")
        variant = self.config.variant
        if goal_placement == "auto":
            goal_placement = "none" if variant == "policy-only" else AUTO_GOAL_PLACEMENT[task]
        config = AgentConfig(loop=LoopConfig(variant=variant), last_leg=LastLegConfig(name=goal_placement))
        return config, goal_placement

    def new_agent(self, loaded: LoadedMemory, task: str = "imagenav", goal_placement: str = "auto", embodiment=None):
        """A fresh agent on `loaded`: its own graph copy and policy wrapper, the shared models; `embodiment` the
        robot whose (decoded, metric) frames it reads (`serve.camera.agent_embodiment`; default the built-in)."""
        from mgnav.agent import NEEDS_DEPTH, MGNavAgent
        from mgnav.smg import SparseMemoryGraph

        config, placement = self.agent_config(task, goal_placement)
        memory = loaded.memory
        if memory is not None:
            memory = dataclasses.replace(memory, graph=SparseMemoryGraph.from_bytes(memory.graph.to_bytes()))
        depth = self.depth_model(embodiment) if placement in NEEDS_DEPTH else None
        agent = MGNavAgent(memory, self.encoder, session_policy(self.policy), segmenter=loaded.segmenter,
                           object_embedder=self.object_embedder, localizer=loaded.localizer, config=config,
                           depth_model=depth, embodiment=embodiment, goal_check=self.goal_check(task, placement))
        return agent, placement


def session_policy(policy):
    """A per-session view of a loaded `NavPolicy`: the same network, its own episode state (memory queue, goal
    matches, sampler generator; `NavPolicy.reset` restarts all of them from the policy's seed)."""
    import torch

    from mgnav.policy.navpolicy import NavPolicy

    if not isinstance(policy, NavPolicy):
        return copy.deepcopy(policy)  # a policy of another kind: no sharing assumed
    own = copy.copy(policy)
    own._generator = torch.Generator(device=policy.device)  # the shared policy's would be advanced by both
    own._queue = None
    own.reset()
    return own
