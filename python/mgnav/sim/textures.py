"""Procedural textures, written once as PNG into a cache folder and loaded through pybullet's texture API.

A texture is named "kind/variant" (e.g. "wood/2"). Textures are mostly luminance patterns that the material's
colour tints (pybullet multiplies the two), so a few dozen images give every surface its own look. The cache
folder is `$MGNAV_CACHE/textures` (default `~/.cache/mgnav/textures`); files are written atomically and keyed by
a generator version so a change of pattern code never reuses stale images.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from mgnav.errors import InvalidInputError
from mgnav.io_utils import atomic_write_bytes

TEXTURE_SIZE = 128
_GENERATOR_VERSION = 1


def cache_dir() -> Path:
    root = os.environ.get("MGNAV_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "mgnav")
    return Path(root) / "textures"


def _smooth_noise(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:
    """Tileable value noise: a small random grid wrapped and upsampled (cubic), in [0, 1]."""
    grid = rng.random((cells, cells)).astype(np.float32)
    tiled = np.tile(grid, (3, 3))
    up = cv2.resize(tiled, (3 * size, 3 * size), interpolation=cv2.INTER_CUBIC)
    out = up[size : 2 * size, size : 2 * size]
    return (out - out.min()) / max(float(np.ptp(out)), 1e-6)


def _fbm(rng: np.random.Generator, size: int) -> np.ndarray:
    return sum(_smooth_noise(rng, size, c) * w for c, w in ((4, 0.5), (8, 0.3), (16, 0.2)))  # type: ignore[return-value]


def _coords(size: int) -> tuple[np.ndarray, np.ndarray]:
    v, u = np.mgrid[0:size, 0:size].astype(np.float32) / size
    return u, v


def _wood(rng: np.random.Generator, s: int) -> np.ndarray:
    u, v = _coords(s)
    rings = int(rng.integers(6, 14))
    warp = _fbm(rng, s) * 0.6
    grain = 0.5 + 0.5 * np.sin(2 * np.pi * (rings * v + warp * 2.0))
    return 0.65 + 0.35 * grain**2


def _planks(rng: np.random.Generator, s: int) -> np.ndarray:
    u, v = _coords(s)
    n = int(rng.integers(3, 7))
    row = np.floor(v * n)
    shade = rng.uniform(0.75, 1.0, n + 1)[row.astype(int)]
    seam = (np.abs((v * n) % 1 - 0.5) > 0.47).astype(np.float32)
    return shade * (0.8 + 0.2 * _fbm(rng, s)) * (1 - 0.5 * seam)


def _tiles(rng: np.random.Generator, s: int) -> np.ndarray:
    u, v = _coords(s)
    n = int(rng.choice([2, 4, 8]))
    grout = ((np.abs((u * n) % 1 - 0.5) > 0.46) | (np.abs((v * n) % 1 - 0.5) > 0.46)).astype(np.float32)
    return (0.92 + 0.08 * _fbm(rng, s)) * (1 - 0.45 * grout)


def _checker(rng: np.random.Generator, s: int) -> np.ndarray:
    u, v = _coords(s)
    n = int(rng.choice([2, 4, 8]))
    c = ((np.floor(u * n) + np.floor(v * n)) % 2).astype(np.float32)
    return 0.45 + 0.55 * c


def _stripes(rng: np.random.Generator, s: int) -> np.ndarray:
    u, v = _coords(s)
    n = int(rng.choice([4, 8, 16]))
    t = u if rng.random() < 0.5 else (u + v) % 1.0
    return 0.55 + 0.45 * (np.sin(2 * np.pi * n * t) > 0)


def _noise(rng: np.random.Generator, s: int) -> np.ndarray:
    return 0.6 + 0.4 * _fbm(rng, s)


def _marble(rng: np.random.Generator, s: int) -> np.ndarray:
    u, v = _coords(s)
    veins = np.abs(np.sin(2 * np.pi * (2 * u + 3 * _fbm(rng, s))))
    return 0.7 + 0.3 * veins**0.3


def _fabric(rng: np.random.Generator, s: int) -> np.ndarray:
    u, v = _coords(s)
    n = int(rng.choice([16, 32]))
    weave = 0.5 + 0.25 * np.sin(2 * np.pi * n * u) + 0.25 * np.sin(2 * np.pi * n * v)
    return 0.7 + 0.2 * weave + 0.1 * _fbm(rng, s)


def _dots(rng: np.random.Generator, s: int) -> np.ndarray:
    u, v = _coords(s)
    n = int(rng.choice([3, 4, 6]))
    d = np.hypot((u * n) % 1 - 0.5, (v * n) % 1 - 0.5)
    return np.where(d < rng.uniform(0.15, 0.35), 0.45, 1.0).astype(np.float32)


def _brick(rng: np.random.Generator, s: int) -> np.ndarray:
    u, v = _coords(s)
    rows = int(rng.choice([4, 8]))
    r = np.floor(v * rows)
    shifted = (u * rows / 2 + 0.5 * (r % 2)) % 1
    mortar = (np.abs((v * rows) % 1 - 0.5) > 0.42) | (np.abs(shifted - 0.5) > 0.46)
    return (0.8 + 0.2 * _fbm(rng, s)) * np.where(mortar, 0.6, 1.0)


def _grid(rng: np.random.Generator, s: int) -> np.ndarray:
    u, v = _coords(s)
    n = int(rng.choice([8, 16]))
    lines = (np.abs((u * n) % 1 - 0.5) > 0.42) | (np.abs((v * n) % 1 - 0.5) > 0.42)
    return np.where(lines, 0.7, 1.0).astype(np.float32)


def _plaster(rng: np.random.Generator, s: int) -> np.ndarray:
    return 0.88 + 0.12 * _fbm(rng, s)


PATTERNS: dict[str, Callable[[np.random.Generator, int], np.ndarray]] = {
    "wood": _wood,
    "planks": _planks,
    "tiles": _tiles,
    "checker": _checker,
    "stripes": _stripes,
    "noise": _noise,
    "marble": _marble,
    "fabric": _fabric,
    "dots": _dots,
    "brick": _brick,
    "grid": _grid,
    "plaster": _plaster,
}


def parse_name(name: str) -> tuple[str, int]:
    kind, _, variant = name.partition("/")
    if kind not in PATTERNS or not variant.isdigit():
        raise InvalidInputError(f"texture name {name!r} is not 'kind/variant' with kind in {sorted(PATTERNS)}")
    return kind, int(variant)


def texture_image(name: str, size: int = TEXTURE_SIZE) -> np.ndarray:
    """The RGB uint8 (size, size, 3) image of a texture (deterministic in its name)."""
    kind, variant = parse_name(name)
    rng = np.random.default_rng([_GENERATOR_VERSION, list(PATTERNS).index(kind), variant])
    lum = np.clip(PATTERNS[kind](rng, size), 0.0, 1.0)
    # a faint second hue so tinted surfaces are not perfectly monochrome
    hue = 1.0 + 0.06 * (rng.random(3) - 0.5)
    rgb = np.clip(lum[..., None] * hue[None, None, :], 0, 1)
    return (rgb * 255).astype(np.uint8)


def texture_path(name: str) -> Path:
    """Path of the texture's PNG in the cache, generated on first use."""
    kind, variant = parse_name(name)
    path = cache_dir() / f"v{_GENERATOR_VERSION}_{kind}_{variant}.png"
    if not path.exists():
        ok, data = cv2.imencode(".png", texture_image(name)[:, :, ::-1])
        if not ok:
            raise OSError(f"could not encode texture {name}")
        atomic_write_bytes(path, data.tobytes())
    return path
