"""The scan matcher's seed scoring in the Rust core gives the numpy reference's scores bit for bit (the global
search ranks seeds by them), and the likelihood table equals the exp the reference took per point."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mgnav import _core
from mgnav.errors import InvalidInputError
from mgnav.scan_match import ScanLocalizer, build_scan_map, floor_scan
from mgnav.sim import World, generate_scene


@pytest.fixture(scope="module")
def localizer_and_scan():
    world = World(generate_scene(1002), resolution=64)
    rng = np.random.default_rng(4)
    poses = [(world.sample_navigable(rng), rng.uniform(-math.pi, math.pi)) for _ in range(24)]
    depths = [world.render(p, y)["depth"] for p, y in poses]
    scan_map = build_scan_map(depths, [(p[0], p[2], y) for p, y in poses])
    loc = ScanLocalizer(scan_map, np.array([[p[0], p[2]] for p, _ in poses]))
    scan = floor_scan(depths[0], loc.config)
    world.close()
    return loc, scan


def _rotated(scan: np.ndarray, yaws: int) -> np.ndarray:
    a = 2 * math.pi * np.arange(yaws) / yaws
    fv = np.stack([-np.sin(a), -np.cos(a)], 1)
    lv = np.stack([-np.cos(a), np.sin(a)], 1)
    return scan[None, :, :1] * fv[:, None, :] + scan[None, :, 1:2] * lv[:, None, :]


def test_rust_seed_scores_are_the_numpy_scores_bit_for_bit(localizer_and_scan):
    loc, scan = localizer_and_scan
    rotated = _rotated(scan[:300], 36)
    seeds = np.concatenate([loc.seeds, loc.seeds[:5] + 40.0])  # some far off the raster: clamped to its edge
    fast, ref = loc.score_seeds(seeds, rotated), loc.score_seeds_numpy(seeds, rotated)
    assert fast.shape == (len(seeds) * 36,)
    assert np.array_equal(fast, ref)
    # the per-map likelihood table is the exp the scorer used to take per point
    idx = np.floor((seeds[:7, None, None, :] + rotated[None] - loc.origin) / loc.config.map_cell).astype(int)
    ix = np.clip(idx[..., 0], 0, loc.field.shape[0] - 1)
    iz = np.clip(idx[..., 1], 0, loc.field.shape[1] - 1)
    old = np.exp(-0.5 * (loc.field[ix, iz] / loc.config.sigma) ** 2).mean(-1).reshape(-1)
    assert np.array_equal(old, ref[: 7 * 36])


def test_rust_seed_scoring_refuses_bad_input(localizer_and_scan):
    loc, scan = localizer_and_scan
    rotated = _rotated(scan[:50], 4)
    with pytest.raises(InvalidInputError, match="seeds must be"):
        _core.score_scan_seeds(loc.likelihood, (0.0, 0.0), 0.05, np.zeros((3, 3)), rotated)
    with pytest.raises(InvalidInputError, match="cell size"):
        _core.score_scan_seeds(loc.likelihood, (0.0, 0.0), 0.0, np.zeros((3, 2)), rotated)
