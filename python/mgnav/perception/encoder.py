"""The encoder contract and the torch machinery every neural backend shares.

`encode(images uint8 (B, H, W, 3)) -> Encoded(cls (B, C) float32 L2-normalised, patches (B, h, w, C))`.
`name` identifies the weights (it is recorded in graph files and checked when they are loaded), `dim` is C.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import torch

from mgnav.perception.images import IMAGENET_MEAN, IMAGENET_STD, as_image_batch, resolve_device, to_model_input


@dataclass(frozen=True)
class Encoded:
    """Encoder output: one L2-normalised global descriptor per image and the grid of patch features."""

    cls: np.ndarray  # (B, C) float32, unit norm
    patches: np.ndarray  # (B, h, w, C) float32, not normalised (mask averaging happens downstream)


@runtime_checkable
class Encoder(Protocol):
    """What MG-Nav needs from an image encoder. Implement this to plug in your own."""

    name: str
    dim: int

    def encode(self, images: np.ndarray) -> Encoded: ...


def l2_normalise(x: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """Rows of `x` scaled to unit norm (a zero row stays zero instead of becoming NaN)."""
    norm = np.linalg.norm(x, axis=-1, keepdims=True)
    return (x / np.maximum(norm, eps)).astype(np.float32, copy=False)


class TorchEncoder:
    """Batching, device placement, eval mode, resizing and ImageNet normalisation around a torch backbone.

    Subclasses implement `_forward(x) -> (cls (B, C), patch_tokens (B, h*w, C))` on a prepared batch.
    """

    def __init__(
        self,
        module: torch.nn.Module,
        *,
        name: str,
        dim: int,
        input_size: tuple[int, int],
        patch_size: int,
        device: str | torch.device | None = None,
        batch_size: int = 64,
        mean: tuple[float, float, float] = IMAGENET_MEAN,
        std: tuple[float, float, float] = IMAGENET_STD,
    ) -> None:
        self.name = name
        self.dim = int(dim)
        self.input_size = (int(input_size[0]), int(input_size[1]))
        self.patch_size = int(patch_size)
        self.grid = (self.input_size[0] // self.patch_size, self.input_size[1] // self.patch_size)
        self.batch_size = int(batch_size)
        self.device = resolve_device(device)
        self.mean, self.std = mean, std
        self.module = module.to(self.device).eval()
        for p in self.module.parameters():
            p.requires_grad_(False)

    def _forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        raise NotImplementedError

    def encode(self, images: np.ndarray) -> Encoded:
        batch = as_image_batch(images)
        cls_parts, patch_parts = [], []
        with torch.inference_mode():
            for start in range(0, len(batch), self.batch_size):
                x = to_model_input(batch[start : start + self.batch_size], self.input_size, self.device, self.mean, self.std)
                cls, tokens = self._forward(x)
                cls_parts.append(torch.nn.functional.normalize(cls.float(), dim=-1).cpu().numpy())
                patch_parts.append(tokens.float().reshape(len(x), *self.grid, -1).cpu().numpy())
        return Encoded(cls=np.concatenate(cls_parts).astype(np.float32), patches=np.concatenate(patch_parts).astype(np.float32))

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, dim={self.dim}, input={self.input_size}, device={self.device})"
