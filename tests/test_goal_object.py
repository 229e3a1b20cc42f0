"""Recognising the goal object: which instance of the goal image is the goal, and what a sighting reports."""

import math

import numpy as np
import pytest

from mgnav.errors import InvalidInputError
from mgnav.goal_object import GoalObject
from mgnav.perception import Instance


def _mask(cols, rows=(10, 30), side=64):
    m = np.zeros((side, side), bool)
    m[rows[0]:rows[1], cols[0]:cols[1]] = True
    return m


def _unit(v):
    v = np.asarray(v, np.float32)
    return v / np.linalg.norm(v)


def test_the_goal_is_the_instance_across_the_centre_column():
    side_object = Instance(_mask((0, 20)), 3, 0.9)  # larger, but off to the side
    centre_object = Instance(_mask((28, 36), rows=(20, 26)), 5, 0.8)
    embs = np.stack([_unit([1, 0, 0]), _unit([0, 1, 0])])
    goal = GoalObject.from_goal_image([side_object, centre_object], np.array([3, 5]), embs)
    assert goal.category == 5 and np.allclose(goal.embedding, embs[1])
    assert GoalObject.from_goal_image([side_object], np.array([3]), embs[:1]) is None
    assert GoalObject.from_goal_image([], np.zeros(0, np.int32), np.zeros((0, 3), np.float32)) is None


def test_a_sighting_is_the_best_match_of_the_category_with_its_depth_and_bearing():
    goal = GoalObject(5, _unit([0, 1, 0]))
    left = Instance(_mask((0, 16)), 5, 0.9)  # the same category, another embedding
    right = Instance(_mask((48, 64)), 5, 0.9)  # the goal, right of the optical axis
    other = Instance(_mask((20, 40)), 2, 0.9)  # another category with the goal's embedding
    depth = np.full((64, 64), 4.0, np.float32)
    depth[right.mask] = 2.0
    embs = np.stack([_unit([1, 0.2, 0]), _unit([0.1, 1, 0]), _unit([0, 1, 0])])
    seen = goal.find([left, right, other], np.array([5, 5, 2]), embs, depth, 90.0)
    assert seen.similarity == pytest.approx(float(embs[1] @ goal.embedding))
    assert seen.distance == pytest.approx(2.0)
    forward, left_m = seen.forward_left
    assert forward == pytest.approx(2.0) and left_m < 0  # right of the robot is negative "left"
    assert math.degrees(math.atan2(-left_m, forward)) == pytest.approx(math.degrees(math.atan(24 / 32)), abs=1.0)
    assert goal.find([other], np.array([2]), embs[2:], depth, 90.0) is None  # no instance of the category
    depth[right.mask] = 0.0
    assert goal.find([right], np.array([5]), embs[1:2], depth, 90.0) is None  # no valid depth on the mask
    with pytest.raises(InvalidInputError, match="does not match"):
        goal.find([right], np.array([5]), embs[1:2], np.ones((32, 32), np.float32), 90.0)
