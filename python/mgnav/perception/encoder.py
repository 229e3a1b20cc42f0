"""The encoder contract and the torch machinery every neural backend shares.

`encode(images uint8 (B, H, W, 3)) -> Encoded(cls (B, C) float32 L2-normalised, patches (B, h, w, C))`.
`name` identifies the weights (it is recorded in graph files and checked when they are loaded), `dim` is C.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import torch

from mgnav.errors import ConfigError
from mgnav.onnx_session import ort_session, require_onnxruntime
from mgnav.perception.images import IMAGENET_MEAN, IMAGENET_STD, as_image_batch, resolve_device, to_model_input


@dataclass(frozen=True)
class Encoded:
    """Encoder output: one L2-normalised global descriptor per image and the grid of patch features."""

    cls: np.ndarray  # (B, C) float32, unit norm
    patches: np.ndarray  # (B, h, w, C) float32, not normalised (mask averaging happens downstream)


@runtime_checkable
class Encoder(Protocol):
    """What MG-Nav needs from an image encoder. Implement this to plug in your own."""

    name: str
    dim: int

    def encode(self, images: np.ndarray) -> Encoded: ...


def l2_normalise(x: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """Rows of `x` scaled to unit norm (a zero row stays zero instead of becoming NaN)."""
    norm = np.linalg.norm(x, axis=-1, keepdims=True)
    return (x / np.maximum(norm, eps)).astype(np.float32, copy=False)


class TorchEncoder:
    """Batching, device placement, eval mode, resizing and ImageNet normalisation around a torch backbone.

    Subclasses implement `_forward(x) -> (cls (B, C), patch_tokens (B, h*w, C))` on a prepared batch.
    """

    def __init__(
        self,
        module: torch.nn.Module,
        *,
        name: str,
        dim: int,
        input_size: tuple[int, int],
        patch_size: int,
        device: str | torch.device | None = None,
        batch_size: int = 64,
        mean: tuple[float, float, float] = IMAGENET_MEAN,
        std: tuple[float, float, float] = IMAGENET_STD,
        runtime: str | None = None,
    ) -> None:
        """`runtime`: "onnx" (the CPU's default) runs `encode`'s forwards as an ONNX Runtime graph of `_forward`
        (`mgnav.onnx_session`; embeddings agree with PyTorch's to ~1e-5), "torch" (another device's default)
        in PyTorch. The graph is traced at the first `encode` and holds the weights of that moment; training
        reads `module` directly, in PyTorch either way."""
        self.name = name
        self.dim = int(dim)
        self.input_size = (int(input_size[0]), int(input_size[1]))
        self.patch_size = int(patch_size)
        self.grid = (self.input_size[0] // self.patch_size, self.input_size[1] // self.patch_size)
        self.batch_size = int(batch_size)
        self.device = resolve_device(device)
        self.mean, self.std = mean, std
        self.module = module.to(self.device).eval()
        for p in self.module.parameters():
            p.requires_grad_(False)
        self.runtime = runtime or ("onnx" if self.device.type == "cpu" else "torch")
        if self.runtime not in ("onnx", "torch"):
            raise ConfigError(f"encoder runtime must be 'onnx' or 'torch', got {self.runtime!r}")
        if self.runtime == "onnx":
            if self.device.type != "cpu":
                raise ConfigError(f"encoder runtime 'onnx' runs on the CPU; device {self.device} takes 'torch'")
            require_onnxruntime()
        self._sessions: dict[int, object] = {}  # torch threads -> the onnx graph (any batch size)

    def _forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        raise NotImplementedError

    def encode(self, images: np.ndarray) -> Encoded:
        batch = as_image_batch(images)
        cls_parts, patch_parts = [], []
        with torch.inference_mode():
            for start in range(0, len(batch), self.batch_size):
                x = to_model_input(batch[start : start + self.batch_size], self.input_size, self.device, self.mean, self.std)
                cls, tokens = self._run(x)
                cls_parts.append(torch.nn.functional.normalize(cls.float(), dim=-1).cpu().numpy())
                patch_parts.append(tokens.float().reshape(len(x), *self.grid, -1).cpu().numpy())
        return Encoded(cls=np.concatenate(cls_parts).astype(np.float32), patches=np.concatenate(patch_parts).astype(np.float32))

    def _run(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.runtime == "torch":
            return self._forward(x)
        threads = torch.get_num_threads()
        session = self._sessions.get(threads)
        if session is None:
            session = self._sessions[threads] = ort_session(
                self.module, lambda: _Forward(self), (x,), ["x"], ["cls", "tokens"], threads,
                dynamic_axes={"x": {0: "batch"}, "cls": {0: "batch"}, "tokens": {0: "batch"}})
        cls, tokens = session.run(None, {"x": x.numpy()})
        return torch.from_numpy(cls), torch.from_numpy(tokens)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, dim={self.dim}, input={self.input_size}, device={self.device})"


class _Forward(torch.nn.Module):
    """A TorchEncoder's `_forward` as a module, for tracing."""

    def __init__(self, encoder: TorchEncoder) -> None:
        super().__init__()
        self.encoder = encoder

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.encoder._forward(x)
