"""The `mgnav` command. Each area of the project contributes its subcommands through an `add_commands`
function, so this file only wires them together and turns MG-Nav errors into a one-line message."""

from __future__ import annotations

import argparse
import importlib
import sys

# Modules that define `add_commands(subparsers)`; each registers its subcommands with a `func` default.
COMMAND_MODULES = (
    "mgnav.sim.commands",       # scene, tour, episodes
    "mgnav.smg_commands",       # build, localize
    "mgnav.train_commands",     # train encoder | geometry | policy
    "mgnav.eval.commands",      # eval, table
    "mgnav.bench",              # bench core | sim | perception | policy
    "mgnav.viz.commands",       # viz, demo
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mgnav",
        description="MG-Nav: dual-scale visual navigation with a Sparse Spatial Memory Graph.",
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:  # a real missing dependency inside the module: surface it
                raise
            continue
        module.add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from mgnav.errors import MGNavError

    parser = build_parser()
    args = parser.parse_args(argv)
    if args.version:
        from mgnav import __version__

        print(__version__)
        return 0
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except MGNavError as exc:
        print(f"mgnav {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"mgnav {args.command}: interrupted; finished work is kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
