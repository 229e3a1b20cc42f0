"""Apartment floor plans: room rectangles that tile a rectangle, doorways between them, and the wall boxes.

Two plan families, both drawn from the seed: a corridor with rooms on both sides (every room opens onto the
corridor, some neighbours also share a door), or a binary space partition whose adjacency graph gets a random
spanning tree of doors plus a few extra ones (loops). Rectangles are wall centre lines; each room owns the
half-thickness of wall on its side, so rooms can have their own wall material.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mgnav.sim.scene import Door, Material, Part

WALL_THICKNESS = 0.1
DOOR_HEIGHT = 2.05
MIN_ROOM_SIDE = 2.5


@dataclass(frozen=True)
class Rect:
    x0: float
    z0: float
    x1: float
    z1: float

    @property
    def w(self) -> float:
        return self.x1 - self.x0

    @property
    def d(self) -> float:
        return self.z1 - self.z0

    @property
    def area(self) -> float:
        return self.w * self.d

    def tuple(self) -> tuple[float, float, float, float]:
        return (self.x0, self.z0, self.x1, self.z1)


def _split_widths(rng: np.random.Generator, total: float, n: int, min_w: float) -> list[float]:
    """n widths >= min_w summing to total (total >= n * min_w)."""
    spare = total - n * min_w
    shares = rng.dirichlet(np.full(n, 2.0)) * spare
    return [min_w + float(s) for s in shares]


def corridor_plan(rng: np.random.Generator, n_rooms: int) -> tuple[list[Rect], int]:
    """Rooms above and below a corridor running along x. Returns the rectangles and the corridor's index."""
    n_top = n_rooms // 2 + int(rng.integers(0, n_rooms % 2 + 1))
    n_bottom = n_rooms - n_top
    width = max(float(sum(rng.uniform(3.0, 5.0, max(n_top, n_bottom)))), 3.0 * max(n_top, n_bottom))
    corridor_w = float(rng.uniform(1.3, 1.7))
    d_bottom, d_top = float(rng.uniform(3.0, 4.8)), float(rng.uniform(3.0, 4.8))
    rects: list[Rect] = []
    x = 0.0
    for w in _split_widths(rng, width, n_bottom, MIN_ROOM_SIDE + 0.3) if n_bottom else []:
        rects.append(Rect(x, 0.0, x + w, d_bottom))
        x += w
    z_c0, z_c1 = d_bottom, d_bottom + corridor_w
    x = 0.0
    for w in _split_widths(rng, width, n_top, MIN_ROOM_SIDE + 0.3):
        rects.append(Rect(x, z_c1, x + w, z_c1 + d_top))
        x += w
    rects.append(Rect(0.0, z_c0, width, z_c1))
    return rects, len(rects) - 1


def bsp_plan(rng: np.random.Generator, n_rooms: int) -> list[Rect]:
    """Split the largest leaf along its longer side until there are n_rooms leaves."""
    area = n_rooms * float(rng.uniform(11.0, 17.0))
    aspect = float(rng.uniform(0.7, 1.5))
    w = float(np.sqrt(area * aspect))
    leaves = [Rect(0.0, 0.0, w, area / w)]
    while len(leaves) < n_rooms:
        leaves.sort(key=lambda r: r.area)
        r = leaves.pop()
        along_x = r.w >= r.d
        side = r.w if along_x else r.d
        if side < 2 * MIN_ROOM_SIDE:  # cannot split further; accept fewer rooms
            leaves.append(r)
            break
        lo, hi = MIN_ROOM_SIDE / side, 1 - MIN_ROOM_SIDE / side
        t = float(rng.uniform(max(0.35, lo), min(0.65, hi))) if lo < hi else 0.5
        if along_x:
            cut = r.x0 + t * r.w
            leaves += [Rect(r.x0, r.z0, cut, r.z1), Rect(cut, r.z0, r.x1, r.z1)]
        else:
            cut = r.z0 + t * r.d
            leaves += [Rect(r.x0, r.z0, r.x1, cut), Rect(r.x0, cut, r.x1, r.z1)]
    leaves.sort(key=lambda r: (r.z0, r.x0))
    return leaves


def shared_edge(a: Rect, b: Rect, eps: float = 1e-6) -> tuple[str, float, float, float] | None:
    """(axis, coordinate, lo, hi) of the wall segment a and b share, or None. axis "x": a wall along x at z."""
    if abs(a.z1 - b.z0) < eps or abs(b.z1 - a.z0) < eps:
        z = a.z1 if abs(a.z1 - b.z0) < eps else a.z0
        lo, hi = max(a.x0, b.x0), min(a.x1, b.x1)
        if hi - lo > eps:
            return ("x", z, lo, hi)
    if abs(a.x1 - b.x0) < eps or abs(b.x1 - a.x0) < eps:
        x = a.x1 if abs(a.x1 - b.x0) < eps else a.x0
        lo, hi = max(a.z0, b.z0), min(a.z1, b.z1)
        if hi - lo > eps:
            return ("z", x, lo, hi)
    return None


def _door_on(rng: np.random.Generator, i: int, j: int, edge: tuple[str, float, float, float]) -> Door | None:
    axis, coord, lo, hi = edge
    width = float(rng.uniform(0.9, 1.15))
    margin = 0.25 + width / 2
    if hi - lo < 2 * margin:
        return None
    s = float(rng.uniform(lo + margin, hi - margin))
    center = (s, coord) if axis == "x" else (coord, s)
    return Door(a=i, b=j, center=center, width=width, axis=axis)


def plan_doors(rng: np.random.Generator, rects: list[Rect], corridor: int | None) -> list[Door]:
    """Doors making every room reachable: onto the corridor when there is one, else a random spanning tree of
    the adjacency graph; then a few extra doors between neighbours (loops make routes ambiguous, as in homes)."""
    n = len(rects)
    edges = {}
    for i in range(n):
        for j in range(i + 1, n):
            e = shared_edge(rects[i], rects[j])
            if e is not None and e[3] - e[2] >= 1.6:
                edges[(i, j)] = e
    doors: list[Door] = []
    parent = list(range(n))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    def connect(pair: tuple[int, int]) -> None:
        door = _door_on(rng, pair[0], pair[1], edges[pair])
        if door is not None:
            doors.append(door)
            parent[find(pair[0])] = find(pair[1])

    pairs = list(edges)
    if corridor is not None:
        for pair in pairs:
            if corridor in pair:
                connect(pair)
    order = rng.permutation(len(pairs))
    for k in order:
        pair = pairs[k]
        if find(pair[0]) != find(pair[1]):
            connect(pair)
    for k in order:
        pair = pairs[k]
        if not any({d.a, d.b} == set(pair) for d in doors) and rng.random() < 0.2:
            connect(pair)
    return doors


def _door_gaps(edge_axis: str, coord: float, lo: float, hi: float, doors: list[Door]) -> list[tuple[float, float]]:
    gaps = []
    for d in doors:
        if d.axis != edge_axis:
            continue
        d_coord, d_s = (d.center[1], d.center[0]) if edge_axis == "x" else (d.center[0], d.center[1])
        if abs(d_coord - coord) < 1e-6 and lo < d_s < hi:
            gaps.append((d_s - d.width / 2, d_s + d.width / 2))
    return sorted(gaps)


def room_walls(rect: Rect, room_doors: list[Door], height: float, m: Material) -> list[Part]:
    """The half-thickness wall boxes on the inner side of a room's four edges, with door openings and lintels."""
    t = WALL_THICKNESS / 2
    parts: list[Part] = []
    # (axis, coordinate, inward sign, lo, hi)
    edges = [
        ("x", rect.z0, +1, rect.x0, rect.x1),
        ("x", rect.z1, -1, rect.x0, rect.x1),
        ("z", rect.x0, +1, rect.z0, rect.z1),
        ("z", rect.x1, -1, rect.z0, rect.z1),
    ]
    for axis, coord, sign, lo, hi in edges:
        gaps = _door_gaps(axis, coord, lo, hi, room_doors)
        solid, cursor = [], lo
        for g0, g1 in gaps:
            solid.append((cursor, g0, 0.0, height))
            solid.append((g0, g1, DOOR_HEIGHT, height))  # lintel above the opening
            cursor = g1
        solid.append((cursor, hi, 0.0, height))
        for s0, s1, y0, y1 in solid:
            if s1 - s0 < 1e-3:
                continue
            mid, half = (s0 + s1) / 2, (s1 - s0) / 2
            off = coord + sign * t / 2
            # the face on the wall line is covered by the neighbour's half; tops touch the ceiling
            outer = ("-z" if sign > 0 else "+z") if axis == "x" else ("-x" if sign > 0 else "+x")
            hidden = (outer, "+y") if y0 > 0 else (outer, "+y", "-y")
            if axis == "x":
                parts.append(Part("box", (mid, (y0 + y1) / 2, off), (half, (y1 - y0) / 2, t / 2), 0.0, m, hidden))
            else:
                parts.append(Part("box", (off, (y0 + y1) / 2, mid), (t / 2, (y1 - y0) / 2, half), 0.0, m, hidden))
    return parts


def floor_and_ceiling(rect: Rect, height: float, floor: Material, ceiling: Material) -> list[Part]:
    cx, cz, hx, hz = (rect.x0 + rect.x1) / 2, (rect.z0 + rect.z1) / 2, rect.w / 2, rect.d / 2
    return [
        Part("box", (cx, -0.05, cz), (hx, 0.05, hz), 0.0, floor, ("+x", "-x", "-y", "+z", "-z")),
        Part("box", (cx, height + 0.05, cz), (hx, 0.05, hz), 0.0, ceiling, ("+x", "-x", "+y", "+z", "-z")),
    ]
