"""Progress along the node path: arrival at nodes, and what the agent does when it stops getting closer to the
next one. It first plans a detour (`mgnav.detour`) on a local grid of the tour's scan map and its own last
scans; when that finds no way or stalls too, it blocks the edge toward the node and re-plans on the graph (on
the hop to a placed goal it hands the last leg to the image-goal policy instead)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from mgnav.agent.config import ProgressConfig
from mgnav.agent.state import Episode
from mgnav.embodiment import DEFAULT

if TYPE_CHECKING:
    from mgnav.agent.loop import MGNavAgent

PROGRESS_M = 0.25  # metres closer to the next node that count as progress


class Progress:
    """One episode's progress toward the next node (`-1`: the placed goal) and its current detour."""

    def __init__(self, config: ProgressConfig, episode: Episode, agent: MGNavAgent) -> None:
        self.config = config
        self.episode = episode
        self.agent = agent
        self.ref: tuple[int, float, int] | None = None  # (next node, best distance, at step)
        self.detour: tuple[int, np.ndarray, int] | None = None  # (toward node or -1, way, planned at step)
        # The step counts are the built-in robot's decisions: a robot whose decided turns are finer gets the
        # extra decisions of turning round (half a full turn), so turning toward the node is not taken for a stall.
        e, repeat = getattr(agent, "embodiment", DEFAULT), getattr(agent, "turn_repeat", 1)
        self.turn_slack = max(0, math.ceil(e.turns_for(180.0) / repeat) - DEFAULT.turns_for(180.0))

    def forget(self) -> None:
        """A new target: progress and detour start over."""
        self.ref = self.detour = None

    def advance(self) -> None:
        """Pops the nodes the agent has reached and checks progress toward the next one (or the placed goal)."""
        s = self.episode.state
        graph = self.agent.graph
        while s.path and s.map_pose is not None:
            target = graph.positions[s.path[0]]
            dist = math.dist(s.map_pose[:2], (float(target[0]), float(target[2])))
            if dist > self.config.arrive_radius:
                self._check(dist)
                break
            s.current_node = s.path.pop(0)
            self.forget()
        if not s.path and s.goal_pose is not None and s.map_pose is not None:
            self._check(math.dist(s.map_pose[:2], s.goal_pose[:2]))
        if len(s.path) <= self.agent.config.loop.image_goal_hops and s.goal_pose is None:
            s.mode = "image-goal"

    def _check(self, dist: float) -> None:
        s, c, ep = self.episode.state, self.config, self.episode
        nxt = s.path[0] if s.path else -1  # -1: the placed goal
        if self.ref is None or self.ref[0] != nxt or dist < self.ref[1] - PROGRESS_M:
            self.ref = (nxt, dist, ep.steps)
            return
        detouring = self.detour is not None and self.detour[0] == nxt
        patience = (c.detour_steps if c.detour and not detouring else c.stall_steps) + self.turn_slack
        if ep.steps - self.ref[2] < patience:
            return
        self.ref = None
        if c.detour and not detouring:
            if self.plan_detour(nxt) is not None:
                s.detours.append((*s.map_pose[:2], nxt))
                return
            # An obstacle can stand on the node itself, which is only a waypoint: a way to the node after it
            # passes the place as well (evaluation scene 1001, 10 obstacles: a node between two boxes).
            if len(s.path) >= 2 and self.plan_detour(s.path[1]) is not None:
                s.current_node = s.path.pop(0)
                s.detours.append((*s.map_pose[:2], s.path[0]))
                return
        self.detour = None
        if nxt == -1:
            s.goal_pose, s.mode, ep.approaching = None, "image-goal", False
            return
        if s.current_node is not None and s.current_node != nxt:
            self.agent.graph.block_edge(s.current_node, nxt)
            s.blocked.append((s.current_node, nxt))
            self.agent.scheduler.report_blocked()  # re-localize before trusting the new plan
        self.agent.replan()

    def target(self) -> np.ndarray | None:
        """Map (x, z) of the next point goal: a sub-goal on the detour toward the next node, the next node, then
        the placed goal; None without a map pose or a goal."""
        s = self.episode.state
        if s.map_pose is None:
            return None
        nxt = s.path[0] if s.path else -1
        target = self._node_or_goal(nxt)
        if target is None or self.detour is None or self.detour[0] != nxt:
            return target
        way = self.detour[1]
        if self.episode.steps - self.detour[2] >= self.config.detour_every:
            way = self.plan_detour(nxt)
            if way is None:  # the way closed: follow the last one, re-planning each step, until the stall
                # rule blocks the edge
                way = self.detour[1]
        from mgnav.detour import DetourConfig, subgoal

        return subgoal(way, s.map_pose[:2], DetourConfig().lookahead)

    def plan_detour(self, nxt: int) -> np.ndarray | None:
        """A way to the next node (or the placed goal) around the tour's scan map and the agent's own last
        scans; it becomes the current detour. None when there is none."""
        from mgnav.detour import plan_detour
        from mgnav.scan_match import scan_points

        s = self.episode.state
        target = self._node_or_goal(nxt)
        if target is None or s.map_from_odom is None:
            return None
        memory = self.agent.memory
        with self.episode.timed("planning"):
            known = [memory.scan_map] if memory is not None else []
            points = np.concatenate([*known, scan_points(*self.episode.recent_views(), self.agent.scan_config)])
            way = plan_detour(points, s.map_pose[:2], target)
        if way is not None:
            self.detour = (nxt, way, self.episode.steps)
        return way

    def _node_or_goal(self, nxt: int) -> np.ndarray | None:
        if nxt >= 0:
            return self.agent.graph.positions[nxt][[0, 2]].astype(np.float64)
        goal = self.episode.state.goal_pose
        return None if goal is None else np.asarray(goal[:2], dtype=np.float64)
