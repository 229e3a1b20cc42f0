"""The policy's expert drives `mgnav.sim.World` (no simulator of its own), and expert data and policy-eval
draw their episodes from one sampler."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mgnav.lab.sim_expert import EXPERT_MARGIN, WorldExpert, path_length, sample_start_goal
from mgnav.sim.generate import generate_scene
from mgnav.sim.world import MOVE_FORWARD, TURN_LEFT, AgentState, World


@pytest.fixture(scope="module")
def expert():
    world = World(generate_scene(3))
    yield WorldExpert(world)
    world.close()


def test_the_expert_renders_and_moves_with_the_world(expert):
    world = expert.world
    rng = np.random.default_rng(0)
    x, z = expert.random_free_point(rng)
    rgb, depth = expert.render(x, z, 0.4)
    direct = world.render(np.array([x, 0.0, z]), 0.4)
    assert np.array_equal(rgb, direct["rgb"]) and np.array_equal(depth, direct["depth"])
    for action in (MOVE_FORWARD, TURN_LEFT, MOVE_FORWARD):
        state, hit = world.step_action(AgentState(np.array([x, 0.0, z]), 0.4), action)
        assert expert.step(x, z, 0.4, action) == (state.position[0], state.position[2], state.yaw, hit)


def test_free_points_are_navigable_and_paths_keep_the_margin(expert):
    rng = np.random.default_rng(1)
    for _ in range(20):
        p = expert.random_free_point(rng)
        assert expert.world.is_navigable(np.array([p[0], 0.0, p[1]])) and expert.is_free(p)
    drawn = sample_start_goal(expert, rng, 1.0, 3.0)
    assert drawn is not None and 1.0 <= drawn.length <= 3.0 and drawn.length == path_length(drawn.path)
    dense = np.concatenate([np.linspace(a, b, 10) for a, b in zip(drawn.path[:-1], drawn.path[1:])])
    # cell centres: the clearance field is exact to half a cell diagonal
    assert expert.clearance(dense).min() >= expert.agent_radius + EXPERT_MARGIN - 0.05 * math.sqrt(2)
    assert expert.geodesic(drawn.start, drawn.goal) <= drawn.length + 0.1  # the World's grid is less inflated


def test_one_sampler_gives_the_same_episodes_to_anyone_with_the_same_seed(expert):
    a = sample_start_goal(expert, np.random.default_rng([0, 5]), 1.0, 3.0)
    b = sample_start_goal(expert, np.random.default_rng([0, 5]), 1.0, 3.0)
    assert np.array_equal(a.start, b.start) and np.array_equal(a.path, b.path)
    assert sample_start_goal(expert, np.random.default_rng(0), 80.0, tries=5) is None
