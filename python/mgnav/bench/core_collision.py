"""Collision and navigation-grid rows of `mgnav bench core`, each against its baseline in the same process:

- 4,096 ray casts against a 200-box scene vs pybullet's `rayTestBatch` on the same boxes (target: faster);
- 16 trajectories x 24 waypoints against a 10,000-point cloud vs scipy's `cKDTree` (built and queried on the
  same in-span points, as ours builds its hash on every call) (target: < 200 us);
- the same trajectories against the 200-box scene vs a numpy brute force of the same closed-form distance, and
  agent shape casts / sliding moves (no baseline: pybullet exposes no cylinder sweep);
- a 400 x 400 (20 m at 5 cm) geodesic distance field vs scikit-image's `MCP_Geometric` (8-connected, so it is
  also less accurate: up to 8% above Euclidean, ours <= 3%), and the ESDF vs `scipy.ndimage.distance_transform_edt`.

Sub-millisecond cases are timed one call at a time and the best of many rounds kept: the least noisy figure on
a shared machine.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np

from mgnav._core import CollisionWorld, NavGrid, check_trajectories_points
from mgnav.bench import Row, best_of
from mgnav.embodiment import DEFAULT

RADIUS, HEIGHT, FLOOR_CLEARANCE = DEFAULT.radius, DEFAULT.height, 0.05


def scene_boxes(rng: np.random.Generator, n: int = 200, half_size: float = 10.0) -> np.ndarray:
    """`n` yawed furniture-sized boxes `[cx, cy, cz, hx, hy, hz, yaw]` in a square room."""
    return np.column_stack([
        rng.uniform(-half_size, half_size, n), rng.uniform(0.2, 1.5, n), rng.uniform(-half_size, half_size, n),
        rng.uniform(0.1, 0.6, (n, 3)), rng.uniform(-np.pi, np.pi, n),
    ])


def to_pybullet(p: np.ndarray) -> np.ndarray:
    """Habitat (y up) to pybullet (z up): a right-handed rotation about +x, (x, y, z) -> (x, -z, y)."""
    return np.column_stack([p[:, 0], -p[:, 2], p[:, 1]])


def pybullet_scene(boxes: np.ndarray) -> int:
    import pybullet as pb

    client = pb.connect(pb.DIRECT)
    for cx, cy, cz, hx, hy, hz, yaw in boxes:
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[hx, hz, hy], physicsClientId=client)
        pb.createMultiBody(0, shape, basePosition=[cx, -cz, cy],
                           baseOrientation=pb.getQuaternionFromEuler([0, 0, yaw]), physicsClientId=client)
    return client


def fan(start: np.ndarray, k: int = 16, w: int = 24, length: float = 2.0) -> np.ndarray:
    """`k` trajectories of `w` waypoints fanning out from `start` along +z, (k, w, 3)."""
    t = np.linspace(0.0, 1.0, w)
    spread = np.linspace(-1.0, 1.0, k)[:, None]
    out = np.repeat(np.asarray(start, np.float32)[None, None], k, 0).repeat(w, 1)
    out[..., 0] += spread * t
    out[..., 2] += length * t
    return out


def _micro(fn: Callable[[], object], quick: bool) -> float:
    return best_of(fn, repeat=50 if quick else 300, number=1)


def ray_rows(rng: np.random.Generator, quick: bool) -> list[Row]:
    import pybullet as pb

    boxes = scene_boxes(rng)
    world = CollisionWorld()
    world.add_boxes(boxes)
    n, max_dist = 4096, 10.0
    # Origins inside a box are left out: ours are solid (distance 0), Bullet reports the exit or nothing.
    origins = np.empty((0, 3))
    while len(origins) < n:
        more = np.column_stack([rng.uniform(-10, 10, n), rng.uniform(0.1, 1.5, n), rng.uniform(-10, 10, n)])
        inside = world.raycast(more, np.tile([0.0, 1.0, 0.0], (n, 1)), 1e-3)[1] >= 0
        origins = np.concatenate([origins, more[~inside]])[:n]
    directions = rng.normal(size=(n, 3)) * [1.0, 0.2, 1.0]
    origins32, directions32 = origins.astype(np.float32), directions.astype(np.float32)
    unit = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    # The baseline gets its inputs as ready-made lists, outside the timing.
    starts, ends = to_pybullet(origins).tolist(), to_pybullet(origins + max_dist * unit).tolist()
    client = pybullet_scene(boxes)
    try:
        dist, ids = world.raycast(origins32, directions32, max_dist)
        hits = pb.rayTestBatch(starts, ends, physicsClientId=client)
        pb_hit = np.array([h[0] >= 0 for h in hits])
        pb_dist = np.array([h[2] * max_dist if h[0] >= 0 else max_dist for h in hits])
        same_hit = pb_hit == (ids >= 0)
        both = pb_hit & (ids >= 0)
        gap_mm = 1e3 * np.abs(pb_dist - dist)[both]
        ours = best_of(lambda: world.raycast(origins32, directions32, max_dist), repeat=5 if quick else 20)
        theirs = best_of(lambda: pb.rayTestBatch(starts, ends, physicsClientId=client), repeat=5 if quick else 20)
    finally:
        pb.disconnect(client)
    return [Row("ray casts", f"{n} rays, 200 yawed boxes, {max_dist:g} m", ours, "pybullet rayTestBatch", theirs,
                "faster", f"hit/miss agree on {100 * same_hit.mean():.1f}% ({pb_hit.mean():.0%} hit); distance gap "
                f"median {np.median(gap_mm):.2f} mm, {np.mean(gap_mm > 1):.1%} over 1 mm (ours is exact, see proptest)")]


def point_cloud_rows(rng: np.random.Generator, quick: bool) -> list[Row]:
    from scipy.spatial import cKDTree

    n = 10_000
    points = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(0.0, 1.5, n), rng.uniform(0, 6, n)]).astype(np.float32)
    trajectories = fan(np.zeros(3))
    flat = trajectories.reshape(-1, 3)

    def kdtree() -> tuple[np.ndarray, np.ndarray]:
        y = points[:, 1]
        span = points[(y >= FLOOR_CLEARANCE) & (y <= HEIGHT), :][:, [0, 2]]
        gap = cKDTree(span).query(flat[:, [0, 2]])[0].reshape(trajectories.shape[:2]) - RADIUS
        hit = gap <= 0
        return np.maximum(gap, 0).min(1), np.where(hit.any(1), hit.argmax(1), -1)

    clearance, first_hit = check_trajectories_points(points, trajectories, RADIUS, HEIGHT, FLOOR_CLEARANCE)
    ref_clearance, ref_first = kdtree()
    same = bool(np.allclose(clearance, ref_clearance, atol=1e-5) and (first_hit == ref_first).all())
    ours = _micro(lambda: check_trajectories_points(points, trajectories, RADIUS, HEIGHT, FLOOR_CLEARANCE), quick)
    theirs = _micro(kdtree, quick)
    return [Row("trajectories vs point cloud", f"16 x 24 waypoints, {n} points", ours,
                "scipy cKDTree (build + query)", theirs, "< 200 us", f"same clearance and first hit: {same}")]


def numpy_prism_clearance(boxes: np.ndarray, trajectories: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Brute-force clearance of agent cylinders to yawed boxes in numpy: boxes and the agent are vertical prisms,
    so the distance splits into a floor-plan part and a height part (the same closed form as ours)."""
    p = trajectories.reshape(-1, 1, 3).astype(np.float64)
    c, h, yaw = boxes[None, :, :3], boxes[None, :, 3:6], boxes[None, :, 6]
    dx, dz = p[..., 0] - c[..., 0], p[..., 2] - c[..., 2]
    cos, sin = np.cos(yaw), np.sin(yaw)
    lx, lz = cos * dx - sin * dz, sin * dx + cos * dz
    plan = np.hypot(np.maximum(np.abs(lx) - h[..., 0], 0), np.maximum(np.abs(lz) - h[..., 2], 0)) - RADIUS
    vertical = np.maximum.reduce([c[..., 1] - h[..., 1] - (p[..., 1] + HEIGHT), p[..., 1] - (c[..., 1] + h[..., 1]),
                                  np.zeros_like(dx)])
    d = np.hypot(np.maximum(plan, 0), vertical).min(1).reshape(trajectories.shape[:2])
    hit = d <= 0
    return d.min(1), np.where(hit.any(1), hit.argmax(1), -1)


def scene_query_rows(rng: np.random.Generator, quick: bool) -> list[Row]:
    boxes = scene_boxes(rng)
    world = CollisionWorld()
    world.add_boxes(boxes)
    start = np.zeros(3, np.float32)
    while world.agent_collides(start, RADIUS, HEIGHT):
        start = np.array([rng.uniform(-10, 10), 0.0, rng.uniform(-10, 10)], np.float32)
    trajectories = fan(start)
    step = np.array([0.0, 0.0, -0.25], np.float32)
    # A 1 m motion that does run into something, for the sliding case.
    for heading in rng.uniform(0, 2 * np.pi, 1000):
        blocked = np.array([np.cos(heading), 0.0, np.sin(heading)], np.float32)
        if world.cast_agent(start, blocked, RADIUS, HEIGHT)[0] < 1.0:
            break
    clearance, first_hit = world.check_trajectories(trajectories, RADIUS, HEIGHT)
    ref_clearance, ref_first = numpy_prism_clearance(boxes, trajectories)
    same = bool(np.allclose(clearance, ref_clearance, atol=1e-4) and (first_hit == ref_first).all())
    return [
        Row("trajectories vs scene", "16 x 24 agent cylinders, 200 boxes",
            _micro(lambda: world.check_trajectories(trajectories, RADIUS, HEIGHT), quick),
            "numpy brute force (same closed form)", _micro(lambda: numpy_prism_clearance(boxes, trajectories), quick),
            "", f"same clearance and first hit: {same}"),
        Row("agent shape cast", "0.25 m step, 200 boxes",
            _micro(lambda: world.cast_agent(start, step, RADIUS, HEIGHT), quick), "-", None, "",
            "free step, incl. Python call"),
        Row("agent sliding move", "1 m into a box, 200 boxes",
            _micro(lambda: world.move_agent(start, blocked, RADIUS, HEIGHT), quick), "-", None, "",
            f"contact: {bool(world.move_agent(start, blocked, RADIUS, HEIGHT)[1])}, incl. Python call"),
        Row("occupancy raster", "20 m x 20 m at 5 cm, inflate {RADIUS} m, 200 boxes",
            best_of(lambda: world.occupancy((-10.0, -10.0, 10.0, 10.0), 0.05, FLOOR_CLEARANCE, HEIGHT, RADIUS),
                    repeat=3), "-", None, "", ""),
    ]


def walled_grid(size: int = 400) -> np.ndarray:
    """Two crossing walls with gaps in a `size` x `size` grid."""
    occupied = np.zeros((size, size), np.uint8)
    occupied[size // 4: 3 * size // 4, size // 2] = 1
    occupied[size // 2, size // 8: 7 * size // 8] = 1
    return occupied


def grid_rows(rng: np.random.Generator, quick: bool) -> list[Row]:
    from scipy.ndimage import distance_transform_edt
    from skimage.graph import MCP_Geometric

    res = 0.05
    occupied = walled_grid()
    grid = NavGrid(occupied, (0.0, 0.0), res)
    goal_cell = (20, 20)
    goal = grid.to_world(np.array([goal_cell]))
    cost = np.where(occupied > 0, np.inf, 1.0)

    def mcp() -> np.ndarray:
        m = MCP_Geometric(cost, fully_connected=True)
        costs, _ = m.find_costs([goal_cell])
        return costs * res

    ours_field, theirs_field = grid.distance_field(goal), mcp()
    both = np.isfinite(ours_field) & np.isfinite(theirs_field) & (occupied == 0)
    median_gap = float(np.median(np.abs(ours_field[both] - theirs_field[both]) / np.maximum(theirs_field[both], res)))
    repeat = 2 if quick else 5
    edt_ours, edt_theirs = grid.clearance(), distance_transform_edt(occupied == 0) * res
    return [
        Row("geodesic distance field", "400 x 400 (20 m at 5 cm), 2 walls", best_of(lambda: grid.distance_field(goal), repeat=repeat),
            "skimage MCP_Geometric", best_of(mcp, repeat=repeat), "faster",
            f"16- vs 8-neighbour: median relative difference {100 * median_gap:.1f}%"),
        Row("clearance (exact EDT)", "400 x 400", best_of(grid.clearance, repeat=repeat),
            "scipy distance_transform_edt", best_of(lambda: distance_transform_edt(occupied == 0), repeat=repeat), "",
            f"max abs difference {np.abs(edt_ours - edt_theirs).max():.1e} m"),
        Row("shortest path (taut)", "400 x 400, corner to corner", best_of(lambda: grid.shortest_path(goal[0], [19.0, 19.0]), repeat=repeat),
            "-", None, "", f"{len(grid.shortest_path(goal[0], [19.0, 19.0]))} waypoints"),
    ]


def rows(args: argparse.Namespace) -> list[Row]:
    """The collision rows for `mgnav bench core` (reads `args.quick` and, when present, `args.seed`)."""
    from tqdm import tqdm

    quick = bool(getattr(args, "quick", False))
    rng = np.random.default_rng(getattr(args, "seed", 0))
    out: list[Row] = []
    cases = [ray_rows, point_cloud_rows, scene_query_rows, grid_rows]
    for case in tqdm(cases, desc="bench collision", unit="case", disable=bool(getattr(args, "json", False))):
        out.extend(case(rng, quick))
    return out


if __name__ == "__main__":
    from mgnav.bench import add_common_arguments, report

    parser = argparse.ArgumentParser(description="collision and grid rows of `mgnav bench core`")
    add_common_arguments(parser)
    parser.add_argument("--seed", type=int, default=0)
    arguments = parser.parse_args()
    print(report(rows(arguments), as_json=arguments.json))
