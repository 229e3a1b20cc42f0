"""`World`: one scene, rendered and collided / measured by the Rust core.

The `Scene` is turned into a renderer (the Rust rasterizer, raster.py, by default; pybullet's TinyRenderer,
render.py, with `renderer="pybullet"`) and a `mgnav._core.CollisionWorld` built
from the same parts; a `NavGrid` (occupancy of the agent's body inflated by its radius, 5 cm cells) gives
geodesic distances, navigable samples and shortest paths. Motion uses the Rust `move_agent` with Habitat-like
sliding (or none, as the embodiment says). The navigable space is the grid component around the most open cell,
so samples and episodes never land in a pocket the agent cannot leave.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mgnav._core import CollisionWorld, NavGrid
from mgnav.embodiment import DEFAULT as _ROBOT
from mgnav.embodiment import Embodiment
from mgnav.errors import InvalidInputError, SceneError
from mgnav.sim.raster import DEFAULT_RENDERER, check_renderer, make_renderer
from mgnav.sim.render import CameraConfig, yaw_quaternion
from mgnav.sim.scene import Material, Part, Scene

STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT = 0, 1, 2, 3
ACTIONS: tuple[str, ...] = ("stop", "move_forward", "turn_left", "turn_right")


@dataclass(frozen=True)
class AgentConfig:
    radius: float = _ROBOT.radius
    height: float = _ROBOT.height
    camera_height: float = _ROBOT.sensor_height
    forward_step: float = _ROBOT.forward_step
    turn_angle: float = _ROBOT.turn_radians
    sliding: bool = _ROBOT.sliding  # a blocked move slides along the wall (habitat-sim's allow_sliding)

    @classmethod
    def from_embodiment(cls, e: Embodiment) -> AgentConfig:
        return cls(e.radius, e.height, e.sensor_height, e.forward_step, e.turn_radians, e.sliding)

    def __post_init__(self) -> None:
        if not (0 < self.radius < 1 and 0 < self.height < 3 and 0 < self.camera_height < 3):
            raise InvalidInputError(f"agent radius/height/camera_height out of range: {self}")


@dataclass
class AgentState:
    """Base position on the floor (3,) and heading yaw (radians about +y; 0 looks along -z)."""

    position: np.ndarray
    yaw: float

    def __post_init__(self) -> None:
        self.position = np.asarray(self.position, dtype=np.float64).reshape(3)
        self.yaw = wrap_angle(float(self.yaw))

    @property
    def rotation(self) -> np.ndarray:
        """Quaternion (x, y, z, w)."""
        return np.array(yaw_quaternion(self.yaw))

    @property
    def forward(self) -> np.ndarray:
        return np.array([-math.sin(self.yaw), 0.0, -math.cos(self.yaw)])

    def copy(self) -> AgentState:
        return AgentState(self.position.copy(), self.yaw)


def wrap_angle(a: float) -> float:
    """Angle in [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def yaw_from_quaternion(q: Sequence[float]) -> float:
    """Heading of an (x, y, z, w) quaternion that rotates about +y (other components are ignored)."""
    x, y, z, w = (float(v) for v in q)
    return wrap_angle(2 * math.atan2(y, w))


def _check_action(action: object) -> int:
    try:
        a = int(action)  # type: ignore[call-overload]
    except (TypeError, ValueError):
        raise InvalidInputError(f"action {action!r} is not an integer in 0..3 ({', '.join(ACTIONS)})") from None
    if a != action or not 0 <= a <= 3:
        raise InvalidInputError(f"invalid action {action!r}; expected 0..3 ({', '.join(ACTIONS)})")
    return a


@dataclass(frozen=True)
class GridConfig:
    resolution: float = 0.05
    padding: float = 0.5  # metres of grid around the scene bounds
    body_y_min: float = 0.02  # the agent body's vertical span checked for occupancy (floor excluded)

    def __post_init__(self) -> None:
        if not 0.01 <= self.resolution <= 0.5:
            raise InvalidInputError(f"grid resolution must be in [0.01, 0.5] m, got {self.resolution}")


def parts_to_rows(parts: Iterable[Part]) -> tuple[np.ndarray, np.ndarray]:
    """Box rows (N, 7) [cx, cy, cz, hx, hy, hz, yaw] and cylinder rows (M, 5) [cx, cy, cz, r, half_height]."""
    boxes, cyls = [], []
    for p in parts:
        if p.shape == "box":
            boxes.append([*p.center, *p.half_extents, p.yaw])
        else:
            cyls.append([*p.center, p.radius, p.half_height])
    return np.asarray(boxes, dtype=np.float64).reshape(-1, 7), np.asarray(cyls, dtype=np.float64).reshape(-1, 5)


@dataclass
class _Obstacle:
    parts: list[Part]
    collision_ids: list[int]
    bodies: list[int] = field(default_factory=list)
    rgb_bodies: list[int] = field(default_factory=list)  # in the RGB camera's renderer, when it has its own


class World:
    """A scene's rendering, collision and geodesic services. Close it (or use `with`) to free its renderer."""

    def __init__(
        self,
        scene: Scene,
        resolution: int | tuple[int, int] | None = None,
        hfov: float | None = None,
        *,
        agent: AgentConfig | None = None,
        grid: GridConfig | None = None,
        max_depth: float | None = None,
        embodiment: Embodiment | None = None,
        renderer: str = DEFAULT_RENDERER,
    ) -> None:
        """Renders with `embodiment`'s cameras (default the built-in robot) and moves its body: depth with the
        depth camera (`camera`), RGB and instances with the RGB camera (`rgb_camera`, a second renderer when its
        size or hfov differ). `resolution` ((W, H) or a side), `hfov`, `max_depth` and `agent` override single
        parts of it; `resolution` or `hfov` make one camera of both. `renderer` is "rust" (the rasterizer) or
        "pybullet" (TinyRenderer, the reference it reproduces)."""
        if not isinstance(scene, Scene):
            raise InvalidInputError(f"World needs a Scene, got {type(scene).__name__}")
        self.renderer_name = check_renderer(renderer)
        e = self.embodiment = embodiment or _ROBOT
        own_size = resolution is None and hfov is None  # the embodiment's cameras, not an override
        if resolution is None:
            resolution = (e.depth_width, e.depth_height)
        width, height = (resolution, resolution) if not isinstance(resolution, (tuple, list)) else resolution
        self.scene = scene
        self.agent = agent or AgentConfig.from_embodiment(e)
        self.camera = CameraConfig(width=width, height=height, hfov=e.depth_hfov if hfov is None else hfov,
                                   max_depth=e.max_depth if max_depth is None else max_depth)
        self.rgb_camera = self.camera
        if own_size and (e.rgb_width, e.rgb_height, e.rgb_hfov) != (e.depth_width, e.depth_height, e.depth_hfov):
            self.rgb_camera = CameraConfig(width=e.rgb_width, height=e.rgb_height, hfov=e.rgb_hfov,
                                           max_depth=self.camera.max_depth)
        self.grid_config = grid or GridConfig()
        self.instance_categories = np.asarray(scene.object_categories(), dtype=np.int32)
        self.collision = CollisionWorld()
        # collision id -> object id (-1 for walls), so ray hits can be attributed to instances
        self._owner: dict[int, int] = {}
        owned = [(p, -1) for p in scene.walls] + [(p, o.id) for o in scene.objects for p in o.parts]
        for shape in ("box", "cylinder"):
            group = [(p, owner) for p, owner in owned if p.shape == shape]
            if not group:
                continue
            boxes, cyls = parts_to_rows(p for p, _ in group)
            ids = self.collision.add_boxes(boxes) if shape == "box" else self.collision.add_cylinders(cyls)
            self._owner.update({int(i): owner for i, (_, owner) in zip(ids, group)})
        self.grid = self._build_grid()
        self.navigable = self._main_component(self.grid)
        self._nav_cells = np.argwhere(self.navigable)
        self._fields: OrderedDict[bytes, np.ndarray] = OrderedDict()
        self._obstacles: list[_Obstacle] = []
        self.obstacle_grid: NavGrid | None = None
        self._renderer: Any = make_renderer(self.renderer_name, scene, self.camera)
        self._rgb_renderer = make_renderer(self.renderer_name, scene, self.rgb_camera) if self.rgb_camera != self.camera else None

    # ---- construction ----------------------------------------------------------------------------------------

    def _build_grid(self) -> NavGrid:
        x0, z0, x1, z1 = self.scene.bounds
        pad, res = self.grid_config.padding, self.grid_config.resolution
        bounds = (x0 - pad, z0 - pad, x1 + pad, z1 + pad)
        occ = self.collision.occupancy(bounds, res, self.grid_config.body_y_min, self.agent.height, self.agent.radius)
        # outside the apartment is not navigable even though no wall stands there
        occ = np.asarray(occ, dtype=np.uint8).copy()
        cells = NavGrid(np.zeros_like(occ), (bounds[0], bounds[1]), res)
        rows, cols = np.mgrid[0 : occ.shape[0], 0 : occ.shape[1]]
        centres = cells.to_world(np.stack([rows.ravel(), cols.ravel()], 1)).reshape(occ.shape[0], occ.shape[1], 2)
        inside = np.zeros(occ.shape, dtype=bool)
        for room in self.scene.rooms:
            rx0, rz0, rx1, rz1 = room.bounds
            inside |= (centres[..., 0] >= rx0) & (centres[..., 0] <= rx1) & (centres[..., 1] >= rz0) & (centres[..., 1] <= rz1)
        occ[~inside] = 1
        return NavGrid(occ, (bounds[0], bounds[1]), res)

    @staticmethod
    def _main_component(grid: NavGrid) -> np.ndarray:
        clearance = np.asarray(grid.clearance())
        if not np.isfinite(clearance).any() or clearance.max() <= 0:
            raise SceneError("the scene has no navigable space for the agent")
        seed_cell = np.unravel_index(int(np.argmax(np.where(np.isfinite(clearance), clearance, -1))), clearance.shape)
        seed = grid.to_world(np.array([seed_cell], dtype=np.int64))[0]
        field_ = np.asarray(grid.distance_field(np.asarray([seed], dtype=np.float64)))
        return np.isfinite(field_)

    @property
    def renderer(self) -> Any:
        if self._renderer is None:
            raise InvalidInputError("this World is closed")
        return self._renderer

    # ---- sensing ---------------------------------------------------------------------------------------------

    def render(self, position: Sequence[float] | np.ndarray, yaw: float, pitch: float = 0.0, camera_height: float | None = None) -> dict[str, np.ndarray]:
        """rgb uint8 (H, W, 3) and instance int32 (H, W) (-1 = no object) of the RGB camera, depth float32
        (H', W', 1) metres of the depth camera (one render call per camera when they differ)."""
        pos = np.asarray(position, dtype=np.float64).reshape(3)
        eye = pos + np.array([0.0, self.agent.camera_height if camera_height is None else camera_height, 0.0])
        view = self.renderer.render(eye, float(yaw), float(pitch))
        if self._rgb_renderer is not None:
            colour = self._rgb_renderer.render(eye, float(yaw), float(pitch))
            view = {**view, "rgb": colour["rgb"], "instance": colour["instance"]}
        return view

    def observe(self, state: AgentState) -> dict[str, np.ndarray]:
        return self.render(state.position, state.yaw)

    # ---- motion ----------------------------------------------------------------------------------------------

    def collides(self, position: Sequence[float] | np.ndarray) -> bool:
        return bool(self.collision.agent_collides(np.asarray(position, dtype=np.float64), self.agent.radius, self.agent.height))

    def step_action(self, state: AgentState, action: int) -> tuple[AgentState, bool]:
        """Apply one discrete action; returns the new state and whether the move hit something."""
        a = _check_action(action)
        if a == MOVE_FORWARD:
            return self._move(state, state.forward * self.agent.forward_step, state.yaw)
        if a == TURN_LEFT:
            return AgentState(state.position.copy(), state.yaw + self.agent.turn_angle), False
        if a == TURN_RIGHT:
            return AgentState(state.position.copy(), state.yaw - self.agent.turn_angle), False
        return state.copy(), False

    def step_velocity(self, state: AgentState, forward: float, yaw_rate: float, dt: float) -> tuple[AgentState, bool]:
        """Continuous control for policies: drive at `forward` m/s while turning at `yaw_rate` rad/s for `dt` s.
        Integrated with the mid-point heading; the translation slides along walls like discrete moves."""
        values = (float(forward), float(yaw_rate), float(dt))
        if not all(math.isfinite(v) for v in values) or values[2] <= 0:
            raise InvalidInputError(f"velocity command needs finite forward, yaw_rate and dt > 0, got {values}")
        mid = state.yaw + 0.5 * yaw_rate * dt
        motion = np.array([-math.sin(mid), 0.0, -math.cos(mid)]) * forward * dt
        return self._move(state, motion, state.yaw + yaw_rate * dt)

    def _move(self, state: AgentState, motion: np.ndarray, yaw: float) -> tuple[AgentState, bool]:
        a = self.agent
        new_pos, collided = self.collision.move_agent(state.position, motion, a.radius, a.height, a.sliding)
        return AgentState(np.asarray(new_pos, dtype=np.float64), yaw), bool(collided)

    # ---- navigable space and geodesics -------------------------------------------------------------------------

    def is_navigable(self, position: Sequence[float] | np.ndarray) -> bool:
        """On the main navigable component of the grid (the agent fits there and can reach every room)."""
        p = np.asarray(position, dtype=np.float64).reshape(3)
        cell = self.grid.to_cell(np.array([[p[0], p[2]]]))[0]
        h, w = self.navigable.shape
        return bool(0 <= cell[0] < h and 0 <= cell[1] < w and self.navigable[cell[0], cell[1]])

    def sample_navigable(self, rng: np.random.Generator, min_clearance: float = 0.0) -> np.ndarray:
        """A random navigable floor point (3,), uniform over the main component's cells (jittered in its cell),
        optionally at least `min_clearance` metres from the inflated obstacles."""
        cells = self._nav_cells
        if min_clearance > 0:
            clear = np.asarray(self.grid.clearance())[cells[:, 0], cells[:, 1]]
            cells = cells[clear >= min_clearance]
            if not len(cells):
                raise SceneError(f"no navigable cell has clearance >= {min_clearance} m")
        for _ in range(32):
            cell = cells[int(rng.integers(len(cells)))]
            xz = self.grid.to_world(cell[None].astype(np.int64))[0].astype(np.float64)
            xz += rng.uniform(-0.45, 0.45, 2) * self.grid.resolution
            p = np.array([xz[0], 0.0, xz[1]])
            if self.is_navigable(p) and not self.collides(p):
                return p
        return np.array([xz[0], 0.0, xz[1]])

    def _xz(self, points: np.ndarray | Sequence[float]) -> np.ndarray:
        a = np.asarray(points, dtype=np.float64)
        a = a.reshape(-1, a.shape[-1]) if a.ndim else a.reshape(1, 1)
        if a.shape[1] == 3:
            return np.ascontiguousarray(a[:, [0, 2]])
        if a.shape[1] == 2:
            return np.ascontiguousarray(a)
        raise InvalidInputError(f"expected points of shape (3,) / (N, 3) or (2,) / (N, 2) xz, got {np.shape(points)}")

    def _snap(self, xz: np.ndarray) -> np.ndarray:
        """Points whose cell is blocked (grazing a wall within a cell) snap to the nearest free cell, as Habitat
        snaps to the navmesh."""
        return np.asarray(self.grid.nearest_free(xz), dtype=np.float64)

    def goal_field(self, goals: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
        """Geodesic distance field (H, W) to the nearest of `goals`; cached for the last few goal sets."""
        g = self._xz(goals)
        key = np.round(g, 4).tobytes()
        field_ = self._fields.get(key)
        if field_ is None:
            field_ = np.asarray(self.grid.distance_field(g))
            self._fields[key] = field_
            if len(self._fields) > 16:
                self._fields.popitem(last=False)
        else:
            self._fields.move_to_end(key)
        return field_

    def geodesic_to_goals(self, start: Sequence[float] | np.ndarray, goals: np.ndarray | Sequence[Sequence[float]]) -> float:
        """Geodesic distance (m) from `start` to the nearest goal; inf when none can be reached."""
        s = self._snap(self._xz(start)[0])
        return float(self.grid.geodesic(s, self._xz(goals)))

    def geodesic(self, a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray) -> float:
        return self.geodesic_to_goals(a, [b])

    def distance_to_goals(self, position: Sequence[float] | np.ndarray, goals: np.ndarray | Sequence[Sequence[float]]) -> float:
        """Like `geodesic_to_goals` but reads the cached field: cheap when called every step of an episode."""
        xz = self._snap(self._xz(position)[0])
        return float(self.grid.lookup(self.goal_field(goals), xz[None])[0])

    def shortest_path(self, a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray) -> np.ndarray:
        """Floor waypoints (P, 3) from a to b; NoPathError when b cannot be reached."""
        path = np.asarray(self.grid.shortest_path(self._snap(self._xz(a)[0]), self._snap(self._xz(b)[0])), dtype=np.float64)
        return np.stack([path[:, 0], np.zeros(len(path)), path[:, 1]], 1)

    def visible_object(self, eye: np.ndarray, obj_id: int, targets: np.ndarray) -> np.ndarray:
        """For each target point (N, 3), whether the ray from `eye` to it first hits object `obj_id`."""
        targets = np.asarray(targets, dtype=np.float64).reshape(-1, 3)
        dirs = targets - np.asarray(eye, dtype=np.float64).reshape(1, 3)
        origins = np.repeat(np.asarray(eye, dtype=np.float64).reshape(1, 3), len(targets), 0)
        dist = np.linalg.norm(dirs, axis=1)
        _, ids = self.collision.raycast(origins, dirs / np.maximum(dist[:, None], 1e-9), float(dist.max()) + 0.5)
        return np.array([self._owner.get(int(i), -2) == obj_id for i in ids])

    # ---- dynamic obstacles (paper 4.4) ----------------------------------------------------------------------

    def add_obstacles(
        self,
        k: int,
        rng: np.random.Generator,
        keep_reachable: Sequence[tuple[Sequence[float], Sequence[Sequence[float]]]] = (),
        min_distance: float = 1.0,
        max_tries: int = 40,
    ) -> int:
        """Insert up to `k` random box / cylinder obstacles on the navigable space, rendered and colliding.

        An obstacle is kept only if every `(start, goals)` pair in `keep_reachable` stays connected on the grid
        rebuilt with it (checked with geodesics), and it stands at least `min_distance` from each start and goal.
        Returns how many were placed. Metrics keep using the static grid (the episode's reference geodesics)."""
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
            raise InvalidInputError(f"obstacle count must be a non-negative integer, got {k!r}")
        anchors = [(np.asarray(s, dtype=np.float64).reshape(3), np.asarray(g, dtype=np.float64).reshape(-1, 3)) for s, g in keep_reachable]
        keep_away = [a for s, g in anchors for a in (s, *g)]
        placed = 0
        for _ in range(max_tries * max(k, 1)):
            if placed == k:
                break
            centre = self.sample_navigable(rng)
            if any(np.hypot(*(centre - a)[[0, 2]]) < min_distance for a in keep_away):
                continue
            parts = _random_obstacle(rng, centre)
            ob = self._insert_obstacle(parts)
            grid = self._build_grid()
            ok = all(math.isfinite(grid.geodesic(grid.nearest_free(s[[0, 2]]), g[:, [0, 2]])) for s, g in anchors)
            if not ok:
                self._remove_obstacle(ob)
                continue
            ob.bodies = [self.renderer.add_part(p, instance=-1) for p in parts]
            if self._rgb_renderer is not None:
                ob.rgb_bodies = [self._rgb_renderer.add_part(p, instance=-1) for p in parts]
            self._obstacles.append(ob)
            self.obstacle_grid = grid
            placed += 1
        return placed

    def _insert_obstacle(self, parts: list[Part]) -> _Obstacle:
        boxes, cyls = parts_to_rows(parts)
        ids = [int(i) for i in self.collision.add_boxes(boxes)] if len(boxes) else []
        ids += [int(i) for i in self.collision.add_cylinders(cyls)] if len(cyls) else []
        return _Obstacle(parts, ids)

    def _remove_obstacle(self, ob: _Obstacle) -> None:
        for i in ob.collision_ids:
            self.collision.remove(i)
        for b in ob.bodies:
            self.renderer.remove_body(b)
        for b in ob.rgb_bodies:
            self._rgb_renderer.remove_body(b)

    def clear_obstacles(self) -> None:
        for ob in self._obstacles:
            self._remove_obstacle(ob)
        self._obstacles.clear()
        self.obstacle_grid = None

    @property
    def obstacles(self) -> list[list[Part]]:
        return [ob.parts for ob in self._obstacles]

    # ---- lifetime ----------------------------------------------------------------------------------------

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if getattr(self, "_rgb_renderer", None) is not None:
            self._rgb_renderer.close()
            self._rgb_renderer = None

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass


def _random_obstacle(rng: np.random.Generator, centre: np.ndarray) -> list[Part]:
    """A box or a vertical cylinder 0.3 to 0.8 m across and 0.5 to 1.2 m tall, in a loud colour."""
    color = tuple(float(v) for v in rng.uniform(0.1, 1.0, 3))
    mat = Material(color, f"{rng.choice(['stripes', 'checker', 'dots'])}/{rng.integers(4)}")  # type: ignore[arg-type]
    h = float(rng.uniform(0.5, 1.2))
    if rng.random() < 0.5:
        half = (float(rng.uniform(0.15, 0.4)), h / 2, float(rng.uniform(0.15, 0.4)))
        return [Part("box", (float(centre[0]), h / 2, float(centre[2])), half, float(rng.uniform(-math.pi, math.pi)), mat)]
    r = float(rng.uniform(0.15, 0.35))
    return [Part("cylinder", (float(centre[0]), h / 2, float(centre[2])), (r, h / 2, r), 0.0, mat)]
