"""Times the agent over a few evaluation episodes: every `act()` (the full agent step, world excluded), every
policy call by mode, and the agent's own per-stage seconds. Prints one JSON object.

`mgnav bench agent` runs this file as a script with either checkout first on PYTHONPATH, so it uses only what
the old commit has too (`EpisodeWorker`, `plan_tasks`, `MGNavAgent.act`). `--reference` turns this checkout's
run-time shortcuts off instead (the policy's module path, the numpy seed scorer and ICP).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--task", default="instance-imagenav")
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--scene-seeds", default="1000-1001")
    parser.add_argument("--cache", required=True)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--reference", action="store_true")
    args = parser.parse_args()

    import torch

    torch.set_num_threads(args.threads)
    import mgnav
    from mgnav.agent import MGNavAgent
    from mgnav.eval.config import EvalConfig
    from mgnav.eval.tasks import plan_tasks
    from mgnav.eval.worker import EpisodeWorker

    lo, _, hi = args.scene_seeds.partition("-")
    seeds = tuple(range(int(lo), int(hi or lo) + 1))
    config = EvalConfig(task=args.task, episodes=args.episodes, scene_seeds=seeds)
    worker = EpisodeWorker(config, Path(args.cache))
    tasks = plan_tasks(config)
    for t in tasks:
        worker.prepare(t.scene_seed)
    policy = worker.policy
    if args.reference:
        from mgnav.scan_match import ScanLocalizer

        policy.runtime = "reference"
        ScanLocalizer.score_seeds = ScanLocalizer.score_seeds_numpy
        ScanLocalizer._icp = getattr(ScanLocalizer, "_icp_numpy", ScanLocalizer._icp)  # (an old checkout has one ICP)

    times: dict[str, list[float]] = {"step": [], "pointgoal": [], "imagegoal": []}
    actions: list[int] = []

    def timed(name, fn):
        def call(*a, **k):
            t0 = time.perf_counter()
            out = fn(*a, **k)
            times[name].append(time.perf_counter() - t0)
            return out
        return call

    policy.pointgoal = timed("pointgoal", policy.pointgoal)
    policy.imagegoal = timed("imagegoal", policy.imagegoal)
    act = MGNavAgent.act

    def act_timed(self, observation):
        t0 = time.perf_counter()
        a = act(self, observation)
        times["step"].append(time.perf_counter() - t0)
        actions.append(int(a))
        return a

    MGNavAgent.act = act_timed
    t0 = time.perf_counter()
    records = [worker.run(t.scene_seed, t.episode_index) for t in tasks]
    wall = time.perf_counter() - t0
    stages: dict[str, float] = {}
    for r in records:
        for k, v in r["time_s"].items():
            stages[k] = stages.get(k, 0.0) + v
    print(json.dumps({
        "code": str(Path(mgnav.__file__).resolve().parent),
        "reference": args.reference,
        "episodes": len(records),
        "wall_s": wall,
        "times": times,
        "stages_s": stages,
        "success": [r["success"] for r in records],
        "spl": [r["spl"] for r in records],
        "actions_sha": hashlib.sha256(json.dumps(actions).encode()).hexdigest()[:16],
    }))


if __name__ == "__main__":
    main()
