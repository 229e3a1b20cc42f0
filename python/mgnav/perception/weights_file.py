"""The safetensors files of the perception networks (the goal-depth network, the goal-view check): the weights
(fp16 by default), and in the metadata the file's format and the network's config, so a file rebuilds its own
network. One reader and one writer, so every such file refuses the same bad input the same way (the policy's and
the compact encoder's files are read by `read_safetensors` too)."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from torch import nn

from mgnav.errors import CheckpointError
from mgnav.io_utils import atomic_write


def save_weights(model: nn.Module, path: str | os.PathLike, fmt: str, half: bool = True,
                 extra: dict[str, str] | None = None) -> Path:
    """`model`'s weights at `path` (fp16 when `half`), its `config` dataclass and format `fmt` in the metadata;
    written atomically."""
    from safetensors.torch import save_file

    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    if half:
        state = {k: v.half() if v.is_floating_point() else v for k, v in state.items()}
    metadata = {"format": fmt, "config": json.dumps(asdict(model.config)), **(extra or {})}
    path = Path(path)
    atomic_write(path, lambda p: save_file(state, str(p), metadata=metadata))
    return path


def read_safetensors(path: Path, what: str) -> tuple[dict[str, str], dict[str, Any]]:
    """(metadata, tensors) of the safetensors file at `path`; a CheckpointError naming `what` (e.g. "policy")
    for a file that cannot be read as one (truncated, or not safetensors at all)."""
    from safetensors import safe_open

    try:
        with safe_open(str(path), framework="pt") as fh:
            return dict(fh.metadata() or {}), {k: fh.get_tensor(k) for k in fh.keys()}
    except Exception as exc:  # safetensors raises its own error types for truncated or foreign files
        raise CheckpointError(f"cannot read {what} checkpoint {str(path)!r}: {exc}") from exc


def load_weights(path: Path, fmt: str, what: str, build: Callable[[dict[str, Any]], nn.Module],
                 folder_names: tuple[str, ...], hint: str = "") -> nn.Module:
    """The network of the file at `path` (a folder: the first of `folder_names` it holds, else the last), built
    by `build(config dict)` and loaded, in eval mode. A CheckpointError naming `what` (e.g. "depth") for a
    missing, unreadable or foreign file, or weights that do not fit the file's own config; `hint` follows the
    not-found message."""
    p = Path(path)
    if p.is_dir():
        p = next((p / n for n in folder_names if (p / n).is_file()), p / folder_names[-1])
    if not p.is_file():
        raise CheckpointError(f"{what} checkpoint not found at {str(p)!r}{hint}")
    meta, state = read_safetensors(p, what)
    if meta.get("format") != fmt:
        raise CheckpointError(f"{str(p)!r} is not an MG-Nav {what} checkpoint (format {meta.get('format')!r}, "
                              f"expected {fmt!r})")
    model = build(json.loads(meta["config"]))
    try:
        model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in state.items()})
    except RuntimeError as exc:
        raise CheckpointError(f"{what} checkpoint {str(p)!r} does not fit its own config: {exc}") from exc
    return model.eval()


__all__ = ["load_weights", "read_safetensors", "save_weights"]
