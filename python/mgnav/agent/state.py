"""What the agent believes (`AgentState`, exposed for pictures and logs) and everything else one episode holds
(`Episode`, made by `MGNavAgent.reset`, so nothing of an episode outlives it)."""

from __future__ import annotations

import time
from collections import defaultdict, deque
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from mgnav import frames

if TYPE_CHECKING:
    from mgnav.agent.last_leg import LastLeg
    from mgnav.agent.pose import PoseTracker
    from mgnav.agent.progress import Progress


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
    arrival_checks: list[tuple[float, ...]] = field(default_factory=list)  # (x, z, probability, goal x, goal z)
    # of the goal-view check at every checked arrival (goal: where it puts the goal camera)
    rejected: list[tuple[float, float]] = field(default_factory=list)  # (x, z) of every goal place the check rejected
    map_from_odom: tuple[float, float, float] | None = None  # map pose of the odometry origin
    map_pose: tuple[float, float, float] | None = None
    stopped_by: str | None = None  # what called STOP: "watch" (the last leg recognised the goal), "arrived" (at
    # a placed goal), "check" (the learned goal-view check) or "policy" (the image-goal policy's stop head)
    relocalizations: int = 0
    replans: int = 0
    blocked: list[tuple[int, int]] = field(default_factory=list)  # every edge this episode found blocked
    detours: list[tuple[float, float, int]] = field(default_factory=list)  # (x, z, toward node; -1: the placed
    # goal) where each detour started
    trajectory: list[tuple[float, float]] = field(default_factory=list)  # estimated map (x, z) per step


@dataclass
class Episode:
    """One episode's state: the belief, the timings, what the agent has seen, and its per-episode parts (pose,
    progress, last leg), which `MGNavAgent.reset` builds."""

    goal_rgb: np.ndarray | None = None
    state: AgentState = field(default_factory=AgentState)
    timings: defaultdict[str, float] = field(default_factory=lambda: defaultdict(float))
    recent: deque = field(default_factory=deque)  # (depth, odometry pose) of the last views
    steps: int = 0  # decisions taken (the step windows count these; a decided turn's further robot turns are not)
    waypoints: np.ndarray | None = None  # the last policy call's trajectory (reused between calls)
    waypoints_odom: tuple[float, float, float] | None = None  # the odometry pose it was planned from
    last_action: int | None = None  # what the last act() returned, and the odometry pose it was taken from
    last_odom: tuple[float, float, float] | None = None
    escape: list[int] = field(default_factory=list)  # actions still to take to leave a wall (MGNavAgent._bumped)
    escape_turn: int | None = None  # the way this run of blocked steps turns; None once a step moved
    turns_left: int = 0  # robot turns still to take of the last decided turn (MGNavAgent.turn_repeat)
    seen: tuple[int, int | None, Any] | None = None  # (step, category asked or None: all, objects of that view)
    last_cls: np.ndarray | None = None  # CLS embedding of the last described view
    approaching: bool = False  # driving a hop to a recognised goal, past the graph
    acts: int = 0  # robot steps taken (act() calls), against the embodiment's step limit
    best_sighting: tuple[float, tuple[float, float, float]] | None = None  # (probability, goal camera map pose)
    # of the view the goal-view check scored highest so far
    last_called: bool = False  # the hop of StopCheckConfig.last_call is under way
    pose: PoseTracker | None = None
    progress: Progress | None = None
    leg: LastLeg | None = None
    check: Any = None  # mgnav.perception.goal_check.GoalCheckStop, with a goal-view check
    goal_loc: Any = None  # the graph's localization of the goal image (mgnav.smg.Localization)

    def recent_views(self) -> tuple[list, list]:
        """Depths and map poses of the last views. One map-from-odometry transform for every view keeps their
        relative geometry exact (odometry)."""
        poses = [frames.compose(self.state.map_from_odom, odom) for _, odom in self.recent]
        return [d for d, _ in self.recent], poses

    @contextmanager
    def timed(self, key: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings[key] += time.perf_counter() - t0
