"""A classical image descriptor (HSV colour histogram + HOG, OpenCV) behind the Encoder interface: the
learning-free baseline the trained encoder is measured against.

OpenCV 5 no longer ships `HOGDescriptor`, so HOG is assembled here from OpenCV gradients: unsigned
orientations in 9 bins, 8 px cells, 2 x 2-cell blocks with L2-Hys normalisation (Dalal & Triggs).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from mgnav.errors import ConfigError
from mgnav.perception.encoder import Encoded, l2_normalise
from mgnav.perception.images import as_image_batch


@dataclass(frozen=True)
class ClassicalConfig:
    side: int = 64  # images are resized to side x side before description
    hue_bins: int = 8
    sat_bins: int = 4
    val_bins: int = 4
    grid: int = 4  # patch descriptors on a grid x grid partition, for mask-averaged object features


class ClassicalEncoder:
    """cls = [colour histogram | HOG] with each part L2-normalised, then the whole; patches = the same
    descriptor of each grid cell, so object embeddings work unchanged."""

    def __init__(self, config: ClassicalConfig = ClassicalConfig()) -> None:
        self.config = c = config
        if c.side % 16:
            raise ConfigError(f"ClassicalConfig.side={c.side} must be a multiple of 16 (8 px cells, 2 x 2 blocks)")
        cells = c.side // 8
        self.dim = c.hue_bins * c.sat_bins * c.val_bins + (cells - 1) ** 2 * 4 * 9
        self.name = f"classical-hsv{c.hue_bins}x{c.sat_bins}x{c.val_bins}-hog{c.side}"

    def _describe(self, rgb: np.ndarray) -> np.ndarray:
        c = self.config
        img = cv2.resize(rgb, (c.side, c.side), interpolation=cv2.INTER_AREA)
        hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
        hist = cv2.calcHist([hsv], [0, 1, 2], None, [c.hue_bins, c.sat_bins, c.val_bins], [0, 180, 0, 256, 0, 256])
        hist = np.sqrt(hist.ravel())  # Hellinger: square-rooted counts compare better under cosine
        hog = hog_descriptor(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY))
        return l2_normalise(np.concatenate([l2_normalise(hist), l2_normalise(hog)]))

    def encode(self, images: np.ndarray) -> Encoded:
        batch = as_image_batch(images)
        g = self.config.grid
        cls = np.empty((len(batch), self.dim), np.float32)
        patches = np.empty((len(batch), g, g, self.dim), np.float32)
        for b, img in enumerate(batch):
            cls[b] = self._describe(img)
            h, w = img.shape[:2]
            for i in range(g):
                for j in range(g):
                    cell = img[i * h // g : (i + 1) * h // g, j * w // g : (j + 1) * w // g]
                    patches[b, i, j] = self._describe(cell)
        return Encoded(cls=cls, patches=patches)


def hog_descriptor(gray: np.ndarray, cell: int = 8, bins: int = 9) -> np.ndarray:
    """HOG of a grayscale image whose sides are multiples of 2 * `cell`: overlapping 2 x 2-cell blocks (stride
    one cell), each L2-normalised, clipped at 0.2 and renormalised (L2-Hys)."""
    g = gray.astype(np.float32)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=1)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=1)
    mag, ang = cv2.cartToPolar(gx, gy, angleInDegrees=True)
    ang = np.mod(ang, 180.0)  # unsigned gradients
    # Linear interpolation between the two nearest orientation bins.
    pos = ang / (180.0 / bins) - 0.5
    lo = np.floor(pos).astype(np.int64)
    frac = pos - lo
    ch, cw = g.shape[0] // cell, g.shape[1] // cell
    hist = np.zeros((ch, cw, bins), np.float32)
    cy = (np.arange(g.shape[0]) // cell)[:, None].repeat(g.shape[1], 1)
    cx = (np.arange(g.shape[1]) // cell)[None, :].repeat(g.shape[0], 0)
    np.add.at(hist, (cy, cx, lo % bins), mag * (1 - frac))
    np.add.at(hist, (cy, cx, (lo + 1) % bins), mag * frac)
    blocks = np.concatenate(
        [hist[:-1, :-1], hist[:-1, 1:], hist[1:, :-1], hist[1:, 1:]], axis=-1
    ).reshape(-1, 4 * bins)
    blocks = blocks / np.sqrt((blocks**2).sum(1, keepdims=True) + 1e-6)
    blocks = np.minimum(blocks, 0.2)
    blocks = blocks / np.sqrt((blocks**2).sum(1, keepdims=True) + 1e-6)
    return blocks.ravel()
