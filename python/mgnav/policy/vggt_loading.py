"""Saving and loading geometry checkpoints.

Two formats are read:

* MG-Nav's own: a folder holding `model.safetensors` (its metadata carries the config) and `config.json`,
  written by `save_geometry`. The shipped compact model in `mgnav/assets/geometry/` is one.
* facebookresearch/vggt's: a state dict (`.pt` / `.pth` / `.bin` via torch, or `.safetensors`) whose
  `aggregator.*` keys are loaded into a `GeometryConfig.vggt_1b()` aggregator (or the `config` given). Its
  other heads (camera, depth, point, track) are not mapped; the returned model has `heads_trained = False`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file
from torch import Tensor

from mgnav.errors import CheckpointError, ConfigError
from mgnav.io_utils import atomic_write, atomic_write_json
from mgnav.policy.geometry_model import GeometryConfig, GeometryModel

FORMAT = "mgnav-geometry/1"
WEIGHTS_NAME = "model.safetensors"
CONFIG_NAME = "config.json"
SHIPPED_DIR = Path(__file__).resolve().parent.parent / "assets" / "geometry"
_OFFICIAL_PREFIX = "aggregator."
_SHOW = 8  # key names quoted in an error message


def save_geometry(model: GeometryModel, folder: str | os.PathLike, half: bool = False, extra: dict[str, str] | None = None) -> Path:
    """Writes `folder/model.safetensors` (fp16 when `half`) and `folder/config.json`, each atomically."""
    folder = Path(folder)
    state = {k: v.detach().to("cpu").contiguous() for k, v in model.state_dict().items()}
    if half:
        state = {k: v.half() if v.is_floating_point() else v for k, v in state.items()}
    metadata = {
        "format": FORMAT,
        "config": model.config.to_json(),
        "heads_trained": json.dumps(model.heads_trained),
        "source": model.source,
        **(extra or {}),
    }
    atomic_write(folder / WEIGHTS_NAME, lambda p: save_file(state, str(p), metadata=metadata))
    atomic_write_json(folder / CONFIG_NAME, {"format": FORMAT, "config": model.config.to_dict(), **(extra or {})})
    return folder


def load_geometry(
    path: str | os.PathLike | None = None,
    device: str | torch.device = "cpu",
    config: GeometryConfig | None = None,
) -> GeometryModel:
    """None -> the shipped compact model; an MG-Nav checkpoint folder or file; or an official VGGT
    checkpoint (loaded into `config`, default `GeometryConfig.vggt_1b()`). Returns the model in eval mode."""
    if path is None:
        if not (SHIPPED_DIR / WEIGHTS_NAME).is_file():
            raise CheckpointError(
                f"the shipped geometry checkpoint is missing at {SHIPPED_DIR / WEIGHTS_NAME}; "
                "train one with `mgnav train geometry`"
            )
        path = SHIPPED_DIR
    path = Path(path)
    if not path.exists():
        raise CheckpointError(f"geometry checkpoint {str(path)!r} does not exist")
    if path.is_dir():
        weights = path / WEIGHTS_NAME
        if not weights.is_file():
            raise CheckpointError(f"{str(path)!r} is a folder without {WEIGHTS_NAME}; expected an MG-Nav geometry checkpoint folder")
        path = weights
    metadata = _safetensors_metadata(path) if path.suffix == ".safetensors" else None
    if metadata is not None and metadata.get("format") == FORMAT:
        model = _load_mgnav(path, metadata, config)
    else:
        model = _load_official(path, config or GeometryConfig.vggt_1b())
    return model.to(device).eval()


def _safetensors_metadata(path: Path) -> dict[str, str]:
    try:
        with safe_open(str(path), framework="pt") as fh:
            return fh.metadata() or {}
    except Exception as exc:  # safetensors raises its own error types for truncated / foreign files
        raise CheckpointError(f"{str(path)!r} is not a readable safetensors file: {exc}") from exc


def _load_mgnav(path: Path, metadata: dict[str, str], config: GeometryConfig | None) -> GeometryModel:
    try:
        stored = GeometryConfig.from_dict(json.loads(metadata["config"]))
    except (KeyError, json.JSONDecodeError, ConfigError, TypeError) as exc:
        raise CheckpointError(f"{str(path)!r} has an unreadable geometry config: {exc}") from exc
    if config is not None and config != stored:
        raise CheckpointError(f"{str(path)!r} was saved with {stored}, not the requested {config}")
    model = GeometryModel(stored)
    state = load_file(str(path))
    _check_keys(state, model.state_dict(), str(path))
    model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in state.items()})
    model.heads_trained = json.loads(metadata.get("heads_trained", "true"))
    model.source = str(path)
    return model


def _read_state_dict(path: Path) -> dict[str, Tensor]:
    try:
        if path.suffix == ".safetensors":
            state = load_file(str(path))
        else:
            state = torch.load(str(path), map_location="cpu", weights_only=True, mmap=True)
    except Exception as exc:  # unpickling / format errors of many kinds
        raise CheckpointError(f"cannot read checkpoint {str(path)!r}: {exc}") from exc
    # Training checkpoints nest the weights; data-parallel ones prefix them.
    for nest in ("model", "state_dict"):
        if isinstance(state, dict) and isinstance(state.get(nest), dict):
            state = state[nest]
    if not isinstance(state, dict) or not all(isinstance(v, Tensor) for v in state.values()):
        raise CheckpointError(f"{str(path)!r} does not hold a state dict of tensors")
    if state and all(k.startswith("module.") for k in state):
        state = {k[len("module.") :]: v for k, v in state.items()}
    return state


def _load_official(path: Path, config: GeometryConfig) -> GeometryModel:
    state = _read_state_dict(path)
    aggregator_state = {k[len(_OFFICIAL_PREFIX) :]: v for k, v in state.items() if k.startswith(_OFFICIAL_PREFIX)}
    if not aggregator_state:
        sample = sorted(state)[:_SHOW]
        raise CheckpointError(
            f"{str(path)!r} has no '{_OFFICIAL_PREFIX}*' keys (first keys: {sample}); expected a "
            "facebookresearch/vggt checkpoint or an MG-Nav geometry checkpoint"
        )
    # Build on the meta device: a 1B-parameter model is never initialised only to be overwritten.
    with torch.device("meta"):
        model = GeometryModel(config)
    expected = model.aggregator.state_dict()
    _check_keys(aggregator_state, expected, str(path), prefix=_OFFICIAL_PREFIX, hint=_describe(aggregator_state, config))
    model.aggregator.load_state_dict({k: v.float() for k, v in aggregator_state.items()}, assign=True)
    for head in (model.pose_head, model.depth_head):
        head.to_empty(device="cpu")
        for module in head.modules():
            if hasattr(module, "reset_parameters"):
                module.reset_parameters()
    model.heads_trained = False
    model.source = f"official VGGT aggregator {str(path)!r}"
    return model


def _check_keys(
    state: dict[str, Tensor], expected: dict[str, Tensor], where: str, prefix: str = "", hint: str = ""
) -> None:
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    mismatched = [
        f"{prefix}{k}: checkpoint {tuple(state[k].shape)} vs model {tuple(expected[k].shape)}"
        for k in sorted(set(state) & set(expected))
        if tuple(state[k].shape) != tuple(expected[k].shape)
    ]
    if not (missing or unexpected or mismatched):
        return
    parts = []
    for label, items in (
        ("missing", [prefix + k for k in missing]),
        ("unexpected", [prefix + k for k in unexpected]),
        ("shape mismatch", mismatched),
    ):
        if items:
            more = f" (+{len(items) - _SHOW} more)" if len(items) > _SHOW else ""
            parts.append(f"{len(items)} {label}: {items[:_SHOW]}{more}")
    raise CheckpointError(f"{where} does not match the model configuration: " + "; ".join(parts) + hint)


def _describe(state: dict[str, Tensor], config: GeometryConfig) -> str:
    """What the checkpoint's own shapes say, to help choose the config it needs."""
    found = []
    if "camera_token" in state:
        found.append(f"embed_dim={state['camera_token'].shape[-1]}")
    if "register_token" in state:
        found.append(f"num_register_tokens={state['register_token'].shape[2]}")
    blocks = {k.split(".")[1] for k in state if k.startswith("frame_blocks.")}
    if blocks:
        found.append(f"depth={len(blocks)}")
    found.append("patch_embed='dinov2'" if "patch_embed.cls_token" in state else "patch_embed='conv'")
    return (
        f". The checkpoint looks like {', '.join(found)}; the config has embed_dim={config.embed_dim}, "
        f"num_register_tokens={config.num_register_tokens}, depth={config.depth}, patch_embed={config.patch_embed!r}"
    )


__all__ = ["load_geometry", "save_geometry", "SHIPPED_DIR", "FORMAT"]
