"""The MG-Nav agent: `MGNavAgent(memory, encoder, policy, ...)`, `reset(goal_image, ...)`, then
`act(observation) -> action` until it returns `STOP`.

It reads only what a robot has: RGB, depth, GPS and compass. Its parts, each one job with its own config in
`AgentConfig`:

- `loop`: the dual-scale loop, memory retrieval, the scheduler and the policy calls (`LoopConfig`);
- `pose`: the map pose of the odometry origin, a panorama match at the start and tracking (`PoseConfig`);
- `progress`: arrival at nodes, stalls, detours and blocked edges (`ProgressConfig`);
- `last_leg`: the ways of ending the last leg (`none`, `depth`, `local`, `object`, `view`), one class each behind
  the `LastLeg` protocol, chosen by `LastLegConfig.name` from `LAST_LEGS` (`register_last_leg` adds one).

Everything of one episode lives in the `Episode` that `reset` makes (`agent.episode`); `agent.state` is its
`AgentState`, what the agent believes.
"""

from __future__ import annotations

from mgnav.agent.config import (
    FLAT_NAMES,
    RETRIEVAL_MODE,
    VARIANTS,
    AgentConfig,
    LastLegConfig,
    LocalMatchConfig,
    LoopConfig,
    MapPlacementConfig,
    ObjectWatchConfig,
    PoseConfig,
    ProgressConfig,
    StopCheckConfig,
    ViewWatchConfig,
)
from mgnav.agent.last_leg import LAST_LEGS, NEEDS_DEPTH, LastLeg, register_last_leg
from mgnav.agent.loop import MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT, MGNavAgent
from mgnav.agent.pose import odometry_pose
from mgnav.agent.state import AgentState, Episode

__all__ = [
    "AgentConfig",
    "AgentState",
    "Episode",
    "FLAT_NAMES",
    "LAST_LEGS",
    "LastLeg",
    "LastLegConfig",
    "LocalMatchConfig",
    "LoopConfig",
    "MGNavAgent",
    "MOVE_FORWARD",
    "MapPlacementConfig",
    "NEEDS_DEPTH",
    "ObjectWatchConfig",
    "PoseConfig",
    "ProgressConfig",
    "RETRIEVAL_MODE",
    "STOP",
    "TURN_LEFT",
    "TURN_RIGHT",
    "VARIANTS",
    "StopCheckConfig",
    "ViewWatchConfig",
    "odometry_pose",
    "register_last_leg",
]
