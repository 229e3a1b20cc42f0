"""`mgnav tour`: record a posed demonstration tour of a scene into a folder."""

from __future__ import annotations

import argparse
from pathlib import Path

from mgnav.sim.cli_camera import add_camera_arguments, embodiment_from_args
from mgnav.sim.raster import DEFAULT_RENDERER, RENDERERS

HELP = "record a posed tour (every room, looking around at stops) of a scene into a folder"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--scene-seed", type=int, help="generate the scene from this seed")
    src.add_argument("--scene", type=Path, help="or load it from a scene JSON")
    parser.add_argument("--out", type=Path, required=True, help="tour folder to write (replaced atomically)")
    add_camera_arguments(parser, "image")
    parser.add_argument("--step", type=float, default=0.25, help="metres between frames while walking")
    parser.add_argument("--look-around", type=int, default=12, help="views per stop")
    parser.add_argument("--renderer", choices=RENDERERS, default=DEFAULT_RENDERER,
                        help="rust (the rasterizer, default) or pybullet (TinyRenderer, the reference)")
    parser.add_argument("--picture", type=Path, default=None, help="also write a top-down map of the tour with a strip of its views")


def run(args: argparse.Namespace) -> int:
    from mgnav.sim.generate import generate_scene
    from mgnav.sim.scene import Scene
    from mgnav.sim.tour import TourConfig, record_tour
    from mgnav.sim.world import World

    scene = Scene.load(args.scene) if args.scene is not None else generate_scene(args.scene_seed)
    config = TourConfig(step=args.step, look_around=args.look_around)
    robot = embodiment_from_args(args)
    with World(scene, resolution=args.resolution, hfov=args.hfov, embodiment=robot, renderer=args.renderer) as world:
        tour = record_tour(world, args.out, config)
    if args.picture is not None:
        from mgnav.sim.cli_scene import write_png
        from mgnav.sim.topdown import tour_picture

        write_png(args.picture, tour_picture(scene, tour))
        print(f"tour picture -> {args.picture}")
    rooms = sorted({int(r) for r in tour.rooms if r >= 0})
    print(f"{scene.scene_id}: {len(tour)} frames through {len(rooms)}/{len(scene.rooms)} rooms -> {args.out}")
    return 0
