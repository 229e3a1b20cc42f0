"""The NavDP-style network: RGB-D memory tokens, goal tokens, geometry-adapter tokens, a transformer denoiser over
a horizon of waypoint steps, a critic head and a goal-match (stop) head.

The module layout follows NavDP's (an RGB-D backbone whose patch tokens are compressed by learned queries through
a TransformerDecoder; a Linear point-goal encoder; an image-goal encoder over [goal | current] stacked
channel-wise; one causal TransformerDecoder shared by the denoiser and the critic, the critic seeing no goal), so
that `navdp_loading` can map a NavDP state dict onto `PolicyConfig.navdp_full()`. The compact default swaps the
DINOv2 ViT-S/14 backbones for small strided convolutions that train in minutes on a CPU.

Trajectories are represented as per-waypoint displacements divided by `step_scale` (NavDP: 0.25 m), so one
expert step of 0.25 m is a unit vector; waypoints are their cumulative sum times `step_scale`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from mgnav.errors import ConfigError

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
DEPTH_MIN_M = 0.1
DEPTH_MAX_M = 5.0
GOAL_SLOTS = 3  # NavDP's condition carries three goal slots (point, image, pixel); one mode fills all three


@dataclass(frozen=True)
class PolicyConfig:
    """Every size of the network. Checkpoints record it and refuse to load into another one."""

    backbone: str = "conv"  # "conv" (compact default) or "vit" (timm ViT, NavDP's DINOv2 ViT-S/14 layout)
    image_size: int = 64  # side of the square the backbones see; observations are resized to it
    obs_size: tuple[int, int] = (128, 128)  # (H, W) the policy accepts from the simulator
    token_dim: int = 96  # width of the condition and the denoiser
    heads: int = 4
    depth: int = 2  # denoiser TransformerDecoder layers (NavDP: temporal_depth)
    backbone_dim: int = 64  # width of the backbone tokens (NavDP: 384)
    backbone_depth: int = 4  # ViT blocks (vit backbone only)
    backbone_heads: int = 4  # ViT heads (vit backbone only)
    patch_size: int = 8  # stride of the conv stem or the ViT patch size (NavDP: 14)
    former_heads: int = 4
    former_layers: int = 1  # NavDP: 2
    former_ff: int = 256  # NavDP keeps PyTorch's default 2048
    memory_size: int = 1  # RGB frames in the memory queue (NavDP: 8)
    queries_per_frame: int = 16  # learned queries per memory frame (NavDP: 16, i.e. 128 queries for 8 frames)
    horizon: int = 8  # W waypoints (NavDP: 24)
    waypoint_dim: int = 2  # (forward, left); NavDP predicts 3
    point_dim: int = 2  # point-goal input width; NavDP uses 3
    step_scale: float = 0.25  # metres per unit of the denoised displacement
    diffusion_steps: int = 10
    depth_scale: float = 0.2  # depth in metres (clipped to [0.1, 5]) is multiplied by this; NavDP: 1.0
    adapter: bool = True  # geometry-adapter tokens in the condition
    geometry_tokens: int = 8  # n of GeometryAggregator.pooled_tokens (B, n, D')
    geometry_dim: int = 256  # D' of GeometryAggregator.pooled_tokens (2 x the compact aggregator's 128)
    stop_head: bool = True
    dropout: float = 0.0  # transformer dropout; NavDP keeps PyTorch's 0.1, off here: it costs a CPU step ~15%

    def __post_init__(self) -> None:
        if self.backbone not in ("conv", "vit"):
            raise ConfigError(f"backbone must be 'conv' or 'vit', got {self.backbone!r}")
        if self.image_size % self.patch_size:
            raise ConfigError(
                f"image_size {self.image_size} must be a multiple of patch_size {self.patch_size}"
            )
        if self.backbone == "conv" and self.patch_size not in (4, 8, 16):
            raise ConfigError(f"the conv backbone needs patch_size 4, 8 or 16, got {self.patch_size}")
        if self.token_dim % self.heads:
            raise ConfigError(f"token_dim {self.token_dim} is not divisible by heads {self.heads}")
        for name in ("horizon", "memory_size", "queries_per_frame", "diffusion_steps", "depth"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.waypoint_dim < 2 or self.point_dim < 2:
            raise ConfigError("waypoint_dim and point_dim must be >= 2 (forward, left first)")

    @property
    def patches_per_image(self) -> int:
        return (self.image_size // self.patch_size) ** 2

    @property
    def n_queries(self) -> int:
        return self.memory_size * self.queries_per_frame

    @property
    def n_condition(self) -> int:
        """Time token, goal slots, memory tokens (the adapter tokens come after, with their own positions)."""
        return 1 + GOAL_SLOTS + self.n_queries

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PolicyConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ConfigError(f"unknown policy config keys {sorted(unknown)}")
        values = dict(data)
        if "obs_size" in values:
            values["obs_size"] = tuple(values["obs_size"])
        return cls(**values)

    @classmethod
    def navdp_full(cls, adapter: bool = False, **overrides: Any) -> PolicyConfig:
        """NavDP's released size: 224 px, ViT-S/14 RGB and depth backbones, 8-frame memory, 24 3-D waypoints."""
        base = cls(
            backbone="vit",
            image_size=224,
            obs_size=(224, 224),
            token_dim=384,
            heads=8,
            depth=16,
            backbone_dim=384,
            backbone_depth=12,
            backbone_heads=6,
            patch_size=14,
            former_heads=8,
            former_layers=2,
            former_ff=2048,
            memory_size=8,
            queries_per_frame=16,
            horizon=24,
            waypoint_dim=3,
            point_dim=3,
            step_scale=0.25,
            diffusion_steps=10,
            depth_scale=1.0,
            adapter=adapter,
            stop_head=False,
            dropout=0.1,
        )
        return replace(base, **overrides)


class SinusoidalTimeEmbedding(nn.Module):
    """Diffusion step -> vector; parameter-free like NavDP's."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dim = dim

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        freqs = torch.exp(torch.arange(half, device=t.device) * (-math.log(10000.0) / (half - 1)))
        angles = t.float()[:, None] * freqs[None, :]
        return torch.cat([angles.sin(), angles.cos()], dim=-1)


class LearnedPositions(nn.Module):
    """A learned position vector per sequence slot (NavDP's LearnablePositionalEncoding key layout)."""

    def __init__(self, dim: int, length: int) -> None:
        super().__init__()
        self.position_embedding = nn.Embedding(length, dim)

    def forward(self, n: int) -> torch.Tensor:
        if n > self.position_embedding.num_embeddings:
            raise ConfigError(f"sequence of {n} exceeds {self.position_embedding.num_embeddings} positions")
        return self.position_embedding.weight[:n]


class ConvBackbone(nn.Module):
    """Strided convolutions -> one token per `patch_size` x `patch_size` cell (the compact default)."""

    def __init__(self, in_channels: int, dim: int, patch_size: int) -> None:
        super().__init__()
        n_down = int(round(math.log2(patch_size)))
        layers: list[nn.Module] = []
        channels = in_channels
        for i in range(n_down):
            out = dim if i == n_down - 1 else max(16, dim // 2 ** (n_down - 1 - i))
            layers += [nn.Conv2d(channels, out, 3, stride=2, padding=1), nn.GroupNorm(1, out), nn.GELU()]
            channels = out
        layers += [nn.Conv2d(dim, dim, 3, padding=1)]
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).flatten(2).transpose(1, 2)  # (B, h*w, dim)


class ViTBackbone(nn.Module):
    """timm ViT without its head: patch tokens after the final norm, as DINOv2's get_intermediate_layers."""

    def __init__(self, in_channels: int, config: PolicyConfig) -> None:
        super().__init__()
        from timm.models.vision_transformer import VisionTransformer

        self.model = VisionTransformer(
            img_size=config.image_size,
            patch_size=config.patch_size,
            in_chans=in_channels,
            embed_dim=config.backbone_dim,
            depth=config.backbone_depth,
            num_heads=config.backbone_heads,
            init_values=1e-5,  # DINOv2's LayerScale (ls1.gamma, ls2.gamma)
            num_classes=0,
            global_pool="",
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.model.forward_features(x)[:, self.model.num_prefix_tokens :]


def make_backbone(in_channels: int, config: PolicyConfig) -> nn.Module:
    if config.backbone == "conv":
        return ConvBackbone(in_channels, config.backbone_dim, config.patch_size)
    return ViTBackbone(in_channels, config)


class RGBDEncoder(nn.Module):
    """RGB frames of the memory queue and the current depth -> `n_queries` memory tokens of width token_dim."""

    def __init__(self, config: PolicyConfig) -> None:
        super().__init__()
        self.config = config
        depth_channels = 3 if config.backbone == "vit" else 1  # NavDP feeds depth replicated to 3 channels
        self.rgb_model = make_backbone(3, config)
        self.depth_model = make_backbone(depth_channels, config)
        d = config.backbone_dim
        self.former_query = LearnedPositions(d, config.n_queries)
        self.former_pe = LearnedPositions(d, (config.memory_size + 1) * config.patches_per_image)
        layer = nn.TransformerDecoderLayer(
            d, config.former_heads, dim_feedforward=config.former_ff, dropout=config.dropout, batch_first=True
        )
        self.former_net = nn.TransformerDecoder(layer, config.former_layers)
        self.project_layer = nn.Linear(d, config.token_dim)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def rgb_tokens(self, rgb: torch.Tensor) -> torch.Tensor:
        """rgb (B,3,S,S) in [0,1] -> (B, patches, backbone_dim)."""
        return self.rgb_model((rgb - self.mean) / self.std)

    def depth_tokens(self, depth: torch.Tensor) -> torch.Tensor:
        """depth (B,1,S,S) metres -> (B, patches, backbone_dim)."""
        d = depth.clamp(DEPTH_MIN_M, DEPTH_MAX_M) * self.config.depth_scale
        if self.config.backbone == "vit":
            d = d.expand(-1, 3, -1, -1)
        return self.depth_model(d)

    def compress(self, rgb_queue: torch.Tensor, depth_tokens: torch.Tensor) -> torch.Tensor:
        """rgb_queue (B, memory_size, patches, d) oldest first, depth (B, patches, d) -> (B, n_queries, D)."""
        b = rgb_queue.shape[0]
        tokens = torch.cat([rgb_queue.flatten(1, 2), depth_tokens], dim=1)
        tokens = tokens + self.former_pe(tokens.shape[1])
        queries = self.former_query(self.config.n_queries).expand(b, -1, -1)
        return self.project_layer(self.former_net(queries, tokens))


class ImageGoalEncoder(nn.Module):
    """[goal | current] stacked channel-wise (6 channels, [0,1]) -> one goal token."""

    def __init__(self, config: PolicyConfig) -> None:
        super().__init__()
        self.backbone_kind = config.backbone
        self.imagegoal_encoder = make_backbone(6, config)
        # The conv variant keeps the spatial layout (where the goal appears matters); NavDP mean-pools its ViT.
        width = config.backbone_dim * (config.patches_per_image if config.backbone == "conv" else 1)
        self.project_layer = nn.Linear(width, config.token_dim)

    def forward(self, stacked: torch.Tensor) -> torch.Tensor:
        tokens = self.imagegoal_encoder(stacked)
        pooled = tokens.flatten(1) if self.backbone_kind == "conv" else tokens.mean(dim=1)
        return self.project_layer(pooled)


class GeometryAdapter(nn.Module):
    """Paper 3.4.1: MLP over the pooled geometry tokens of (obs, goal) -> tokens of the policy's width."""

    def __init__(self, config: PolicyConfig) -> None:
        super().__init__()
        self.mlp = nn.Sequential(
            nn.LayerNorm(config.geometry_dim),
            nn.Linear(config.geometry_dim, config.token_dim),
            nn.GELU(),
            nn.Linear(config.token_dim, config.token_dim),
        )
        self.positions = LearnedPositions(config.token_dim, config.geometry_tokens)
        # Stands in for the geometry tokens when there are none (point-goal mode, adapter dropout in training).
        self.absent = nn.Parameter(torch.zeros(config.geometry_tokens, config.token_dim))

    def forward(self, geometry: torch.Tensor | None, batch: int, present: torch.Tensor | None = None) -> torch.Tensor:
        """geometry (B, n, D') or None -> (B, n, token_dim); rows with present=False use the absent tokens."""
        n = self.absent.shape[0]
        absent = self.absent.expand(batch, -1, -1)
        if geometry is None:
            out = absent
        else:
            out = self.mlp(geometry)
            if present is not None:
                out = torch.where(present.view(-1, 1, 1), out, absent)
        return out + self.positions(n)


class StopHead(nn.Module):
    """Goal match: a learned query attends over the condition tokens -> logit of 'goal reached and faced'."""

    def __init__(self, config: PolicyConfig) -> None:
        super().__init__()
        self.query = nn.Parameter(torch.zeros(1, 1, config.token_dim))
        self.attn = nn.MultiheadAttention(config.token_dim, config.heads, batch_first=True)
        self.mlp = nn.Sequential(
            nn.LayerNorm(config.token_dim), nn.Linear(config.token_dim, config.token_dim), nn.GELU(),
            nn.Linear(config.token_dim, 1),
        )

    def forward(self, condition: torch.Tensor) -> torch.Tensor:
        q = self.query.expand(condition.shape[0], -1, -1)
        pooled, _ = self.attn(q, condition, condition, need_weights=False)
        return self.mlp(pooled[:, 0])[:, 0]


class NavDPNetwork(nn.Module):
    """The whole network. Inputs are torch tensors already resized to `image_size`; `NavPolicy` does I/O."""

    def __init__(self, config: PolicyConfig) -> None:
        super().__init__()
        self.config = config
        d = config.token_dim
        self.rgbd_encoder = RGBDEncoder(config)
        self.point_encoder = nn.Linear(config.point_dim, d)
        self.image_encoder = ImageGoalEncoder(config)
        self.nogoal_token = nn.Parameter(torch.zeros(1, d))
        layer = nn.TransformerDecoderLayer(
            d, config.heads, dim_feedforward=4 * d, dropout=config.dropout, activation="gelu", batch_first=True,
            norm_first=True,
        )
        self.decoder = nn.TransformerDecoder(layer, config.depth)
        self.input_embed = nn.Linear(config.waypoint_dim, d)
        self.cond_pos_embed = LearnedPositions(d, config.n_condition)
        self.out_pos_embed = LearnedPositions(d, config.horizon)
        self.time_emb = SinusoidalTimeEmbedding(d)
        self.layernorm = nn.LayerNorm(d)
        self.action_head = nn.Linear(d, config.waypoint_dim)
        self.critic_head = nn.Linear(d, 1)
        self.adapter = GeometryAdapter(config) if config.adapter else None
        self.stop = StopHead(config) if config.stop_head else None
        causal = torch.triu(torch.full((config.horizon, config.horizon), float("-inf")), diagonal=1)
        self.register_buffer("causal_mask", causal, persistent=False)

    # --- condition -------------------------------------------------------------------------------------------

    def memory_tokens(self, rgb_queue_tokens: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        return self.rgbd_encoder.compress(rgb_queue_tokens, self.rgbd_encoder.depth_tokens(depth))

    def point_goal_token(self, goal: torch.Tensor) -> torch.Tensor:
        """goal (B, 2) (forward, left) metres -> (B, D); padded with zeros when point_dim is 3 (NavDP)."""
        if goal.shape[1] < self.config.point_dim:
            goal = F.pad(goal, (0, self.config.point_dim - goal.shape[1]))
        return self.point_encoder(goal)

    def image_goal_token(self, goal_rgb: torch.Tensor, rgb: torch.Tensor) -> torch.Tensor:
        return self.image_encoder(torch.cat([goal_rgb, rgb], dim=1))

    def no_goal_token(self, batch: int) -> torch.Tensor:
        return self.nogoal_token.expand(batch, -1)

    def condition(
        self,
        memory: torch.Tensor,
        goal: torch.Tensor,
        geometry: torch.Tensor | None = None,
        geometry_present: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """[goal x3, memory tokens (+pos), adapter tokens]; the time token is prepended per denoising step."""
        b = memory.shape[0]
        goal_slots = goal[:, None, :].expand(-1, GOAL_SLOTS, -1)
        cond = torch.cat([goal_slots, memory], dim=1) + self.cond_pos_embed(self.config.n_condition)[1:]
        if self.adapter is not None:
            cond = torch.cat([cond, self.adapter(geometry, b, geometry_present)], dim=1)
        return cond

    # --- heads -----------------------------------------------------------------------------------------------

    def predict_noise(self, x_t: torch.Tensor, t: torch.Tensor, condition: torch.Tensor) -> torch.Tensor:
        """x_t (N, W, dim) noisy displacements, t (N,) steps, condition (N, C, D) -> predicted noise."""
        time_token = self.time_emb(t)[:, None, :] + self.cond_pos_embed(1)
        memory = torch.cat([time_token, condition], dim=1)
        tgt = self.input_embed(x_t) + self.out_pos_embed(self.config.horizon)
        out = self.decoder(tgt, memory, tgt_mask=self.causal_mask)
        return self.action_head(self.layernorm(out))

    def predict_critic(self, displacements: torch.Tensor, condition: torch.Tensor) -> torch.Tensor:
        """Score of clean trajectories (N, W, dim); the time and goal slots are masked out (critic is goal-free)."""
        n_cond = 1 + condition.shape[1]
        mask = torch.zeros(self.config.horizon, n_cond, device=condition.device)
        mask[:, : 1 + GOAL_SLOTS] = float("-inf")
        time_token = torch.zeros_like(condition[:, :1]) + self.cond_pos_embed(1)
        memory = torch.cat([time_token, condition], dim=1)
        tgt = self.input_embed(displacements) + self.out_pos_embed(self.config.horizon)
        out = self.decoder(tgt, memory, memory_mask=mask)
        return self.critic_head(self.layernorm(out).mean(dim=1))[:, 0]

    def predict_stop(self, condition: torch.Tensor) -> torch.Tensor:
        if self.stop is None:
            raise ConfigError("this policy configuration has no stop head (stop_head=False)")
        return self.stop(condition)

    def parameter_count(self) -> int:
        return sum(p.numel() for p in self.parameters())
