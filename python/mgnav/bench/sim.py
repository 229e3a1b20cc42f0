"""`mgnav bench sim`: the built-in simulator's speed, each figure next to a baseline measured in the same run.

- scene generation (seconds per scene; no baseline: nothing else makes these scenes) and World construction;
- the world's renderer: the Rust rasterizer against pybullet's TinyRenderer (the project's `SceneRenderer` with
  its culling) on the same views, RGB + depth + instance ids, at 128 and 224 px (target: >= 5x);
- environment steps with RGB-D + instance segmentation at 128 x 128 (`NavEnv.step`: render, sensors, motion,
  metrics) with the chosen renderer against the same steps with TinyRenderer (target: >= 300 steps/s on one
  core), and the step without its rendering (the observation replaced by a stored one; target: < 1 ms);
- the geodesic distance field of a 20 m x 20 m grid at 5 cm (the Rust NavGrid, 16-neighbour Dijkstra) against
  scikit-image's `MCP_Geometric` (8-neighbour) on the same occupancy; the note gives how far each is from the
  straight-line distance on free ground, so speed is not bought with accuracy.

Wall times are the best of a few rounds; notes add CPU time per call (`time.process_time`), the steadier figure
on a shared machine. `--profile` prints cProfile's top entries of the env steps. Pin one core for the one-core
figures: `OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 taskset -c 1 mgnav bench sim`.
"""

from __future__ import annotations

import argparse
import cProfile
import math
import pstats
import time
from collections.abc import Callable

import numpy as np

from mgnav.bench import Row, add_common_arguments, best_of, report
from mgnav.embodiment import DEFAULT
from mgnav.sim.raster import DEFAULT_RENDERER, RENDERERS

HELP = "simulator speed: scene generation, rasterizer vs TinyRenderer, env steps with RGB-D + segmentation, geodesic fields"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    parser.add_argument("--resolution", type=int, default=DEFAULT.depth_width, help="image side for the step benchmark")
    parser.add_argument("--scene-seed", type=int, default=1000, help="scene of the render and step benchmarks")
    parser.add_argument("--renderer", choices=RENDERERS, default=DEFAULT_RENDERER, help="the renderer of the env-step rows")
    parser.add_argument("--profile", action="store_true", help="also print cProfile's top entries of the env steps")


def _generation_rows(quick: bool) -> list[Row]:
    from mgnav.sim import World, generate_scene

    n = 5 if quick else 40
    seeds = iter(range(10**6))
    gen = best_of(lambda: generate_scene(next(seeds)), repeat=3, number=n)
    scene = generate_scene(1000)
    build = best_of(lambda: World(scene).close(), repeat=3 if quick else 5)
    return [
        Row("scene generation", f"{n} seeds", gen, "-", None, note=f"{1 / gen:.0f} scenes/s"),
        Row("World build (grid + renderer)", scene.scene_id, build, "-", None, note=f"{len(scene.objects)} objects"),
    ]


def _timed(fn: Callable[[], object], repeat: int = 3) -> tuple[float, float]:
    """(best wall seconds, mean CPU seconds) of one call of `fn`."""
    cpu0 = time.process_time()
    wall = best_of(fn, repeat=repeat)
    return wall, (time.process_time() - cpu0) / repeat


def _poses(world, n: int, seed: int = 0) -> list[tuple[np.ndarray, float]]:
    rng = np.random.default_rng(seed)
    return [(world.sample_navigable(rng) + np.array([0.0, world.agent.camera_height, 0.0]), float(rng.uniform(-math.pi, math.pi)))
            for _ in range(n)]


def _render_rows(seed: int, quick: bool) -> list[Row]:
    from mgnav.sim import World, generate_scene
    from mgnav.sim.raster import Frame, RasterRenderer
    from mgnav.sim.render import SceneRenderer

    scene = generate_scene(seed)
    n = 40 if quick else 200
    rows = []
    for side in (128, 224):
        with World(scene, resolution=side, renderer="rust") as world:
            poses = _poses(world, n)
            ours, ref = RasterRenderer(scene, world.camera), SceneRenderer(scene, world.camera)
            frame = Frame.empty(world.camera)

            def rust() -> None:
                for eye, yaw in poses:
                    ours.render_into(frame, eye, yaw)

            def tiny() -> None:
                for eye, yaw in poses:
                    ref.render(eye, yaw)

            rust_w, rust_c = _timed(rust)
            tiny_w, tiny_c = _timed(tiny)
            ref.close()
            ours.close()
        rows.append(Row("render RGB + depth + instances: rasterizer", f"{side}x{side}", rust_w / n, "TinyRenderer (SceneRenderer, culled)",
                        tiny_w / n, target=">= 5x",
                        note=f"{n / rust_w:.0f} vs {n / tiny_w:.0f} frames/s; CPU {1e3 * rust_c / n:.2f} vs {1e3 * tiny_c / n:.2f} ms "
                             f"({tiny_c / rust_c:.1f}x)"))
    return rows


def _stepper(renderer: str, resolution: int, seed: int, steps: int):
    """(env, run_steps, world): `run_steps()` resets and walks `steps` random actions (new episodes as needed)."""
    from mgnav.sim import NavEnv, World, generate_episodes, generate_scene

    world = World(generate_scene(seed), resolution=resolution, renderer=renderer)
    episodes = generate_episodes("imagenav", [world], 4, progress=False)
    env = NavEnv("imagenav", scene_seeds=[seed], resolution=resolution, renderer=renderer)
    rng = np.random.default_rng(0)
    count = [0]

    def run_steps() -> None:
        k = count[0]
        env.reset(seed=k, options={"episode": episodes[k % len(episodes)], "world": world})
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(int(rng.integers(1, 4)))
            if term or trunc:
                k += 1
                env.reset(seed=k, options={"episode": episodes[k % len(episodes)], "world": world})
        count[0] = k + 1

    return env, run_steps, world


def _step_rows(resolution: int, seed: int, renderer: str, quick: bool, profile: bool) -> list[Row]:
    steps = 60 if quick else 300
    env, run, world = _stepper(renderer, resolution, seed, steps)
    wall, cpu = _timed(run)
    if profile:
        prof = cProfile.Profile()
        prof.enable()
        run()
        prof.disable()
        print(f"env steps ({renderer} renderer, {resolution} px), cProfile top entries by own time:")
        pstats.Stats(prof).sort_stats("tottime").print_stats(15)
    # the step without rendering: the observation comes from a stored view (copied, as the renderer's are)
    view = world.render(world.sample_navigable(np.random.default_rng(1)), 0.0)
    real = world.observe
    world.observe = lambda state: {k: v.copy() for k, v in view.items()}  # type: ignore[method-assign]
    bare_w, bare_c = _timed(run)
    world.observe = real  # type: ignore[method-assign]
    env.close()
    world.close()
    ref_env, ref_run, ref_world = _stepper("pybullet", resolution, seed, steps)
    ref_w, ref_c = _timed(ref_run)
    ref_env.close()
    ref_world.close()
    size = f"{resolution}x{resolution}"
    return [
        Row(f"env step (RGB-D + segmentation), {renderer} renderer", size, wall / steps, "env step, TinyRenderer", ref_w / steps,
            target=">= 300 steps/s", note=f"{steps / wall:.0f} vs {steps / ref_w:.0f} steps/s wall; CPU {1e3 * cpu / steps:.2f} vs "
                                          f"{1e3 * ref_c / steps:.2f} ms/step ({steps / cpu:.0f} steps per CPU second)"),
        Row("env step without rendering", size, bare_w / steps, "-", None, target="< 1 ms",
            note=f"CPU {1e3 * bare_c / steps:.3f} ms/step"),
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
    rows += _render_rows(args.scene_seed, args.quick)
    rows += _step_rows(args.resolution, args.scene_seed, args.renderer, args.quick, args.profile)
    rows += _geodesic_rows(args.quick)
    print(report(rows, as_json=args.json))
    return 0
