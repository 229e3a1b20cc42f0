"""A top-down drawing surface in world coordinates (x right, z down the image, as seen from above with
Habitat's -z forward pointing up the picture), with the few primitives every MG-Nav picture uses."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

# Colours (RGB) shared by every picture so that a legend means the same thing everywhere.
NODE = (40, 90, 200)
EDGE = (120, 150, 220)
BLOCKED = (220, 40, 40)
PLAN = (250, 160, 0)
TRAJECTORY = (200, 30, 160)
START = (30, 170, 60)
GOAL = (230, 40, 40)
OBSTACLE = (90, 90, 90)
HOP = (20, 20, 20)
DETOUR = (0, 170, 200)
REJECTED = (150, 0, 200)


@dataclass
class Canvas:
    image: np.ndarray  # (H, W, 3) uint8 RGB
    xmin: float
    zmin: float
    scale: float  # pixels per metre

    @classmethod
    def blank(cls, xmin: float, zmin: float, xmax: float, zmax: float, scale: float = 40.0,
              margin: float = 0.5) -> Canvas:
        xmin, zmin, xmax, zmax = xmin - margin, zmin - margin, xmax + margin, zmax + margin
        w = max(8, int(np.ceil((xmax - xmin) * scale)))
        h = max(8, int(np.ceil((zmax - zmin) * scale)))
        return cls(np.full((h, w, 3), 255, np.uint8), xmin, zmin, scale)

    @classmethod
    def around(cls, points_xz: np.ndarray, scale: float = 40.0, margin: float = 0.8) -> Canvas:
        p = np.asarray(points_xz, dtype=np.float64).reshape(-1, 2)
        if len(p) == 0:
            return cls.blank(-1, -1, 1, 1, scale, margin)
        return cls.blank(p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max(), scale, margin)

    def px(self, xz) -> np.ndarray:
        p = np.asarray(xz, dtype=np.float64).reshape(-1, 2)
        return np.round(np.c_[(p[:, 0] - self.xmin) * self.scale, (p[:, 1] - self.zmin) * self.scale]).astype(np.int32)

    def polyline(self, xz, color, thickness: int = 2) -> None:
        pts = self.px(xz)
        if len(pts) >= 2:
            cv2.polylines(self.image, [pts.reshape(-1, 1, 2)], False, color, thickness, cv2.LINE_AA)

    def segments(self, a_xz, b_xz, color, thickness: int = 1) -> None:
        for a, b in zip(self.px(a_xz), self.px(b_xz)):
            cv2.line(self.image, tuple(int(v) for v in a), tuple(int(v) for v in b), color, thickness, cv2.LINE_AA)

    def dots(self, xz, color, radius: int = 4, filled: bool = True) -> None:
        for p in self.px(xz):
            cv2.circle(self.image, tuple(int(v) for v in p), radius, color, -1 if filled else 1, cv2.LINE_AA)

    def circles(self, xz, radius_m: float, color) -> None:
        for p in self.px(xz):
            cv2.circle(self.image, tuple(int(v) for v in p), max(1, int(radius_m * self.scale)), color, 1, cv2.LINE_AA)

    def markers(self, xz, color, size: int = 8, shape: int = cv2.MARKER_STAR) -> None:
        """One OpenCV marker (`cv2.MARKER_*`, default a star) at each point."""
        for p in self.px(xz):
            cv2.drawMarker(self.image, tuple(int(v) for v in p), color, shape, size * 2, 2, cv2.LINE_AA)

    def label(self, text: str, xy: tuple[int, int], color=(0, 0, 0), scale: float = 0.4) -> None:
        cv2.putText(self.image, text, xy, cv2.FONT_HERSHEY_SIMPLEX, scale, color, 1, cv2.LINE_AA)

    def legend(self, entries: list[tuple[str, tuple[int, int, int]]]) -> None:
        """Appends a legend strip under the map (two columns), so it never hides what is drawn."""
        rows = (len(entries) + 1) // 2
        strip = np.full((8 + 15 * rows, self.image.shape[1], 3), 255, np.uint8)
        top = self.image.shape[0]
        self.image = np.concatenate([self.image, strip], axis=0)
        half = self.image.shape[1] // 2
        for i, (text, color) in enumerate(entries):
            x, y = 6 + (i % 2) * half, top + 12 + 15 * (i // 2)
            cv2.rectangle(self.image, (x, y - 8), (x + 10, y + 2), color, -1)
            self.label(text, (x + 16, y + 1), scale=0.35)


def save_png(path, image: np.ndarray) -> None:
    from mgnav.io_utils import atomic_write_bytes

    ok, data = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError(f"could not encode {path} as PNG")
    atomic_write_bytes(path, data.tobytes())
