"""Lighting and material changes between the tour and an episode, for the hard world.

The tour is recorded under the scene's own light and materials; every episode draws, from its seed, a lighting
change (exposure gain, gamma, a colour cast) and a set of repainted surfaces (a share of the objects and,
sometimes, all the structure: walls, floor and ceiling get one new tint). They are applied to the rendered RGB
frame, using the renderer's instance buffer to find each object's pixels, so they work with any renderer and
never touch the scene the tour and the memory were built from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mgnav.errors import InvalidInputError


def _range(name: str, value: object, lo: float, hi: float) -> tuple[float, float]:
    ok = (isinstance(value, (tuple, list)) and len(value) == 2
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
          and lo <= value[0] <= value[1] <= hi)
    if not ok:
        raise InvalidInputError(f"lighting.{name} {value!r}: expected [low, high] with {lo:g} <= low <= high <= {hi:g}")
    return float(value[0]), float(value[1])


def _prob(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1:
        raise InvalidInputError(f"lighting.{name} {value!r}: expected a probability in [0, 1]")


@dataclass(frozen=True)
class LightingChange:
    """Ranges each episode draws from (uniformly; gain in log space). The default changes nothing."""

    gain: tuple[float, float] = (1.0, 1.0)  # exposure: all channels multiplied
    gamma: tuple[float, float] = (1.0, 1.0)  # out = in ** gamma on [0, 1]
    cast: float = 0.0  # std of each channel's multiplier around 1 (a warm or cold light)
    object_tint_rate: float = 0.0  # share of the objects repainted for the episode
    object_tint: float = 0.0  # std of a repainted object's channel multipliers around 1
    structure_tint_rate: float = 0.0  # probability that walls, floor and ceiling are repainted (one tint)
    structure_tint: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "gain", _range("gain", self.gain, 0.05, 20))
        object.__setattr__(self, "gamma", _range("gamma", self.gamma, 0.1, 10))
        for f in ("cast", "object_tint", "structure_tint"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= 1:
                raise InvalidInputError(f"lighting.{f} {v!r}: expected a std in [0, 1]")
        _prob("object_tint_rate", self.object_tint_rate)
        _prob("structure_tint_rate", self.structure_tint_rate)

    @property
    def enabled(self) -> bool:
        return (self.gain != (1.0, 1.0) or self.gamma != (1.0, 1.0) or self.cast > 0
                or (self.object_tint_rate > 0 and self.object_tint > 0)
                or (self.structure_tint_rate > 0 and self.structure_tint > 0))

    def draw(self, rng: np.random.Generator, num_instances: int) -> EpisodeLighting:
        """This episode's change; `num_instances` objects can be repainted (instance ids 0..n-1)."""
        gain = math.exp(rng.uniform(math.log(self.gain[0]), math.log(self.gain[1])))
        gamma = float(rng.uniform(*self.gamma))
        cast = np.clip(1.0 + rng.normal(0.0, self.cast, 3), 0.5, 1.5)
        # drawn for every object, so the table does not depend on which objects get repainted
        repaint = rng.random(num_instances) < self.object_tint_rate
        tints = np.clip(1.0 + rng.normal(0.0, self.object_tint, (num_instances, 3)), 0.3, 1.7)
        tints[~repaint] = 1.0
        structure = np.clip(1.0 + rng.normal(0.0, self.structure_tint, 3), 0.3, 1.7)
        if rng.random() >= self.structure_tint_rate:
            structure = np.ones(3)
        table = np.concatenate([tints, structure[None]], 0).astype(np.float32)  # row -1: structure
        return EpisodeLighting(float(gain), gamma, cast.astype(np.float32), table)


@dataclass(frozen=True)
class EpisodeLighting:
    gain: float
    gamma: float
    cast: np.ndarray  # (3,)
    tints: np.ndarray  # (num_instances + 1, 3); the last row is the structure's

    def apply(self, rgb: np.ndarray, instance: np.ndarray | None) -> np.ndarray:
        """The frame under this episode's light and materials (uint8 (H, W, 3))."""
        x = np.asarray(rgb, dtype=np.float32) / 255.0
        if instance is not None:
            ids = np.asarray(instance).reshape(x.shape[:2])
            ids = np.where((ids >= 0) & (ids < len(self.tints) - 1), ids, -1)
            x = x * self.tints[ids]
        x = np.clip(x * self.gain * self.cast, 0.0, 1.0) ** self.gamma
        return np.clip(np.rint(x * 255.0), 0, 255).astype(np.uint8)
