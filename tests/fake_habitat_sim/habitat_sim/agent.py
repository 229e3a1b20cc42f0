"""habitat_sim.agent: AgentConfiguration, ActionSpec, ActuationSpec, AgentState (fields as habitat-sim's)."""

from __future__ import annotations

from typing import Any

import numpy as np


class ActuationSpec:
    def __init__(self, amount: float, constraint: float | None = None) -> None:
        self.amount = amount
        self.constraint = constraint


class ActionSpec:
    def __init__(self, name: str, actuation: ActuationSpec | None = None) -> None:
        self.name = name
        self.actuation = actuation


def _default_action_space() -> dict[str, ActionSpec]:
    return {"move_forward": ActionSpec("move_forward", ActuationSpec(amount=0.25)),
            "turn_left": ActionSpec("turn_left", ActuationSpec(amount=10.0)),
            "turn_right": ActionSpec("turn_right", ActuationSpec(amount=10.0))}


class AgentConfiguration:
    def __init__(self, height: float = 1.5, radius: float = 0.1, sensor_specifications: list | None = None,
                 action_space: dict[Any, ActionSpec] | None = None, body_type: str = "cylinder") -> None:
        self.height, self.radius, self.body_type = height, radius, body_type
        self.sensor_specifications = list(sensor_specifications or [])
        self.action_space = action_space if action_space is not None else _default_action_space()


class AgentState:
    """position (3,), rotation: a quaternion (w, x, y, z attributes) or [x, y, z, w] coefficients."""

    def __init__(self, position: Any = None, rotation: Any = None, sensor_states: dict | None = None) -> None:
        from habitat_sim.utils.common import quat_from_coeffs

        self.position = np.zeros(3) if position is None else position
        self.rotation = quat_from_coeffs([0.0, 0.0, 0.0, 1.0]) if rotation is None else rotation
        self.sensor_states = sensor_states or {}
