"""The paper's tables as markdown, from results folders written by `mgnav eval`.

A folder is identified by its `config.json`; each table picks the folders whose configuration matches its rows.
Rows without a matching folder are shown as `-`, so a partly run study still prints honestly. Within the
ablation and obstacle tables every row is summarised on the episodes all of its rows finished, so rows are
compared on the same episodes.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mgnav.errors import ResultsError
from mgnav.eval.results import CONFIG, read_records, summarize


@dataclass
class Run:
    path: Path
    config: dict[str, Any]
    summary: dict[str, Any]
    records: list[dict[str, Any]]

    def on(self, keys: set[tuple[str, str]] | None) -> dict[str, Any]:
        """The summary over the episodes in `keys` (all when None)."""
        if keys is None:
            return self.summary
        return summarize([r for r in self.records if (r["scene_id"], r["episode_id"]) in keys])


def discover(roots: list[str | Path]) -> list[Run]:
    """Every results folder under `roots` (a folder itself, or folders below it)."""
    runs: list[Run] = []
    for root in roots:
        root = Path(root)
        if not root.exists():
            raise ResultsError(f"results folder {root} does not exist")
        for cfg in sorted([root / CONFIG] if (root / CONFIG).exists() else root.rglob(CONFIG)):
            try:
                config = json.loads(cfg.read_text())
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise ResultsError(f"{cfg} is not valid JSON: {exc}") from None
            records = read_records(cfg.parent)  # a folder being written: its torn last line is skipped
            summary = summarize(records) if records else {"episodes": 0}
            runs.append(Run(cfg.parent, config, summary, records))
    if not runs:
        raise ResultsError(f"no results folder (with {CONFIG}) under {', '.join(map(str, roots))}")
    return runs


def _find(runs: list[Run], **want: Any) -> Run | None:
    """The run with the most episodes among those matching `want` (floats compared with tolerance)."""
    if want.get("variant") == "policy-only":
        want.pop("goal_placement", None)  # the foundation policy never places the goal: any setting is the same run
    def matches(run: Run) -> bool:
        for key, value in want.items():
            have = run.config.get(key)
            if isinstance(value, float):
                if have is None or abs(float(have) - value) > 1e-6:
                    return False
            elif have != value:
                return False
        return True

    found = [r for r in runs if matches(r)]
    return max(found, key=lambda r: r.summary.get("episodes", 0)) if found else None


def _cell(run: Run | None, keys: set | None = None) -> str:
    s = run.on(keys) if run is not None else {}
    if not s.get("episodes"):
        return "- / -"
    return f"{s['sr']:.1f} / {s['spl']:.1f}"


def _n(run: Run | None, keys: set | None = None) -> str:
    return str(run.on(keys).get("episodes", 0)) if run else "0"


def _common(runs: list[Run | None]) -> set[tuple[str, str]] | None:
    """Episodes every found run of a table finished: rows of one table are compared on the same episodes."""
    found = [r for r in runs if r is not None and r.records]
    if not found:
        return None
    keys = set.intersection(*({(x["scene_id"], x["episode_id"]) for x in r.records} for r in found))
    return keys


BASE = {"obstacles": 0, "spacing": 1.0, "radius": 0.5}


def _base(task: str) -> dict[str, Any]:
    """The settings a table row shares unless it varies one: the paper's graph, no obstacles, and the task's
    default goal placement."""
    from mgnav.eval.config import AUTO_GOAL_PLACEMENT

    return {**BASE, "goal_placement": AUTO_GOAL_PLACEMENT[task]}

TASK_NAMES = {"instance-imagenav": "InstanceImageNav", "imagenav": "ImageNav"}


def main_table(runs: list[Run]) -> str:
    lines = ["| Task | Method | Memory | SR / SPL | SoftSPL | episodes |", "|---|---|---|---|---|---|"]
    for task, name in TASK_NAMES.items():
        for variant, label, memory in (("policy-only", "Foundation policy (ours, NavDP-style)", "--"),
                                       ("full", "MG-Nav", "SMG (RGB)")):
            run = _find(runs, task=task, variant=variant, **_base(task))
            soft = f"{run.summary['soft_spl']:.1f}" if run and run.summary.get("episodes") else "-"
            lines.append(f"| {name} | {label} | {memory} | {_cell(run)} | {soft} | {_n(run)} |")
    return "\n".join(lines)


def ablation_table(runs: list[Run], task: str = "instance-imagenav") -> str:
    base = _base(task)
    rows = [
        ("Component", "Foundation policy", "x", "--", "x", dict(variant="policy-only", **base)),
        ("Component", "+ SMG", "v", "Global+Object", "x", dict(variant="no-adapter", **base)),
        ("Component", "+ VGGT-style adapter", "v", "Global+Object", "v", dict(variant="full", **base)),
        ("Retrieval", "Instance match only", "v", "Object", "v", dict(variant="object-only", **base)),
        ("Retrieval", "Global match only", "v", "Global", "v", dict(variant="keyframe-only", **base)),
        ("Retrieval", "Global + instance", "v", "Global+Object", "v", dict(variant="full", **base)),
        ("Graph sparsity", "Graph 1", "v", "Global+Object", "v", dict(variant="full", **{**base, "spacing": 2.0, "radius": 1.0})),
        ("Graph sparsity", "Graph 2", "v", "Global+Object", "v", dict(variant="full", **{**base, "spacing": 1.5, "radius": 0.8})),
        ("Graph sparsity", "Graph 3", "v", "Global+Object", "v", dict(variant="full", **base)),
    ]
    found = [_find(runs, task=task, **want) for *_, want in rows]
    keys = _common(found)
    lines = [
        f"| Ablation ({TASK_NAMES[task]}) | Variant | Graph | Retrieval | Adapter | d (m) | r (m) | SR / SPL | episodes |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for (group, label, graph, retrieval, adapter, want), run in zip(rows, found):
        d = "--" if graph == "x" else f"{want['spacing']:.1f}"
        r = "--" if graph == "x" else f"{want['radius']:.1f}"
        mark = {"v": "yes", "x": "no"}
        lines.append(
            f"| {group} | {label} | {mark[graph]} | {retrieval} | {mark[adapter]} | {d} | {r} | {_cell(run, keys)} "
            f"| {_n(run, keys)} |"
        )
    return "\n".join(lines)


def obstacles_table(runs: list[Run], task: str = "instance-imagenav") -> str:
    found = [_find(runs, task=task, variant="full", **{**_base(task), "obstacles": k}) for k in (0, 5, 10)]
    keys = _common(found)
    head = "| Obstacles | 0 SR / SPL | 5 SR / SPL | 10 SR / SPL |"
    return "\n".join([head, "|---|---|---|---|", "| MG-Nav | " + " | ".join(_cell(r, keys) for r in found) + " |",
                      "| episodes | " + " | ".join(_n(r, keys) for r in found) + " |"])


PLACEMENT_LABELS = {"none": "image-goal policy (paper)", "local": "policy, stops checked on own scans (ours)",
                    "depth": "goal placement, else policy (ours)", "object": "policy, goal object watched (ours)",
                    "view": "goal placement, goal view aligned (ours)"}


def placement_table(runs: list[Run]) -> str:
    """This project's addition: how the last leg ends (see `mgnav eval --goal-placement`), per task, on the
    episodes every row found finished; settings without a run are left out."""
    lines = ["| Task | Last leg | SR / SPL | episodes |", "|---|---|---|---|"]
    for task, name in TASK_NAMES.items():
        found = {g: _find(runs, task=task, variant="full", **{**_base(task), "goal_placement": g}) for g in PLACEMENT_LABELS}
        found = {g: r for g, r in found.items() if r is not None} or {"none": None}
        keys = _common(list(found.values()))
        for g, run in found.items():
            lines.append(f"| {name} | {PLACEMENT_LABELS[g]} | {_cell(run, keys)} | {_n(run, keys)} |")
    return "\n".join(lines)


TABLES = {"main": main_table, "ablation": ablation_table, "obstacles": obstacles_table, "placement": placement_table}


def render(runs: list[Run], which: list[str] | None = None) -> str:
    parts = []
    titles = {"main": "Main results", "ablation": "Ablations", "obstacles": "Dynamic obstacles",
              "placement": "Goal placement"}
    for name in which or list(TABLES):
        parts.append(f"### {titles[name]}\n\n{TABLES[name](runs)}\n")
    return "\n".join(parts)
