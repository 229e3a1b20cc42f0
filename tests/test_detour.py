"""Local detours: the way around known points keeps its clearance, finds gaps, and says when there is none."""

import numpy as np
import pytest

from mgnav.detour import DetourConfig, plan_detour, subgoal
from mgnav.errors import InvalidInputError


def _segment(a, b, step=0.05):
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = int(np.ceil(np.linalg.norm(b - a) / step)) + 1
    return a + np.linspace(0, 1, n)[:, None] * (b - a)


def _clearance(way, points, step=0.02):
    """Smallest distance from any point along the polyline to the known points."""
    samples = np.concatenate([_segment(p, q, step) for p, q in zip(way[:-1], way[1:])])
    return np.min(np.linalg.norm(samples[:, None] - points[None], axis=-1))


def test_the_way_goes_round_an_obstacle_keeping_its_clearance():
    box = np.concatenate([_segment((1.0, -0.4), (1.0, 0.4)), _segment((1.4, -0.4), (1.4, 0.4))])
    way = plan_detour(box, (0.0, 0.0), (2.5, 0.0))
    assert way is not None
    np.testing.assert_allclose(way[0], (0.0, 0.0), atol=1e-6)
    np.testing.assert_allclose(way[-1], (2.5, 0.0), atol=1e-6)
    # DetourConfig.clearance less half a cell: the grid rounds distances to cell centres
    assert _clearance(way, box) >= DetourConfig().clearance - DetourConfig().cell / 2
    assert np.abs(way[:, 1]).max() > 0.4, "the straight line crosses the box: the way must leave it"


def test_the_way_finds_the_only_gap_in_a_wall():
    wall = np.concatenate([_segment((1.0, -3.0), (1.0, 0.9)), _segment((1.0, 1.7), (1.0, 4.0))])
    way = plan_detour(wall, (0.0, 0.0), (2.0, 0.0), DetourConfig(margin=3.0))
    assert way is not None
    crossing = [p + (q - p) * (1.0 - p[0]) / (q[0] - p[0]) for p, q in zip(way[:-1], way[1:]) if p[0] < 1.0 <= q[0]]
    assert len(crossing) == 1 and 0.9 < crossing[0][1] < 1.7, "the wall is crossed through its gap"


def test_no_way_when_the_target_is_walled_in():
    ring = np.stack([2.0 + 0.6 * np.cos(t := np.linspace(0, 2 * np.pi, 80)), 0.6 * np.sin(t)], axis=1)
    assert plan_detour(ring, (0.0, 0.0), (2.0, 0.0)) is None


def test_an_agent_pressed_against_the_obstacle_still_gets_a_way():
    box = _segment((0.1, -0.5), (0.1, 0.5))  # 10 cm ahead: inside the clearance
    way = plan_detour(box, (0.0, 0.0), (1.5, 0.0))
    assert way is not None and len(way) >= 3


def test_nothing_known_is_a_straight_way():
    np.testing.assert_allclose(plan_detour(np.zeros((0, 2)), (0, 0), (1, 1)), [[0, 0], [1, 1]])


def test_the_subgoal_is_ahead_of_the_agent_on_the_way():
    way = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    np.testing.assert_allclose(subgoal(way, (0.0, 0.0), 0.5), (0.5, 0.0))
    np.testing.assert_allclose(subgoal(way, (0.8, 0.1), 0.5), (1.0, 0.3))  # from its nearest point, round the corner
    np.testing.assert_allclose(subgoal(way, (1.0, 0.9), 0.5), (1.0, 1.0))  # the end, when the rest is shorter


@pytest.mark.parametrize("here", [(np.nan, 0.0), (0.0, 0.0, 0.0), "here"])
def test_bad_positions_are_refused(here):
    with pytest.raises(InvalidInputError, match="here"):
        plan_detour(np.zeros((0, 2)), here, (1.0, 0.0))


def test_a_narrow_gap_is_taken_at_the_smaller_clearance_only():
    # 0.45 m: shut for 2 x 0.25 m of clearance, open for 2 x 0.19 m
    wall = np.concatenate([_segment((1.0, -3.0), (1.0, 0.9)), _segment((1.0, 1.35), (1.0, 4.0))])
    way = plan_detour(wall, (0.0, 0.0), (2.0, 0.0), DetourConfig(margin=3.0))
    assert way is not None and _clearance(way, wall) >= DetourConfig().min_clearance - DetourConfig().cell / 2
    assert plan_detour(wall, (0.0, 0.0), (2.0, 0.0), DetourConfig(margin=3.0, min_clearance=0.25)) is None
