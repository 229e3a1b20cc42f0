"""The goal object of an InstanceImageNav episode, recognised in the agent's own views.

An InstanceImageNav goal image is a close view of one object instance, taken facing it, so the instance is the
one the image's centre column runs through. Its category and object embedding (the same embedding the graph's
nodes store) are kept at reset; in image-goal mode each view's instances of that category are compared with it.
A sighting carries the object's distance from the depth sensor (the median over its mask) and its bearing, so
the agent can stop when the object is near, or walk up to it when the policy stops (or dithers) too far away.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mgnav.errors import InvalidInputError
from mgnav.frames import focal_length


@dataclass(frozen=True)
class Sighting:
    similarity: float  # cosine between the view's instance and the goal object's embedding
    distance: float  # metres: median sensor depth over the instance's mask
    forward_left: tuple[float, float]  # robot-frame position of the mask's depth-weighted centre


@dataclass(frozen=True)
class GoalObject:
    category: int
    embedding: np.ndarray  # (C,) L2-normalised

    @classmethod
    def from_goal_image(cls, instances, categories: np.ndarray, embeddings: np.ndarray, band: float = 0.25) -> GoalObject | None:
        """The instance covering most of the central vertical band (a `band` fraction of the width) of the
        goal image; None when no instance reaches it."""
        if not instances:
            return None
        w = instances[0].mask.shape[1]
        lo, hi = int(round(w * (0.5 - band / 2))), int(round(w * (0.5 + band / 2)))
        cover = [int(inst.mask[:, lo:hi].sum()) for inst in instances]
        k = int(np.argmax(cover))
        if cover[k] == 0:
            return None
        return cls(int(categories[k]), np.asarray(embeddings[k], dtype=np.float32))

    def find(self, instances, categories: np.ndarray, embeddings: np.ndarray, depth: np.ndarray, hfov_deg: float) -> Sighting | None:
        """The best-matching instance of the goal's category in one view, or None when there is none (or its
        mask has no valid depth)."""
        depth = np.asarray(depth, dtype=np.float32)
        if depth.ndim == 3:
            depth = depth[..., 0]
        same = np.flatnonzero(np.asarray(categories) == self.category)
        if same.size == 0:
            return None
        sims = np.asarray(embeddings)[same] @ self.embedding
        k = int(same[int(np.argmax(sims))])
        mask = instances[k].mask
        if mask.shape != depth.shape:
            raise InvalidInputError(f"depth of shape {depth.shape} does not match the instance masks {mask.shape}")
        d = depth[mask]
        d = d[np.isfinite(d) & (d > 0)]
        if d.size == 0:
            return None
        distance = float(np.median(d))
        h, w = mask.shape
        f = focal_length(w, hfov_deg)
        cols = np.nonzero(mask)[1]
        lateral = float(np.median(cols)) + 0.5 - w / 2  # pixels right of the optical axis
        return Sighting(float(sims.max()), distance, (distance, -distance * lateral / f))
