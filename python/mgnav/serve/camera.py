"""What the server expects of a robot's camera frames, read from one `mgnav.embodiment.Embodiment`
(`mgnav serve --embodiment NAME|FILE`, default the built-in robot, `mgnav`): the image size, the field of view
and the depth range and units. The one place of the server that knows them.

The agent's models are trained for the built-in camera and do not resize what they are given: the policy takes
exactly its `obs_size` (RGB and depth), and the scan matching and the last leg assume a 90-degree field of view.
An embodiment whose sensors differ in these is refused with a one-line `ConfigError`; what may differ is the
depth: its range (`min_depth`, `max_depth`) and whether it arrives normalised to [0, 1]."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from mgnav.embodiment import Embodiment
from mgnav.errors import ConfigError

DEFAULT_EMBODIMENT = "mgnav"


@dataclass(frozen=True)
class ExpectedFrame:
    width: int
    height: int
    hfov_deg: float
    max_depth: float  # metres; farther readings are clipped here, as the simulator's depth sensor does
    depth_unit: str  # "metric": depth in metres (16-bit PNG in mm, float32 .npy in m); "normalised": [0, 1]
    # for [min_depth, max_depth], as habitat-lab's depth sensor writes it by default
    min_depth: float = 0.0  # metres that a normalised 0 stands for
    embodiment: str = DEFAULT_EMBODIMENT

    def to_json(self) -> dict:
        return asdict(self)


def expected_frame(policy=None, embodiment: str | Embodiment = DEFAULT_EMBODIMENT) -> ExpectedFrame:
    """The frame of `embodiment` (a preset name, a JSON file or an `Embodiment`). With a `policy`, its input
    size (`config.obs_size`, H x W) is the size the agent accepts: an embodiment whose RGB or depth size
    differs, or whose field of view is not the built-in camera's, raises `ConfigError`."""
    from mgnav.policy.critic import HFOV_DEG

    e = Embodiment.resolve(embodiment)
    size = getattr(getattr(policy, "config", None), "obs_size", None)
    accepted = (int(size[0]), int(size[1])) if size is not None else (e.rgb_height, e.rgb_width)
    for sensor, got in (("RGB", (e.rgb_height, e.rgb_width)), ("depth", (e.depth_height, e.depth_width))):
        if got != accepted:
            raise ConfigError(f"--embodiment {e.name}: {sensor} is {got[1]}x{got[0]} (width x height) but the agent's "
                              f"policy takes {accepted[1]}x{accepted[0]} and does not resize; resize on the robot "
                              "and describe the resized camera")
    for sensor, hfov in (("RGB", e.rgb_hfov), ("depth", e.depth_hfov)):
        if abs(hfov - HFOV_DEG) > 1e-6:
            raise ConfigError(f"--embodiment {e.name}: {sensor} field of view {hfov:g} degrees; the agent assumes the "
                              f"built-in camera's {HFOV_DEG:g} degrees (its scan matching and last leg)")
    return ExpectedFrame(width=accepted[1], height=accepted[0], hfov_deg=float(e.rgb_hfov),
                         max_depth=float(e.max_depth), min_depth=float(e.min_depth),
                         depth_unit="normalised" if e.normalized_depth else "metric", embodiment=e.name)
