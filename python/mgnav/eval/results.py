"""A resumable results folder: `config.json`, `episodes.jsonl` (one line per finished episode) and
`summary.json`.

Crash safety: each record is one line written with a single `write` and fsynced before the next episode is
reported, so a `kill -9` can at worst leave one torn last line; `ResultsFolder.open` cuts it off before
appending. A line that does not parse anywhere else (disk damage, a hand edit) is never silently dropped: it is
moved into `episodes.bad.jsonl` with a warning and the records after it are kept. The summary is rewritten
atomically. A writer holds an exclusive lock on `.lock` (flock: the OS releases it when the holder dies), so
two runs never write into one folder; readers (`mgnav table`, `viz`) take no lock and skip a torn last line.
"""

from __future__ import annotations

import fcntl
import json
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mgnav.errors import ResultsError
from mgnav import faults
from mgnav.faults import point
from mgnav.io_utils import atomic_write_bytes, atomic_write_json, clean_stale_temps

EPISODES = "episodes.jsonl"
QUARANTINE = "episodes.bad.jsonl"
LOCK = ".lock"
SUMMARY = "summary.json"
CONFIG = "config.json"
# Keys a rerun may change without making a different experiment: asking for more episodes extends the run.
GROWABLE = frozenset({"episodes"})
# Summary keys that describe one invocation of the runner rather than the episodes.
RUN_KEYS = ("wall_s_this_run", "episodes_this_run", "workers", "backend", "episodes_per_hour_this_run")


class ResultsWarning(UserWarning):
    """A results folder held lines that are not records (they are kept aside, never deleted)."""


def episode_key(record: dict[str, Any]) -> tuple[str, str]:
    return (str(record["scene_id"]), str(record["episode_id"]))


def _parse_line(line: bytes) -> dict[str, Any] | None:
    """The record of one whole line, or None when it is not a record (garbage, another JSON value)."""
    try:
        rec = json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None
    if not isinstance(rec, dict) or not isinstance(rec.get("scene_id"), str) or \
            not isinstance(rec.get("episode_id"), (str, int)):
        return None
    return rec


def _lines(data: bytes) -> tuple[list[bytes], bytes]:
    """Whole lines (with their b"\\n") and the torn rest after the last newline."""
    parts = data.split(b"\n")
    return [p + b"\n" for p in parts[:-1]], parts[-1]


def split_lines(data: bytes) -> tuple[list[dict[str, Any]], list[int], bytes]:
    """`episodes.jsonl` bytes -> (records, 1-based numbers of bad whole lines, torn last line or b"").
    Duplicate keys keep the first record."""
    records, bad, seen = [], [], set()
    lines, torn = _lines(data)
    for lineno, line in enumerate(lines, 1):
        if not line.strip():
            continue
        rec = _parse_line(line)
        if rec is None:
            bad.append(lineno)
            continue
        key = episode_key(rec)
        if key not in seen:
            seen.add(key)
            records.append(rec)
    return records, bad, torn


def read_records(folder: str | os.PathLike) -> list[dict[str, Any]]:
    """The finished records of a results folder, read without changing it (it may be being written): a torn
    last line is an episode in flight and is skipped; bad lines elsewhere are skipped with a warning."""
    path = Path(folder) / EPISODES
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return []
    except OSError as exc:
        raise ResultsError(f"cannot read {path}: {exc.strerror}") from None
    records, bad, _ = split_lines(data)
    if bad:
        warnings.warn(f"{path}: skipped {len(bad)} line(s) that are not records (line {bad[0]}...)",
                      ResultsWarning, stacklevel=2)
    return records


# One lock per results folder and process: a process may open its own folder again (resume in a loop).
_LOCKS: dict[Path, int] = {}


def _lock(root: Path) -> None:
    key = root.resolve()
    path = root / LOCK
    if key in _LOCKS:
        try:
            if os.stat(path).st_ino == os.fstat(_LOCKS[key]).st_ino:
                return
        except OSError:
            pass
        os.close(_LOCKS.pop(key))  # the folder was removed and made again: lock the new one
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise ResultsError(f"cannot create the lock file {path}: {exc.strerror}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise ResultsError(f"{root} is being written by another run (pid {holder}, lock {path}); wait for it to "
                           "finish or use another --out") from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    _LOCKS[key] = fd


def unlock(root: str | os.PathLike) -> None:
    """Releases this process's lock on `root` (the OS does it when the process ends)."""
    fd = _LOCKS.pop(Path(root).resolve(), None)
    if fd is not None:
        os.close(fd)


def _write_config(path: Path, config: dict[str, Any]) -> None:
    try:
        atomic_write_json(path, config)
    except OSError as exc:  # a read-only folder or a full disk: say so before any episode runs
        raise ResultsError(f"cannot write {path}: {exc.strerror}") from None


@dataclass
class ResultsFolder:
    root: Path
    config: dict[str, Any]
    records: list[dict[str, Any]] = field(default_factory=list)

    @classmethod
    def open(cls, root: str | os.PathLike, config: dict[str, Any]) -> ResultsFolder:
        """Opens (or creates) a folder for `config` and locks it for this process; refuses a folder written
        with another configuration or by a live run."""
        root = Path(root)
        if root.exists() and not root.is_dir():
            raise ResultsError(f"results folder {root} is a file, not a folder")
        try:
            root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ResultsError(f"cannot create results folder {root}: {exc.strerror}") from None
        if not os.access(root, os.W_OK | os.X_OK):
            raise ResultsError(f"results folder {root} is not writable")
        _lock(root)
        clean_stale_temps(root, max_age_s=3600.0)  # the folder is ours now: temp files of killed runs go
        config_path = root / CONFIG
        if config_path.exists():
            try:
                old = json.loads(config_path.read_text())
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise ResultsError(f"{config_path} is not valid JSON: {exc}") from None
            if not isinstance(old, dict):
                raise ResultsError(f"{config_path} holds {type(old).__name__}, not a configuration object")
            diff = {k: (old.get(k), config.get(k)) for k in set(old) | set(config)
                    if old.get(k) != config.get(k) and k not in GROWABLE}
            if diff:
                shown = ", ".join(f"{k}: folder has {a!r}, this run has {b!r}" for k, (a, b) in sorted(diff.items()))
                raise ResultsError(
                    f"{root} holds results of another configuration ({shown}); use another --out to keep them apart"
                )
            if old != config:  # only the episode count changed: the run grows (or is read back) in place
                _write_config(config_path, config)
        else:
            _write_config(config_path, config)
        folder = cls(root, config)
        folder.records = folder._read_and_repair()
        return folder

    def _read_and_repair(self) -> list[dict[str, Any]]:
        """The folder's records. A torn last line (a killed run) is cut off; whole lines that are not records
        are first copied into `episodes.bad.jsonl`, then removed, so nothing is lost and no record is rerun."""
        path = self.root / EPISODES
        if not path.exists():
            return []
        data = path.read_bytes()
        records, bad, torn = split_lines(data)
        if not bad and not torn:
            return records
        kept, _ = _lines(data)
        bad_lines = [kept[i - 1] for i in bad]
        aside = bad_lines + ([torn + b"\n"] if torn.strip() else [])
        if aside:  # kept aside first: a kill after this and before the rewrite repeats the repair, loses nothing
            fd = os.open(self.root / QUARANTINE, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            try:
                os.write(fd, b"".join(aside))
                os.fsync(fd)
            finally:
                os.close(fd)
        point("results.repair")
        if bad:
            warnings.warn(f"{path}: {len(bad)} line(s) are not records (line {bad[0]}...); moved to {QUARANTINE}, "
                          f"the {len(records)} records are kept", ResultsWarning, stacklevel=3)
            bad_set = set(bad)
            atomic_write_bytes(path, b"".join(l for i, l in enumerate(kept, 1) if i not in bad_set))
        else:  # only a torn last line: cutting it off is the whole repair
            with open(path, "rb+") as fh:
                fh.truncate(len(data) - len(torn))
                os.fsync(fh.fileno())
        return records

    def close(self) -> None:
        """Releases the folder's lock (a finished run; the OS also releases it when the process ends)."""
        unlock(self.root)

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
            point("results.append")
            if faults.armed("results.append.torn"):  # half a line on disk, then the kill
                os.write(fd, line[: len(line) // 2])
                os.fsync(fd)
                faults.kill()
            os.write(fd, line)
            os.fsync(fd)
            point("results.append.after")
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


GOAL_NODE_NEAR_M = 2.0  # a goal image localized on a node this close to the goal counts as localized


def goal_localized(record: dict[str, Any]) -> float:
    """1.0 when the goal image was localized on a node within `GOAL_NODE_NEAR_M` of the goal, else 0.0."""
    error = record.get("goal_node_error")
    return float(error is not None and error <= GOAL_NODE_NEAR_M)


def pose_error(record: dict[str, Any]) -> float | None:
    """Mean metres between where the agent believed it was and where it was, over the steps it had a map pose
    (None without one). Its believed pose at step i is that of the observation before action i, the true
    trajectory's entry i (the trajectory starts at the start position)."""
    believed = np.asarray(record.get("estimated_trajectory") or [], dtype=np.float64).reshape(-1, 2)
    true = np.asarray(record.get("trajectory") or [], dtype=np.float64).reshape(-1, 2)
    steps = len(true) - 1
    if len(believed) == 0 or len(believed) > steps:
        return None
    return float(np.mean(np.linalg.norm(true[steps - len(believed):steps] - believed, axis=1)))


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
    if all("goal_node_error" in r for r in records):  # older records lack it
        out[f"goal_node_within_{GOAL_NODE_NEAR_M:g}m"] = 100.0 * sum(map(goal_localized, records)) / n
    errors = [e for e in map(pose_error, records) if e is not None]
    if errors:
        out["pose_error_m"] = sum(errors) / len(errors)
    timing_keys = sorted({k for r in records for k in r.get("time_s", {})})
    out["time_s_per_episode"] = {k: sum(r.get("time_s", {}).get(k, 0.0) for r in records) / n for k in timing_keys}
    return out
