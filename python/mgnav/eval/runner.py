"""Runs an evaluation: schedules its episodes over a backend's workers (local processes or Ray actors), first
preparing each scene once (tour, embeddings, graph; cached on disk), and streams each finished episode into the
results folder, so a killed run loses only the episodes in flight and a rerun resumes where it stopped.

The layers, each importing only those below it: `runner` -> backends (`local_backend`, `ray_backend`) ->
`worker` (a process holding models and a prepared scene) -> `episode` (one episode, its record) ->
`mgnav.scene_setup`; `tasks` (what runs) and `results` (the folder) beside them."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

from mgnav.eval import worker
from mgnav.eval.config import EvalConfig
from mgnav.eval.local_backend import local_pool
from mgnav.eval.results import ResultsFolder
from mgnav.eval.tasks import EpisodeTask, plan_tasks
from mgnav.scene_setup import default_cache

__all__ = ["default_cache", "evaluate", "model_fingerprint", "plan_tasks"]


def model_fingerprint(config: EvalConfig) -> dict[str, str]:
    """Digests of the weights a run uses, so results of different checkpoints never share a folder."""
    import hashlib

    from mgnav.policy.navpolicy import DEFAULT_CHECKPOINT
    from mgnav.policy.vggt_loading import SHIPPED_DIR

    def digest(path) -> str:
        path = Path(path)
        files = sorted(path.rglob("*.safetensors")) if path.is_dir() else [path]
        h = hashlib.sha256()
        for f in files:
            h.update(f.read_bytes())
        return h.hexdigest()[:12]

    policy = DEFAULT_CHECKPOINT if config.policy == "shipped" else config.policy
    out = {"policy": digest(policy), "geometry": digest(SHIPPED_DIR)}
    if config.encoder == "compact":
        from mgnav.perception import SHIPPED_WEIGHTS

        out["encoder"] = digest(SHIPPED_WEIGHTS)
    if config.uses_depth:
        from mgnav.perception.depth import shipped_depth_path

        shipped = shipped_depth_path(config.robot.sensor_height)
        out["depth"] = digest(shipped if config.depth_model == "shipped" else config.depth_model)
    if config.goal_check != "none":
        from mgnav.perception.goal_check import SHIPPED_DIR as CHECK_DIR

        out["goal_check"] = digest(CHECK_DIR if config.goal_check == "shipped" else config.goal_check)
    return out


def evaluate(
    config: EvalConfig,
    out: str | Path,
    workers: int = 1,
    backend: str = "local",
    ray_address: str | None = None,
    cache: str | Path | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Runs the episodes of `config` not yet in `out`; returns the summary (also written to summary.json)."""
    folder = ResultsFolder.open(out, {**config.to_json(), "models": model_fingerprint(config)})
    cache = Path(cache) if cache else default_cache()
    tasks = [t for t in plan_tasks(config) if t.key not in folder.done]
    # One torch thread per worker: small models gain nothing from more, and oversubscribed cores make every
    # call ~10x slower (measured: 48 ms -> 0.3-2.8 s per policy call on a loaded 2-core box).
    threads = 1
    init_args = (config.to_json(), str(cache), threads)
    t0 = time.perf_counter()
    if tasks:
        if backend == "ray":
            from mgnav.eval.ray_backend import ray_pool

            pool = ray_pool(workers, init_args, ray_address)
        else:
            pool = local_pool(workers, init_args)
        with pool as mapper:
            _drive(mapper, tasks, folder, config, progress)
    if not tasks:  # nothing was left to run: the figures of the run that did the work stay on record
        return folder.write_summary(folder.last_run_figures())
    wall = time.perf_counter() - t0
    return folder.write_summary({"wall_s_this_run": wall, "episodes_this_run": len(tasks), "workers": workers,
                                 "backend": backend, "episodes_per_hour_this_run": 3600.0 * len(tasks) / wall})


def _drive(mapper, tasks: list[EpisodeTask], folder: ResultsFolder, config: EvalConfig, progress: bool) -> None:
    scenes = sorted({t.scene_seed for t in tasks})
    for _ in tqdm(mapper(worker.prepare, scenes), total=len(scenes), desc="preparing scenes", disable=not progress):
        pass
    bar = tqdm(total=len(tasks), desc=f"{config.task} {config.variant}", disable=not progress)
    for record in mapper(worker.run, tasks):
        folder.append(record)
        summary = folder.write_summary()
        bar.set_postfix(SR=f"{summary['sr']:.1f}", SPL=f"{summary['spl']:.1f}")
        bar.update(1)
    bar.close()
