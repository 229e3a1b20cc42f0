"""VGGT-style geometric aggregator (paper 3.4.1) and its pre-training heads.

The aggregator follows the parameter layout of facebookresearch/vggt's `Aggregator`, so that an official
checkpoint maps key for key (`aggregator.patch_embed.*`, `aggregator.camera_token`,
`aggregator.register_token`, `aggregator.frame_blocks.N.*`, `aggregator.global_blocks.N.*`):

* patch embedding: a strided convolution (`patch_embed="conv"`, the compact default) or a DINOv2 ViT with
  register tokens (`patch_embed="dinov2"`, as VGGT-1B);
* per frame one camera token and R register tokens, one learned set for the first frame (the reference, here
  the observation) and one for every other frame;
* L pairs of blocks alternating frame-wise attention (tokens of one frame) and global attention (tokens of
  all frames), with 2-D rotary position embeddings on the patch tokens and QK-norm;
* the output of layer l is the concatenation [frame-block output | global-block output], width 2C.

`GeometryModel` adds two small heads used to pre-train the compact model on the simulator: the pose of the
goal frame in the observation's robot frame (forward, left, sin dyaw, cos dyaw) and coarse log-depth of each
frame. `pooled_tokens` is what the policy's MLP adapter consumes.

This module is the architecture only; `mgnav.policy.vggt_loading` reads and writes checkpoints of it, and
`mgnav.policy.geometry` is the face that users import both from.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from mgnav.errors import CheckpointError, ConfigError, InvalidInputError

# VGGT normalises [0, 1] images with the ImageNet statistics before the patch embedding.
_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)
_PATCH_EMBEDS = ("conv", "dinov2")


@dataclass(frozen=True)
class GeometryConfig:
    """Sizes of the aggregator and its heads. The default is the compact CPU model of the embedded default;
    `GeometryConfig.vggt_1b()` is the layout of the official VGGT-1B aggregator."""

    image_size: int = 64
    patch_size: int = 8
    embed_dim: int = 128
    depth: int = 4  # number of frame blocks (= number of global blocks)
    num_heads: int = 4
    mlp_ratio: float = 4.0
    num_register_tokens: int = 4
    patch_embed: str = "conv"
    # Only for patch_embed="dinov2": the ViT inside the patch embedding.
    backbone_depth: int = 0
    backbone_heads: int = 0
    qk_norm: bool = True
    rope_freq: float = 100.0  # <= 0 disables rotary embeddings
    init_values: float = 0.01  # layer-scale init of the alternating blocks
    # Heads (not part of the VGGT layout).
    pose_hidden: int = 256
    depth_upsample: int = 2  # coarse depth at (grid * depth_upsample)^2
    min_depth: float = 0.1
    max_depth: float = 10.0
    feature_layer: int = -1  # which aggregator layer feeds the feature maps and heads

    def __post_init__(self) -> None:
        _require(self.image_size > 0 and self.patch_size > 0, "image_size and patch_size", "positive")
        _require(
            self.image_size % self.patch_size == 0,
            f"image_size={self.image_size}",
            f"a multiple of patch_size={self.patch_size}",
        )
        _require(self.embed_dim > 0 and self.depth > 0, "embed_dim and depth", "positive")
        _require(
            self.num_heads > 0 and self.embed_dim % self.num_heads == 0,
            f"num_heads={self.num_heads}",
            f"a divisor of embed_dim={self.embed_dim}",
        )
        head_dim = self.embed_dim // self.num_heads
        _require(
            self.rope_freq <= 0 or head_dim % 4 == 0,
            f"head dimension {head_dim}",
            "a multiple of 4 (2-D rotary embedding splits it into y and x halves of rotated pairs)",
        )
        _require(self.num_register_tokens >= 0, f"num_register_tokens={self.num_register_tokens}", ">= 0")
        _require(self.patch_embed in _PATCH_EMBEDS, f"patch_embed={self.patch_embed!r}", f"one of {_PATCH_EMBEDS}")
        if self.patch_embed == "dinov2":
            _require(
                self.backbone_depth > 0
                and self.backbone_heads > 0
                and self.embed_dim % self.backbone_heads == 0,
                f"backbone_depth={self.backbone_depth}, backbone_heads={self.backbone_heads}",
                "positive, with backbone_heads dividing embed_dim (patch_embed='dinov2')",
            )
        _require(self.depth_upsample >= 1, f"depth_upsample={self.depth_upsample}", ">= 1")
        _require(0 < self.min_depth < self.max_depth, f"depth range [{self.min_depth}, {self.max_depth}]", "0 < min < max")
        _require(-self.depth <= self.feature_layer < self.depth, f"feature_layer={self.feature_layer}", f"in [-{self.depth}, {self.depth})")

    @classmethod
    def vggt_1b(cls) -> GeometryConfig:
        """The official VGGT-1B aggregator: 518 px, patch 14, dim 1024, 24 frame + 24 global blocks, DINOv2
        ViT-L/14 with registers as patch embedding, camera token + 4 register tokens."""
        return cls(
            image_size=518,
            patch_size=14,
            embed_dim=1024,
            depth=24,
            num_heads=16,
            patch_embed="dinov2",
            backbone_depth=24,
            backbone_heads=16,
            pose_hidden=1024,
        )

    @property
    def grid(self) -> int:
        """Patches per image side."""
        return self.image_size // self.patch_size

    @property
    def feature_dim(self) -> int:
        """Width D' of the feature maps and pooled tokens: frame and global outputs concatenated."""
        return 2 * self.embed_dim

    @property
    def patch_start(self) -> int:
        """Index of the first patch token in a frame's token sequence."""
        return 1 + self.num_register_tokens

    def replace(self, **changes: Any) -> GeometryConfig:
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GeometryConfig:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown GeometryConfig fields {unknown}; expected a subset of {sorted(known)}")
        return cls(**data)


def _require(ok: bool, what: str, expected: str) -> None:
    if not ok:
        raise ConfigError(f"GeometryConfig: {what} is invalid; expected {expected}")


# ----------------------------------------------------------------------------------------------------------
# Building blocks (parameter names as in VGGT / DINOv2: norm1, attn.qkv, attn.q_norm, attn.k_norm, attn.proj,
# ls1.gamma, norm2, mlp.fc1, mlp.fc2, ls2.gamma).


class RotaryEmbedding2D(nn.Module):
    """2-D RoPE: the first half of each head's features rotates with the token's row, the second half with
    its column; within a half, feature i pairs with feature i + half/2 (rotate-half convention)."""

    def __init__(self, frequency: float) -> None:
        super().__init__()
        self.frequency = frequency
        self._tables: dict[tuple, tuple[Tensor, Tensor]] = {}

    def _table(self, dim: int, length: int, device: torch.device, dtype: torch.dtype) -> tuple[Tensor, Tensor]:
        key = (dim, length, device, dtype)
        if key not in self._tables:
            inv_freq = 1.0 / (self.frequency ** (torch.arange(0, dim, 2, device=device).float() / dim))
            angles = torch.outer(torch.arange(length, device=device, dtype=torch.float32), inv_freq)
            angles = torch.cat((angles, angles), dim=-1)
            self._tables[key] = (angles.cos().to(dtype), angles.sin().to(dtype))
        return self._tables[key]

    @staticmethod
    def _rotate(x: Tensor, cos: Tensor, sin: Tensor) -> Tensor:
        half = x.shape[-1] // 2
        rotated = torch.cat((-x[..., half:], x[..., :half]), dim=-1)
        return x * cos + rotated * sin

    def forward(self, x: Tensor, positions: Tensor) -> Tensor:
        """x (B, heads, N, d); positions (B, N, 2) integer (row, col)."""
        half = x.shape[-1] // 2
        cos, sin = self._table(half, int(positions.max()) + 1, x.device, x.dtype)
        rows, cols = positions[..., 0], positions[..., 1]
        y = self._rotate(x[..., :half], cos[rows][:, None], sin[rows][:, None])
        xx = self._rotate(x[..., half:], cos[cols][:, None], sin[cols][:, None])
        return torch.cat((y, xx), dim=-1)


class Attention(nn.Module):
    def __init__(self, dim: int, num_heads: int, qk_norm: bool, rope: RotaryEmbedding2D | None) -> None:
        super().__init__()
        self.num_heads = num_heads
        self.qkv = nn.Linear(dim, 3 * dim)
        head_dim = dim // num_heads
        self.q_norm: nn.Module = nn.LayerNorm(head_dim) if qk_norm else nn.Identity()
        self.k_norm: nn.Module = nn.LayerNorm(head_dim) if qk_norm else nn.Identity()
        self.proj = nn.Linear(dim, dim)
        self.rope = rope

    def forward(self, x: Tensor, positions: Tensor | None = None) -> Tensor:
        b, n, c = x.shape
        q, k, v = self.qkv(x).reshape(b, n, 3, self.num_heads, c // self.num_heads).permute(2, 0, 3, 1, 4)
        q, k = self.q_norm(q), self.k_norm(k)
        if self.rope is not None and positions is not None:
            q, k = self.rope(q, positions), self.rope(k, positions)
        out = F.scaled_dot_product_attention(q, k, v)
        return self.proj(out.transpose(1, 2).reshape(b, n, c))


class LayerScale(nn.Module):
    def __init__(self, dim: int, init_value: float) -> None:
        super().__init__()
        self.gamma = nn.Parameter(torch.full((dim,), float(init_value)))

    def forward(self, x: Tensor) -> Tensor:
        return x * self.gamma


class Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int) -> None:
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: Tensor) -> Tensor:
        return self.fc2(self.act(self.fc1(x)))


class Block(nn.Module):
    """Pre-norm transformer block with layer scale."""

    def __init__(
        self,
        dim: int,
        num_heads: int,
        mlp_ratio: float,
        qk_norm: bool,
        init_values: float,
        norm_eps: float = 1e-5,
        rope: RotaryEmbedding2D | None = None,
    ) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, eps=norm_eps)
        self.attn = Attention(dim, num_heads, qk_norm, rope)
        self.ls1 = LayerScale(dim, init_values)
        self.norm2 = nn.LayerNorm(dim, eps=norm_eps)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))
        self.ls2 = LayerScale(dim, init_values)

    def forward(self, x: Tensor, positions: Tensor | None = None) -> Tensor:
        x = x + self.ls1(self.attn(self.norm1(x), positions))
        return x + self.ls2(self.mlp(self.norm2(x)))


class ConvPatchEmbed(nn.Module):
    """Non-overlapping patches by a strided convolution -> (N, patches, C)."""

    def __init__(self, patch_size: int, dim: int) -> None:
        super().__init__()
        self.proj = nn.Conv2d(3, dim, kernel_size=patch_size, stride=patch_size)

    def forward(self, images: Tensor) -> Tensor:
        return self.proj(images).flatten(2).transpose(1, 2)


class DinoPatchEmbed(nn.Module):
    """DINOv2 ViT with register tokens, as VGGT-1B's patch embedding: returns the normalised patch tokens."""

    def __init__(self, cfg: GeometryConfig) -> None:
        super().__init__()
        dim, grid = cfg.embed_dim, cfg.grid
        self.patch_size = cfg.patch_size
        self.patch_embed = ConvPatchEmbed(cfg.patch_size, dim)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, dim))
        self.pos_embed = nn.Parameter(torch.zeros(1, 1 + grid * grid, dim))
        self.register_tokens = nn.Parameter(torch.zeros(1, cfg.num_register_tokens, dim))
        self.mask_token = nn.Parameter(torch.zeros(1, dim), requires_grad=False)  # unused; in the layout
        self.blocks = nn.ModuleList(
            Block(dim, cfg.backbone_heads, cfg.mlp_ratio, qk_norm=False, init_values=1.0, norm_eps=1e-6)
            for _ in range(cfg.backbone_depth)
        )
        self.norm = nn.LayerNorm(dim, eps=1e-6)
        nn.init.trunc_normal_(self.pos_embed, std=0.02)
        nn.init.normal_(self.cls_token, std=1e-6)
        nn.init.normal_(self.register_tokens, std=1e-6)

    def _positional(self, h: int, w: int) -> Tensor:
        table = self.pos_embed
        side = math.isqrt(table.shape[1] - 1)
        if (h, w) == (side, side):
            return table
        patches = table[:, 1:].float().reshape(1, side, side, -1).permute(0, 3, 1, 2)
        patches = F.interpolate(patches, size=(h, w), mode="bicubic", antialias=True)
        patches = patches.permute(0, 2, 3, 1).reshape(1, h * w, -1).to(table.dtype)
        return torch.cat((table[:, :1], patches), dim=1)

    def forward(self, images: Tensor) -> Tensor:
        n, _, height, width = images.shape
        x = self.patch_embed(images)
        x = torch.cat((self.cls_token.expand(n, -1, -1), x), dim=1)
        x = x + self._positional(height // self.patch_size, width // self.patch_size)
        registers = self.register_tokens.expand(n, -1, -1)
        x = torch.cat((x[:, :1], registers, x[:, 1:]), dim=1)
        for block in self.blocks:
            x = block(x)
        return self.norm(x)[:, 1 + registers.shape[1] :]


# ----------------------------------------------------------------------------------------------------------
# Aggregator


@dataclass
class AggregatorOutput:
    """`layers[l]`: (B, S, P, 2C) = [frame-block l output | global-block l output]; patch tokens start at
    `patch_start`; `grid` = (h, w) patches per frame."""

    layers: list[Tensor]
    patch_start: int
    grid: tuple[int, int]

    def feature_maps(self, layer: int = -1) -> Tensor:
        """(B, S, 2C, h, w) patch features of one layer."""
        tokens = self.layers[layer][:, :, self.patch_start :]
        b, s, _, d = tokens.shape
        return tokens.transpose(2, 3).reshape(b, s, d, *self.grid)

    def camera_tokens(self, layer: int = -1) -> Tensor:
        """(B, S, 2C) camera token of each frame."""
        return self.layers[layer][:, :, 0]


def check_pair(obs: Tensor, goal: Tensor, size: int) -> None:
    """Raises InvalidInputError unless obs and goal are (B, 3, size, size) float tensors in [0, 1], finite,
    with the same non-zero batch."""
    for name, x in (("obs", obs), ("goal", goal)):
        if not isinstance(x, Tensor):
            raise InvalidInputError(f"{name} must be a torch.Tensor (B, 3, {size}, {size}); got {type(x).__name__}")
        if not x.is_floating_point():
            raise InvalidInputError(
                f"{name} has dtype {x.dtype}; expected a float tensor in [0, 1] "
                "(mgnav.policy.geometry.prepare_images converts uint8 images)"
            )
        if x.ndim != 4 or tuple(x.shape[1:]) != (3, size, size):
            raise InvalidInputError(
                f"{name} has shape {tuple(x.shape)}; expected (B, 3, {size}, {size}) "
                "(prepare_images resizes to the model's image_size)"
            )
        if not bool(torch.isfinite(x).all()):
            raise InvalidInputError(f"{name} contains NaN or infinite values")
        lo, hi = float(x.min()), float(x.max())
        if lo < -1e-3 or hi > 1 + 1e-3:
            raise InvalidInputError(f"{name} has values in [{lo:.3g}, {hi:.3g}]; expected [0, 1]")
    if obs.shape[0] != goal.shape[0] or obs.shape[0] == 0:
        raise InvalidInputError(f"obs batch {obs.shape[0]} and goal batch {goal.shape[0]} must be equal and non-zero")


def pool_tokens(maps: Tensor, grid: tuple[int, int]) -> Tensor:
    """(B, S, D, h, w) -> (B, S*gh*gw, D): average-pooled to gh x gw, row-major, frame after frame."""
    gh, gw = _check_grid(grid, min(maps.shape[-2:]))
    b, s, d, h, w = maps.shape
    pooled = F.adaptive_avg_pool2d(maps.reshape(b * s, d, h, w), (gh, gw))
    return pooled.reshape(b, s, d, gh * gw).transpose(2, 3).reshape(b, s * gh * gw, d)


class GeometryAggregator(nn.Module):
    """Alternating frame / global attention over S frames; the first frame is the reference."""

    def __init__(self, config: GeometryConfig) -> None:
        super().__init__()
        self.config = config
        c = config
        self.patch_embed: nn.Module = DinoPatchEmbed(c) if c.patch_embed == "dinov2" else ConvPatchEmbed(c.patch_size, c.embed_dim)
        self.rope = RotaryEmbedding2D(c.rope_freq) if c.rope_freq > 0 else None

        def make() -> Block:
            return Block(c.embed_dim, c.num_heads, c.mlp_ratio, c.qk_norm, c.init_values, rope=self.rope)

        self.frame_blocks = nn.ModuleList(make() for _ in range(c.depth))
        self.global_blocks = nn.ModuleList(make() for _ in range(c.depth))
        # Index 0: the first (reference) frame; index 1: every other frame.
        self.camera_token = nn.Parameter(torch.randn(1, 2, 1, c.embed_dim) * 1e-6)
        self.register_token = nn.Parameter(torch.randn(1, 2, c.num_register_tokens, c.embed_dim) * 1e-6)
        self._positions: dict[tuple, Tensor] = {}

    def _special_tokens(self, param: Tensor, b: int, s: int) -> Tensor:
        first = param[:, :1].expand(b, 1, *param.shape[2:])
        others = param[:, 1:].expand(b, s - 1, *param.shape[2:])
        return torch.cat((first, others), dim=1).reshape(b * s, *param.shape[2:])

    def _token_positions(self, n: int, h: int, w: int, device: torch.device) -> Tensor:
        """(n, special + h*w, 2): special tokens at (0, 0), patches at (row + 1, col + 1)."""
        key = (h, w, device)
        if key not in self._positions:
            rows, cols = torch.meshgrid(torch.arange(h, device=device), torch.arange(w, device=device), indexing="ij")
            patches = torch.stack((rows.reshape(-1), cols.reshape(-1)), dim=-1) + 1
            special = torch.zeros(self.config.patch_start, 2, dtype=patches.dtype, device=device)
            self._positions[key] = torch.cat((special, patches), dim=0)
        return self._positions[key].unsqueeze(0).expand(n, -1, -1)

    def forward(self, images: Tensor) -> AggregatorOutput:
        """images (B, S, 3, H, W) in [0, 1] (validated by the caller, see `GeometryModel`)."""
        b, s, _, height, width = images.shape
        p = self.config.patch_size
        h, w = height // p, width // p
        param = self.camera_token
        mean = torch.tensor(_IMAGENET_MEAN, device=images.device, dtype=param.dtype).view(1, 1, 3, 1, 1)
        std = torch.tensor(_IMAGENET_STD, device=images.device, dtype=param.dtype).view(1, 1, 3, 1, 1)
        x = ((images.to(param.dtype) - mean) / std).reshape(b * s, 3, height, width)
        patches = self.patch_embed(x)
        tokens = torch.cat(
            (self._special_tokens(self.camera_token, b, s), self._special_tokens(self.register_token, b, s), patches),
            dim=1,
        )
        n_tok, c = tokens.shape[1], tokens.shape[2]
        pos = self._token_positions(b * s, h, w, images.device) if self.rope is not None else None
        pos_global = pos.reshape(b, s * n_tok, 2) if pos is not None else None
        layers = []
        for frame_block, global_block in zip(self.frame_blocks, self.global_blocks):
            tokens = frame_block(tokens.reshape(b * s, n_tok, c), pos)
            frame_out = tokens.reshape(b, s, n_tok, c)
            tokens = global_block(tokens.reshape(b, s * n_tok, c), pos_global)
            global_out = tokens.reshape(b, s, n_tok, c)
            layers.append(torch.cat((frame_out, global_out), dim=-1))
        return AggregatorOutput(layers=layers, patch_start=self.config.patch_start, grid=(h, w))

    def aggregate_pair(self, obs: Tensor, goal: Tensor) -> AggregatorOutput:
        """Validated forward over (observation, goal): frame 0 is the observation, the reference."""
        check_pair(obs, goal, self.config.image_size)
        return self(torch.stack((obs, goal), dim=1))

    def feature_maps(self, obs: Tensor, goal: Tensor) -> Tensor:
        """(B, 2, D', h, w): geometry-aware feature maps of the observation (index 0) and the goal (index 1),
        from layer `config.feature_layer`."""
        return self.aggregate_pair(obs, goal).feature_maps(self.config.feature_layer)

    def pooled_tokens(self, obs: Tensor, goal: Tensor, grid: tuple[int, int] = (2, 2)) -> Tensor:
        """(B, 2*gh*gw, D'): feature maps average-pooled to a gh x gw grid, flattened row-major, the
        observation's tokens first then the goal's ([F_obs | F_goal] of paper 3.4.1)."""
        _check_grid(grid, self.config.grid)  # before the forward pass
        return pool_tokens(self.feature_maps(obs, goal), grid)


# ----------------------------------------------------------------------------------------------------------
# Heads and the full model


class PoseHead(nn.Module):
    """Pose of frame 1 in frame 0's robot frame from both camera tokens: (forward, left, sin dyaw, cos dyaw)."""

    def __init__(self, feature_dim: int, hidden: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(2 * feature_dim)
        self.fc1 = nn.Linear(2 * feature_dim, hidden)
        self.fc2 = nn.Linear(hidden, 4)

    def forward(self, camera_tokens: Tensor) -> Tensor:
        x = self.norm(camera_tokens[:, :2].flatten(1))
        return self.fc2(F.gelu(self.fc1(x)))


class DepthHead(nn.Module):
    """Per-patch linear prediction of an upsample x upsample block of log-depth."""

    def __init__(self, feature_dim: int, upsample: int) -> None:
        super().__init__()
        self.upsample = upsample
        self.norm = nn.LayerNorm(feature_dim)
        self.proj = nn.Linear(feature_dim, upsample * upsample)

    def forward(self, maps: Tensor) -> Tensor:
        """maps (B, S, D, h, w) -> log-depth (B, S, h*u, w*u)."""
        b, s, d, h, w = maps.shape
        x = self.proj(self.norm(maps.permute(0, 1, 3, 4, 2)))  # (B, S, h, w, u*u)
        x = x.reshape(b * s, h * w, -1).transpose(1, 2).reshape(b * s, -1, h, w)
        return F.pixel_shuffle(x, self.upsample).reshape(b, s, h * self.upsample, w * self.upsample)


@dataclass
class GeometryOutput:
    """features (B, 2, D', h, w); pose (B, 4) raw head output; log_depth (B, 2, h*u, w*u)."""

    features: Tensor
    pose: Tensor
    log_depth: Tensor


class GeometryModel(nn.Module):
    """Aggregator + pre-training heads over an (observation, goal) pair. State-dict keys `aggregator.*`
    are VGGT's; `pose_head.*` and `depth_head.*` are this project's."""

    def __init__(self, config: GeometryConfig | None = None) -> None:
        super().__init__()
        self.config = config or GeometryConfig()
        self.aggregator = GeometryAggregator(self.config)
        self.pose_head = PoseHead(self.config.feature_dim, self.config.pose_hidden)
        self.depth_head = DepthHead(self.config.feature_dim, self.config.depth_upsample)
        # False when only an official aggregator was loaded: the heads are then untrained.
        self.heads_trained = True
        self.source = "random init"

    @property
    def feature_dim(self) -> int:
        return self.config.feature_dim

    def num_pooled_tokens(self, grid: tuple[int, int] = (2, 2)) -> int:
        return 2 * grid[0] * grid[1]

    # -- forward passes ------------------------------------------------------------------------------------

    def aggregate(self, obs: Tensor, goal: Tensor) -> AggregatorOutput:
        return self.aggregator.aggregate_pair(obs, goal)

    def forward(self, obs: Tensor, goal: Tensor) -> GeometryOutput:
        out = self.aggregate(obs, goal)
        layer = self.config.feature_layer
        features = out.feature_maps(layer)
        return GeometryOutput(
            features=features,
            pose=self.pose_head(out.camera_tokens(layer)),
            log_depth=self.depth_head(features),
        )

    def feature_maps(self, obs: Tensor, goal: Tensor) -> Tensor:
        """See `GeometryAggregator.feature_maps`."""
        return self.aggregator.feature_maps(obs, goal)

    def pooled_tokens(self, obs: Tensor, goal: Tensor, grid: tuple[int, int] = (2, 2)) -> Tensor:
        """See `GeometryAggregator.pooled_tokens`: what the policy's MLP adapter consumes."""
        return self.aggregator.pooled_tokens(obs, goal, grid)

    def _require_heads(self) -> None:
        if not self.heads_trained:
            raise CheckpointError(
                f"the pose and depth heads of this model are untrained (loaded from {self.source}); "
                "VGGT's own camera and depth heads are not mapped: use feature_maps / pooled_tokens, or "
                "train the heads with `mgnav train geometry`"
            )

    @torch.no_grad()
    def predict_relative_pose(self, obs: Tensor, goal: Tensor) -> Tensor:
        """(B, 4): the goal camera's pose in the observation's robot frame as (forward m, left m, sin dyaw,
        cos dyaw), dyaw = goal yaw - obs yaw (counter-clockwise), (sin, cos) normalised to unit length."""
        self._require_heads()
        pose = self.forward(obs, goal).pose
        return torch.cat((pose[:, :2], F.normalize(pose[:, 2:], dim=1, eps=1e-6)), dim=1)

    @torch.no_grad()
    def predict_depth(self, obs: Tensor, goal: Tensor) -> Tensor:
        """(B, 2, h*u, w*u) coarse depth in metres of the observation and the goal."""
        self._require_heads()
        log_depth = self.forward(obs, goal).log_depth
        return log_depth.exp().clamp(self.config.min_depth, self.config.max_depth)


def _check_grid(grid: tuple[int, int], side: int) -> tuple[int, int]:
    try:
        gh, gw = (int(g) for g in grid)
    except (TypeError, ValueError):
        raise InvalidInputError(f"grid={grid!r}; expected a pair of positive ints") from None
    if not (1 <= gh <= side and 1 <= gw <= side):
        raise InvalidInputError(f"grid={grid!r}; expected each side in [1, {side}] (the patch grid)")
    return gh, gw


# ----------------------------------------------------------------------------------------------------------
# Helpers for callers holding simulator images


def prepare_images(images: np.ndarray | Tensor, size: int, device: str | torch.device = "cpu") -> Tensor:
    """uint8 RGB (H, W, 3) or (B, H, W, 3) -> float (B, 3, size, size) in [0, 1], area-resized."""
    if isinstance(images, np.ndarray):
        images = torch.from_numpy(np.ascontiguousarray(images))
    if not isinstance(images, Tensor):
        raise InvalidInputError(f"images must be a numpy array or tensor; got {type(images).__name__}")
    if images.ndim == 3:
        images = images.unsqueeze(0)
    if images.ndim != 4 or images.shape[-1] != 3 or images.shape[0] == 0:
        raise InvalidInputError(f"images have shape {tuple(images.shape)}; expected (H, W, 3) or (B, H, W, 3) RGB")
    if images.dtype != torch.uint8:
        raise InvalidInputError(f"images have dtype {images.dtype}; expected uint8 RGB")
    x = images.to(device).permute(0, 3, 1, 2).float() / 255.0
    if x.shape[-2:] != (size, size):
        x = F.interpolate(x, size=(size, size), mode="area" if x.shape[-1] >= size else "bilinear")
    return x.clamp_(0.0, 1.0)


__all__ = [
    "GeometryConfig",
    "GeometryAggregator",
    "AggregatorOutput",
    "GeometryModel",
    "GeometryOutput",
    "check_pair",
    "prepare_images",
]
