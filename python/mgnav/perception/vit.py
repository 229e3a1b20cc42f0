"""DINOv2-family Vision Transformers built with timm, and the encoder that runs them.

One architecture serves both the paper's configuration (DINOv2 ViT-L/14) and the compact default shipped with
the project (a small ViT with the same blocks, layer scale and patch size), so both load the same checkpoint
layout and share one code path.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import torch
from timm.layers import PatchEmbed
from timm.models.vision_transformer import VisionTransformer
from torch import nn

from mgnav.errors import ConfigError
from mgnav.perception.encoder import TorchEncoder


@dataclass(frozen=True)
class VitSpec:
    """Architecture of a DINOv2-style ViT. `image_size` is the side of the square input the model runs at."""

    embed_dim: int
    depth: int
    num_heads: int
    patch_size: int = 14
    image_size: int = 224
    mlp_ratio: float = 4.0
    layer_scale_init: float = 1e-5
    registers: int = 0
    stem: str = "patch"  # "patch": DINOv2's linear patch embedding; "conv": a small convolutional stem


    def __post_init__(self) -> None:
        if self.embed_dim <= 0 or self.depth <= 0 or self.num_heads <= 0 or self.embed_dim % self.num_heads:
            raise ConfigError(
                f"ViT: embed_dim={self.embed_dim} must be a positive multiple of num_heads={self.num_heads}, "
                f"depth={self.depth} positive"
            )
        if self.patch_size <= 0 or self.image_size < self.patch_size or self.image_size % self.patch_size:
            raise ConfigError(
                f"ViT: image_size={self.image_size} must be a positive multiple of patch_size={self.patch_size}"
            )
        if self.registers < 0:
            raise ConfigError(f"ViT: registers={self.registers} must be >= 0")
        if self.stem not in ("patch", "conv") or (self.stem == "conv" and self.patch_size % 2):
            raise ConfigError(f"ViT: stem={self.stem!r} must be 'patch' or 'conv' (conv needs an even patch size)")

    @property
    def grid(self) -> int:
        return self.image_size // self.patch_size

    def at_size(self, image_size: int) -> VitSpec:
        return replace(self, image_size=int(image_size))

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> VitSpec:
        known = set(cls.__dataclass_fields__)
        unknown = set(d) - known
        if unknown:
            raise ConfigError(f"ViT spec: unknown fields {sorted(unknown)}; expected a subset of {sorted(known)}")
        return cls(**d)


# The official DINOv2 sizes (facebookresearch/dinov2 hub models; ViT-g uses SwiGLU and is not covered).
DINOV2_SPECS: dict[str, VitSpec] = {
    "vits14": VitSpec(embed_dim=384, depth=12, num_heads=6),
    "vitb14": VitSpec(embed_dim=768, depth=12, num_heads=12),
    "vitl14": VitSpec(embed_dim=1024, depth=24, num_heads=16),
}

# The compact default: 8 x 8 patches of 14 px at 112 px, 4 blocks of width 192 (about 1.9 M parameters), sized
# so that it trains in half an hour on two shared CPU cores and encodes well over 100 images/s there.
# Layer scale starts at 0.1, not DINOv2's 1e-5, because it is trained from scratch in minutes, not distilled.
COMPACT_SPEC = VitSpec(embed_dim=192, depth=4, num_heads=3, patch_size=14, image_size=112, layer_scale_init=0.1, stem="conv")


class ConvStemPatchEmbed(PatchEmbed):
    """Patch embedding by early convolutions (Xiao et al., 2021): two 3x3 convs (the first of stride 2), then
    a (p/2)x(p/2) stride-p/2 projection, giving the same token grid as a p x p linear patch embedding. The
    convolutional prior helps a ViT trained from scratch in minutes on a CPU pick up local image structure."""

    def __init__(self, *args, width: int = 32, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        half = self.patch_size[0] // 2
        embed_dim = self.proj.out_channels
        self.proj = nn.Sequential(
            nn.Conv2d(3, width, 3, stride=2, padding=1),
            nn.GroupNorm(8, width),  # not BatchNorm: batch statistics would leak across a contrastive batch
            nn.GELU(),
            nn.Conv2d(width, width, 3, padding=1),
            nn.GroupNorm(8, width),
            nn.GELU(),
            nn.Conv2d(width, embed_dim, half, stride=half),
        )


def build_vit(spec: VitSpec) -> VisionTransformer:
    """A randomly initialised timm ViT with the DINOv2 token layout (CLS, optional registers, patches)."""
    return VisionTransformer(
        embed_layer=ConvStemPatchEmbed if spec.stem == "conv" else PatchEmbed,
        img_size=spec.image_size,
        patch_size=spec.patch_size,
        embed_dim=spec.embed_dim,
        depth=spec.depth,
        num_heads=spec.num_heads,
        mlp_ratio=spec.mlp_ratio,
        init_values=spec.layer_scale_init,
        num_classes=0,
        reg_tokens=spec.registers,
        # With registers DINOv2 gives positions to patches only; timm folds the CLS position into the token.
        no_embed_class=spec.registers > 0,
    )


class VitEncoder(TorchEncoder):
    """Encoder over a timm ViT: CLS token and patch tokens after the final norm (DINOv2's x_norm_* outputs)."""

    def __init__(self, model: VisionTransformer, spec: VitSpec, *, name: str, **kwargs) -> None:
        super().__init__(
            model,
            name=name,
            dim=spec.embed_dim,
            input_size=(spec.image_size, spec.image_size),
            patch_size=spec.patch_size,
            **kwargs,
        )
        self.spec = spec

    def _forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        tokens = self.module.forward_features(x)
        return tokens[:, 0], tokens[:, self.module.num_prefix_tokens :]
