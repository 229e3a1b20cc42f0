"""Named crash points for fault-injection tests: `MGNAV_FAULT=results.append` makes the process kill itself
(SIGKILL, as `kill -9` would) when it reaches `point("results.append")`. A no-op when the variable is unset.

Spec: `NAME[:DETAIL][@N]`. `DETAIL` limits the point to calls whose detail (e.g. a file name) contains it;
`@N` kills at the N-th matching call (default the first). Used by tests/faults; never set in normal runs."""

from __future__ import annotations

import os
import signal

ENV = "MGNAV_FAULT"
_hits: dict[str, int] = {}


def _parse(spec: str) -> tuple[str, str, int]:
    spec, _, nth = spec.partition("@")
    name, _, detail = spec.partition(":")
    return name, detail, int(nth) if nth.isdigit() else 1


def armed(name: str, detail: str = "") -> bool:
    """Whether `point(name, detail)` would kill the process now (counts the call)."""
    spec = os.environ.get(ENV)
    if not spec:
        return False
    want, want_detail, nth = _parse(spec)
    if want != name or (want_detail and want_detail not in detail):
        return False
    _hits[spec] = _hits.get(spec, 0) + 1
    return _hits[spec] == nth


def kill() -> None:
    """Dies at once without cleanup (no finally blocks, no atexit): what a power cut or `kill -9` leaves."""
    os.kill(os.getpid(), signal.SIGKILL)
    os._exit(137)  # pragma: no cover - SIGKILL does not return


def point(name: str, detail: str = "") -> None:
    if os.environ.get(ENV) and armed(name, detail):
        kill()
