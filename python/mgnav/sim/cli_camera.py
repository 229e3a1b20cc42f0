"""The robot and camera flags shared by the commands that render the world (`mgnav tour`, `mgnav episodes`)."""

from __future__ import annotations

import argparse

from mgnav.embodiment import DEFAULT, PRESETS, Embodiment


def add_camera_arguments(parser: argparse.ArgumentParser, what: str) -> None:
    """--embodiment, --resolution and --hfov; `what` names the camera they set in the help text."""
    parser.add_argument("--resolution", type=int, default=None,
                        help=f"{what} side in pixels (default: the embodiment's camera, {DEFAULT.rgb_width} for the built-in robot)")
    parser.add_argument("--hfov", type=float, default=None,
                        help=f"{what} horizontal field of view in degrees (default: the embodiment's, "
                             f"{DEFAULT.rgb_hfov:g} for the built-in robot)")
    parser.add_argument("--embodiment", default=None, metavar="NAME|FILE",
                        help=f"the robot: a preset ({', '.join(PRESETS)}) or a JSON file of Embodiment fields: its "
                             "cameras, camera height and body (navigable space); --resolution / --hfov then override its camera")


def embodiment_from_args(args: argparse.Namespace) -> Embodiment:
    return Embodiment.resolve(args.embodiment) if args.embodiment else DEFAULT
