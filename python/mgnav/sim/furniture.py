"""Procedural furniture: one builder per category, each a few boxes and vertical cylinders.

Builders work in the object's local frame: footprint centred on the origin, x across the width, the front facing
local -z (so an object with yaw θ faces (-sin θ, -cos θ) like the agent) and the back at z = +depth/2, which is the
side placed against a wall. Sizes, colours and textures are drawn from `rng` so instances of one category differ.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mgnav.sim.categories import CATEGORIES
from mgnav.sim.scene import Material, Part


@dataclass(frozen=True)
class LocalPart:
    shape: str
    center: tuple[float, float, float]
    half_extents: tuple[float, float, float]
    material: Material


@dataclass(frozen=True)
class Furniture:
    category: str
    width: float  # local x extent
    depth: float  # local z extent
    parts: tuple[LocalPart, ...]

    def placed(self, x: float, z: float, yaw: float) -> list[Part]:
        """The parts in world coordinates for a footprint centre (x, z) and heading yaw."""
        c, s = math.cos(yaw), math.sin(yaw)
        out = []
        for p in self.parts:
            lx, ly, lz = p.center
            out.append(Part(p.shape, (x + lx * c + lz * s, ly, z - lx * s + lz * c), p.half_extents, yaw, p.material))
        return out


def _box(x: float, y: float, z: float, hx: float, hy: float, hz: float, m: Material) -> LocalPart:
    return LocalPart("box", (x, y, z), (hx, hy, hz), m)


def _cyl(x: float, y: float, z: float, r: float, hh: float, m: Material) -> LocalPart:
    return LocalPart("cylinder", (x, y, z), (r, hh, r), m)


# Tints per material family; a draw jitters one of them so no two instances look exactly alike.
_PALETTES: dict[str, list[tuple[float, float, float]]] = {
    "wood": [(0.55, 0.36, 0.2), (0.72, 0.55, 0.35), (0.35, 0.22, 0.12), (0.85, 0.75, 0.6), (0.45, 0.3, 0.25)],
    "fabric": [(0.25, 0.35, 0.6), (0.6, 0.2, 0.2), (0.3, 0.5, 0.3), (0.55, 0.55, 0.55), (0.75, 0.6, 0.3), (0.45, 0.25, 0.5)],
    "metal": [(0.75, 0.75, 0.78), (0.3, 0.3, 0.32), (0.9, 0.9, 0.9), (0.6, 0.62, 0.65)],
    "ceramic": [(0.95, 0.95, 0.95), (0.9, 0.92, 0.96), (0.85, 0.9, 0.88)],
    "leaf": [(0.2, 0.5, 0.2), (0.3, 0.6, 0.25), (0.15, 0.4, 0.3)],
    "bright": [(0.9, 0.3, 0.2), (0.2, 0.6, 0.9), (0.95, 0.8, 0.2), (0.6, 0.3, 0.8), (0.2, 0.75, 0.6)],
    "dark": [(0.08, 0.08, 0.1), (0.15, 0.15, 0.18)],
}
_TEXTURES: dict[str, tuple[str, ...]] = {
    "wood": ("wood", "planks", "noise"),
    "fabric": ("fabric", "stripes", "checker", "dots", "noise"),
    "metal": ("noise", "grid"),
    "ceramic": ("tiles", "marble", "noise"),
    "leaf": ("noise", "dots"),
    "bright": ("stripes", "dots", "checker", "noise"),
    "dark": ("noise",),
}
TEXTURE_VARIANTS = 4


def material(rng: np.random.Generator, family: str, textured: bool = True) -> Material:
    base = np.array(_PALETTES[family][rng.integers(len(_PALETTES[family]))])
    color = tuple(float(v) for v in np.clip(base + rng.uniform(-0.08, 0.08, 3), 0.02, 1.0))
    tex = None
    if textured:
        kinds = _TEXTURES[family]
        tex = f"{kinds[rng.integers(len(kinds))]}/{rng.integers(TEXTURE_VARIANTS)}"
    return Material(color=color, texture=tex)  # type: ignore[arg-type]


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _legs(w: float, d: float, h: float, t: float, m: Material, inset: float = 0.04) -> list[LocalPart]:
    xs, zs = w / 2 - inset - t, d / 2 - inset - t
    return [_box(sx * xs, h / 2, sz * zs, t, h / 2, t, m) for sx in (-1, 1) for sz in (-1, 1)]


def bed(rng: np.random.Generator) -> Furniture:
    w, d = _u(rng, 1.0, 1.7), _u(rng, 1.9, 2.1)
    frame, sheet, pillow = material(rng, "wood"), material(rng, "fabric"), material(rng, "ceramic", False)
    h = _u(rng, 0.25, 0.35)
    parts = [
        _box(0, h / 2, 0, w / 2, h / 2, d / 2, frame),
        _box(0, h + 0.1, -0.05, w / 2 - 0.03, 0.1, d / 2 - 0.1, sheet),
        _box(0, h + 0.25, d / 2 - 0.3, w / 2 - 0.1, 0.06, 0.15, pillow),
        _box(0, 0.5, d / 2 - 0.03, w / 2, 0.5, 0.03, frame),  # headboard
    ]
    return Furniture("bed", w, d, tuple(parts))


def sofa(rng: np.random.Generator) -> Furniture:
    w, d = _u(rng, 1.6, 2.4), _u(rng, 0.8, 0.95)
    m = material(rng, "fabric")
    parts = [
        _box(0, 0.22, 0, w / 2, 0.22, d / 2, m),
        _box(0, 0.6, d / 2 - 0.1, w / 2, 0.2, 0.1, m),
        _box(-w / 2 + 0.1, 0.35, 0, 0.1, 0.15, d / 2, m),
        _box(w / 2 - 0.1, 0.35, 0, 0.1, 0.15, d / 2, m),
    ]
    return Furniture("sofa", w, d, tuple(parts))


def armchair(rng: np.random.Generator) -> Furniture:
    w = _u(rng, 0.75, 0.95)
    m = material(rng, "fabric")
    parts = [
        _box(0, 0.22, 0, w / 2, 0.22, w / 2, m),
        _box(0, 0.6, w / 2 - 0.08, w / 2, 0.2, 0.08, m),
        _box(-w / 2 + 0.08, 0.38, 0, 0.08, 0.16, w / 2, m),
        _box(w / 2 - 0.08, 0.38, 0, 0.08, 0.16, w / 2, m),
    ]
    return Furniture("armchair", w, w, tuple(parts))


def chair(rng: np.random.Generator) -> Furniture:
    w = _u(rng, 0.42, 0.5)
    m = material(rng, rng.choice(["wood", "metal", "bright"]))
    seat = _u(rng, 0.42, 0.48)
    parts = [*_legs(w, w, seat - 0.04, 0.02, m, 0.0), _box(0, seat - 0.02, 0, w / 2, 0.02, w / 2, m)]
    parts.append(_box(0, seat + 0.25, w / 2 - 0.02, w / 2, 0.23, 0.02, m))
    return Furniture("chair", w, w, tuple(parts))


def stool(rng: np.random.Generator) -> Furniture:
    r = _u(rng, 0.16, 0.22)
    h = _u(rng, 0.45, 0.7)
    m, top = material(rng, "metal"), material(rng, rng.choice(["wood", "bright"]))
    return Furniture("stool", 2 * r, 2 * r, (_cyl(0, h / 2, 0, 0.03, h / 2, m), _cyl(0, h - 0.03, 0, r, 0.03, top)))


def table(rng: np.random.Generator) -> Furniture:
    w, d = _u(rng, 1.1, 1.8), _u(rng, 0.75, 1.0)
    m = material(rng, "wood")
    h = _u(rng, 0.72, 0.78)
    return Furniture("table", w, d, tuple([*_legs(w, d, h - 0.04, 0.03, m), _box(0, h - 0.02, 0, w / 2, 0.02, d / 2, m)]))


def coffee_table(rng: np.random.Generator) -> Furniture:
    w, d = _u(rng, 0.8, 1.2), _u(rng, 0.45, 0.65)
    m = material(rng, rng.choice(["wood", "metal"]))
    h = _u(rng, 0.35, 0.45)
    if rng.random() < 0.4:  # round
        r = d / 2 + 0.1
        return Furniture("coffee_table", 2 * r, 2 * r, (_cyl(0, h / 2, 0, 0.05, h / 2, m), _cyl(0, h - 0.02, 0, r, 0.02, m)))
    return Furniture("coffee_table", w, d, tuple([*_legs(w, d, h - 0.03, 0.025, m), _box(0, h - 0.015, 0, w / 2, 0.015, d / 2, m)]))


def desk(rng: np.random.Generator) -> Furniture:
    w, d = _u(rng, 1.0, 1.5), _u(rng, 0.55, 0.7)
    m = material(rng, "wood")
    parts = [
        _box(0, 0.74, 0, w / 2, 0.02, d / 2, m),
        _box(-w / 2 + 0.2, 0.36, 0, 0.2, 0.36, d / 2 - 0.02, m),  # drawer block
        _box(w / 2 - 0.03, 0.36, 0, 0.03, 0.36, d / 2 - 0.02, m),
    ]
    return Furniture("desk", w, d, tuple(parts))


def _tall_box(category: str, rng: np.random.Generator, w: tuple[float, float], d: tuple[float, float], h: tuple[float, float], family: str) -> Furniture:
    ww, dd, hh = _u(rng, *w), _u(rng, *d), _u(rng, *h)
    m = material(rng, family)
    trim = material(rng, "dark", False)
    parts = [_box(0, hh / 2, 0, ww / 2, hh / 2, dd / 2, m), _box(0, hh * 0.55, -dd / 2 - 0.005, 0.015, hh * 0.08, 0.01, trim)]
    return Furniture(category, ww, dd, tuple(parts))


def bookshelf(rng: np.random.Generator) -> Furniture:
    w, d, h = _u(rng, 0.8, 1.4), _u(rng, 0.3, 0.4), _u(rng, 1.4, 2.0)
    m = material(rng, "wood")
    parts = [_box(0, h / 2, d / 2 - 0.02, w / 2, h / 2, 0.02, m), _box(-w / 2 + 0.02, h / 2, 0, 0.02, h / 2, d / 2, m), _box(w / 2 - 0.02, h / 2, 0, 0.02, h / 2, d / 2, m)]
    shelves = int(rng.integers(3, 6))
    for k in range(shelves + 1):
        y = 0.02 + k * (h - 0.04) / shelves
        parts.append(_box(0, y, 0, w / 2, 0.02, d / 2, m))
        if k < shelves:  # a row of books
            books = material(rng, "bright")
            parts.append(_box(0, y + 0.13, -0.02, w / 2 - 0.06, 0.11, d / 2 - 0.05, books))
    return Furniture("bookshelf", w, d, tuple(parts))


def cabinet(rng: np.random.Generator) -> Furniture:
    return _tall_box("cabinet", rng, (0.6, 1.2), (0.4, 0.55), (0.6, 0.95), rng.choice(["wood", "bright"]))


def wardrobe(rng: np.random.Generator) -> Furniture:
    return _tall_box("wardrobe", rng, (1.0, 1.8), (0.55, 0.65), (1.9, 2.2), "wood")


def dresser(rng: np.random.Generator) -> Furniture:
    return _tall_box("dresser", rng, (0.9, 1.4), (0.45, 0.55), (0.75, 1.0), "wood")


def nightstand(rng: np.random.Generator) -> Furniture:
    return _tall_box("nightstand", rng, (0.4, 0.55), (0.38, 0.45), (0.45, 0.6), "wood")


def refrigerator(rng: np.random.Generator) -> Furniture:
    return _tall_box("refrigerator", rng, (0.6, 0.9), (0.6, 0.7), (1.7, 2.0), "metal")


def washing_machine(rng: np.random.Generator) -> Furniture:
    w = _u(rng, 0.58, 0.62)
    m, door = material(rng, "ceramic", False), material(rng, "dark", False)
    return Furniture("washing_machine", w, w, (_box(0, 0.42, 0, w / 2, 0.42, w / 2, m), _box(0, 0.45, -w / 2 - 0.01, 0.18, 0.18, 0.02, door)))


def counter(rng: np.random.Generator) -> Furniture:
    w, d = _u(rng, 1.2, 2.4), _u(rng, 0.6, 0.65)
    body, top = material(rng, rng.choice(["wood", "bright"])), material(rng, "ceramic")
    return Furniture("counter", w, d, (_box(0, 0.43, 0, w / 2, 0.43, d / 2, body), _box(0, 0.89, 0, w / 2 + 0.01, 0.025, d / 2 + 0.01, top)))


def stove(rng: np.random.Generator) -> Furniture:
    w = _u(rng, 0.6, 0.75)
    m, plate = material(rng, "metal"), material(rng, "dark", False)
    parts = [_box(0, 0.45, 0, w / 2, 0.45, 0.3, m)]
    parts += [_cyl(sx * w / 4, 0.91, sz * 0.13, 0.08, 0.01, plate) for sx in (-1, 1) for sz in (-1, 1)]
    return Furniture("stove", w, 0.6, tuple(parts))


def sink(rng: np.random.Generator) -> Furniture:
    w, d = _u(rng, 0.5, 0.8), _u(rng, 0.4, 0.5)
    m, tap = material(rng, "ceramic"), material(rng, "metal", False)
    parts = [_box(0, 0.4, 0.0, w / 2, 0.4, d / 2, material(rng, rng.choice(["wood", "ceramic"]))), _box(0, 0.84, 0, w / 2, 0.04, d / 2, m)]
    parts.append(_cyl(0, 0.95, d / 2 - 0.06, 0.02, 0.08, tap))
    return Furniture("sink", w, d, tuple(parts))


def toilet(rng: np.random.Generator) -> Furniture:
    m = material(rng, "ceramic", False)
    parts = [_box(0, 0.2, -0.05, 0.19, 0.2, 0.25, m), _box(0, 0.6, 0.25, 0.2, 0.2, 0.09, m), _cyl(0, 0.42, -0.1, 0.19, 0.03, m)]
    return Furniture("toilet", 0.42, 0.7, tuple(parts))


def bathtub(rng: np.random.Generator) -> Furniture:
    w, d = _u(rng, 1.5, 1.8), _u(rng, 0.7, 0.8)
    m = material(rng, "ceramic")
    return Furniture("bathtub", w, d, (_box(0, 0.28, 0, w / 2, 0.28, d / 2, m), _box(0, 0.56, 0, w / 2 - 0.08, 0.01, d / 2 - 0.08, material(rng, "metal", False))))


def tv(rng: np.random.Generator) -> Furniture:
    w = _u(rng, 1.0, 1.6)
    stand, screen = material(rng, rng.choice(["wood", "dark"])), material(rng, "dark", False)
    sh = _u(rng, 0.4, 0.55)
    sw = w * 9 / 16 * 0.9
    parts = [_box(0, sh / 2, 0, w / 2 + 0.1, sh / 2, 0.22, stand), _box(0, sh + 0.05 + sw / 2, 0.05, w / 2, sw / 2, 0.03, screen)]
    parts.append(_box(0, sh + 0.03, 0.05, 0.12, 0.03, 0.08, screen))
    return Furniture("tv", w + 0.2, 0.44, tuple(parts))


def lamp(rng: np.random.Generator) -> Furniture:
    h = _u(rng, 1.3, 1.7)
    pole, shade = material(rng, "metal", False), material(rng, rng.choice(["fabric", "bright"]))
    r = _u(rng, 0.16, 0.24)
    return Furniture("lamp", 2 * r, 2 * r, (_cyl(0, 0.02, 0, 0.14, 0.02, pole), _cyl(0, h / 2, 0, 0.02, h / 2, pole), _cyl(0, h, 0, r, 0.14, shade)))


def plant(rng: np.random.Generator) -> Furniture:
    pr = _u(rng, 0.14, 0.24)
    ph = _u(rng, 0.25, 0.45)
    pot, leaf = material(rng, rng.choice(["ceramic", "bright"])), material(rng, "leaf")
    lr = pr + _u(rng, 0.05, 0.2)
    lh = _u(rng, 0.3, 0.8)
    parts = [_cyl(0, ph / 2, 0, pr, ph / 2, pot), _cyl(0, ph + lh / 2, 0, lr, lh / 2, leaf)]
    if rng.random() < 0.5:
        parts.append(_cyl(0, ph + lh + 0.12, 0, lr * 0.6, 0.12, leaf))
    return Furniture("plant", 2 * lr, 2 * lr, tuple(parts))


def trash_can(rng: np.random.Generator) -> Furniture:
    r = _u(rng, 0.13, 0.2)
    h = _u(rng, 0.35, 0.6)
    return Furniture("trash_can", 2 * r, 2 * r, (_cyl(0, h / 2, 0, r, h / 2, material(rng, rng.choice(["metal", "bright"]))),))


def painting(rng: np.random.Generator) -> Furniture:
    """Hangs on a wall above head height of the agent body (y >= 1.1), so it is seen but never collided with."""
    w, h = _u(rng, 0.5, 1.2), _u(rng, 0.4, 0.8)
    y = max(_u(rng, 1.3, 1.7), h / 2 + 0.04 + 1.05)  # bottom edge above the agent's 0.88 m
    frame, canvas = material(rng, rng.choice(["wood", "dark"]), False), material(rng, "bright")
    parts = (_box(0, y, 0.0, w / 2 + 0.04, h / 2 + 0.04, 0.015, frame), _box(0, y, -0.02, w / 2, h / 2, 0.01, canvas))
    return Furniture("painting", w + 0.08, 0.05, parts)


BUILDERS: dict[str, Callable[[np.random.Generator], Furniture]] = {
    "bed": bed,
    "sofa": sofa,
    "chair": chair,
    "table": table,
    "plant": plant,
    "tv": tv,
    "toilet": toilet,
    "sink": sink,
    "bookshelf": bookshelf,
    "cabinet": cabinet,
    "lamp": lamp,
    "desk": desk,
    "armchair": armchair,
    "nightstand": nightstand,
    "wardrobe": wardrobe,
    "refrigerator": refrigerator,
    "stove": stove,
    "bathtub": bathtub,
    "dresser": dresser,
    "coffee_table": coffee_table,
    "counter": counter,
    "painting": painting,
    "trash_can": trash_can,
    "washing_machine": washing_machine,
    "stool": stool,
}
assert tuple(BUILDERS) == CATEGORIES, "one builder per category, in CATEGORIES order"
