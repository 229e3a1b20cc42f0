"""`mgnav table`: the paper's tables (main, ablations, dynamic obstacles) and the goal-placement comparison as
markdown from results folders."""

from __future__ import annotations

import argparse

HELP = "print the paper's tables as markdown from results folders of `mgnav eval`"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("results", nargs="+", help="results folders, or folders that contain them")
    parser.add_argument("--tables", default="main,ablation,obstacles,placement",
                        help="comma-separated subset of main, ablation, obstacles, placement (default: all)")
    parser.add_argument("--out", help="also write the markdown to this file")


def run(args: argparse.Namespace) -> int:
    from mgnav.errors import ConfigError
    from mgnav.eval.tables import TABLES, discover, render
    from mgnav.io_utils import atomic_write_text

    which = [t.strip() for t in args.tables.split(",") if t.strip()]
    unknown = [t for t in which if t not in TABLES]
    if unknown:
        raise ConfigError(f"unknown table(s) {unknown}; expected a subset of {', '.join(TABLES)}")
    text = render(discover(args.results), which)
    print(text)
    if args.out:
        atomic_write_text(args.out, text)
    return 0
