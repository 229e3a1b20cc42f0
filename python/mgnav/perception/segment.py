"""The segmenter contract and the ground-truth segmenter with a realism profile.

`segment(rgb, instance_ids=None) -> list[Instance(mask bool (H, W), category int, score float)]`. The
ground-truth segmenter reads the simulator's instance buffer and degrades it the way a real open-vocabulary
segmenter errs (missed objects, wrong labels, loose masks, small objects lost), so results measured with it
are not those of a perfect oracle. `RealismProfile.hard()` (the hard world's) also confuses similar categories,
merges touching objects, splits objects and invents some (`mgnav.perception.segment_noise`). Learned segmenters
ignore `instance_ids`.
"""

from __future__ import annotations

import zlib
from dataclasses import asdict, dataclass
from typing import Protocol, runtime_checkable

import cv2
import numpy as np

from mgnav.errors import ConfigError, InvalidInputError
from mgnav.perception.images import as_image


@dataclass(frozen=True)
class Instance:
    mask: np.ndarray  # bool (H, W)
    category: int  # index into mgnav.sim.CATEGORIES
    score: float  # detector confidence in [0, 1]


@runtime_checkable
class Segmenter(Protocol):
    name: str

    def segment(self, rgb: np.ndarray, instance_ids: np.ndarray | None = None) -> list[Instance]: ...


@dataclass(frozen=True)
class RealismProfile:
    """How the ground truth is degraded. The default is meant to resemble Grounded-SAM on indoor scenes at
    128 px: about one object in seven missed, one in twenty mislabelled, masks a pixel short at the border,
    objects under 24 px dropped. `RealismProfile.perfect()` is the oracle, for ablations only."""

    miss_rate: float = 0.15
    confusion_rate: float = 0.05
    erode_px: int = 1
    min_area_px: int = 24
    score_floor: float = 0.3  # scores are drawn in [score_floor, 1]; confused labels score lower
    # The hard world's errors (all 0 by default; mgnav.perception.segment_noise):
    similar_rate: float = 0.0  # share of detections relabelled as a similar category (segment_noise.SIMILAR)
    merge_rate: float = 0.0  # share of touching pairs of detections reported as one (the larger one's label)
    split_rate: float = 0.0  # share of detections (of at least twice min_area) reported as two halves
    invent_rate: float = 0.0  # mean number (Poisson) of invented detections per frame, on undetected pixels

    def __post_init__(self) -> None:
        if not 0.0 <= self.invent_rate <= 10.0:
            raise ConfigError(f"RealismProfile.invent_rate={self.invent_rate} must lie in [0, 10]")
        for field in ("miss_rate", "confusion_rate", "score_floor", "similar_rate", "merge_rate", "split_rate"):
            v = getattr(self, field)
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"RealismProfile.{field}={v} must lie in [0, 1]")
        if self.erode_px < 0 or self.min_area_px < 0:
            raise ConfigError(f"RealismProfile: erode_px={self.erode_px}, min_area_px={self.min_area_px} must be >= 0")

    @classmethod
    def perfect(cls) -> RealismProfile:
        return cls(miss_rate=0.0, confusion_rate=0.0, erode_px=0, min_area_px=1, score_floor=1.0)

    @classmethod
    def hard(cls) -> RealismProfile:
        """The hard world's segmenter: the default's errors plus one detection in ten given a similar label, one
        touching pair in six merged, one object in twelve split and one invented object every seven frames."""
        return cls(similar_rate=0.1, merge_rate=0.15, split_rate=0.08, invent_rate=0.15)

    @property
    def structural(self) -> bool:
        return bool(self.similar_rate or self.merge_rate or self.split_rate or self.invent_rate)

    def key(self) -> str:
        # the hard fields join the key only when set, so the default profile keeps its cache keys
        items = [(k, v) for k, v in asdict(self).items()
                 if k not in ("similar_rate", "merge_rate", "split_rate", "invent_rate") or v]
        return "gt-" + "-".join(f"{k}{v}" for k, v in items)


class GroundTruthSegmenter:
    """Instances from the simulator's instance buffer, degraded by `profile`.

    `categories[i]` is the category id of instance id `i` (-1 for structure such as walls and floor, which is
    never reported). The degradation is a deterministic function of (`seed`, the frame's instance buffer), so
    re-running a tour gives the same detections whatever the order frames are processed in.
    """

    def __init__(
        self,
        categories: np.ndarray,
        profile: RealismProfile = RealismProfile(),
        seed: int = 0,
        num_categories: int | None = None,
    ) -> None:
        cats = np.asarray(categories)
        if cats.ndim != 1 or not np.issubdtype(cats.dtype, np.integer):
            raise InvalidInputError(f"categories: expected a 1-D integer array (instance id -> category), got {cats.dtype} {cats.shape}")
        self.categories = cats.astype(np.int64)
        self.num_categories = int(num_categories if num_categories is not None else max(int(cats.max(initial=-1)) + 1, 1))
        self.profile = profile
        self.seed = int(seed)
        self.name = f"{profile.key()}-s{self.seed}"

    def segment(self, rgb: np.ndarray, instance_ids: np.ndarray | None = None) -> list[Instance]:
        rgb = as_image(rgb)
        if instance_ids is None:
            raise InvalidInputError("instance_ids: the ground-truth segmenter needs the simulator's instance buffer")
        ids = np.asarray(instance_ids)
        if ids.ndim == 3 and ids.shape[-1] == 1:
            ids = ids[..., 0]
        if ids.shape != rgb.shape[:2] or not np.issubdtype(ids.dtype, np.integer):
            raise InvalidInputError(
                f"instance_ids: expected an integer array of shape {rgb.shape[:2]} (the image's), got {ids.dtype} {ids.shape}"
            )
        if ids.size and int(ids.max()) >= len(self.categories):
            raise InvalidInputError(f"instance_ids: id {int(ids.max())} has no category (table has {len(self.categories)})")
        p = self.profile
        rng = np.random.default_rng([self.seed, zlib.crc32(np.ascontiguousarray(ids, dtype=np.int32).tobytes())])
        kernel = np.ones((3, 3), np.uint8)
        out: list[Instance] = []
        for inst in np.unique(ids[ids >= 0]):
            category = int(self.categories[inst])
            # Draw every random number for every instance, so one decision never shifts another's.
            miss, confuse, new_cat, score = rng.random(), rng.random(), rng.integers(self.num_categories), rng.random()
            if category < 0 or miss < p.miss_rate:
                continue
            mask = ids == inst
            if p.erode_px:
                mask = cv2.erode(mask.view(np.uint8), kernel, iterations=p.erode_px).astype(bool)
            if int(mask.sum()) < max(p.min_area_px, 1):
                continue
            confused = confuse < p.confusion_rate and self.num_categories > 1
            if confused:
                category = int(new_cat if new_cat != category else (category + 1) % self.num_categories)
            # Mislabels score in the lower half of [score_floor, 1], true labels in the upper half.
            mid = (1.0 + p.score_floor) / 2
            low, high = (p.score_floor, mid) if confused else (mid, 1.0)
            out.append(Instance(mask=mask, category=category, score=float(low + score * (high - low))))
        if p.structural:
            out = self._structural_errors(out, ids, rgb)
        return out

    def _structural_errors(self, found: list[Instance], ids: np.ndarray, rgb: np.ndarray) -> list[Instance]:
        """Similar labels, merges, splits and inventions, from their own stream (the default's draws stay). The
        stream also reads the image, so frames of bare wall (one instance buffer) do not all err alike."""
        from mgnav.perception.segment_noise import adjacent, invented_mask, similar_category, split_mask

        p = self.profile
        frame = zlib.crc32(np.ascontiguousarray(rgb).tobytes(), zlib.crc32(np.ascontiguousarray(ids, dtype=np.int32).tobytes()))
        rng = np.random.default_rng([self.seed, frame, 1])
        mid = (1.0 + p.score_floor) / 2
        out = []
        for inst in found:
            u, v = rng.random(), rng.random()
            if u < p.similar_rate:
                new = similar_category(inst.category, v)
                if new != inst.category:
                    inst = Instance(inst.mask, new, min(inst.score, mid))
            out.append(inst)
        # merges: each touching pair in list order draws once; an instance merges at most once per frame
        merged: list[Instance] = []
        used = [False] * len(out)
        for i in range(len(out)):
            if used[i]:
                continue
            for j in range(i + 1, len(out)):
                if used[j] or not adjacent(out[i].mask, out[j].mask, 2 * p.erode_px + 1):  # both were eroded
                    continue
                if rng.random() < p.merge_rate:
                    big, small = (out[i], out[j]) if out[i].mask.sum() >= out[j].mask.sum() else (out[j], out[i])
                    merged.append(Instance(big.mask | small.mask, big.category, min(big.score, small.score)))
                    used[i] = used[j] = True
                    break
            if not used[i]:
                merged.append(out[i])
                used[i] = True
        final: list[Instance] = []
        min_area = max(p.min_area_px, 1)
        for inst in merged:
            u, angle = rng.random(), rng.uniform(0, np.pi)
            if u < p.split_rate and int(inst.mask.sum()) >= 2 * min_area:
                a, b = split_mask(inst.mask, angle)
                if a.sum() >= min_area and b.sum() >= min_area:
                    final += [Instance(a, inst.category, inst.score), Instance(b, inst.category, inst.score)]
                    continue
            final.append(inst)
        free = ids < 0
        free |= (ids >= 0) & (self.categories[np.maximum(ids, 0)] < 0)
        for d in final:
            free &= ~d.mask
        for _ in range(int(rng.poisson(p.invent_rate))):
            mask = invented_mask(free, rng)
            category, score = int(rng.integers(self.num_categories)), rng.random()
            if int(mask.sum()) >= min_area:
                final.append(Instance(mask, category, float(p.score_floor + score * (mid - p.score_floor))))
                free &= ~mask
        return final
