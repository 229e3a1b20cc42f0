"""Monocular depth of an RGB image: what places the goal image metrically.

A goal image comes without depth (Habitat's ImageNav and InstanceImageNav give RGB only). Predicted depth,
cut to the agent's body height and flattened onto the floor like a depth frame (`mgnav.scan_match`), can be
matched against the tour's scan map around the retrieved goal node; the result is the goal camera's map pose,
which turns the last leg into a point-goal hop. The network is a small U-Net (strided convolutions down to
1/32, bilinear upsampling with skip connections back to 1/2) that predicts log-depth; the shipped one is
trained on the project's simulator (`mgnav train depth`, see its CARD.md).

A network that saw one camera height reads the floor's place in the image as distance, and misjudges views from
any other height (the network shipped first, trained at 0.88 m: held-out abs-rel 0.07 there, 0.24 at 1.25 m).
One trained with `--camera-heights LO-HI` takes the camera's height as a fourth input channel (`height_input`),
so one set of weights serves every robot; `predict(rgb, camera_height=...)`. Two networks are shipped
(`shipped_depth_path`): the one trained at the built-in robot's 0.88 m for that height, where it is the better
(held-out abs-rel 0.074 against 0.095, and 8.0 +- 3.0 SR on the README's 200 ImageNav episodes), and the
height-conditioned one (`depth-heights.safetensors`, 0.6-1.5 m) for every other camera height. A network trained
at one other height ships as `depth-<h>m.safetensors` (`shipped_name`) and then serves that height.
"""

from __future__ import annotations

import inspect
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from mgnav.embodiment import DEFAULT
from mgnav.errors import InvalidInputError
from mgnav.perception.images import IMAGENET_MEAN, IMAGENET_STD
from mgnav.perception.weights_file import load_weights, save_weights

SHIPPED_DIR = Path(__file__).resolve().parent.parent / "assets" / "depth"
WEIGHTS_NAME = "depth.safetensors"  # trained at the built-in robot's camera height only
HEIGHTS_WEIGHTS_NAME = "depth-heights.safetensors"  # trained on 0.6-1.5 m, the height an input
RUN_WEIGHTS_NAME = "model.safetensors"  # the weights of a training run folder (mgnav.lab.training)
FORMAT = "mgnav-depth-v1"


@dataclass(frozen=True)
class DepthConfig:
    image_size: int = 128  # input side; the output is half of it
    widths: tuple[int, ...] = (24, 40, 64, 96, 128)  # channels at 1/2, 1/4, 1/8, 1/16, 1/32
    min_depth: float = 0.1
    max_depth: float = 10.0
    height_input: bool = False  # the camera's height above the floor as a fourth input channel

    def __post_init__(self) -> None:
        if self.image_size % 32 != 0 or self.image_size < 32:
            raise InvalidInputError(f"DepthConfig.image_size={self.image_size}; expected a multiple of 32")
        if len(self.widths) != 5 or min(self.widths) < 1:
            raise InvalidInputError(f"DepthConfig.widths={self.widths}; expected 5 positive channel counts")

    @property
    def output_size(self) -> int:
        return self.image_size // 2

    @classmethod
    def from_dict(cls, data: dict) -> DepthConfig:
        data = dict(data)
        data["widths"] = tuple(data["widths"])
        return cls(**data)


def _conv(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


HEIGHT_REF, HEIGHT_SCALE = DEFAULT.sensor_height, 0.5  # the height channel: (h - ref) / scale, ~[-1, 1] over robots


class MonoDepth(nn.Module):
    """RGB (B, 3, S, S) in [0, 1] (and, with `height_input`, camera heights (B,) in metres) -> log-depth
    (B, 1, S/2, S/2)."""

    def __init__(self, config: DepthConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or DepthConfig()
        w = c.widths
        self.down = nn.ModuleList(
            nn.Sequential(_conv(cin, cout, 2), _conv(cout, cout)) for cin, cout in zip((3 + c.height_input, *w[:-1]), w)
        )
        self.up = nn.ModuleList(_conv(w[i + 1] + w[i], w[i]) for i in reversed(range(len(w) - 1)))
        self.head = nn.Conv2d(w[0], 1, 1)
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, images: Tensor, camera_height: Tensor | None = None) -> Tensor:
        x = (images - self.mean) / self.std
        if self.config.height_input:
            h = torch.full((len(x),), HEIGHT_REF) if camera_height is None else camera_height.to(x.dtype).reshape(-1)
            channel = ((h - HEIGHT_REF) / HEIGHT_SCALE).to(x.device).view(-1, 1, 1, 1).expand(-1, 1, *x.shape[-2:])
            x = torch.cat((x, channel), dim=1)
        skips = []
        for block in self.down:
            x = block(x)
            skips.append(x)
        x = skips.pop()
        for block in self.up:
            skip = skips.pop()
            x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            x = block(torch.cat((x, skip), dim=1))
        return self.head(x)

    @torch.no_grad()
    def predict(self, rgb: np.ndarray, camera_height: float | None = None) -> np.ndarray:
        """uint8 RGB (H, W, 3) or (B, H, W, 3) -> depth in metres (S/2, S/2) or (B, S/2, S/2), float32.
        `camera_height` (m, default the built-in robot's) is read by a model with `height_input`; a model
        trained at one height ignores it."""
        arr = np.asarray(rgb)
        single = arr.ndim == 3
        if single:
            arr = arr[None]
        if arr.ndim != 4 or arr.shape[-1] != 3 or arr.dtype != np.uint8 or arr.shape[0] == 0:
            raise InvalidInputError(f"rgb must be uint8 (H, W, 3) or (B, H, W, 3); got {arr.dtype} {np.shape(rgb)}")
        x = to_input(arr, self.config.image_size)
        if camera_height is not None and not (isinstance(camera_height, (int, float)) and 0.0 < camera_height <= 3.0):
            raise InvalidInputError(f"camera_height must be a height in (0, 3] m, got {camera_height!r}")
        h = torch.full((len(x),), float(camera_height if camera_height is not None else HEIGHT_REF))
        was_training = self.training
        self.eval()
        depth = self(x, h).exp().clamp(self.config.min_depth, self.config.max_depth)[:, 0].numpy()
        self.train(was_training)
        return depth[0] if single else depth


def predict_goal_depth(model, rgb: np.ndarray, camera_height: float) -> np.ndarray:
    """`model.predict(rgb)`, told the camera's height when its `predict` takes `camera_height` (any object with
    `predict(rgb)` may place goals; see docs/interfaces.md)."""
    if "camera_height" in inspect.signature(model.predict).parameters:
        return model.predict(rgb, camera_height=camera_height)
    return model.predict(rgb)


def to_input(rgb: np.ndarray, size: int) -> Tensor:
    """uint8 (B, H, W, 3) -> float (B, 3, size, size) in [0, 1]."""
    x = torch.from_numpy(np.ascontiguousarray(rgb)).permute(0, 3, 1, 2).float().div_(255.0)
    if x.shape[-2:] != (size, size):
        x = F.interpolate(x, size=(size, size), mode="area" if x.shape[-1] >= size else "bilinear")
    return x


def save_depth(model: MonoDepth, folder: str | os.PathLike, half: bool = True, extra: dict[str, str] | None = None,
               name: str = WEIGHTS_NAME) -> Path:
    """`folder/name` (fp16 when `half`), with the config in its metadata; written atomically."""
    return save_weights(model, Path(folder) / name, FORMAT, half, extra)


def shipped_name(heights: tuple[float, float]) -> tuple[str, str]:
    """(weights, card) file names of a network trained on camera heights (lo, hi): `depth.safetensors` at the
    built-in robot's height, `depth-1.25m.safetensors` at another single height (to the centimetre), and
    `depth-heights.safetensors` for a range."""
    lo, hi = heights
    if lo != hi:
        return HEIGHTS_WEIGHTS_NAME, "CARD-heights.md"
    if math.isclose(lo, DEFAULT.sensor_height):
        return WEIGHTS_NAME, "CARD.md"
    tag = f"{round(lo, 2):g}m"
    return f"depth-{tag}.safetensors", f"CARD-{tag}.md"


def shipped_depth_path(camera_height: float | None = None) -> Path:
    """The shipped network for a camera `camera_height` m above the floor (None: the built-in robot's): the one
    trained at that height when there is one, else the height-conditioned one."""
    if camera_height is None or math.isclose(camera_height, DEFAULT.sensor_height):
        return SHIPPED_DIR / WEIGHTS_NAME  # always shipped: a missing file is an error, not another network
    own = SHIPPED_DIR / shipped_name((camera_height, camera_height))[0]
    return own if own.is_file() else SHIPPED_DIR / HEIGHTS_WEIGHTS_NAME


def load_depth(path: str | os.PathLike | None = None, camera_height: float | None = None) -> MonoDepth:
    """The shipped model for `camera_height` (path None; `shipped_depth_path`), a file written by `save_depth`,
    or a folder holding one (a `mgnav train depth` run folder's `model.safetensors`, or the shipped layout's
    `depth.safetensors`). Returns it in eval mode."""
    p = shipped_depth_path(camera_height) if path is None else Path(path)
    hint = "; train one with `mgnav train depth`" if path is None else ""
    return load_weights(p, FORMAT, "depth", lambda config: MonoDepth(DepthConfig.from_dict(config)),
                        (RUN_WEIGHTS_NAME, WEIGHTS_NAME), hint)


__all__ = ["DepthConfig", "MonoDepth", "load_depth", "predict_goal_depth", "save_depth", "shipped_depth_path",
           "shipped_name", "to_input", "SHIPPED_DIR"]
