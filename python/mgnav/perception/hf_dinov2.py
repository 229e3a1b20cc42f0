"""DINOv2 from a local Hugging Face folder (`Dinov2Model` / `Dinov2WithRegistersModel`, `from_pretrained`)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch

from mgnav.errors import CheckpointError, ConfigError
from mgnav.perception.encoder import TorchEncoder
from mgnav.perception.images import IMAGENET_MEAN, IMAGENET_STD


class HfDinov2Encoder(TorchEncoder):
    """CLS = `pooler_output` (layer-normed CLS token); patches = the normed patch tokens after any registers."""

    def __init__(self, folder: str | os.PathLike, *, image_size: int = 224, **kwargs) -> None:
        from transformers import AutoConfig, AutoModel

        folder = Path(folder)
        if not (folder / "config.json").is_file():
            raise CheckpointError(f"Hugging Face folder {str(folder)!r} has no config.json (expected save_pretrained output)")
        config = AutoConfig.from_pretrained(folder, local_files_only=True)
        if config.model_type not in ("dinov2", "dinov2_with_registers"):
            raise CheckpointError(f"{str(folder)!r} holds a {config.model_type!r} model, expected a DINOv2 model")
        patch = int(config.patch_size)
        if image_size % patch:
            raise ConfigError(f"image_size={image_size} must be a multiple of the patch size {patch}")
        try:
            model = AutoModel.from_pretrained(folder, local_files_only=True)
        except (OSError, ValueError, RuntimeError) as exc:
            raise CheckpointError(f"cannot load DINOv2 weights from {str(folder)!r}: {exc}") from exc
        self._prefix = 1 + int(getattr(config, "num_register_tokens", 0) or 0)
        mean, std = _normalisation(folder)
        super().__init__(
            model,
            name=f"hf-{config.model_type}-{config.hidden_size}x{config.num_hidden_layers}:{folder.name}@{image_size}",
            dim=int(config.hidden_size),
            input_size=(image_size, image_size),
            patch_size=patch,
            mean=mean,
            std=std,
            **kwargs,
        )

    def _forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.module(pixel_values=x)
        return out.pooler_output, out.last_hidden_state[:, self._prefix :]


def _normalisation(folder: Path) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The folder's preprocessor mean/std when it ships one, else ImageNet's (what DINOv2 was trained with)."""
    pre = folder / "preprocessor_config.json"
    if pre.is_file():
        cfg = json.loads(pre.read_text())
        if "image_mean" in cfg and "image_std" in cfg:
            return tuple(cfg["image_mean"]), tuple(cfg["image_std"])
    return IMAGENET_MEAN, IMAGENET_STD
