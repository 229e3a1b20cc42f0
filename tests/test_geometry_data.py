"""Training pairs: pinhole geometry, overlap test, pose targets, shards - on an analytic box room."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mgnav.errors import ConfigError
from mgnav.frames import relative
from mgnav.lab.geometry_data import (
    PairConfig,
    PairShards,
    parse_seeds,
    project,
    relative_pose_target,
    scene_pairs,
    swap_pose,
    unproject,
    view_overlap,
)

CFG = PairConfig(image_size=32, depth_size=8, overlap_size=16, pairs_per_scene=6, positions_per_scene=12)


class BoxRoom:
    """Ray-cast room [0, W] x [0, D], height 2.5 m, walls coloured by wall and by a 0.5 m stripe pattern."""

    def __init__(self, width: float = 6.0, depth: float = 5.0, size: int = 32) -> None:
        self.w, self.d, self.size = width, depth, size
        self.renders = 0

    def sample_positions(self, rng: np.random.Generator, n: int) -> np.ndarray:
        x = rng.uniform(0.5, self.w - 0.5, n)
        z = rng.uniform(0.5, self.d - 0.5, n)
        return np.stack((x, np.full(n, 0.88), z), axis=1)

    def render(self, position: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        self.renders += 1
        s, f = self.size, self.size / 2.0  # hfov 90
        c = (np.arange(s) + 0.5 - s / 2.0) / f
        right, up = np.meshgrid(c, -c)
        fw, rw = np.array([-math.sin(yaw), 0, -math.cos(yaw)]), np.array([math.cos(yaw), 0, -math.sin(yaw)])
        dirs = fw + right[..., None] * rw + up[..., None] * np.array([0, 1.0, 0])
        lo, hi = np.array([0.0, 0.0, 0.0]), np.array([self.w, 2.5, self.d])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(dirs > 0, (hi - position) / dirs, (lo - position) / dirs)
        t = np.where(np.isfinite(t) & (t > 0), t, np.inf)
        axis = t.argmin(-1)
        depth = t.min(-1).astype(np.float32)  # dirs have unit forward component: t is planar depth
        hit = position + depth[..., None] * dirs
        stripe = (np.floor(hit[..., 0] * 2) + np.floor(hit[..., 2] * 2) + np.floor(hit[..., 1] * 2)) % 2
        base = np.array([[200, 60, 60], [60, 200, 60], [60, 60, 200]])[axis]
        rgb = (base * (0.6 + 0.4 * stripe[..., None])).astype(np.uint8)
        return rgb, depth[..., None]


def test_unproject_then_project_is_identity():
    rng = np.random.default_rng(0)
    depth = rng.uniform(1.0, 4.0, (8, 8))
    pos, yaw = np.array([1.0, 0.88, 2.0]), 0.7
    col, row, z = project(unproject(depth, pos, yaw, 90.0), pos, yaw, 8, 90.0)
    cols, rows = np.meshgrid(np.arange(8), np.arange(8))
    assert np.allclose(col, cols.reshape(-1)) and np.allclose(row, rows.reshape(-1))
    assert np.allclose(z, depth.reshape(-1))


def test_pose_target_matches_frames_and_swap_inverts_it():
    a, b = np.array([1.0, 0.88, 2.0]), np.array([0.2, 0.88, 0.5])
    pose = relative_pose_target(a, 0.3, b, 1.2)
    f, l, dyaw = relative((1.0, 2.0, 0.3), (0.2, 0.5, 1.2))
    assert np.allclose(pose, [f, l, math.sin(dyaw), math.cos(dyaw)], atol=1e-6)
    back = relative_pose_target(b, 1.2, a, 0.3)
    assert np.allclose(swap_pose(pose[None])[0], back, atol=1e-6)
    # Looking straight ahead from the origin at a point 2 m in front: forward 2, left 0.
    ahead = relative_pose_target(np.zeros(3), 0.0, np.array([0.0, 0.0, -2.0]), 0.0)
    assert np.allclose(ahead, [2.0, 0.0, 0.0, 1.0], atol=1e-6)


def test_overlap_is_high_for_small_moves_and_zero_when_looking_away():
    room = BoxRoom(size=16)
    cfg = PairConfig(overlap_size=16)
    pos = np.array([3.0, 0.88, 2.5])
    _, d0 = room.render(pos, 0.0)
    _, d_same = room.render(pos, 0.0)
    _, d_turn = room.render(pos, 0.4)
    _, d_back = room.render(pos, math.pi)
    same = view_overlap(d0[..., 0], (pos, 0.0), d_same[..., 0], (pos, 0.0), cfg)
    turned = view_overlap(d0[..., 0], (pos, 0.0), d_turn[..., 0], (pos, 0.4), cfg)
    back = view_overlap(d0[..., 0], (pos, 0.0), d_back[..., 0], (pos, math.pi), cfg)
    assert same > 0.95 and 0.3 < turned < 0.95 and back == 0.0


def test_scene_pairs_overlap_and_targets_are_consistent():
    room = BoxRoom()
    pairs = scene_pairs(room, 5, CFG, np.random.default_rng(1))
    n = len(pairs["pose"])
    assert n >= 4
    assert pairs["obs_rgb"].shape == (n, 32, 32, 3) and pairs["obs_rgb"].dtype == np.uint8
    assert pairs["goal_depth"].shape == (n, 8, 8)
    assert np.all(pairs["overlap"] >= CFG.min_overlap)
    assert np.allclose(np.hypot(pairs["pose"][:, 2], pairs["pose"][:, 3]), 1.0, atol=1e-5)
    dist = np.hypot(pairs["pose"][:, 0], pairs["pose"][:, 1])
    assert np.all((dist >= CFG.min_distance - 1e-6) & (dist <= CFG.max_distance + 1e-6))
    assert np.all(pairs["seed"] == 5)


def test_shards_are_written_once_and_reloaded(tmp_path):
    rooms: dict[int, BoxRoom] = {}

    def make(seed: int) -> BoxRoom:
        rooms[seed] = BoxRoom(width=5.0 + seed)
        return rooms[seed]

    shards = PairShards(tmp_path, CFG, seeds_per_shard=2)
    first = shards.ensure([0, 1, 2], make)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pairs_00000-00001.npz", "pairs_00002-00002.npz"]
    rooms.clear()
    again = shards.ensure([0, 1, 2], make)  # nothing left to generate
    assert not rooms
    for key in first:
        assert np.array_equal(first[key], again[key])
    assert set(np.unique(first["seed"])) <= {0, 1, 2}


def test_parse_seeds():
    assert parse_seeds("0-3,7") == [0, 1, 2, 3, 7]
    for bad in ("a-b", "5-2"):  # the one parser of seed ranges (mgnav.sim.seeds)
        with pytest.raises(ConfigError, match="seed range"):
            parse_seeds(bad)
