"""World: rendering determinism, motion, geodesics, navigable space, obstacles, and agreement of the Rust
collision answers with pybullet's own contact queries."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pybullet as pb
import pytest

from mgnav.errors import InvalidInputError
from mgnav.sim import AgentState, SceneConfig, World, generate_scene
from mgnav.sim.world import MOVE_FORWARD, TURN_LEFT

SMALL = SceneConfig(min_rooms=3, max_rooms=4)


@pytest.fixture(scope="module")
def world():
    w = World(generate_scene(11, SMALL), resolution=64)
    yield w
    w.close()


def _hash(obs: dict) -> str:
    h = hashlib.sha256()
    for k in ("rgb", "depth", "instance"):
        h.update(np.ascontiguousarray(obs[k]).tobytes())
    return h.hexdigest()


def test_same_seed_same_images(world) -> None:
    rng = np.random.default_rng(0)
    p = world.sample_navigable(rng)
    with World(generate_scene(11, SMALL), resolution=64) as again:
        assert _hash(world.render(p, 0.3)) == _hash(again.render(p, 0.3))
    obs = world.render(p, 0.3)
    assert obs["rgb"].shape == (64, 64, 3) and obs["rgb"].dtype == np.uint8
    assert obs["depth"].shape == (64, 64, 1) and obs["depth"].dtype == np.float32
    assert obs["instance"].dtype == np.int32 and obs["instance"].min() >= -1
    assert 0.0 < obs["depth"].min() and obs["depth"].max() <= 10.0
    assert obs["rgb"].std() > 5  # textured, lit surfaces, not a flat fill


def test_instance_buffer_matches_object_in_front(world) -> None:
    """Stand in front of an object, look at it: its id covers the image centre."""
    obj = max(world.scene.objects, key=lambda o: (o.footprint_aabb()[2] - o.footprint_aabb()[0]) * (o.center[1] > 0.3))
    from mgnav.sim.episodes import object_view_points

    vps = object_view_points(world, obj.id)
    assert vps
    vp = vps[0]
    yaw = 2 * math.atan2(vp.rotation[1], vp.rotation[3])
    obs = world.render(vp.position, yaw)
    assert (obs["instance"] == obj.id).mean() > 0.01
    assert world.instance_categories[obj.id] == obj.category_id


def test_every_room_is_reachable_and_geodesic_at_least_euclidean(world) -> None:
    rows, cols = np.nonzero(world.navigable)
    xz = world.grid.to_world(np.stack([rows, cols], 1).astype(np.int64))
    for room in world.scene.rooms:
        x0, z0, x1, z1 = room.bounds
        assert ((xz[:, 0] > x0) & (xz[:, 0] < x1) & (xz[:, 1] > z0) & (xz[:, 1] < z1)).sum() > 50, room.type
    rng = np.random.default_rng(1)
    for _ in range(20):
        a, b = world.sample_navigable(rng), world.sample_navigable(rng)
        assert world.is_navigable(a) and not world.collides(a)
        g = world.geodesic(a, b)
        assert math.isfinite(g)
        assert g >= np.linalg.norm((a - b)[[0, 2]]) - 1e-4
        assert world.distance_to_goals(a, [b]) == pytest.approx(g, abs=0.1)


def test_motion_turns_moves_and_slides(world) -> None:
    rng = np.random.default_rng(2)
    s = AgentState(world.sample_navigable(rng), 0.0)
    left, _ = world.step_action(s, TURN_LEFT)
    assert left.yaw == pytest.approx(math.radians(30))
    collisions = 0
    for _ in range(60):  # walk straight: it ends against a wall, never inside one
        s, hit = world.step_action(s, MOVE_FORWARD)
        collisions += hit
        assert not world.collides(s.position)
    assert collisions > 0
    v, _ = world.step_velocity(AgentState(world.sample_navigable(rng), 0.0), 0.5, 0.2, 0.1)
    assert v.yaw == pytest.approx(0.02)
    for bad in (4, -1, 1.5, "x", None):
        with pytest.raises(InvalidInputError):
            world.step_action(s, bad)


def test_a_body_without_sliding_stops_where_a_sliding_one_slides() -> None:
    from mgnav.embodiment import DEFAULT

    scene = generate_scene(11, SMALL)
    with World(scene, resolution=64) as sliding, World(scene, resolution=64, embodiment=DEFAULT.replace(sliding=False)) as stiff:
        assert sliding.agent.sliding and not stiff.agent.sliding
        rng = np.random.default_rng(2)
        stiff_moves, sliding_moves = [], []
        for _ in range(20):  # walk straight from random poses until the stiff body meets something
            t = AgentState(stiff.sample_navigable(rng), float(rng.uniform(-math.pi, math.pi)))
            for _ in range(40):
                t, stuck = stiff.step_action(t, MOVE_FORWARD)
                if stuck:
                    break
            if stuck:  # one more step into the wall from there, by each body
                stiff_moves.append(np.linalg.norm(stiff.step_action(t, MOVE_FORWARD)[0].position - t.position))
                sliding_moves.append(np.linalg.norm(sliding.step_action(t, MOVE_FORWARD)[0].position - t.position))
        assert len(stiff_moves) >= 5 and max(stiff_moves) < 0.02
        assert max(sliding_moves) > 0.05  # a slanted contact slides on


def test_resolution_out_of_range() -> None:
    scene = generate_scene(11, SMALL)
    for bad in (0, 8, 4096):
        with pytest.raises(InvalidInputError, match="width"):
            World(scene, resolution=bad)
    with pytest.raises(InvalidInputError, match="hfov"):
        World(scene, hfov=400)


def test_obstacles_keep_goal_reachable_render_and_collide(world) -> None:
    rng = np.random.default_rng(3)
    start, goal = world.sample_navigable(rng), world.sample_navigable(rng)
    placed = world.add_obstacles(6, rng, keep_reachable=[(start, [goal])])
    assert placed > 0 and len(world.obstacles) == placed
    assert math.isfinite(world.obstacle_grid.geodesic(world.obstacle_grid.nearest_free(start[[0, 2]]), goal[[0, 2]][None]))
    part = world.obstacles[0][0]
    centre = np.array([part.center[0], 0.0, part.center[2]])
    assert world.collides(centre)
    world.clear_obstacles()
    assert not world.obstacles and world.obstacle_grid is None


def test_rust_collisions_agree_with_pybullet_contacts(world) -> None:
    """Random agent probes: the Rust agent_collides must match pybullet's getClosestPoints on the same parts."""
    cid = pb.connect(pb.DIRECT)
    try:
        parts = world.scene.walls + [p for o in world.scene.objects for p in o.parts]
        bodies = []
        for p in parts:
            if p.shape == "box":
                shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=p.half_extents, physicsClientId=cid)
                orn = (0.0, math.sin(p.yaw / 2), 0.0, math.cos(p.yaw / 2))
            else:
                shape = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=p.radius, height=2 * p.half_height, physicsClientId=cid)
                orn = (math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4))
            bodies.append(pb.createMultiBody(0, shape, -1, p.center, orn, physicsClientId=cid))
        r, h = world.agent.radius, world.agent.height
        agent_shape = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=r, height=h, physicsClientId=cid)
        agent = pb.createMultiBody(0, agent_shape, -1, (0, 0, 0), physicsClientId=cid)
        rng = np.random.default_rng(4)
        x0, z0, x1, z1 = world.scene.bounds
        agreed = checked = hits = 0
        for _ in range(150):
            pos = np.array([rng.uniform(x0, x1), rng.uniform(0.0, 0.3), rng.uniform(z0, z1)])
            pb.resetBasePositionAndOrientation(agent, (pos[0], pos[1] + h / 2, pos[2]), (math.sin(math.pi / 4), 0, 0, math.cos(math.pi / 4)), physicsClientId=cid)
            d = min((c[8] for b in bodies for c in pb.getClosestPoints(agent, b, 0.05, physicsClientId=cid)), default=1.0)
            if abs(d) < 0.01:  # grazing contact: both answers are right within the engines' margins
                continue
            checked += 1
            agreed += (d < 0) == world.collides(pos)
            hits += d < 0
        assert checked > 100 and 10 < hits < checked - 10  # both answers occur
        assert agreed == checked
    finally:
        pb.disconnect(cid)


def test_culling_never_changes_an_image() -> None:
    """Portal + frustum culling hides bodies no pixel can show: images with and without it are identical
    (TinyRenderer's culling; the rasterizer's is tested in test_sim_raster.py)."""
    scene = generate_scene(1)  # eight rooms: most of the scene is hidden from any one room
    with World(scene, resolution=32, renderer="pybullet") as w:
        rng = np.random.default_rng(5)
        poses = [(w.sample_navigable(rng), rng.uniform(-math.pi, math.pi), rng.uniform(-0.4, 0.4)) for _ in range(25)]
        culled = [w.render(p, y, pitch) for p, y, pitch in poses]
        assert w.renderer._hidden  # culling did hide something
    with World(scene, resolution=32, renderer="pybullet") as w:
        w.renderer.set_culling(False)
        for (p, y, pitch), a in zip(poses, culled):
            b = w.render(p, y, pitch)
            assert (a["rgb"] == b["rgb"]).all() and (a["instance"] == b["instance"]).all()
