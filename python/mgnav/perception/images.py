"""Checking and preparing image batches for the encoders.

Every encoder takes the same input: RGB `uint8` of shape (B, H, W, 3) (one image (H, W, 3) is promoted to a
batch of one). This module owns the checks, so every backend rejects bad input with the same message.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from mgnav.errors import InvalidInputError

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def as_image_batch(images: object, name: str = "images") -> np.ndarray:
    """Return `images` as a C-contiguous uint8 (B, H, W, 3) array, or raise InvalidInputError."""
    if isinstance(images, torch.Tensor):
        images = images.detach().cpu().numpy()
    if not isinstance(images, np.ndarray):
        raise InvalidInputError(f"{name}: expected a numpy uint8 array (B, H, W, 3), got {type(images).__name__}")
    if images.dtype != np.uint8:
        raise InvalidInputError(f"{name}: expected dtype uint8 (RGB 0-255), got {images.dtype}")
    if images.ndim == 3:
        images = images[None]
    if images.ndim != 4 or images.shape[-1] != 3:
        raise InvalidInputError(f"{name}: expected shape (B, H, W, 3) or (H, W, 3), got {images.shape}")
    if images.shape[0] == 0:
        raise InvalidInputError(f"{name}: empty batch (B = 0); pass at least one image")
    if images.shape[1] < 2 or images.shape[2] < 2:
        raise InvalidInputError(f"{name}: image of {images.shape[1]} x {images.shape[2]} px is too small")
    return np.ascontiguousarray(images)


def as_image(image: object, name: str = "rgb") -> np.ndarray:
    """Return one RGB image as uint8 (H, W, 3), or raise InvalidInputError."""
    if isinstance(image, np.ndarray) and image.ndim != 3:
        raise InvalidInputError(f"{name}: expected one image of shape (H, W, 3), got {image.shape}")
    return as_image_batch(image, name)[0]


def to_model_input(
    images: np.ndarray,
    size: tuple[int, int],
    device: torch.device,
    mean: tuple[float, float, float] = IMAGENET_MEAN,
    std: tuple[float, float, float] = IMAGENET_STD,
) -> torch.Tensor:
    """uint8 (B, H, W, 3) -> normalised float (B, 3, h, w) at the model's input `size` (h, w).

    Resizing is bilinear with antialiasing (area-like when shrinking), done after the move to `device` so a GPU
    does the work when there is one.
    """
    x = torch.from_numpy(images).to(device).permute(0, 3, 1, 2).float().div_(255.0)
    if tuple(x.shape[-2:]) != tuple(size):
        x = F.interpolate(x, size=size, mode="bilinear", align_corners=False, antialias=True)
    m = torch.tensor(mean, device=device, dtype=x.dtype).view(1, 3, 1, 1)
    s = torch.tensor(std, device=device, dtype=x.dtype).view(1, 3, 1, 1)
    return (x - m) / s


def resolve_device(device: str | torch.device | None) -> torch.device:
    """`None` or "auto" -> CUDA when available, else CPU; anything else is checked by torch."""
    if device is None or device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        return torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise InvalidInputError(f"device: {device!r} is not a torch device (expected 'cpu', 'cuda', 'auto')") from exc
