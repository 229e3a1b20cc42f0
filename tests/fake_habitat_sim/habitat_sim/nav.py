"""habitat_sim.nav: ShortestPath, MultiGoalShortestPath and PathFinder over a built-in World's navigable grid."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


class ShortestPath:
    def __init__(self) -> None:
        self.requested_start = np.zeros(3)
        self.requested_end = np.zeros(3)
        self.points: list[np.ndarray] = []
        self.geodesic_distance = math.inf


class MultiGoalShortestPath:
    def __init__(self) -> None:
        self.requested_start = np.zeros(3)
        self.requested_ends: list[np.ndarray] = []
        self.points: list[np.ndarray] = []
        self.geodesic_distance = math.inf
        self.closest_end_point_index = -1


class PathFinder:
    """is_loaded, seed, get_random_navigable_point, snap_point, is_navigable, find_path (either path kind)."""

    def __init__(self, world: Any) -> None:
        self._world = world
        self._rng = np.random.default_rng(0)
        cells = np.argwhere(world.navigable)
        self._free = world.grid.to_world(cells.astype(np.int64)).astype(np.float64)  # (N, 2) xz cell centres
        self.is_loaded = True

    def seed(self, new_seed: int) -> None:
        self._rng = np.random.default_rng(int(new_seed))

    def get_random_navigable_point(self, max_tries: int = 10, island_index: int = -1) -> np.ndarray:
        return np.asarray(self._world.sample_navigable(self._rng), dtype=np.float32)

    def snap_point(self, point: Any, island_index: int = -1) -> np.ndarray:
        p = np.asarray(point, dtype=np.float64).reshape(3)
        k = int(np.argmin(np.sum((self._free - p[[0, 2]]) ** 2, axis=1)))
        return np.array([self._free[k, 0], 0.0, self._free[k, 1]], dtype=np.float32)

    def is_navigable(self, pt: Any, max_y_delta: float = 0.5) -> bool:
        p = np.asarray(pt, dtype=np.float64).reshape(3)
        return bool(abs(p[1]) <= max_y_delta and self._world.is_navigable(p))

    def find_path(self, path: ShortestPath | MultiGoalShortestPath) -> bool:
        from mgnav.errors import NoPathError

        start = np.asarray(path.requested_start, dtype=np.float64).reshape(3)
        if isinstance(path, MultiGoalShortestPath):
            ends = [np.asarray(e, dtype=np.float64).reshape(3) for e in path.requested_ends]
            d = [self._world.distance_to_goals(start, [e]) for e in ends] if ends else []
            k = int(np.argmin(d)) if d else -1
            path.closest_end_point_index = k if k >= 0 and math.isfinite(d[k]) else -1
            path.geodesic_distance = float(d[k]) if path.closest_end_point_index >= 0 else math.inf
            end = ends[k] if path.closest_end_point_index >= 0 else None
        else:
            end = np.asarray(path.requested_end, dtype=np.float64).reshape(3)
            path.geodesic_distance = float(self._world.geodesic(start, end))
            if not math.isfinite(path.geodesic_distance):
                end = None
        if end is None:
            path.points, path.geodesic_distance = [], math.inf
            return False
        try:
            path.points = [np.asarray(p, dtype=np.float32) for p in self._world.shortest_path(start, end)]
        except NoPathError:
            path.points, path.geodesic_distance = [], math.inf
            return False
        return True
