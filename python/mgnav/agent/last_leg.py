"""Ways of ending the last leg, past what the graph and the image-goal policy do by themselves. Each is one class
behind the `LastLeg` protocol, made per episode by `MGNavAgent.reset` from the registry `LAST_LEGS` by
`AgentConfig.last_leg.name`; `register_last_leg(name, factory)` adds one.

- `none`: the image-goal policy drives the last leg and its stop stands.
- `local`: at a policy stop, the goal image's predicted depth, flattened to a floor scan, is matched against a
  small scan map of the agent's own last views. The policy tends to stop as soon as the goal view fills its
  image, often 1-2 m short of the goal camera, and what the agent has just seen overlaps the goal view far
  better than the tour's map does; a confident match turns the stop into a short point-goal hop.
- `depth`: `local`, and at reset the same scan is matched against the tour's scan map around the best goal
  candidates. A confident match is the goal camera's map pose: the node nearest to it becomes the goal node and
  the last leg is a point-goal hop to it, ending with a stop on arrival.
- `object` (InstanceImageNav, whose goal image is a close view of one object): near the goal the agent looks for
  that object in its own views (same category, object-embedding cosine) and reads its distance from the depth
  sensor. Near enough, it stops; seen confidently farther away, it hops to just short of it. With
  `patience` set, a watch that recognises nothing for that many steps hops to its best sighting and stops there.
  A goal image in which no object is found leaves the stop to the learned goal-view check, when the agent has one.
- `view` (ImageNav, whose goal image is a view of the room from the goal camera): `depth`, and near the goal, and
  at every stop the policy calls, the goal image lifted to 3-D by its predicted depth is aligned against the
  current RGB-D view (`mgnav.view_align`); a confirmed alignment is a hop to where the goal image was taken.

The ways that need the goal image's depth (`local`, `depth`, `view`) end like `none` without a depth model.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol

import numpy as np

from mgnav import frames
from mgnav.agent.state import Episode
from mgnav.errors import ConfigError

if TYPE_CHECKING:
    from mgnav.agent.loop import MGNavAgent


class LastLeg(Protocol):
    """One episode's way of ending the last leg. The agent calls, in this order:"""

    def start(self, goal_rgb: np.ndarray, goal_instances) -> None:
        """At reset, before the goal image is localized on the graph."""

    def place(self, loc) -> None:
        """At reset, once the goal is localized on the graph (`loc`: the graph's localization of the goal
        image); may set `state.goal_pose` / `goal_node`."""

    def watch(self, rgb: np.ndarray, depth, instance_ids) -> bool:
        """Every step, once the map pose is updated and before the policy is called; True: stop now."""

    def at_stop(self, rgb: np.ndarray, depth) -> bool:
        """The image-goal policy called stop. True when the leg set a point goal to drive to instead (the agent
        then drives it, or stops if already there); False: the stop stands."""

    # Optional (`check_role`, default CHECKS): what the agent's learned goal-view check does in this episode,
    # asked once at reset after `start`.


# The goal-view check's part in an episode (`LastLeg.check_role`): none; checking arrivals and vetoing policy
# stops as `StopCheckConfig` says; or also stopping the agent, for a leg with nothing of its own to stop by.
CHECK_NONE, CHECKS, CHECK_STOPS = "none", "checks", "stops"


LastLegFactory = Callable[["MGNavAgent", Episode], LastLeg]
LAST_LEGS: dict[str, LastLegFactory] = {}


def register_last_leg(name: str, factory: LastLegFactory) -> None:
    """Makes `factory(agent, episode) -> LastLeg` available as `LastLegConfig(name=name)` (the agent makes one
    per episode; a leg's own settings can be bound into the factory, e.g. with functools.partial)."""
    if not isinstance(name, str) or not name:
        raise ConfigError(f"a last leg needs a non-empty name, got {name!r}")
    if not callable(factory):
        raise ConfigError(f"last leg {name!r}: the factory must be callable, got {factory!r}")
    LAST_LEGS[name] = factory


class NoLastLeg:
    """`none`: nothing past the policy."""

    def __init__(self, agent: MGNavAgent, episode: Episode) -> None:
        pass

    def start(self, goal_rgb, goal_instances) -> None:
        pass

    def place(self, loc) -> None:
        pass

    def watch(self, rgb, depth, instance_ids) -> bool:
        return False

    def at_stop(self, rgb, depth) -> bool:
        return False

    @property
    def check_role(self) -> str:
        return CHECKS


class LocalMatch(NoLastLeg):
    """`local`: a policy stop is checked against the agent's own last scans (see the module docstring)."""

    def __init__(self, agent: MGNavAgent, episode: Episode) -> None:
        self.agent, self.episode = agent, episode
        self.config = agent.config.last_leg
        self.goal_depth: np.ndarray | None = None

    def start(self, goal_rgb, goal_instances) -> None:
        from mgnav.perception.depth import predict_goal_depth

        if self.agent.depth_model is not None:
            with self.episode.timed("goal placement"):
                # the goal image is taken as this robot's own view, from its camera height
                self.goal_depth = predict_goal_depth(self.agent.depth_model, goal_rgb, self.agent.view.sensor_height)

    def at_stop(self, rgb, depth) -> bool:
        from mgnav.scan_match import MIN_MAP_POINTS, ScanLocalizer, build_scan_map

        s, c = self.episode.state, self.config.local
        if self.goal_depth is None or s.map_pose is None or len(s.local_goals) >= c.tries:
            return False
        with self.episode.timed("goal placement"):
            scan = self.agent.scan_config
            points = build_scan_map(*self.episode.recent_views(), scan)
            found = None
            if len(points) >= MIN_MAP_POINTS:
                here = np.asarray(s.map_pose[:2])
                found = ScanLocalizer(points, here[None], scan).place_view(self.goal_depth, here[None], c.radius,
                                                                     c.min_range)
        if found is None:
            s.local_goals.append((*s.map_pose, 0.0, s.map_pose[2], 0.0))
            return False
        turn = abs(frames.wrap_angle(found[0][2] - s.map_pose[2]))
        accepted = found[1] >= c.min_inliers and turn <= math.radians(c.max_turn)
        s.local_goals.append((*found[0], float(found[1]), s.map_pose[2], float(accepted)))
        if accepted:
            s.goal_pose, s.mode = found[0], "point-goal"
            self.episode.progress.ref = None
        return accepted


class MapPlacement(LocalMatch):
    """`depth`: `local`, and the goal image placed on the tour's scan map at reset."""

    def place(self, loc) -> None:
        c, s, agent = self.config.map, self.episode.state, self.agent
        if self.goal_depth is None or agent.localizer is None:
            return
        with self.episode.timed("goal placement"):
            nodes = np.asarray(loc.candidates[: c.candidates], dtype=np.int64)
            centres = agent.graph.positions[nodes][:, [0, 2]]
            found = agent.localizer.place_view(self.goal_depth, centres, c.search_radius)
        if found is None:
            return
        s.goal_inliers = float(found[1])
        if found[1] < (c.checked_min_inliers if agent.checks_arrivals else c.min_inliers):
            return
        s.goal_pose, s.goal_placed = found[0], True
        offsets = agent.graph.positions[:, [0, 2]] - np.asarray(found[0][:2])
        s.goal_node = int(np.argmin(np.einsum("ij,ij->i", offsets, offsets)))


class _Approach:
    """Watching near the goal (shared by `object` and `view`; a recognised goal is a hop, `MGNavAgent.hop_to`)."""

    agent: MGNavAgent
    episode: Episode

    def watching(self) -> bool:
        s = self.episode.state
        near_goal = s.goal_node is not None and len(s.path) <= self.agent.config.last_leg.watch_hops
        return s.mode == "image-goal" or self.episode.approaching or near_goal


class ObjectWatch(NoLastLeg, _Approach):
    """`object`: the goal image's object recognised in the agent's own views (see the module docstring)."""

    def __init__(self, agent: MGNavAgent, episode: Episode) -> None:
        self.agent, self.episode = agent, episode
        self.config = agent.config.last_leg
        self.goal = None  # mgnav.goal_object.GoalObject, when the goal image shows one
        self.watched = 0  # steps watched so far
        self.best: tuple[float, tuple[float, float, float]] | None = None  # (cosine, hop end) of the best sighting

    def start(self, goal_rgb, goal_instances) -> None:
        from mgnav.goal_object import GoalObject

        self.goal = GoalObject.from_goal_image(*self.agent.view_objects(goal_rgb, goal_instances))
        self.episode.state.goal_object = self.goal is not None

    @property
    def check_role(self) -> str:
        """The goal object is what ends the leg; when the goal image shows none the segmenter finds (one goal
        image in seven with the default segmenter), the goal-view check is all there is to stop by."""
        return CHECK_NONE if self.goal is not None else CHECK_STOPS

    def watch(self, rgb, depth, instance_ids) -> bool:
        """True when the goal object is near enough to stop; a confident sighting farther away becomes (or
        moves) a point-goal hop to just short of it."""
        if self.goal is None or not self.watching():
            return False
        c, s = self.config.object, self.episode.state
        # the masks are the RGB camera's: depth seen through it
        depth = self.agent.frames.depth_on_rgb(depth)
        objects = self.agent.view_objects(rgb, instance_ids, category=self.goal.category)
        sighting = self.goal.find(*objects, depth, self.agent.view.rgb_hfov)
        self.watched += 1
        if sighting is not None and sighting.distance <= c.approach_range and s.map_pose is not None \
                and (self.best is None or sighting.similarity > self.best[0]):
            self.best = (sighting.similarity, self._hop_end(sighting))
        if sighting is None or sighting.similarity < c.min_similarity:
            return self._out_of_patience()
        if sighting.distance <= c.stop_distance:
            return True
        if sighting.similarity < c.approach_similarity or sighting.distance > c.approach_range \
                or s.map_pose is None:
            return self._out_of_patience()
        self.agent.hop_to(self._hop_end(sighting), sighting.similarity)
        return False

    def _hop_end(self, sighting) -> tuple[float, float, float]:
        """Map pose `standoff` metres short of a sighted object, on the line it was seen along."""
        s = self.episode.state
        short = np.asarray(sighting.forward_left) * max(0.0, 1.0 - self.config.object.standoff / sighting.distance)
        x, z = frames.robot_to_world(s.map_pose, short)
        return float(x), float(z), s.map_pose[2]

    def _out_of_patience(self) -> bool:
        """Watched `patience` steps and nothing recognised: a last hop to the best sighting, ending in a stop
        (a placed goal with no path left stops on arrival). Never while a hop is under way."""
        c = self.config.object
        if not c.patience or self.watched < c.patience or self.episode.approaching or self.best is None \
                or self.best[0] < c.patience_similarity:
            return False
        similarity, end = self.best
        self.best = None  # once: a hop that fails to end leaves the agent to the policy again
        self.agent.hop_to(end, similarity)
        return False


class ViewWatch(MapPlacement, _Approach):
    """`view`: `depth`, and the goal view aligned against the agent's own (see the module docstring)."""

    def __init__(self, agent: MGNavAgent, episode: Episode) -> None:
        super().__init__(agent, episode)
        self.goal_view = None  # mgnav.view_align.GoalViewWatch, with a depth model
        self.aligned_at = -self.config.view.every  # step of the last alignment

    def start(self, goal_rgb, goal_instances) -> None:
        super().start(goal_rgb, goal_instances)
        if self.goal_depth is None:
            return
        from mgnav.view_align import GoalViewAligner, GoalViewWatch

        c = self.config.view
        with self.episode.timed("goal placement"):
            aligner = GoalViewAligner(goal_rgb, self.goal_depth, self.agent.view.rgb_hfov)
        self.goal_view = GoalViewWatch(aligner, c.min_score, c.confirm_radius)
        self.episode.state.view_alignments = self.goal_view.log

    def watch(self, rgb, depth, instance_ids) -> bool:
        due = self.episode.steps - self.aligned_at >= self.config.view.every
        if self.goal_view is not None and self.watching() and due:
            self._align(rgb, depth)
        return False

    def at_stop(self, rgb, depth) -> bool:
        return (self.goal_view is not None and self._align(rgb, depth)) or super().at_stop(rgb, depth)

    def _align(self, rgb, depth) -> bool:
        """Aligns the goal view against the current one; a confirmed alignment becomes (or moves) a point-goal
        hop to where the goal image was taken. True when it did."""
        s, ep = self.episode.state, self.episode
        if s.map_pose is None or self.aligned_at == ep.steps:  # (this view has been aligned already)
            return False
        self.aligned_at = ep.steps
        with ep.timed("goal placement"):  # the goal view's camera is the RGB one: depth seen through it
            goal = self.goal_view.update(rgb, self.agent.frames.depth_on_rgb(depth), s.map_pose)
        if goal is None:
            return False
        return self.agent.hop_to(goal, self.goal_view.log[-1][3])


for _name, _factory in (("none", NoLastLeg), ("depth", MapPlacement), ("local", LocalMatch),
                        ("object", ObjectWatch), ("view", ViewWatch)):
    register_last_leg(_name, _factory)
NEEDS_DEPTH = ("depth", "local", "view")  # built-in ways that use the goal image's predicted depth
