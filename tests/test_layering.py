"""The import graph of `mgnav` reads one way (docs/architecture.md).

Every module's imports are read with `ast`, at module level and inside functions alike (a lazy import is
still an arrow), except those under `if TYPE_CHECKING:`, which never run. The tests check that

* no module imports, directly or through others, itself (strongly connected components of the graph);
* every arrow points to the same layer or a lower one in `LAYERS` (so no runtime package imports the lab,
  and perception and policy import only downward);
* every module belongs to a layer (a new module must be placed in the table and in docs/architecture.md).

Failures name the offending import with its file and line.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import pytest

import mgnav

PACKAGE_DIR = Path(mgnav.__file__).resolve().parent
REPO = PACKAGE_DIR.parent.parent

# Bottom to top. A module belongs to the entry with the longest matching prefix ("mgnav" alone is the package
# root only). An import may point into its own layer or any layer below it, never above.
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("base", ("mgnav", "mgnav.errors", "mgnav.frames", "mgnav.io_utils", "mgnav.faults", "mgnav.native",
              "mgnav.onnx_session", "mgnav._core")),
    ("core", ("mgnav.smg",)),
    ("sim", ("mgnav.sim", "mgnav.posed_images", "mgnav.embodiment", "mgnav.habitat")),
    ("perception", ("mgnav.perception",)),
    ("policy", ("mgnav.policy",)),
    ("agent", ("mgnav.memory", "mgnav.scene_setup", "mgnav.agent", "mgnav.scan_match", "mgnav.view_align", "mgnav.goal_object",
               "mgnav.detour", "mgnav.habitat.evaluation")),
    ("apps", ("mgnav.eval", "mgnav.viz", "mgnav.bench", "mgnav.cli_build", "mgnav.cli_localize", "mgnav.cli_demo",
              "mgnav.serve", "mgnav.client")),
    ("lab", ("mgnav.lab",)),
    ("cli", ("mgnav.cli",)),
]
RANK = {name: i for i, (name, _) in enumerate(LAYERS)}

@dataclass(frozen=True)
class Arrow:
    source: str
    target: str
    path: Path
    line: int

    def __str__(self) -> str:
        where = self.path.relative_to(REPO) if self.path.is_relative_to(REPO) else self.path
        return f"{where}:{self.line}: {self.source} imports {self.target}"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE_DIR.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


@lru_cache(maxsize=1)
def modules() -> dict[str, Path]:
    found = {module_name(p): p for p in sorted(PACKAGE_DIR.rglob("*.py")) if "__pycache__" not in p.parts}
    found["mgnav._core"] = PACKAGE_DIR / "_core.abi3.so"  # compiled: it imports nothing of mgnav
    return found


def _type_checking_only(tree: ast.AST) -> set[int]:
    """Ids of import nodes under `if TYPE_CHECKING:` (or `typing.TYPE_CHECKING`)."""
    skipped: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If):
            test = node.test
            name = test.id if isinstance(test, ast.Name) else test.attr if isinstance(test, ast.Attribute) else None
            if name == "TYPE_CHECKING":
                for child in node.body:
                    skipped.update(id(n) for n in ast.walk(child))
    return skipped


def _resolve(base: str, name: str, known: dict[str, Path]) -> str:
    """`from base import name`: the submodule when `name` is one, else `base` itself."""
    candidate = f"{base}.{name}"
    return candidate if candidate in known else base


def imports_of(module: str, path: Path, known: dict[str, Path]) -> list[Arrow]:
    tree = ast.parse(path.read_text(), filename=str(path))
    skipped = _type_checking_only(tree)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    arrows = []
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            targets = [_resolve(base, a.name, known) for a in node.names]
        else:
            continue
        for target in targets:
            if target == "mgnav" or target.startswith("mgnav."):
                # `import mgnav.sim.world` names the module itself; a name that is no module (a typo, a
                # compiled one) stays an arrow to the longest module prefix it has.
                while target not in known and "." in target:
                    target = target.rpartition(".")[0]
                if target != module:
                    arrows.append(Arrow(module, target, path, node.lineno))
    return arrows


@lru_cache(maxsize=1)
def graph() -> tuple[Arrow, ...]:
    known = modules()
    return tuple(a for m, p in known.items() if p.suffix == ".py" for a in imports_of(m, p, known))


def layer_of(module: str) -> str | None:
    best, best_len = None, -1
    for name, prefixes in LAYERS:
        for prefix in prefixes:
            exact = prefix == "mgnav"
            if (module == prefix or (not exact and module.startswith(prefix + "."))) and len(prefix) > best_len:
                best, best_len = name, len(prefix)
    return best


def strongly_connected(nodes: list[str], arrows: tuple[Arrow, ...]) -> list[list[str]]:
    """Tarjan's algorithm, iterative: the components with more than one module."""
    succ: dict[str, list[str]] = {n: [] for n in nodes}
    for a in arrows:
        succ.setdefault(a.source, []).append(a.target)
        succ.setdefault(a.target, [])
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for root in sorted(succ):
        if root in index:
            continue
        work = [(root, iter(succ[root]))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, it = work[-1]
            nxt = next(it, None)
            if nxt is not None:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(succ[nxt])))
                elif nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    out.append(sorted(component))
    return out


def _describe(component: list[str], arrows: tuple[Arrow, ...]) -> str:
    inside = set(component)
    lines = [str(a) for a in arrows if a.source in inside and a.target in inside]
    return "import cycle among " + ", ".join(component) + ":\n    " + "\n    ".join(sorted(set(lines)))


def _cycles() -> list[list[str]]:
    return strongly_connected(sorted(modules()), graph())


def test_the_graph_is_read():
    """The reader sees what is there: a few arrows every version of the package has."""
    pairs = {(a.source, a.target) for a in graph()}
    assert ("mgnav.smg", "mgnav._core") in pairs
    assert ("mgnav.lab.train_policy", "mgnav.policy.navdp") in pairs
    assert len(pairs) > 200


def test_every_module_is_in_a_layer():
    missing = [f"{p.relative_to(REPO)}: {m} is in no layer; add it to LAYERS in tests/test_layering.py and to "
               "docs/architecture.md" for m, p in modules().items() if layer_of(m) is None]
    assert not missing, "\n".join(missing)


def test_imports_point_only_downward():
    wrong = set()
    for a in graph():
        src, dst = layer_of(a.source), layer_of(a.target)
        if src is not None and dst is not None and RANK[dst] > RANK[src]:
            wrong.add(f"{a}  ({src} layer imports the {dst} layer above it)")
    assert not wrong, "imports that point upward:\n" + "\n".join(sorted(wrong))


def test_no_runtime_module_imports_the_lab():
    runtime = {str(a) for a in graph() if a.target.startswith("mgnav.lab") and layer_of(a.source) not in ("lab", "cli")}
    assert not runtime, "runtime code imports the lab:\n" + "\n".join(sorted(runtime))


def test_no_import_cycles():
    found = _cycles()
    assert not found, "\n".join(_describe(c, graph()) for c in found)


def test_cycle_finder_reports_the_offending_imports():
    """A loop made by hand is found, and the message names each arrow with its file and line."""
    here = REPO / "tests" / "test_layering.py"
    arrows = (Arrow("a", "b", here, 3), Arrow("b", "c", here, 5), Arrow("c", "a", here, 7), Arrow("c", "d", here, 9))
    components = strongly_connected(["a", "b", "c", "d"], arrows)
    assert components == [["a", "b", "c"]]
    message = _describe(components[0], arrows)
    assert "tests/test_layering.py:7: c imports a" in message and "d" not in message.split(":\n")[1]


def test_lazy_and_relative_imports_are_arrows(tmp_path):
    source = tmp_path / "mod.py"
    source.write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from mgnav.lab import training\n"
        "def f():\n    from mgnav.policy import navdp\n    import mgnav.sim.world\n"
        "from . import errors\n"
    )
    known = {"mgnav.policy.navdp": source, "mgnav.sim.world": source, "mgnav.errors": source, "mgnav.lab.training": source}
    got = {(a.target, a.line) for a in imports_of("mgnav.mod", source, known)}
    assert got == {("mgnav.policy.navdp", 5), ("mgnav.sim.world", 6), ("mgnav.errors", 7)}
