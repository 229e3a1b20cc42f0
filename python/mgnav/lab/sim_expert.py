"""The simulator seen by the policy's expert and its evaluation: a generated scene, its pybullet renderer, the
Rust collision world and two NavGrids (one inflated by the agent radius for where the agent's centre may go and
for geodesic shortest paths, one plain for the clearance field the critic labels come from)."""

from __future__ import annotations

import math

import numpy as np

from mgnav.errors import NoPathError, SceneError

AGENT_RADIUS = 0.18
AGENT_HEIGHT = 0.88
CAMERA_HEIGHT = 0.88
GRID_RESOLUTION = 0.05
EXPERT_MARGIN = 0.07  # the expert keeps this much air between the agent and obstacles (taut paths hug corners)
FORWARD_STEP = 0.25
TURN = math.radians(30.0)


class SimExpertWorld:
    """One scene. Positions are world (x, z) on the floor, headings as docs/interfaces.md."""

    agent_radius = AGENT_RADIUS

    def __init__(self, scene, camera=None) -> None:
        from mgnav import _core
        from mgnav.sim.render import SceneRenderer

        self.scene = scene
        self.collision = _core.CollisionWorld()
        for part in self._parts():
            if part.shape == "cylinder":
                self.collision.add_cylinder(np.array(part.center, np.float32), part.radius, part.half_height)
            else:
                self.collision.add_box(np.array(part.center, np.float32), np.array(part.half_extents, np.float32), part.yaw)
        x0, z0, x1, z1 = scene.bounds
        bounds = np.array([x0 - 0.5, z0 - 0.5, x1 + 0.5, z1 + 0.5], np.float32)
        origin = np.array([bounds[0], bounds[1]], np.float32)
        nav = self.collision.occupancy(bounds, GRID_RESOLUTION, 0.05, AGENT_HEIGHT, inflate=AGENT_RADIUS + EXPERT_MARGIN)
        raw = self.collision.occupancy(bounds, GRID_RESOLUTION, 0.05, AGENT_HEIGHT, inflate=0.0)
        self.nav = _core.NavGrid(nav.astype(bool), origin, GRID_RESOLUTION)
        self.plain = _core.NavGrid(raw.astype(bool), origin, GRID_RESOLUTION)
        self._clearance = self.plain.clearance()
        # Free cells inside a room only: the band of the grid outside the outer walls is free but not the scene.
        free = np.argwhere(~nav.astype(bool))
        centres = self.nav.to_world(free.astype(np.int64))
        inside = np.array([scene.room_at(float(x), float(z)) is not None for x, z in centres], dtype=bool)
        free = free[inside]
        if len(free) == 0:
            raise SceneError(f"scene {scene.scene_id} has no free space for the agent")
        self._free_cells = free
        self.renderer = SceneRenderer(scene, camera)

    @classmethod
    def from_seed(cls, seed: int, camera=None) -> SimExpertWorld:
        from mgnav.sim.generate import generate_scene

        return cls(generate_scene(seed), camera)

    def _parts(self):
        yield from self.scene.walls
        for obj in self.scene.objects:
            yield from obj.parts

    # --- ExpertWorld ---

    def random_free_point(self, rng: np.random.Generator) -> np.ndarray:
        cell = self._free_cells[rng.integers(len(self._free_cells))]
        centre = self.nav.to_world(cell[None].astype(np.int64))[0]
        return centre + rng.uniform(-0.5, 0.5, 2) * GRID_RESOLUTION

    def is_free(self, point: np.ndarray) -> bool:
        return bool(self.nav.is_free(np.asarray(point, np.float32)[None])[0])

    def shortest_path(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
        try:
            return np.asarray(
                self.nav.shortest_path(np.asarray(start, np.float32), np.asarray(goal, np.float32)), dtype=np.float64
            )
        except NoPathError:
            return None

    def geodesic(self, start: np.ndarray, goal: np.ndarray) -> float:
        return float(self.nav.geodesic(np.asarray(start, np.float32), np.asarray(goal, np.float32)[None]))

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Metres from each (x, z) to the nearest obstacle cell centre (0 inside obstacles)."""
        return np.asarray(self.plain.lookup(self._clearance, np.asarray(points, np.float32)), dtype=np.float64)

    def render(self, x: float, z: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        out = self.renderer.render(np.array([x, CAMERA_HEIGHT, z]), yaw)
        return out["rgb"], out["depth"]

    # --- motion for evaluation ---

    def step(self, x: float, z: float, yaw: float, action: int) -> tuple[float, float, float, bool]:
        """Habitat's discrete actions with sliding collisions: (x, z, yaw, collided)."""
        if action == 2:
            return x, z, yaw + TURN, False
        if action == 3:
            return x, z, yaw - TURN, False
        if action != 1:
            return x, z, yaw, False
        motion = np.array([-math.sin(yaw) * FORWARD_STEP, 0.0, -math.cos(yaw) * FORWARD_STEP], np.float32)
        pos, collided = self.collision.move_agent(np.array([x, 0.0, z], np.float32), motion, AGENT_RADIUS, AGENT_HEIGHT)
        return float(pos[0]), float(pos[2]), yaw, bool(collided)

    def close(self) -> None:
        self.renderer.close()
