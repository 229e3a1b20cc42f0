"""Seeded mutation fuzzing of every file MG-Nav reads. A target is a valid file plus the loader that reads it;
each mutation (bit flips, truncation, insertion, deletion, duplicated or overwritten spans) is loaded under a
time limit and classified:

  accepted     loads, and what it holds passes the file's own checks (a different but valid input, or bytes
               the format does not use)
  clean error  an MGNavError naming the problem
  wrong data   loads, but holds values a checked file cannot hold (the integrity check missed the change)
  crash        any other exception (kept under corpus/TARGET/ as a test case)
  hang         over the time limit
  data lost    a results folder lost a record the mutated file still held

Run longer with MGNAV_FUZZ_ITERATIONS=20000 python -m pytest tests/fuzz (per target)."""

from __future__ import annotations

import gzip
import hashlib
import json
import os
import shutil
import signal
import struct
import warnings
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CORPUS = Path(__file__).resolve().parent / "corpus"
OUTCOMES = ("accepted", "clean error", "wrong data", "crash", "hang", "data lost")
DEFAULT_ITERATIONS = 120
TIME_LIMIT_S = 5.0


class WrongData(AssertionError):
    """A loader accepted a file whose content its checks should have refused."""


class DataLost(AssertionError):
    """A results folder dropped a record."""


def iterations(default: int = DEFAULT_ITERATIONS) -> int:
    return int(os.environ.get("MGNAV_FUZZ_ITERATIONS", default))


def mutate(data: bytes, rng: np.random.Generator) -> bytes:
    """One random mutation of `data` (never the same bytes)."""
    buf = bytearray(data)
    n = len(buf)
    kind = rng.integers(7)
    if kind == 0 or n == 0:  # insert random bytes
        at = int(rng.integers(n + 1))
        buf[at:at] = rng.integers(0, 256, int(rng.integers(1, 17)), dtype=np.uint8).tobytes()
    elif kind in (1, 2):  # flip 1-4 bits
        for _ in range(int(rng.integers(1, 5))):
            i = int(rng.integers(n))
            buf[i] ^= 1 << int(rng.integers(8))
    elif kind == 3:  # truncate
        del buf[int(rng.integers(n)):]
    elif kind == 4:  # delete a span
        at = int(rng.integers(n))
        del buf[at:at + int(rng.integers(1, 65))]
    elif kind == 5:  # overwrite a span with an interesting value
        at = int(rng.integers(n))
        value = [b"\x00" * 8, b"\xff" * 8, b"\x7f\xff\xff\xff", b"-1", b"1e309", b"NaN", b"\n", b'"', b"99999999999999999999"][
            int(rng.integers(9))]
        buf[at:at + len(value)] = value
    else:  # duplicate a span
        at = int(rng.integers(n))
        span = bytes(buf[at:at + int(rng.integers(1, 129))])
        to = int(rng.integers(n + 1))
        buf[to:to] = span
    out = bytes(buf)
    return out if out != data else data + b"\x00"


@dataclass
class Target:
    name: str
    seed: bytes  # a valid file
    file_name: str  # how the loader finds it inside the case folder
    load: Callable[[Path], object]  # case folder -> loaded value; raises on bad input
    check: Callable[[object], None]  # raises WrongData for a value a checked file cannot hold
    prepare: Callable[[Path], None] = lambda folder: None  # what else the folder needs (images, a graph)
    mutator: Callable[[bytes, np.random.Generator], bytes] | None = None  # default: `mutate`


def _alarm(signum, frame):
    raise TimeoutError


def classify(target: Target, data: bytes, folder: Path) -> tuple[str, str]:
    """(outcome, detail) of loading `data` as `target`'s file in `folder` (emptied first)."""
    from mgnav.errors import MGNavError

    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    target.prepare(folder)
    (folder / target.file_name).write_bytes(data)
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, TIME_LIMIT_S)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            value = target.load(folder)
        target.check(value)
        return "accepted", ""
    except TimeoutError:
        return "hang", f"over {TIME_LIMIT_S} s"
    except WrongData as exc:
        return "wrong data", str(exc)
    except DataLost as exc:
        return "data lost", str(exc)
    except MGNavError as exc:
        return "clean error", type(exc).__name__
    except Exception as exc:  # noqa: BLE001 - every other exception is the finding
        return "crash", f"{type(exc).__name__}: {exc}"[:300]
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def fuzz(target: Target, n: int, seed: int, work: Path, keep: bool = True) -> tuple[Counter, list[tuple[str, str]]]:
    """Loads `n` mutations of the target's seed; returns the outcome counts and the findings (wrong data,
    crash, hang, data lost). Crashing inputs are saved under corpus/TARGET/ when `keep`."""
    rng = np.random.default_rng([seed, sum(target.name.encode())])
    counts: Counter = Counter()
    findings, kinds = [], set()
    for _ in range(n):
        data = (target.mutator or mutate)(target.seed, rng)
        outcome, detail = classify(target, data, work / "case")
        counts[outcome] += 1
        if outcome not in ("accepted", "clean error"):
            findings.append((outcome, detail))
            kind = (outcome, detail.split(":")[0][:60])
            if keep and outcome in ("crash", "hang", "data lost") and kind not in kinds:
                kinds.add(kind)  # one input per kind of finding: the corpus stays small
                save_case(target.name, data)
    return counts, findings


def save_case(target: str, data: bytes) -> Path:
    path = CORPUS / target / f"{hashlib.sha256(data).hexdigest()[:16]}.bin"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


# ---- seed files and loaders --------------------------------------------------------------------------------


def small_memory():
    from mgnav.memory import SceneMemory
    from mgnav.smg import SmgConfig, SparseMemoryGraph

    rng = np.random.default_rng(3)
    n = 4
    pos = np.c_[np.arange(n) * 1.0, np.zeros(n), np.zeros(n)].astype(np.float32)
    graph = SparseMemoryGraph.from_arrays(pos, rng.normal(size=(n, 8)).astype(np.float32), np.arange(n),
                                          edges=np.c_[np.arange(n - 1), np.arange(1, n)],
                                          config=SmgConfig(), metadata={"encoder": "fuzz", "scene_id": "x"})
    poses = np.c_[pos[:, 0], pos[:, 2], np.zeros(n)].astype(np.float32)
    images = rng.integers(0, 256, (n, 8, 8, 3), dtype=np.uint8)
    return SceneMemory(graph, poses, images, np.zeros((2, 2), np.float32), poses[:, :2].copy())


def _graph_summary(graph) -> tuple:
    return (graph.num_nodes, graph.config, dict(graph.metadata), graph.positions.tobytes(), graph.edges.tobytes(),
            graph.edge_lengths.tobytes(), graph.keyframes.tobytes(), graph.keyframe_node.tobytes(),
            graph.keyframe_frame.tobytes(), graph.objects.tobytes(), graph.object_node.tobytes())


def _same_as(reference: tuple, what: str) -> Callable[[tuple], None]:
    def check(value: tuple) -> None:
        if value != reference:
            changed = [i for i, (a, b) in enumerate(zip(value, reference)) if a != b]
            raise WrongData(f"{what} loaded with changed fields {changed}")
    return check


def graph_target(work: Path) -> Target:
    from mgnav.smg import SparseMemoryGraph

    memory = small_memory()
    path = work / "seed.smg"
    memory.graph.save(path)
    reference = _graph_summary(SparseMemoryGraph.load(path))
    return Target("graph", path.read_bytes(), "graph.smg",
                  lambda f: _graph_summary(SparseMemoryGraph.load(f / "graph.smg")),
                  _same_as(reference, "graph.smg"))


def header_flip(data: bytes, rng: np.random.Generator) -> bytes:
    """One bit flipped inside a graph file's JSON header (u64 length, then the header)."""
    (length,) = struct.unpack_from("<Q", data, 0)
    buf = bytearray(data)
    i = 8 + int(rng.integers(length))
    buf[i] ^= 1 << int(rng.integers(8))
    return bytes(buf)


def graph_header_target(work: Path) -> Target:
    base = graph_target(work)
    return Target("graph header (1-bit flips)", base.seed, base.file_name, base.load, base.check, mutator=header_flip)


def keyframes_target(work: Path) -> Target:
    from mgnav.memory import SceneMemory

    memory = small_memory()
    seed_dir = memory.save(work / "seed-memory")
    graph_bytes = (seed_dir / "graph.smg").read_bytes()

    def summary(m) -> tuple:
        return tuple(np.asarray(a).tobytes() + str(np.asarray(a).shape).encode() for a in
                     (m.keyframe_poses, m.keyframe_images, m.scan_map, m.scan_seeds))

    reference = summary(SceneMemory.load(seed_dir))
    return Target("keyframes.npz", (seed_dir / "keyframes.npz").read_bytes(), "keyframes.npz",
                  lambda f: summary(SceneMemory.load(f)), _same_as(reference, "keyframes.npz"),
                  prepare=lambda f: (f / "graph.smg").write_bytes(graph_bytes))


def _episode_dict(i: int) -> dict:
    p = [float(i), 0.0, 1.0]
    return {"episode_id": str(i), "scene_id": "mgnav_01000", "scene_seed": 1000, "start_position": p,
            "start_rotation": [0.0, 0.0, 0.0, 1.0],
            "info": {"geodesic_distance": 3.0, "euclidean_distance": 2.5, "difficulty": "medium"},
            "goals": [{"position": [p[0] + 2, 0.0, 1.0], "radius": None, "object_id": 3, "object_category": "bed",
                       "view_points": [{"agent_state": {"position": [p[0] + 2, 0.0, 0.5], "rotation": [0, 0, 0, 1]}}],
                       "image_goals": [{"position": [p[0] + 2, 0.88, 0.5], "rotation": [0, 0, 0, 1], "hfov": 90,
                                        "image_dimensions": [128, 128], "frame_coverage": 0.2,
                                        "object_coverage": 0.1}]}],
            "goal_image_id": 0, "goal_object_id": 3, "object_category": "bed"}


def _check_episodes(episodes) -> None:
    for e in episodes:
        values = list(e.start_position) + list(e.start_rotation) + [e.geodesic_distance]
        if not np.all(np.isfinite(values)) or abs(np.linalg.norm(e.start_rotation) - 1) > 1e-3:
            raise WrongData(f"episode {e.episode_id} loaded with a non-finite value or a non-unit rotation")
        if not e.goals or not e.goal.image_goals:
            raise WrongData(f"episode {e.episode_id} loaded without a goal image")


def episodes_targets() -> list[Target]:
    from mgnav.sim import load_episodes

    data = json.dumps({"version": 1, "task": "instance-imagenav", "episodes": [_episode_dict(i) for i in range(3)]})
    raw = data.encode()
    return [
        Target("episodes.json", raw, "eps.json", lambda f: load_episodes(f / "eps.json"), _check_episodes),
        Target("episodes.json.gz", gzip.compress(raw, mtime=0), "eps.json.gz",
               lambda f: load_episodes(f / "eps.json.gz"), _check_episodes),
    ]


def _posed_export(folder: Path) -> None:
    from mgnav.frames import quaternion_from_yaw
    from mgnav.posed_images import write_posed_images

    n = 4
    pos = np.c_[np.arange(n) * 0.5, np.full(n, 0.88), np.zeros(n)].astype(np.float32)
    rot = np.array([quaternion_from_yaw(0.3 * i) for i in range(n)], np.float32)
    write_posed_images(folder, [np.full((8, 8, 3), 20 * i, np.uint8) for i in range(n)], pos, rot)


def _check_posed(loaded) -> None:
    if not (np.all(np.isfinite(loaded.positions)) and np.allclose(np.linalg.norm(loaded.rotations, axis=1), 1, atol=1e-4)):
        raise WrongData("posed images loaded with a non-finite position or a non-unit rotation")
    if len(loaded.paths) != len(loaded.positions):
        raise WrongData("posed images and poses differ in number")


def _colmap_bin(folder: Path) -> bytes:
    rows = [l.split() for l in (folder / "images.txt").read_text().splitlines() if l.strip() and not l.startswith("#")]
    out = [struct.pack("<Q", len(rows))]
    for r in rows:
        out.append(struct.pack("<I7dI", int(r[0]), *[float(v) for v in r[1:8]], int(r[8])) + r[9].encode() + b"\0")
        out.append(struct.pack("<Q", 2) + struct.pack("<ddq", 1.0, 2.0, -1) * 2)
    return b"".join(out)


def pose_targets(work: Path) -> list[Target]:
    from mgnav.posed_images import load_posed_images

    seed_dir = work / "seed-posed"
    _posed_export(seed_dir)
    image_bytes = {p.name: p.read_bytes() for p in (seed_dir / "images").iterdir()}

    def prepare(folder: Path) -> None:
        (folder / "images").mkdir()
        for name, data in image_bytes.items():
            (folder / "images" / name).write_bytes(data)

    def loader(name: str):
        return lambda f: load_posed_images(f / "images", f / name)

    return [
        Target("TUM poses", (seed_dir / "poses.txt").read_bytes(), "poses.txt", loader("poses.txt"), _check_posed,
               prepare),
        Target("COLMAP images.txt", (seed_dir / "images.txt").read_bytes(), "images.txt", loader("images.txt"),
               _check_posed, prepare),
        Target("COLMAP images.bin", _colmap_bin(seed_dir), "images.bin", loader("images.bin"), _check_posed, prepare),
    ]


def results_target() -> Target:
    """episodes.jsonl of a results folder, opened as a rerun does (repairing it): every record line the mutated
    file still holds must survive, in the file or set aside."""
    from mgnav.eval.results import QUARANTINE, ResultsFolder, split_lines, unlock

    cfg = {"task": "imagenav", "variant": "full"}
    lines = [json.dumps({"scene_id": "mgnav_01000", "episode_id": str(i), "success": 1.0, "spl": 0.5}, sort_keys=True)
             for i in range(6)]

    def prepare(folder: Path) -> None:
        (folder / "config.json").write_text(json.dumps(cfg))

    def load(folder: Path) -> None:
        before = (folder / "episodes.jsonl").read_bytes()
        expected, _, _ = split_lines(before)
        try:
            opened = ResultsFolder.open(folder, cfg)
        finally:
            unlock(folder)
        kept = {(r["scene_id"], str(r["episode_id"])) for r in opened.records}
        missing = [(r["scene_id"], str(r["episode_id"])) for r in expected
                   if (r["scene_id"], str(r["episode_id"])) not in kept]
        if missing:
            raise DataLost(f"records {missing[:3]} dropped")
        after = (folder / "episodes.jsonl").read_bytes()
        aside = (folder / QUARANTINE).read_bytes() if (folder / QUARANTINE).exists() else b""
        lost = [l for l in before.split(b"\n") if l.strip() and l not in after and l not in aside]
        if lost:
            raise DataLost(f"{len(lost)} line(s) vanished, neither kept nor set aside")
        reread, bad, torn = split_lines(after)
        if bad or torn or len(reread) != len(opened.records):
            raise DataLost("the repaired file still holds bad or torn lines")

    return Target("results episodes.jsonl", "".join(l + "\n" for l in lines).encode(), "episodes.jsonl", load,
                  lambda value: None, prepare)


def all_targets(work: Path) -> list[Target]:
    work.mkdir(parents=True, exist_ok=True)
    return [graph_target(work), graph_header_target(work), keyframes_target(work), *episodes_targets(), *pose_targets(work), results_target()]
