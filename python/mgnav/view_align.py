"""Where was the goal image taken, seen from here? Direct alignment of the goal view against the current RGB-D.

The goal image's textured pixels, lifted to 3-D with its predicted monocular depth, are moved by a hypothesised planar
pose of the goal camera (forward, left, yaw in the robot frame; both cameras share height and have no pitch) and
projected into the current view. A pixel is consistent when it lands in the view, in front of the camera, where
the depth sensor reads about the same depth, and where the image has about the same brightness. The hypothesis
with the most consistent goal pixels wins; their fraction is its score.

Unlike a floor scan, the whole image takes part: furniture heights, edges and textures pin down a slide along
a wall that a scan of the same wall cannot. A coarse grid over the search box is refined twice around the best.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from mgnav.errors import InvalidInputError
from mgnav.frames import focal_length
from mgnav.perception.images import as_image

SIZE = 64  # pixels a side the alignment works at (the monocular depth model's output size)


@dataclass(frozen=True)
class ViewAlignment:
    """The goal camera's pose in the current robot frame, and how well the views agree there."""

    forward: float
    left: float
    yaw: float  # radians, counter-clockwise from the current heading
    score: float  # fraction of the goal image's textured pixels consistent with the current view
    overlap: float  # fraction of them that land in the current view at all

    @property
    def pose(self) -> tuple[float, float, float]:
        return (self.forward, self.left, self.yaw)


@dataclass(frozen=True)
class AlignConfig:
    forward: tuple[float, float] = (-0.5, 3.5)  # metres: where the goal camera may be, ahead of the agent
    left: tuple[float, float] = (-1.5, 1.5)
    yaw_deg: float = 60.0  # largest heading difference searched
    step: float = 0.25  # coarse grid spacing in metres (yaw: `yaw_step_deg`), halved at each refinement
    yaw_step_deg: float = 7.5
    refinements: int = 2
    depth_tolerance: float = 0.15  # relative depth difference still counted as the same surface
    grey_tolerance: float = 0.1  # brightness difference (0-1) still counted as the same surface
    max_depth: float = 6.0  # goal pixels predicted farther are left out (monocular depth is poor there)
    stride: int = 2  # every stride-th goal pixel in each direction takes part (the current view stays whole)
    min_gradient: float = 0.03  # goal pixels on flatter brightness (bare walls, floor) are left out: they
    # agree with any hypothesis that slides along them


class GoalViewAligner:
    """`align(rgb, depth)` estimates where `goal_rgb` (with its predicted depth) was taken from."""

    def __init__(self, goal_rgb: np.ndarray, goal_depth: np.ndarray, hfov_deg: float,
                 config: AlignConfig | None = None):
        self.config = config or AlignConfig()
        self.focal = focal_length(SIZE, _positive(hfov_deg, "hfov_deg"))
        grey = _grey(goal_rgb, "goal_rgb")
        depth = _depth(goal_depth, "goal_depth")
        rays_x, rays_y = _rays(self.focal)
        keep = (depth > 0.1) & (depth < self.config.max_depth)
        gx, gy = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3) / 8.0, cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3) / 8.0
        keep &= np.hypot(gx, gy) > self.config.min_gradient
        sparse = np.zeros_like(keep)
        sparse[:: self.config.stride, :: self.config.stride] = True
        keep &= sparse
        z = depth[keep]
        # Goal camera points in the goal robot frame: forward = camera z, left = -camera x; height = camera y.
        self._fwd, self._left, self._down = z, -rays_x[keep] * z, rays_y[keep] * z
        self._grey = grey[keep]

    @property
    def points(self) -> int:
        return int(self._fwd.size)

    def align(self, rgb: np.ndarray, depth: np.ndarray) -> ViewAlignment | None:
        """Best pose of the goal camera in the current robot frame; None when the goal image has too few
        usable pixels to say anything."""
        if self.points < 64:
            return None
        c = self.config
        grey = _grey(rgb, "rgb")
        sensed = _depth(depth, "depth")
        f0, f1 = c.forward
        l0, l1 = c.left
        yaw_max, step, yaw_step = math.radians(c.yaw_deg), c.step, math.radians(c.yaw_step_deg)
        centre = None
        for _ in range(c.refinements + 1):
            if centre is None:
                fs = np.arange(f0, f1 + 1e-9, step)
                ls = np.arange(l0, l1 + 1e-9, step)
                ys = np.arange(-yaw_max, yaw_max + 1e-9, yaw_step)
            else:
                fs = centre[0] + step * np.arange(-2, 3)
                ls = centre[1] + step * np.arange(-2, 3)
                ys = centre[2] + yaw_step * np.arange(-2, 3)
            hyp = np.stack(np.meshgrid(fs, ls, ys, indexing="ij"), axis=-1).reshape(-1, 3)
            score, overlap = self._scores(hyp, grey, sensed)
            best = int(np.argmax(score))
            centre, best_score, best_overlap = hyp[best], float(score[best]), float(overlap[best])
            step, yaw_step = step / 2.0, yaw_step / 2.0
        return ViewAlignment(float(centre[0]), float(centre[1]), float(centre[2]), best_score, best_overlap)

    def _scores(self, hyp: np.ndarray, grey: np.ndarray, sensed: np.ndarray, chunk: int = 256):
        c, n = self.config, float(self.points)
        scores, overlaps = np.empty(len(hyp)), np.empty(len(hyp))
        for a in range(0, len(hyp), chunk):
            h = hyp[a:a + chunk]
            cos, sin = np.cos(h[:, 2:3]), np.sin(h[:, 2:3])
            fwd = h[:, 0:1] + cos * self._fwd - sin * self._left  # (H, P) in the current robot frame
            left = h[:, 1:2] + sin * self._fwd + cos * self._left
            front = fwd > 0.1
            z = np.where(front, fwd, 1.0)
            u = np.floor(SIZE / 2.0 - self.focal * left / z).astype(np.int64)
            v = np.floor(SIZE / 2.0 + self.focal * self._down / z).astype(np.int64)
            inside = front & (u >= 0) & (u < SIZE) & (v >= 0) & (v < SIZE)
            u, v = np.where(inside, u, 0), np.where(inside, v, 0)
            same_depth = np.abs(sensed[v, u] - z) < c.depth_tolerance * z
            same_grey = np.abs(grey[v, u] - self._grey) < c.grey_tolerance
            scores[a:a + chunk] = (inside & same_depth & same_grey).sum(axis=1) / n
            overlaps[a:a + chunk] = inside.sum(axis=1) / n
        return scores, overlaps


def _rays(focal: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel (x / z, y / z) of a SIZE x SIZE pinhole camera, pixel centres (x right, y down)."""
    centres = (np.arange(SIZE) + 0.5 - SIZE / 2.0) / focal
    return np.broadcast_to(centres[None, :], (SIZE, SIZE)), np.broadcast_to(centres[:, None], (SIZE, SIZE))


def _grey(rgb: np.ndarray, name: str) -> np.ndarray:
    grey = cv2.cvtColor(as_image(rgb, name), cv2.COLOR_RGB2GRAY)
    return cv2.resize(grey, (SIZE, SIZE), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0


def _depth(depth: np.ndarray, name: str) -> np.ndarray:
    d = np.asarray(depth, dtype=np.float32)
    if d.ndim == 3 and d.shape[2] == 1:
        d = d[..., 0]
    if d.ndim != 2:
        raise InvalidInputError(f"{name} must be a (H, W) or (H, W, 1) depth image in metres, got shape {d.shape}")
    if not np.all(np.isfinite(d)):
        raise InvalidInputError(f"{name} holds non-finite values")
    # Nearest neighbour keeps depth edges sharp (an average would invent surfaces between objects).
    return cv2.resize(d, (SIZE, SIZE), interpolation=cv2.INTER_NEAREST) if d.shape != (SIZE, SIZE) else d


def _positive(value: float, name: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and 0 < v < 180):
        raise InvalidInputError(f"{name} must be in (0, 180), got {value!r}")
    return v


class GoalViewWatch:
    """Turns a stream of alignments into goal estimates one can act on: an alignment counts when it scores at
    least `min_score`, and a goal is confirmed when two counted alignments (of two calls) put the goal camera
    within `confirm_radius` metres of each other (one alone is wrong too often where walls are bare)."""

    def __init__(self, aligner: GoalViewAligner, min_score: float, confirm_radius: float):
        self.aligner, self.min_score, self.confirm_radius = aligner, float(min_score), float(confirm_radius)
        self.log: list[tuple[float, ...]] = []  # (x, z, yaw, score) of the goal camera, every alignment
        self._guess: tuple[float, float, float] | None = None

    def update(self, rgb: np.ndarray, depth: np.ndarray,
               pose: tuple[float, float, float]) -> tuple[float, float, float] | None:
        """Aligns one view taken at planar `pose` (x, z, yaw); the confirmed goal camera pose in that frame, or
        None."""
        from mgnav.frames import compose

        found = self.aligner.align(rgb, depth)
        if found is None:
            return None
        goal = compose(pose, found.pose)
        self.log.append((*goal, found.score))
        if found.score < self.min_score:
            return None
        guess, self._guess = self._guess, goal
        if guess is None or math.dist(guess[:2], goal[:2]) > self.confirm_radius:
            return None
        return goal
