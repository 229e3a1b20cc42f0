"""The MG-Nav agent: the paper's dual-scale loop (sections 3.3 to 3.5).

Global scale (slow, every `T_g` steps, on a confidence drop or a blocked edge): encode the observation, localize
it on the Sparse Spatial Memory Graph by hybrid retrieval, re-estimate the map pose, and re-plan the node path
with A*. Local scale (every step): the diffusion policy drives to the next node in point-goal mode; on the last
leg it switches to image-goal mode and decides to stop by itself.

Goal placement (an addition to the paper, on when a depth model is given): the goal image's monocular depth,
flattened to a floor scan, is matched against the tour's scan map around the best goal candidates. A
confident match is the goal camera's map pose: the node nearest to it becomes the goal node and the last leg
is a point-goal hop to it, ending with a stop on arrival; otherwise the image-goal policy takes the last leg.
When the image-goal policy calls stop, the same match is tried once more against a small scan map of the agent's
own last views: the policy tends to stop as soon as the goal view fills its image, often 1-2 m short of the goal
camera, and what the agent has just seen overlaps the goal view far better than the tour's map does. A confident
match turns the stop into a short point-goal hop; otherwise the stop stands.

Goal object (`goal_object`, for InstanceImageNav, whose goal image is a close view of one object): on the last
leg the agent looks for that object in its own views (same category, object-embedding cosine) and reads its
distance from the depth sensor. Near enough, it stops; seen confidently farther away, it hops to just short of
it in point-goal mode. This replaces the policy's goal-match stop where it fires late or never.

Goal view (`goal_view`, for ImageNav, whose goal image is a view of the room from the goal camera): on the last
hops, and at every stop the policy calls, the goal image lifted to 3-D by its predicted depth is aligned against
the agent's current RGB-D view (`mgnav.view_align`). A confident alignment is the goal camera's pose seen from
here: the agent hops there in point-goal mode and stops on arrival.

The agent reads only what a robot has: RGB, depth, GPS and compass (odometry from the episode start). Node
positions live in the map frame of the tour, so the agent keeps an estimate of the map pose of its odometry
origin: at each re-localization it takes the best-matching keyframe of the localized node (whose tour pose is in
the graph) and, when a geometry model is given, the relative camera pose predicted between the observation and
that keyframe image; without one it falls back to the keyframe pose itself (error up to the node radius).
"""

from __future__ import annotations

import math
import time
from collections import defaultdict, deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mgnav import frames
from mgnav.errors import ConfigError, InvalidInputError, NoPathError
from mgnav.smg import DualFrequencyScheduler

STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2, 3

VARIANTS = ("full", "no-adapter", "keyframe-only", "object-only", "policy-only")
RETRIEVAL_MODE = {"full": "hybrid", "no-adapter": "hybrid", "keyframe-only": "keyframe", "object-only": "object"}


@dataclass
class AgentConfig:
    """Knobs of the dual-scale loop. Defaults are the ones the benchmark uses."""

    variant: str = "full"
    t_global: int = 10  # T_g: local steps between global re-localizations
    t_local: int = 1  # T_l: steps between policy calls (the chosen trajectory is reused in between)
    confidence_threshold: float = 0.35  # retrieval score below which the loop re-localizes early
    hysteresis: float = 0.03  # score margin a new node needs to replace the current one (no flicker)
    goal_min_score: float = 0.2  # below this the goal is not placed on the graph (policy-only fallback)
    arrive_radius: float = 0.45  # metres to a node centre that count as arrival
    stall_steps: int = 24  # steps without 0.25 m of progress toward the next node => edge blocked
    detour: bool = True  # before blocking an edge, plan a way around what blocks it on a local grid of the
    # tour's scan map and the agent's own last scans (mgnav.detour)
    detour_steps: int = 12  # steps without progress that start a detour (blocking then takes stall_steps more)
    detour_every: int = 4  # steps between re-plans of a detour (new views show more of the obstacle)
    image_goal_hops: int = 0  # switch to image-goal mode this many hops before the goal node
    max_correction: float = 0.3  # metres; a tracked pose further than this from the belief is rejected
    track_min_inliers: float = 0.75  # scan-match quality a drift correction needs
    pose_blend: float = 0.5  # weight of a new confident pose estimate against the current belief
    initial_spin: int = 12  # views taken turning in place at the start, for global localization (0: none)
    spin_candidates: int = 5  # candidate nodes the panorama is scan-matched against
    spin_min_inliers: float = 0.5  # panorama match quality below which the keyframe guess is used instead
    goal_candidates: int = 3  # retrieved goal nodes around which the goal image is placed
    goal_search_radius: float = 2.0  # metres around each candidate node searched for the goal camera
    map_goal_placement: bool = True  # with a depth model, place the goal image on the tour's scan map at reset
    goal_min_inliers: float = 0.6  # placement quality below which the image-goal policy takes the last leg
    goal_stop_radius: float = 0.3  # metres to the placed goal at which the agent stops
    local_goal_views: int = 30  # recent views whose scans make the map a stop is checked against
    local_goal_radius: float = 1.5  # metres around the agent searched for the goal camera at a policy stop
    local_goal_max_turn: float = 60.0  # degrees: the policy stops facing the goal view, a match must agree
    local_goal_min_range: float = 0.6  # nearer views are not matched (a small local map is far less ambiguous
    # than the tour's, so this is below the scan matcher's default for the whole map)
    local_goal_min_inliers: float = 0.7  # match quality that turns a policy stop into a hop to the matched pose
    local_goal_tries: int = 3  # policy stops per episode checked this way (later ones stand as they are)
    goal_object: bool = False  # recognise the goal image's object in the agent's own views on the last leg
    # (InstanceImageNav): stop when it is near, walk up to it when it is seen farther away
    object_min_similarity: float = 0.8  # embedding cosine a sighting needs to stop the agent
    object_stop_distance: float = 1.4  # metres (sensor depth) at which a sighted goal object stops the agent:
    # InstanceImageNav's view points lie 0.4-1.3 m from the object, and success is 1 m from any of them
    object_approach_similarity: float = 0.9  # cosine a farther sighting needs to send the agent toward it
    object_approach_range: float = 5.0  # metres; farther sightings are ignored (depth and masks are poor there)
    object_standoff: float = 1.0  # metres short of the sighted object the approach hop ends
    goal_view: bool = False  # align the goal image, lifted by its predicted depth, against the agent's own RGB-D
    # views (ImageNav, needs a depth model): a confident alignment is a hop to where the goal image was taken
    view_min_score: float = 0.6  # consistent-pixel fraction an alignment needs (mgnav.view_align)
    view_every: int = 3  # steps between alignments while watching (each costs ~0.05 s)
    view_confirm_radius: float = 0.5  # metres: a hop needs two confident alignments, at different steps, that
    # put the goal camera this close together (one alone is wrong too often where walls are bare)
    max_approaches: int = 4  # hops per episode toward a recognised goal object or view (each new sighting or
    # alignment on the way moves the current hop's end)
    watch_hops: int = 2  # watch for the goal object or view from this many hops before the goal node on
    # (InstanceImageNav, training scenes 900-905, 48 episodes: SPL 51.1 -> 57.2 at the same SR 79.2 against
    # watching on the last leg only)

    @classmethod
    def from_flat(cls, **settings) -> AgentConfig:
        """The configuration from its settings by their flat names (the ones the eval CLI sets)."""
        return cls(**settings)

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ConfigError(f"unknown variant {self.variant!r}; expected one of {', '.join(VARIANTS)}")
        for name in ("stall_steps", "detour_steps", "detour_every"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be a positive integer, got {getattr(self, name)!r}")


@dataclass
class AgentState:
    """What the agent believes; exposed for pictures and logs."""

    mode: str = "point-goal"
    path: list[int] = field(default_factory=list)  # remaining node path, next node first
    current_node: int | None = None
    goal_node: int | None = None
    goal_score: float = 0.0
    goal_pose: tuple[float, float, float] | None = None  # map pose of the goal camera, when placed
    goal_inliers: float = 0.0  # quality of that placement
    goal_placed: bool = False  # the placement was good enough to use (goal_pose may be dropped later on a stall)
    local_goals: list[tuple[float, ...]] = field(default_factory=list)  # (x, z, yaw, inliers, agent yaw, accepted
    # 1/0) of every match tried at a policy stop
    goal_object: bool = False  # the goal image's object was found (goal_object mode)
    view_alignments: list[tuple[float, ...]] = field(default_factory=list)  # (x, z, yaw, score) of the goal camera
    # from every goal-view alignment
    approaches: list[tuple[float, float, float]] = field(default_factory=list)  # (x, z, match) of every hop
    # toward a recognised goal: object-embedding cosine of a sighted object, or score of an aligned goal view
    map_from_odom: tuple[float, float, float] | None = None  # map pose of the odometry origin
    map_pose: tuple[float, float, float] | None = None
    relocalizations: int = 0
    replans: int = 0
    blocked: list[tuple[int, int]] = field(default_factory=list)  # every edge this episode found blocked
    detours: list[tuple[float, float, int]] = field(default_factory=list)  # (x, z, toward node; -1: the placed
    # goal) where each detour started
    trajectory: list[tuple[float, float]] = field(default_factory=list)  # estimated map (x, z) per step


def odometry_pose(observation: dict[str, Any]) -> tuple[float, float, float]:
    """Episode-start-frame planar pose (forward, left, yaw) from Habitat's GPS (forward, right) and compass
    (radians, counter-clockwise)."""
    gps = np.asarray(observation["gps"], dtype=np.float64).reshape(2)
    compass = float(np.asarray(observation["compass"]).reshape(-1)[0])
    if not (np.all(np.isfinite(gps)) and math.isfinite(compass)):
        raise InvalidInputError(f"gps {gps.tolist()} / compass {compass} must be finite")
    return (float(gps[0]), -float(gps[1]), compass)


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
    ) -> None:
        """`memory` is a `mgnav.memory.SceneMemory` (graph, keyframe poses and images, scan map); None only for
        the policy-only variant. `localizer` (default: a `ScanLocalizer` on the memory's scan map) gives metric
        poses: `global_pose(views)`, `track(depth, belief)` and `place_view(depth, centres, radius)`.
        `depth_model` (`mgnav.perception.depth.MonoDepth`, `predict(rgb) -> depth`) turns on goal placement."""
        self.config = config or AgentConfig()
        if self.config.variant != "policy-only" and memory is None:
            raise ConfigError(f"variant {self.config.variant!r} needs a scene memory; only 'policy-only' runs without")
        self.memory = memory
        self.graph = memory.graph if memory is not None else None
        self.encoder = encoder
        self.policy = policy
        self.segmenter = segmenter
        self.object_embedder = object_embedder
        self.depth_model = depth_model
        if localizer is None:
            from mgnav.scan_match import ScanLocalizer

            localizer = ScanLocalizer.for_memory(memory)
        self.localizer = localizer
        c = self.config
        self.scheduler = DualFrequencyScheduler(c.t_global, c.t_local, c.confidence_threshold, c.hysteresis)
        self.timings: dict[str, float] = defaultdict(float)
        self._goal_rgb: np.ndarray | None = None
        self._goal_depth: np.ndarray | None = None
        self._goal_object = None
        self._goal_view = None
        self.state = AgentState()

    # ----------------------------------------------------------------------------------------- episode
    def reset(self, goal_image: np.ndarray, goal_instances=None, start_pose=None) -> None:
        """Starts an episode toward `goal_image`. `goal_instances` are the segmenter's hints for the goal
        image (the simulator's instance buffer for the ground-truth segmenter). `start_pose`, a map-frame
        (x, z, yaw), is an oracle for ablations only; by default the agent localizes itself."""
        goal_image = _check_rgb(goal_image, "goal_image")
        self._goal_rgb = goal_image
        self.timings = defaultdict(float)
        self.state = AgentState()
        if self.graph is not None:  # blocks are episode knowledge: a new episode starts from the full graph
            for a, b in self.graph.blocked_edges:
                self.graph.unblock_edge(a, b)
        self._steps = 0
        self.scheduler.reset()
        self._progress_ref: tuple[int, float, int] | None = None  # (next node, best distance, at step)
        self._waypoints: np.ndarray | None = None
        self.policy.reset()
        self._oracle_pose = start_pose is not None
        self._pose_measured = False
        self._spin: list | None = None
        self._goal_depth = None
        self._goal_object = None
        self._goal_view = None
        self._aligned_at = -self.config.view_every  # step of the last goal-view alignment
        self._approaching = False
        self._seen: tuple | None = None  # (step, objects of that step's view)
        self._recent: deque = deque(maxlen=max(1, self.config.local_goal_views))  # (depth, odometry pose)
        self._detour: tuple[int, np.ndarray, int] | None = None  # (toward node or -1, way, planned at step)
        if start_pose is not None:
            self.state.map_from_odom = tuple(float(v) for v in start_pose)
        if self.config.variant == "policy-only":
            self.state.mode = "image-goal"
            return
        cls, objects = self._describe(goal_image, goal_instances)
        if self.config.goal_object:
            from mgnav.goal_object import GoalObject

            self._goal_object = GoalObject.from_goal_image(*self._objects(goal_image, goal_instances))
            self.state.goal_object = self._goal_object is not None
        if self.depth_model is not None:
            t0 = time.perf_counter()
            self._goal_depth = self.depth_model.predict(goal_image)
            if self.config.goal_view:
                from mgnav.policy.critic import HFOV_DEG
                from mgnav.view_align import GoalViewAligner, GoalViewWatch

                c = self.config
                aligner = GoalViewAligner(goal_image, self._goal_depth, HFOV_DEG)
                self._goal_view = GoalViewWatch(aligner, c.view_min_score, c.view_confirm_radius)
                self.state.view_alignments = self._goal_view.log
            self.timings["goal placement"] += time.perf_counter() - t0
        loc = self._localize(cls, objects)
        self.state.goal_score = float(loc.score)
        if loc.score < self.config.goal_min_score:
            # Documented fallback: a goal the graph cannot place is pursued by the policy alone.
            self.state.mode = "image-goal"
            return
        self.state.goal_node = int(loc.node)
        self._place_goal(loc)
        if not self._oracle_pose and self.config.initial_spin > 1 and self.localizer is not None:
            self._spin = []

    def act(self, observation: dict[str, Any]) -> int:
        rgb = _check_rgb(observation["rgb"], "observation['rgb']")
        odom = odometry_pose(observation)
        self._steps += 1
        self._recent.append((observation["depth"], odom))
        if self._spin is not None:
            self._spin.append((rgb, observation["depth"], odom))
            if len(self._spin) < self.config.initial_spin:
                return TURN_LEFT  # turning in place adds no path length
            self._localize_from_spin()
        local_due = True
        if self.config.variant != "policy-only":
            if self.scheduler.tick():
                self._global_update(rgb, observation["depth"], observation.get("instance"), odom)
            local_due = self.scheduler.local_due
        if self.state.map_from_odom is not None:
            self.state.map_pose = frames.compose(self.state.map_from_odom, odom)
            self.state.trajectory.append(self.state.map_pose[:2])
        if self.state.mode == "point-goal":
            self._advance_along_path()
        if self._watching():
            if self._goal_object is not None \
                    and self._watch_goal_object(rgb, observation["depth"], observation.get("instance")):
                return STOP
            if self._goal_view is not None and self._steps - self._aligned_at >= self.config.view_every:
                self._watch_goal_view(rgb, observation["depth"])
        return self._local_step(rgb, observation["depth"], local_due)

    # ----------------------------------------------------------------------------------------- global scale
    def _global_update(self, rgb: np.ndarray, depth, instance_ids, odom) -> None:
        cls, objects = self._describe(rgb, instance_ids)
        loc = self._localize(cls, objects)
        s = self.state
        s.relocalizations += 1
        node = self.scheduler.select_localization(loc)
        self.scheduler.report_confidence(float(loc.score))
        self._update_pose(depth, node, odom)
        changed = node != s.current_node
        s.current_node = node
        if s.goal_node is not None and not self._approaching and (changed or not s.path):
            self._replan()  # (a hop to a sighted goal object goes straight there, past the graph)

    def _localize_from_spin(self) -> None:
        """Global localization from the panorama of the initial spin, matched against the scan map."""
        views, self._spin = self._spin, None
        t0 = time.perf_counter()
        found = self.localizer.global_pose([(d, o) for _, d, o in views])
        self.timings["pose"] += time.perf_counter() - t0
        if found is not None and found[1] >= self.config.spin_min_inliers:
            self.state.map_from_odom, self._pose_measured = found[0], True

    def _place_goal(self, loc) -> None:
        """The goal camera's map pose from the goal image's predicted depth (see the module docstring)."""
        c = self.config
        if self._goal_depth is None or self.localizer is None or not c.map_goal_placement:
            return
        t0 = time.perf_counter()
        nodes = np.asarray(loc.candidates[: c.goal_candidates], dtype=np.int64)
        centres = self.graph.positions[nodes][:, [0, 2]]
        found = self.localizer.place_view(self._goal_depth, centres, c.goal_search_radius)
        self.timings["goal placement"] += time.perf_counter() - t0
        if found is None:
            return
        self.state.goal_inliers = float(found[1])
        if found[1] < c.goal_min_inliers:
            return
        self.state.goal_pose, self.state.goal_placed = found[0], True
        offsets = self.graph.positions[:, [0, 2]] - np.asarray(found[0][:2])
        self.state.goal_node = int(np.argmin(np.einsum("ij,ij->i", offsets, offsets)))

    def _update_pose(self, depth, node: int, odom) -> None:
        """Keeps the map pose of the odometry origin up to date at a global update.

        An oracle start pose is never overridden. Without a measured pose, the best keyframe of the localized
        node is the guess. A measured belief is refined by scan matching the current view; the result is
        blended in when it is good and close to the belief (drift is small between global updates)."""
        from mgnav.scan_match import odometry_origin

        s = self.state
        if self._oracle_pose:
            return
        if s.map_from_odom is None or not self._pose_measured:
            kf = self._best_keyframe(node)
            if kf is None:
                return
            s.map_from_odom = odometry_origin(self._keyframe_pose(kf), odom)
        if self.localizer is None:
            return
        belief = frames.compose(s.map_from_odom, odom)
        t0 = time.perf_counter()
        found = self.localizer.track(depth, belief)
        self.timings["pose"] += time.perf_counter() - t0
        if found is None or found[1] < self.config.spin_min_inliers:
            return
        origin = odometry_origin(found[0], odom)
        if not self._pose_measured:
            s.map_from_odom, self._pose_measured = origin, True
            return
        # Tracking only corrects drift: a large correction from one view is more likely a wrong match.
        if found[1] < self.config.track_min_inliers or math.dist(belief[:2], found[0][:2]) > self.config.max_correction \
                or abs(frames.wrap_angle(found[0][2] - belief[2])) > math.radians(10):
            return
        s.map_from_odom = frames.blend(s.map_from_odom, origin, self.config.pose_blend)

    def _best_keyframe(self, node: int) -> int | None:
        idx = np.flatnonzero(self.graph.keyframe_node == node)
        if idx.size == 0:
            return None
        sims = self.graph.keyframes[idx] @ self._last_cls
        return int(idx[int(np.argmax(sims))])

    def _keyframe_pose(self, kf: int) -> tuple[float, float, float]:
        x, z, yaw = (float(v) for v in self.memory.keyframe_poses[kf])
        return (x, z, yaw)

    def _replan(self) -> None:
        s = self.state
        t0 = time.perf_counter()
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
        self.timings["planning"] += time.perf_counter() - t0
        s.replans += 1
        s.path = list(path[1:]) if len(path) > 1 else []
        s.mode = "point-goal" if len(s.path) > self.config.image_goal_hops or s.goal_pose is not None else "image-goal"

    def _describe(self, rgb: np.ndarray, instance_ids):
        """CLS embedding and object rows of one image (the retrieval query)."""
        t0 = time.perf_counter()
        enc = self.encoder.encode(rgb[None])
        cls = np.asarray(enc.cls[0], dtype=np.float32)
        self.timings["encoder"] += time.perf_counter() - t0
        objects = None
        if RETRIEVAL_MODE.get(self.config.variant, "hybrid") != "keyframe":
            _, cats, embs = self._objects(rgb, instance_ids, enc.patches[0])
            if len(cats):
                objects = (cats, embs)
        self._last_cls = cls
        return cls, objects

    def _objects(self, rgb: np.ndarray, instance_ids, patches=None):
        """(instances, categories, embeddings) of the current view, computed at most once per step."""
        if self._seen is not None and self._seen[0] == self._steps:
            return self._seen[1]
        t0 = time.perf_counter()
        instances, cats, embs = [], np.zeros(0, np.int32), np.zeros((0, 1), np.float32)
        if self.segmenter is not None and self.object_embedder is not None:
            instances = self.segmenter.segment(rgb, instance_ids)
            cats, embs = self.object_embedder.embed(rgb, instances, patches=patches)
        self.timings["encoder"] += time.perf_counter() - t0
        self._seen = (self._steps, (instances, cats, embs))
        return self._seen[1]

    def _localize(self, cls, objects):
        t0 = time.perf_counter()
        loc = self.graph.localize(cls, objects=objects, mode=RETRIEVAL_MODE.get(self.config.variant, "hybrid"))
        self.timings["retrieval"] += time.perf_counter() - t0
        return loc

    # ----------------------------------------------------------------------------------------- local scale
    def _advance_along_path(self) -> None:
        s = self.state
        while s.path and s.map_pose is not None:
            target = self.graph.positions[s.path[0]]
            dist = math.dist(s.map_pose[:2], (float(target[0]), float(target[2])))
            if dist > self.config.arrive_radius:
                self._check_progress(dist)
                break
            s.current_node = s.path.pop(0)
            self._progress_ref = self._detour = None
        if not s.path and s.goal_pose is not None and s.map_pose is not None:
            self._check_progress(math.dist(s.map_pose[:2], s.goal_pose[:2]))
        if len(s.path) <= self.config.image_goal_hops and s.goal_pose is None:
            s.mode = "image-goal"

    def _check_progress(self, dist: float) -> None:
        """When the agent stops getting closer to the next node, first plans a detour to it; when that finds
        no way or stalls too, blocks the edge toward the node (on the hop to a placed goal, hands the last leg
        to the image-goal policy instead)."""
        s, c = self.state, self.config
        nxt = s.path[0] if s.path else -1  # -1: the placed goal
        if self._progress_ref is None or self._progress_ref[0] != nxt or dist < self._progress_ref[1] - 0.25:
            self._progress_ref = (nxt, dist, self._steps)
            return
        detouring = self._detour is not None and self._detour[0] == nxt
        patience = c.detour_steps if c.detour and not detouring else c.stall_steps
        if self._steps - self._progress_ref[2] < patience:
            return
        self._progress_ref = None
        if c.detour and not detouring:
            if self._plan_detour(nxt) is not None:
                s.detours.append((*s.map_pose[:2], nxt))
                return
            # An obstacle can stand on the node itself, which is only a waypoint: a way to the node after it
            # passes the place as well (evaluation scene 1001, 10 obstacles: a node between two boxes).
            if len(s.path) >= 2 and self._plan_detour(s.path[1]) is not None:
                s.current_node = s.path.pop(0)
                s.detours.append((*s.map_pose[:2], s.path[0]))
                return
        self._detour = None
        if nxt == -1:
            s.goal_pose, s.mode, self._approaching = None, "image-goal", False
            return
        if s.current_node is not None and s.current_node != nxt:
            self.graph.block_edge(s.current_node, nxt)
            s.blocked.append((s.current_node, nxt))
            self.scheduler.report_blocked()  # re-localize before trusting the new plan
        self._replan()

    def _local_step(self, rgb: np.ndarray, depth, local_due: bool) -> int:
        from mgnav.policy import waypoints_to_action

        s = self.state
        if not local_due and self._waypoints is not None:
            return waypoints_to_action(self._waypoints)  # between policy calls, keep tracking the last plan
        target = self._point_target()
        if s.mode == "point-goal" and target is not None:
            if not s.path and math.dist(s.map_pose[:2], target) <= self.config.goal_stop_radius:
                return STOP  # arrived at the placed goal
            t0 = time.perf_counter()
            goal_fl = frames.world_to_robot(s.map_pose, target)
            step = self.policy.pointgoal(rgb, depth, goal_fl.astype(np.float32))
        else:
            t0 = time.perf_counter()
            s.mode = "image-goal"
            step = self.policy.imagegoal(rgb, depth, self._goal_rgb)
        self.timings["policy"] += time.perf_counter() - t0
        self._waypoints = step.waypoints
        if s.mode == "image-goal" and step.stop:
            if (self._goal_view is not None and self._watch_goal_view(rgb, depth)) or self._place_goal_locally():
                return self._local_step(rgb, depth, True)  # drive the hop (or stop if already there)
            return STOP
        return waypoints_to_action(step.waypoints)

    def _place_goal_locally(self) -> bool:
        """At a policy stop, matches the goal image's predicted depth against the scans of the agent's last
        views (see the module docstring); a confident match becomes the placed goal. True when it did."""
        from mgnav.scan_match import MIN_MAP_POINTS, ScanLocalizer, build_scan_map

        s, c = self.state, self.config
        if self._goal_depth is None or s.map_pose is None or len(s.local_goals) >= c.local_goal_tries:
            return False
        t0 = time.perf_counter()
        points = build_scan_map(*self._recent_views())
        found = None
        if len(points) >= MIN_MAP_POINTS:
            here = np.asarray(s.map_pose[:2])
            found = ScanLocalizer(points, here[None]).place_view(self._goal_depth, here[None], c.local_goal_radius,
                                                                 c.local_goal_min_range)
        self.timings["goal placement"] += time.perf_counter() - t0
        if found is None:
            s.local_goals.append((*s.map_pose, 0.0, s.map_pose[2], 0.0))
            return False
        turn = abs(frames.wrap_angle(found[0][2] - s.map_pose[2]))
        accepted = found[1] >= c.local_goal_min_inliers and turn <= math.radians(c.local_goal_max_turn)
        s.local_goals.append((*found[0], float(found[1]), s.map_pose[2], float(accepted)))
        if accepted:
            s.goal_pose, s.mode, self._progress_ref = found[0], "point-goal", None
        return accepted

    def _watching(self) -> bool:
        s = self.state
        near_goal = s.goal_node is not None and len(s.path) <= self.config.watch_hops
        return s.mode == "image-goal" or self._approaching or near_goal

    def _watch_goal_object(self, rgb: np.ndarray, depth, instance_ids) -> bool:
        """On the last leg, looks for the goal object in the current view. True when it is near enough to stop;
        a confident sighting farther away becomes (or moves) a point-goal hop to just short of it."""
        from mgnav.policy.critic import HFOV_DEG

        c, s = self.config, self.state
        sighting = self._goal_object.find(*self._objects(rgb, instance_ids), depth, HFOV_DEG)
        if sighting is None or sighting.similarity < c.object_min_similarity:
            return False
        if sighting.distance <= c.object_stop_distance:
            return True
        if sighting.similarity < c.object_approach_similarity or sighting.distance > c.object_approach_range \
                or s.map_pose is None:
            return False
        short = np.asarray(sighting.forward_left) * (1.0 - c.object_standoff / sighting.distance)
        x, z = frames.robot_to_world(s.map_pose, short)
        self._hop_to((float(x), float(z), s.map_pose[2]), sighting.similarity)
        return False

    def _watch_goal_view(self, rgb: np.ndarray, depth) -> bool:
        """Aligns the goal view against the current one; a confirmed alignment becomes (or moves) a point-goal
        hop to where the goal image was taken. True when it did."""
        s = self.state
        if s.map_pose is None or self._aligned_at == self._steps:  # (this view has been aligned already)
            return False
        self._aligned_at = self._steps
        t0 = time.perf_counter()
        goal = self._goal_view.update(rgb, depth, s.map_pose)
        self.timings["goal placement"] += time.perf_counter() - t0
        if goal is None:
            return False
        return self._hop_to(goal, self._goal_view.log[-1][3])

    def _hop_to(self, goal: tuple[float, float, float], match: float) -> bool:
        """Sends the agent straight to a recognised goal in point-goal mode, past the graph. A new hop counts
        against `max_approaches`; during a hop, a new recognition only moves its end. True when it did."""
        s = self.state
        if not self._approaching:
            if len(s.approaches) >= self.config.max_approaches:
                return False
            self._progress_ref = self._detour = None
            s.approaches.append((float(goal[0]), float(goal[1]), float(match)))
        s.goal_pose, s.mode, self._approaching = goal, "point-goal", True
        s.path = []
        return True

    def _point_target(self) -> np.ndarray | None:
        """Map (x, z) of the next point goal: a sub-goal on the detour toward the next node, the next node, then
        the placed goal; None in image-goal mode."""
        s = self.state
        if s.map_pose is None:
            return None
        nxt = s.path[0] if s.path else -1
        target = self._node_or_goal(nxt)
        if target is None or self._detour is None or self._detour[0] != nxt:
            return target
        way = self._detour[1]
        if self._steps - self._detour[2] >= self.config.detour_every:
            way = self._plan_detour(nxt)
            if way is None:  # the way closed: follow the last one, re-planning each step, until the stall
                # rule blocks the edge
                way = self._detour[1]
        from mgnav.detour import DetourConfig, subgoal

        return subgoal(way, s.map_pose[:2], DetourConfig().lookahead)

    def _recent_views(self) -> tuple[list, list]:
        """Depths and map poses of the agent's last views. One map-from-odometry transform for every view keeps
        their relative geometry exact (odometry)."""
        poses = [frames.compose(self.state.map_from_odom, odom) for _, odom in self._recent]
        return [d for d, _ in self._recent], poses

    def _node_or_goal(self, nxt: int) -> np.ndarray | None:
        if nxt >= 0:
            return self.graph.positions[nxt][[0, 2]].astype(np.float64)
        return None if self.state.goal_pose is None else np.asarray(self.state.goal_pose[:2], dtype=np.float64)

    def _plan_detour(self, nxt: int) -> np.ndarray | None:
        """A way to the next node (or the placed goal) around the tour's scan map and the agent's own last
        scans (mgnav.detour); it becomes the current detour. None when there is none."""
        from mgnav.detour import plan_detour
        from mgnav.scan_match import scan_points

        s = self.state
        target = self._node_or_goal(nxt)
        if target is None or s.map_from_odom is None:
            return None
        t0 = time.perf_counter()
        known = [self.memory.scan_map] if self.memory is not None else []
        way = plan_detour(np.concatenate([*known, scan_points(*self._recent_views())]), s.map_pose[:2], target)
        self.timings["planning"] += time.perf_counter() - t0
        if way is not None:
            self._detour = (nxt, way, self._steps)
        return way


def _check_rgb(image, name: str) -> np.ndarray:
    arr = np.asarray(image)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.uint8:
        raise InvalidInputError(f"{name} must be a uint8 (H, W, 3) RGB image, got {arr.dtype} {arr.shape}")
    return arr
