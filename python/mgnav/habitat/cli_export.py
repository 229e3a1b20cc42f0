"""`mgnav export habitat SCENE_SEED --out DIR`: a built-in scene as a habitat-sim scene dataset."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

HELP = "export a built-in scene for other simulators (habitat: a habitat-sim scene dataset with episodes)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="target", metavar="TARGET", required=True)
    hab = sub.add_parser("habitat", help="stage .glb, object .glb with semantic ids, scene dataset / stage / object / "
                                         "scene instance configs, semantic map, episodes in habitat-lab's layouts")
    hab.add_argument("scene_seed", type=int, help="built-in scene seed, e.g. 1000")
    hab.add_argument("--out", type=Path, required=True, help="output folder (habitat: data/scene_datasets/mgnav)")
    hab.add_argument("--episodes", type=int, default=10, help="episodes per task written beside the scene (default 10; 0: none)")
    hab.add_argument("--seed", type=int, default=0, help="episode sampling seed")
    hab.add_argument("--check", action="store_true",
                     help="rasterise the exported geometry and compare its free space with the built-in scene's")


def run(args: argparse.Namespace) -> int:
    from mgnav.habitat.export import export_habitat, free_space_agreement

    summary = export_habitat(args.scene_seed, args.out, episodes=args.episodes, episode_seed=args.seed, progress=False)
    print(json.dumps(summary))
    if args.check:
        agreement = free_space_agreement(args.out, args.scene_seed)
        print(json.dumps({"free_space": agreement}))
    return 0
