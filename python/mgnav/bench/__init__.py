"""Speed benchmarks. Each `mgnav bench <area>` module measures the project's code and its named baseline in
the same process and returns rows; `report` prints them as one table (or JSON) with the ratio."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass


@dataclass
class Row:
    """One benchmark line: `ours_s` and `baseline_s` are seconds per call; `ratio` = baseline / ours."""

    case: str
    size: str
    ours_s: float
    baseline: str
    baseline_s: float | None
    target: str = ""
    note: str = ""

    @property
    def ratio(self) -> float | None:
        return None if self.baseline_s is None else self.baseline_s / self.ours_s


def best_of(fn: Callable[[], object], repeat: int = 5, number: int = 1) -> float:
    """Best wall time per call over `repeat` rounds of `number` calls (the least noisy figure on a busy box)."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def _fmt_time(s: float | None) -> str:
    if s is None:
        return "-"
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("us", 1e-6)):
        if s >= scale:
            return f"{s / scale:.3g} {unit}"
    return f"{s / 1e-9:.3g} ns"


def report(rows: list[Row], as_json: bool = False) -> str:
    if as_json:
        return json.dumps([{**asdict(r), "ratio": r.ratio} for r in rows], indent=2)
    header = "| case | size | ours | baseline | baseline time | ratio | target | note |"
    lines = [header, "|" + "---|" * 8]
    for r in rows:
        ratio = "-" if r.ratio is None else f"{r.ratio:.1f}x"
        lines.append(
            f"| {r.case} | {r.size} | {_fmt_time(r.ours_s)} | {r.baseline} | {_fmt_time(r.baseline_s)} "
            f"| {ratio} | {r.target} | {r.note} |"
        )
    return "\n".join(lines)


def add_common_arguments(parser) -> None:
    parser.add_argument("--json", action="store_true", help="print the rows as JSON instead of a table")
    parser.add_argument("--quick", action="store_true", help="smaller sizes, for a smoke run")
