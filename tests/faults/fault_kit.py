"""Fault scenarios: a folder in a known state, a step that changes it run in a subprocess killed (SIGKILL) at a
named point (mgnav.faults), and a check that finds the old state or the new one.

Each scenario's `check` returns "old" or "new" and raises `Lost` when the folder holds neither (a record gone,
a memory that does not load, a half-written file in place). Used by test_fault_points.py and by
scripts/reliability_report.py."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

PYTHON_DIR = Path(__file__).resolve().parents[2] / "python"


class Lost(AssertionError):
    """The folder holds neither the state before the step nor the state after it."""


@dataclass(frozen=True)
class Scenario:
    name: str  # the fault point, as MGNAV_FAULT spells it
    setup: Callable[[Path], None]
    step: str  # Python source run in the subprocess, with `root` bound to the folder
    check: Callable[[Path], str]


def run_step(root: Path, step: str, fault: str | None, timeout: float = 120.0) -> int:
    """Runs `step` in a fresh interpreter with MGNAV_FAULT=fault; returns its exit status (-9 when killed)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(PYTHON_DIR), os.environ.get("PYTHONPATH")]))}
    env.pop("MGNAV_FAULT", None)
    if fault:
        env["MGNAV_FAULT"] = fault
    code = f"from pathlib import Path\nroot = Path({str(root)!r})\n" + textwrap.dedent(step)
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=timeout)
    if done.returncode not in (0, -9):
        raise RuntimeError(f"step failed ({done.returncode}) under {fault}: {done.stderr[-2000:]}")
    return done.returncode


# ---- results folder ----------------------------------------------------------------------------------------
CFG = {"task": "imagenav", "variant": "full"}


def _rec(i: int) -> dict:
    return {"scene_id": "mgnav_01000", "episode_id": f"ep{i}", "success": 1.0, "spl": 0.5, "soft_spl": 0.5}


def _results_setup(root: Path, n: int = 3, garbage: bool = False) -> None:
    lines = [json.dumps(_rec(i), sort_keys=True) for i in range(n)]
    if garbage:
        lines.insert(1, "\x00garbage line")
    root.mkdir(parents=True, exist_ok=True)
    (root / "config.json").write_text(json.dumps(CFG))
    (root / "episodes.jsonl").write_text("".join(l + "\n" for l in lines))


def _repair_check(root: Path) -> str:
    """The three records are all there (read without repairing); "new" once the garbage line is set aside."""
    import warnings

    from mgnav.eval.results import QUARANTINE, read_records

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        keys = sorted(r["episode_id"] for r in read_records(root))
    if keys != ["ep0", "ep1", "ep2"]:
        raise Lost(f"records {keys}: expected ep0..ep2")
    garbage = b"garbage line" in (root / "episodes.jsonl").read_bytes()
    if not garbage and b"garbage line" not in (root / QUARANTINE).read_bytes():
        raise Lost("the garbage line is neither in episodes.jsonl nor kept aside")
    return "old" if garbage else "new"


APPEND_STEP = """
from mgnav.eval.results import ResultsFolder
folder = ResultsFolder.open(root, {"task": "imagenav", "variant": "full"})
for i in range(3, 6):
    folder.append({"scene_id": "mgnav_01000", "episode_id": f"ep{i}", "success": 1.0, "spl": 0.5, "soft_spl": 0.5})
"""

REPAIR_STEP = """
import warnings
warnings.simplefilter("ignore")
from mgnav.eval.results import ResultsFolder
ResultsFolder.open(root, {"task": "imagenav", "variant": "full"})
"""

# ---- memory folder ----------------------------------------------------------------------------------------
MEMORY_STEP = """
import sys
sys.path.insert(0, {tests!r})
import mgnav.io_utils as io_utils
if {fallback!r}:
    io_utils._exchange = lambda a, b: False  # a system without a one-step swap
from fault_kit import small_memory
small_memory(10.0, 4).save(root / "mem")
"""


def small_memory(x: float = 0.0, n: int = 3):
    import numpy as np

    from mgnav.memory import SceneMemory
    from mgnav.smg import SparseMemoryGraph

    rng = np.random.default_rng(int(x))
    pos = np.c_[np.arange(n) + x, np.zeros(n), np.zeros(n)].astype(np.float32)
    graph = SparseMemoryGraph.from_arrays(pos, rng.normal(size=(n, 8)).astype(np.float32), np.arange(n),
                                          edges=np.c_[np.arange(n - 1), np.arange(1, n)])
    poses = np.c_[pos[:, 0], pos[:, 2], np.zeros(n)].astype(np.float32)
    return SceneMemory(graph, poses, np.zeros((n, 8, 8, 3), np.uint8), np.zeros((0, 2), np.float32), poses[:, :2].copy())


def _memory_check(root: Path) -> str:
    from mgnav.errors import MGNavError
    from mgnav.memory import SceneMemory

    try:
        memory = SceneMemory.load(root / "mem")
    except MGNavError as exc:
        raise Lost(f"the memory folder does not load: {exc}") from None
    state = {3: "old", 4: "new"}.get(memory.graph.num_nodes)
    if state is None or len(memory.keyframe_poses) != memory.graph.num_nodes:
        raise Lost(f"a mixed memory: {memory.graph.num_nodes} nodes, {len(memory.keyframe_poses)} keyframe poses")
    return state


# ---- cache entry, checkpoint ------------------------------------------------------------------------------
CACHE_STEP = """
import sys
sys.path.insert(0, {tests!r})
from fault_kit import embeddings
embeddings(2.0).save(root / "tour-x.npz", "key")
"""


def embeddings(value: float):
    import numpy as np

    from mgnav.perception.tour_cache import TourEmbeddings

    cls = np.full((4, 8), value, np.float32)
    return TourEmbeddings(cls, np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros((0, 8), np.float32),
                          np.zeros(0, np.float32))


def _cache_check(root: Path) -> str:
    from mgnav.perception.tour_cache import TourEmbeddings

    entry = TourEmbeddings.load(root / "tour-x.npz", "key")
    if entry is None:
        raise Lost("the cache entry is gone or unreadable")
    return {1.0: "old", 2.0: "new"}.get(float(entry.cls[0, 0])) or _lost(f"cache value {entry.cls[0, 0]}")


CHECKPOINT_STEP = """
import numpy as np, torch
from mgnav.lab.training import save_checkpoint
model = torch.nn.Linear(2, 2)
torch.nn.init.constant_(model.weight, 2.0)
opt = torch.optim.SGD(model.parameters(), lr=0.1)
save_checkpoint(root / "checkpoint.pt", model, opt, 2, 0.0, {"run": 1}, np.random.default_rng(0))
"""


def _checkpoint_setup(root: Path) -> None:
    import numpy as np
    import torch

    from mgnav.lab.training import save_checkpoint

    root.mkdir(parents=True, exist_ok=True)
    model = torch.nn.Linear(2, 2)
    torch.nn.init.constant_(model.weight, 1.0)
    save_checkpoint(root / "checkpoint.pt", model, torch.optim.SGD(model.parameters(), lr=0.1), 1, 0.0, {"run": 1},
                    np.random.default_rng(0))


def _checkpoint_check(root: Path) -> str:
    import torch

    try:
        state = torch.load(root / "checkpoint.pt", map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any failure to read it back is a lost checkpoint
        raise Lost(f"checkpoint.pt does not load: {exc}") from None
    return {1: "old", 2: "new"}.get(int(state["step"])) or _lost(f"checkpoint step {state['step']}")


def _lost(what: str) -> str:
    raise Lost(what)


def _tests_dir() -> str:
    return str(Path(__file__).resolve().parent)


def scenarios(torch_points: bool = True, extra: bool = False) -> list[Scenario]:
    """Every fault point with a step that reaches it."""
    tests = _tests_dir()
    out = [
        Scenario("results.append@2", lambda r: _results_setup(r), APPEND_STEP, lambda r: _results_check_any(r)),
        Scenario("results.append.torn@2", lambda r: _results_setup(r), APPEND_STEP, lambda r: _results_check_any(r)),
        Scenario("results.append.after@3", lambda r: _results_setup(r), APPEND_STEP, lambda r: _results_check_any(r)),
        Scenario("results.repair", lambda r: _results_setup(r, garbage=True), REPAIR_STEP, _repair_check),
        Scenario("memory.replace:written", lambda r: small_memory(0.0).save(r / "mem"),
                 MEMORY_STEP.format(tests=tests, fallback=False), _memory_check),
        Scenario("memory.replace:swapped", lambda r: small_memory(0.0).save(r / "mem"),
                 MEMORY_STEP.format(tests=tests, fallback=False), _memory_check),
        Scenario("memory.replace:between", lambda r: small_memory(0.0).save(r / "mem"),
                 MEMORY_STEP.format(tests=tests, fallback=True), _memory_check),
        Scenario("cache.publish", lambda r: embeddings(1.0).save(r / "tour-x.npz", "key"),
                 CACHE_STEP.format(tests=tests), _cache_check),
    ]
    if extra:  # the generic point under the cache entry (the same kill one step later)
        out.append(Scenario("atomic_write:tour-x.npz", lambda r: embeddings(1.0).save(r / "tour-x.npz", "key"),
                            CACHE_STEP.format(tests=tests), _cache_check))
    if torch_points:
        out.append(Scenario("atomic_write:checkpoint.pt", _checkpoint_setup, CHECKPOINT_STEP, _checkpoint_check))
    return out


def _results_check_any(root: Path) -> str:
    """The append step adds ep3..ep5 one by one: any prefix of them is a state the run went through."""
    import warnings

    from mgnav.eval.results import ResultsFolder, unlock

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        folder = ResultsFolder.open(root, CFG)
    unlock(root)
    keys = [r["episode_id"] for r in folder.records]
    n = len(keys)
    if keys != [f"ep{i}" for i in range(n)] or n < 3:
        raise Lost(f"records {keys}: expected ep0..ep2 and a prefix of ep3..ep5")
    return "old" if n == 3 else "new"


def run_in_process(root: Path, step: str) -> None:
    """Runs `step` here, unfaulted (the rerun after a kill, without paying for a fresh interpreter)."""
    import mgnav.io_utils as io_utils

    exchange = io_utils._exchange
    try:
        exec(compile(step, "<step>", "exec"), {"root": root, "__name__": "__step__"})
    finally:
        io_utils._exchange = exchange


def run_scenario(scenario: Scenario, root: Path) -> tuple[bool, str]:
    """Sets up `root`, runs the step killed at the scenario's point; returns (killed, 'old'|'new')."""
    scenario.setup(root)
    killed = run_step(root, scenario.step, scenario.name) == -9
    return killed, scenario.check(root)
