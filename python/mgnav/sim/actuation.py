"""Noisy actuation: the discrete actions of a LoCoBot as PyRobot measured them, for the hard world.

The structure and numbers follow habitat-sim's PyRobot noisy controls
(habitat-sim `habitat_sim/agent/controls/pyrobot_noisy_controls.py`, parameters contributed by PyRobot,
https://pyrobot.org): each robot has one noise model per controller (ILQR, Proportional, Movebase), each with a
model for linear motion (move_forward) and one for rotational motion (turns). A model is a translation noise
(along the motion, perpendicular to it to the right) and a rotation noise, each a Gaussian truncated at 3
standard deviations. The tables give (means, variances): habitat-sim takes the standard deviation as the square
root of the second number, and so do we. A forward move's along-motion noise is also truncated so the robot
always moves at least 5 % of the step; a turn's rotation noise so it always turns at least 5 % of the angle. The
noise is signed with the command (a right turn overshoots to the right as a left turn overshoots to the left),
scaled by the noise multiplier, and collisions apply to the noisy motion (the world slides it along walls).

Habitat-lab's default noise model is LoCoBot, Proportional, multiplier 0.5; habitat-sim's spec default is
LoCoBot, ILQR, multiplier 1.0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mgnav.errors import InvalidInputError

# robot -> controller -> motion -> (translation means (along, right), translation variances,
#                                    rotation mean, rotation variance); metres and radians
_Motion = tuple[tuple[float, float], tuple[float, float], float, float]
NOISE_MODELS: dict[str, dict[str, dict[str, _Motion]]] = {
    "LoCoBot": {
        "ILQR": {"linear": ((0.014, 0.009), (0.006, 0.005), 0.008, 0.004),
                 "rotational": ((0.003, 0.003), (0.002, 0.003), 0.023, 0.012)},
        "Proportional": {"linear": ((0.017, 0.042), (0.007, 0.023), 0.031, 0.026),
                         "rotational": ((0.001, 0.005), (0.001, 0.004), 0.043, 0.017)},
        "Movebase": {"linear": ((0.074, 0.036), (0.019, 0.033), 0.189, 0.038),
                     "rotational": ((0.002, 0.003), (0.0, 0.002), 0.219, 0.019)},
    },
    "LoCoBot-Lite": {
        "ILQR": {"linear": ((0.142, 0.023), (0.008, 0.008), 0.031, 0.028),
                 "rotational": ((0.002, 0.002), (0.001, 0.002), 0.122, 0.03)},
        "Proportional": {"linear": ((0.135, 0.043), (0.007, 0.009), 0.049, 0.009),
                         "rotational": ((0.002, 0.002), (0.002, 0.001), 0.054, 0.061)},
        "Movebase": {"linear": ((0.192, 0.117), (0.055, 0.144), 0.128, 0.143),
                     "rotational": ((0.002, 0.001), (0.001, 0.001), 0.173, 0.025)},
    },
}
TRUNCATION_SIGMAS = 3.0
MIN_FRACTION = 0.05  # a forward move always covers, and a turn always turns, at least this share of the command


def truncated_normal(rng: np.random.Generator, mean: float, std: float, low: float = -math.inf) -> float:
    """One draw of N(mean, std) truncated to mean +- 3 std and to >= `low` (rejection: the window holds >= half
    the mass for every model above, so a few draws suffice)."""
    if std <= 0:
        return max(mean, low)
    lo, hi = max(mean - TRUNCATION_SIGMAS * std, low), mean + TRUNCATION_SIGMAS * std
    if lo >= hi:
        return lo
    for _ in range(1000):
        v = rng.normal(mean, std)
        if lo <= v <= hi:
            return float(v)
    return float(np.clip(mean, lo, hi))


@dataclass(frozen=True)
class ActuationNoise:
    """Which PyRobot noise model moves the robot; `multiplier` 0 is exact motion."""

    robot: str = "LoCoBot"
    controller: str = "Proportional"
    multiplier: float = 0.0

    def __post_init__(self) -> None:
        if self.robot not in NOISE_MODELS:
            raise InvalidInputError(f"actuation.robot {self.robot!r}: expected one of {', '.join(NOISE_MODELS)}")
        if self.controller not in NOISE_MODELS[self.robot]:
            raise InvalidInputError(f"actuation.controller {self.controller!r}: expected one of "
                                    f"{', '.join(NOISE_MODELS[self.robot])}")
        if not (isinstance(self.multiplier, (int, float)) and math.isfinite(self.multiplier) and 0 <= self.multiplier <= 10):
            raise InvalidInputError(f"actuation.multiplier {self.multiplier!r}: expected a number in [0, 10]")

    @property
    def enabled(self) -> bool:
        return self.multiplier > 0

    def model(self, motion: str) -> _Motion:
        return NOISE_MODELS[self.robot][self.controller][motion]

    def sample(self, rng: np.random.Generator, forward: float, turn: float) -> tuple[float, float, float]:
        """The executed (along, right, turn) of a command to move `forward` metres (turn 0) or turn `turn`
        radians (forward 0; positive = left) in the robot's frame."""
        k = float(self.multiplier)
        linear = forward != 0
        (m_a, m_r), (v_a, v_r), m_t, v_t = self.model("linear" if linear else "rotational")
        s_a, s_r, s_t = math.sqrt(v_a), math.sqrt(v_r), math.sqrt(v_t)
        # truncation is on the scaled noise: the executed motion keeps >= MIN_FRACTION of the command
        low_a = -(1 - MIN_FRACTION) * abs(forward) if linear else -math.inf
        low_t = -(1 - MIN_FRACTION) * abs(turn) if not linear else -math.inf
        along = k * truncated_normal(rng, m_a, s_a, low_a / k if k else -math.inf)
        right = k * truncated_normal(rng, m_r, s_r)
        dturn = k * truncated_normal(rng, m_t, s_t, low_t / k if k else -math.inf)
        # signed with the command, so forward and backward both overshoot, and right turns overshoot right
        sign_f = 1.0 if forward >= 0 else -1.0
        sign_t = 1.0 if turn >= 0 else -1.0
        return forward + sign_f * along, sign_f * right, turn + sign_t * dturn


def expected_moments(mean: float, std: float, low: float = -math.inf) -> tuple[float, float]:
    """Mean and standard deviation of N(mean, std) truncated as `truncated_normal` truncates it (for tests)."""
    if std <= 0:
        return max(mean, low), 0.0
    lo, hi = max(mean - TRUNCATION_SIGMAS * std, low), mean + TRUNCATION_SIGMAS * std
    a, b = (lo - mean) / std, (hi - mean) / std
    pdf = lambda x: math.exp(-0.5 * x * x) / math.sqrt(2 * math.pi)  # noqa: E731
    cdf = lambda x: 0.5 * (1 + math.erf(x / math.sqrt(2)))  # noqa: E731
    z = cdf(b) - cdf(a)
    mu = mean + std * (pdf(a) - pdf(b)) / z
    var = std * std * (1 + (a * pdf(a) - b * pdf(b)) / z - ((pdf(a) - pdf(b)) / z) ** 2)
    return mu, math.sqrt(var)
