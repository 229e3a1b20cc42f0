"""The agent's belief as JSON. The only module of the server that reads the agent's parts (`mgnav.agent`: the
belief `agent.state`, the episode `agent.episode` with its pose tracker and last leg, the nested `agent.config`),
so that a change of the agent's layout is absorbed here. It reads public attributes only."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

ACTION_NAMES = ("stop", "move_forward", "turn_left", "turn_right")

# How the last leg is meant to end, by `LastLegConfig.name`, while no hop is being driven: the ways that only
# act at a policy stop (`depth` and `local`) or never (`none`) leave the last leg to the image-goal policy.
LAST_LEG_NAMES = {"none": "image-goal-policy", "local": "image-goal-policy", "depth": "image-goal-policy",
                  "object": "goal-object-watch", "view": "goal-view-watch"}


def _num(v: Any, digits: int = 4) -> float | None:
    if v is None:
        return None
    v = float(v)
    return round(v, digits) if math.isfinite(v) else None


def _pose(p) -> list[float] | None:
    return None if p is None else [_num(v) for v in p]


def agent_state(agent) -> dict[str, Any]:
    """Node, plan, localization confidence, last-leg mode and the rest of what the agent believes (map frame
    of the memory: x, z metres and yaw radians)."""
    s = agent.state
    tracker = agent.episode.pose  # None before the first reset
    confidence = getattr(agent.scheduler, "confidence", None)
    return {
        "node": s.current_node,
        "plan": [int(n) for n in s.path],
        "goal_node": s.goal_node,
        "goal_score": _num(s.goal_score),
        "localization_confidence": _num(confidence),
        "mode": s.mode,  # the local policy's mode: point-goal (to a node or a placed goal) or image-goal
        "last_leg": last_leg(agent),
        "goal_placed": bool(s.goal_placed),
        "goal_pose": _pose(s.goal_pose),
        "pose": _pose(s.map_pose),
        "pose_measured": bool(tracker is not None and tracker.measured),
        "localizing": tracker is not None and tracker.spin is not None,  # still turning in place for the panorama
        "relocalizations": int(s.relocalizations),
        "replans": int(s.replans),
        "blocked_edges": [[int(a), int(b)] for a, b in s.blocked],
        "detours": len(s.detours),
        "approaches": len(s.approaches),
    }


def last_leg(agent) -> str:
    """How the episode is meant to end: a hop to a recognised / placed goal, the goal-object or goal-view watch,
    or the image-goal policy alone (a last leg registered by the user: its name)."""
    ep, s = agent.episode, agent.state
    if ep.approaching:
        return "hop-to-recognised-goal"
    if s.goal_pose is not None:
        return "hop-to-placed-goal"
    if agent.config.variant == "policy-only":  # the agent never uses a last leg there
        return "image-goal-policy"
    name = agent.config.last_leg.name
    return LAST_LEG_NAMES.get(name, name)


def agent_trajectory(agent, since: int = 0) -> list[list[float]]:
    """Believed map (x, z) per step, from step index `since` on."""
    return [[round(float(x), 3), round(float(z), 3)] for x, z in agent.state.trajectory[since:]]


def agent_waypoints(agent) -> list[list[float]]:
    """The local policy's last chosen trajectory in the robot frame ((forward, left) metres); empty while the
    agent is turning in place to localize or has not called the policy yet."""
    w = agent.episode.waypoints
    if w is None:
        return []
    return np.round(np.asarray(w, dtype=np.float64).reshape(-1, 2), 4).tolist()
