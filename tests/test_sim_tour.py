"""Tours: every room visited, look-around at stops, folder layout, lazy loading, atomic replacement."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mgnav.sim import SceneConfig, Tour, TourConfig, World, generate_scene, record_tour


@pytest.fixture(scope="module")
def world():
    w = World(generate_scene(5, SceneConfig(min_rooms=3, max_rooms=3)), resolution=32)
    yield w
    w.close()


def test_tour_visits_every_room_and_round_trips(tmp_path, world) -> None:
    out = tmp_path / "tour"
    tour = record_tour(world, out, TourConfig(step=0.5, look_around=4), progress=False)
    assert set(tour.rooms.tolist()) >= {r.id for r in world.scene.rooms}
    assert tour.positions.shape == (len(tour), 3) and tour.rotations.shape == (len(tour), 4)
    assert np.allclose(np.linalg.norm(tour.rotations, axis=1), 1.0)
    assert all(not world.collides(p) for p in tour.positions)
    steps = np.linalg.norm(np.diff(tour.positions, axis=0), axis=1)
    assert steps.max() <= 0.5 + 1e-6  # frames are never farther apart than the step
    i = len(tour) // 2
    live = world.render(tour.positions[i], float(tour.yaws[i]))
    assert (tour.rgb(i) == live["rgb"]).all()
    assert np.abs(tour.depth(i) - live["depth"]).max() <= 0.0006  # millimetre PNG
    assert (tour.instance(i) == live["instance"]).all()
    batch = next(tour.batches(5))
    assert batch["rgb"].shape == (5, 32, 32, 3) and batch["depth"].shape == (5, 32, 32, 1)
    assert math.isclose(tour.meta["hfov"], 90.0)
    # recording again replaces the folder atomically and leaves no temporaries behind
    record_tour(world, out, TourConfig(step=0.5, look_around=2), progress=False)
    assert len(Tour.load(out)) < len(tour)
    assert [p.name for p in tmp_path.iterdir()] == ["tour"]
