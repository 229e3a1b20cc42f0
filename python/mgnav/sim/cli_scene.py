"""`mgnav scene`: generate a scene from a seed, write its JSON and optionally a top-down picture."""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2

from mgnav.io_utils import atomic_write_bytes

HELP = "generate a procedural apartment from an integer seed (JSON, optional top-down picture)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=int, required=True, help="scene seed (training 0-999, evaluation 1000+)")
    parser.add_argument("--out", type=Path, required=True, help="scene JSON to write")
    parser.add_argument("--picture", type=Path, default=None, help="also write a top-down PNG")
    parser.add_argument("--labels", action="store_true", help="write category names on the picture")


def write_png(path: Path, rgb) -> None:
    ok, data = cv2.imencode(".png", rgb[:, :, ::-1])
    if not ok:
        raise OSError(f"could not encode {path}")
    atomic_write_bytes(path, data.tobytes())


def run(args: argparse.Namespace) -> int:
    from mgnav.sim.generate import generate_scene
    from mgnav.sim.seeds import split_of
    from mgnav.sim.topdown import topdown_map

    scene = generate_scene(args.seed)
    scene.save(args.out)
    print(f"{scene.scene_id} ({split_of(scene.seed)} split): {len(scene.rooms)} rooms "
          f"({', '.join(r.type for r in scene.rooms)}), {len(scene.doors)} doors, {len(scene.objects)} objects -> {args.out}")
    if args.picture is not None:
        write_png(args.picture, topdown_map(scene, labels=args.labels, legend=True))
        print(f"top-down picture -> {args.picture}")
    return 0
