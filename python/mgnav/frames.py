"""Planar pose algebra in the world frame of docs/interfaces.md (Habitat's: y up, heading about +y,
heading 0 looks along -z). A planar pose is (x, z, yaw); the robot frame is (forward, left)."""

from __future__ import annotations

import math

import numpy as np


def forward_vector(yaw: float) -> np.ndarray:
    """Unit (x, z) direction the agent looks along."""
    return np.array([-math.sin(yaw), -math.cos(yaw)])


def left_vector(yaw: float) -> np.ndarray:
    return np.array([-math.cos(yaw), math.sin(yaw)])


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def world_to_robot(pose: tuple[float, float, float], point_xz: np.ndarray) -> np.ndarray:
    """(forward, left) of a world (x, z) point seen from `pose`."""
    d = np.asarray(point_xz, dtype=np.float64) - np.array(pose[:2])
    return np.array([d @ forward_vector(pose[2]), d @ left_vector(pose[2])])


def robot_to_world(pose: tuple[float, float, float], fl: np.ndarray) -> np.ndarray:
    return np.array(pose[:2]) + fl[0] * forward_vector(pose[2]) + fl[1] * left_vector(pose[2])


def compose(base: tuple[float, float, float], rel: tuple[float, float, float]) -> tuple[float, float, float]:
    """`rel` = (forward, left, dyaw) expressed in `base`'s robot frame -> world pose."""
    x, z = robot_to_world(base, np.array(rel[:2]))
    return (float(x), float(z), wrap_angle(base[2] + rel[2]))


def relative(base: tuple[float, float, float], pose: tuple[float, float, float]) -> tuple[float, float, float]:
    """Inverse of `compose`: `pose` seen from `base` as (forward, left, dyaw)."""
    f, l = world_to_robot(base, np.array(pose[:2]))
    return (float(f), float(l), wrap_angle(pose[2] - base[2]))


def yaw_from_quaternion(q: np.ndarray) -> float:
    """Heading of an x y z w quaternion (its rotation about +y)."""
    x, y, z, w = (float(v) for v in q)
    # Forward (-z) rotated by q, projected on the floor.
    fx = -(2.0 * (x * z + w * y))
    fz = -(1.0 - 2.0 * (x * x + y * y))
    return math.atan2(-fx, -fz)


def quaternion_from_yaw(yaw: float) -> np.ndarray:
    return np.array([0.0, math.sin(yaw / 2.0), 0.0, math.cos(yaw / 2.0)])


def blend(a: tuple[float, float, float], b: tuple[float, float, float], w: float) -> tuple[float, float, float]:
    """(1 - w) * a + w * b, the heading interpolated along the shorter arc."""
    return (
        (1.0 - w) * a[0] + w * b[0],
        (1.0 - w) * a[1] + w * b[1],
        wrap_angle(a[2] + w * wrap_angle(b[2] - a[2])),
    )


def invert(rel: tuple[float, float, float]) -> tuple[float, float, float]:
    """Inverse of a robot-frame relative pose: if B is `rel` = (forward, left, dyaw) seen from A, A seen from B."""
    f, l, dyaw = rel
    c, s = math.cos(-dyaw), math.sin(-dyaw)
    return (-(c * f - s * l), -(s * f + c * l), wrap_angle(-dyaw))


def focal_length(width: int, hfov_deg: float) -> float:
    """Pinhole focal length in pixels of an image `width` pixels wide with a horizontal field of view."""
    return (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)


def robot_to_odometry(points_fl: np.ndarray, odom: tuple[float, float, float]) -> np.ndarray:
    """(N, 2) robot-frame (forward, left) points seen from odometry pose `odom` -> the odometry frame."""
    f, l, yaw = odom
    c, s = math.cos(yaw), math.sin(yaw)
    p = np.asarray(points_fl, dtype=np.float64)[:, :2]
    return np.stack([f + p[:, 0] * c - p[:, 1] * s, l + p[:, 0] * s + p[:, 1] * c], axis=1)


def odometry_to_robot(points: np.ndarray, odom: tuple[float, float, float]) -> np.ndarray:
    """The inverse of `robot_to_odometry`: odometry-frame points -> the robot frame at `odom`."""
    f, l, yaw = odom
    c, s = math.cos(yaw), math.sin(yaw)
    d = np.asarray(points, dtype=np.float64) - np.array([f, l])
    return np.stack([d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c], axis=1)
