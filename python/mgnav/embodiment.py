"""`Embodiment`: one frozen description of the robot and its sensors.

Everything a module needs to know about the body and the cameras lives here: RGB and depth resolution and
horizontal field of view (square pixels, principal point at the centre, as habitat-sim's pinhole sensors), the
camera's height above the floor and forward offset from the body centre, the depth range and whether depth
arrives normalised to [0, 1], the body's radius and height, the discrete actions (forward step, turn angle),
whether a blocked move slides along walls, and the episode step limit.

Presets (`Embodiment.preset(name)`, `PRESETS`):

- ``mgnav``: the built-in robot of the project's simulator (`mgnav.sim.world.AgentConfig`, `World`,
  `NavEnv`, `sim/render.py`'s `CameraConfig`, `sim/metrics.py`'s `MAX_STEPS`): 128 x 128 RGB-D, 90 degrees,
  camera 0.88 m, metric depth clipped at 10 m, body 0.18 m x 0.88 m, 0.25 m steps, 30-degree turns, 500 steps.
- ``habitat-imagenav``: habitat-lab 0.3's ImageNav benchmark (``config/benchmark/nav/imagenav/imagenav_gibson.yaml``
  and ``imagenav_mp3d.yaml``: 256 x 256 RGB-D, ``max_episode_steps: 1000``; everything else from the defaults in
  ``config/default_structured_configs.py``: ``SimulatorSensorConfig`` position [0, 1.25, 0], hfov 90,
  ``HabitatSimDepthSensorConfig`` min_depth 0.0, max_depth 10.0, normalize_depth True, ``AgentConfig`` height 1.5,
  radius 0.1, ``SimulatorConfig`` forward_step_size 0.25, turn_angle 10, ``HabitatSimV0Config`` allow_sliding True).
- ``habitat-hm3d-iin``: habitat-lab 0.3's HM3D InstanceImageNav v2 benchmark
  (``config/benchmark/nav/instance_imagenav/instance_imagenav_hm3d_v2.yaml``): RGB 360 wide x 640 high at hfov 42,
  depth 360 x 640 at hfov 58, min_depth 0.5, max_depth 5.0 (normalised, the default), both sensors at
  [0, 1.31, 0], agent height 1.41, radius 0.17, turn_angle 30, allow_sliding False, 1000 steps.
- ``habitat-hm3d-iin-v1``: the v1 benchmark (``instance_imagenav_hm3d_v1.yaml``): RGB-D 640 x 480 at hfov 79,
  sensors at 0.88 m, depth 0.5-5.0 m normalised, agent 0.88 m x 0.18 m, turn_angle 30, allow_sliding False,
  1000 steps.

Not part of the body: the success distance (a task measure; habitat's InstanceImageNav uses 0.1 m to the view
points, the project's benchmark 1.0 m as the paper).

A user's own robot is a JSON file of these fields (`to_json` / `from_json`, `save` / `load`); fields left out
take the built-in robot's values. `Embodiment.resolve("habitat-hm3d-iin")` or `resolve("my_robot.json")`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mgnav.errors import ConfigError, InvalidInputError

# A metric depth frame whose every reading is at most this is taken for a normalised one (see check_depth).
_NORMALISED_MAX = 1.0


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels of one sensor."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]], dtype=np.float64)


@dataclass(frozen=True)
class Embodiment:
    """The robot and its sensors. Lengths in metres, angles in degrees. See the module docstring for presets."""

    name: str = "mgnav"
    rgb_width: int = 128
    rgb_height: int = 128
    rgb_hfov: float = 90.0
    depth_width: int = 128
    depth_height: int = 128
    depth_hfov: float = 90.0
    sensor_height: float = 0.88  # camera above the floor
    sensor_forward: float = 0.0  # camera ahead of the body centre (habitat's sensor position is [0, h, -forward])
    min_depth: float = 0.0
    max_depth: float = 10.0
    normalized_depth: bool = False  # True: depth arrives as (d - min) / (max - min), as habitat-lab's default
    radius: float = 0.18
    height: float = 0.88
    forward_step: float = 0.25
    turn_angle: float = 30.0
    sliding: bool = True  # a blocked move slides along the wall (habitat-sim's allow_sliding)
    max_steps: int = 500

    def __post_init__(self) -> None:
        def need(ok: bool, field: str, expected: str) -> None:
            if not ok:
                raise ConfigError(f"embodiment {self.name!r}: {field} = {getattr(self, field)!r}; expected {expected}")

        need(isinstance(self.name, str) and bool(self.name), "name", "a non-empty string")
        for f in ("rgb_width", "rgb_height", "depth_width", "depth_height", "max_steps"):
            v = getattr(self, f)
            need(isinstance(v, int) and not isinstance(v, bool) and v >= 1, f, "a positive integer")
        for f in ("rgb_hfov", "depth_hfov"):
            need(_num(getattr(self, f)) and 0 < getattr(self, f) < 180, f, "degrees in (0, 180)")
        for f in ("sensor_height", "radius", "height", "forward_step", "turn_angle"):
            need(_num(getattr(self, f)) and getattr(self, f) > 0, f, "a positive number")
        need(_num(self.sensor_forward) and abs(self.sensor_forward) < 5, "sensor_forward", "metres in (-5, 5)")
        need(_num(self.min_depth) and self.min_depth >= 0, "min_depth", "metres >= 0")
        need(_num(self.max_depth) and self.max_depth > self.min_depth, "max_depth", f"metres > min_depth ({self.min_depth})")
        need(self.turn_angle < 180, "turn_angle", "degrees in (0, 180)")
        for f in ("normalized_depth", "sliding"):
            need(isinstance(getattr(self, f), bool), f, "true or false")

    # ---- presets and files -----------------------------------------------------------------------------------

    @classmethod
    def preset(cls, name: str) -> Embodiment:
        try:
            return PRESETS[name]
        except KeyError:
            raise ConfigError(f"unknown embodiment {name!r}; expected one of {', '.join(PRESETS)} or a JSON file") from None

    @classmethod
    def resolve(cls, name_or_path: str | os.PathLike[str] | Embodiment) -> Embodiment:
        """A preset name, a JSON file of a user's robot, or an Embodiment (returned as is)."""
        if isinstance(name_or_path, Embodiment):
            return name_or_path
        text = os.fspath(name_or_path)
        if text in PRESETS:
            return PRESETS[text]
        if Path(text).is_file():
            return cls.load(text)
        raise ConfigError(f"unknown embodiment {text!r}: neither a preset ({', '.join(PRESETS)}) nor an existing JSON file")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Any) -> Embodiment:
        if not isinstance(data, dict):
            raise ConfigError(f"an embodiment is a JSON object of fields, got {type(data).__name__}")
        known = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ConfigError(f"unknown embodiment field(s) {', '.join(unknown)}; expected some of {', '.join(known)}")
        values = dict(data)
        for k, v in values.items():  # JSON has one number type: 90 for a float field is fine, 1.5 pixels is not
            if known[k].type == "float" and isinstance(v, int) and not isinstance(v, bool):
                values[k] = float(v)
        return cls(**values)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    @classmethod
    def from_json(cls, text: str) -> Embodiment:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"embodiment JSON does not parse: {exc}") from exc
        return cls.from_dict(data)

    def save(self, path: str | os.PathLike[str]) -> None:
        Path(path).write_text(self.to_json() + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Embodiment:
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise ConfigError(f"cannot read embodiment file {os.fspath(path)!r}: {exc}") from exc
        return cls.from_json(text)

    def replace(self, **changes: Any) -> Embodiment:
        return dataclasses.replace(self, **changes)

    # ---- geometry --------------------------------------------------------------------------------------------

    def intrinsics(self, sensor: str = "depth") -> Intrinsics:
        """Pinhole intrinsics of the "rgb" or "depth" sensor: square pixels (fy = fx), centred principal point."""
        if sensor == "rgb":
            w, h, hfov = self.rgb_width, self.rgb_height, self.rgb_hfov
        elif sensor == "depth":
            w, h, hfov = self.depth_width, self.depth_height, self.depth_hfov
        else:
            raise InvalidInputError(f"sensor {sensor!r}; expected 'rgb' or 'depth'")
        fx = w / 2 / math.tan(math.radians(hfov) / 2)
        return Intrinsics(fx, fx, w / 2, h / 2, w, h)

    @property
    def vfov(self) -> float:
        """Vertical field of view of the depth sensor, degrees."""
        half = math.atan(math.tan(math.radians(self.depth_hfov) / 2) * self.depth_height / self.depth_width)
        return math.degrees(2 * half)

    @property
    def turn_radians(self) -> float:
        return math.radians(self.turn_angle)

    def turns_for(self, degrees: float) -> int:
        """Turns in place that sweep at least `degrees` (12 for a full turn at 30 degrees, 36 at 10)."""
        return max(0, math.ceil(degrees / self.turn_angle - 1e-9))

    # ---- observations ----------------------------------------------------------------------------------------

    def depth_to_metres(self, depth: np.ndarray) -> np.ndarray:
        """float32 metres of a depth frame as this robot's sensor delivers it (normalised ones are rescaled)."""
        d = np.asarray(depth, dtype=np.float32)
        if self.normalized_depth:
            return (self.min_depth + d * (self.max_depth - self.min_depth)).astype(np.float32)
        return d

    def check_depth(self, depth: np.ndarray, what: str = "depth") -> None:
        """InvalidInputError when the frame's units contradict `normalized_depth`."""
        d = np.asarray(depth)
        if d.size == 0 or not np.issubdtype(d.dtype, np.floating):
            raise InvalidInputError(f"{what} must be a float array, got dtype {d.dtype} and shape {d.shape}")
        finite = d[np.isfinite(d)]
        if finite.size == 0:
            raise InvalidInputError(f"{what} holds no finite reading")
        lo, hi = float(finite.min()), float(finite.max())
        if self.normalized_depth and (lo < -1e-3 or hi > 1.0 + 1e-3):
            raise InvalidInputError(
                f"{what} spans [{lo:.3g}, {hi:.3g}] but embodiment {self.name!r} says depth arrives normalised to [0, 1]; "
                f"feed habitat's normalised depth or use an embodiment with normalized_depth=false")
        if not self.normalized_depth and self.max_depth > _NORMALISED_MAX and hi <= _NORMALISED_MAX and hi > lo:
            raise InvalidInputError(
                f"{what} looks normalised to [0, 1] (max {hi:.3g}) but embodiment {self.name!r} expects metres; "
                f"convert it with Embodiment.depth_to_metres or use an embodiment with normalized_depth=true "
                f"(habitat-lab's depth sensor: normalize_depth=True)")

    def check_observation(self, observation: dict[str, Any]) -> None:
        """Shapes and units of an observation (`rgb`, `depth`, and a goal image when present) against this robot."""
        if not isinstance(observation, dict):
            raise InvalidInputError(f"an observation is a dict of arrays, got {type(observation).__name__}")
        for key in ("rgb", "imagegoal", "instance_imagegoal"):
            if key not in observation:
                if key == "rgb":
                    raise InvalidInputError("observation has no 'rgb'")
                continue
            a = np.asarray(observation[key])
            want = (self.rgb_height, self.rgb_width, 3)
            bad = a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8 or (key == "rgb" and a.shape != want)
            if bad:
                raise InvalidInputError(f"observation[{key!r}] is {a.dtype} {a.shape}; embodiment {self.name!r} expects uint8 {want}")
        if "depth" not in observation:
            raise InvalidInputError("observation has no 'depth'")
        d = np.asarray(observation["depth"])
        shape = (self.depth_height, self.depth_width)
        if d.shape not in (shape, (*shape, 1)):
            raise InvalidInputError(f"observation['depth'] has shape {d.shape}; embodiment {self.name!r} expects {(*shape, 1)}")
        self.check_depth(d, "observation['depth']")


def _num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


PRESETS: dict[str, Embodiment] = {
    "mgnav": Embodiment(),
    "habitat-imagenav": Embodiment(
        name="habitat-imagenav", rgb_width=256, rgb_height=256, rgb_hfov=90.0, depth_width=256, depth_height=256,
        depth_hfov=90.0, sensor_height=1.25, min_depth=0.0, max_depth=10.0, normalized_depth=True, radius=0.1,
        height=1.5, forward_step=0.25, turn_angle=10.0, sliding=True, max_steps=1000,
    ),
    "habitat-hm3d-iin": Embodiment(
        name="habitat-hm3d-iin", rgb_width=360, rgb_height=640, rgb_hfov=42.0, depth_width=360, depth_height=640,
        depth_hfov=58.0, sensor_height=1.31, min_depth=0.5, max_depth=5.0, normalized_depth=True, radius=0.17,
        height=1.41, forward_step=0.25, turn_angle=30.0, sliding=False, max_steps=1000,
    ),
    "habitat-hm3d-iin-v1": Embodiment(
        name="habitat-hm3d-iin-v1", rgb_width=640, rgb_height=480, rgb_hfov=79.0, depth_width=640, depth_height=480,
        depth_hfov=79.0, sensor_height=0.88, min_depth=0.5, max_depth=5.0, normalized_depth=True, radius=0.18,
        height=0.88, forward_step=0.25, turn_angle=30.0, sliding=False, max_steps=1000,
    ),
}

# The built-in robot: every module's default, so no module keeps its own copy of these numbers.
DEFAULT = PRESETS["mgnav"]

__all__ = ["DEFAULT", "Embodiment", "Intrinsics", "PRESETS"]
