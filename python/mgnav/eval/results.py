"""A resumable results folder: `config.json`, `episodes.jsonl` (one line per finished episode) and
`summary.json`.

Crash safety: each record is one line written with a single `write` and fsynced before the next episode is
reported, so a `kill -9` can at worst leave one torn last line; `ResultsFolder.open` drops it (and truncates
the file back to the last whole line) before appending. The summary is rewritten atomically.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mgnav.errors import ResultsError
from mgnav.io_utils import atomic_write_json

EPISODES = "episodes.jsonl"
SUMMARY = "summary.json"
CONFIG = "config.json"
# Keys a rerun may change without making a different experiment: asking for more episodes extends the run.
GROWABLE = frozenset({"episodes"})
# Summary keys that describe one invocation of the runner rather than the episodes.
RUN_KEYS = ("wall_s_this_run", "episodes_this_run", "workers", "backend", "episodes_per_hour_this_run")


def episode_key(record: dict[str, Any]) -> tuple[str, str]:
    return (str(record["scene_id"]), str(record["episode_id"]))


@dataclass
class ResultsFolder:
    root: Path
    config: dict[str, Any]
    records: list[dict[str, Any]] = field(default_factory=list)

    @classmethod
    def open(cls, root: str | os.PathLike, config: dict[str, Any]) -> ResultsFolder:
        """Opens (or creates) a folder for `config`; refuses a folder written with another configuration."""
        root = Path(root)
        root.mkdir(parents=True, exist_ok=True)
        config_path = root / CONFIG
        if config_path.exists():
            try:
                old = json.loads(config_path.read_text())
            except json.JSONDecodeError as exc:
                raise ResultsError(f"{config_path} is not valid JSON: {exc}") from None
            diff = {k: (old.get(k), config.get(k)) for k in set(old) | set(config)
                    if old.get(k) != config.get(k) and k not in GROWABLE}
            if diff:
                shown = ", ".join(f"{k}: folder has {a!r}, this run has {b!r}" for k, (a, b) in sorted(diff.items()))
                raise ResultsError(
                    f"{root} holds results of another configuration ({shown}); use another --out to keep them apart"
                )
            if old != config:  # only the episode count changed: the run grows (or is read back) in place
                atomic_write_json(config_path, config)
        else:
            atomic_write_json(config_path, config)
        folder = cls(root, config)
        folder.records = folder._read_and_repair()
        return folder

    def _read_and_repair(self) -> list[dict[str, Any]]:
        path = self.root / EPISODES
        if not path.exists():
            return []
        data = path.read_bytes()
        records, good_end, seen = [], 0, set()
        for line in data.splitlines(keepends=True):
            if not line.endswith(b"\n"):
                break  # torn last line of a killed run
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                break
            key = episode_key(rec)
            if key not in seen:
                seen.add(key)
                records.append(rec)
            good_end += len(line)
        if good_end != len(data):
            with open(path, "rb+") as fh:
                fh.truncate(good_end)
                os.fsync(fh.fileno())
        return records

    @property
    def done(self) -> set[tuple[str, str]]:
        return {episode_key(r) for r in self.records}

    def append(self, record: dict[str, Any]) -> None:
        """Adds one finished episode durably; a key that is already there is ignored (never duplicated)."""
        if episode_key(record) in self.done:
            return
        line = (json.dumps(record, sort_keys=True) + "\n").encode()
        fd = os.open(self.root / EPISODES, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line)
            os.fsync(fd)
        finally:
            os.close(fd)
        self.records.append(record)

    def last_run_figures(self) -> dict[str, Any]:
        """The throughput keys of the summary on disk (empty when there is none)."""
        try:
            old = json.loads((self.root / SUMMARY).read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return {}
        return {k: old[k] for k in RUN_KEYS if k in old}

    def write_summary(self, extra: dict[str, Any] | None = None) -> dict[str, Any]:
        summary = {**summarize(self.records), **(extra or {}), "config": self.config}
        atomic_write_json(self.root / SUMMARY, summary)
        return summary


def summarize(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Means over episodes, rates in percent as the paper's tables."""
    n = len(records)
    if n == 0:
        return {"episodes": 0, "sr": 0.0, "spl": 0.0, "soft_spl": 0.0}

    def mean(key: str) -> float:
        return sum(float(r.get(key, 0.0)) for r in records) / n

    out = {
        "episodes": n,
        "sr": 100.0 * mean("success"),
        "spl": 100.0 * mean("spl"),
        "soft_spl": 100.0 * mean("soft_spl"),
        "distance_to_goal": mean("distance_to_goal"),
        "steps": mean("steps"),
        "collisions": mean("collisions"),
        "path_length": mean("path_length"),
    }
    timing_keys = sorted({k for r in records for k in r.get("time_s", {})})
    out["time_s_per_episode"] = {k: sum(r.get("time_s", {}).get(k, 0.0) for r in records) / n for k in timing_keys}
    return out
