"""Habitat's metrics on hand-computed cases, including the edge cases that break naive implementations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mgnav.errors import InvalidInputError
from mgnav.sim.metrics import EpisodeTracker, soft_spl, spl, success


def test_success_needs_stop_and_distance_below_one_metre() -> None:
    assert success(True, 0.99) == 1.0
    assert success(True, 1.0) == 0.0
    assert success(False, 0.1) == 0.0
    assert success(True, math.inf) == 0.0


def test_spl_and_soft_spl_hand_computed() -> None:
    assert spl(1.0, 4.0, 5.0) == pytest.approx(0.8)
    assert spl(1.0, 4.0, 3.0) == pytest.approx(1.0)  # shorter than geodesic (grid discretisation): capped
    assert spl(0.0, 4.0, 4.0) == 0.0
    assert soft_spl(4.0, 1.0, 5.0) == pytest.approx(0.75 * 0.8)
    assert soft_spl(4.0, 6.0, 5.0) == 0.0  # ended farther than it started


def test_zero_start_distance_and_unreachable_goals() -> None:
    assert spl(1.0, 0.0, 0.0) == 1.0  # 0 / max(0, 0): already there, did not move
    assert spl(1.0, 0.0, 2.0) == 0.0
    assert soft_spl(0.0, 0.0, 0.0) == 1.0
    assert soft_spl(0.0, 0.5, 1.0) == 0.0
    assert spl(1.0, math.inf, 3.0) == 0.0
    assert soft_spl(math.inf, math.inf, 3.0) == 0.0
    assert soft_spl(3.0, math.inf, 3.0) == 0.0


def test_tracker_accumulates_euclidean_path_and_limits_steps() -> None:
    goal = np.array([3.0, 0.0, 0.0])
    t = EpisodeTracker(lambda p: float(np.linalg.norm(p - goal)), np.zeros(3), max_steps=3)
    t.update(np.array([1.0, 0.0, 0.0]))
    t.update(np.array([1.0, 0.0, 1.0]), collided=True)
    t.update(np.array([2.5, 0.0, 0.0]), stop=True)
    m = t.metrics()
    path = 1.0 + 1.0 + math.hypot(1.5, 1.0)
    assert m["success"] == 1.0 and m["collisions"] == 1.0
    assert m["path_length"] == pytest.approx(path)
    assert m["spl"] == pytest.approx(3.0 / path)
    assert m["soft_spl"] == pytest.approx((1 - 0.5 / 3.0) * 3.0 / path)
    assert t.done
    with pytest.raises(InvalidInputError):
        t.update(np.zeros(3))
