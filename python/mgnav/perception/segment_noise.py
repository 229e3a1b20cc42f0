"""The segmenter errors the ground truth never makes, for the hard world's segmenter profile: labels confused
with a similar category, two touching objects merged into one, one object split in two, objects invented.

`SIMILAR` is the confusion table over `mgnav.sim.categories.CATEGORIES`: which categories a detector mistakes
a category for (furniture that looks alike at 128 px: seats, tables, storage, screens and pictures, bathroom
and kitchen appliances). It is symmetric; a confused label is drawn uniformly from the category's row.
"""

from __future__ import annotations

import cv2
import numpy as np

from mgnav.sim.categories import CATEGORIES, category_id

_GROUPS: tuple[tuple[str, ...], ...] = (
    ("sofa", "armchair", "chair", "stool"),
    ("bed", "sofa"),
    ("table", "desk", "coffee_table", "counter"),
    ("cabinet", "dresser", "nightstand", "wardrobe", "bookshelf"),
    ("tv", "painting"),
    ("sink", "toilet", "bathtub"),
    ("refrigerator", "wardrobe"),
    ("stove", "washing_machine", "counter"),
    ("lamp", "plant"),
    ("trash_can", "stool"),
    ("nightstand", "stool", "trash_can"),
)


def _table() -> dict[str, tuple[str, ...]]:
    similar: dict[str, set[str]] = {c: set() for c in CATEGORIES}
    for group in _GROUPS:
        for a in group:
            similar[a].update(b for b in group if b != a)
    return {c: tuple(sorted(s)) for c, s in similar.items()}


SIMILAR: dict[str, tuple[str, ...]] = _table()
_SIMILAR_IDS = [np.array([category_id(s) for s in SIMILAR[c]], dtype=np.int64) for c in CATEGORIES]


def similar_category(category: int, u: float) -> int:
    """The similar category that uniform draw `u` in [0, 1) picks (the category itself when it has none)."""
    row = _SIMILAR_IDS[category] if 0 <= category < len(_SIMILAR_IDS) else np.zeros(0, np.int64)
    return int(row[min(int(u * len(row)), len(row) - 1)]) if len(row) else int(category)


def adjacent(a: np.ndarray, b: np.ndarray, gap_px: int) -> bool:
    """Whether masks `a` and `b` come within `gap_px` pixels of each other."""
    k = np.ones((2 * gap_px + 1, 2 * gap_px + 1), np.uint8)
    return bool((cv2.dilate(a.view(np.uint8), k) & b.view(np.uint8)).any())


def split_mask(mask: np.ndarray, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """The mask cut in two by the line through its centroid at `angle` (radians)."""
    rows, cols = np.nonzero(mask)
    cy, cx = rows.mean(), cols.mean()
    yy, xx = np.mgrid[0 : mask.shape[0], 0 : mask.shape[1]]
    side = (xx - cx) * np.sin(angle) - (yy - cy) * np.cos(angle) > 0
    return mask & side, mask & ~side


def invented_mask(free: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A blob on pixels where nothing was detected (wall, floor; a false detection): an ellipse of semi-axes 4-15
    % of the width centred on a random free pixel, cut to `free` (empty when no pixel is free)."""
    h, w = free.shape
    m = np.zeros((h, w), np.uint8)
    cells = np.flatnonzero(free)
    pick = int(cells[rng.integers(len(cells))]) if len(cells) else 0
    cy, cx = divmod(pick, w)
    ax = (max(1, int(rng.uniform(0.04, 0.15) * w)), max(1, int(rng.uniform(0.04, 0.15) * w)))
    angle = float(rng.uniform(0, 180))
    if not len(cells):
        return np.zeros((h, w), bool)
    cv2.ellipse(m, (cx, cy), ax, angle, 0, 360, 1, -1)
    return m.astype(bool) & free
