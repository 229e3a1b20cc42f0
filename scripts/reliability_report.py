"""Runs the fuzzers, the fault points and the CLI's bad-input cases with the given counts and prints the
markdown tables of docs/reliability.md.

    PYTHONPATH=python python scripts/reliability_report.py --iterations 2000 --kills 3

Bad inputs: each seeded mutation of a valid file, loaded and classified (tests/fuzz/fuzz_kit.py). Faults: each
named point killed (SIGKILL) in a subprocess, then the folder checked for the old or the new state
(tests/faults/fault_kit.py). CLI cases: each command of issue 17 run in-process, expected to print one error line
and exit 2."""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "python"), str(ROOT / "tests" / "fuzz"), str(ROOT / "tests" / "faults")]


def fuzz_table(n: int, seed: int, work: Path) -> list[str]:
    from fuzz_kit import OUTCOMES, all_targets, fuzz

    rows = ["| file (loader) | mutations | accepted | clean error | wrong data | crash | hang | data lost |",
            "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for target in all_targets(work / "seeds"):
        t0 = time.perf_counter()
        counts, findings = fuzz(target, n, seed, work / "fuzz", keep=False)
        rows.append(f"| {target.name} | {n} | " + " | ".join(str(counts[o]) for o in OUTCOMES) + " |")
        print(f"  {target.name}: {dict(counts)} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return rows


def fault_table(kills: int, work: Path) -> list[str]:
    from fault_kit import Lost, run_scenario, scenarios

    rows = ["| fault point (MGNAV_FAULT) | kills | old state | new state | data lost (neither) | crash | not reached |",
            "|---|---:|---:|---:|---:|---:|---:|"]
    for scenario in scenarios(torch_points=True, extra=True):
        counts: Counter = Counter()
        for k in range(kills):
            name = re.sub(r"@\d+$", f"@{k % 3 + 1}", scenario.name) if "@" in scenario.name else scenario.name
            root = Path(tempfile.mkdtemp(dir=work))
            try:
                killed, state = run_scenario(type(scenario)(name, scenario.setup, scenario.step, scenario.check), root)
                counts[state if killed else "not reached"] += 1
            except Lost:
                counts["lost"] += 1
            except Exception as exc:  # noqa: BLE001
                print(f"  {name}: {type(exc).__name__}: {exc}", file=sys.stderr)
                counts["crash"] += 1
        base = re.sub(r"@\d+$", "@1..3", scenario.name)
        rows.append(f"| `{base}` | {kills} | {counts['old']} | {counts['new']} | {counts['lost']} | "
                    f"{counts['crash']} | {counts['not reached']} |")
        print(f"  {base}: {dict(counts)}", file=sys.stderr)
    return rows


def cli_cases(work: Path) -> list[tuple[str, list[str]]]:
    """Issue 17's commands that printed a traceback, on small files made here."""
    import struct
    import zlib

    import numpy as np
    from fuzz_kit import _posed_export, small_memory

    _posed_export(work / "ok")
    mixed = work / "mixed"
    _posed_export(mixed)
    import cv2

    cv2.imwrite(str(mixed / "images" / "000001.png"), np.zeros((12, 8, 3), np.uint8))
    tiny = work / "tiny"
    _posed_export(tiny)
    cv2.imwrite(str(tiny / "images" / "000001.png"), np.zeros((1, 1, 3), np.uint8))
    bomb = work / "bomb"
    _posed_export(bomb)

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    (bomb / "images" / "000001.png").write_bytes(
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 60000, 60000, 8, 2, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b""))
    (work / "latin1.txt").write_bytes(b"# caf\xe9\n000000 0 0 0 0 0 0 1\n")
    (work / "afile").write_text("x")
    mem = small_memory().save(work / "mem")
    data = (mem / "keyframes.npz").read_bytes()
    (mem / "keyframes.npz").write_bytes(data[: len(data) // 2])
    torn = work / "torn"
    torn.mkdir()
    from mgnav.eval.config import EvalConfig

    (torn / "config.json").write_text(__import__("json").dumps(EvalConfig(scene_seeds=(1000,)).to_json()))
    (torn / "episodes.jsonl").write_text('{"scene_id": "mgnav_01000", "episode_id": "0", "success": 1.0, "spl": 1.0, '
                                         '"trajectory": [[0, 0], [1, 0]]}\n{"scene_id": "mgnav_01000", "epi')
    ok = ["--images", str(work / "ok" / "images"), "--poses"]
    out = ["--out", str(work / "g")]
    return [
        ("build: images of mixed sizes", ["build", "--images", str(mixed / "images"), "--poses", str(mixed / "poses.txt"), *out]),
        ("build: a 1 x 1 image", ["build", "--images", str(tiny / "images"), "--poses", str(tiny / "poses.txt"), *out]),
        ("build: a PNG declaring 60000 x 60000 px", ["build", "--images", str(bomb / "images"), "--poses",
                                                     str(bomb / "poses.txt"), *out]),
        ("build: a pose file that is not UTF-8", ["build", *ok, str(work / "latin1.txt"), *out]),
        ("build: --out is a file", ["build", *ok, str(work / "ok" / "poses.txt"), "--out", str(work / "afile")]),
        ("build: --out cannot be created", ["build", *ok, str(work / "ok" / "poses.txt"), "--out", "/proc/mgnav/x"]),
        ("localize: truncated keyframes.npz", ["localize", "--graph", str(mem), "--image",
                                              str(work / "ok" / "images" / "000000.png")]),
        ("viz graph: truncated keyframes.npz", ["viz", "graph", "--graph", str(mem), "--out", str(work / "x.png")]),
        ("eval: a missing --policy file", ["eval", "--policy", str(work / "none.pt"), "--out", str(work / "r")]),
        ("eval: --episodes 1000000000", ["eval", "--episodes", "1000000000", "--out", str(work / "r")]),
        ("eval: --scene-seeds 1000-1000000000000", ["eval", "--scene-seeds", "1000-1000000000000", "--out",
                                                    str(work / "r")]),
        ("eval: --out is a file", ["eval", "--episodes", "1", "--scene-seeds", "1000", "--out", str(work / "afile")]),
        ("eval: --out cannot be created", ["eval", "--episodes", "1", "--scene-seeds", "1000", "--out", "/proc/mgnav/r"]),
        ("viz video: a folder being written (torn last line), unknown episode",
         ["viz", "video", "--results", str(torn), "--episode", "mgnav_01000:9"]),
    ]


def cli_table(work: Path) -> list[str]:
    from mgnav.cli import main

    rows = ["| command | outcome |", "|---|---|"]
    for label, argv in cli_cases(work):
        err = io.StringIO()
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                code = main(argv)
            lines = [l for l in err.getvalue().splitlines() if "error:" in l]
            outcome = "clean error (one line, exit 2)" if code == 2 and len(lines) == 1 else f"exit {code}"
        except Exception as exc:  # noqa: BLE001
            outcome = f"crash: {type(exc).__name__}"
        rows.append(f"| {label} | {outcome} |")
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=2000, help="mutations per file")
    parser.add_argument("--kills", type=int, default=3, help="kills per fault point")
    parser.add_argument("--seed", type=int, default=17)
    parser.add_argument("--skip", default="", help="comma list of fuzz,faults,cli to leave out")
    args = parser.parse_args()
    skip = set(args.skip.split(","))
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        out = []
        if "fuzz" not in skip:
            out += [f"### Bad input: {args.iterations} seeded mutations per file (seed {args.seed})", "",
                    *fuzz_table(args.iterations, args.seed, work), ""]
        if "faults" not in skip:
            out += [f"### Faults: each point killed {args.kills} times (SIGKILL)", "", *fault_table(args.kills, work), ""]
        if "cli" not in skip:
            out += ["### CLI bad input (issue 17's cases)", "", *cli_table(work), ""]
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
