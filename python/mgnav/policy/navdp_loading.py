"""Loading NavDP-format state dicts (InternRobotics/NavDP `NavDP_Policy`, a plain torch state_dict) into
`PolicyConfig.navdp_full()` or any ViT-backbone configuration of the same layout.

Key layout of a NavDP checkpoint and where each part goes here:

    rgbd_encoder.{rgb_model,depth_model}.<dinov2 ViT-S keys>  -> rgbd_encoder.{rgb,depth}_model.model.<timm keys>
    rgbd_encoder.former_query / former_pe / former_net / project_layer       -> same names
    image_encoder.imagegoal_encoder.<ViT keys> (6-channel patch embed)        -> image_encoder.imagegoal_encoder.model.*
    image_encoder.project_layer, point_encoder, decoder.layers.N, input_embed, cond_pos_embed, out_pos_embed,
    layernorm, action_head, critic_head                                       -> same names
    decoder_layer.* (the unused template layer), pixel_encoder.* (pixel goals), *.mask_token   -> ignored

DINOv2's position table is stored for 518 px (37 x 37 patches); it is resampled to the configured grid, as
DINOv2 itself interpolates it at run time. Parameters NavDP does not have (the no-goal token, which NavDP
keeps as zeros) are filled; the adapter and the stop head must be switched off in the configuration.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from mgnav.errors import CheckpointError
from mgnav.policy.navdp import NavDPNetwork, PolicyConfig

_VIT_PREFIXES = (
    ("rgbd_encoder.rgb_model.", "rgbd_encoder.rgb_model.model."),
    ("rgbd_encoder.depth_model.", "rgbd_encoder.depth_model.model."),
    ("image_encoder.imagegoal_encoder.", "image_encoder.imagegoal_encoder.model."),
)
_IGNORED = (re.compile(r"^decoder_layer\."), re.compile(r"^pixel_encoder\."), re.compile(r"\.mask_token$"))
# Ours, absent from NavDP, with the value NavDP implicitly uses.
_FILLED = {"nogoal_token": 0.0}


@dataclass
class NavDPLoadReport:
    loaded: list[str] = field(default_factory=list)
    ignored: list[str] = field(default_factory=list)
    resampled: list[str] = field(default_factory=list)
    filled: list[str] = field(default_factory=list)


def navdp_key_to_ours(key: str) -> str | None:
    """Our parameter name for a NavDP key, None for keys that have no counterpart by design."""
    if any(p.search(key) for p in _IGNORED):
        return None
    for theirs, ours in _VIT_PREFIXES:
        if key.startswith(theirs):
            return ours + key[len(theirs) :]
    return key


def ours_key_to_navdp(key: str) -> str:
    """Inverse of `navdp_key_to_ours` (used to write NavDP-layout files, e.g. for tests and exports)."""
    for theirs, ours in _VIT_PREFIXES:
        if key.startswith(ours):
            return theirs + key[len(ours) :]
    return key


def _strip_wrappers(state: dict[str, Any]) -> dict[str, torch.Tensor]:
    for wrapper in ("state_dict", "model", "module"):
        if isinstance(state.get(wrapper), dict):
            state = state[wrapper]
    out = {}
    for k, v in state.items():
        if not isinstance(v, torch.Tensor):
            continue
        out[k[len("module.") :] if k.startswith("module.") else k] = v
    return out


def _resample_pos_embed(value: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    from timm.layers import resample_abs_pos_embed

    side = int(round((target.shape[1] - 1) ** 0.5))
    return resample_abs_pos_embed(value.float(), new_size=(side, side), num_prefix_tokens=1)


def load_navdp_state_dict(network: NavDPNetwork, state: dict[str, Any]) -> NavDPLoadReport:
    """Copies a NavDP state dict into `network`; every missing key or shape mismatch is named in a
    CheckpointError (nothing is loaded then)."""
    config = network.config
    if config.backbone != "vit":
        raise CheckpointError(f"NavDP checkpoints need backbone='vit' (DINOv2 ViT-S/14), config has {config.backbone!r}")
    if config.adapter or config.stop_head:
        raise CheckpointError(
            "NavDP checkpoints carry no geometry adapter and no stop head: load into a config with "
            "adapter=False, stop_head=False (PolicyConfig.navdp_full()), then fine-tune those parts"
        )
    theirs = _strip_wrappers(state)
    own = network.state_dict()
    report = NavDPLoadReport()
    new_state: dict[str, torch.Tensor] = {}
    problems: list[str] = []
    for key, value in theirs.items():
        ours = navdp_key_to_ours(key)
        if ours is None:
            report.ignored.append(key)
            continue
        if ours not in own:
            problems.append(f"unexpected key {key!r} (no counterpart {ours!r})")
            continue
        target = own[ours]
        if ours.endswith("pos_embed") and value.dim() == 3 and value.shape != target.shape and value.shape[2] == target.shape[2]:
            value = _resample_pos_embed(value, target)
            report.resampled.append(key)
        if tuple(value.shape) != tuple(target.shape):
            problems.append(f"{key!r}: shape {tuple(value.shape)} in the checkpoint, {tuple(target.shape)} expected")
            continue
        new_state[ours] = value.to(target.dtype)
        report.loaded.append(key)
    for key in own:
        if key in new_state:
            continue
        if key in _FILLED:
            new_state[key] = torch.full_like(own[key], _FILLED[key])
            report.filled.append(key)
        else:
            problems.append(f"missing key {ours_key_to_navdp(key)!r}")
    if problems:
        shown = "; ".join(problems[:10]) + (f"; ... {len(problems) - 10} more" if len(problems) > 10 else "")
        raise CheckpointError(f"NavDP state dict does not fit this configuration: {shown}")
    network.load_state_dict(new_state)
    return report


def load_navdp_checkpoint(
    path: str | Path, config: PolicyConfig | None = None, device: str = "cpu"
) -> tuple[NavDPNetwork, NavDPLoadReport]:
    """A NavDP `.ckpt`/`.pth` (torch.save of a state dict) or `.safetensors` file -> network in the full config."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no NavDP checkpoint at {path}")
    try:
        if path.suffix == ".safetensors":
            from safetensors.torch import load_file

            state: dict[str, Any] = load_file(str(path))
        else:
            state = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as exc:  # corrupt file, pickle with code objects, ...
        raise CheckpointError(f"{path} is not a readable NavDP state dict: {exc}") from exc
    if not isinstance(state, dict):
        raise CheckpointError(f"{path} holds a {type(state).__name__}, expected a state dict")
    network = NavDPNetwork(config or PolicyConfig.navdp_full())
    report = load_navdp_state_dict(network, state)
    return network.to(device).eval(), report
