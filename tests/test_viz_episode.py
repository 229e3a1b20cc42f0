"""The episode picture marks where each hop to a recognised goal was first aimed, where each detour started and
where the goal-view check rejected an arrival."""

import numpy as np
import pytest

from mgnav.viz.canvas import Canvas
from mgnav.viz.episode_picture import episode_image

TRAJECTORY = [[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]]
GOALS = [[2.0, 2.0]]


def _record(approaches, detours=(), rejected=()):
    return {"scene_id": "mgnav_01000", "episode_id": "0", "success": 0.0, "spl": 0.0, "trajectory": TRAJECTORY,
            "goal_points": GOALS, "approaches": approaches, "detours": list(detours), "rejected": list(rejected)}


@pytest.mark.parametrize("key", ["approaches", "detours", "rejected"])
def test_a_hop_or_detour_is_drawn_where_it_was_aimed_or_started(key):
    at = [0.5, 1.5]  # inside the framed area, so both pictures share their frame
    without, with_mark = episode_image(_record([])), episode_image(_record(**{"approaches": [], key: [[*at, 0.9]]}))
    changed = np.argwhere(np.any(without != with_mark, axis=-1))  # (row, col)
    assert len(changed) > 10
    u, v = Canvas.around(np.array(TRAJECTORY + GOALS)).px([at])[0]
    assert np.abs(changed - [v, u]).max() <= 8


def test_a_hop_outside_the_trajectory_widens_the_frame():
    far = [[6.0, -3.0, 0.9]]
    assert episode_image(_record(far)).shape != episode_image(_record([])).shape
