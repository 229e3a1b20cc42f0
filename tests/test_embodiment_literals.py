"""No module keeps its own copy of the built-in robot's numbers: they live in `mgnav.embodiment` only.

The package's code (comments and strings left out, via `tokenize`) is searched for the robot's literals: its
0.88 m sensor height and body height, its 0.18 m radius, a 90-degree field of view, a 128-pixel camera, a
30-degree turn, a 0.25 m step, a 10 m depth range, and names like `HFOV`. A number only counts where a name on
the same line says what it is about (`hfov`, `resolution`, `turn`, ...), so unrelated 90s and 128s pass."""

from __future__ import annotations

import io
import re
import tokenize
from pathlib import Path

import mgnav

PACKAGE = Path(mgnav.__file__).resolve().parent

# (number, names on the line that make it the robot's, what it would be)
RULES: list[tuple[set[float], re.Pattern[str], str]] = [
    ({0.88, 0.18}, re.compile(r""), "sensor height / body height / radius"),
    ({90.0}, re.compile(r"fov", re.I), "field of view"),
    ({128.0}, re.compile(r"resolution|size|side|width|height|obs", re.I), "camera size"),
    ({30.0}, re.compile(r"turn", re.I), "turn angle"),
    ({0.25}, re.compile(r"forward|step_size|forward_step", re.I), "forward step"),
    ({10.0}, re.compile(r"depth", re.I), "depth range"),
    ({500.0}, re.compile(r"max_steps|MAX_STEPS"), "step limit"),
]

SKIP = {
    "embodiment.py": "the one place the numbers live",
    "assets": "data files, not code",
}

# (path, a piece of the offending line) -> why it is not the robot's number
ALLOWED: dict[tuple[str, str], str] = {
    ("policy/navdp.py", "obs_size"): "a model card's input size (what the checkpoint was trained at); the agent "
                                     "resizes any camera to it",
    ("policy/geometry_model.py", "max_depth"): "a model's output range, stored in its checkpoint config",
    ("perception/depth.py", "image_size"): "the depth network's input size, stored in its checkpoint config",
    ("perception/depth.py", "max_depth"): "the depth network's output range, stored in its checkpoint config",
    ("perception/depth.py", "widths"): "channel counts of the network, not pixels",
    ("perception/goal_check.py", "widths"): "channel counts of the network, not pixels",
    ("sim/tour.py", "turn_step"): "the tour walk's own look-around step (12 views a stop), not the robot's turn",
    ("sim/textures.py", "0.88"): "a texture's brightness",
    ("sim/furniture.py", "0.88"): "a material colour",
    ("sim/furniture.py", "0.18"): "a washing machine's door size and a material colour",
    ("habitat/agent.py", "_get("): "habitat-lab's own fallbacks for a sensor config that omits a field",
    ("lab/train_encoder.py", "batch"): "a batch size",
    ("habitat/observations.py", "turn_step"): "a tour's look-around step when poses are made from a path",
    ("sim/portals.py", "_MAX_DEPTH"): "a recursion depth of the portal search",
    ("sim/textures.py", "TEXTURE_SIZE"): "texture images' side",
    ("serve/decode.py", "peak > 10.0"): "a ratio to the sensor range",
    ("bench/sim.py", "for side in (128, 224)"): "the renderer benchmark's two image sizes (issue 21), not a robot's camera",
}


def _offences(path: Path) -> list[tuple[int, str, str]]:
    text = path.read_text()
    lines = text.splitlines()
    found = []
    tokens = list(tokenize.generate_tokens(io.StringIO(text).readline))
    by_line: dict[int, list[tokenize.TokenInfo]] = {}
    for tok in tokens:
        by_line.setdefault(tok.start[0], []).append(tok)
    for row, toks in by_line.items():
        names = " ".join(t.string for t in toks if t.type == tokenize.NAME)
        for t in toks:
            if t.type != tokenize.NUMBER:
                continue
            try:
                value = float(t.string.replace("_", ""))
            except ValueError:
                continue
            for values, context, what in RULES:
                if value in values and context.search(names):
                    found.append((row, lines[row - 1].strip(), what))
    return found


def test_no_module_keeps_the_robots_numbers() -> None:
    stray = []
    used = set()
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if rel in SKIP or rel.split("/")[0] in SKIP:
            continue
        for row, line, what in _offences(path):
            keys = [k for k in ALLOWED if k[0] == rel and k[1] in line]
            if keys:
                used.update(keys)
                continue
            stray.append(f"{rel}:{row}: {what}: {line}")
    assert not stray, "read these from mgnav.embodiment (an Embodiment passed down, or DEFAULT):\n" + "\n".join(stray)
    assert not set(ALLOWED) - used, f"allow-list entries that match nothing any more: {sorted(set(ALLOWED) - used)}"


def test_the_search_finds_a_planted_copy(tmp_path: Path) -> None:
    planted = tmp_path / "m.py"
    planted.write_text("HFOV_DEG = 90.0\ncamera_height = 0.88  # metres\nresolution: int = 128\nx = 'hfov=90'\n")
    whats = [what for _, _, what in _offences(planted)]
    assert whats == ["field of view", "sensor height / body height / radius", "camera size"]
