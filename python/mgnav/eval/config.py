"""What one evaluation run is: the task, the scenes, the variant and the graph it uses. Every field that
changes results goes into `config.json` of the results folder, so folders of different runs never mix."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

from mgnav.agent import NEEDS_DEPTH, VARIANTS, AgentConfig
from mgnav.embodiment import DEFAULT, PRESETS, Embodiment
from mgnav.errors import ConfigError
from mgnav.sim.raster import DEFAULT_RENDERER, RENDERERS
from mgnav.sim.seeds import EVAL_SEED_START, parse_seeds  # noqa: F401  (re-exported for the CLI)

TASKS = ("imagenav", "instance-imagenav")
# agent settings that eval sets from its own options, not from --agent-set
OWN_FIELDS = {"variant": "--variant", "t_local": "--policy-every", "last_leg": "--goal-placement",
              "goal_object": "--goal-placement", "goal_view": "--goal-placement", "map_goal_placement": "--goal-placement"}
MAX_EPISODES = 1_000_000  # one run; a larger count is a typo (a million episodes take weeks on a cluster)
BACKENDS = ("local", "ray")
SIMULATORS = ("builtin", "habitat")  # habitat: habitat-sim behind the same episode interface (mgnav.habitat.evaluation)
LOCALIZATION = ("visual", "start-pose")
TOUR_ROBOTS = ("evaluated", "builtin")  # who records each scene's tour: the robot under evaluation, or the built-in one
GOAL_PLACEMENT = ("auto", "depth", "local", "object", "view", "none")  # "auto" and the agent's LAST_LEGS
# What "auto" means per task. InstanceImageNav goal images are close views of one object (0.4-1.3 m from it):
# their floor scans are short and show mostly the object, so placing them on the map misleads more often than
# the image-goal policy fails, while the object itself is easy to recognise again in the agent's own views
# ("object"). ImageNav goal views see the room: they are placed on the map and aligned against the agent's own
# views on the last hops ("view"; 200-episode comparisons in docs/results.md).
AUTO_GOAL_PLACEMENT = {"imagenav": "view", "instance-imagenav": "object"}


def auto_goal_check(task: str, goal_placement: str) -> str:
    """What `--goal-check auto` means: the shipped check where ImageNav places its goal (it was trained on
    ImageNav's views of rooms and checks the arrivals of a placed goal) and for InstanceImageNav's goal-object
    watch (which hands it the stop in the episodes whose goal image shows no object the segmenter finds); none
    for the paper's image-goal last leg and InstanceImageNav's other placements."""
    if task == "imagenav":
        return "shipped" if goal_placement != "none" else "none"
    return "shipped" if goal_placement == "object" else "none"


def check_goal_check(spec: str) -> None:
    """A ConfigError unless `spec` names a goal-view check `--goal-check` takes (`mgnav eval`, `mgnav serve`)."""
    if spec not in ("auto", "none", "shipped") and not Path(spec).exists():
        raise ConfigError(f"--goal-check {spec!r} is neither auto, none, shipped nor an existing run folder or "
                          f"weights file")


@dataclass(frozen=True)
class EvalConfig:
    task: str = "instance-imagenav"
    episodes: int = 20
    scene_seeds: tuple[int, ...] = (1000, 1001)
    obstacles: int = 0
    variant: str = "full"
    spacing: float = 1.0
    radius: float = 0.5
    encoder: str = "compact"
    segmenter: str = "default"
    policy: str = "shipped"
    depth_model: str = "shipped"  # the goal-depth network: "shipped" or a `mgnav train depth` run folder / weights file
    goal_check: str = "auto"  # the learned goal-view check: "none", "shipped", a `mgnav train goal-check` run folder /
    # file, or "auto": the shipped one for ImageNav when the goal is placed, none otherwise (config.json stores the
    # resolved value)
    denoise_steps: int | None = None  # the policy's DDIM steps; None: all its training steps of DDPM, as trained
    policy_every: int = 1  # T_l: steps between policy calls (the last trajectory is tracked in between)
    policy_samples: tuple[int, int] = (8, 16)  # K in point-goal and image-goal mode (NavPolicy's defaults)
    resolution: int = DEFAULT.depth_width
    max_steps: int | None = None  # None: the embodiment's step limit (config.json stores the resolved value)
    localization: str = "visual"  # "visual": retrieval + scan matching; "start-pose": the start pose on the map is given
    goal_placement: str = "auto"  # "depth": the goal image placed on the tour's scan map by its predicted depth,
    # and on the agent's own recent scans at a policy stop; "local": only the latter; "object": the goal
    # image's object recognised in the agent's views on the last leg (mgnav.goal_object); "view": "depth" and the
    # goal view aligned against the agent's views on the last leg (mgnav.view_align); "none": none of these;
    # "auto": the task's choice in AUTO_GOAL_PLACEMENT (config.json stores the resolved value)
    seed: int = 0
    episodes_file: str | None = None
    extra: dict = field(default_factory=dict)
    embodiment: str | dict = "mgnav"  # the robot: a preset name, a JSON file (stored as its fields) or the fields
    renderer: str = DEFAULT_RENDERER  # the world's renderer: "rust" (the rasterizer) or "pybullet" (TinyRenderer)
    simulator: str = "builtin"  # the next four are habitat's (`--simulator habitat`, docs/habitat.md)
    scene_dataset: str | None = None  # habitat-sim scene_dataset_config.json
    scene_map: dict = field(default_factory=dict)  # habitat scene name -> scene seed (HM3D / MP3D episode files)
    tour_points: int = 12  # navmesh waypoints of a habitat tour
    world: str | dict = "default"  # the world profile (mgnav.sim.profile): a preset, a JSON file (stored as its fields)
    # who records the tour the memory is built from: "evaluated" (the robot's own camera, as a robot touring a home
    # would) or "builtin" (the built-in robot's tour, what runs before this option did); one for the built-in robot
    tour_robot: str = "evaluated"
    # the agent's other settings by their flat names (mgnav.agent.FLAT_NAMES), e.g. {"object_min_similarity": 0.7};
    # the variant, the policy's call period and the last leg have their own fields above
    agent: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        robot = (Embodiment.from_dict(self.embodiment) if isinstance(self.embodiment, dict)
                 else Embodiment.resolve(self.embodiment))
        if not isinstance(self.embodiment, dict) and self.embodiment not in PRESETS:
            object.__setattr__(self, "embodiment", robot.to_dict())  # a file's numbers, so edits make a new run
        if self.max_steps is None:
            object.__setattr__(self, "max_steps", robot.max_steps)
        from mgnav.errors import InvalidInputError
        from mgnav.sim.profile import PRESETS as WORLDS
        from mgnav.sim.profile import WorldProfile

        try:
            world = WorldProfile.resolve(self.world)
        except InvalidInputError as e:
            raise InvalidInputError(f"--world: {e}") from None
        if not isinstance(self.world, str) or self.world not in WORLDS:
            object.__setattr__(self, "world", world.to_dict())  # a file's numbers, so edits make a new run
        if robot != DEFAULT and self.resolution != DEFAULT.depth_width:
            raise ConfigError("--resolution is the built-in robot's camera side; another embodiment brings its own camera")
        if self.tour_robot not in TOUR_ROBOTS:
            raise ConfigError(f"unknown tour robot {self.tour_robot!r}; expected one of {', '.join(TOUR_ROBOTS)}")
        if robot == DEFAULT:
            object.__setattr__(self, "tour_robot", "builtin")  # the same tour either way: one folder, not two
        if self.renderer not in RENDERERS:
            raise ConfigError(f"unknown renderer {self.renderer!r}; expected {' or '.join(RENDERERS)}")
        if self.task not in TASKS:
            raise ConfigError(f"unknown task {self.task!r}; expected one of {', '.join(TASKS)}")
        if self.variant not in VARIANTS:
            raise ConfigError(f"unknown variant {self.variant!r}; expected one of {', '.join(VARIANTS)}")
        if not 1 <= self.episodes <= MAX_EPISODES:  # checked before the episode list is made
            raise ConfigError(f"--episodes must be within [1, {MAX_EPISODES}], got {self.episodes}")
        if self.localization not in LOCALIZATION:
            raise ConfigError(f"unknown localization {self.localization!r}; expected one of {', '.join(LOCALIZATION)}")
        if self.goal_placement not in GOAL_PLACEMENT:
            raise ConfigError(f"unknown goal placement {self.goal_placement!r}; expected one of {', '.join(GOAL_PLACEMENT)}")
        if self.goal_placement == "auto":
            # The foundation policy drives the whole episode itself: no placement applies to it.
            resolved = "none" if self.variant == "policy-only" else AUTO_GOAL_PLACEMENT[self.task]
            object.__setattr__(self, "goal_placement", resolved)
        if self.goal_check == "auto":
            object.__setattr__(self, "goal_check", auto_goal_check(self.task, self.goal_placement))
        if self.variant == "policy-only" and self.goal_placement != "none":
            raise ConfigError(f"--goal-placement {self.goal_placement} has no effect on the policy-only variant, "
                              "which never places the goal; leave it at auto (or none)")
        if self.simulator not in SIMULATORS:
            raise ConfigError(f"unknown simulator {self.simulator!r}; expected one of {', '.join(SIMULATORS)}")
        if self.simulator == "builtin" and (self.scene_dataset or self.scene_map or self.tour_points != 12):
            raise ConfigError("--scene-dataset, --scene-map and --tour-points are for --simulator habitat")
        if not 1 <= self.tour_points <= 1000:
            raise ConfigError(f"--tour-points must be within [1, 1000], got {self.tour_points}")
        if self.denoise_steps is not None and self.denoise_steps < 1:
            raise ConfigError(f"--denoise-steps must be 1 or more, got {self.denoise_steps}")
        if not 1 <= self.policy_every <= 100:
            raise ConfigError(f"--policy-every must be within [1, 100] steps, got {self.policy_every}")
        k = self.policy_samples
        if not (isinstance(k, tuple) and len(k) == 2 and all(isinstance(n, int) and 1 <= n <= 256 for n in k)):
            raise ConfigError(f"--policy-samples must be two counts (point-goal, image-goal) within [1, 256] "
                              f"trajectories, got {k!r}")
        own = sorted(set(self.agent) & set(OWN_FIELDS))
        if own:
            raise ConfigError(f"agent setting(s) {', '.join(own)} have their own options: "
                              f"{', '.join(OWN_FIELDS[k] for k in own)}")
        self.agent_config()  # refuses an unknown name or a bad value now, not in the first episode
        if not 1 <= self.max_steps <= 10_000:
            raise ConfigError(f"--max-steps must be within [1, 10000], got {self.max_steps}")
        if self.obstacles < 0:
            raise ConfigError(f"--obstacles must be 0 or more, got {self.obstacles}")
        if not (0.2 <= self.spacing <= 10.0):
            raise ConfigError(f"--spacing must be within [0.2, 10] m, got {self.spacing}")
        if not (0.05 <= self.radius <= self.spacing * 2):
            raise ConfigError(f"--radius must be within [0.05, 2 * spacing] m, got {self.radius}")
        if self.episodes_file is None:
            bad = [s for s in self.scene_seeds if s < EVAL_SEED_START]
            if bad:
                raise ConfigError(
                    f"scene seeds {bad} are training scenes; evaluation scenes start at {EVAL_SEED_START}"
                )

    @property
    def robot(self) -> Embodiment:
        """The embodiment the agent runs as."""
        if isinstance(self.embodiment, dict):
            return Embodiment.from_dict(self.embodiment)
        return Embodiment.resolve(self.embodiment)

    @property
    def tour_embodiment(self) -> Embodiment:
        """The robot whose camera records each scene's tour."""
        return self.robot if self.tour_robot == "evaluated" else DEFAULT

    @property
    def world_profile(self):
        """The world profile the episodes run in (mgnav.sim.profile.WorldProfile)."""
        from mgnav.sim.profile import WorldProfile

        return WorldProfile.resolve(self.world)

    @property
    def uses_depth(self) -> bool:
        """Whether the agent gets the goal-depth model (never for the foundation-policy row)."""
        return self.goal_placement in NEEDS_DEPTH

    def agent_config(self) -> AgentConfig:
        """The agent's settings for this run: the variant, the policy's call period, the last leg named by
        --goal-placement and the `agent` settings; the rest are the agent's defaults."""
        return AgentConfig.from_flat(variant=self.variant, t_local=self.policy_every, last_leg=self.goal_placement,
                                     **self.agent)

    @classmethod
    def from_json(cls, data: dict) -> EvalConfig:
        """The configuration stored in a results folder's config.json (extra keys such as weight digests are
        the folder's, not the configuration's)."""
        known = {k: v for k, v in data.items() if k in cls.__dataclass_fields__}
        known.setdefault("renderer", "pybullet")  # folders written before the rasterizer rendered with TinyRenderer
        known.setdefault("tour_robot", "builtin")  # and before --tour-robot, with the built-in robot's tour
        known.setdefault("goal_check", "none")  # and before --goal-check, without the goal-view check
        k = known.get("policy_samples", 16)  # and before --policy-samples, with 16 in both modes
        known["policy_samples"] = (k, k) if isinstance(k, int) else tuple(k)
        return cls(**{**known, "scene_seeds": tuple(known.get("scene_seeds", ()))})

    def to_json(self) -> dict:
        d = asdict(self)
        d["scene_seeds"] = list(self.scene_seeds)
        if d["embodiment"] == DEFAULT.name:
            del d["embodiment"]  # folders written before embodiments existed hold the built-in robot's runs
        if d["simulator"] == "builtin":  # likewise folders written before simulators could be chosen
            for key in ("simulator", "scene_dataset", "scene_map", "tour_points"):
                del d[key]
        if d["world"] == "default":
            del d["world"]  # nor did folders written before world profiles
        if d["depth_model"] == "shipped":
            del d["depth_model"]  # nor folders written before --depth-model
        if d["goal_check"] == "none":
            del d["goal_check"]  # nor before --goal-check
        if d["denoise_steps"] is None:
            del d["denoise_steps"]  # nor folders written before --denoise-steps
        if d["policy_every"] == 1:
            del d["policy_every"]  # nor before --policy-every
        d["policy_samples"] = list(self.policy_samples)
        if d["policy_samples"] == [16, 16]:
            del d["policy_samples"]  # nor before --policy-samples
        if not d["agent"]:
            del d["agent"]  # nor folders written before --agent-set
        if d["tour_robot"] == "builtin":
            del d["tour_robot"]  # nor folders written before --tour-robot
        return d
