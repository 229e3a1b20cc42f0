import math

import numpy as np
import pytest

from mgnav import frames
from mgnav.errors import InvalidInputError
from mgnav.scan_match import ScanConfig, ScanLocalizer, build_scan_map, floor_scan, odometry_origin, spin_odometry
from mgnav.sim import World, generate_scene


@pytest.fixture(scope="module")
def world():
    w = World(generate_scene(1002), resolution=96)
    yield w
    w.close()


def _map(world, rng, n=60):
    poses = []
    for _ in range(n):
        p = world.sample_navigable(rng)
        poses.append((p, rng.uniform(-math.pi, math.pi)))
    depths = [world.render(p, y)["depth"] for p, y in poses]
    return build_scan_map(depths, [(p[0], p[2], y) for p, y in poses]), np.array([[p[0], p[2]] for p, _ in poses])


@pytest.mark.slow
def test_global_localization_from_a_spin_recovers_the_pose(world):
    rng = np.random.default_rng(3)
    scan_map, seeds = _map(world, rng)
    loc = ScanLocalizer(scan_map, seeds)
    good = 0
    for trial in range(4):
        p, yaw0 = seeds[trial], rng.uniform(-math.pi, math.pi)
        pos = np.array([p[0], 0.0, p[1]]) + np.r_[rng.uniform(-0.3, 0.3), 0, rng.uniform(-0.3, 0.3)]
        if not world.is_navigable(pos):
            pos = np.array([p[0], 0.0, p[1]])
        views = [(world.render(pos, yaw0 + k * math.pi / 6)["depth"], (0.0, 0.0, frames.wrap_angle(k * math.pi / 6)))
                 for k in range(12)]
        (x, z, yaw), inliers = loc.global_pose(views)
        good += math.dist((x, z), pos[[0, 2]]) < 0.15 and abs(frames.wrap_angle(yaw - yaw0)) < math.radians(5)
    assert good >= 3


def test_a_noisy_spins_headings_are_measured_from_its_views(world):
    # A LoCoBot-like spin: each 30-degree turn off by a few degrees, as the odometry does not know.
    rng = np.random.default_rng(8)
    worst_odometry, worst_measured = [], []
    for trial in range(3):
        pos, yaw0 = world.sample_navigable(rng), rng.uniform(-math.pi, math.pi)
        true = yaw0 + np.concatenate([[0.0], np.cumsum(np.radians(32.0 + rng.normal(0, 3.7, 11)))])
        views = [(world.render(pos, y)["depth"], (0.0, 0.0, frames.wrap_angle(k * math.pi / 6)))
                 for k, y in enumerate(true)]
        fixed = spin_odometry(views, ScanConfig())  # the built-in robot's camera, as the world's
        assert fixed[0] == views[0] and [f[1][:2] for f in fixed] == [v[1][:2] for v in views]
        off = [[abs(frames.wrap_angle(v[1][2] - (y - yaw0))) for v, y in zip(vs, true)] for vs in (views, fixed)]
        worst_odometry.append(max(off[0]))
        worst_measured.append(max(off[1]))
    assert min(worst_odometry) > math.radians(8)
    assert max(worst_measured) < math.radians(4)


def test_a_spin_that_sees_nothing_keeps_its_odometry():
    views = [(np.zeros((32, 32), np.float32), (0.0, 0.0, frames.wrap_angle(k * math.pi / 6))) for k in range(12)]
    assert spin_odometry(views) == views


def test_tracking_refines_a_perturbed_belief(world):
    rng = np.random.default_rng(5)
    scan_map, seeds = _map(world, rng)
    loc = ScanLocalizer(scan_map, seeds)
    p, yaw = world.sample_navigable(rng), 0.3
    truth = (p[0], p[2], yaw)
    found, inliers = loc.track(world.render(p, yaw)["depth"], (p[0] + 0.15, p[2] - 0.1, yaw + 0.08))
    assert math.dist(found[:2], truth[:2]) < math.dist((0.15, 0.1), (0, 0))
    assert inliers > 0.5


def test_rust_icp_gives_the_numpy_references_poses(world):
    rng = np.random.default_rng(11)
    scan_map, seeds = _map(world, rng)
    loc = ScanLocalizer(scan_map, seeds)
    assert loc.index is not None  # the extension's ICP, not the fallback
    for _ in range(12):
        p, yaw = world.sample_navigable(rng), rng.uniform(-math.pi, math.pi)
        scan = floor_scan(world.render(p, yaw)["depth"], loc.config)
        start = (p[0] + rng.uniform(-0.3, 0.3), p[2] + rng.uniform(-0.3, 0.3), yaw + rng.uniform(-0.2, 0.2))
        (pose, inliers), (ref, ref_inliers) = loc._icp(scan, start), loc._icp_numpy(scan, start)
        # The same matches and steps; only the rounding of the sums differs.
        np.testing.assert_allclose(pose, ref, atol=1e-9)
        assert inliers == ref_inliers


def test_rust_icp_refuses_bad_input(world):
    rng = np.random.default_rng(12)
    loc = ScanLocalizer(*_map(world, rng, n=20))
    with pytest.raises(InvalidInputError, match="at least one scan point"):
        loc.index.icp(np.zeros((0, 2)), (0.0, 0.0, 0.0), 5, 0.5, 0.08)
    with pytest.raises(InvalidInputError, match="must be finite"):
        loc.index.icp(np.ones((3, 2)), (math.nan, 0.0, 0.0), 5, 0.5, 0.08)
    with pytest.raises(InvalidInputError, match="must be > 0 m"):
        loc.index.icp(np.ones((3, 2)), (0.0, 0.0, 0.0), 5, 0.0, 0.08)
    with pytest.raises(InvalidInputError, match=r"\(N, 2\)"):
        loc.index.icp(np.ones((3, 3)), (0.0, 0.0, 0.0), 5, 0.5, 0.08)


def test_odometry_origin_inverts_composition():
    origin, odom = (1.0, -2.0, 0.7), (1.5, -0.4, 2.0)
    now = frames.compose(origin, odom)
    np.testing.assert_allclose(odometry_origin(now, odom), origin, atol=1e-9)


def test_bad_input():
    with pytest.raises(InvalidInputError, match="depth must be"):
        floor_scan(np.zeros((2, 3, 4, 5)))
    with pytest.raises(InvalidInputError, match="at least 50"):
        ScanLocalizer(np.zeros((3, 2)), np.zeros((1, 2)))


def _ring(centre, radius, n=400):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.asarray(centre, float) + radius * np.stack([np.cos(t), np.sin(t)], 1)


def test_free_space_of_a_panorama_rules_out_seeing_through_walls_but_not_new_obstacles():
    room = _ring((0.0, 0.0), 2.0)
    neighbour = _ring((5.0, 0.0), 2.0)
    loc = ScanLocalizer(np.concatenate([room, neighbour]), np.zeros((1, 2)))
    pano = room.copy()  # what a 360-degree scan from the room's centre sees, in its own frame (yaw 0)
    forward, left = frames.forward_vector(0.0), frames.left_vector(0.0)
    pano_fl = np.stack([pano @ forward, pano @ left], 1)
    assert loc.free_space_agreement(pano_fl, (0.0, 0.0, 0.0), 360.0) == 1.0
    # a box the map lacks, 0.8 m away, only shortens some returns: still no contradiction
    box = np.stack([np.full(20, 0.8), np.linspace(-0.3, 0.3, 20)], 1)
    assert loc.free_space_agreement(np.concatenate([pano_fl, box]), (0.0, 0.0, 0.0), 360.0) == 1.0
    # the same panorama placed between the rooms sees through both rooms' walls
    assert loc.free_space_agreement(pano_fl, (2.5, 0.0, 0.0), 360.0) < 0.8


def test_returns_clipped_at_the_sensors_range_are_not_walls():
    from mgnav.scan_match import ScanConfig

    depth = np.full((32, 32), 5.0, np.float32)  # a 5 m sensor looking down a long hall: every return clipped
    depth[20:] = 2.0  # but the floor-level band nearer than that is real
    assert ScanConfig().max_range > 5.0 and len(floor_scan(depth)) > 0
    clipped = ScanConfig().for_camera(90.0, 0.88, max_depth=5.0)
    pts = floor_scan(depth, clipped)
    assert len(pts) > 0 and pts[:, 0].max() < 5.0 - 1e-6  # the clipped 5 m "wall" is gone, the rest kept
    assert ScanConfig().for_camera(90.0, 0.88, max_depth=10.0).max_range == ScanConfig().max_range
