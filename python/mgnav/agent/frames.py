"""What the agent reads of an observation: its robot's frames, checked, in metres, at the models' input size.

The shipped models take square frames of one size (the policy card's `obs_size`, 128 x 128 at 90 degrees).
Another camera's frames are resized to it, never cropped: a resize keeps the horizontal field of view, so every
geometric reader (scan matcher, critic, goal watches) uses the embodiment's hfov with the width of the frame it
reads and gets that frame's true intrinsics. Depth that arrives normalised is converted to metres with the
embodiment's range; depth that looks normalised while the embodiment says metres is refused
(`Embodiment.check_depth`). Frames already at the input size pass through untouched.
"""

from __future__ import annotations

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


# Views of an episode whose depth together must look metric (see FramePrep._check_units): a full turn in place,
# the built-in robot's here; `FramePrep.units_frames` is its own robot's.
UNITS_FRAMES = DEFAULT.turns_for(360.0)


class FramePrep:
    """Turns observations of `embodiment` into the (rgb, metric depth, instance ids) the agent's parts read."""

    def __init__(self, embodiment: Embodiment, size: tuple[int, int] | None) -> None:
        self.embodiment = embodiment
        self.size = size  # (H, W); None keeps every frame's own size
        self.units_frames = embodiment.turns_for(360.0)
        self.reset()

    def observation(self, observation: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, Any]:
        # Units, not sizes, are checked: any resolution of the embodiment's field of view has true intrinsics.
        if "depth" not in observation:
            raise InvalidInputError("observation has no 'depth'")
        self._check_units(observation["depth"])
        rgb = self.goal(np.asarray(observation["rgb"]))
        depth = self.embodiment.depth_to_metres(observation["depth"])
        if self.size is not None and depth.shape[:2] != self.size:
            # Nearest keeps every reading a real one (no mixed depths at edges), so geometry stays exact.
            flat = depth[..., 0] if depth.ndim == 3 else depth
            depth = cv2.resize(flat, (self.size[1], self.size[0]), interpolation=cv2.INTER_NEAREST)[..., None]
        instances = observation.get("instance")
        return rgb, depth, None if instances is None else self.labels(instances)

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
        if self.size is None or rgb.shape[:2] == self.size:
            return rgb
        return cv2.resize(rgb, (self.size[1], self.size[0]), interpolation=cv2.INTER_AREA)

    def labels(self, ids: Any) -> np.ndarray:
        """A per-pixel id image (instances) at the input size: nearest, so ids are never blended."""
        a = np.asarray(ids)
        if self.size is None or a.shape[:2] == self.size or a.ndim != 2:
            return a
        return cv2.resize(a.astype(np.int32), (self.size[1], self.size[0]), interpolation=cv2.INTER_NEAREST)
