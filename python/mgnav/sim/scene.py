"""The scene as plain data: rooms, doors, structure parts and object instances.

A `Scene` is the single source from which both the pybullet rendering world and the Rust collision world are
built. It round-trips through JSON (`to_dict` / `from_dict`, `save` / `load`) and carries a format version.
Geometry is made of two primitives only, boxes and vertical cylinders, in Habitat's frame (y up, floor y = 0).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from mgnav.errors import SceneError
from mgnav.io_utils import atomic_write_text
from mgnav.sim.categories import CATEGORIES, category_id

SCENE_VERSION = 1


@dataclass(frozen=True)
class Material:
    """Surface look: an RGB tint in [0, 1] multiplied with an optional procedural texture (see textures.py)."""

    color: tuple[float, float, float]
    texture: str | None = None  # "kind/variant", e.g. "wood/2"
    tile: float = 1.0  # metres per texture repeat on meshed surfaces


@dataclass(frozen=True)
class Part:
    """One primitive in world coordinates.

    `shape` is "box" (half extents along its own x, y, z, rotated by `yaw` about +y) or "cylinder" (vertical;
    `half_extents` = (radius, half_height, radius), yaw ignored)."""

    shape: str
    center: tuple[float, float, float]
    half_extents: tuple[float, float, float]
    yaw: float
    material: Material
    # Box faces no camera can see ("+x", "-y", ... in the part's frame): the renderer skips them, which matters
    # because pybullet's CPU renderer pays for every covered pixel of every face. Geometry is unchanged.
    hidden_faces: tuple[str, ...] = ()

    @property
    def radius(self) -> float:
        return self.half_extents[0]

    @property
    def half_height(self) -> float:
        return self.half_extents[1]

    def footprint_aabb(self) -> tuple[float, float, float, float]:
        """(xmin, zmin, xmax, zmax) of the part seen from above."""
        cx, _, cz = self.center
        if self.shape == "cylinder":
            r = self.radius
            return (cx - r, cz - r, cx + r, cz + r)
        hx, _, hz = self.half_extents
        c, s = abs(math.cos(self.yaw)), abs(math.sin(self.yaw))
        ex, ez = hx * c + hz * s, hx * s + hz * c
        return (cx - ex, cz - ez, cx + ex, cz + ez)


@dataclass
class SceneObject:
    """An object instance: a category and the primitives it is made of. `id` indexes `Scene.objects`."""

    id: int
    category: str
    room: int
    position: tuple[float, float, float]  # footprint centre on the floor
    yaw: float
    parts: list[Part]

    @property
    def category_id(self) -> int:
        return category_id(self.category)

    @property
    def center(self) -> tuple[float, float, float]:
        """Centre of the object's bounding box (what a goal camera looks at)."""
        lo = [min(p.center[k] - (p.half_extents[k] if k != 1 else p.half_height) for p in self.parts) for k in range(3)]
        hi = [max(p.center[k] + (p.half_extents[k] if k != 1 else p.half_height) for p in self.parts) for k in range(3)]
        return tuple((a + b) / 2 for a, b in zip(lo, hi))  # type: ignore[return-value]

    def footprint_aabb(self) -> tuple[float, float, float, float]:
        boxes = [p.footprint_aabb() for p in self.parts]
        return (
            min(b[0] for b in boxes),
            min(b[1] for b in boxes),
            max(b[2] for b in boxes),
            max(b[3] for b in boxes),
        )


@dataclass(frozen=True)
class Room:
    id: int
    type: str
    bounds: tuple[float, float, float, float]  # wall centre lines (xmin, zmin, xmax, zmax)
    floor: Material
    wall: Material

    @property
    def center(self) -> tuple[float, float]:
        x0, z0, x1, z1 = self.bounds
        return ((x0 + x1) / 2, (z0 + z1) / 2)

    @property
    def area(self) -> float:
        x0, z0, x1, z1 = self.bounds
        return (x1 - x0) * (z1 - z0)

    def contains(self, x: float, z: float) -> bool:
        x0, z0, x1, z1 = self.bounds
        return x0 <= x <= x1 and z0 <= z <= z1


@dataclass(frozen=True)
class Door:
    """An opening between rooms `a` and `b`, centred at `center` (x, z) on a wall running along `axis`."""

    a: int
    b: int
    center: tuple[float, float]
    width: float
    axis: str  # "x": the wall runs along x (door crossed along z); "z": the other way


@dataclass
class Scene:
    seed: int
    bounds: tuple[float, float, float, float]  # outer wall lines (xmin, zmin, xmax, zmax)
    wall_height: float
    rooms: list[Room]
    doors: list[Door]
    walls: list[Part]  # rendered and colliding, never an instance
    surfaces: list[Part]  # floors and ceilings: rendered only (the agent stands on the floor)
    objects: list[SceneObject]
    version: int = SCENE_VERSION
    name: str = field(default="")

    def __post_init__(self) -> None:
        if not self.name:
            self.name = f"mgnav_{self.seed:05d}" if self.seed >= 0 else "mgnav_custom"

    @property
    def scene_id(self) -> str:
        return self.name

    def object_categories(self) -> list[int]:
        """Category id of each object instance, indexed by instance id (the ground-truth segmenter's lookup)."""
        return [o.category_id for o in self.objects]

    def room_at(self, x: float, z: float) -> Room | None:
        for room in self.rooms:
            if room.contains(x, z):
                return room
        return None

    # ---- JSON -------------------------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Any) -> Scene:
        if not isinstance(data, dict):
            raise SceneError(f"a scene must be a JSON object, got {type(data).__name__}")
        version = data.get("version")
        if version != SCENE_VERSION:
            raise SceneError(f"scene format version {version!r} is not supported (expected {SCENE_VERSION})")
        try:
            rooms = [
                Room(
                    id=int(r["id"]),
                    type=str(r["type"]),
                    bounds=_floats(r["bounds"], 4),
                    floor=_material(r["floor"]),
                    wall=_material(r["wall"]),
                )
                for r in data["rooms"]
            ]
            doors = [
                Door(int(d["a"]), int(d["b"]), _floats(d["center"], 2), float(d["width"]), str(d["axis"]))
                for d in data["doors"]
            ]
            walls = [_part(p) for p in data["walls"]]
            surfaces = [_part(p) for p in data["surfaces"]]
            objects = [
                SceneObject(
                    id=int(o["id"]),
                    category=str(o["category"]),
                    room=int(o["room"]),
                    position=_floats(o["position"], 3),
                    yaw=float(o["yaw"]),
                    parts=[_part(p) for p in o["parts"]],
                )
                for o in data["objects"]
            ]
            scene = cls(
                seed=int(data["seed"]),
                bounds=_floats(data["bounds"], 4),
                wall_height=float(data["wall_height"]),
                rooms=rooms,
                doors=doors,
                walls=walls,
                surfaces=surfaces,
                objects=objects,
                version=int(version),
                name=str(data.get("name", "")),
            )
        except SceneError:
            raise
        except (KeyError, TypeError, ValueError) as exc:
            raise SceneError(f"malformed scene data: {exc!r}") from exc
        scene.validate()
        return scene

    def validate(self) -> None:
        """Check the invariants the worlds rely on; raise SceneError naming the first broken one."""
        for i, obj in enumerate(self.objects):
            if obj.id != i:
                raise SceneError(f"object at index {i} has id {obj.id}; ids must equal their index")
            if obj.category not in CATEGORIES:
                raise SceneError(f"object {i} has unknown category {obj.category!r}")
            if not obj.parts:
                raise SceneError(f"object {i} ({obj.category}) has no parts")
        for part in self.walls + self.surfaces + [p for o in self.objects for p in o.parts]:
            if part.shape not in ("box", "cylinder"):
                raise SceneError(f"part shape {part.shape!r} is not 'box' or 'cylinder'")
            if min(part.half_extents) <= 0 or not all(math.isfinite(v) for v in part.center + part.half_extents):
                raise SceneError(f"part with center {part.center} has invalid half extents {part.half_extents}")
        x0, z0, x1, z1 = self.bounds
        if not (x1 > x0 and z1 > z0):
            raise SceneError(f"scene bounds {self.bounds} are empty")

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the scene as JSON, atomically."""
        atomic_write_text(Path(path), json.dumps(self.to_dict()))

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Scene:
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError as exc:
            raise SceneError(f"scene file {str(path)!r} does not exist") from exc
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise SceneError(f"scene file {str(path)!r} does not parse: {exc}") from exc
        return cls.from_dict(data)


def _floats(value: Any, n: int) -> tuple[float, ...]:
    values = tuple(float(v) for v in value)
    if len(values) != n:
        raise SceneError(f"expected {n} numbers, got {list(value)!r}")
    return values


def _material(d: dict[str, Any]) -> Material:
    tex = d.get("texture")
    return Material(color=_floats(d["color"], 3), texture=None if tex is None else str(tex), tile=float(d.get("tile", 1.0)))  # type: ignore[arg-type]


def _part(d: dict[str, Any]) -> Part:
    return Part(
        shape=str(d["shape"]),
        center=_floats(d["center"], 3),  # type: ignore[arg-type]
        half_extents=_floats(d["half_extents"], 3),  # type: ignore[arg-type]
        yaw=float(d["yaw"]),
        material=_material(d["material"]),
        hidden_faces=tuple(str(f) for f in d.get("hidden_faces", ())),
    )
