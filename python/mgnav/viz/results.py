"""Pictures and videos of a results folder written by `mgnav eval`."""

from __future__ import annotations

import json
from pathlib import Path

from tqdm import tqdm

from mgnav.errors import ResultsError
from mgnav.eval.results import CONFIG, EPISODES


def read_results(folder: str | Path) -> tuple[dict, list[dict]]:
    folder = Path(folder)
    if not (folder / CONFIG).exists():
        raise ResultsError(f"{folder} is not a results folder of `mgnav eval` (no {CONFIG})")
    config = json.loads((folder / CONFIG).read_text())
    path = folder / EPISODES
    records = [json.loads(l) for l in path.read_text().splitlines() if l.strip()] if path.exists() else []
    return config, records


def episode_pictures(folder: str | Path, cache: str | Path, out: str | Path | None = None, limit: int | None = None,
                     progress: bool = True) -> list[Path]:
    """One top-down PNG per episode (on the scene, with the graph the agent used) under `out`."""
    from mgnav.memory import SceneMemory
    from mgnav.sim import generate_scene
    from mgnav.viz.episode_picture import write_episode_picture

    folder, cache = Path(folder), Path(cache)
    _, records = read_results(folder)
    out = Path(out) if out else folder / "pictures"
    written, memories = [], {}
    for rec in tqdm(records[:limit], desc="episode pictures", disable=not progress):
        key = rec.get("memory")
        if key and key not in memories:
            memories[key] = SceneMemory.load(cache / key) if (cache / key / "graph.smg").exists() else None
        seed = int(rec["scene_id"].rsplit("_", 1)[-1])
        path = out / f"{rec['scene_id']}_{rec['episode_id']}.png"
        write_episode_picture(path, rec, memories.get(key), generate_scene(seed))
        written.append(path)
    return written


def episode_video(folder: str | Path, scene_id: str, episode_id: str, cache: str | Path, out: str | Path) -> Path:
    """Re-runs one finished episode (runs are deterministic) with a recorder and writes its MP4."""
    from mgnav.eval.config import EvalConfig
    from mgnav.eval.worker import EpisodeWorker
    from mgnav.viz.video import EpisodeRecorder

    config_json, records = read_results(folder)
    if not any(r["scene_id"] == scene_id and r["episode_id"] == episode_id for r in records):
        raise ResultsError(f"{folder} has no finished episode {scene_id}:{episode_id}")
    config = EvalConfig.from_json(config_json)
    worker = EpisodeWorker(config, Path(cache))
    seed = int(scene_id.rsplit("_", 1)[-1])
    index = next(i for i, e in enumerate(worker.scene(seed).episodes) if e.episode_id == episode_id)
    recorder = EpisodeRecorder("imagegoal" if config.task == "imagenav" else "instance_imagegoal")
    worker.run(seed, index, recorder=recorder)
    return recorder.write(out)
