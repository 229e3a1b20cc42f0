"""habitat_sim.utils.common.quat_from_coeffs: [x, y, z, w] -> a quaternion with w, x, y, z (numpy-quaternion's)."""

from __future__ import annotations

from typing import Any

import numpy as np


class Quaternion:
    __slots__ = ("w", "x", "y", "z")

    def __init__(self, w: float, x: float, y: float, z: float) -> None:
        self.w, self.x, self.y, self.z = float(w), float(x), float(y), float(z)

    def __repr__(self) -> str:
        return f"quaternion({self.w}, {self.x}, {self.y}, {self.z})"


def quat_from_coeffs(coeffs: Any) -> Quaternion:
    x, y, z, w = (float(v) for v in np.asarray(coeffs, dtype=np.float64).reshape(4))
    return Quaternion(w, x, y, z)
