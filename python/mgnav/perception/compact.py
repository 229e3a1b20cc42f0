"""The compact default encoder: a small DINOv2-style ViT trained by `mgnav train encoder`, shipped as
fp16 safetensors with its architecture in the file's metadata."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import torch
from safetensors.torch import save_file

from mgnav import io_utils
from mgnav.errors import CheckpointError
from mgnav.io_utils import atomic_write
from mgnav.perception.vit import COMPACT_SPEC, VitEncoder, VitSpec, build_vit
from mgnav.perception.weights_file import read_safetensors

SHIPPED_WEIGHTS = Path(__file__).resolve().parent.parent / "assets" / "encoder" / "compact.safetensors"


def save_vit(model: torch.nn.Module, spec: VitSpec, path: str | os.PathLike, metadata: dict | None = None) -> Path:
    """Write the model's weights as fp16 safetensors, with `spec` and `metadata` (strings) in the header."""
    tensors = {k: v.detach().to("cpu", torch.float16).contiguous() for k, v in model.state_dict().items()}
    meta = {"mgnav_spec": json.dumps(spec.to_dict()), **{k: str(v) for k, v in (metadata or {}).items()}}
    return atomic_write(path, lambda tmp: save_file(tensors, str(tmp), metadata=meta))


def read_vit(path: str | os.PathLike) -> tuple[torch.nn.Module, VitSpec, dict]:
    """Load a file written by `save_vit` into a fresh float32 model (strict key and shape check)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"compact encoder weights {str(path)!r} do not exist (train them with `mgnav train encoder`)")
    meta, tensors = read_safetensors(path, "compact encoder")
    tensors = {k: v.float() for k, v in tensors.items()}
    if "mgnav_spec" not in meta:
        raise CheckpointError(f"{str(path)!r} has no 'mgnav_spec' metadata; it was not written by save_vit")
    spec = VitSpec.from_dict(json.loads(meta.pop("mgnav_spec")))
    model = build_vit(spec)
    expected = model.state_dict()
    missing, unexpected = sorted(set(expected) - set(tensors)), sorted(set(tensors) - set(expected))
    if missing or unexpected:
        raise CheckpointError(f"{str(path)!r} does not match its own spec: missing {missing}, unexpected {unexpected}")
    bad = [f"{k}: {tuple(v.shape)} vs {tuple(expected[k].shape)}" for k, v in tensors.items() if v.shape != expected[k].shape]
    if bad:
        raise CheckpointError(f"{str(path)!r}: shapes do not match its spec: {'; '.join(bad[:6])}")
    model.load_state_dict(tensors, strict=True)
    return model, spec, meta


def file_digest(path: str | os.PathLike) -> str:
    """The digest an encoder's name carries: the first 10 hex digits of its weights' sha256."""
    return io_utils.file_digest(path, 10)


def load_compact(path: str | os.PathLike | None = None, **kwargs) -> VitEncoder:
    """The trained compact encoder (the shipped file by default, or a `mgnav train encoder` run folder's
    `model.safetensors`). Its name carries the weights' digest."""
    path = SHIPPED_WEIGHTS if path is None else Path(path)
    if path.is_dir():
        path = path / "model.safetensors"
    model, spec, _ = read_vit(path)
    return VitEncoder(model, spec, name=f"compact-{file_digest(path)}", **kwargs)


def random_compact(seed: int = 0, spec: VitSpec = COMPACT_SPEC, **kwargs) -> VitEncoder:
    """The same network as the compact default, untrained (seeded): the baseline that shows what training adds."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = build_vit(spec)
    # The name carries the architecture too: tour caches keyed by it must not outlive a change of COMPACT_SPEC.
    arch = hashlib.sha256(json.dumps(spec.to_dict(), sort_keys=True).encode()).hexdigest()[:6]
    return VitEncoder(model, spec, name=f"random-compact-{arch}-s{seed}", **kwargs)
