"""The `mgnav` command.

Every subcommand lives in its own module, which defines `HELP` (one line), `add_arguments(parser)` and
`run(args) -> int | None`. This file only wires them together and turns MG-Nav errors into a one-line message
with a non-zero exit. A module that is not importable because it does not exist yet is skipped.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from types import ModuleType

COMMANDS: dict[str, str] = {
    "demo": "mgnav.cli_demo",
    "scene": "mgnav.sim.cli_scene",
    "tour": "mgnav.sim.cli_tour",
    "episodes": "mgnav.sim.cli_episodes",
    "build": "mgnav.cli_build",
    "localize": "mgnav.cli_localize",
    "eval": "mgnav.eval.cli_eval",
    "table": "mgnav.eval.cli_table",
    "compare": "mgnav.eval.cli_compare",
    "viz": "mgnav.viz.cli_viz",
    "recall": "mgnav.lab.cli_recall",
    "policy-eval": "mgnav.lab.cli_policy_eval",
    "export": "mgnav.habitat.cli_export",
    "serve": "mgnav.serve.cli",
}

# Commands with sub-commands: `mgnav train encoder`, `mgnav bench core`, ...
GROUPS: dict[str, tuple[str, dict[str, str]]] = {
    "train": (
        "train the compact models of the embedded default",
        {
            "encoder": "mgnav.lab.train_encoder",
            "geometry": "mgnav.lab.train_geometry",
            "depth": "mgnav.lab.train_depth",
            "goal-check": "mgnav.lab.train_goal_check",
            "policy": "mgnav.lab.train_policy",
        },
    ),
    "bench": (
        "speed benchmarks, each against its baseline measured in the same run",
        {
            "core": "mgnav.bench.core",
            "sim": "mgnav.bench.sim",
            "perception": "mgnav.bench.perception",
            "policy": "mgnav.bench.policy",
            "agent": "mgnav.bench.agent",
        },
    ),
}


def _load(name: str) -> ModuleType | None:
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name is not None and name.startswith(exc.name):  # the command module itself is absent
            return None
        raise


def _add(sub: argparse._SubParsersAction, command: str, module: ModuleType, path: str) -> None:
    parser = sub.add_parser(command, help=module.HELP, description=module.HELP)
    module.add_arguments(parser)
    parser.set_defaults(func=module.run, command_path=path)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mgnav",
        description="MG-Nav: dual-scale visual navigation with a Sparse Spatial Memory Graph.",
    )
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for command, name in COMMANDS.items():
        module = _load(name)
        if module is not None:
            _add(sub, command, module, command)
    for group, (help_text, members) in GROUPS.items():
        modules = {m: _load(n) for m, n in members.items()}
        modules = {m: mod for m, mod in modules.items() if mod is not None}
        if not modules:
            continue
        group_parser = sub.add_parser(group, help=help_text, description=help_text)
        group_sub = group_parser.add_subparsers(dest="member", metavar="WHAT", required=True)
        for member, module in modules.items():
            _add(group_sub, member, module, f"{group} {member}")
    return parser


def _version() -> str:
    from mgnav import __version__

    return f"mgnav {__version__}"


def main(argv: list[str] | None = None) -> int:
    from mgnav.errors import MGNavError

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except MGNavError as exc:
        print(f"mgnav {args.command_path}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"mgnav {args.command_path}: interrupted; finished work is kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
