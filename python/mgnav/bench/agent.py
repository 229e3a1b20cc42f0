"""`mgnav bench agent`: the agent's step over the same evaluation episodes with the old code and the new, back
to back in one run: the policy call by mode and the full agent step (`act()`, world excluded), p50 / p90, and
their ratio; also whether both drove the same action sequence.

The old code is another checkout's `python/` folder (`--baseline`, e.g. the commit before the speed work) run
in its own process; without it, this checkout with its run-time shortcuts off (`agent_steps --reference`).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from mgnav.bench import add_common_arguments
from mgnav.errors import ConfigError

HELP = "agent step and policy call (p50/p90 ms), old code vs new on the same episodes"
SCRIPT = Path(__file__).with_name("agent_steps.py")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    parser.add_argument("--task", default="instance-imagenav", choices=("imagenav", "instance-imagenav"))
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--scene-seeds", default="1000-1001")
    parser.add_argument("--baseline", default=None, help="python/ folder of the old checkout (default: this "
                        "checkout with its run-time shortcuts off)")
    parser.add_argument("--cache", default=None, help="tours and memories (default: MGNAV_CACHE or ~/.cache/mgnav)")
    parser.add_argument("--baseline-cache", default=None, help="the old code's cache (default: --cache)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (evaluation workers use 1)")


def _measure(python_path: str | None, cache: str, args: argparse.Namespace, reference: bool) -> dict:
    env = dict(os.environ)
    if python_path is not None:
        env["PYTHONPATH"] = python_path
    cmd = [sys.executable, str(SCRIPT), "--task", args.task, "--episodes", str(args.episodes),
           "--scene-seeds", args.scene_seeds, "--cache", cache, "--threads", str(args.threads)]
    if reference:
        cmd.append("--reference")
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise ConfigError(f"the agent timing run failed ({' '.join(cmd)}):\n{done.stderr.strip()[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _pct(values: list[float]) -> tuple[float, float]:
    if not values:
        return float("nan"), float("nan")
    a = np.asarray(values) * 1e3
    return float(np.percentile(a, 50)), float(np.percentile(a, 90))


def run(args: argparse.Namespace) -> int:
    from mgnav.scene_setup import default_cache

    if args.baseline is not None and not (Path(args.baseline) / "mgnav" / "__init__.py").is_file():
        raise ConfigError(f"--baseline {args.baseline!r} is not a checkout's python/ folder (no mgnav/__init__.py)")
    if args.quick:
        args.episodes = min(args.episodes, 2)
    cache = args.cache or os.environ.get("MGNAV_CACHE") or str(default_cache())
    ours_path = str(Path(__file__).resolve().parents[2])
    old = _measure(args.baseline or ours_path, args.baseline_cache or cache, args, reference=args.baseline is None)
    new = _measure(ours_path, cache, args, reference=False)
    rows = []
    for name, label in (("pointgoal", "policy call, point-goal"), ("imagegoal", "policy call, image-goal"),
                        ("step", "agent step (act)")):
        o, n = _pct(old["times"][name]), _pct(new["times"][name])
        rows.append({"case": label, "calls": (len(old["times"][name]), len(new["times"][name])),
                     "old_p50_ms": o[0], "old_p90_ms": o[1], "new_p50_ms": n[0], "new_p90_ms": n[1],
                     "ratio_p50": o[0] / n[0] if n[0] > 0 else None})
    same = old["actions_sha"] == new["actions_sha"]
    summary = {"old": old["code"] + (" (reference)" if old["reference"] else ""), "new": new["code"],
               "episodes": new["episodes"], "task": args.task, "same_actions": same,
               "wall_s": (old["wall_s"], new["wall_s"]), "load_avg": os.getloadavg(), "rows": rows,
               "stages_s": {"old": old["stages_s"], "new": new["stages_s"]}}
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"{args.task}, {summary['episodes']} episodes, scenes {args.scene_seeds}, {args.threads} torch thread(s); "
          f"load average {' '.join(f'{v:.1f}' for v in summary['load_avg'])}")
    print(f"old: {summary['old']}\nnew: {summary['new']}")
    print("| case | calls old/new | old p50 | old p90 | new p50 | new p90 | ratio (p50) |")
    print("|---|---|---|---|---|---|---|")
    def ms(v: float) -> str:
        return "-" if np.isnan(v) else f"{v:.1f} ms"

    for r in rows:
        ratio = "-" if r["ratio_p50"] is None or np.isnan(r["ratio_p50"]) else f"{r['ratio_p50']:.2f}x"
        print(f"| {r['case']} | {r['calls'][0]}/{r['calls'][1]} | {ms(r['old_p50_ms'])} | {ms(r['old_p90_ms'])} "
              f"| {ms(r['new_p50_ms'])} | {ms(r['new_p90_ms'])} | {ratio} |")
    print(f"episode wall (agent + world): old {old['wall_s']:.1f} s, new {new['wall_s']:.1f} s "
          f"({old['wall_s'] / new['wall_s']:.2f}x); same action sequences: {'yes' if same else 'no'}")
    for side in ("old", "new"):
        st = summary["stages_s"][side]
        print(f"stages {side}: " + ", ".join(f"{k} {v:.1f} s" for k, v in sorted(st.items(), key=lambda kv: -kv[1])))
    return 0
