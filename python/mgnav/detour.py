"""Local detours around what the tour never saw (the paper's inserted obstacles, section 4.4).

The graph's edges follow the tour, so an obstacle placed after it can stand on an edge, and the point-goal
policy, which sees only its camera's 90 degrees, can circle in front of it. When progress toward the next node
stalls, the agent rasterises what it knows of its surroundings onto a small occupancy grid: the tour's scan map
(walls, furniture) and the floor scans of its own last views (which hold the new obstacle). It inflates the
grid by its body radius and plans the shortest way to the node on it (the Rust `NavGrid`). The policy then
drives to a sub-goal a short way along that way. Only a detour that finds no way, or stalls too, blocks the edge
for the graph's re-plan."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

from mgnav.errors import InvalidInputError, NoPathError


@dataclass(frozen=True)
class DetourConfig:
    cell: float = 0.05  # metres per grid cell (the scan map keeps one point per 5 cm cell)
    clearance: float = 0.25  # metres kept from every known point: the built-in robot's body radius and pose error
    min_clearance: float = 0.19  # kept instead when no way keeps `clearance` (a doorway an obstacle narrows)
    margin: float = 2.0  # metres the grid reaches past the agent and the target, room to go round
    lookahead: float = 0.8  # metres along the way to the sub-goal handed to the point-goal policy


def plan_detour(points: np.ndarray, here, target, config: DetourConfig = DetourConfig()) -> np.ndarray | None:
    """The shortest (P, 2) map-frame way from `here` to `target` (x, z) that keeps `config.clearance` (else
    `config.min_clearance`) from every known point (N, 2), `here` first and `target` last; None when the known
    points close every way. A start or target inside the clearance is joined to the nearest free cell (the
    agent may be pressed against the obstacle, and a node may stand right behind one)."""
    from mgnav._core import NavGrid

    here, target = _xz(here, "here"), _xz(target, "target")
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    c = config
    lo = np.minimum(here, target) - c.margin
    shape = np.ceil((np.maximum(here, target) + c.margin - lo) / c.cell).astype(int)
    idx = np.floor((pts - lo) / c.cell).astype(int)
    idx = idx[np.all((idx >= 0) & (idx < shape), axis=1)]
    seen = np.zeros((shape[1], shape[0]), dtype=bool)  # NavGrid rows run along z, columns along x
    seen[idx[:, 1], idx[:, 0]] = True
    if not seen.any():
        return np.stack([here, target]).astype(np.float32)
    distance = distance_transform_edt(~seen) * c.cell
    for clearance in (c.clearance, c.min_clearance):
        try:
            return np.asarray(NavGrid(distance <= clearance, lo.tolist(), c.cell).shortest_path(here, target))
        except NoPathError:
            continue
    return None


def subgoal(way: np.ndarray, here, lookahead: float) -> np.ndarray:
    """The point `lookahead` metres further along the polyline `way` (P, 2) than the point of it nearest to
    `here` (its end when the rest is shorter): the agent keeps aiming ahead of itself between re-plans."""
    way = np.asarray(way, dtype=np.float64)
    here = np.asarray(here, dtype=np.float64)[:2]
    a, b = way[:-1], way[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", here - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
    nearest = a + ab * t[:, None]
    k = int(np.argmin(np.linalg.norm(nearest - here, axis=1)))
    rest = np.concatenate([nearest[k:k + 1], way[k + 1:]])
    distance = lookahead
    for p, q in zip(rest[:-1], rest[1:]):
        length = float(np.linalg.norm(q - p))
        if distance <= length:
            return p + (q - p) * (distance / max(length, 1e-9))
        distance -= length
    return way[-1]


def _xz(p, name: str) -> np.ndarray:
    try:
        arr = np.asarray(p, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        arr = np.zeros(0)
    if arr.shape != (2,) or not np.isfinite(arr).all():
        raise InvalidInputError(f"{name} must be a finite (x, z) pair, got {np.asarray(p).tolist()}")
    return arr
