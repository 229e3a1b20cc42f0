"""The dual-scale loop (the paper's sections 3.3 to 3.5): memory, scheduler and policy calls.

Global scale (slow, every `T_g` steps, on a confidence drop or a blocked edge): encode the observation, localize
it on the Sparse Spatial Memory Graph by hybrid retrieval, update the map pose (`mgnav.agent.pose`), and re-plan
the node path with A*. Local scale (every step): the diffusion policy drives to the next node in point-goal mode
(`mgnav.agent.progress` watches the progress and plans detours); on the last leg it switches to image-goal mode
and decides to stop by itself, unless the way the last leg ends (`mgnav.agent.last_leg`) places the goal first.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from typing import Any

import numpy as np

from mgnav import frames
from mgnav.agent.config import RETRIEVAL_MODE, AgentConfig
from mgnav.agent.frames import FramePrep, model_input_hfov, model_input_size
from mgnav.agent.last_leg import CHECK_NONE, CHECK_STOPS, CHECKS, LAST_LEGS, NoLastLeg
from mgnav.agent.pose import PoseTracker, odometry_pose
from mgnav.agent.progress import Progress
from mgnav.agent.state import AgentState, Episode
from mgnav.embodiment import DEFAULT, Embodiment
from mgnav.errors import ConfigError, InvalidInputError, NoPathError
from mgnav.scan_match import ScanConfig, ScanLocalizer
from mgnav.smg import DualFrequencyScheduler

STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2, 3
# A forward step that moved less than this part of the step counts as blocked (see MGNavAgent._bumped).
BUMP_FRACTION = 0.1
GOAL_KEYS = ("instance_imagegoal", "imagegoal")  # habitat-lab's goal sensors, read by a reset() without a goal


class MGNavAgent:
    """`reset(goal_image, ...)` then `act(observation) -> action` until it returns `STOP` (0)."""

    def __init__(
        self,
        memory,
        encoder,
        policy,
        segmenter=None,
        object_embedder=None,
        localizer=None,
        config: AgentConfig | None = None,
        depth_model=None,
        embodiment: Embodiment | str | None = None,
        goal_check=None,
    ) -> None:
        """`memory` is a `mgnav.memory.SceneMemory` (graph, keyframe poses and images, scan map); None only for
        the policy-only variant. `localizer` (default: a `ScanLocalizer` on the memory's scan map) gives metric
        poses: `global_pose(views)`, `track(depth, belief)` and `place_view(depth, centres, radius)`.
        `depth_model` (`mgnav.perception.depth.MonoDepth`, `predict(rgb) -> depth`) turns on the ways of ending
        the last leg that use the goal image's depth. `embodiment` (a preset name, a JSON file or an `Embodiment`;
        default the built-in robot) is the robot whose observations arrive: frames are resized to the models'
        input (`mgnav.agent.frames`), depth converted to metres with its range, and the scan matcher, critic and
        goal watches use its camera. `goal_check` (`mgnav.perception.goal_check.GoalCheck`, `check(rgb, goal_rgb)
        -> probability`) lets the learned goal-view check stop the agent in image-goal mode, or refuse the
        policy's stops (`AgentConfig.last_leg.check`)."""
        self.config = config or AgentConfig()
        if not isinstance(self.config, AgentConfig):
            raise ConfigError(f"config must be an AgentConfig (AgentConfig.from_flat builds one from flat "
                              f"settings), got {type(self.config).__name__}")
        if self.config.variant != "policy-only" and memory is None:
            raise ConfigError(f"variant {self.config.variant!r} needs a scene memory; only 'policy-only' runs without")
        self.memory = memory
        self.graph = memory.graph if memory is not None else None
        self.encoder = encoder
        self.policy = policy
        self.segmenter = segmenter
        self.object_embedder = object_embedder
        self.depth_model = depth_model
        self.goal_check = goal_check
        if localizer is None:
            localizer = ScanLocalizer.for_memory(memory)
        self.embodiment = Embodiment.resolve(embodiment) if embodiment is not None else DEFAULT
        self.frames = FramePrep(self.embodiment, model_input_size(policy), model_input_hfov(policy))
        # The frames the parts read may be cropped (a wide camera): geometry uses their own field of view.
        self.view = self.frames.view
        self.scan_config = ScanConfig().for_embodiment(self.view)
        if isinstance(localizer, ScanLocalizer):
            localizer = localizer.for_embodiment(self.view)
        self.localizer = localizer
        from mgnav.policy.tracking import TrackingConfig

        # A decided turn is as many of the robot's turns as fit in `decision_turn` (one for a robot turning as
        # far or farther): the step windows and the waypoint tracking were tuned at the built-in robot's angle,
        # and a robot re-deciding after every 10 degrees dithers and runs out of steps (docs/embodiment.md).
        decided = self.config.loop.decision_turn or DEFAULT.turn_angle
        self.turn_repeat = max(1, math.floor(decided / self.embodiment.turn_angle + 1e-6))
        # Steps toward a waypoint: aim one forward step ahead, turn when off by over half a decided turn.
        self.tracking = TrackingConfig(lookahead_m=self.embodiment.forward_step,
                                       turn_threshold_deg=self.turn_repeat * self.embodiment.turn_angle / 2)
        if hasattr(policy, "set_embodiment"):
            policy.set_embodiment(self.view)
        self._pending_start = None  # start_pose of a reset() without a goal (habitat-lab style)
        c = self.config.loop
        self.scheduler = DualFrequencyScheduler(c.t_global, c.t_local, c.confidence_threshold, c.hysteresis)
        self.episode = Episode()  # replaced by every reset

    @property
    def state(self) -> AgentState:
        """What the agent believes in the current episode."""
        return self.episode.state

    @property
    def timings(self):
        """Seconds spent per stage in the current episode."""
        return self.episode.timings

    # ----------------------------------------------------------------------------------------- episode
    def reset(self, goal_image: np.ndarray | None = None, goal_instances=None, start_pose=None) -> None:
        """Starts an episode toward `goal_image`. `goal_instances` are the segmenter's hints for the goal
        image (the simulator's instance buffer for the ground-truth segmenter). `start_pose`, a map-frame
        (x, z, yaw), is an oracle for ablations only; by default the agent localizes itself.

        Without a goal image (habitat-lab's `Agent.reset()`), the first `act(observations)` reads the goal from
        `observations["instance_imagegoal"]` or `observations["imagegoal"]` (and `goal_instance` when present)."""
        if goal_image is None:
            self.episode = Episode()
            self._pending_start = start_pose
            self.policy.reset()
            return
        self._pending_start = None
        goal_image = self.frames.goal(_check_rgb(goal_image, "goal_image"))
        if goal_instances is not None:
            goal_instances = self.frames.labels(goal_instances)
        c = self.config
        ep = Episode(goal_rgb=goal_image, recent=deque(maxlen=max(1, c.loop.recent_views)))
        self.frames.reset()
        self.episode = ep
        if self.graph is not None:  # blocks are episode knowledge: a new episode starts from the full graph
            for a, b in self.graph.blocked_edges:
                self.graph.unblock_edge(a, b)
        self.scheduler.reset()
        self.policy.reset()
        ep.pose = PoseTracker(c.pose, ep, self.memory, self.localizer, start_pose, self.embodiment)
        ep.progress = Progress(c.progress, ep, self)
        if c.variant == "policy-only":  # the foundation policy alone: no graph, so no goal to place
            ep.leg = NoLastLeg(self, ep)
            ep.state.mode = "image-goal"
            return
        ep.leg = LAST_LEGS[c.last_leg.name](self, ep)
        cls, objects = self._describe(goal_image, goal_instances)
        ep.leg.start(goal_image, goal_instances)
        if self.goal_check is not None and self._check_role() != CHECK_NONE:
            from mgnav.perception.goal_check import GoalCheckStop

            k = c.last_leg.check
            ep.check = GoalCheckStop(self.goal_check, goal_image, k.patience, k.threshold or None)
        loc = self._localize(cls, objects)
        ep.state.goal_score = float(loc.score)
        if loc.score < c.loop.goal_min_score:
            # Documented fallback: a goal the graph cannot place is pursued by the policy alone.
            ep.state.mode = "image-goal"
            return
        ep.state.goal_node, ep.goal_loc = int(loc.node), loc
        ep.leg.place(loc)
        ep.pose.start_spin()

    def act(self, observation: dict[str, Any]) -> int:
        action = self._act(observation)
        self.episode.last_action = action
        self.episode.acts += 1
        return action

    def _act(self, observation: dict[str, Any]) -> int:
        if not isinstance(observation, dict):
            raise InvalidInputError(f"an observation is a dict of arrays, got {type(observation).__name__}")
        if self.episode.goal_rgb is None:
            self._goal_from(observation)
        ep = self.episode
        _check_rgb(observation.get("rgb"), "observation['rgb']")
        rgb, depth, instances = self.frames.observation(observation)
        observation = {**observation, "instance": instances}
        odom = odometry_pose(observation)
        bumped = self._bumped(odom)
        ep.last_odom = odom
        if ep.turns_left:  # the rest of a decided turn: nothing is decided (nor counted as a step) until it is done
            ep.turns_left -= 1
            self._follow_pose(odom)
            return ep.last_action
        ep.steps += 1
        ep.recent.append((depth, odom))
        if ep.pose.spinning(rgb, depth, odom):
            return TURN_LEFT  # turning in place adds no path length
        local_due = True
        if self.config.variant != "policy-only":
            if self.scheduler.tick():
                self._global_update(rgb, depth, observation.get("instance"), odom)
            else:
                ep.pose.between(depth, odom)
            local_due = self.scheduler.local_due
        s = ep.state
        self._follow_pose(odom)
        self._last_call()
        if s.mode == "point-goal":
            ep.progress.advance()
        if ep.leg.watch(rgb, depth, observation.get("instance")):
            return self._stop("watch")
        if self._goal_checked(rgb):
            return self._stop("check")  # (no map pose to hop from)
        if bumped:  # turn away, then one step clear of it whatever the plan says: the plan led into the wall
            # Always the same way until a step moves: turning back and forth facing a wall never gets out.
            ep.escape_turn = ep.escape_turn or _turn_to_open_side(depth)
            ep.escape = [ep.escape_turn, MOVE_FORWARD]
        if ep.escape:
            return self._decided(ep.escape.pop(0))
        return self._decided(self._local_step(rgb, depth, local_due))

    def _decided(self, action: int) -> int:
        """A decided turn: the robot's `turn_repeat - 1` further turns follow it undecided."""
        if action in (TURN_LEFT, TURN_RIGHT):
            self.episode.turns_left = self.turn_repeat - 1
        return action

    def _goal_checked(self, rgb: np.ndarray) -> bool:
        """The learned goal-view check of this decision's view (image-goal mode, not during a hop). When it
        calls the goal near, the rest is a point-goal hop to the goal camera it estimates, which ends with a stop
        on arrival (the check calls views up to ~1.5 m away near; its pose of the goal is off by ~0.5 m there).
        True: stop here instead (no map pose, or no hops left)."""
        ep, s = self.episode, self.episode.state
        if ep.check is None or s.mode != "image-goal" or ep.approaching:
            return False
        with ep.timed("goal check"):
            near = ep.check.update(rgb)
        self._sighted(ep.check.last)
        if not (near and (self.config.last_leg.check.stops or self._check_role() == CHECK_STOPS)):
            return False
        if s.map_pose is None:
            return True
        return not self.hop_to(self._checked_goal(ep.check.last), ep.check.last.probability)

    def _check_role(self) -> str:
        """The goal-view check's part in this episode: its last leg's `check_role` (CHECKS for a leg without one)."""
        return getattr(self.episode.leg, "check_role", CHECKS)

    def hop_to(self, goal: tuple[float, float, float], match: float) -> bool:
        """Sends the agent straight to a recognised goal (a map pose) in point-goal mode, past the graph; the hop
        ends with a stop on arrival. A new hop counts against `max_approaches`; during a hop, a new recognition
        only moves its end. True when it did."""
        s, ep = self.episode.state, self.episode
        if not self._away_from_rejected(goal):
            return False
        if not ep.approaching:
            if len(s.approaches) >= self.config.last_leg.max_approaches:
                return False
            ep.progress.forget()
            s.approaches.append((float(goal[0]), float(goal[1]), float(match)))
        s.goal_pose, s.mode, ep.approaching = goal, "point-goal", True
        s.path = []
        return True

    @property
    def checks_arrivals(self) -> bool:
        """Whether the goal-view check looks at this episode's arrivals (`StopCheckConfig.arrival_below`)."""
        return self.episode.check is not None and self.config.last_leg.check.arrival_below > 0

    def _arrive(self, rgb: np.ndarray) -> int | None:
        """At a placed goal or a hop's end: STOP, or with `check.arrival_below` first a turn to the goal camera's
        heading and a look by the goal-view check. A view it puts below that is not the goal's (a look-alike
        place: the map placement and the view alignment accept some): the goal is placed again away from here
        (`_reject_goal`), and None says to drive on."""
        ep, s, k = self.episode, self.episode.state, self.config.last_leg.check
        if ep.last_called:
            return self._stop("last call")
        if not self.checks_arrivals or len(s.rejected) >= k.max_rejections:
            return self._stop("arrived")
        off = frames.wrap_angle(s.goal_pose[2] - s.map_pose[2])
        if abs(off) > math.radians(self.tracking.turn_threshold_deg):
            return TURN_LEFT if off > 0 else TURN_RIGHT
        with ep.timed("goal check"):
            seen = self.goal_check.check(rgb, ep.goal_rgb)
        self._sighted(seen)
        goal = self._checked_goal(seen)
        s.arrival_checks.append((*s.map_pose[:2], seen.probability, *goal[:2]))
        if seen.probability < k.arrival_below and self._reject_goal():
            return None
        # (a hop to the camera it estimates gains nothing: at the arrivals it accepts 1-1.7 m short of the goal,
        # it puts the goal where the agent stands; 200 ImageNav episodes, 89ccd24)
        return self._stop("arrived")

    def _sighted(self, seen) -> None:
        """Keeps the goal camera the check estimated from the view it scored highest (`check.last_call`)."""
        ep, s = self.episode, self.episode.state
        if s.map_pose is not None and (ep.best_sighting is None or seen.probability > ep.best_sighting[0]):
            ep.best_sighting = (float(seen.probability), self._checked_goal(seen))

    def _last_call(self) -> None:
        """`check.last_call` robot steps before the step limit, an agent still going hops to its best sighting,
        if good enough, and stops on arrival: at the limit the episode fails whatever it was doing."""
        ep, s, k = self.episode, self.episode.state, self.config.last_leg.check
        if not k.last_call or ep.last_called or self.embodiment.max_steps - ep.acts > k.last_call \
                or ep.best_sighting is None or ep.best_sighting[0] < k.last_call_min or s.map_pose is None:
            return
        ep.last_called = True
        ep.progress.forget()
        s.goal_pose, s.mode, ep.approaching, s.path = ep.best_sighting[1], "point-goal", True, []

    def _checked_goal(self, seen) -> tuple[float, float, float]:
        """The map pose of the goal camera a goal-view check result puts in the current robot frame."""
        s = self.episode.state
        x, z = frames.robot_to_world(s.map_pose, np.asarray(seen.goal_forward_left))
        return float(x), float(z), frames.wrap_angle(s.map_pose[2] + seen.goal_turn)

    def _reject_goal(self) -> bool:
        """The goal is not where the agent arrived: it is placed again from the goal image's retrieved candidates
        farther than `reject_radius` from every rejected place (the best of them is the new goal node). True when
        one is left to drive to."""
        ep, s = self.episode, self.episode.state
        s.rejected.append((float(s.goal_pose[0]), float(s.goal_pose[1])))
        s.goal_pose, ep.approaching = None, False
        ep.progress.forget()
        loc = ep.goal_loc  # (None: the graph could not place the goal image at all)
        keep = [] if loc is None else \
            [i for i, n in enumerate(loc.candidates) if self._away_from_rejected(self.graph.positions[n][[0, 2]])]
        if not keep:
            return False
        best = int(loc.candidates[keep[0]])
        s.goal_node = best
        ep.leg.place(dataclasses.replace(loc, node=best, score=float(loc.candidate_scores[keep[0]]),
                                         **{f: getattr(loc, f)[keep] for f in ("candidates", "candidate_scores",
                                                                               "keyframe_scores", "object_scores")}))
        if s.goal_pose is not None and not self._away_from_rejected(s.goal_pose):
            s.goal_pose, s.goal_node = None, best  # placed back near a rejected place
        self.replan()
        return True

    def _away_from_rejected(self, point) -> bool:
        radius = self.config.last_leg.check.reject_radius
        return all(math.dist(point[:2], r) > radius for r in self.episode.state.rejected)

    def _stop_vetoed(self) -> bool:
        ep, veto = self.episode, self.config.last_leg.check.veto_below
        return bool(veto) and ep.check is not None and ep.check.last is not None \
            and ep.check.last.probability < veto

    def _stop(self, why: str) -> int:
        self.episode.state.stopped_by = why
        return STOP

    def _follow_pose(self, odom) -> None:
        """The map pose of this observation (once the odometry origin is placed), kept for every robot step."""
        s = self.episode.state
        if s.map_from_odom is not None:
            s.map_pose = frames.compose(s.map_from_odom, odom)
            s.trajectory.append(s.map_pose[:2])

    def _bumped(self, odom: tuple[float, float, float]) -> bool:
        """Whether the last forward step of a body that does not slide (habitat-sim's `allow_sliding: false`)
        went nowhere: it stands against what blocked it, and the policy's next step, planned from nearly the
        same view, would push into it again (turning away alone is undone by the plan's next turn back). A
        sliding body's blocked step moves it along the obstacle, so this never fires for one."""
        ep, e = self.episode, self.embodiment
        if e.sliding or ep.last_action != MOVE_FORWARD or ep.last_odom is None:
            return False
        if math.dist(odom[:2], ep.last_odom[:2]) < BUMP_FRACTION * e.forward_step:
            return True
        ep.escape_turn = None
        return False

    def _goal_from(self, observation: dict[str, Any]) -> None:
        """The goal of a reset() without one: habitat-lab's goal sensors of the first observation."""
        for key in GOAL_KEYS:
            if key in observation:
                self.reset(observation[key], observation.get("goal_instance"), self._pending_start)
                return
        raise InvalidInputError(f"act() before reset(goal_image) and the observation has no goal image "
                                f"({' or '.join(GOAL_KEYS)}); it has {', '.join(sorted(observation)) or 'nothing'}")

    # ----------------------------------------------------------------------------------------- global scale
    def _global_update(self, rgb: np.ndarray, depth, instance_ids, odom) -> None:
        ep = self.episode
        cls, objects = self._describe(rgb, instance_ids)
        loc = self._localize(cls, objects)
        s = ep.state
        s.relocalizations += 1
        node = self.scheduler.select(*self._near_belief(loc, odom))
        self.scheduler.report_confidence(float(loc.score))
        ep.pose.update(depth, node, odom, cls)
        changed = node != s.current_node
        s.current_node = node
        if s.goal_node is not None and not ep.approaching and (changed or not s.path):
            self.replan()  # (a hop to a recognised goal goes straight there, past the graph)

    def _near_belief(self, loc, odom) -> tuple[np.ndarray, np.ndarray]:
        """The retrieval candidates (and scores) that agree with a scan-matched map pose: those within
        `node_radius` of it, or the node nearest to it when none is. Without a measured pose, all of them, and
        all of them when the best is the goal's node: a view like the goal's is the sign of arriving that
        image-goal mode is for (ImageNav's goal node can lie metres from the goal it was retrieved for)."""
        s, radius, pose = self.episode.state, self.config.loop.node_radius, self.episode.pose
        if (radius <= 0 or s.map_from_odom is None or not (pose.measured or pose.oracle)
                or (s.goal_node is not None and int(loc.candidates[0]) == s.goal_node)):
            return loc.candidates, loc.candidate_scores
        x, z, _ = frames.compose(s.map_from_odom, odom)
        p = self.graph.positions
        dist = np.hypot(p[:, 0] - x, p[:, 2] - z)
        near = dist[loc.candidates] <= radius
        if near.any():
            return loc.candidates[near], loc.candidate_scores[near]
        return np.array([int(np.argmin(dist))]), np.array([0.0], np.float32)

    def replan(self) -> None:
        """A* from the current node to the goal node; the mode follows from what is left of the path."""
        s = self.episode.state
        with self.episode.timed("planning"):
            try:
                path = self.graph.plan(s.current_node, s.goal_node)
            except NoPathError:
                # Every route is blocked: forget the blocks (obstacles may have been passed) and try once more.
                for a, b in self.graph.blocked_edges:
                    self.graph.unblock_edge(a, b)
                try:
                    path = self.graph.plan(s.current_node, s.goal_node)
                except NoPathError:
                    path = [s.current_node, s.goal_node]
        s.replans += 1
        s.path = list(path[1:]) if len(path) > 1 else []
        hops = self.config.loop.image_goal_hops
        s.mode = "point-goal" if len(s.path) > hops or s.goal_pose is not None else "image-goal"

    def _describe(self, rgb: np.ndarray, instance_ids):
        """CLS embedding and object rows of one image (the retrieval query)."""
        ep = self.episode
        with ep.timed("encoder"):
            enc = self.encoder.encode(rgb[None])
            cls = np.asarray(enc.cls[0], dtype=np.float32)
        objects = None
        if RETRIEVAL_MODE.get(self.config.variant, "hybrid") != "keyframe":
            _, cats, embs = self.view_objects(rgb, instance_ids, enc.patches[0])
            if len(cats):
                objects = (cats, embs)
        ep.last_cls = cls
        return cls, objects

    def view_objects(self, rgb: np.ndarray, instance_ids, patches=None, category: int | None = None):
        """(instances, categories, embeddings) of the current view, computed at most once per step.

        `category` asks for that category's instances only (all a goal-object watch compares): the others are
        not embedded, and a view without one costs no encoder pass. A step's full answer serves it too."""
        ep = self.episode
        if ep.seen is not None and ep.seen[0] == ep.steps and ep.seen[1] in (None, category):
            return ep.seen[2]
        with ep.timed("encoder"):
            instances, cats, embs = [], np.zeros(0, np.int32), np.zeros((0, 1), np.float32)
            if self.segmenter is not None and self.object_embedder is not None:
                instances = self.segmenter.segment(rgb, instance_ids)
                if category is not None:
                    instances = [inst for inst in instances if inst.category == category]
                cats, embs = self.object_embedder.embed(rgb, instances, patches=patches)
        ep.seen = (ep.steps, category, (instances, cats, embs))
        return ep.seen[2]

    def _localize(self, cls, objects):
        with self.episode.timed("retrieval"):
            return self.graph.localize(cls, objects=objects, mode=RETRIEVAL_MODE.get(self.config.variant, "hybrid"))

    # ----------------------------------------------------------------------------------------- local scale
    def _local_step(self, rgb: np.ndarray, depth, local_due: bool) -> int:
        from mgnav.policy import waypoints_to_action

        ep = self.episode
        s = ep.state
        target = ep.progress.target()
        pointgoal = s.mode == "point-goal" and target is not None
        if pointgoal and not s.path and math.dist(s.map_pose[:2], target) <= self.config.last_leg.stop_radius:
            action = self._arrive(rgb)
            if action is not None:
                return action
            return self._local_step(rgb, depth, True)  # toward the goal placed again
        if not local_due and ep.waypoints is not None:
            # Between policy calls, keep tracking the last plan, seen from where the robot stands now.
            planned = frames.robot_to_odometry(ep.waypoints, ep.waypoints_odom)
            return waypoints_to_action(frames.odometry_to_robot(planned, ep.last_odom), self.tracking)
        with ep.timed("policy"):
            if pointgoal:
                goal_fl = frames.world_to_robot(s.map_pose, target)
                step = self.policy.pointgoal(rgb, depth, goal_fl.astype(np.float32))
            else:
                s.mode = "image-goal"
                step = self.policy.imagegoal(rgb, depth, ep.goal_rgb)
        ep.waypoints, ep.waypoints_odom = step.waypoints, ep.last_odom
        if s.mode == "image-goal" and step.stop:
            if self._stop_vetoed():  # the check says this is not the goal's view: drive on
                return waypoints_to_action(step.waypoints, self.tracking)
            if ep.leg.at_stop(rgb, depth):
                return self._local_step(rgb, depth, True)  # drive the hop (or stop if already there)
            return self._stop("policy")
        return waypoints_to_action(step.waypoints, self.tracking)


def _turn_to_open_side(depth: np.ndarray) -> int:
    """Turn toward the half of the view (left or right) that reads farther: away from what blocked the step."""
    d = np.asarray(depth, dtype=np.float32)
    d = d[..., 0] if d.ndim == 3 else d
    half = d.shape[1] // 2
    left, right = np.nanmean(d[:, :half]), np.nanmean(d[:, d.shape[1] - half:])
    return TURN_RIGHT if right > left else TURN_LEFT


def _check_rgb(image, name: str) -> np.ndarray:
    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.uint8:
        raise InvalidInputError(f"{name} must be a uint8 (H, W, 3) RGB image, got {arr.dtype} {arr.shape}")
    return arr
