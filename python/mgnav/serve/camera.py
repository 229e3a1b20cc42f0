"""What the server expects of a robot's camera frames. The one place that knows it: today it reads the built-in
robot's camera (the size the shipped models were trained at, the simulator's field of view and depth range); an
embodiment description can take its place later without touching the rest of the server."""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class ExpectedFrame:
    width: int
    height: int
    hfov_deg: float
    max_depth: float  # metres; farther readings are clipped here, as the simulator's depth sensor does
    depth_unit: str  # "metric": depth in metres (16-bit PNG in mm, float32 .npy in m); "normalised": [0, 1]
    # scaled by max_depth, as some simulators write it

    def to_json(self) -> dict:
        return asdict(self)


def expected_frame(policy=None) -> ExpectedFrame:
    """The built-in robot's frame: the policy's input size (H, W) when a policy is given, else the simulator's
    default camera."""
    from mgnav.policy.critic import HFOV_DEG
    from mgnav.sim.render import CameraConfig

    cam = CameraConfig()
    height, width = (cam.height, cam.width)
    size = getattr(getattr(policy, "config", None), "obs_size", None)
    if size is not None:
        height, width = int(size[0]), int(size[1])
    return ExpectedFrame(width=width, height=height, hfov_deg=float(HFOV_DEG), max_depth=float(cam.max_depth),
                         depth_unit="metric")
