"""`mgnav eval`: Habitat-style evaluation of the MG-Nav agent (or an ablation) on the built-in suites."""

from __future__ import annotations

import argparse
import json

from mgnav.agent import VARIANTS
from mgnav.embodiment import DEFAULT, PRESETS
from mgnav.sim.raster import DEFAULT_RENDERER, RENDERERS
from mgnav.eval.config import (
    AUTO_GOAL_PLACEMENT,
    BACKENDS,
    GOAL_PLACEMENT,
    LOCALIZATION,
    SIMULATORS,
    TASKS,
    TOUR_ROBOTS,
    check_goal_check,
)

HELP = "evaluate MG-Nav (SR, SPL, SoftSPL) on built-in ImageNav / InstanceImageNav episodes, resumably"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", choices=TASKS, default="instance-imagenav")
    parser.add_argument("--episodes", type=int, default=20, help="episodes in all, spread over the scenes")
    parser.add_argument("--scene-seeds", default="1000-1004", help="evaluation scene seeds, e.g. 1000-1009")
    parser.add_argument("--episodes-file", help="a Habitat-layout episode JSON file instead of generated ones")
    parser.add_argument("--obstacles", type=int, default=0, help="random obstacles inserted after the tour")
    parser.add_argument("--variant", choices=VARIANTS, default="full")
    parser.add_argument("--spacing", type=float, default=1.0, help="SMG node spacing d (m)")
    parser.add_argument("--radius", type=float, default=0.5, help="SMG region radius r (m)")
    parser.add_argument("--encoder", default="compact", help="encoder spec (see mgnav.perception.load_encoder)")
    parser.add_argument("--policy", default="shipped", help="'shipped' or a policy checkpoint path")
    parser.add_argument("--depth-model", default="shipped", metavar="shipped|PATH",
                        help="the goal-depth network of the ways that place the goal image: shipped, or a `mgnav train "
                             "depth` run folder or weights file")
    parser.add_argument("--goal-check", default="auto", metavar="auto|none|shipped|PATH",
                        help="the learned goal-view check of arrivals and stops (docs/agent.md): auto (default: shipped "
                             "for ImageNav with a placed goal, else none), none, shipped, or a `mgnav train goal-check` "
                             "run folder or weights file")
    parser.add_argument("--denoise-steps", type=int, default=None, metavar="N",
                        help="sample the policy's trajectories with N deterministic DDIM steps instead of all its "
                             "training steps of ancestral DDPM (default): fewer denoiser passes, other trajectories")
    parser.add_argument("--policy-every", type=int, default=1, metavar="N",
                        help="call the policy every N steps (the paper's T_l), tracking its last trajectory in "
                             "between (default 1: every step)")
    parser.add_argument("--policy-samples", type=_sample_counts, default=(8, 16), metavar="K|POINT,IMAGE",
                        help="trajectories the policy samples and scores a call: one count for both modes, or the "
                             "point-goal and image-goal counts (default 8,16)")
    parser.add_argument("--agent-set", action="append", default=[], metavar="NAME=VALUE",
                        help="one of the agent's settings by its flat name (mgnav.agent.FLAT_NAMES), e.g. "
                             "object_min_similarity=0.7; repeat for more. Stored in config.json: another value is "
                             "another run")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--backend", choices=BACKENDS, default="local")
    parser.add_argument("--ray-address", help="HOST:PORT of a Ray cluster (default: a local Ray)")
    parser.add_argument("--out", required=True, help="results folder; a rerun into it resumes")
    parser.add_argument("--cache", help="cache of tours, embeddings and graphs (default ~/.cache/mgnav)")
    parser.add_argument("--seed", type=int, default=0, help="seed of episode sampling and obstacles")
    parser.add_argument("--localization", choices=LOCALIZATION, default="visual",
                        help="visual: the agent localizes itself (retrieval + depth scan matching); start-pose: it is "
                             "told its start pose on the map, as map-based methods are")
    parser.add_argument("--goal-placement", choices=GOAL_PLACEMENT, default="auto",
                        help="depth: the goal image is placed on the scan map from its predicted depth and the last "
                             "leg is a point-goal hop when that succeeds, and a policy stop is checked against the "
                             "agent's own recent depth scans; local: only that check; view: depth, and on the last "
                             "hops the goal image is aligned against the agent's own RGB-D views, two agreeing "
                             "alignments sending it to where the goal image was taken; object: the goal image's "
                             "object is looked for in the agent's views on the last leg, which stops near it or walks "
                             "up to it; none: the image-goal policy drives the last leg, as in the paper; auto "
                             "(default): the task's choice (%s)"
                             % ", ".join(f"{t}: {g}" for t, g in AUTO_GOAL_PLACEMENT.items()))
    parser.add_argument("--max-steps", type=int, default=None,
                        help="episode step limit (default: the embodiment's, %d for the built-in robot)" % DEFAULT.max_steps)
    parser.add_argument("--embodiment", default="mgnav", metavar="NAME|FILE",
                        help="the robot: a preset (%s) or a JSON file of Embodiment fields; the world renders with "
                             "its camera and moves with its body and actions, the agent reads its frames "
                             "(default: mgnav, the built-in robot)" % ", ".join(PRESETS))
    parser.add_argument("--tour-robot", choices=TOUR_ROBOTS, default="evaluated",
                        help="who records each scene's tour, the memory's images: evaluated (default), the robot of "
                             "--embodiment with its own camera; builtin, the built-in robot (the same for mgnav)")
    parser.add_argument("--renderer", choices=RENDERERS, default=DEFAULT_RENDERER,
                        help="the world's renderer: rust (the rasterizer, default) or pybullet (TinyRenderer, the reference)")
    parser.add_argument("--simulator", choices=SIMULATORS, default="builtin",
                        help="builtin: the project's own world; habitat: habitat-sim (an official install, docs/habitat.md), "
                             "the same tour -> memory -> episodes flow on its scenes")
    parser.add_argument("--scene-dataset", metavar="FILE", help="habitat: the scene_dataset_config.json the scenes are in")
    parser.add_argument("--scene-map", metavar="NAME=SEED,...", default="",
                        help="habitat: scene names of --episodes-file (HM3D / MP3D) and the scene seeds they run as")
    parser.add_argument("--tour-points", type=int, default=12, help="habitat: navmesh waypoints of each scene's tour")
    parser.add_argument("--world", default="default", metavar="default|hard|FILE",
                        help="the world profile (docs/hard_world.md): default, the clean world; hard: LoCoBot "
                             "actuation noise with commanded-motion odometry, depth noise and holes, a segmenter that "
                             "invents, merges, splits and confuses, lighting and paint changed after the tour; or a "
                             "JSON file of a profile")
    parser.add_argument("--no-progress", action="store_true")


def _sample_counts(text: str) -> tuple[int, int]:
    """`K` (both modes) or `POINT,IMAGE` -> (point-goal K, image-goal K); the range is EvalConfig's check."""
    parts = text.split(",")
    try:
        counts = tuple(int(p) for p in parts)
    except ValueError:
        counts = ()
    if len(counts) not in (1, 2):
        raise argparse.ArgumentTypeError(f"{text!r}: expected K or POINT,IMAGE counts, e.g. 8 or 8,16")
    return counts * 2 if len(counts) == 1 else counts


def parse_agent_settings(items: list[str]) -> dict:
    """`NAME=VALUE` strings -> {name: value}; a value is read as JSON (0.7, 3, true) and else kept as text."""
    from mgnav.errors import ConfigError

    settings: dict = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise ConfigError(f"--agent-set {item!r}; expected NAME=VALUE, e.g. object_min_similarity=0.7")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        settings[name.strip()] = value
    return settings


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from mgnav.errors import ConfigError
    from mgnav.eval.config import EvalConfig, parse_seeds
    from mgnav.eval.runner import evaluate
    from mgnav.habitat.datasets import parse_scene_map

    if not 1 <= args.workers <= 1024:
        raise ConfigError(f"--workers must be within [1, 1024], got {args.workers}")
    if args.policy != "shipped" and not Path(args.policy).is_file():
        raise ConfigError(f"--policy {args.policy!r} is neither 'shipped' nor an existing checkpoint file")
    if args.depth_model != "shipped" and not Path(args.depth_model).exists():
        raise ConfigError(f"--depth-model {args.depth_model!r} is neither 'shipped' nor an existing run folder or weights file")
    check_goal_check(args.goal_check)
    if args.simulator == "habitat":  # before the results folder is made: one line naming what is missing
        from mgnav.habitat.evaluation import check_habitat_run

        check_habitat_run(args.scene_dataset, args.episodes_file)
    config = EvalConfig(
        task=args.task,
        episodes=args.episodes,
        scene_seeds=tuple(parse_seeds(args.scene_seeds)),
        obstacles=args.obstacles,
        variant=args.variant,
        spacing=args.spacing,
        radius=args.radius,
        encoder=args.encoder,
        policy=args.policy,
        depth_model=args.depth_model,
        goal_check=args.goal_check,
        denoise_steps=args.denoise_steps,
        policy_every=args.policy_every,
        policy_samples=args.policy_samples,
        seed=args.seed,
        episodes_file=args.episodes_file,
        max_steps=args.max_steps,
        localization=args.localization,
        goal_placement=args.goal_placement,
        embodiment=args.embodiment,
        renderer=args.renderer,
        simulator=args.simulator,
        scene_dataset=args.scene_dataset,
        scene_map=parse_scene_map(args.scene_map),
        tour_points=args.tour_points,
        world=args.world,
        tour_robot=args.tour_robot,
        agent=parse_agent_settings(args.agent_set),
    )
    summary = evaluate(config, args.out, workers=args.workers, backend=args.backend,
                       ray_address=args.ray_address, cache=args.cache, progress=not args.no_progress)
    shown = {k: summary[k] for k in ("episodes", "sr", "spl", "soft_spl", "distance_to_goal") if k in summary}
    print(json.dumps(shown))
    return 0

