"""Paired comparison of two evaluation runs: the difference B - A of each metric over the episodes both
finished, with its standard error. Pairing removes most of the episode-to-episode spread (the same start, goal
and seeds in both runs), so a difference can be told from noise on far fewer episodes than the two rates alone
would need."""

from __future__ import annotations

import math
from dataclasses import dataclass

from mgnav.errors import ResultsError
from mgnav.eval.results import GOAL_NODE_NEAR_M, episode_key, goal_localized, pose_error
from mgnav.eval.tables import Run

# (record key, label, scale): rates are in percent as in the tables
METRICS = (("success", "SR", 100.0), ("spl", "SPL", 100.0), ("soft_spl", "SoftSPL", 100.0),
           ("collisions", "collisions", 1.0), ("steps", "steps", 1.0))
IGNORED = {"episodes", "models"}  # keys of config.json that may differ between two comparable runs


@dataclass(frozen=True)
class Difference:
    label: str
    a: float
    b: float
    mean: float  # mean of the paired differences b - a
    stderr: float  # their standard error (0 for a single episode)


@dataclass(frozen=True)
class Comparison:
    episodes: int
    differs: dict[str, tuple]  # config keys whose values differ: (A's, B's)
    rows: list[Difference]
    only_a: int  # episodes A succeeded in and B failed
    only_b: int


def compare(a: Run, b: Run) -> Comparison:
    """Paired differences b - a over the episodes both runs finished. Runs of different tasks do not pair."""
    if a.config.get("task") != b.config.get("task"):
        raise ResultsError(f"{a.path} is {a.config.get('task')!r} and {b.path} is {b.config.get('task')!r}: "
                           "only runs of one task share episodes")
    recs_a = {episode_key(r): r for r in a.records}
    recs_b = {episode_key(r): r for r in b.records}
    keys = sorted(set(recs_a) & set(recs_b))
    if not keys:
        raise ResultsError(f"{a.path} and {b.path} have no finished episode in common")
    rows = []
    for key, label, scale in METRICS:
        va = [scale * float(recs_a[k].get(key, 0.0)) for k in keys]
        vb = [scale * float(recs_b[k].get(key, 0.0)) for k in keys]
        rows.append(_difference(label, va, vb))
    if all("goal_node_error" in recs_a[k] and "goal_node_error" in recs_b[k] for k in keys):  # older records lack it
        rows.append(_difference(f"goal node <= {GOAL_NODE_NEAR_M:g} m", *(
            [100.0 * goal_localized(recs[k]) for k in keys] for recs in (recs_a, recs_b))))
    errors = [(pose_error(recs_a[k]), pose_error(recs_b[k])) for k in keys]
    errors = [(100.0 * x, 100.0 * y) for x, y in errors if x is not None and y is not None]
    if errors:  # over the episodes where both had a map pose
        rows.append(_difference(f"pose error (cm, {len(errors)} episodes)", *map(list, zip(*errors))))
    won = [(recs_a[k]["success"] > 0, recs_b[k]["success"] > 0) for k in keys]
    names = sorted((set(a.config) | set(b.config)) - IGNORED)
    differs = {n: (a.config.get(n), b.config.get(n)) for n in names if a.config.get(n) != b.config.get(n)}
    return Comparison(len(keys), differs, rows, sum(x and not y for x, y in won), sum(y and not x for x, y in won))


def render_comparison(c: Comparison, name_a: str, name_b: str) -> str:
    """Markdown: what differs, then one row per metric."""
    changes = ", ".join(f"{k}: {va!r} -> {vb!r}" for k, (va, vb) in c.differs.items()) or "nothing"
    lines = [f"A = {name_a}, B = {name_b}; {c.episodes} episodes in common; settings that differ: {changes}", "",
             "| metric | A | B | B - A (paired) |", "|---|---|---|---|"]
    lines += [f"| {d.label} | {d.a:.1f} | {d.b:.1f} | {d.mean:+.1f} +- {d.stderr:.1f} |" for d in c.rows]
    lines += ["", f"episodes won by A only: {c.only_a}; by B only: {c.only_b}"]
    return "\n".join(lines)


def _difference(label: str, va: list[float], vb: list[float]) -> Difference:
    return Difference(label, _mean(va), _mean(vb), *_mean_and_stderr([y - x for x, y in zip(va, vb)]))


def _mean(values: list[float]) -> float:
    return sum(values) / len(values)


def _mean_and_stderr(values: list[float]) -> tuple[float, float]:
    m = _mean(values)
    if len(values) < 2:
        return m, 0.0
    var = sum((v - m) ** 2 for v in values) / (len(values) - 1)
    return m, math.sqrt(var / len(values))
