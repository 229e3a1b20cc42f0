"""Runs an evaluation: prepares each scene once (tour, embeddings, graph; cached on disk), then runs the
episodes on a pool of workers (local processes or Ray) and streams each finished episode into the results
folder, so a killed run loses only the episodes in flight and a rerun resumes where it stopped."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from mgnav.eval.config import EvalConfig
from mgnav.eval.results import ResultsFolder


@dataclass(frozen=True)
class EpisodeTask:
    scene_seed: int
    episode_index: int
    episode_id: str | None = None  # the id an --episodes-file gives this episode (its record's key)

    @property
    def key(self) -> tuple[str, str]:
        from mgnav.eval.episode import scene_id, episode_id

        return (scene_id(self.scene_seed), self.episode_id or episode_id(self.episode_index))


def plan_tasks(config: EvalConfig) -> list[EpisodeTask]:
    """`config.episodes` episodes spread evenly over the scenes (the first scenes take the remainder)."""
    seeds = list(config.scene_seeds)
    per, extra = divmod(config.episodes, len(seeds))
    tasks = []
    file_ids = _file_episode_ids(config)
    for i, seed in enumerate(seeds):
        ids = file_ids.get(seed, [])
        tasks += [EpisodeTask(seed, k, ids[k] if k < len(ids) else None) for k in range(per + (1 if i < extra else 0))]
    return tasks


def _file_episode_ids(config: EvalConfig) -> dict[int, list[str]]:
    """Scene seed -> the ids of its episodes in --episodes-file, in the order the worker indexes them."""
    if not config.episodes_file:
        return {}
    from mgnav.eval.episode import scene_id
    from mgnav.sim import load_episodes

    by_scene: dict[str, list[str]] = {}
    for e in load_episodes(config.episodes_file):
        by_scene.setdefault(e.scene_id, []).append(e.episode_id)
    return {seed: by_scene.get(scene_id(seed), []) for seed in config.scene_seeds}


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
        from mgnav.perception.depth import SHIPPED_DIR as DEPTH_DIR

        out["depth"] = digest(DEPTH_DIR)
    return out


def default_cache() -> Path:
    return Path(os.environ.get("MGNAV_CACHE", Path.home() / ".cache" / "mgnav"))


# Worker side ------------------------------------------------------------------------------------------
_WORKER: dict[str, Any] = {}


def _worker_init(config_json: dict, cache: str, threads: int) -> None:
    if _WORKER.get("args") == (config_json, cache, threads):
        return  # in-process runs call this once per phase
    import torch

    torch.set_num_threads(max(1, threads))
    from mgnav.eval.episode import EpisodeWorker

    config = EvalConfig.from_json(config_json)
    _WORKER["worker"] = EpisodeWorker(config, Path(cache))
    _WORKER["args"] = (config_json, cache, threads)


def _prepare(seed: int) -> int:
    _WORKER["worker"].prepare(seed)
    return seed


def _run(task: EpisodeTask) -> dict[str, Any]:
    return _WORKER["worker"].run(task.scene_seed, task.episode_index)


@contextmanager
def _local_pool(workers: int, init_args: tuple) -> Iterator[Callable[[Callable, list], Iterator]]:
    """A `map(fn, items)` over `workers` processes that keep their models and scenes between items."""
    if workers <= 1:
        _worker_init(*init_args)
        yield lambda fn, items: map(fn, items)
        return
    import multiprocessing as mp

    ctx = mp.get_context("spawn")  # torch and pybullet are not fork-safe
    with ctx.Pool(workers, initializer=_worker_init, initargs=init_args) as pool:
        yield lambda fn, items: pool.imap_unordered(fn, items, chunksize=1)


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
            pool = _local_pool(workers, init_args)
        with pool as mapper:
            _drive(mapper, tasks, folder, config, progress)
    if not tasks:  # nothing was left to run: the figures of the run that did the work stay on record
        return folder.write_summary(folder.last_run_figures())
    wall = time.perf_counter() - t0
    return folder.write_summary({"wall_s_this_run": wall, "episodes_this_run": len(tasks), "workers": workers,
                                 "backend": backend, "episodes_per_hour_this_run": 3600.0 * len(tasks) / wall})


def _drive(mapper, tasks: list[EpisodeTask], folder: ResultsFolder, config: EvalConfig, progress: bool) -> None:
    scenes = sorted({t.scene_seed for t in tasks})
    for _ in tqdm(mapper(_prepare, scenes), total=len(scenes), desc="preparing scenes", disable=not progress):
        pass
    bar = tqdm(total=len(tasks), desc=f"{config.task} {config.variant}", disable=not progress)
    for record in mapper(_run, tasks):
        folder.append(record)
        summary = folder.write_summary()
        bar.set_postfix(SR=f"{summary['sr']:.1f}", SPL=f"{summary['spl']:.1f}")
        bar.update(1)
    bar.close()
