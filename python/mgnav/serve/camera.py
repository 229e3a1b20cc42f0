"""What the server expects of a robot's camera frames, read from one `mgnav.embodiment.Embodiment`
(`mgnav serve --embodiment NAME|FILE`, default the built-in robot, `mgnav`): the RGB image size and field of
view, the depth image size and field of view, and the depth range and units. The one place of the server that
knows them.

Any valid embodiment is served: the agent is given it (`agent_embodiment`) and resizes or crops each frame to
its models' input as `mgnav.agent.frames` describes, so frames are sent at the camera's own size. The server
turns depth into metres itself (a normalised robot's [0, 1] with its range), so the agent reads metric depth."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from mgnav.embodiment import Embodiment

DEFAULT_EMBODIMENT = "mgnav"


@dataclass(frozen=True)
class ExpectedFrame:
    width: int  # RGB (and instance buffers)
    height: int
    hfov_deg: float
    max_depth: float  # metres; farther readings are clipped here, as the simulator's depth sensor does
    depth_unit: str  # "metric": depth in metres (16-bit PNG in mm, float32 .npy in m); "normalised": [0, 1]
    # for [min_depth, max_depth], as habitat-lab's depth sensor writes it by default
    min_depth: float = 0.0  # metres that a normalised 0 stands for
    embodiment: str = DEFAULT_EMBODIMENT
    depth_width: int | None = None  # the depth camera's size and field of view (None: the RGB camera's)
    depth_height: int | None = None
    depth_hfov_deg: float | None = None

    def __post_init__(self) -> None:
        for own, rgb in (("depth_width", "width"), ("depth_height", "height"), ("depth_hfov_deg", "hfov_deg")):
            if getattr(self, own) is None:
                object.__setattr__(self, own, getattr(self, rgb))

    def to_json(self) -> dict:
        return asdict(self)


def expected_frame(policy=None, embodiment: str | Embodiment = DEFAULT_EMBODIMENT) -> ExpectedFrame:
    """The frames of `embodiment` (a preset name, a JSON file or an `Embodiment`), at the camera's own sizes.
    `policy` is accepted for callers that pass it: any camera is served, the agent fits frames to its input."""
    e = Embodiment.resolve(embodiment)
    return ExpectedFrame(width=e.rgb_width, height=e.rgb_height, hfov_deg=float(e.rgb_hfov),
                         max_depth=float(e.max_depth), min_depth=float(e.min_depth),
                         depth_unit="normalised" if e.normalized_depth else "metric", embodiment=e.name,
                         depth_width=e.depth_width, depth_height=e.depth_height, depth_hfov_deg=float(e.depth_hfov))


def agent_embodiment(embodiment: str | Embodiment = DEFAULT_EMBODIMENT) -> Embodiment:
    """The embodiment a session's agent runs as: the robot's, with metric depth (the server converts it)."""
    return Embodiment.resolve(embodiment).replace(normalized_depth=False)
