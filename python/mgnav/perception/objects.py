"""Object embeddings (paper 3.2 ii): the CLS embedding of the object's crop and the mask-averaged patch
features of the full image, mixed by `cls_weight` and L2-normalised.

The crop sees the object itself at full resolution; the masked patch average sees it in context, as the
whole-image encoder saw it. Together they are steadier under viewpoint change than either alone.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from mgnav.errors import ConfigError, InvalidInputError
from mgnav.perception.encoder import Encoder, l2_normalise
from mgnav.perception.images import as_image
from mgnav.perception.segment import Instance


class ObjectEmbedder:
    def __init__(self, encoder: Encoder, cls_weight: float = 0.5, context: float = 0.1, crop_side: int | None = None) -> None:
        if not 0.0 <= cls_weight <= 1.0:
            raise ConfigError(f"cls_weight={cls_weight} must lie in [0, 1]")
        if context < 0:
            raise ConfigError(f"context={context} must be >= 0 (fraction of the box added on each side)")
        self.encoder = encoder
        self.cls_weight = float(cls_weight)
        self.context = float(context)
        # Crops are resized to the encoder's input so they batch together and are not resized twice.
        self.crop_side = int(crop_side or getattr(encoder, "input_size", (112, 112))[0])

    @property
    def dim(self) -> int:
        return self.encoder.dim

    def embed(
        self, rgb: np.ndarray, instances: Sequence[Instance], patches: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(categories int32 (K,), embeddings float32 (K, C)) for the K instances of one image.

        `patches` (h, w, C), the encoder's patch grid for `rgb`, may be passed when the caller already encoded
        the image (the tour cache does), to save one forward pass.
        """
        rgb = as_image(rgb)
        dim = self.encoder.dim
        if not instances:
            return np.zeros(0, np.int32), np.zeros((0, dim), np.float32)
        masks = [self._check_mask(inst.mask, rgb.shape[:2], k) for k, inst in enumerate(instances)]
        crops = np.stack([self._crop(rgb, m) for m in masks])
        crop_cls = self.encoder.encode(crops).cls
        if patches is None:
            patches = self.encoder.encode(rgb[None]).patches[0]
        elif patches.ndim != 3 or patches.shape[-1] != dim:
            raise InvalidInputError(f"patches: expected (h, w, {dim}), got {patches.shape}")
        pooled = l2_normalise(np.stack([_mask_average(patches, m) for m in masks]))
        mixed = l2_normalise(self.cls_weight * crop_cls + (1.0 - self.cls_weight) * pooled)
        return np.array([inst.category for inst in instances], np.int32), mixed

    @staticmethod
    def _check_mask(mask: np.ndarray, shape: tuple[int, int], k: int) -> np.ndarray:
        mask = np.asarray(mask)
        if mask.shape != shape:
            raise InvalidInputError(f"instance {k}: mask of shape {mask.shape} does not match the image {shape}")
        if mask.dtype != bool:
            raise InvalidInputError(f"instance {k}: mask dtype {mask.dtype}, expected bool")
        if not mask.any():
            raise InvalidInputError(f"instance {k}: empty mask")
        return mask

    def _crop(self, rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
        rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
        y0, y1, x0, x1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
        # A square box around the object, grown by `context`, so the crop is not distorted by resizing.
        side = max(y1 - y0, x1 - x0) * (1 + 2 * self.context)
        cy, cx = (y0 + y1) / 2, (x0 + x1) / 2
        h, w = mask.shape
        ya, yb = int(max(0, round(cy - side / 2))), int(min(h, round(cy + side / 2)))
        xa, xb = int(max(0, round(cx - side / 2))), int(min(w, round(cx + side / 2)))
        return cv2.resize(rgb[ya:yb, xa:xb], (self.crop_side, self.crop_side), interpolation=cv2.INTER_LINEAR)


def _mask_average(patches: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Patch features averaged with weights = fraction of each patch covered by the mask."""
    gh, gw, _ = patches.shape
    cover = cv2.resize(mask.astype(np.float32), (gw, gh), interpolation=cv2.INTER_AREA)
    total = float(cover.sum())
    if total < 1e-6:  # an object smaller than what INTER_AREA keeps: take the patch under its centre
        ys, xs = np.nonzero(mask)
        i = min(int(ys.mean() * gh / mask.shape[0]), gh - 1)
        j = min(int(xs.mean() * gw / mask.shape[1]), gw - 1)
        return patches[i, j].astype(np.float32)
    return np.tensordot(cover, patches, axes=([0, 1], [0, 1])).astype(np.float32) / total
