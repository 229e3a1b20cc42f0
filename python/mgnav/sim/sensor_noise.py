"""Depth and RGB sensor noise for the hard world, applied to rendered frames (any renderer's).

Depth follows the idea of the Redwood depth noise model (Choi et al., CVPR 2015, as habitat-sim implements it in
`habitat_sim/sensors/noise_models/redwood_depth_noise_model.py`): a structured-light sensor measures disparity,
not depth, so each pixel (1) is read from a slightly jittered position (0.25 px std), (2) at half resolution
(2 x 2 blocks share one reading), (3) gets Gaussian noise in disparity (std 1/36 of a disparity unit, disparity =
35.13 / depth for the 640 x 480 sensor the model was fitted to) and (4) is quantised to 1/8 of a disparity unit,
so the error grows with the square of the distance (about 7 mm std and 3 cm steps at 3 m, 9 cm steps at 5 m).
Redwood's per-pixel undistortion table (a measured lens-dependent scale) is left out. On top of that, as real
sensors do: no return beyond `max_range` or at the renderer's clip value, returns lost at depth edges (a jump of
more than `edge_jump` metres to a neighbour; stereo and structured light lose the occluded side), random pixel
dropouts and a few elliptical holes per frame (dark, shiny or transparent surfaces). A lost return reads 0, as
Habitat's and most drivers' do.

RGB gets Gaussian read noise per pixel and channel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from mgnav.errors import InvalidInputError

REDWOOD_BASELINE_FOCAL = 35.130  # disparity units * metres, of the sensor the Redwood model was fitted to
REDWOOD_DISPARITY_STD = 0.027778  # disparity units
REDWOOD_QUANT = 8.0  # disparity steps per unit
REDWOOD_PIXEL_JITTER = 0.25  # pixels


def _check(cls_name: str, name: str, value: object, lo: float, hi: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or not lo <= value <= hi:
        raise InvalidInputError(f"{cls_name}.{name} {value!r}: expected a number in [{lo:g}, {hi:g}]")


@dataclass(frozen=True)
class DepthNoise:
    """All zero: the rendered depth as is."""

    redwood_multiplier: float = 0.0  # scales the pixel jitter and the disparity noise (0: neither, no quantisation)
    downsample: int = 1  # block side of the readings (Redwood: 2)
    max_range: float = 0.0  # metres; farther returns are lost (0: keep all)
    edge_jump: float = 0.0  # metres; pixels next to a larger depth jump may lose their return (0: never)
    edge_dropout: float = 0.0  # probability that such an edge pixel loses its return
    dropout: float = 0.0  # probability that any pixel loses its return
    holes_per_frame: float = 0.0  # mean number (Poisson) of elliptical holes per frame
    hole_radius: tuple[float, float] = (0.02, 0.08)  # hole semi-axes, as fractions of the image width

    def __post_init__(self) -> None:
        n = "depth"
        _check(n, "redwood_multiplier", self.redwood_multiplier, 0, 10)
        if isinstance(self.downsample, bool) or not isinstance(self.downsample, int) or not 1 <= self.downsample <= 8:
            raise InvalidInputError(f"depth.downsample {self.downsample!r}: expected a whole number in [1, 8]")
        _check(n, "max_range", self.max_range, 0, 1000)
        _check(n, "edge_jump", self.edge_jump, 0, 100)
        for f in ("edge_dropout", "dropout"):
            _check(n, f, getattr(self, f), 0, 1)
        _check(n, "holes_per_frame", self.holes_per_frame, 0, 100)
        r = self.hole_radius
        if (not isinstance(r, (tuple, list)) or len(r) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in r)
                or not 0 < r[0] <= r[1] <= 1):
            raise InvalidInputError(f"depth.hole_radius {r!r}: expected [low, high] with 0 < low <= high <= 1")
        object.__setattr__(self, "hole_radius", (float(r[0]), float(r[1])))

    @property
    def enabled(self) -> bool:
        return bool(self.redwood_multiplier or self.downsample > 1 or self.max_range or self.edge_dropout
                    or self.dropout or self.holes_per_frame)

    def apply(self, depth: np.ndarray, rng: np.random.Generator, clip: float | None = None) -> np.ndarray:
        """Noisy copy of a metric depth frame (H, W) or (H, W, 1); `clip` is the renderer's no-hit value."""
        d = np.asarray(depth, dtype=np.float32)
        shape = d.shape
        d = d.reshape(shape[0], shape[1])
        h, w = d.shape
        rows, cols = np.mgrid[0:h, 0:w].astype(np.float32)
        if self.redwood_multiplier:
            jitter = rng.normal(0.0, REDWOOD_PIXEL_JITTER * self.redwood_multiplier, (2, h, w)).astype(np.float32)
            rows, cols = rows + jitter[0], cols + jitter[1]
        r = np.clip(np.rint(rows), 0, h - 1).astype(np.int64)
        c = np.clip(np.rint(cols), 0, w - 1).astype(np.int64)
        if self.downsample > 1:
            r, c = r - r % self.downsample, c - c % self.downsample
        out = d[r, c]
        lost = ~np.isfinite(out) | (out <= 0)
        if clip is not None:
            lost |= out >= clip * 0.999
        if self.max_range:
            lost |= out > self.max_range
        if self.redwood_multiplier:
            with np.errstate(divide="ignore", invalid="ignore"):
                disparity = REDWOOD_BASELINE_FOCAL / out
                disparity += rng.normal(0.0, REDWOOD_DISPARITY_STD * self.redwood_multiplier, (h, w))
                steps = np.rint(disparity * REDWOOD_QUANT)
                lost |= ~(steps > 0)
                out = np.where(steps > 0, REDWOOD_BASELINE_FOCAL * REDWOOD_QUANT / np.maximum(steps, 1), 0.0)
        if self.edge_dropout and self.edge_jump:
            lost |= edge_pixels(d, self.edge_jump) & (rng.random((h, w)) < self.edge_dropout)
        if self.dropout:
            lost |= rng.random((h, w)) < self.dropout
        if self.holes_per_frame:
            lost |= holes(h, w, rng, self.holes_per_frame, self.hole_radius)
        out = np.where(lost, 0.0, out).astype(np.float32)
        return out.reshape(shape)


def edge_pixels(depth: np.ndarray, jump: float) -> np.ndarray:
    """Pixels with a 4-neighbour more than `jump` metres farther or nearer."""
    d = np.asarray(depth, dtype=np.float32)
    edge = np.zeros(d.shape, dtype=bool)
    dv = np.abs(np.diff(d, axis=0)) > jump
    dh = np.abs(np.diff(d, axis=1)) > jump
    edge[1:] |= dv
    edge[:-1] |= dv
    edge[:, 1:] |= dh
    edge[:, :-1] |= dh
    return edge


def holes(h: int, w: int, rng: np.random.Generator, mean: float, radius: tuple[float, float]) -> np.ndarray:
    """A mask of Poisson(`mean`) filled ellipses at random places, semi-axes drawn in `radius` * width."""
    mask = np.zeros((h, w), dtype=np.uint8)
    for _ in range(int(rng.poisson(mean))):
        cx, cy = int(rng.integers(w)), int(rng.integers(h))
        ax = (max(1, int(round(rng.uniform(*radius) * w))), max(1, int(round(rng.uniform(*radius) * w))))
        cv2.ellipse(mask, (cx, cy), ax, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    return mask.astype(bool)


@dataclass(frozen=True)
class RgbNoise:
    std: float = 0.0  # Gaussian read noise per pixel and channel (0-255 scale)

    def __post_init__(self) -> None:
        _check("rgb", "std", self.std, 0, 100)

    @property
    def enabled(self) -> bool:
        return self.std > 0

    def apply(self, rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        noisy = np.asarray(rgb, dtype=np.float32) + rng.normal(0.0, self.std, np.shape(rgb)).astype(np.float32)
        return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
