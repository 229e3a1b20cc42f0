"""`mgnav compare A B`: paired differences of two results folders of `mgnav eval`."""

from __future__ import annotations

import argparse

HELP = "paired differences (B - A, with standard errors) of two results folders over their common episodes"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("a", help="results folder A (the reference)")
    parser.add_argument("b", help="results folder B")
    parser.add_argument("--out", help="also write the markdown to this file")


def run(args: argparse.Namespace) -> int:
    from mgnav.errors import ResultsError
    from mgnav.eval.compare import compare, render_comparison
    from mgnav.eval.tables import discover
    from mgnav.io_utils import atomic_write_text

    runs = []
    for path in (args.a, args.b):
        found = discover([path])
        if len(found) != 1:
            raise ResultsError(f"{path} holds {len(found)} results folders; name one of them")
        runs.append(found[0])
    text = render_comparison(compare(*runs), args.a, args.b)
    print(text)
    if args.out:
        atomic_write_text(args.out, text + "\n")
    return 0
