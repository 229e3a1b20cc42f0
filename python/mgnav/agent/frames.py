"""What the agent reads of an observation: its robot's frames, checked, in metres, at the models' input size.

The shipped models take square frames of one size and field of view (the policy card's `obs_size`, 128 x 128,
and its `hfov`, else the built-in camera's 90 degrees they were trained at). A camera wider than that is cropped
to its central part of the model's field of view (and the model's aspect), then resized, so the models see
objects at the scale they were trained on; a narrower camera is only cropped to the model's aspect, then resized
(it cannot be widened: its frames reach the models zoomed in). `FramePrep.view` is the embodiment of the frames
it delivers (the crop's field of view, the model's size), and every geometric reader of those frames (scan
matcher, critic, goal watches) is given it, so each uses the true intrinsics of the frame it reads. Depth that
arrives normalised is converted to metres with the embodiment's range; depth that looks normalised while the
embodiment says metres is refused (`Embodiment.check_depth`). Frames already at the input size and field of view
pass through untouched.
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np

from mgnav.embodiment import DEFAULT, Embodiment
from mgnav.errors import InvalidInputError


def model_input_size(policy: Any) -> tuple[int, int] | None:
    """(H, W) the policy takes, as its config states; None (frames pass at their own size) for one without."""
    size = getattr(getattr(policy, "config", None), "obs_size", None)
    if size is None:
        return None
    return int(size[0]), int(size[1])


def model_input_hfov(policy: Any) -> float | None:
    """Horizontal field of view (degrees) the policy's models were trained at: its card's `hfov`, else the
    built-in camera's (the shipped models'); None for a policy without a card (frames pass as they are)."""
    config = getattr(policy, "config", None)
    if getattr(config, "obs_size", None) is None:
        return None
    return float(getattr(config, "hfov", DEFAULT.rgb_hfov))


def crop_box(shape: tuple[int, ...], hfov: float, to_hfov: float, aspect: float) -> tuple[int, int, int, int]:
    """(top, left, height, width) of the centred part of a frame of `shape` (H, W, ...) at `hfov` with height /
    width `aspect` that spans about `to_hfov` degrees, or less where the frame is narrower (a crop cannot widen
    it). Always the model's aspect: a frame of another shape squashed to the input would have non-square pixels,
    and every geometric reader assumes square ones. The box keeps the frame's centre (same parity), so its
    principal point stays centred."""
    h, w = int(shape[0]), int(shape[1])
    cw = w * min(1.0, math.tan(math.radians(to_hfov) / 2) / math.tan(math.radians(hfov) / 2))
    ch = cw * aspect
    if ch > h:  # too short for that width: the full height, and the width that keeps the aspect
        ch, cw = float(h), h / aspect

    def centred(n: int, want: float) -> int:
        return max(1, n - 2 * round((n - want) / 2))

    bh, bw = centred(h, ch), centred(w, cw)
    return (h - bh) // 2, (w - bw) // 2, bh, bw


def box_hfov(width: int, box_width: int, hfov: float) -> float:
    """Horizontal field of view of `box_width` central pixels of a `width`-pixel frame at `hfov` degrees."""
    if box_width == width:
        return hfov  # exactly: an uncropped frame keeps the embodiment's number
    return math.degrees(2 * math.atan(box_width / width * math.tan(math.radians(hfov) / 2)))


# Views of an episode whose depth together must look metric (see FramePrep._check_units): a full turn in place,
# the built-in robot's here; `FramePrep.units_frames` is its own robot's.
UNITS_FRAMES = DEFAULT.turns_for(360.0)


class FramePrep:
    """Turns observations of `embodiment` into the (rgb, metric depth, instance ids) the agent's parts read."""

    def __init__(self, embodiment: Embodiment, size: tuple[int, int] | None, hfov: float | None = None) -> None:
        """`size` (H, W) and `hfov` are the models' input (`model_input_size`, `model_input_hfov`); None keeps
        every frame's own size / field of view."""
        self.embodiment = e = embodiment
        self.size = size  # (H, W); None keeps every frame's own size
        self.hfov = hfov if size is not None else None  # without a size nothing is cropped either
        self.units_frames = e.turns_for(360.0)
        self.view = self._view()
        self.reset()

    def _view(self) -> Embodiment:
        """The embodiment of the delivered frames: cropped fields of view (computed on the embodiment's own
        frame sizes), the models' input size."""
        e = self.embodiment
        if self.size is None:
            return e
        rgb_hfov = box_hfov(e.rgb_width, self._box((e.rgb_height, e.rgb_width), e.rgb_hfov)[3], e.rgb_hfov)
        depth_hfov = box_hfov(e.depth_width, self._box((e.depth_height, e.depth_width), e.depth_hfov)[3], e.depth_hfov)
        h, w = self.size
        return e.replace(rgb_width=w, rgb_height=h, depth_width=w, depth_height=h, rgb_hfov=rgb_hfov,
                         depth_hfov=depth_hfov)

    def _box(self, shape: tuple[int, ...], hfov: float) -> tuple[int, int, int, int]:
        if self.hfov is None or self.size is None:
            return 0, 0, int(shape[0]), int(shape[1])
        return crop_box(shape, hfov, self.hfov, self.size[0] / self.size[1])

    def _crop(self, a: np.ndarray, hfov: float) -> np.ndarray:
        top, left, bh, bw = self._box(a.shape, hfov)
        if (bh, bw) == a.shape[:2]:
            return a
        return a[top:top + bh, left:left + bw]

    def observation(self, observation: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, Any]:
        # Units, not sizes, are checked: any resolution of the embodiment's field of view has true intrinsics.
        if "depth" not in observation:
            raise InvalidInputError("observation has no 'depth'")
        self._check_units(observation["depth"])
        rgb = self.goal(np.asarray(observation["rgb"]))
        depth = self._crop(self.embodiment.depth_to_metres(observation["depth"]), self.embodiment.depth_hfov)
        if self.size is not None and depth.shape[:2] != self.size:
            depth = _nearest(depth, self.size)[..., None]
        instances = observation.get("instance")
        return rgb, depth, None if instances is None else self.labels(instances)

    def depth_on_rgb(self, depth: np.ndarray) -> np.ndarray:
        """A delivered depth frame seen through the delivered RGB frame's camera (both cameras sit at one place
        and look one way: a depth camera wider than the RGB one is cropped to the RGB's field of view and resized
        to its size), so pixel masks of the RGB frame index it; at `view.rgb_hfov`. The frame itself when the
        cameras agree (or the RGB camera is the wider one, which a crop cannot fix)."""
        v = self.view
        if v.rgb_hfov >= v.depth_hfov:
            return depth
        top, left, bh, bw = crop_box(depth.shape, v.depth_hfov, v.rgb_hfov, v.rgb_height / v.rgb_width)
        out = _nearest(depth[top:top + bh, left:left + bw], (v.rgb_height, v.rgb_width))
        return out[..., None] if depth.ndim == 3 else out

    def reset(self) -> None:
        """A new episode: the units check starts over."""
        self._seen, self._lo, self._hi = 0, np.inf, -np.inf

    def _check_units(self, depth: Any) -> None:
        e = self.embodiment
        if e.normalized_depth:
            e.check_depth(depth, "observation['depth']")  # a reading above 1 already proves the units wrong
            return
        if self._seen >= self.units_frames:
            return
        # A metric camera facing a wall reads below 1 m, so one frame proves nothing: the first views of an
        # episode (the initial spin turns all the way round) must reach past 1 m somewhere.
        d = np.asarray(depth)
        if d.size == 0 or not np.issubdtype(d.dtype, np.floating):
            raise InvalidInputError(f"observation['depth'] must be a float array, got dtype {d.dtype} and shape {d.shape}")
        finite = d[np.isfinite(d)]
        if finite.size:
            self._lo, self._hi = min(self._lo, float(finite.min())), max(self._hi, float(finite.max()))
        self._seen += 1
        if self._seen == self.units_frames and np.isfinite(self._hi):
            e.check_depth(np.array([self._lo, self._hi], np.float32), f"depth of the first {self.units_frames} views")

    def goal(self, rgb: np.ndarray) -> np.ndarray:
        """An RGB frame (observation or goal image) at the input size (area-resized, as training sees)."""
        rgb = self._crop(rgb, self.embodiment.rgb_hfov)
        if self.size is None or rgb.shape[:2] == self.size:
            return rgb
        return cv2.resize(np.ascontiguousarray(rgb), (self.size[1], self.size[0]), interpolation=cv2.INTER_AREA)

    def labels(self, ids: Any) -> np.ndarray:
        """A per-pixel id image (instances) at the input size: nearest, so ids are never blended."""
        a = np.asarray(ids)
        if a.ndim == 2:
            a = self._crop(a, self.embodiment.rgb_hfov)  # the RGB camera's buffer
        if self.size is None or a.shape[:2] == self.size or a.ndim != 2:
            return a
        return _nearest(a.astype(np.int32), self.size)


def _nearest(a: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """A depth or id frame (H, W) or (H, W, 1) resized to `size` (H, W) by nearest neighbour, as (H, W): every
    value stays a real reading or id (no depths mixed at edges, no blended ids), so geometry stays exact."""
    flat = a[..., 0] if a.ndim == 3 else a
    return cv2.resize(np.ascontiguousarray(flat), (size[1], size[0]), interpolation=cv2.INTER_NEAREST)
