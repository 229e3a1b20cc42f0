"""Obstacle-aware control: depth back-projection, trajectory checks, selection and discrete tracking."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mgnav.errors import InvalidInputError
from mgnav.policy import waypoints_to_action, waypoints_to_velocity
from mgnav.policy.critic import (
    SelectionConfig,
    check_trajectories,
    check_trajectories_numpy,
    depth_to_points,
    robot_to_local_xyz,
    select_sample,
)
from mgnav.lab.policy_data import arc_trajectory
from mgnav.policy.tracking import MOVE_FORWARD, TURN_LEFT, TURN_RIGHT


def wall_depth(distance: float, size: int = 64) -> np.ndarray:
    """Z-depth image of a wall facing the camera `distance` metres ahead (floor rows too, which must drop)."""
    d = np.full((size, size, 1), distance, np.float32)
    f = (size / 2) / math.tan(math.radians(45))
    rows = np.arange(size)
    v = (rows + 0.5 - size / 2) / f
    floor = np.where(v > 0, 0.88 / np.maximum(v, 1e-6), np.inf)  # depth at which the ray meets the floor
    d[:, :, 0] = np.minimum(d[:, :, 0], floor[:, None])
    return d


def test_back_projection_puts_a_wall_ahead_and_drops_the_floor():
    pts = depth_to_points(wall_depth(1.5), stride=1)
    assert len(pts) > 0
    np.testing.assert_allclose(pts[:, 2], -1.5, atol=1e-5)  # all points on the wall plane, ahead (-z)
    assert pts[:, 1].min() > 0.05 and pts[:, 1].max() < 0.99
    assert np.abs(pts[:, 0]).max() <= 1.5 + 1e-4  # 90 degree field of view


def test_straight_trajectory_into_a_wall_is_rejected():
    pts = depth_to_points(wall_depth(1.0))
    straight = arc_trajectory(0.0, 0.25, 8)
    left_turn = arc_trajectory(3.0, 0.15, 8)
    samples = np.stack([straight, left_turn]).astype(np.float32)
    clearance, first = check_trajectories_numpy(pts, robot_to_local_xyz(samples), 0.18)
    assert first[0] == 3  # waypoint at 1.0 m touches the wall (0.82 m + radius); earlier ones are clear
    assert first[1] == -1 and clearance[1] > 0
    # Same answer from whichever implementation `check_trajectories` dispatches to.
    c2, f2 = check_trajectories(pts, robot_to_local_xyz(samples), 0.18)
    np.testing.assert_array_equal(f2, first)
    np.testing.assert_allclose(c2, clearance, atol=0.02)
    best, scores, colliding = select_sample(samples, np.array([5.0, 0.0]), pts, goal_fl=None)
    assert best == 1 and colliding.tolist() == [True, False] and scores[0] == -np.inf


def test_point_goal_progress_breaks_ties_toward_the_goal():
    right = arc_trajectory(-1.0, 0.25, 8)
    left = arc_trajectory(1.0, 0.25, 8)
    samples = np.stack([right, left]).astype(np.float32)
    best, _, _ = select_sample(samples, np.zeros(2), None, goal_fl=np.array([1.0, 1.5]))
    assert best == 1


@pytest.mark.parametrize(
    "waypoints, action",
    [
        ([[0.25, 0.0], [0.5, 0.0]], MOVE_FORWARD),
        ([[0.25, 0.05], [0.5, 0.1]], MOVE_FORWARD),  # 11 degrees: within the threshold
        ([[0.2, 0.2], [0.4, 0.4]], TURN_LEFT),
        ([[0.0, -0.3], [0.0, -0.6]], TURN_RIGHT),
        ([[-0.3, 0.01]], TURN_LEFT),  # behind: turn (either way) rather than walk on
        ([[0.05, 0.0], [0.1, 0.0], [0.4, 0.3]], TURN_LEFT),  # aims past the lookahead, at the first far waypoint
        ([[0.0, 0.0], [0.0, 0.0]], TURN_LEFT),  # no direction: rotate to look for one
    ],
)
def test_waypoints_to_action(waypoints, action):
    assert waypoints_to_action(np.array(waypoints)) == action


def test_continuous_form_and_bad_input():
    v, w = waypoints_to_velocity(np.array([[0.5, 0.0]]))
    assert v > 0 and w == 0
    v, w = waypoints_to_velocity(np.array([[0.3, 0.3]]))
    assert w > 0
    with pytest.raises(InvalidInputError, match="\\(W, 2\\)"):
        waypoints_to_action(np.zeros(3))
    with pytest.raises(InvalidInputError, match="NaN"):
        waypoints_to_action(np.array([[np.nan, 0.0]]))


def test_the_check_reads_the_body_height_a_taller_robot_hits_a_shelf_above_the_built_in_one():
    shelf = np.array([[0.0, 1.1, -1.0]], np.float32)  # above the built-in robot's 0.88 m, below a 1.41 m one
    straight = robot_to_local_xyz(arc_trajectory(0.0, 0.25, 8)[None].astype(np.float32))
    assert check_trajectories(shelf, straight, 0.18)[1][0] == -1  # the built-in body passes under it
    assert check_trajectories(shelf, straight, 0.18, height=1.41)[1][0] >= 0
    _, _, colliding = select_sample(np.stack([arc_trajectory(0.0, 0.25, 8)]).astype(np.float32), np.zeros(1), shelf,
                                    None, SelectionConfig(collision_height=1.41))
    assert colliding.tolist() == [True]
