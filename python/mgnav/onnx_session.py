"""ONNX Runtime sessions of the project's own torch modules, for inference on the CPU.

At this project's model sizes (a 2.4 M-parameter ViT, a two-layer denoiser over 8-16 samples) a forward is many
small operations, and PyTorch's per-operation dispatch costs more than their arithmetic; ONNX Runtime runs the
traced graph with little overhead (docs/speed.md: 2-2.7x on this box). A module is traced once per input shape
(about a second); its weights are read at tracing time, so a session serves only the weights it was built from.
"""

from __future__ import annotations

import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path

import torch
from torch import nn

from mgnav.errors import ConfigError


def require_onnxruntime():
    """The onnxruntime module, or a ConfigError naming the packages (torch's exporter needs onnx too)."""
    try:
        import onnx  # noqa: F401
        import onnxruntime
    except ImportError as e:
        raise ConfigError(f"runtime 'onnx' needs the onnx and onnxruntime packages ({e.name} is missing): "
                          "pip install onnx onnxruntime, or choose runtime 'torch'") from e
    return onnxruntime


def ort_session(owner: nn.Module, make: Callable[[], nn.Module], example: tuple[torch.Tensor, ...],
                inputs: list[str], outputs: list[str], threads: int, dynamic_axes: dict | None = None):
    """A session of the module `make()` builds, traced on `example`; `owner` holds its weights."""
    ort = require_onnxruntime()
    options = ort.SessionOptions()
    options.intra_op_num_threads, options.inter_op_num_threads = threads, 1
    # idle pool threads sleep instead of spinning: a spinning thread takes a core from PyTorch's own threads
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    params = [p.requires_grad for p in owner.parameters()]
    # A file, not a buffer: a graph over protobuf's 2 GiB (a ViT-L) keeps its weights beside it, and the
    # session has read them by the time the folder goes.
    with tempfile.TemporaryDirectory(prefix="mgnav-onnx-") as folder:
        path = Path(folder) / "graph.onnx"
        try:  # the exporter takes no weight that requires grad (nor a view made of one); these graphs never train
            for p in owner.parameters():
                p.requires_grad_(False)
            with warnings.catch_warnings(), torch.no_grad():
                warnings.simplefilter("ignore")  # the exporter's notes on tracing python floats and loops
                torch.onnx.export(make(), example, str(path), dynamo=False, input_names=inputs,
                                  output_names=outputs, opset_version=17, dynamic_axes=dynamic_axes)
        finally:
            for p, grad in zip(owner.parameters(), params):
                p.requires_grad_(grad)
        return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
