"""The learned goal-view check: was the goal image taken from near here, and where is its camera?

An ImageNav episode succeeds when the agent stops within 1 m of where the goal image was taken. The policy's
stop head judges that from one token of a network trained mostly to drive, and on evaluation scenes it stops
by itself within 1 m in about a third of final approaches (`assets/policy/CARD.md`). This network has that one
job. Both images pass through one convolutional trunk to an 8 x 8 feature grid; the two grids, stacked with
their product, are compared by two more convolutions, so places are matched by where things are in the view,
not only by what is in it. It outputs the logit of "taken within `near_m` of here, facing about the same way"
and the goal camera's pose in the current robot frame (forward, left, and its heading relative to ours as sine
and cosine). It is trained on rendered pairs of training scenes (`mgnav train goal-check`, its card in
`assets/goal-check/CARD.md`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

from mgnav.errors import InvalidInputError
from mgnav.perception.depth import to_input
from mgnav.perception.images import IMAGENET_MEAN, IMAGENET_STD
from mgnav.perception.weights_file import load_weights, save_weights

SHIPPED_DIR = Path(__file__).resolve().parent.parent / "assets" / "goal-check"
WEIGHTS_NAME = "goal_check.safetensors"
RUN_WEIGHTS_NAME = "model.safetensors"  # the weights of a training run folder (mgnav.lab.training)
FORMAT = "mgnav-goal-check-v1"


@dataclass(frozen=True)
class GoalCheckConfig:
    image_size: int = 64  # input side of both images (resized by area)
    widths: tuple[int, int, int, int] = (32, 64, 96, 128)  # trunk channels at 1/2, 1/4, 1/8 (twice)
    hidden: int = 256
    near_m: float = 1.0  # what "near" means: ImageNav's success distance
    threshold: float = 0.5  # probability at which a view counts as the goal's (calibrated by the trainer)

    def __post_init__(self) -> None:
        if self.image_size % 8 != 0 or self.image_size < 16:
            raise InvalidInputError(f"GoalCheckConfig.image_size={self.image_size}; expected a multiple of 8, >= 16")
        if len(self.widths) != 4 or min(self.widths) < 1:
            raise InvalidInputError(f"GoalCheckConfig.widths={self.widths}; expected 4 positive channel counts")
        if not 0.0 < self.threshold < 1.0:
            raise InvalidInputError(f"GoalCheckConfig.threshold={self.threshold}; expected a probability in (0, 1)")

    @classmethod
    def from_dict(cls, data: dict) -> GoalCheckConfig:
        data = dict(data)
        data["widths"] = tuple(data["widths"])
        return cls(**data)


@dataclass(frozen=True)
class GoalCheckResult:
    probability: float  # that the goal image was taken within `near_m` of here, facing about the same way
    goal_forward_left: tuple[float, float]  # metres: the goal camera in the current robot frame
    goal_turn: float  # radians: the goal camera's heading relative to ours (counter-clockwise)


def _conv(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class GoalCheck(nn.Module):
    """(current, goal) RGB (B, 3, S, S) in [0, 1] -> (B, 5): logit, forward, left, sin and cos of the turn."""

    def __init__(self, config: GoalCheckConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or GoalCheckConfig()
        w = c.widths
        self.trunk = nn.Sequential(_conv(3, w[0], 2), _conv(w[0], w[1], 2), _conv(w[1], w[2], 2), _conv(w[2], w[3]))
        self.compare = nn.Sequential(_conv(3 * w[3], w[3]), _conv(w[3], w[3], 2))
        cells = (c.image_size // 16) ** 2
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(w[3] * cells, c.hidden), nn.ReLU(inplace=True),
                                  nn.Linear(c.hidden, 5))
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, current: Tensor, goal: Tensor) -> Tensor:
        both = self.trunk((torch.cat((current, goal)) - self.mean) / self.std)
        a, b = both[: len(current)], both[len(current):]
        return self.head(self.compare(torch.cat((a, b, a * b), dim=1)))

    @torch.no_grad()
    def check(self, rgb: np.ndarray, goal_rgb: np.ndarray) -> GoalCheckResult:
        """One uint8 (H, W, 3) view against the goal image (any size; both are resized to the input)."""
        out = self.check_batch(np.asarray(rgb)[None], np.asarray(goal_rgb)[None])
        return out[0]

    @torch.no_grad()
    def check_batch(self, rgb: np.ndarray, goal_rgb: np.ndarray) -> list[GoalCheckResult]:
        """uint8 (B, H, W, 3) views against as many goal images (or one goal image (H, W, 3) for all)."""
        rgb = np.asarray(rgb)
        goal = np.asarray(goal_rgb)
        if goal.ndim == 3:
            goal = np.broadcast_to(goal, (len(rgb), *goal.shape))
        for name, arr in (("rgb", rgb), ("goal_rgb", goal)):
            if arr.ndim != 4 or arr.shape[-1] != 3 or arr.dtype != np.uint8 or len(arr) == 0:
                raise InvalidInputError(f"{name} must be uint8 (B, H, W, 3) with B >= 1; got {arr.dtype} {arr.shape}")
        if len(goal) != len(rgb):
            raise InvalidInputError(f"{len(rgb)} views against {len(goal)} goal images; expected one each or one goal")
        size = self.config.image_size
        was_training = self.training
        self.eval()
        out = self(to_input(rgb, size), to_input(goal, size)).numpy()
        self.train(was_training)
        prob = 1.0 / (1.0 + np.exp(-out[:, 0]))
        return [GoalCheckResult(float(p), (float(o[1]), float(o[2])), math.atan2(float(o[3]), float(o[4])))
                for p, o in zip(prob, out)]


class GoalCheckStop:
    """The stop decision of one final approach: the goal is called near after `patience` consecutive views the
    check puts at or above `threshold` (default: the network's calibrated one); one view is not enough, as for
    the policy's own stop head."""

    def __init__(self, model: GoalCheck, goal_rgb: np.ndarray, patience: int = 2, threshold: float | None = None) -> None:
        if int(patience) < 1:
            raise InvalidInputError(f"patience must be a positive number of views, got {patience!r}")
        self.model, self.goal_rgb, self.patience = model, np.asarray(goal_rgb), int(patience)
        self.threshold = model.config.threshold if threshold is None else float(threshold)
        self.run = 0  # consecutive views called near so far
        self.last: GoalCheckResult | None = None

    def update(self, rgb: np.ndarray) -> bool:
        self.last = self.model.check(rgb, self.goal_rgb)
        self.run = self.run + 1 if self.last.probability >= self.threshold else 0
        return self.run >= self.patience


def save_goal_check(model: GoalCheck, folder: str | os.PathLike, name: str = WEIGHTS_NAME,
                    extra: dict[str, str] | None = None) -> Path:
    """`folder/name`, fp16, the config in its metadata; written atomically."""
    return save_weights(model, Path(folder) / name, FORMAT, extra=extra)


def load_goal_check(path: str | os.PathLike | None = None) -> GoalCheck:
    """The shipped network (path None), a file written by `save_goal_check`, or a folder holding one (a
    `mgnav train goal-check` run folder). Returns it in eval mode."""
    p = SHIPPED_DIR / WEIGHTS_NAME if path is None else Path(path)
    hint = "; train one with `mgnav train goal-check`" if path is None else ""
    return load_weights(p, FORMAT, "goal-check", lambda config: GoalCheck(GoalCheckConfig.from_dict(config)),
                        (RUN_WEIGHTS_NAME, WEIGHTS_NAME), hint)


__all__ = ["GoalCheck", "GoalCheckConfig", "GoalCheckResult", "GoalCheckStop", "load_goal_check", "save_goal_check", "SHIPPED_DIR"]
