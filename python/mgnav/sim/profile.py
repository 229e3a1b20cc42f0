"""World profiles: how hard the world is, one frozen description (`mgnav eval --world default|hard|FILE`).

A `WorldProfile` names everything that makes episodes harder than the clean simulator, each part off in the
`default` profile (which changes nothing: same frames, same motion, same readings, bit for bit):

- `actuation` (`mgnav.sim.actuation.ActuationNoise`): PyRobot's LoCoBot noise on every move and turn (habitat-sim's
  pyrobot noisy controls); collisions apply to the noisy motion.
- `odometry`: what the GPS and compass read. "true": the true pose, as Habitat's GPS+compass sensors; "commanded":
  the commanded motion integrated from the start (wheel odometry that assumes each command was executed; a
  blocked move reports only the distance the body covered), so the agent is not told the actuation noise.
- `depth`, `rgb` (`mgnav.sim.sensor_noise`): Redwood-style depth noise, lost returns and holes; RGB read noise.
- `lighting` (`mgnav.sim.photometric.LightingChange`): per-episode light and repainted surfaces, never in the tour.
- `segmenter`: the ground-truth segmenter's profile for the tour's memory and the agent (a spec of
  `mgnav.perception.make_segmenter`: "gt" is the default realism profile, "gt-hard" also invents, merges and
  splits instances and confuses similar categories).

Episode effects are drawn from the episode's seed (`mgnav.sim.world_effects`), so runs repeat and the default and
hard runs of one episode are paired. A JSON file holds a user's profile: `{"base": "hard", "depth": {"dropout":
0.05}}` starts from a preset (default "default") and replaces the fields it names.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mgnav.errors import InvalidInputError
from mgnav.sim.actuation import ActuationNoise
from mgnav.sim.photometric import LightingChange
from mgnav.sim.sensor_noise import DepthNoise, RgbNoise

ODOMETRY = ("true", "commanded")
SEGMENTERS = ("gt", "gt-hard", "gt-perfect")
_SECTIONS = {"actuation": ActuationNoise, "depth": DepthNoise, "rgb": RgbNoise, "lighting": LightingChange}


@dataclass(frozen=True)
class WorldProfile:
    name: str = "default"
    actuation: ActuationNoise = field(default_factory=ActuationNoise)
    odometry: str = "true"
    depth: DepthNoise = field(default_factory=DepthNoise)
    rgb: RgbNoise = field(default_factory=RgbNoise)
    lighting: LightingChange = field(default_factory=LightingChange)
    segmenter: str = "gt"

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise InvalidInputError(f"world profile name {self.name!r}: expected a non-empty string")
        if self.odometry not in ODOMETRY:
            raise InvalidInputError(f"odometry {self.odometry!r}: expected one of {', '.join(ODOMETRY)}")
        if self.segmenter not in SEGMENTERS:
            raise InvalidInputError(f"segmenter {self.segmenter!r}: expected one of {', '.join(SEGMENTERS)}")
        for key, cls in _SECTIONS.items():
            if not isinstance(getattr(self, key), cls):
                raise InvalidInputError(f"{key}: expected a {cls.__name__}, got {type(getattr(self, key)).__name__}")

    @property
    def changes_episodes(self) -> bool:
        """Whether episodes differ from the clean world's (motion, readings or frames)."""
        return (self.actuation.enabled or self.odometry != "true" or self.depth.enabled or self.rgb.enabled
                or self.lighting.enabled)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        for key in ("depth", "lighting"):
            d[key] = {k: list(v) if isinstance(v, tuple) else v for k, v in d[key].items()}
        return d

    @classmethod
    def from_dict(cls, data: Any) -> WorldProfile:
        """A profile from JSON-like data; "base" names the preset it starts from (default "default")."""
        if not isinstance(data, dict):
            raise InvalidInputError(f"a world profile must be a JSON object, got {type(data).__name__}")
        data = dict(data)
        base_name = data.pop("base", "default")
        if base_name not in PRESETS:
            raise InvalidInputError(f"base {base_name!r}: expected one of {', '.join(PRESETS)}")
        base = PRESETS[base_name]
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise InvalidInputError(f"unknown world profile field(s) {', '.join(unknown)}; expected {', '.join(sorted(known | {'base'}))}")
        changes: dict[str, Any] = {}
        for key, value in data.items():
            if key in _SECTIONS:
                changes[key] = _section(key, _SECTIONS[key], getattr(base, key), value)
            else:
                changes[key] = value
        changes.setdefault("name", base.name if not data else f"{base.name}+custom")
        return dataclasses.replace(base, **changes)

    @classmethod
    def resolve(cls, spec: str | dict | WorldProfile) -> WorldProfile:
        """A preset name (`PRESETS`), a JSON file of a profile, the profile's fields, or a profile."""
        if isinstance(spec, WorldProfile):
            return spec
        if isinstance(spec, dict):
            return cls.from_dict(spec)
        if not isinstance(spec, str):
            raise InvalidInputError(f"world {spec!r}: expected a preset name ({', '.join(PRESETS)}) or a JSON file")
        if spec in PRESETS:
            return PRESETS[spec]
        path = Path(spec)
        if not path.is_file():
            raise InvalidInputError(f"world {spec!r}: neither a preset ({', '.join(PRESETS)}) nor an existing JSON file")
        try:
            data = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise InvalidInputError(f"world profile file {spec}: not readable JSON ({e})") from None
        try:
            return cls.from_dict(data)
        except InvalidInputError as e:
            raise InvalidInputError(f"world profile file {spec}: {e}") from None


def _section(key: str, cls: type, base: Any, value: Any) -> Any:
    if not isinstance(value, dict):
        raise InvalidInputError(f"{key}: expected an object of {cls.__name__} fields, got {type(value).__name__}")
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(value) - known)
    if unknown:
        raise InvalidInputError(f"unknown field(s) {', '.join(f'{key}.{u}' for u in unknown)}; expected {key}.{{{', '.join(sorted(known))}}}")
    try:
        return dataclasses.replace(base, **{k: tuple(v) if isinstance(v, list) else v for k, v in value.items()})
    except TypeError as e:
        raise InvalidInputError(f"{key}: {e}") from None


DEFAULT = WorldProfile()
HARD = WorldProfile(
    name="hard",
    # habitat-lab's default noise model for the pyrobotnoisy action space
    actuation=ActuationNoise(robot="LoCoBot", controller="Proportional", multiplier=0.5),
    odometry="commanded",
    depth=DepthNoise(redwood_multiplier=1.0, downsample=2, max_range=8.0, edge_jump=0.3, edge_dropout=0.5,
                     dropout=0.01, holes_per_frame=1.0, hole_radius=(0.02, 0.08)),
    rgb=RgbNoise(std=3.0),
    lighting=LightingChange(gain=(0.6, 1.4), gamma=(0.8, 1.25), cast=0.06, object_tint_rate=0.3, object_tint=0.15,
                            structure_tint_rate=0.5, structure_tint=0.08),
    segmenter="gt-hard",
)
PRESETS: dict[str, WorldProfile] = {"default": DEFAULT, "hard": HARD}
