"""The agent's settings, one small dataclass per part, nested in `AgentConfig`. Defaults are the benchmark's.

`AgentConfig.from_flat(**settings)` builds it from the flat names the agent had before it was split (the eval
CLI's and the docs' names, e.g. `goal_object=True, object_min_similarity=0.3`); `FLAT_NAMES` maps each to where
it lives now."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from mgnav.errors import ConfigError

VARIANTS = ("full", "no-adapter", "keyframe-only", "object-only", "policy-only")
RETRIEVAL_MODE = {"full": "hybrid", "no-adapter": "hybrid", "keyframe-only": "keyframe", "object-only": "object"}


@dataclass(frozen=True)
class LoopConfig:
    """The dual-scale loop: when it re-localizes, re-plans and calls the policy."""

    variant: str = "full"
    t_global: int = 10  # T_g: local steps between global re-localizations
    t_local: int = 1  # T_l: steps between policy calls (the chosen trajectory is reused in between)
    confidence_threshold: float = 0.35  # retrieval score below which the loop re-localizes early
    hysteresis: float = 0.03  # score margin a new node needs to replace the current one (no flicker)
    node_radius: float = 2.0  # metres: with a scan-matched map pose, the node is chosen among the retrieval
    # candidates this close to it (the nearest node when none is; 0: retrieval alone). Retrieval alone puts the
    # node over 2 m from the robot at a quarter of global updates, and a plan from there leads through walls
    goal_min_score: float = 0.2  # below this the goal is not placed on the graph (policy-only fallback)
    image_goal_hops: int = 0  # switch to image-goal mode this many hops before the goal node
    recent_views: int = 30  # the agent's last views kept (depth, odometry): their scans are the local map that
    # detours plan on and that a policy stop's goal is matched against
    decision_turn: float = 0.0  # degrees the agent decides each turn in (0: the built-in robot's turn angle, at
    # which the policy's waypoint tracking and every step window here were tuned). A robot with finer turns
    # takes as many of its own as fit in it, and nothing is decided again until they are done
    # (`MGNavAgent.turn_repeat`); its own turn angle turns this off

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ConfigError(f"unknown variant {self.variant!r}; expected one of {', '.join(VARIANTS)}")
        if not 0.0 <= float(self.node_radius) < 1e6:
            raise ConfigError(f"node_radius {self.node_radius!r}: expected metres >= 0 (0: retrieval alone)")
        if not 0.0 <= float(self.decision_turn) < 360.0:
            raise ConfigError(f"decision_turn {self.decision_turn!r}: expected degrees in [0, 360) (0: the built-in "
                              f"robot's turn angle)")


@dataclass(frozen=True)
class PoseConfig:
    """The map pose of the odometry origin: a panorama match at the start, then tracking."""

    initial_spin: int = 12  # views taken turning in place at the start, for global localization (0: none), at
    # the built-in robot's turn angle (12 x 30 degrees: a full turn); a robot turning by other angles takes the
    # views that sweep the same angle (`PoseTracker.spin_views`)
    panorama_min_inliers: float = 0.5  # panorama match quality below which the keyframe guess is used instead
    first_fix_min_inliers: float = 0.5  # quality a tracked view needs to replace a keyframe guess (when the
    # panorama gave no pose); below it a tracked view is ignored
    track_min_inliers: float = 0.75  # scan-match quality a drift correction of a measured pose needs
    max_correction: float = 0.3  # metres; a tracked pose further than this from the belief is rejected
    pose_blend: float = 0.5  # weight of a new confident pose estimate against the current belief
    track_every: int = 0  # steps between drift corrections by scan matching between global updates (0: only at
    # global updates; 1 for odometry that drifts, as a noisy base's)
    drift_m: float = 0.0  # the odometry's drift per step (metres, one standard deviation; 0: exact odometry, as
    # the built-in robot's and habitat's GPS): the correction a match may make widens by 3 x this x sqrt(steps
    # since the last accepted correction), so a belief that drifted while no view could be matched (a blank
    # wall) is still pulled back rather than lost for good
    drift_deg: float = 0.0  # the same for the heading, degrees per step (the heading gate starts at 10 degrees)
    respin_after: int = 0  # with `track_every`: this many steps without an accepted correction and the agent
    # takes itself for lost and spins for a new panorama match (0: never)
    detect_drift: bool = True  # a confident scan match that moves the belief by more than exact odometry can
    # explain switches the four settings above, where they are off, to `DRIFTING` for the rest of the episode

    def __post_init__(self) -> None:
        if int(self.track_every) < 0 or int(self.respin_after) < 0:
            raise ConfigError(f"track_every {self.track_every!r} / respin_after {self.respin_after!r}: expected 0 (off) or a positive step count")
        for name in ("drift_m", "drift_deg"):
            if not float(getattr(self, name)) >= 0.0:
                raise ConfigError(f"{name} must be a non-negative drift per step, got {getattr(self, name)!r}")


# Drift tracking for a base as noisy as LoCoBot's (habitat-lab's default noise model: about 0.08 m and 4.6
# degrees, one std, per forward step); what `PoseConfig.detect_drift` switches on.
DRIFTING = {"track_every": 1, "drift_m": 0.08, "drift_deg": 4.5, "respin_after": 30}


@dataclass(frozen=True)
class ProgressConfig:
    """Arrival at nodes, stalls, detours and blocked edges."""

    arrive_radius: float = 0.45  # metres to a node centre that count as arrival
    stall_steps: int = 24  # steps without 0.25 m of progress toward the next node => edge blocked
    detour: bool = True  # before blocking an edge, plan a way around what blocks it on a local grid of the
    # tour's scan map and the agent's own last scans (mgnav.detour)
    detour_steps: int = 12  # steps without progress that start a detour (blocking then takes stall_steps more)
    detour_every: int = 4  # steps between re-plans of a detour (new views show more of the obstacle)

    def __post_init__(self) -> None:
        for name in ("stall_steps", "detour_steps", "detour_every"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be a positive integer, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class LocalMatchConfig:
    """`local` (and `depth`, `view`): a policy stop checked against a scan map of the agent's own last views."""

    radius: float = 1.5  # metres around the agent searched for the goal camera at a policy stop
    max_turn: float = 60.0  # degrees: the policy stops facing the goal view, a match must agree
    min_range: float = 0.6  # nearer views are not matched (a small local map is far less ambiguous than the
    # tour's, so this is below the scan matcher's default for the whole map)
    min_inliers: float = 0.7  # match quality that turns a policy stop into a hop to the matched pose
    tries: int = 3  # policy stops per episode checked this way (later ones stand as they are)


@dataclass(frozen=True)
class MapPlacementConfig:
    """`depth` (and `view`): the goal image placed on the tour's scan map at reset."""

    candidates: int = 3  # retrieved goal nodes around which the goal image is placed
    search_radius: float = 2.0  # metres around each candidate node searched for the goal camera
    min_inliers: float = 0.6  # placement quality below which the image-goal policy takes the last leg
    checked_min_inliers: float = 0.4  # the same when the goal-view check looks at arrivals (it rejects the wrong
    # placements a lower bar lets in: +3.0 +- 1.7 SR on the README's 200 ImageNav episodes against 0.6)


@dataclass(frozen=True)
class ObjectWatchConfig:
    """`object`: the goal image's object recognised in the agent's own views (InstanceImageNav)."""

    min_similarity: float = 0.8  # embedding cosine a sighting needs to stop the agent
    stop_distance: float = 1.4  # metres (sensor depth) at which a sighted goal object stops the agent:
    # InstanceImageNav's view points lie 0.4-1.3 m from the object, and success is 1 m from any of them
    approach_similarity: float = 0.9  # cosine a farther sighting needs to send the agent toward it
    approach_range: float = 5.0  # metres; farther sightings are ignored (depth and masks are poor there)
    standoff: float = 1.0  # metres short of the sighted object the approach hop ends
    patience: int = 0  # steps of watching after which, nothing recognised, the agent walks up to the best sighting
    # so far and stops there (0: never). A narrow camera's views of the goal object match its goal image less
    # well (HM3D's 42 degrees), and wandering on to the step limit fails for certain
    patience_similarity: float = 0.5  # cosine the best sighting needs for that


@dataclass(frozen=True)
class ViewWatchConfig:
    """`view`: the goal image, lifted by its predicted depth, aligned against the agent's RGB-D (ImageNav)."""

    min_score: float = 0.6  # consistent-pixel fraction an alignment needs (mgnav.view_align)
    every: int = 3  # steps between alignments while watching (each costs ~0.05 s)
    confirm_radius: float = 0.5  # metres: a hop needs two confident alignments, at different steps, that put
    # the goal camera this close together (one alone is wrong too often where walls are bare)


@dataclass(frozen=True)
class StopCheckConfig:
    """The learned goal-view check (`MGNavAgent(goal_check=...)`; without one nothing here applies): it looks at
    every decision's view in image-goal mode (not during a hop to a recognised goal), and at every arrival."""

    # Defaults: the best of the README's 200 ImageNav episodes. A check stopping the agent cost 3.0 +- 1.9 SR
    # (it calls 8 % of views elsewhere near, and an episode shows it dozens); checking arrivals gained 5.0.
    stops: bool = False  # the agent stops when the check calls the goal near `patience` decisions in a row
    patience: int = 2
    threshold: float = 0.0  # probability that calls the goal near (0: the network's calibrated threshold)
    veto_below: float = 0.1  # a policy stop at a view the check puts below this probability is not taken (0: none)
    arrival_below: float = 0.3  # arrived at a placed goal or a hop's end, the agent turns to the goal camera's
    # heading and the check looks: below this probability the goal is not there, and it is placed again away
    # from that place (0: the agent stops on arrival unchecked; right arrivals score ~0.99, wrong ones ~0.01)
    reject_radius: float = 2.0  # metres around a rejected place where the goal is neither placed nor hopped to again
    max_rejections: int = 2  # places rejected per episode; the next arrival stops unchecked
    last_call: int = 60  # robot steps before its step limit at which an agent still going hops to the goal camera
    # the check estimated from the view it scored highest, and stops there (0: never): running to the limit fails
    # for certain (the README's 200 ImageNav episodes: +2.5 +- 1.1 SR, 5 won and none lost; hard world +1.0)
    last_call_min: float = 0.5  # probability that view needs

    def __post_init__(self) -> None:
        if int(self.patience) < 1:
            raise ConfigError(f"goal check patience must be a positive number of decisions, got {self.patience!r}")
        if int(self.max_rejections) < 0 or int(self.last_call) < 0 or not float(self.reject_radius) >= 0.0:
            raise ConfigError(f"goal check max_rejections ({self.max_rejections!r}), last_call ({self.last_call!r}) "
                              f"and reject_radius ({self.reject_radius!r}) must not be negative")
        for name in ("threshold", "veto_below", "arrival_below", "last_call_min"):
            if not 0.0 <= float(getattr(self, name)) < 1.0:
                raise ConfigError(f"goal check {name} must be a probability in [0, 1), got {getattr(self, name)!r}")


@dataclass(frozen=True)
class LastLegConfig:
    """How the last leg ends: `name` picks one of `mgnav.agent.LAST_LEGS` (`none`, `depth`, `local`, `object`,
    `view`, or one registered with `register_last_leg`). The ways that need the goal image's depth (`depth`,
    `local`, `view`) end like `none` when the agent has no depth model."""

    name: str = "depth"
    stop_radius: float = 0.3  # metres to a placed goal at which the agent stops
    max_approaches: int = 4  # hops per episode toward a recognised goal object or view (each new sighting or
    # alignment on the way moves the current hop's end)
    watch_hops: int = 2  # watch for the goal object or view from this many hops before the goal node on
    # (InstanceImageNav, training scenes 900-905, 48 episodes: SPL 51.1 -> 57.2 at the same SR 79.2 against
    # watching on the last leg only)
    map: MapPlacementConfig = field(default_factory=MapPlacementConfig)
    local: LocalMatchConfig = field(default_factory=LocalMatchConfig)
    object: ObjectWatchConfig = field(default_factory=ObjectWatchConfig)
    view: ViewWatchConfig = field(default_factory=ViewWatchConfig)
    check: StopCheckConfig = field(default_factory=StopCheckConfig)

    def __post_init__(self) -> None:
        from mgnav.agent.last_leg import LAST_LEGS

        if self.name not in LAST_LEGS:
            raise ConfigError(f"unknown last leg {self.name!r}; expected one of {', '.join(LAST_LEGS)}")


@dataclass(frozen=True)
class AgentConfig:
    """Knobs of the agent, one nested config per part."""

    loop: LoopConfig = field(default_factory=LoopConfig)
    pose: PoseConfig = field(default_factory=PoseConfig)
    progress: ProgressConfig = field(default_factory=ProgressConfig)
    last_leg: LastLegConfig = field(default_factory=LastLegConfig)

    @property
    def variant(self) -> str:
        return self.loop.variant

    @classmethod
    def from_flat(cls, **settings: Any) -> AgentConfig:
        """The configuration from settings by their flat names (`FLAT_NAMES`), e.g.
        `AgentConfig.from_flat(variant="full", goal_object=True)`. The last leg is `last_leg="object"` or, by
        the old switches, `goal_view` (view), `goal_object` (object), `map_goal_placement` (depth, the default;
        False: local)."""
        unknown = sorted(set(settings) - set(FLAT_NAMES) - set(_LAST_LEG_SWITCHES) - {"last_leg"})
        if unknown:
            raise ConfigError(f"unknown agent settings {unknown}; expected names from mgnav.agent.FLAT_NAMES")
        parts: dict[str, dict[str, Any]] = {"loop": {}, "pose": {}, "progress": {}, "last_leg": {},
                                             "map": {}, "local": {}, "object": {}, "view": {}, "check": {}}
        for name, value in settings.items():
            for where in FLAT_NAMES.get(name, ()):
                section, key = where.split(".")
                parts[section][key] = _typed(name, value, getattr(_SECTIONS[section](), key))
        parts["last_leg"]["name"] = _last_leg_name(settings)
        leg = LastLegConfig(**parts["last_leg"], map=MapPlacementConfig(**parts["map"]),
                            local=LocalMatchConfig(**parts["local"]), object=ObjectWatchConfig(**parts["object"]),
                            view=ViewWatchConfig(**parts["view"]), check=StopCheckConfig(**parts["check"]))
        return cls(LoopConfig(**parts["loop"]), PoseConfig(**parts["pose"]), ProgressConfig(**parts["progress"]), leg)

    def replace(self, **changes: Any) -> AgentConfig:
        """A copy with parts replaced, e.g. `config.replace(last_leg=LastLegConfig(name="none"))`."""
        return dataclasses.replace(self, **changes)


# The flat name of every setting -> where it lives ("section.field"; map/local/object/view/check are in last_leg).
FLAT_NAMES: dict[str, tuple[str, ...]] = {
    **{n: (f"loop.{n}",) for n in ("variant", "t_global", "t_local", "confidence_threshold", "hysteresis",
                                   "node_radius", "goal_min_score", "image_goal_hops", "decision_turn")},
    "local_goal_views": ("loop.recent_views",),
    **{n: (f"pose.{n}",) for n in ("initial_spin", "track_min_inliers", "max_correction", "pose_blend",
                                   "track_every", "drift_m", "drift_deg", "respin_after",
                                   "detect_drift")},
    "spin_min_inliers": ("pose.panorama_min_inliers", "pose.first_fix_min_inliers"),  # once one setting for both
    **{n: (f"progress.{n}",) for n in ("arrive_radius", "stall_steps", "detour", "detour_steps", "detour_every")},
    "goal_stop_radius": ("last_leg.stop_radius",),
    "max_approaches": ("last_leg.max_approaches",),
    "watch_hops": ("last_leg.watch_hops",),
    "goal_candidates": ("map.candidates",),
    "goal_search_radius": ("map.search_radius",),
    "goal_min_inliers": ("map.min_inliers",),
    "goal_checked_min_inliers": ("map.checked_min_inliers",),
    **{f"local_goal_{n}": (f"local.{n}",) for n in ("radius", "max_turn", "min_range", "min_inliers", "tries")},
    **{f"object_{n}": (f"object.{n}",) for n in ("min_similarity", "stop_distance", "approach_similarity",
                                                 "approach_range", "standoff", "patience", "patience_similarity")},
    **{f"view_{n}": (f"view.{n}",) for n in ("min_score", "every", "confirm_radius")},
    **{f"check_{n}": (f"check.{n}",) for n in ("stops", "patience", "threshold", "veto_below",
                                                "arrival_below", "reject_radius", "max_rejections", "last_call",
                                                "last_call_min")},
}
_LAST_LEG_SWITCHES = ("map_goal_placement", "goal_object", "goal_view")
_SECTIONS = {"loop": LoopConfig, "pose": PoseConfig, "progress": ProgressConfig, "last_leg": LastLegConfig,
             "map": MapPlacementConfig, "local": LocalMatchConfig, "object": ObjectWatchConfig, "view": ViewWatchConfig,
             "check": StopCheckConfig}


def _typed(name: str, value: Any, default: Any) -> Any:
    """`value` as the kind of its setting's default (an int is a fine float), or a ConfigError naming both."""
    if isinstance(default, bool) or isinstance(value, bool):
        ok = isinstance(value, bool) and isinstance(default, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float))
        value = float(value) if ok else value
    else:
        ok = isinstance(value, type(default))
    if not ok:
        raise ConfigError(f"agent setting {name} = {value!r}; expected a value of type {type(default).__name__} like its "
                          f"default {default!r}")
    return value


def _last_leg_name(settings: dict[str, Any]) -> str:
    view, obj = bool(settings.get("goal_view", False)), bool(settings.get("goal_object", False))
    on_map = bool(settings.get("map_goal_placement", True))
    if "last_leg" in settings:
        if any(k in settings for k in _LAST_LEG_SWITCHES):
            raise ConfigError(f"give the last leg either as last_leg or by {', '.join(_LAST_LEG_SWITCHES)}, not both")
        return str(settings["last_leg"])
    if view and obj:
        raise ConfigError("goal_view and goal_object are two ways of ending the last leg; choose one")
    if view and not on_map:
        raise ConfigError("goal_view places the goal on the map as well; it needs map_goal_placement=True")
    return "view" if view else "object" if obj else "depth" if on_map else "local"
