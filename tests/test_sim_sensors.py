"""Episodic GPS / compass (Habitat's conventions) and odometry noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mgnav.errors import InvalidInputError
from mgnav.sim import AgentState, OdometryNoise, PoseSensors


def test_gps_is_forward_right_in_the_start_frame_and_compass_turns_left_positive() -> None:
    start = AgentState(np.array([2.0, 0.0, 3.0]), math.pi / 2)  # looking along -x
    s = PoseSensors()
    s.reset(start)
    ahead = AgentState(np.array([1.0, 0.0, 3.0]), math.pi / 2 + 0.5)  # 1 m forward, turned left 0.5 rad
    r = s.read(ahead)
    assert r["gps"] == pytest.approx([1.0, 0.0], abs=1e-6)
    assert r["compass"][0] == pytest.approx(0.5)
    right = AgentState(np.array([2.0, 0.0, 2.0]), math.pi / 2)  # -z is to the right when looking along -x
    assert s.read(right)["gps"] == pytest.approx([0.0, 1.0], abs=1e-6)


def test_odometry_noise_drifts_and_accumulates() -> None:
    start = AgentState(np.zeros(3), 0.0)
    clean, noisy = PoseSensors(), PoseSensors(OdometryNoise(0.05, 0.05), np.random.default_rng(0))
    clean.reset(start)
    noisy.reset(start)
    state = start
    errors = []
    for k in range(40):
        state = AgentState(state.position + state.forward * 0.25, state.yaw + 0.1)
        errors.append(float(np.linalg.norm(noisy.read(state)["gps"] - clean.read(state)["gps"])))
    assert errors[-1] > 0.01 and np.mean(errors[20:]) > np.mean(errors[:5])
    with pytest.raises(InvalidInputError):
        OdometryNoise(-1.0)
    with pytest.raises(InvalidInputError):
        PoseSensors().read(start)
