"""Procedural apartments from an integer seed: floor plan, room types, materials and furniture.

Same seed and config, same scene (numpy's PCG64 stream). Furniture is placed in groups (a bed with its
nightstands, a dining table with its chairs, a desk with its chair, or one object), against a wall, in a corner or
free in the room. Placement keeps passages open: groups keep `PASSAGE` metres from each other unless they stand
side by side on one wall, leave `PASSAGE` to the opposite wall, and stay out of a keep-out zone in front of each
door, so every room stays reachable by the agent (checked on the navigation grid by the tests).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mgnav.errors import ConfigError, InvalidInputError
from mgnav.sim import furniture as fb
from mgnav.sim.layout import (
    WALL_THICKNESS,
    Rect,
    bsp_plan,
    corridor_plan,
    floor_and_ceiling,
    plan_doors,
    room_walls,
)
from mgnav.sim.scene import Door, Material, Part, Room, Scene, SceneObject

PASSAGE = 0.75  # free gap kept between furniture groups (agent diameter 0.36 m + inflation + margin)
DOOR_KEEP_OUT = 1.1  # depth of the free zone in front of a door


@dataclass(frozen=True)
class SceneConfig:
    min_rooms: int = 3
    max_rooms: int = 8
    wall_height: tuple[float, float] = (2.5, 2.8)
    corridor_probability: float = 0.5
    placement_tries: int = 40

    def __post_init__(self) -> None:
        if not 3 <= self.min_rooms <= self.max_rooms <= 12:
            raise ConfigError(f"room counts must satisfy 3 <= min_rooms <= max_rooms <= 12, got {self.min_rooms}, {self.max_rooms}")


# (categories of the group, placement, count range); "bed+", "desk+", "dining" are compound groups.
RECIPES: dict[str, list[tuple[str, str, tuple[int, int]]]] = {
    "living_room": [
        ("sofa", "wall", (1, 1)), ("tv", "wall", (1, 1)), ("coffee_table", "center", (0, 1)),
        ("armchair", "wall", (0, 2)), ("plant", "corner", (1, 2)), ("lamp", "corner", (0, 2)),
        ("bookshelf", "wall", (0, 1)), ("cabinet", "wall", (0, 1)), ("painting", "hang", (1, 2)),
        ("trash_can", "corner", (0, 1)),
    ],
    "bedroom": [
        ("bed+", "wall", (1, 1)), ("wardrobe", "wall", (0, 1)), ("dresser", "wall", (0, 1)),
        ("lamp", "corner", (0, 1)), ("plant", "corner", (0, 1)), ("painting", "hang", (0, 2)),
        ("chair", "corner", (0, 1)),
    ],
    "kitchen": [
        ("refrigerator", "wall", (1, 1)), ("stove", "wall", (1, 1)), ("sink", "wall", (1, 1)),
        ("counter", "wall", (1, 2)), ("dining", "center", (0, 1)), ("trash_can", "corner", (1, 1)),
        ("stool", "corner", (0, 2)), ("cabinet", "wall", (0, 1)), ("plant", "corner", (0, 1)),
    ],
    "bathroom": [
        ("toilet", "wall", (1, 1)), ("sink", "wall", (1, 1)), ("bathtub", "wall", (0, 1)),
        ("washing_machine", "wall", (0, 1)), ("trash_can", "corner", (0, 1)), ("cabinet", "wall", (0, 1)),
        ("plant", "corner", (0, 1)),
    ],
    "dining_room": [
        ("dining", "center", (1, 1)), ("cabinet", "wall", (0, 1)), ("dresser", "wall", (0, 1)),
        ("plant", "corner", (1, 2)), ("painting", "hang", (1, 2)), ("lamp", "corner", (0, 1)),
    ],
    "office": [
        ("desk+", "wall", (1, 2)), ("bookshelf", "wall", (1, 2)), ("cabinet", "wall", (0, 1)),
        ("plant", "corner", (0, 1)), ("lamp", "corner", (0, 1)), ("armchair", "wall", (0, 1)),
        ("trash_can", "corner", (0, 1)), ("painting", "hang", (0, 1)),
    ],
    "corridor": [("plant", "corner", (0, 2)), ("painting", "hang", (0, 3)), ("trash_can", "corner", (0, 1))],
}

# Room types after the living room (largest) and bathroom (smallest), in the order rooms receive them.
_OTHER_TYPES = ("bedroom", "kitchen", "dining_room", "bedroom", "office", "bedroom")

_FLOORS = {
    "living_room": ("wood", ("planks", "wood", "tiles")),
    "bedroom": ("wood", ("planks", "fabric", "wood")),
    "kitchen": ("ceramic", ("tiles", "checker", "marble")),
    "bathroom": ("ceramic", ("tiles", "checker", "grid")),
    "dining_room": ("wood", ("planks", "tiles", "wood")),
    "office": ("fabric", ("fabric", "planks", "noise")),
    "corridor": ("wood", ("planks", "tiles", "marble")),
}
_WALL_TEXTURES = ("noise", "stripes", "brick", "plaster", "tiles", "dots")


@dataclass
class _Group:
    """Furniture placed together, in group-local coordinates (same conventions as furniture.py)."""

    members: list[tuple[fb.Furniture, float, float, float]]  # furniture, local x, local z, local yaw
    width: float
    depth: float


@dataclass
class _Placed:
    aabb: tuple[float, float, float, float]
    wall: int | None  # index of the wall it stands against, None when free-standing
    hanging: bool = False


@dataclass
class _RoomState:
    room: Room
    inner: Rect
    keep_out: list[tuple[float, float, float, float]]
    placed: list[_Placed] = field(default_factory=list)


def generate_scene(seed: int, config: SceneConfig | None = None) -> Scene:
    """A furnished apartment of `config.min_rooms` to `config.max_rooms` rooms, determined by `seed` alone."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidInputError(f"scene seed must be a non-negative integer, got {seed!r}")
    config = config or SceneConfig()
    rng = np.random.default_rng([int(seed), 0x5CE7E])
    n_rooms = int(rng.integers(config.min_rooms, config.max_rooms + 1))
    corridor: int | None = None
    if n_rooms >= 4 and rng.random() < config.corridor_probability:
        rects, corridor = corridor_plan(rng, n_rooms)
    else:
        rects = bsp_plan(rng, n_rooms)
    doors = plan_doors(rng, rects, corridor)
    height = float(rng.uniform(*config.wall_height))
    types = _room_types(rects, corridor)
    ceiling = Material((0.93, 0.92, 0.9), "plaster/0", tile=2.0)
    rooms, walls, surfaces = [], [], []
    for i, (rect, kind) in enumerate(zip(rects, types)):
        family, kinds = _FLOORS[kind]
        floor = fb.material(rng, family)
        floor = Material(floor.color, f"{kinds[rng.integers(len(kinds))]}/{rng.integers(fb.TEXTURE_VARIANTS)}", tile=float(rng.uniform(0.6, 1.5)))
        wall_color = tuple(float(v) for v in rng.uniform(0.55, 0.97, 3))
        wall = Material(wall_color, f"{_WALL_TEXTURES[rng.integers(len(_WALL_TEXTURES))]}/{rng.integers(fb.TEXTURE_VARIANTS)}", tile=float(rng.uniform(0.8, 2.0)))  # type: ignore[arg-type]
        room = Room(id=i, type=kind, bounds=rect.tuple(), floor=floor, wall=wall)
        rooms.append(room)
        room_doors = [d for d in doors if i in (d.a, d.b)]
        walls += room_walls(rect, room_doors, height, wall)
        surfaces += floor_and_ceiling(rect, height, floor, ceiling)
    objects: list[SceneObject] = []
    for room, rect in zip(rooms, rects):
        state = _RoomState(room, _inner(rect), _keep_outs(rect, [d for d in doors if room.id in (d.a, d.b)]))
        _furnish(rng, state, objects, config.placement_tries)
    x0 = min(r.x0 for r in rects)
    z0 = min(r.z0 for r in rects)
    x1 = max(r.x1 for r in rects)
    z1 = max(r.z1 for r in rects)
    scene = Scene(seed=int(seed), bounds=(x0, z0, x1, z1), wall_height=height, rooms=rooms, doors=doors, walls=walls, surfaces=surfaces, objects=objects)
    scene.validate()
    return scene


def _room_types(rects: list[Rect], corridor: int | None) -> list[str]:
    order = sorted((i for i in range(len(rects)) if i != corridor), key=lambda i: -rects[i].area)
    types = ["corridor"] * len(rects)
    types[order[0]] = "living_room"
    types[order[-1]] = "bathroom"
    for k, i in enumerate(order[1:-1]):
        types[i] = _OTHER_TYPES[k % len(_OTHER_TYPES)]
    return types


def _inner(rect: Rect) -> Rect:
    t = WALL_THICKNESS / 2
    return Rect(rect.x0 + t, rect.z0 + t, rect.x1 - t, rect.z1 - t)


def _keep_outs(rect: Rect, doors: list[Door]) -> list[tuple[float, float, float, float]]:
    zones = []
    for d in doors:
        x, z = d.center
        half = d.width / 2 + 0.3
        if d.axis == "x":  # wall along x: the zone extends along z into the room
            zones.append((x - half, z - DOOR_KEEP_OUT, x + half, z + DOOR_KEEP_OUT))
        else:
            zones.append((x - DOOR_KEEP_OUT, z - half, x + DOOR_KEEP_OUT, z + half))
    return zones


def _group(rng: np.random.Generator, spec: str) -> _Group:
    if spec == "bed+":
        bed = fb.bed(rng)
        members = [(bed, 0.0, 0.0, 0.0)]
        width = bed.width
        for side in (-1, 1):
            if rng.random() < 0.7:
                ns = fb.nightstand(rng)
                members.append((ns, side * (bed.width / 2 + ns.width / 2 + 0.03), bed.depth / 2 - ns.depth / 2, 0.0))
                width = max(width, bed.width + 2 * (ns.width + 0.03))
        return _Group(members, width, bed.depth)
    if spec == "desk+":
        desk, ch = fb.desk(rng), fb.chair(rng)
        cz = -desk.depth / 2 + ch.depth * 0.2
        return _Group([(desk, 0.0, 0.0, 0.0), (ch, 0.0, cz, math.pi)], desk.width, desk.depth + ch.depth * 0.5)
    if spec == "dining":
        table = fb.table(rng)
        members = [(table, 0.0, 0.0, 0.0)]
        per_side = max(1, int(table.width // 0.6))
        for side, yaw in ((-1, math.pi), (1, 0.0)):
            for k in range(per_side):
                if rng.random() < 0.85:
                    ch = fb.chair(rng)
                    x = (k + 0.5) * table.width / per_side - table.width / 2
                    members.append((ch, x, side * (table.depth / 2 + 0.12), yaw))
        if rng.random() < 0.5:
            ch = fb.chair(rng)
            members.append((ch, table.width / 2 + 0.14, 0.0, math.pi / 2))
        return _Group(members, table.width + 0.7, table.depth + 0.9)
    f = fb.BUILDERS[spec](rng)
    return _Group([(f, 0.0, 0.0, 0.0)], f.width, f.depth)


def _overlaps(a: tuple[float, float, float, float], b: tuple[float, float, float, float], gap: float) -> bool:
    return a[0] < b[2] + gap and b[0] < a[2] + gap and a[1] < b[3] + gap and b[1] < a[3] + gap


def _aabb(cx: float, cz: float, w: float, d: float, yaw: float) -> tuple[float, float, float, float]:
    quarter = int(round(yaw / (math.pi / 2))) % 2  # yaws are multiples of 90 degrees here
    ex, ez = (d / 2, w / 2) if quarter else (w / 2, d / 2)
    return (cx - ex, cz - ez, cx + ex, cz + ez)


# The four walls of a room: (yaw facing inward, whether the wall runs along x).
_WALL_YAWS = (math.pi, 0.0, -math.pi / 2, math.pi / 2)  # bottom (z0), top (z1), left (x0), right (x1)


def _candidate(rng: np.random.Generator, state: _RoomState, g: _Group, how: str) -> tuple[float, float, float, int | None] | None:
    r = state.inner
    if how == "center":
        yaw = float(rng.choice([0.0, math.pi / 2]))
        a = _aabb(0, 0, g.width, g.depth, yaw)
        lo_x, hi_x = r.x0 + PASSAGE - a[0], r.x1 - PASSAGE - a[2]
        lo_z, hi_z = r.z0 + PASSAGE - a[1], r.z1 - PASSAGE - a[3]
        if lo_x > hi_x or lo_z > hi_z:
            return None
        return float(rng.uniform(lo_x, hi_x)), float(rng.uniform(lo_z, hi_z)), yaw, None
    wall = int(rng.integers(4))
    yaw = _WALL_YAWS[wall]
    along = r.w if wall < 2 else r.d
    across = r.d if wall < 2 else r.w
    if g.width > along - 0.05 or (how != "hang" and g.depth > across - PASSAGE - 0.05):
        return None
    if how == "corner":
        s = float(rng.choice([g.width / 2 + 0.02, along - g.width / 2 - 0.02]))
    else:
        s = float(rng.uniform(g.width / 2 + 0.02, along - g.width / 2 - 0.02))
    off = g.depth / 2 + 0.01
    if wall == 0:
        return r.x0 + s, r.z0 + off, yaw, wall
    if wall == 1:
        return r.x0 + s, r.z1 - off, yaw, wall
    if wall == 2:
        return r.x0 + off, r.z0 + s, yaw, wall
    return r.x1 - off, r.z0 + s, yaw, wall


def _fits(state: _RoomState, aabb: tuple[float, float, float, float], wall: int | None, hanging: bool) -> bool:
    for other in state.placed:
        same_wall = wall is not None and other.wall == wall
        if hanging or other.hanging:
            # a painting only has to clear other things on its own wall (tall ones stand under it otherwise)
            if same_wall and _overlaps(aabb, other.aabb, 0.02):
                return False
            continue
        if _overlaps(aabb, other.aabb, 0.02 if same_wall else PASSAGE):
            return False
    if hanging:
        return True
    return not any(_overlaps(aabb, zone, 0.0) for zone in state.keep_out)


def _furnish(rng: np.random.Generator, state: _RoomState, objects: list[SceneObject], tries: int) -> None:
    for spec, how, (lo, hi) in RECIPES[state.room.type]:
        for _ in range(int(rng.integers(lo, hi + 1))):
            g = _group(rng, spec)
            for _ in range(tries):
                cand = _candidate(rng, state, g, how)
                if cand is None:
                    continue
                cx, cz, yaw, wall = cand
                aabb = _aabb(cx, cz, g.width, g.depth, yaw)
                hanging = how == "hang"
                if hanging and _door_blocks_painting(state, aabb):
                    continue
                if not _fits(state, aabb, wall, hanging):
                    continue
                state.placed.append(_Placed(aabb, wall, hanging))
                _emit(g, cx, cz, yaw, state.room.id, objects)
                break


def _door_blocks_painting(state: _RoomState, aabb: tuple[float, float, float, float]) -> bool:
    """Paintings never hang over a doorway: the keep-out zone of a door straddles its opening."""
    return any(_overlaps(aabb, zone, 0.0) for zone in state.keep_out)


def _emit(g: _Group, cx: float, cz: float, yaw: float, room: int, objects: list[SceneObject]) -> None:
    c, s = math.cos(yaw), math.sin(yaw)
    for f, lx, lz, lyaw in g.members:
        x, z = cx + lx * c + lz * s, cz - lx * s + lz * c
        oyaw = _wrap(yaw + lyaw)
        parts: list[Part] = f.placed(x, z, oyaw)
        objects.append(SceneObject(id=len(objects), category=f.category, room=room, position=(x, 0.0, z), yaw=oyaw, parts=parts))


def _wrap(a: float) -> float:
    return float((a + math.pi) % (2 * math.pi) - math.pi)
