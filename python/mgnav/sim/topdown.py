"""Top-down maps of a scene (OpenCV drawing): rooms tinted by their floor, walls, doors, objects by category, and
optional overlays - navigable space, a tour, a trajectory, a graph (nodes + edges), points of interest.

`topdown_map(...)` returns an RGB uint8 image; `MapFrame` converts world xz to pixels so callers (the viz
module) can draw more on top with the same transform.
"""

from __future__ import annotations

import colorsys
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from mgnav.errors import InvalidInputError
from mgnav.sim.categories import CATEGORIES
from mgnav.sim.scene import Scene


def category_color(category_id: int) -> tuple[int, int, int]:
    """A stable, well separated RGB colour per category id (golden-ratio hue steps)."""
    h = (category_id * 0.618033988749895) % 1.0
    r, g, b = colorsys.hsv_to_rgb(h, 0.75, 0.9)
    return (int(r * 255), int(g * 255), int(b * 255))


@dataclass(frozen=True)
class MapFrame:
    """World xz -> pixel transform: x grows to the right, z grows downwards."""

    x0: float
    z0: float
    pixels_per_metre: float
    width: int
    height: int

    def to_px(self, xz: np.ndarray) -> np.ndarray:
        xz = np.asarray(xz, dtype=np.float64).reshape(-1, 2)
        return np.round((xz - [self.x0, self.z0]) * self.pixels_per_metre).astype(np.int32)


def map_frame(scene: Scene, pixels_per_metre: float = 40.0, margin: float = 0.5) -> MapFrame:
    if not 2.0 <= pixels_per_metre <= 400.0:
        raise InvalidInputError(f"pixels_per_metre must be in [2, 400], got {pixels_per_metre}")
    x0, z0, x1, z1 = scene.bounds
    w = int(np.ceil((x1 - x0 + 2 * margin) * pixels_per_metre))
    h = int(np.ceil((z1 - z0 + 2 * margin) * pixels_per_metre))
    return MapFrame(x0 - margin, z0 - margin, pixels_per_metre, w, h)


def _xz(points: np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise InvalidInputError(f"expected points (N, 2) xz or (N, 3) xyz, got shape {p.shape}")
    return p[:, [0, 2]] if p.shape[1] == 3 else p


def topdown_map(
    scene: Scene,
    *,
    pixels_per_metre: float = 40.0,
    navigable: tuple[np.ndarray, object] | None = None,
    tour: np.ndarray | None = None,
    trajectory: np.ndarray | None = None,
    graph: tuple[np.ndarray, np.ndarray] | None = None,
    points: Sequence[tuple[np.ndarray, tuple[int, int, int]]] = (),
    labels: bool = False,
    legend: bool = False,
) -> np.ndarray:
    """Draw `scene` from above.

    navigable: `(world.navigable, world.grid)` - a grid mask (H, W) and the NavGrid it lives on - drawn as a
    light green overlay. tour / trajectory: (T, 3) or (T, 2) polylines. graph: (node positions (N, 3|2), edges (E, 2) int). points: [(xz or xyz (N, .), rgb)] markers.
    """
    frame = map_frame(scene, pixels_per_metre)
    img = np.full((frame.height, frame.width, 3), 245, dtype=np.uint8)
    for room in scene.rooms:
        x0, z0, x1, z1 = room.bounds
        a, b = frame.to_px(np.array([[x0, z0], [x1, z1]]))
        c = np.array(room.floor.color) * 0.35 + 0.65  # pale version of the floor colour
        cv2.rectangle(img, tuple(a), tuple(b), tuple(int(v * 255) for v in c), -1)
    if navigable is not None:
        mask, grid = navigable
        _overlay_mask(img, frame, mask, grid)
    for part in scene.walls:
        if part.center[1] - part.half_height > 0.5:  # lintel above a door
            continue
        _draw_box(img, frame, part.center, part.half_extents, part.yaw, (60, 60, 60))
    for obj in scene.objects:
        col = category_color(obj.category_id)
        for part in obj.parts:
            if part.center[1] - part.half_height > 1.0:  # paintings: drawn as a thin wall mark
                continue
            if part.shape == "cylinder":
                c = frame.to_px(np.array([[part.center[0], part.center[2]]]))[0]
                cv2.circle(img, tuple(c), max(1, int(part.radius * frame.pixels_per_metre)), col, -1, cv2.LINE_AA)
            else:
                _draw_box(img, frame, part.center, part.half_extents, part.yaw, col)
        if obj.category == "painting":
            x0, z0, x1, z1 = obj.footprint_aabb()
            a, b = frame.to_px(np.array([[x0, z0], [x1, z1]]))
            cv2.rectangle(img, tuple(a), tuple(b), col, max(1, int(frame.pixels_per_metre * 0.05)))
        if labels:
            c = frame.to_px(np.array([[obj.position[0], obj.position[2]]]))[0]
            cv2.putText(img, obj.category[:6], (int(c[0]) - 10, int(c[1])), cv2.FONT_HERSHEY_SIMPLEX, 0.28, (20, 20, 20), 1, cv2.LINE_AA)
    if graph is not None:
        nodes, edges = graph
        px = frame.to_px(_xz(nodes))
        for i, j in np.asarray(edges, dtype=np.int64).reshape(-1, 2):
            cv2.line(img, tuple(px[i]), tuple(px[j]), (40, 90, 200), 2, cv2.LINE_AA)
        for p in px:
            cv2.circle(img, tuple(p), 5, (20, 50, 160), -1, cv2.LINE_AA)
    if tour is not None and len(tour) > 1:
        cv2.polylines(img, [frame.to_px(_xz(tour))], False, (230, 120, 20), 2, cv2.LINE_AA)
    if trajectory is not None and len(trajectory) > 1:
        cv2.polylines(img, [frame.to_px(_xz(trajectory))], False, (200, 30, 30), 2, cv2.LINE_AA)
    for pts, color in points:
        for p in frame.to_px(_xz(np.asarray(pts).reshape(-1, np.asarray(pts).shape[-1]))):
            cv2.circle(img, tuple(p), 6, color, -1, cv2.LINE_AA)
            cv2.circle(img, tuple(p), 6, (0, 0, 0), 1, cv2.LINE_AA)
    if legend:
        img = _with_legend(img, sorted({o.category_id for o in scene.objects}))
    return img


def _draw_box(img: np.ndarray, frame: MapFrame, center: tuple[float, float, float], half: tuple[float, float, float], yaw: float, color: tuple[int, int, int]) -> None:
    c, s = np.cos(yaw), np.sin(yaw)
    corners = []
    for sx, sz in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        lx, lz = sx * half[0], sz * half[2]
        corners.append([center[0] + lx * c + lz * s, center[2] - lx * s + lz * c])
    cv2.fillConvexPoly(img, frame.to_px(np.array(corners)), color, cv2.LINE_AA)


def _overlay_mask(img: np.ndarray, frame: MapFrame, mask: np.ndarray, grid: object) -> None:
    """Blend a grid mask (rows = z, cols = x) into the map, resampled to the map's pixels."""
    origin = np.asarray(grid.origin, dtype=np.float64)  # type: ignore[attr-defined]
    res = float(grid.resolution)  # type: ignore[attr-defined]
    cols = ((np.arange(frame.width) + 0.5) / frame.pixels_per_metre + frame.x0 - origin[0]) / res
    rows = ((np.arange(frame.height) + 0.5) / frame.pixels_per_metre + frame.z0 - origin[1]) / res
    ci, ri = np.floor(cols).astype(int), np.floor(rows).astype(int)
    ok_c = (ci >= 0) & (ci < mask.shape[1])
    ok_r = (ri >= 0) & (ri < mask.shape[0])
    sampled = np.zeros((frame.height, frame.width), dtype=bool)
    sampled[np.ix_(ok_r, ok_c)] = np.asarray(mask, dtype=bool)[np.ix_(ri[ok_r], ci[ok_c])]
    img[sampled] = (0.7 * img[sampled] + 0.3 * np.array([120, 200, 120])).astype(np.uint8)


def _with_legend(img: np.ndarray, category_ids: list[int]) -> np.ndarray:
    row_h, width = 14, 120
    legend = np.full((max(img.shape[0], row_h * len(category_ids) + 8), width, 3), 255, dtype=np.uint8)
    for k, cid in enumerate(category_ids):
        y = 6 + k * row_h
        cv2.rectangle(legend, (4, y), (14, y + 10), category_color(cid), -1)
        cv2.putText(legend, CATEGORIES[cid], (18, y + 9), cv2.FONT_HERSHEY_SIMPLEX, 0.33, (20, 20, 20), 1, cv2.LINE_AA)
    canvas = np.full((legend.shape[0], img.shape[1] + width, 3), 255, dtype=np.uint8)
    canvas[: img.shape[0], : img.shape[1]] = img
    canvas[:, img.shape[1] :] = legend
    return canvas


def tour_picture(scene: Scene, tour: object, views: int = 6, pixels_per_metre: float = 40.0) -> np.ndarray:
    """The map with the tour drawn on it (stops marked), above a strip of `views` frames of the tour, one per
    stop where possible, each labelled with its frame index."""
    positions = np.asarray(tour.positions)  # type: ignore[attr-defined]
    stops = np.flatnonzero(np.asarray(tour.meta.get("at_stop", []), dtype=bool))  # type: ignore[attr-defined]
    top = topdown_map(scene, pixels_per_metre=pixels_per_metre, tour=positions, points=[(positions[stops], (250, 200, 40))] if len(stops) else [], legend=True)
    pool = stops if len(stops) >= views else np.arange(len(positions))
    picks = pool[np.linspace(0, len(pool) - 1, views).round().astype(int)]
    frames = [tour.rgb(int(i)) for i in picks]  # type: ignore[attr-defined]
    tile = top.shape[1] // views
    strip = np.concatenate([cv2.resize(f, (tile, tile), interpolation=cv2.INTER_NEAREST) for f in frames], axis=1)
    for k, i in enumerate(picks):
        cv2.putText(strip, f"#{int(i)}", (k * tile + 4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    strip = np.pad(strip, ((0, 0), (0, top.shape[1] - strip.shape[1]), (0, 0)), constant_values=255)
    return np.concatenate([top, strip], axis=0)
