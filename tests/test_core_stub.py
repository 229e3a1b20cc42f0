"""The type stub `mgnav/_core.pyi` matches the compiled module (`scripts/check_core_stub.py`), and the check
itself notices a stub that drifted."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "check_core_stub.py"
STUB = ROOT / "python" / "mgnav" / "_core.pyi"


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=60)


def test_stub_matches_the_module():
    done = run()
    assert done.returncode == 0, done.stderr
    assert (ROOT / "python" / "mgnav" / "py.typed").exists()


def test_check_reports_drift(tmp_path):
    text = STUB.read_text(encoding="utf-8")
    drifted = (
        text.replace("def plan(self, start: _Int, goal: _Int)", "def plan(self, start: _Int, target: _Int)")
        .replace("inflate: float = 0.0", "inflate: float = 1.0")
        .replace("def farthest_point_sampling(", "def farthest_point_sampling_gone(")
        .replace("    @property\n    def steps(self) -> int: ...\n", "    def steps(self) -> int: ...\n")
    )
    bad = tmp_path / "_core.pyi"
    bad.write_text(drifted, encoding="utf-8")
    done = run("--stub", str(bad))
    assert done.returncode == 1
    for expected in (
        "SmgGraph.plan: parameters ['start', 'target'] in the stub, ['start', 'goal'] at runtime",
        "CollisionWorld.occupancy: parameter 'inflate' defaults to 1.0",
        "farthest_point_sampling: at runtime, missing from the stub",
        "farthest_point_sampling_gone: in the stub, missing at runtime",
        "Scheduler.steps: a method in the stub, a property at runtime",
    ):
        assert expected in done.stderr, done.stderr
