"""The shape of the workspace's Python code, read with ``ast`` (nothing is imported).

* size: no function over 60 lines and no class over 300 lines in any package module
  (``ros2_ws/src/<pkg>/<pkg>/**.py``; tests live outside those folders);
* imports: no import cycle among the package modules (module-level, ``TYPE_CHECKING`` and
  function-level imports alike: each is an arrow between two modules);
* layers: doggo_sim's ``learning/`` never imports ``experiments/``, ``control/`` neither.
"""

from __future__ import annotations

import ast
import sys
from collections.abc import Iterator
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "ros2_ws" / "src"
MAX_FUNCTION_LINES = 60
MAX_CLASS_LINES = 300
#: Modules of import cycles outside the ``learning/``, ``experiments/``, ``node/`` and
#: ``emulation/`` work of issue 32 item 4, left to their owners: the cycle test is an expected
#: failure while every cycle lies within these, and fails once one of them is in none (then
#: remove it here).  Empty it when done.
CYCLES_PENDING: frozenset[str] = frozenset()


@cache
def packages() -> tuple[str, ...]:
    """The workspace's Python packages: ``ros2_ws/src/<pkg>/<pkg>/__init__.py``."""
    found = tuple(
        sorted(
            p.parent.name
            for p in SRC.glob("*/package.xml")
            if (p.parent / p.parent.name / "__init__.py").is_file()
        )
    )
    assert found, f"no packages found under {SRC}"
    return found


@cache
def modules() -> dict[str, Path]:
    """Every package module by dotted name (``pkg.sub.mod``; a package by its own name)."""
    found: dict[str, Path] = {}
    for pkg in packages():
        base = SRC / pkg
        for path in sorted((base / pkg).rglob("*.py")):
            parts = list(path.relative_to(base).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


@cache
def tree(path: Path) -> ast.Module:
    """The parsed file."""
    return ast.parse(path.read_text(), filename=str(path))


def oversized(path: Path) -> Iterator[str]:
    """``file:line name (N lines)`` for each function over 60 lines and class over 300."""
    for node in ast.walk(tree(path)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            limit, kind = MAX_FUNCTION_LINES, "function"
        elif isinstance(node, ast.ClassDef):
            limit, kind = MAX_CLASS_LINES, "class"
        else:
            continue
        n = (node.end_lineno or node.lineno) - node.lineno + 1
        if n > limit:
            yield f"{path.relative_to(SRC)}:{node.lineno} {kind} {node.name} ({n} lines > {limit})"


def imported(module: str) -> set[str]:
    """The package modules that ``module`` imports, anywhere in its code.

    ``import a.b`` and ``from a import b`` name module ``a.b`` where it is one, else the
    package ``a`` (an attribute of it); relative imports resolve against ``module``'s package.
    Modules outside the workspace are left out.
    """
    path = modules()[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    known = modules()
    out: set[str] = set()
    for node in ast.walk(tree(path)):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            targets = [
                f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names
            ]
        else:
            continue
        for name in targets:
            while name and name not in known:  # ``import a.b.c`` of a module a.b.c.d's attr
                name = name.rpartition(".")[0]
            if name and name != module:
                out.add(name)
    return out


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


@pytest.mark.parametrize("pkg", packages())
def test_functions_and_classes_stay_small(pkg):
    """No function over 60 lines, no class over 300, in the package's modules."""
    bad = [
        line
        for name, path in modules().items()
        if name.split(".")[0] == pkg
        for line in oversized(path)
    ]
    assert not bad, "over the size limits:\n" + "\n".join(bad)


def test_no_import_cycles():
    """No two package modules import each other, directly or through others."""
    graph = {m: imported(m) for m in modules()}
    found = cycles(graph)
    lines = [
        " <-> ".join(c) + ": " + "; ".join(f"{m} -> {sorted(graph[m] & set(c))}" for m in c)
        for c in found
    ]
    in_cycles = {m for c in found for m in c}
    stale = CYCLES_PENDING - in_cycles
    assert not stale, f"CYCLES_PENDING lists modules in no cycle now: {sorted(stale)}"
    if found and in_cycles <= CYCLES_PENDING:
        pytest.xfail("import cycles still being removed:\n" + "\n".join(lines))
    assert not found, "import cycles:\n" + "\n".join(lines)


def test_cycle_finder_finds_a_cycle():
    """The finder itself: a two-module cycle and a longer one, beside an acyclic chain."""
    graph = {"a": {"b"}, "b": {"a"}, "c": {"d"}, "d": {"e"}, "e": {"c"}, "f": {"a"}, "g": set()}
    assert cycles(graph) == [["a", "b"], ["c", "d", "e"]]
    assert cycles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def test_import_resolution_sees_lazy_relative_and_type_checking_imports(tmp_path, monkeypatch):
    """``imported`` counts an import inside a function, under TYPE_CHECKING, a relative one
    and ``from pkg import module``, each as an arrow to that module."""
    pkg = tmp_path / "p" / "p"
    (pkg / "sub").mkdir(parents=True)
    (tmp_path / "p" / "package.xml").write_text("<package/>")
    for f in ("__init__.py", "sub/__init__.py", "sub/x.py", "y.py", "z.py"):
        (pkg / f).write_text("")
    (pkg / "w.py").write_text(
        "from typing import TYPE_CHECKING\nimport os\nif TYPE_CHECKING:\n    from p import y\n"
        "def f():\n    from .sub import x\n    from ..p import z\n"
    )
    monkeypatch.setattr(sys.modules[__name__], "SRC", tmp_path)
    for f in (packages, modules, tree):
        f.cache_clear()
    try:
        assert set(modules()) == {"p", "p.sub", "p.sub.x", "p.y", "p.z", "p.w"}
        assert imported("p.w") == {"p.sub.x", "p.y", "p.z"}
    finally:
        for f in (packages, modules, tree):
            f.cache_clear()


@pytest.mark.parametrize(
    ("layer", "below"),
    [("learning", "experiments"), ("control", "learning"), ("control", "experiments")],
)
def test_doggo_sim_layers_import_one_way(layer, below):
    """learning/ and experiments/ both use control/ (LEVEL); learning/ never reaches up into
    experiments/, and control/ into neither (lazy imports and ``from doggo_sim import x``
    included)."""
    prefix = f"doggo_sim.{layer}"
    layer_modules = [m for m in modules() if m == prefix or m.startswith(prefix + ".")]
    assert layer_modules, f"no modules under {prefix}"
    for m in layer_modules:
        bad = {
            t
            for t in imported(m)
            if t == f"doggo_sim.{below}" or t.startswith(f"doggo_sim.{below}.")
        }
        assert not bad, f"{m} imports {sorted(bad)}"
