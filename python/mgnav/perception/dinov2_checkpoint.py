"""Official DINOv2 checkpoints (torch-hub `.pth` layout) <-> the timm ViT of `mgnav.perception.vit`.

The hub layout names: `cls_token`, `pos_embed` (1, 1 + N, C) with the CLS position first, optional
`register_tokens` (1, R, C) without positions, `mask_token`, `patch_embed.proj`, `blocks.N.{norm1, attn.qkv,
attn.proj, ls1.gamma, norm2, mlp.fc1, mlp.fc2, ls2.gamma}`, `norm`. The positional grid of the checkpoint
(37 x 37 at 518 px for the released models) is resampled to the grid of the requested input size.
"""

from __future__ import annotations

import math
import os
from dataclasses import replace
from pathlib import Path

import torch
from timm.layers import resample_abs_pos_embed
from timm.models.vision_transformer import VisionTransformer

from mgnav.errors import CheckpointError
from mgnav.perception.vit import VitSpec, build_vit

_BLOCK_KEYS = (
    "norm1.weight", "norm1.bias", "attn.qkv.weight", "attn.qkv.bias", "attn.proj.weight", "attn.proj.bias",
    "ls1.gamma", "norm2.weight", "norm2.bias", "mlp.fc1.weight", "mlp.fc1.bias", "mlp.fc2.weight",
    "mlp.fc2.bias", "ls2.gamma",
)  # fmt: skip


def read_state_dict(path: str | os.PathLike) -> dict[str, torch.Tensor]:
    """Tensors of a `.pth`/`.pt` (torch.save, read with weights_only) or `.safetensors` file."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"weights file {str(path)!r} does not exist (expected a .pth or .safetensors file)")
    try:
        if path.suffix == ".safetensors":
            from safetensors.torch import load_file

            sd = load_file(str(path))
        else:
            sd = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # corrupt or foreign file: say which file
        raise CheckpointError(f"cannot read weights file {str(path)!r}: {exc}") from exc
    for wrapper in ("model", "state_dict", "teacher"):  # training checkpoints nest the weights
        if isinstance(sd, dict) and isinstance(sd.get(wrapper), dict):
            sd = sd[wrapper]
    if not isinstance(sd, dict) or not all(isinstance(v, torch.Tensor) for v in sd.values()):
        raise CheckpointError(f"{str(path)!r} holds no state dict of tensors")
    return sd


def official_keys(spec: VitSpec) -> set[str]:
    if spec.stem != "patch":
        raise CheckpointError(f"the DINOv2 hub layout has a linear patch embedding, not a {spec.stem!r} stem")
    keys = {"cls_token", "pos_embed", "patch_embed.proj.weight", "patch_embed.proj.bias", "norm.weight", "norm.bias"}
    if spec.registers:
        keys.add("register_tokens")
    keys.update(f"blocks.{i}.{k}" for i in range(spec.depth) for k in _BLOCK_KEYS)
    return keys


def _check_keys(sd: dict[str, torch.Tensor], spec: VitSpec, source: str) -> None:
    expected = official_keys(spec)
    present = set(sd) - {"mask_token"}  # only used in DINOv2 training
    missing, unexpected = sorted(expected - present), sorted(present - expected)
    if missing or unexpected:
        raise CheckpointError(
            f"{source} does not match a DINOv2 ViT (dim {spec.embed_dim}, depth {spec.depth}, "
            f"registers {spec.registers}): missing keys {_short(missing)}, unexpected keys {_short(unexpected)}"
        )


def _short(keys: list[str], n: int = 8) -> str:
    return "[]" if not keys else "[" + ", ".join(keys[:n]) + (f", ... ({len(keys)} in all)" if len(keys) > n else "") + "]"


def official_to_timm(sd: dict[str, torch.Tensor], spec: VitSpec, source: str = "checkpoint") -> dict[str, torch.Tensor]:
    """Convert a hub-layout state dict to the timm model of `spec` (same registers), resampling positions."""
    _check_keys(sd, spec, source)
    pos = sd["pos_embed"]
    n_patch = pos.shape[1] - 1
    side = math.isqrt(n_patch)
    if pos.ndim != 3 or side * side != n_patch:
        raise CheckpointError(f"{source}: pos_embed of shape {tuple(pos.shape)} is not (1, 1 + n*n, C)")
    out = {k: v for k, v in sd.items() if k not in ("mask_token", "register_tokens", "cls_token", "pos_embed")}
    cls_pos, patch_pos = pos[:, :1], pos[:, 1:]
    if side != spec.grid:
        patch_pos = resample_abs_pos_embed(
            patch_pos, new_size=(spec.grid, spec.grid), old_size=(side, side), num_prefix_tokens=0, verbose=False
        )
    if spec.registers:  # timm: positions for patches only, the CLS position folded into the token
        out["reg_token"] = sd["register_tokens"]
        out["cls_token"] = sd["cls_token"] + cls_pos
        out["pos_embed"] = patch_pos
    else:
        out["cls_token"] = sd["cls_token"]
        out["pos_embed"] = torch.cat([cls_pos, patch_pos], dim=1)
    return out


def timm_to_official(model: VisionTransformer, spec: VitSpec) -> dict[str, torch.Tensor]:
    """The hub layout of a timm ViT built by `build_vit(spec)` (exact inverse of `official_to_timm`)."""
    official_keys(spec)  # refuses a convolutional stem, which the hub layout cannot hold
    sd = {k: v.detach().clone() for k, v in model.state_dict().items()}
    dim = spec.embed_dim
    out = {k: v for k, v in sd.items() if k not in ("reg_token", "cls_token", "pos_embed")}
    out["mask_token"] = torch.zeros(1, dim)
    if spec.registers:
        out["register_tokens"] = sd["reg_token"]
        out["cls_token"] = sd["cls_token"]
        out["pos_embed"] = torch.cat([torch.zeros(1, 1, dim), sd["pos_embed"]], dim=1)
    else:
        out["cls_token"] = sd["cls_token"]
        out["pos_embed"] = sd["pos_embed"]
    return out


def load_official(path: str | os.PathLike, spec: VitSpec) -> tuple[VisionTransformer, VitSpec]:
    """Build the ViT of `spec` and load an official checkpoint into it, strictly.

    The number of register tokens is read from the checkpoint (DINOv2 `_reg4` releases have 4); every other
    mismatch (depth, width, a foreign file) is a CheckpointError naming the keys or shapes at fault.
    """
    source = repr(str(path))
    sd = read_state_dict(path)
    if "register_tokens" in sd:
        spec = replace(spec, registers=int(sd["register_tokens"].shape[1]))
    model = build_vit(spec)
    converted = official_to_timm(sd, spec, source)
    expected = model.state_dict()
    bad = [
        f"{k}: checkpoint {tuple(v.shape)} vs model {tuple(expected[k].shape)}"
        for k, v in converted.items()
        if k in expected and v.shape != expected[k].shape
    ]
    if bad:
        raise CheckpointError(f"{source}: tensor shapes do not match the configuration: {'; '.join(bad[:6])}")
    result = model.load_state_dict(converted, strict=False)
    if result.missing_keys or result.unexpected_keys:  # a bug in the mapping above, never the user's file
        raise CheckpointError(
            f"{source}: conversion left missing {result.missing_keys} / unexpected {result.unexpected_keys}"
        )
    return model, spec
