"""The dual-frequency scheduler: due updates, their reasons, hysteresis, bad arguments."""

from __future__ import annotations

import pytest

from mgnav.errors import InvalidInputError
from mgnav.smg import DualFrequencyScheduler, Localization


def test_periodic_updates_every_t_global_local_steps():
    s = DualFrequencyScheduler(t_global=4, t_local=2)
    assert s.tick() and s.reason == "start" and s.local_due
    s.select([3], [0.9])
    due = [s.tick() for _ in range(8)]
    # local steps on every second tick; the 4th local step after the update is the next update
    assert due == [False] * 7 + [True] and s.reason == "periodic"
    assert s.current == 3 and s.steps == 9


def test_low_confidence_and_blocked_trigger_at_once():
    s = DualFrequencyScheduler(t_global=100, confidence_threshold=0.5)
    s.tick()
    s.select([1, 2], [0.8, 0.7])
    s.report_confidence(0.6)
    assert not s.tick()
    s.report_confidence(0.4)
    assert s.tick() and s.reason == "low_confidence"
    s.report_blocked()
    assert s.tick() and s.reason == "blocked"  # the more urgent reason wins
    s.select([1], [0.8])
    assert not s.tick() and s.reason is None


def test_hysteresis_stops_flicker_between_neighbours():
    s = DualFrequencyScheduler(hysteresis=0.05)
    s.tick()
    assert s.select([7, 8], [0.70, 0.69]) == 7
    # standing still, the two neighbours swap places by a hair at every update: the node stays
    for scores in ([0.69, 0.72], [0.71, 0.70], [0.68, 0.73]):
        assert s.select([7, 8], scores) == 7
    assert s.select([7, 8], [0.60, 0.80]) == 8  # a clear winner takes over
    assert s.select([1, 2], [0.3, 0.2]) == 1  # the current node left the candidates


def test_select_localization_and_reset():
    import numpy as np

    s = DualFrequencyScheduler()
    loc = Localization(4, 0.9, np.array([4, 5]), np.array([0.9, 0.5], np.float32), np.zeros(2), np.zeros(2))
    assert s.select_localization(loc) == 4
    s.reset()
    assert s.current is None and s.steps == 0 and s.tick() and s.reason == "start"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"t_global": 0}, "t_global"), ({"t_local": -1}, "t_local"), ({"hysteresis": -0.1}, "hysteresis"),
     ({"confidence_threshold": float("nan")}, "confidence_threshold"), ({"t_global": 2.5}, "t_global")],
)
def test_bad_settings_are_rejected(kwargs, message):
    with pytest.raises(InvalidInputError, match=message):
        DualFrequencyScheduler(**kwargs)


def test_bad_selects_are_rejected():
    s = DualFrequencyScheduler()
    with pytest.raises(InvalidInputError, match="at least one candidate"):
        s.select([], [])
    with pytest.raises(InvalidInputError, match="one score per candidate"):
        s.select([1, 2], [0.5])
    with pytest.raises(InvalidInputError, match="finite"):
        s.select([1], [float("inf")])
    with pytest.raises(InvalidInputError, match="finite"):
        s.report_confidence(float("nan"))
