"""Checks that the type stub `python/mgnav/_core.pyi` matches the compiled module `mgnav._core`.

Reads the stub with `ast` and the module by introspection, and reports, each on one line:
- a public name (class, function, constant; in a class: method, static method, property) present on one side
  only, or of another kind (a property declared as a method, a static method as an instance method...);
- a parameter list that differs from the one pyo3 records in `__text_signature__` (names, order, which have a
  default and, where the stub spells it out, the default value); for a class, `__init__` against the class's
  own text signature.

Usage: python scripts/check_core_stub.py [--stub PATH]; exit status 1 and the differences on stderr when they
do not match. `tests/test_core_stub.py` runs it. A hand-written check rather than mypy's stubtest: it needs no
new dependency and reads pyo3's text signatures directly, and it runs in a fraction of a second.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import inspect
import sys
from pathlib import Path

DEFAULT_STUB = Path(__file__).resolve().parents[1] / "python" / "mgnav" / "_core.pyi"
MODULE = "mgnav._core"
# Dunders a class must declare in its stub when it defines them (they change what the type can do).
PROTOCOL_DUNDERS = {
    "__len__", "__iter__", "__next__", "__getitem__", "__setitem__", "__contains__", "__call__", "__enter__",
    "__exit__", "__getstate__", "__setstate__", "__reduce__", "__eq__", "__hash__", "__bool__",
}
MODULE_DUNDERS = {"__version__"}
NO_DEFAULT = object()


def public(name: str, dunders: set[str]) -> bool:
    return not name.startswith("_") or name in dunders


def stub_params(fn: ast.FunctionDef, drop_first: bool) -> list[tuple[str, object]]:
    """(name, default) per parameter: NO_DEFAULT, Ellipsis (`= ...`) or the literal value."""
    a = fn.args
    positional = a.posonlyargs + a.args
    defaults: list[object] = [NO_DEFAULT] * (len(positional) - len(a.defaults))
    for d in a.defaults:
        defaults.append(literal(d))
    params = list(zip([p.arg for p in positional], defaults))
    if a.vararg:
        params.append(("*" + a.vararg.arg, NO_DEFAULT))
    for p, d in zip(a.kwonlyargs, a.kw_defaults):
        params.append((p.arg, NO_DEFAULT if d is None else literal(d)))
    if a.kwarg:
        params.append(("**" + a.kwarg.arg, NO_DEFAULT))
    return params[1:] if drop_first and params else params


def literal(node: ast.expr) -> object:
    try:
        return ast.literal_eval(node)
    except ValueError:
        return Ellipsis


def runtime_params(obj: object, drop_first: bool) -> list[tuple[str, object]] | None:
    """The same from a pyo3 `__text_signature__`, or None where the runtime records none."""
    if getattr(obj, "__text_signature__", None) is None:
        return None
    try:
        sig = inspect.signature(obj)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    out: list[tuple[str, object]] = []
    for p in sig.parameters.values():
        prefix = {p.VAR_POSITIONAL: "*", p.VAR_KEYWORD: "**"}.get(p.kind, "")
        out.append((prefix + p.name, NO_DEFAULT if p.default is p.empty else p.default))
    if drop_first and out and out[0][0] in ("self", "$self", "cls", "$cls", "type", "$type"):
        out = out[1:]
    return out


def compare_params(where: str, stub: list[tuple[str, object]], runtime: list[tuple[str, object]] | None) -> list[str]:
    if runtime is None:
        return []
    problems = []
    names_s, names_r = [n for n, _ in stub], [n for n, _ in runtime]
    if names_s != names_r:
        return [f"{where}: parameters {names_s} in the stub, {names_r} at runtime"]
    for (name, ds), (_, dr) in zip(stub, runtime):
        if (ds is NO_DEFAULT) != (dr is NO_DEFAULT):
            problems.append(f"{where}: parameter {name!r} has a default on one side only (stub {fmt(ds)}, runtime {fmt(dr)})")
        elif ds is not NO_DEFAULT and ds is not Ellipsis and ds != dr:
            problems.append(f"{where}: parameter {name!r} defaults to {ds!r} in the stub, {dr!r} at runtime")
    return problems


def fmt(d: object) -> str:
    return "none" if d is NO_DEFAULT else repr(d)


def decorators(fn: ast.FunctionDef) -> set[str]:
    out = set()
    for d in fn.decorator_list:
        if isinstance(d, ast.Name):
            out.add(d.id)
        elif isinstance(d, ast.Attribute):
            out.add(d.attr)
    return out


def stub_kind(fn: ast.FunctionDef) -> str:
    deco = decorators(fn)
    if "property" in deco:
        return "property"
    if "staticmethod" in deco:
        return "staticmethod"
    if "classmethod" in deco:
        return "classmethod"
    return "method"


def runtime_kind(cls: type, name: str) -> str:
    raw = inspect.getattr_static(cls, name)
    if isinstance(raw, staticmethod):
        return "staticmethod"
    if isinstance(raw, classmethod):
        return "classmethod"
    if inspect.isdatadescriptor(raw) and not callable(raw):
        return "property"
    return "method"


def check_class(node: ast.ClassDef, cls: type) -> list[str]:
    problems = []
    members: dict[str, ast.FunctionDef] = {}
    attributes: set[str] = set()
    for item in node.body:
        if isinstance(item, ast.FunctionDef):
            members[item.name] = item
        elif isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name):
            attributes.add(item.target.id)
    own = set(vars(cls))
    runtime_names = {n for n in own if public(n, PROTOCOL_DUNDERS)}
    stub_names = {n for n in members if public(n, PROTOCOL_DUNDERS)} | attributes
    for name in sorted(runtime_names - stub_names):
        problems.append(f"{cls.__name__}.{name}: at runtime, missing from the stub")
    for name in sorted(stub_names - runtime_names):
        problems.append(f"{cls.__name__}.{name}: in the stub, missing at runtime")
    for name in sorted(runtime_names & set(members)):
        fn, where = members[name], f"{cls.__name__}.{name}"
        ks, kr = stub_kind(fn), runtime_kind(cls, name)
        if ks != kr:
            problems.append(f"{where}: a {ks} in the stub, a {kr} at runtime")
            continue
        if kr == "property":
            continue
        raw = inspect.getattr_static(cls, name)
        target = raw.__func__ if isinstance(raw, (staticmethod, classmethod)) else raw
        problems += compare_params(where, stub_params(fn, drop_first=kr != "staticmethod"), runtime_params(target, kr != "staticmethod"))
    # The constructor: a #[new] gives the class a `__new__` and a text signature; the stub spells `__init__`.
    constructible = "__new__" in own
    init = members.get("__init__") or members.get("__new__")
    if constructible and init is None:
        problems.append(f"{cls.__name__}: constructible at runtime, no __init__ in the stub")
    elif init is not None and not constructible:
        problems.append(f"{cls.__name__}: __init__ in the stub, but the class cannot be constructed at runtime")
    elif init is not None:
        runtime = runtime_params(cls, drop_first=False)
        problems += compare_params(f"{cls.__name__}.__init__", stub_params(init, drop_first=True), runtime)
    return problems


def check(stub_path: Path) -> list[str]:
    module = importlib.import_module(MODULE)
    tree = ast.parse(stub_path.read_text(encoding="utf-8"), filename=str(stub_path))
    stub: dict[str, ast.stmt] = {}
    for node in tree.body:
        if isinstance(node, (ast.ClassDef, ast.FunctionDef)):
            stub[node.name] = node
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            stub[node.target.id] = node
        elif isinstance(node, ast.Assign):
            for t in node.targets:
                if isinstance(t, ast.Name):
                    stub[t.id] = node
    stub = {n: v for n, v in stub.items() if public(n, MODULE_DUNDERS)}
    runtime = {n: getattr(module, n) for n in dir(module) if public(n, MODULE_DUNDERS)}
    problems = [f"{n}: at runtime, missing from the stub" for n in sorted(runtime.keys() - stub.keys())]
    problems += [f"{n}: in the stub, missing at runtime" for n in sorted(stub.keys() - runtime.keys())]
    for name in sorted(runtime.keys() & stub.keys()):
        node, obj = stub[name], runtime[name]
        if isinstance(obj, type):
            if not isinstance(node, ast.ClassDef):
                problems.append(f"{name}: a class at runtime, not in the stub")
            else:
                problems += check_class(node, obj)
        elif callable(obj):
            if not isinstance(node, ast.FunctionDef):
                problems.append(f"{name}: a function at runtime, not in the stub")
            else:
                problems += compare_params(name, stub_params(node, drop_first=False), runtime_params(obj, False))
        elif isinstance(node, (ast.ClassDef, ast.FunctionDef)):
            problems.append(f"{name}: a {type(obj).__name__} constant at runtime, a {type(node).__name__} in the stub")
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stub", type=Path, default=DEFAULT_STUB, help="the stub to check (default: %(default)s)")
    args = parser.parse_args(argv)
    problems = check(args.stub)
    for p in problems:
        print(p, file=sys.stderr)
    if problems:
        print(f"{args.stub} does not match {MODULE}: {len(problems)} difference(s)", file=sys.stderr)
        return 1
    print(f"{args.stub.name} matches {MODULE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
