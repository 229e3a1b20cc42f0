"""The geometric adapter's model, as users import it: the VGGT-style aggregator with its pre-training heads
(`mgnav.policy.geometry_model`) and its checkpoints (`mgnav.policy.vggt_loading`).

The architecture and the loader live in two modules so that each imports only downward: the loader builds
models of the architecture, and this face imports both (no module here imports this one).
"""

from __future__ import annotations

from mgnav.policy.geometry_model import (
    AggregatorOutput,
    Attention,
    Block,
    ConvPatchEmbed,
    DepthHead,
    DinoPatchEmbed,
    GeometryAggregator,
    GeometryConfig,
    GeometryModel,
    GeometryOutput,
    LayerScale,
    Mlp,
    PoseHead,
    RotaryEmbedding2D,
    check_pair,
    pool_tokens,
    prepare_images,
)
from mgnav.policy.vggt_loading import load_geometry, save_geometry

__all__ = [
    "GeometryConfig",
    "GeometryAggregator",
    "AggregatorOutput",
    "GeometryModel",
    "GeometryOutput",
    "check_pair",
    "prepare_images",
    "load_geometry",
    "save_geometry",
]
