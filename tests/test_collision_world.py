"""CollisionWorld through its Python face: geometry, agent queries, rays (against pybullet), trajectories."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from mgnav._core import CollisionWorld, check_trajectories_points
from mgnav.errors import InvalidInputError

RADIUS, HEIGHT = 0.18, 0.88


@pytest.fixture
def wall() -> CollisionWorld:
    """A wall whose face is the plane x = 1 (it spans x in [1, 2], y in [0, 2], z in [-5, 5])."""
    world = CollisionWorld()
    world.add_box(np.array([1.5, 1.0, 0.0]), np.array([0.5, 1.0, 5.0]), 0.0)
    return world


def test_ids_len_remove_and_bounds(wall: CollisionWorld) -> None:
    ids = wall.add_boxes(np.array([[5, 0.5, 5, 0.5, 0.5, 0.5, 0.3], [-5, 0.5, -5, 0.5, 0.5, 0.5, 0.0]], np.float64))
    cyl = wall.add_cylinders(np.array([[0, 1, 8, 0.5, 1.0]], np.float32))
    assert ids == [1, 2] and cyl == [3] and len(wall) == 4
    lo, hi = wall.bounds()
    assert lo.dtype == np.float32
    np.testing.assert_allclose(lo, [-5.5, 0.0, -5.5], atol=1e-5)
    np.testing.assert_allclose(hi, [5 + 0.5 * (np.cos(0.3) + np.sin(0.3)), 2.0, 8.5], atol=1e-5)  # yawed box
    wall.remove(3)
    assert len(wall) == 3
    with pytest.raises(InvalidInputError, match="unknown object id 3"):
        wall.remove(3)


def test_agent_collision_cast_and_slide(wall: CollisionWorld) -> None:
    assert not wall.agent_collides([0.0, 0.0, 0.0], RADIUS, HEIGHT)
    assert wall.agent_collides([0.9, 0.0, 0.0], RADIUS, HEIGHT)
    toi, normal = wall.cast_agent([0.0, 0.0, 0.0], [2.0, 0.0, 0.0], RADIUS, HEIGHT)
    assert toi == pytest.approx((1.0 - RADIUS) / 2.0, abs=1e-3)
    np.testing.assert_allclose(normal, [-1.0, 0.0, 0.0], atol=1e-3)
    toi, normal = wall.cast_agent([0.0, 0.0, 0.0], [-1.0, 0.0, 0.0], RADIUS, HEIGHT)
    assert toi == 1.0 and not normal.any()

    end, collided = wall.move_agent(np.zeros(3, np.float32), np.array([1.0, 0.0, 0.5]), RADIUS, HEIGHT)
    assert collided and end.dtype == np.float32
    assert 1.0 - RADIUS - 0.01 < end[0] < 1.0 - RADIUS
    assert end[2] == pytest.approx(0.5, abs=0.01)
    assert not wall.agent_collides(end, RADIUS, HEIGHT)
    # habitat-sim's allow_sliding: false stops short of the wall on the line of the motion
    stopped, collided = wall.move_agent(np.zeros(3, np.float32), np.array([1.0, 0.0, 0.5]), RADIUS, HEIGHT, slide=False)
    assert collided and 1.0 - RADIUS - 0.01 < stopped[0] < 1.0 - RADIUS
    assert stopped[2] == pytest.approx(stopped[0] / 2, abs=1e-3) and not wall.agent_collides(stopped, RADIUS, HEIGHT)
    end, collided = wall.move_agent([0.0, 0.0, 0.0], [-0.25, 0.0, 0.0], RADIUS, HEIGHT)
    assert not collided
    np.testing.assert_allclose(end, [-0.25, 0.0, 0.0])


def test_random_moves_never_end_inside() -> None:
    rng = np.random.default_rng(0)
    world = CollisionWorld()
    boxes = np.column_stack(
        [rng.uniform(-3, 3, 20), np.full(20, 0.5), rng.uniform(-3, 3, 20), rng.uniform(0.1, 0.6, (20, 3)), rng.uniform(0, 3, 20)]
    )
    world.add_boxes(boxes)
    pos = np.array([0.0, 0.0, 0.0])
    while world.agent_collides(pos, RADIUS, HEIGHT):
        pos = np.array([rng.uniform(-3, 3), 0.0, rng.uniform(-3, 3)])
    for _ in range(300):
        heading = rng.uniform(0, 2 * np.pi)
        pos, _ = world.move_agent(pos, 0.25 * np.array([np.cos(heading), 0.0, np.sin(heading)]), RADIUS, HEIGHT)
        assert not world.agent_collides(pos, RADIUS, HEIGHT)


def test_raycast_batch_hits_and_misses(wall: CollisionWorld) -> None:
    origins = np.zeros((3, 3), np.float32) + [0.0, 0.5, 0.0]
    directions = np.array([[2.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 0.0]], np.float64)
    dist, ids = wall.raycast(origins, directions, 10.0)
    assert dist.dtype == np.float32 and ids.dtype == np.int64
    np.testing.assert_allclose(dist, [1.0, 10.0, np.sqrt(2.0)], rtol=1e-5)
    np.testing.assert_array_equal(ids, [0, -1, 0])


def _pybullet_boxes(boxes: np.ndarray) -> int:
    """The same boxes in pybullet (z up): our (x, y, z) with y up maps to pybullet (x, -z, y), a right-handed
    rotation about +x, so a yaw about our +y is a rotation about pybullet's +z."""
    client = pb.connect(pb.DIRECT)
    for cx, cy, cz, hx, hy, hz, yaw in boxes:
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[hx, hz, hy], physicsClientId=client)
        pb.createMultiBody(
            baseMass=0,
            baseCollisionShapeIndex=shape,
            basePosition=[cx, -cz, cy],
            baseOrientation=pb.getQuaternionFromEuler([0, 0, yaw]),
            physicsClientId=client,
        )
    return client


def test_raycast_agrees_with_pybullet() -> None:
    rng = np.random.default_rng(1)
    n = 25
    boxes = np.column_stack(
        [rng.uniform(-4, 4, (n, 3)), rng.uniform(0.1, 0.5, (n, 3)), rng.uniform(-np.pi, np.pi, n)]
    )
    world = CollisionWorld()
    world.add_boxes(boxes)
    client = _pybullet_boxes(boxes)
    try:
        origins = rng.uniform(-5, 5, (400, 3))
        inside = np.array([world.agent_collides(o - [0, 1e-3, 0], 1e-3, 2e-3) for o in origins])
        origins = origins[~inside]
        # Aim at box centres, with noise, so that both hits and misses are plentiful.
        targets = boxes[rng.integers(0, n, len(origins)), :3] + rng.normal(scale=0.4, size=origins.shape)
        directions = targets - origins
        max_dist = 8.0
        dist, ids = world.raycast(origins, directions, max_dist)
        unit = directions / np.linalg.norm(directions, axis=1, keepdims=True)
        to_pb = lambda p: np.column_stack([p[:, 0], -p[:, 2], p[:, 1]])  # noqa: E731
        results = pb.rayTestBatch(
            to_pb(origins).tolist(), to_pb(origins + max_dist * unit).tolist(), physicsClientId=client
        )
    finally:
        pb.disconnect(client)
    pb_hit = np.array([r[0] >= 0 for r in results])
    pb_dist = np.array([r[2] * max_dist if r[0] >= 0 else max_dist for r in results])
    assert pb_hit.sum() > 50, "the scene must be hit by a fair number of rays for the test to mean anything"
    np.testing.assert_array_equal(ids >= 0, pb_hit)
    np.testing.assert_allclose(dist, pb_dist, atol=2e-3)
    # pybullet body ids are creation order, like ours.
    np.testing.assert_array_equal(ids[pb_hit], [r[0] for r, h in zip(results, pb_hit) if h])


def test_meshes_and_cylinders_are_hit() -> None:
    world = CollisionWorld()
    quad = np.array([[-1, 0, 2], [1, 0, 2], [1, 2, 2], [-1, 2, 2]], np.float32)
    mesh = world.add_mesh(quad, np.array([[0, 1, 2], [0, 2, 3]], np.uint32))
    pillar = world.add_cylinder([0.0, 1.0, -3.0], 0.5, 1.0)
    dist, ids = world.raycast([[0, 1, 0], [0, 1, 0]], [[0, 0, 1], [0, 0, -1]], 10.0)
    np.testing.assert_allclose(dist, [2.0, 2.5], rtol=1e-5)
    np.testing.assert_array_equal(ids, [mesh, pillar])
    assert world.agent_collides([0.0, 0.0, 1.9], RADIUS, HEIGHT)


def test_check_trajectories_clearance_and_first_hit(wall: CollisionWorld) -> None:
    xs = np.linspace(0.0, 1.2, 7)
    straight = np.column_stack([xs, np.zeros(7), np.zeros(7)])
    away = np.column_stack([-xs, np.zeros(7), np.zeros(7)])
    clearance, first_hit = wall.check_trajectories(np.stack([straight, away]), RADIUS, HEIGHT)
    assert clearance.dtype == np.float32 and first_hit.dtype == np.int64
    # The first waypoint whose cylinder side (x + radius) reaches the wall face x = 1 is x = 1.0.
    assert first_hit[0] == int(np.argmax(xs + RADIUS >= 1.0))
    assert clearance[0] == 0.0
    assert first_hit[1] == -1
    assert clearance[1] == pytest.approx(1.0 - RADIUS, abs=1e-4)
    empty_k = wall.check_trajectories(np.zeros((0, 5, 3)), RADIUS, HEIGHT)
    assert empty_k[0].shape == (0,)


def test_points_trajectory_check_matches_brute_force() -> None:
    rng = np.random.default_rng(2)
    points = np.column_stack([rng.uniform(-5, 5, 3000), rng.uniform(0, 1.5, 3000), rng.uniform(-5, 5, 3000)])
    trajectories = np.zeros((8, 12, 3))
    trajectories[..., 0] = rng.uniform(-4, 4, (8, 1)) + np.linspace(0, 1, 12)
    trajectories[..., 2] = rng.uniform(-4, 4, (8, 1))
    clearance, first_hit = check_trajectories_points(points, trajectories, RADIUS, height=HEIGHT, floor_clearance=0.05)
    in_span = points[(points[:, 1] >= 0.05) & (points[:, 1] <= HEIGHT)]
    planar = np.linalg.norm(trajectories[:, :, None, [0, 2]] - in_span[None, None, :, [0, 2]], axis=-1).min(-1)
    gap = planar - RADIUS
    np.testing.assert_allclose(clearance, np.maximum(gap, 0).min(1), atol=1e-5)
    expected_first = np.where((gap <= 0).any(1), (gap <= 0).argmax(1), -1)
    np.testing.assert_array_equal(first_hit, expected_first)
    # No point at the agent's height: infinitely clear.
    clearance, first_hit = check_trajectories_points(points[:, [0, 1, 2]] + [0, 10, 0], trajectories, RADIUS)
    assert np.isinf(clearance).all() and (first_hit == -1).all()


def test_occupancy_raster_layout() -> None:
    world = CollisionWorld()
    world.add_box([1.0, 0.5, -1.0], [0.23, 0.5, 0.23], 0.0)
    occ = world.occupancy((-2.0, -2.0, 2.0, 2.0), 0.1, 0.1, 0.9, 0.0)
    assert occ.dtype == np.uint8 and occ.shape == (40, 40)
    rows, cols = np.nonzero(occ)
    # Rows are z, columns are x: the box covers x in [0.77, 1.23], z in [-1.23, -0.77].
    centres_x = -2.0 + (cols + 0.5) * 0.1
    centres_z = -2.0 + (rows + 0.5) * 0.1
    assert centres_x.min() == pytest.approx(0.85) and centres_x.max() == pytest.approx(1.15)
    assert centres_z.min() == pytest.approx(-1.15) and centres_z.max() == pytest.approx(-0.85)
    inflated = world.occupancy((-2.0, -2.0, 2.0, 2.0), 0.1, 0.1, 0.9, 0.2)
    assert inflated.sum() > occ.sum() and (inflated >= occ).all()


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda w: w.add_box([0, 0], [1, 1, 1], 0.0), r"center must have shape \(3\)"),
        (lambda w: w.add_box([0, np.nan, 0], [1, 1, 1], 0.0), "center must be finite"),
        (lambda w: w.add_box([0, 0, 0], [1, -1, 1], 0.0), "half extents"),
        (lambda w: w.add_boxes(np.zeros((2, 6))), r"boxes must have shape \(N, 7\)"),
        (lambda w: w.add_cylinder([0, 0, 0], -0.5, 1.0), "cylinder radius"),
        (lambda w: w.add_mesh(np.zeros((3, 3)), np.array([[0, 1, 5]])), "index"),
        (lambda w: w.add_mesh(np.zeros((3, 3)), np.array([[0.0, 1.0, 2.0]])), "integer array"),
        (lambda w: w.agent_collides([0, 0, 0], -RADIUS, HEIGHT), "agent radius"),
        (lambda w: w.cast_agent([0, 0, 0], [np.inf, 0, 0], RADIUS, HEIGHT), "motion must be finite"),
        (lambda w: w.move_agent([0, 0, 0], [0, 0, 0], RADIUS, float("nan")), "height must be finite"),
        (lambda w: w.raycast(np.zeros((2, 3)), np.zeros((2, 3)), 5.0), "non-zero"),
        (lambda w: w.raycast(np.zeros((2, 3)), np.ones((3, 3)), 5.0), "same shape"),
        (lambda w: w.raycast(np.zeros((2, 3)), np.ones((2, 3)), -1.0), "max_dist"),
        (lambda w: w.raycast("abc", np.ones((2, 3)), 1.0), "float array"),
        (lambda w: w.check_trajectories(np.zeros((2, 3)), RADIUS, HEIGHT), r"\(K, W, 3\)"),
        (lambda w: w.occupancy((0, 0, -1, 1), 0.1, 0.0, 1.0, 0.0), "xmax > xmin"),
        (lambda w: w.occupancy((0, 0, 1, 1), 0.0, 0.0, 1.0, 0.0), "resolution"),
        (lambda w: w.remove(-1), r"id must be an integer in \[0, 4294967295\], got -1"),
        (lambda w: w.bounds(), "empty"),
    ],
)
def test_bad_input_is_named(call, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        call(CollisionWorld())


def test_points_check_bad_input() -> None:
    with pytest.raises(InvalidInputError, match="points must be finite"):
        check_trajectories_points(np.full((3, 3), np.nan), np.zeros((1, 2, 3)), RADIUS)
    with pytest.raises(InvalidInputError, match="radius"):
        check_trajectories_points(np.zeros((3, 3)), np.zeros((1, 2, 3)), 0.0)
    with pytest.raises(InvalidInputError, match="floor_clearance"):
        check_trajectories_points(np.zeros((3, 3)), np.zeros((1, 2, 3)), RADIUS, height=0.5, floor_clearance=0.6)
