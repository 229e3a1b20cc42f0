"""`mgnav episodes`: generate an ImageNav or InstanceImageNav episode set on a range of scenes."""

from __future__ import annotations

import argparse
import math
from collections import Counter
from pathlib import Path

from mgnav.sim.cli_camera import add_camera_arguments, embodiment_from_args

HELP = "generate ImageNav / InstanceImageNav episodes (the project's or habitat-lab's JSON layout) on a range of scene seeds"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", required=True, help="imagenav or instance-imagenav")
    parser.add_argument("--scene-seeds", required=True, help="e.g. 1000-1009 (evaluation) or 0-99 (training)")
    parser.add_argument("--episodes", type=int, required=True, help="total number of episodes, spread over the scenes")
    parser.add_argument("--out", type=Path, required=True, help="episode file (.json or .json.gz)")
    parser.add_argument("--seed", type=int, default=0, help="sampling seed (default 0)")
    add_camera_arguments(parser, "goal image")
    parser.add_argument("--format", choices=("mgnav", "habitat"), default="mgnav",
                        help="mgnav: the project's layout (default); habitat: habitat-lab's PointNav-v1 (ImageNav) or "
                             "InstanceImageNav-v1 dataset, scene_id paths of `mgnav export habitat`")


def run(args: argparse.Namespace) -> int:
    from mgnav.errors import ConfigError
    from mgnav.sim.episodes import check_task, generate_episodes, save_episodes
    from mgnav.sim.generate import generate_scene
    from mgnav.sim.seeds import parse_seeds, split_of
    from mgnav.sim.world import World

    task = check_task(args.task)
    seeds = parse_seeds(args.scene_seeds)
    if args.episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {args.episodes}")
    splits = {split_of(s) for s in seeds}
    if len(splits) > 1:
        raise ConfigError(f"scene seeds {args.scene_seeds} mix training (0-999) and evaluation (1000+) scenes")
    per_scene = math.ceil(args.episodes / len(seeds))
    robot = embodiment_from_args(args)
    episodes = []
    for seed in seeds:
        with World(generate_scene(seed), resolution=args.resolution, hfov=args.hfov, embodiment=robot) as world:
            episodes += generate_episodes(task, [world], per_scene, seed=args.seed, progress=len(seeds) == 1)
        print(f"scene {seed}: {len(episodes)} episodes so far", flush=True)
    episodes = episodes[: args.episodes]
    for i, ep in enumerate(episodes):
        ep.episode_id = str(i)
    if args.format == "habitat":
        from mgnav.habitat.datasets import save_habitat_episodes

        layout = save_habitat_episodes(args.out, episodes)
        print(f"habitat-lab {layout} layout")
    else:
        save_episodes(args.out, episodes)
    bins = Counter(e.difficulty for e in episodes)
    print(f"{len(episodes)} {task} episodes on {len(seeds)} {splits.pop()} scenes "
          f"({', '.join(f'{k} {v}' for k, v in sorted(bins.items()))}) -> {args.out}")
    return 0
