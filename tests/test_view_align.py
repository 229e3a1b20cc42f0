"""Aligning the goal view against the current RGB-D view: where the goal camera is, seen from here."""

import math

import numpy as np
import pytest

from mgnav import frames
from mgnav.errors import InvalidInputError
from mgnav.sim import World, generate_scene
from mgnav.view_align import GoalViewAligner, GoalViewWatch, ViewAlignment

HFOV = 90.0


@pytest.fixture(scope="module")
def world():
    w = World(generate_scene(1003), resolution=96)
    yield w
    w.close()


def _view(world, pose):
    return world.render(np.array([pose[0], 0.0, pose[1]]), pose[2])


def _pairs(world, rng, n):
    """(goal pose, current pose 0.8-2 m behind it, turned by up to 20 degrees, the view from there): both
    navigable, and nothing between them."""
    while n:
        p = world.sample_navigable(rng, min_clearance=0.3)
        goal = (float(p[0]), float(p[2]), float(rng.uniform(-math.pi, math.pi)))
        here = frames.compose(goal, (-rng.uniform(0.8, 2.0), rng.uniform(-0.3, 0.3), math.radians(rng.uniform(-20, 20))))
        if not world.is_navigable(np.array([here[0], 0.0, here[1]])):
            continue
        forward, left, _ = frames.relative(here, goal)
        view = _view(world, here)
        depth = view["depth"][..., 0]
        side = depth.shape[1]
        column = int(side / 2 - (side / 2) * left / forward)  # hfov 90: focal = half the width
        if depth[side // 2, column] > forward + 0.3:
            n -= 1
            yield goal, here, view


def test_the_goal_camera_is_found_from_behind_it(world):
    rng = np.random.default_rng(0)
    found = 0
    for goal, here, o in _pairs(world, rng, 6):
        g = _view(world, goal)
        alignment = GoalViewAligner(g["rgb"], g["depth"], HFOV).align(o["rgb"], o["depth"])
        estimate = frames.compose(here, alignment.pose)
        if math.dist(estimate[:2], goal[:2]) < 0.35 and abs(frames.wrap_angle(estimate[2] - goal[2])) < math.radians(8):
            found += 1
            assert 0 < alignment.score <= alignment.overlap <= 1
    assert found >= 4  # bare walls seen close up may stay ambiguous


def test_a_view_that_does_not_see_the_goal_scores_lower(world):
    rng = np.random.default_rng(1)
    wins = 0
    for goal, here, facing in _pairs(world, rng, 4):
        g = _view(world, goal)
        aligner = GoalViewAligner(g["rgb"], g["depth"], HFOV)
        away = _view(world, (here[0], here[1], here[2] + math.pi))
        wins += aligner.align(facing["rgb"], facing["depth"]).score > aligner.align(away["rgb"], away["depth"]).score
    assert wins >= 3


class ScriptedAligner:
    """Stands in for the aligner: returns the given alignments in turn (None: too few pixels)."""

    def __init__(self, *alignments):
        self.alignments = list(alignments)

    def align(self, rgb, depth):
        return self.alignments.pop(0)


def test_a_goal_needs_two_confident_alignments_that_agree():
    def seen(forward, score):
        return ViewAlignment(forward, 0.0, 0.0, score, 1.0)

    watch = GoalViewWatch(ScriptedAligner(seen(2.0, 0.9), seen(2.0, 0.3), None, seen(3.5, 0.9), seen(3.3, 0.8)),
                          min_score=0.6, confirm_radius=0.5)
    here = (1.0, 1.0, 0.0)  # heading 0 looks along -z
    assert watch.update(None, None, here) is None  # confident, but alone
    assert watch.update(None, None, here) is None  # agrees, but not confident
    assert watch.update(None, None, here) is None  # nothing to align
    assert watch.update(None, None, here) is None  # confident, 1.5 m from the first: a new guess
    goal = watch.update(None, None, here)  # confident and within 0.5 m of the last guess
    assert goal == pytest.approx((1.0, 1.0 - 3.3, 0.0))
    assert [round(row[3], 1) for row in watch.log] == [0.9, 0.3, 0.9, 0.8]


def test_a_goal_image_without_texture_gives_no_alignment():
    flat = np.full((64, 64, 3), 128, np.uint8)
    aligner = GoalViewAligner(flat, np.full((64, 64), 2.0, np.float32), HFOV)
    assert aligner.points == 0 and aligner.align(flat, np.full((64, 64, 1), 2.0, np.float32)) is None


def test_bad_input_is_refused():
    rgb = np.zeros((64, 64, 3), np.uint8)
    depth = np.ones((64, 64), np.float32)
    with pytest.raises(InvalidInputError, match="goal_rgb"):
        GoalViewAligner(rgb[..., 0], depth, HFOV)
    with pytest.raises(InvalidInputError, match="goal_depth"):
        GoalViewAligner(rgb, np.ones((64, 64, 3), np.float32), HFOV)
    with pytest.raises(InvalidInputError, match="hfov_deg"):
        GoalViewAligner(rgb, depth, 0.0)
    bad = depth.copy()
    bad[3, 3] = np.nan
    with pytest.raises(InvalidInputError, match="non-finite"):
        GoalViewAligner(rgb, bad, HFOV)
