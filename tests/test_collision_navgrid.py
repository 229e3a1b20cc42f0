"""NavGrid through its Python face: layout, geodesics (never below Euclidean), paths, ESDF, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from mgnav._core import CollisionWorld, NavGrid
from mgnav.errors import InvalidInputError, NoPathError

RES = 0.1


def walled_grid() -> NavGrid:
    """4 m x 4 m; a wall along x in [1.9, 2.1) from z = 0 to z = 3.2, a gap above."""
    occ = np.zeros((40, 40), bool)
    occ[:32, 19:21] = True
    return NavGrid(occ, (0.0, 0.0), RES)


def test_layout_round_trip() -> None:
    grid = NavGrid(np.zeros((3, 5), np.uint8), np.array([-1.0, 2.0]), 0.5)
    assert grid.shape == (3, 5) and grid.origin == (-1.0, 2.0) and grid.resolution == 0.5
    cells = grid.to_cell(np.array([[-0.9, 2.1], [1.4, 3.4], [-2.0, 2.0]]))
    assert cells.dtype == np.int64
    np.testing.assert_array_equal(cells, [[0, 0], [2, 4], [0, -2]])
    np.testing.assert_allclose(grid.to_world(np.array([[0, 0], [2, 4]])), [[-0.75, 2.25], [1.25, 3.25]])
    np.testing.assert_array_equal(grid.is_free([[-0.9, 2.1], [5.0, 5.0]]), [True, False])


def test_distance_field_never_below_euclidean_and_close_on_open_ground() -> None:
    rng = np.random.default_rng(0)
    grid = NavGrid(np.zeros((60, 60), bool), (0.0, 0.0), RES)
    goal = np.array([2.37, 3.91])
    field = grid.distance_field(goal[None])
    assert field.dtype == np.float32 and field.shape == (60, 60)
    centres = grid.to_world(np.stack(np.meshgrid(np.arange(60), np.arange(60), indexing="ij"), -1).reshape(-1, 2))
    euclid = np.linalg.norm(centres - goal, axis=1).reshape(60, 60)
    assert (field >= euclid - 1e-5).all()  # float32 rounding of the inputs only
    assert (field <= euclid * 1.03 + 1.5 * RES).all()
    starts = rng.uniform(0, 6, (20, 2))
    for s in starts:
        d = grid.geodesic(s, goal[None])
        assert np.linalg.norm(s - goal) - 1e-6 <= d <= 1.03 * np.linalg.norm(s - goal) + 2 * RES


def test_wall_detour_field_lookup_and_path() -> None:
    grid = walled_grid()
    start, goal = np.array([1.0, 0.5]), np.array([3.0, 0.5])
    d = grid.geodesic(start, goal)
    # Around the wall's end at z = 3.2: at least the two straight legs to the corner.
    corner = np.array([2.0, 3.2])
    assert d >= np.linalg.norm(corner - start) + np.linalg.norm(goal - corner) - 1e-4
    field = grid.distance_field([goal])
    assert grid.lookup(field, [start])[0] == pytest.approx(d, rel=0.03)
    assert np.isinf(field[0, 19])  # an occupied cell
    path = grid.shortest_path(start, goal)
    assert path.dtype == np.float32 and path.shape[1] == 2
    np.testing.assert_allclose(path[0], start)
    np.testing.assert_allclose(path[-1], goal)
    assert path[:, 1].max() >= 3.2
    length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    assert length <= d + 1e-4 and length >= np.linalg.norm(goal - start)
    # String pulling leaves few waypoints on this map.
    assert len(path) <= 6
    # Every leg stays in free space (dense sampling).
    for a, b in zip(path[:-1], path[1:]):
        samples = a + np.linspace(0, 1, 200)[:, None] * (b - a)
        assert grid.is_free(samples).all()


def test_unreachable_and_no_path() -> None:
    occ = np.zeros((10, 10), bool)
    occ[:, 5] = True
    grid = NavGrid(occ, (0.0, 0.0), RES)
    assert np.isinf(grid.geodesic([0.15, 0.15], [[0.85, 0.15]]))
    with pytest.raises(NoPathError, match="no free path"):
        grid.shortest_path([0.15, 0.15], [0.85, 0.15])
    # Several goals: the reachable one counts.
    assert grid.geodesic([0.15, 0.15], [[0.85, 0.15], [0.15, 0.55]]) == pytest.approx(0.4, abs=1e-5)


def test_occupied_start_snaps_to_free_space() -> None:
    grid = walled_grid()
    inside = [1.95, 0.5]
    assert not grid.is_free([inside])[0]
    snapped = grid.nearest_free(inside)
    assert grid.is_free([snapped])[0]
    assert np.linalg.norm(snapped - inside) <= 1.5 * RES
    assert np.isfinite(grid.geodesic(inside, [[1.0, 0.5]]))


def test_clearance_is_exact_edt() -> None:
    occ = np.zeros((30, 20), bool)
    occ[[3, 25], [4, 15]] = True
    grid = NavGrid(occ, (0.0, 0.0), 0.2)
    clearance = grid.clearance()
    ii, jj = np.meshgrid(np.arange(30), np.arange(20), indexing="ij")
    brute = np.minimum(np.hypot(ii - 3, jj - 4), np.hypot(ii - 25, jj - 15)) * 0.2
    np.testing.assert_allclose(clearance, brute, rtol=1e-6)
    assert np.isinf(NavGrid(np.zeros((4, 4)), (0, 0), 1.0).clearance()).all()


def test_grid_from_collision_occupancy() -> None:
    world = CollisionWorld()
    world.add_box([2.0, 0.5, 1.0], [0.1, 0.5, 1.0], 0.0)
    occ = world.occupancy((0.0, 0.0, 4.0, 4.0), RES, 0.05, 0.88, 0.18)
    grid = NavGrid(occ, (0.0, 0.0), RES)
    d = grid.geodesic([1.0, 1.0], [[3.0, 1.0]])
    assert d > 2.5  # around the inflated box end at z ~ 2.18


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: NavGrid(np.zeros((0, 4)), (0, 0), 0.1), "at least one row"),
        (lambda: NavGrid(np.zeros(4), (0, 0), 0.1), r"\(H, W\)"),
        (lambda: NavGrid(np.zeros((4, 4)), (0, 0), -0.1), "resolution"),
        (lambda: NavGrid(np.zeros((4, 4)), (0, np.nan), 0.1), "origin must be finite"),
        (lambda: NavGrid(np.full((4, 4), "x"), (0, 0), 0.1), "occupied must be a float array"),
        (lambda: walled_grid().geodesic([-1.0, 0.5], [[1.0, 1.0]]), "start .* off the grid"),
        (lambda: walled_grid().geodesic([1.0, 0.5], np.zeros((0, 2))), "at least one goal"),
        (lambda: walled_grid().distance_field([[9.0, 9.0]]), "goal .* off the grid"),
        (lambda: walled_grid().lookup(np.zeros((3, 3)), [[1.0, 1.0]]), "grid's shape"),
        (lambda: walled_grid().to_cell(np.zeros((3, 3))), r"\(N, 2\)"),
        (lambda: walled_grid().nearest_free([np.inf, 0.0]), "finite"),
        (lambda: walled_grid().shortest_path([1.0, 0.5], [50.0, 0.5]), "off the grid"),
    ],
)
def test_bad_input_is_named(call, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        call()


def test_paths_on_the_inflated_raster_keep_the_agent_clear() -> None:
    """The contract between the two halves: a path planned on `occupancy(inflate = radius + res)` keeps the
    agent's cylinder off every box all along (a point of a free cell is within res / sqrt(2) of its centre)."""
    rng = np.random.default_rng(3)
    radius, height = 0.18, 0.88
    world = CollisionWorld()
    boxes = np.column_stack([rng.uniform(0.5, 5.5, 25), np.full(25, 0.5), rng.uniform(0.5, 5.5, 25),
                             rng.uniform(0.1, 0.5, (25, 3)), rng.uniform(-np.pi, np.pi, 25)])
    world.add_boxes(boxes)
    occ = world.occupancy((0.0, 0.0, 6.0, 6.0), RES, 0.05, height, radius + RES)
    grid = NavGrid(occ, (0.0, 0.0), RES)
    free = np.argwhere(occ == 0)
    checked = 0
    for _ in range(10):
        a, b = grid.to_world(free[rng.integers(0, len(free), 2)])
        try:
            path = grid.shortest_path(a, b)
        except NoPathError:
            continue
        dense = np.concatenate([p + np.linspace(0, 1, 50)[:, None] * (q - p) for p, q in zip(path[:-1], path[1:])])
        waypoints = np.column_stack([dense[:, 0], np.zeros(len(dense)), dense[:, 1]])[None]
        clearance, first_hit = world.check_trajectories(waypoints, radius, height)
        assert first_hit[0] == -1 and clearance[0] > 0
        checked += 1
    assert checked >= 5
