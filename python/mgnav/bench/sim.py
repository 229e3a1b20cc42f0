"""`mgnav bench sim`: the built-in simulator's speed, each figure next to a baseline measured in the same run.

- scene generation (seconds per scene; no baseline: nothing else makes these scenes) and World construction;
- environment steps with RGB-D + instance segmentation at 128 x 128 (`NavEnv.step`: render, sensors, motion,
  metrics) against pybullet's bare `getCameraImage` of the same scene, which is the floor any step pays
  (target: >= 300 steps/s on one core);
- the geodesic distance field of a 20 m x 20 m grid at 5 cm (the Rust NavGrid, 16-neighbour Dijkstra) against
  scikit-image's `MCP_Geometric` (8-neighbour) on the same occupancy; the note gives how far each is from the
  straight-line distance on free ground, so speed is not bought with accuracy.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import pybullet as pb

from mgnav.bench import Row, add_common_arguments, best_of, report
from mgnav.embodiment import DEFAULT

HELP = "simulator speed: scene generation, env steps with RGB-D + segmentation, geodesic fields vs scikit-image"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    parser.add_argument("--resolution", type=int, default=DEFAULT.depth_width, help="image side for the step benchmark")
    parser.add_argument("--scene-seed", type=int, default=1000, help="scene of the step benchmark")


def _generation_rows(quick: bool) -> list[Row]:
    from mgnav.sim import World, generate_scene

    n = 5 if quick else 40
    seeds = iter(range(10**6))
    gen = best_of(lambda: generate_scene(next(seeds)), repeat=3, number=n)
    scene = generate_scene(1000)
    build = best_of(lambda: World(scene).close(), repeat=3 if quick else 5)
    return [
        Row("scene generation", f"{n} seeds", gen, "-", None, note=f"{1 / gen:.0f} scenes/s"),
        Row("World build (grid + pybullet bodies)", scene.scene_id, build, "-", None, note=f"{len(scene.objects)} objects"),
    ]


def _step_rows(resolution: int, seed: int, quick: bool) -> list[Row]:
    from mgnav.sim import NavEnv, World, generate_episodes, generate_scene

    world = World(generate_scene(seed), resolution=resolution)
    episodes = generate_episodes("imagenav", [world], 4, progress=False)
    env = NavEnv("imagenav", scene_seeds=[seed], resolution=resolution)
    rng = np.random.default_rng(0)
    steps = 60 if quick else 300
    k = 0

    def run_steps() -> None:
        nonlocal k
        env.reset(seed=k, options={"episode": episodes[k % len(episodes)], "world": world})
        k += 1
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(int(rng.integers(1, 4)))
            if term or trunc:
                break

    cpu0 = time.process_time()
    per_step = best_of(run_steps, repeat=3) / steps
    cpu_step = (time.process_time() - cpu0) / (3 * steps)
    # the poses of a random walk, rendered by our World (culling on / off) and by a bare pybullet camera call
    poses = [(world.sample_navigable(rng), float(rng.uniform(-math.pi, math.pi))) for _ in range(steps)]
    r, cam = world.renderer, world.camera

    def ours() -> None:
        for p, yaw in poses:
            world.render(p, yaw)

    def bare() -> None:
        for p, yaw in poses:
            eye = (float(p[0]), world.agent.camera_height, float(p[2]))
            v = pb.computeViewMatrix(eye, (eye[0] - math.sin(yaw), eye[1], eye[2] - math.cos(yaw)), (0, 1, 0), physicsClientId=r.client)
            pb.getCameraImage(cam.width, cam.height, v, r._projection, renderer=pb.ER_TINY_RENDERER, shadow=0, physicsClientId=r.client)

    culled = best_of(ours, repeat=3) / steps
    r.set_culling(False)
    unculled = best_of(ours, repeat=3) / steps
    bare_s = best_of(bare, repeat=3) / steps
    env.close()
    world.close()
    size = f"{resolution}x{resolution}"
    return [
        Row("env step (RGB-D + segmentation)", size, per_step, "bare pybullet getCameraImage, whole scene", bare_s,
            target=">= 300 steps/s", note=f"{1 / per_step:.0f} steps/s wall, CPU {1e3 * cpu_step:.2f} ms/step"),
        Row("World.render, portal + frustum culling", size, culled, "World.render without culling", unculled,
            note="identical images (tests/test_sim_world.py)"),
    ]


def _geodesic_rows(quick: bool) -> list[Row]:
    from skimage.graph import MCP_Geometric

    from mgnav._core import NavGrid
    from mgnav.sim import World, generate_scene
    from mgnav.sim.generate import SceneConfig

    # the largest of a few 8-room apartments, its occupancy rasterised over a 20 m x 20 m window at 5 cm
    scenes = [generate_scene(s, SceneConfig(min_rooms=8, max_rooms=8)) for s in range(2000, 2006)]
    scene = max(scenes, key=lambda s: (s.bounds[2] - s.bounds[0]) * (s.bounds[3] - s.bounds[1]))
    world = World(scene, resolution=16)
    res, side = 0.05, 20.0
    occ = np.asarray(world.collision.occupancy((0.0, 0.0, side, side), res, 0.02, world.agent.height, world.agent.radius))
    world.close()
    grid = NavGrid(occ, (0.0, 0.0), res)
    free = np.argwhere(occ == 0)
    goal_cell = free[len(free) // 2]
    goal = grid.to_world(goal_cell[None].astype(np.int64)).astype(np.float64)
    ours = best_of(lambda: grid.distance_field(goal), repeat=3 if quick else 5)
    costs = np.where(occ > 0, np.inf, 1.0)

    def skimage_field() -> np.ndarray:
        mcp = MCP_Geometric(costs, fully_connected=True)
        cum, _ = mcp.find_costs([tuple(goal_cell)])
        return cum * res

    theirs = best_of(skimage_field, repeat=3 if quick else 5)
    # accuracy on open ground (a grid with no obstacles): worst relative excess over the straight line
    open_grid = NavGrid(np.zeros((200, 200), np.uint8), (0.0, 0.0), res)
    centre = open_grid.to_world(np.array([[100, 100]], np.int64)).astype(np.float64)
    rr, cc = np.mgrid[0:200, 0:200]
    euclid = np.hypot(rr - 100, cc - 100) * res
    mask = euclid > 1.0
    ours_err = float(np.max(np.asarray(open_grid.distance_field(centre))[mask] / euclid[mask]) - 1)
    cum, _ = MCP_Geometric(np.ones((200, 200)), fully_connected=True).find_costs([(100, 100)])
    sk_err = float(np.max(cum[mask] * res / euclid[mask]) - 1)
    return [
        Row("geodesic distance field", f"{occ.shape[0]}x{occ.shape[1]} cells (20 m, 5 cm)", ours, "skimage MCP_Geometric", theirs,
            note=f"worst excess over straight line: ours {100 * ours_err:.1f}%, skimage {100 * sk_err:.1f}%"),
    ]


def run(args: argparse.Namespace) -> int:
    rows = _generation_rows(args.quick)
    rows += _step_rows(args.resolution, args.scene_seed, args.quick)
    rows += _geodesic_rows(args.quick)
    print(report(rows, as_json=args.json))
    return 0
