"""The policy's expert on the simulator, and the one start / goal sampler of expert data and `mgnav policy-eval`.

`WorldExpert` drives a `mgnav.sim.World`: rendering, collisions and motion are the World's. What the expert adds
are two planning views of the World's own collision scene, on the World's grid cells:

* a grid inflated by the agent radius plus `margin` (7 cm), on which the expert plans its shortest paths (taut
  paths on the agent's own grid would graze every corner);
* the plain obstacle grid's clearance field, from which the critic's labels come.

Positions are world (x, z) on the floor and headings as docs/interfaces.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from mgnav._core import NavGrid
from mgnav.embodiment import Embodiment
from mgnav.errors import NoPathError, SceneError
from mgnav.sim.world import AgentState, World

EXPERT_MARGIN = 0.07  # air the expert keeps between the agent and obstacles


class ExpertWorld(Protocol):
    """What expert data and the start / goal sampler need from a scene (`WorldExpert` is the simulator's)."""

    agent_radius: float

    def random_free_point(self, rng: np.random.Generator) -> np.ndarray: ...  # (x, z), agent fits there

    def shortest_path(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None: ...  # (N, 2) or None

    def clearance(self, points: np.ndarray) -> np.ndarray: ...  # (N,) metres, agent centre to obstacle

    def is_free(self, point: np.ndarray) -> bool: ...

    def render(self, x: float, z: float, yaw: float) -> tuple[np.ndarray, np.ndarray]: ...  # rgb, depth


@dataclass(frozen=True)
class StartGoal:
    start: np.ndarray  # (2,) x, z
    goal: np.ndarray  # (2,)
    path: np.ndarray  # (N, 2) the expert's shortest path from start to goal, N >= 2
    length: float  # metres along `path`


def path_length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


def sample_start_goal(world: ExpertWorld, rng: np.random.Generator, min_length: float,
                      max_length: float = math.inf, tries: int = 200) -> StartGoal | None:
    """A start and a goal drawn uniformly from the free space, kept when the expert's path between them is
    `min_length`..`max_length` metres long; None after `tries` draws. Expert data and policy-eval both draw
    their episodes here."""
    for _ in range(tries):
        start = world.random_free_point(rng)
        goal = world.random_free_point(rng)
        path = world.shortest_path(start, goal)
        if path is None or len(path) < 2:
            continue
        length = path_length(path)
        if min_length <= length <= max_length:
            return StartGoal(start, goal, path, length)
    return None


class WorldExpert:
    """An `ExpertWorld` over `world`; `from_seed` makes (and `close` closes) a World of a generated scene."""

    def __init__(self, world: World, margin: float = EXPERT_MARGIN, owns_world: bool = False) -> None:
        self.world = world
        self._owns_world = owns_world
        agent, grid = world.agent, world.grid_config
        x0, z0, x1, z1 = world.scene.bounds
        bounds = (x0 - grid.padding, z0 - grid.padding, x1 + grid.padding, z1 + grid.padding)
        origin = (bounds[0], bounds[1])

        def occupancy(inflate: float) -> np.ndarray:
            occ = world.collision.occupancy(bounds, grid.resolution, grid.body_y_min, agent.height, inflate)
            return np.asarray(occ, dtype=bool)

        planning = occupancy(agent.radius + margin)
        # Outside the main navigable component (outside the rooms, or in a pocket) the expert plans nothing.
        planning |= ~world.navigable
        self.nav = NavGrid(planning.astype(np.uint8), origin, grid.resolution)
        self.plain = NavGrid(occupancy(0.0).astype(np.uint8), origin, grid.resolution)
        self._clearance = np.asarray(self.plain.clearance())
        self._free_cells = np.argwhere(~planning)
        if len(self._free_cells) == 0:
            raise SceneError(f"scene {world.scene.scene_id} has no free space for the expert")

    @classmethod
    def from_seed(cls, seed: int, margin: float = EXPERT_MARGIN, embodiment: Embodiment | None = None) -> WorldExpert:
        """Scene `seed`'s world, rendering and moving as `embodiment` (default the built-in robot)."""
        from mgnav.sim.generate import generate_scene

        return cls(World(generate_scene(seed), embodiment=embodiment), margin, owns_world=True)

    @property
    def agent_radius(self) -> float:
        return self.world.agent.radius

    # --- ExpertWorld ---

    def random_free_point(self, rng: np.random.Generator) -> np.ndarray:
        cell = self._free_cells[rng.integers(len(self._free_cells))]
        centre = np.asarray(self.nav.to_world(cell[None].astype(np.int64))[0], dtype=np.float64)
        return centre + rng.uniform(-0.5, 0.5, 2) * self.nav.resolution

    def is_free(self, point: np.ndarray) -> bool:
        return bool(self.nav.is_free(np.asarray(point, np.float32)[None])[0])

    def shortest_path(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
        try:
            path = self.nav.shortest_path(np.asarray(start, np.float32), np.asarray(goal, np.float32))
        except NoPathError:
            return None
        return np.asarray(path, dtype=np.float64)

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Metres from each (x, z) to the nearest obstacle cell centre (0 inside obstacles)."""
        return np.asarray(self.plain.lookup(self._clearance, np.asarray(points, np.float32)), dtype=np.float64)

    def render(self, x: float, z: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        out = self.world.render(np.array([x, 0.0, z]), yaw)
        # as the agent reads a sensor with a minimum range (nearer returns arrive at that minimum)
        return out["rgb"], np.maximum(out["depth"], self.world.embodiment.min_depth)

    # --- what policy-eval measures and moves with: the World's own ---

    def geodesic(self, start: np.ndarray, goal: np.ndarray) -> float:
        """The World's geodesic (agent-radius grid, points snapped as Habitat snaps), as `mgnav eval` scores."""
        return self.world.geodesic(np.array([start[0], 0.0, start[1]]), np.array([goal[0], 0.0, goal[1]]))

    def step(self, x: float, z: float, yaw: float, action: int) -> tuple[float, float, float, bool]:
        """One discrete action of the World's agent: (x, z, yaw, collided)."""
        state, collided = self.world.step_action(AgentState(np.array([x, 0.0, z]), yaw), action)
        return float(state.position[0]), float(state.position[2]), state.yaw, collided

    def close(self) -> None:
        if self._owns_world:
            self.world.close()


__all__ = ["EXPERT_MARGIN", "ExpertWorld", "StartGoal", "WorldExpert", "path_length", "sample_start_goal"]
