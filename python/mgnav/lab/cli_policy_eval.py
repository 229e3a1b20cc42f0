"""`mgnav policy-eval`: the local policy alone on evaluation scenes (seeds >= 1000).

Two tasks, each with and without the geometry adapter:

* point-goal hops of 1-3 m (geodesic) from a random free pose with a random heading: success when the agent
  comes within `--pointgoal-success` (0.3 m) of the goal within the step limit; collisions are counted per
  episode (forward steps the collision world had to slide or stop). Point-goal mode feeds no geometry tokens,
  so it runs once ("adapter-unused");
* image-goal final approach: the goal view is rendered at a goal pose, the agent starts 1-3 m (geodesic) away
  heading along its shortest path give or take 60 degrees; success = the policy itself calls stop (its
  goal-match head) within 1.0 m (geodesic) of the goal. No oracle distance is read by the policy. The
  `adapter+view` variant adds the agent's goal-view watch (`mgnav.view_align.GoalViewWatch`, the goal image's
  depth from the shipped depth model): every third view and every policy stop is aligned with the goal view, and
  a confirmed alignment turns the rest into a point-goal hop to the goal camera that stops on arrival.

Episodes are drawn from `--seed` and the scene seed, so every variant sees the same episodes, by the sampler
expert data uses (`mgnav.lab.sim_expert.sample_start_goal`, the expert's paths on a `mgnav.sim.World`); the
agent moves in that World, and success distances are the World's geodesics, as `mgnav eval` measures them.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from mgnav.errors import ConfigError
from mgnav.io_utils import atomic_write_json

VARIANTS = ("adapter", "no-adapter", "adapter+view", "adapter+check")
HELP = "evaluate the local policy alone: point-goal hops and image-goal final approach, with/without adapter"


@dataclass
class EpisodeResult:
    task: str
    variant: str
    scene_seed: int
    episode: int
    success: bool
    steps: int
    collisions: int
    final_distance: float
    stop_called: bool
    wall_s: float


def parse_seeds(text: str, validation: bool = False) -> list[int]:
    from mgnav.sim.seeds import parse_seeds as parse

    seeds = parse(text)
    lo, hi = min(seeds), max(seeds)
    if validation:
        if not 900 <= lo <= hi <= 999:
            raise ConfigError(f"--validation runs on held-out training scenes 900-999, got {text!r}")
    elif lo < 1000:
        raise ConfigError(f"evaluation scenes are seeds >= 1000 (0-999 train the policy), got {text!r}")
    return seeds


def _yaw_of(d: np.ndarray) -> float:
    return math.atan2(-float(d[0]), -float(d[1]))


def run_pointgoal(world, policy, start, yaw, goal, max_steps: int, success_m: float):
    from mgnav.lab.policy_data import world_to_robot_batch
    from mgnav.policy.tracking import waypoints_to_action

    x, z = float(start[0]), float(start[1])
    collisions = 0
    policy.reset()
    for step in range(max_steps):
        goal_fl = world_to_robot_batch(x, z, yaw, goal)
        if np.linalg.norm(goal_fl) < success_m:
            return True, step, collisions, float(np.linalg.norm(goal_fl)), False
        rgb, depth = world.render(x, z, yaw)
        out = policy.pointgoal(rgb, depth, goal_fl.astype(np.float32))
        x, z, yaw, hit = world.step(x, z, yaw, waypoints_to_action(out.waypoints))
        collisions += int(hit)
    d = float(np.linalg.norm(world_to_robot_batch(x, z, yaw, goal)))
    return d < success_m, max_steps, collisions, d, False


def run_imagegoal(world, policy, start, yaw, goal, goal_rgb, max_steps: int, success_m: float, watch=None,
                  check=None):
    """The final approach; with a `GoalViewWatch`, a confirmed goal camera becomes a point-goal hop (as the
    agent's last leg does). The pose the watch is given is the simulator's, which GPS and compass would give.
    With a `GoalCheckStop`, the learned goal-view check decides the stop instead of the policy's stop head: when
    it calls the goal near, the rest is a point-goal hop to the goal camera it estimates, as the agent drives it."""
    from mgnav.agent import LastLegConfig, ViewWatchConfig
    from mgnav.lab.policy_data import robot_to_world_batch, world_to_robot_batch
    from mgnav.policy.tracking import waypoints_to_action

    every, stop_radius = ViewWatchConfig.every, LastLegConfig.stop_radius
    x, z = float(start[0]), float(start[1])
    collisions, target = 0, None
    policy.reset()
    for step in range(max_steps):
        rgb, depth = world.render(x, z, yaw)
        if watch is not None and step % every == 0:
            target = watch.update(rgb, depth, (x, z, yaw)) or target
        if check is not None and target is None and check.update(rgb):  # its goal camera, in the world frame
            target = tuple(robot_to_world_batch(x, z, yaw, np.asarray(check.last.goal_forward_left)))
        if target is not None:
            goal_fl = world_to_robot_batch(x, z, yaw, np.asarray(target[:2]))
            out = policy.pointgoal(rgb, depth, goal_fl.astype(np.float32))
            stop = bool(np.linalg.norm(goal_fl) <= stop_radius)
        else:
            out = policy.imagegoal(rgb, depth, goal_rgb)
            stop = out.stop and check is None  # with a check, only its hop ends the approach
            if stop and watch is not None and step % every != 0:
                target = watch.update(rgb, depth, (x, z, yaw))  # a confirmed goal view overrides the stop
                stop = target is None
        if stop:
            d = world.geodesic(np.array([x, z]), goal)
            return d < success_m, step, collisions, d, True
        x, z, yaw, hit = world.step(x, z, yaw, waypoints_to_action(out.waypoints))
        collisions += int(hit)
    return False, max_steps, collisions, world.geodesic(np.array([x, z]), goal), False


def _goal_view_watch(goal_rgb: np.ndarray, depth_model):
    from mgnav.agent import ViewWatchConfig
    from mgnav.embodiment import DEFAULT
    from mgnav.view_align import GoalViewAligner, GoalViewWatch

    aligner = GoalViewAligner(goal_rgb, depth_model.predict(goal_rgb), DEFAULT.rgb_hfov)
    return GoalViewWatch(aligner, ViewWatchConfig.min_score, ViewWatchConfig.confirm_radius)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scene-seeds", default="1000-1004", help="evaluation scene seeds A-B (>= 1000)")
    parser.add_argument("--episodes", type=int, default=20, help="episodes per task and variant")
    parser.add_argument("--tasks", default="pointgoal,imagegoal")
    parser.add_argument("--variants", default="adapter,no-adapter",
                        help="comma list of adapter, no-adapter and adapter+view (image-goal only: the policy with "
                             "the agent's goal-view watch; adapter+check: the policy driving, the learned goal-view "
                             "check deciding the stop)")
    parser.add_argument("--goal-check", default=None, metavar="PATH",
                        help="goal-view check of adapter+check (a file or run folder; default: the shipped one)")
    parser.add_argument("--check-threshold", type=float, default=None,
                        help="probability at which adapter+check calls the goal near (default: the network's calibrated one)")
    parser.add_argument("--checkpoint", default=None, help="policy checkpoint (default: the shipped one)")
    parser.add_argument("--geometry", default=None, help="geometry checkpoint (default: the shipped one)")
    parser.add_argument("--samples", type=int, default=16, help="K trajectories per call")
    parser.add_argument("--pointgoal-success", type=float, default=0.3)
    parser.add_argument("--imagegoal-success", type=float, default=1.0)
    parser.add_argument("--max-steps", type=int, default=60)
    parser.add_argument("--stop-threshold", type=float, default=None,
                        help="goal-match threshold (default: the one calibrated into the checkpoint, else 0.5)")
    parser.add_argument("--stop-patience", type=int, default=2, help="consecutive goal matches before stopping")
    parser.add_argument("--validation", action="store_true",
                        help="tune on held-out training scenes 900-999 (never used for training data) instead")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (more only help on an idle machine)")
    parser.add_argument("--out", type=Path, default=None, help="write episodes.jsonl and summary.json here")


def summarize(results: list[EpisodeResult]) -> dict[str, dict[str, float]]:
    groups: dict[str, list[EpisodeResult]] = {}
    for r in results:
        groups.setdefault(f"{r.task}/{r.variant}", []).append(r)
    return {
        key: {
            "episodes": len(rs),
            "success_pct": round(100.0 * np.mean([r.success for r in rs]), 1),
            "collisions_per_episode": round(float(np.mean([r.collisions for r in rs])), 2),
            "mean_steps": round(float(np.mean([r.steps for r in rs])), 1),
            "stop_called_pct": round(100.0 * np.mean([r.stop_called for r in rs]), 1),
            "mean_final_distance_m": round(float(np.mean([r.final_distance for r in rs])), 2),
        }
        for key, rs in groups.items()
    }


def run(args: argparse.Namespace) -> int:
    import torch
    from tqdm import tqdm

    from mgnav.policy.navpolicy import DEFAULT_CHECKPOINT, NavPolicy, load_network
    from mgnav.lab.policy_data import wrap
    from mgnav.lab.sim_expert import WorldExpert, sample_start_goal

    torch.set_num_threads(args.threads)
    seeds = parse_seeds(args.scene_seeds, args.validation)
    tasks = [t for t in args.tasks.split(",") if t]
    variants = [v for v in args.variants.split(",") if v]
    for t in tasks:
        if t not in ("pointgoal", "imagegoal"):
            raise ConfigError(f"unknown task {t!r}; expected pointgoal or imagegoal")
    for v in variants:
        if v not in VARIANTS:
            raise ConfigError(f"unknown variant {v!r}; expected one of {', '.join(VARIANTS)}")
    for v in ("adapter+view", "adapter+check"):
        if v in variants and tasks != ["imagegoal"]:
            raise ConfigError(f"the {v} variant only changes the image-goal approach: use --tasks imagegoal")
    if args.episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {args.episodes}")
    network = load_network(args.checkpoint or DEFAULT_CHECKPOINT)
    geometry = None
    if any(v.startswith("adapter") for v in variants) and "imagegoal" in tasks:
        from mgnav.policy.geometry import load_geometry

        geometry = load_geometry(args.geometry).eval()
    from mgnav.policy.navpolicy import calibrated_stop_threshold

    checkpoint = args.checkpoint or DEFAULT_CHECKPOINT
    adapter = {v: v != "no-adapter" for v in variants}
    thresholds = {
        v: args.stop_threshold if args.stop_threshold is not None else calibrated_stop_threshold(checkpoint, adapter[v])
        for v in variants
    }
    policies = {
        v: NavPolicy(network, geometry=geometry if adapter[v] else None, use_adapter=adapter[v],
                     samples=args.samples, stop_threshold=thresholds[v], seed=args.seed,
                     stop_patience=args.stop_patience)
        for v in variants
    }
    print(f"stop thresholds: {thresholds}")
    depth_model = None
    if "adapter+view" in variants:
        from mgnav.perception.depth import load_depth

        depth_model = load_depth()
    goal_check = None
    if "adapter+check" in variants:
        from mgnav.perception.goal_check import load_goal_check

        goal_check = load_goal_check(args.goal_check)
    worlds: dict[int, WorldExpert] = {}
    results: list[EpisodeResult] = []
    per_episode = sum(len(variants) if t == "imagegoal" else 1 for t in tasks)
    bar = tqdm(total=args.episodes * per_episode, desc="policy-eval", unit="episode")
    for task in tasks:
        for i in range(args.episodes):
            seed = seeds[i % len(seeds)]
            world = worlds.get(seed) or worlds.setdefault(seed, WorldExpert.from_seed(seed))
            rng = np.random.default_rng([args.seed, seed, i, 0 if task == "pointgoal" else 1])
            drawn = sample_start_goal(world, rng, 1.0, 3.0)
            if drawn is None:
                raise ConfigError(f"scene {seed}: no start/goal pair 1-3 m apart")
            start, path = drawn.start, drawn.path
            goal = path[-1]
            if task == "pointgoal":
                yaw = float(rng.uniform(-math.pi, math.pi))
            else:
                yaw = wrap(_yaw_of(path[1] - path[0]) + math.radians(float(rng.uniform(-60, 60))))
                goal_yaw = wrap(_yaw_of(path[-1] - path[-2]) + math.radians(float(rng.normal(0, 30))))
                goal_rgb, _ = world.render(float(goal[0]), float(goal[1]), goal_yaw)
            # Point-goal mode never feeds geometry tokens (the adapter serves visual goal matching, paper 3.4.1),
            # so both variants would replay the same episode: run it once.
            runs = policies.items() if task == "imagegoal" else list(policies.items())[:1]
            for variant, policy in runs:
                variant = variant if task == "imagegoal" else "adapter-unused"
                t0 = time.perf_counter()
                if task == "pointgoal":
                    ok, steps, coll, dist, stop = run_pointgoal(world, policy, start, yaw, goal, args.max_steps,
                                                                args.pointgoal_success)
                else:
                    watch = None if variant != "adapter+view" else _goal_view_watch(goal_rgb, depth_model)
                    check = None
                    if variant == "adapter+check":
                        from mgnav.perception.goal_check import GoalCheckStop

                        check = GoalCheckStop(goal_check, goal_rgb, args.stop_patience, args.check_threshold)
                    ok, steps, coll, dist, stop = run_imagegoal(world, policy, start, yaw, goal, goal_rgb,
                                                                args.max_steps, args.imagegoal_success, watch, check)
                results.append(EpisodeResult(task, variant, seed, i, bool(ok), steps, coll, round(dist, 3), stop,
                                             round(time.perf_counter() - t0, 2)))
                bar.update(1)
    bar.close()
    for w in worlds.values():
        w.close()
    summary = summarize(results)
    print(f"| task / variant | episodes | success % | collisions/episode | mean steps | stop called % |")
    print("|---|---|---|---|---|---|")
    for key, s in summary.items():
        print(f"| {key} | {s['episodes']} | {s['success_pct']} | {s['collisions_per_episode']} | {s['mean_steps']} "
              f"| {s['stop_called_pct']} |")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        lines = "".join(json.dumps(asdict(r)) + "\n" for r in results)
        from mgnav.io_utils import atomic_write_text

        atomic_write_text(args.out / "episodes.jsonl", lines)
        atomic_write_json(args.out / "summary.json", {"args": {k: str(v) for k, v in vars(args).items()
                                                                 if k not in ("func",)}, "summary": summary})
    return 0
