"""Pictures and videos of a results folder written by `mgnav eval`."""

from __future__ import annotations

import json
import re
from pathlib import Path

from tqdm import tqdm

from mgnav.errors import ResultsError
from mgnav.eval.results import CONFIG, read_records

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def read_results(folder: str | Path) -> tuple[dict, list[dict]]:
    """config.json and the finished records (a folder being written: its torn last line is skipped)."""
    folder = Path(folder)
    if not (folder / CONFIG).is_file():
        raise ResultsError(f"{folder} is not a results folder of `mgnav eval` (no {CONFIG})")
    try:
        config = json.loads((folder / CONFIG).read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ResultsError(f"{folder / CONFIG} is not valid JSON: {exc}") from None
    return config, read_records(folder)


def safe_name(*parts: object) -> str:
    """A file name made of ids from a results or episodes file: only letters, digits, '.', '_' and '-', so an
    id such as '../../x' can never name a path outside the output folder."""
    name = "_".join(_UNSAFE.sub("-", str(p)) for p in parts).strip(".")
    if not name or len(name) > 200:
        raise ResultsError(f"ids {parts!r} do not make a usable file name")
    return name


def inside(base: Path, relative: str, what: str) -> Path:
    """`base / relative`, refused when `relative` is absolute or leaves `base` (a record's value is data)."""
    if not isinstance(relative, str) or not relative or Path(relative).is_absolute():
        raise ResultsError(f"{what} {relative!r} is not a relative path inside {base}")
    path = (base / relative).resolve()
    if not path.is_relative_to(base.resolve()):
        raise ResultsError(f"{what} {relative!r} points outside {base}")
    return path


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
            mdir = inside(cache, key, "the record's memory")
            memories[key] = SceneMemory.load(mdir) if (mdir / "graph.smg").exists() else None
        seed = scene_seed(rec["scene_id"])
        path = out / f"{safe_name(rec['scene_id'], rec['episode_id'])}.png"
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
    seed = scene_seed(scene_id)
    index = next((i for i, e in enumerate(worker.scene(seed).episodes) if e.episode_id == episode_id), None)
    if index is None:
        raise ResultsError(f"episode {scene_id}:{episode_id} is in {folder} but not among the episodes its "
                           "configuration makes (was --episodes-file changed?)")
    recorder = EpisodeRecorder("imagegoal" if config.task == "imagenav" else "instance_imagegoal")
    worker.run(seed, index, recorder=recorder)
    return recorder.write(out)


def scene_seed(scene_id: str) -> int:
    """The seed of a built-in scene id (`mgnav_01000` -> 1000)."""
    head, _, tail = str(scene_id).rpartition("_")
    if not head or not tail.isdigit():
        raise ResultsError(f"scene id {scene_id!r} is not a built-in scene (mgnav_SEED)")
    return int(tail)
