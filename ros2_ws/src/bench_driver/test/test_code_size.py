"""Issue 32 item 3: no function over 60 lines and no class over 300 in bench_driver's modules."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "bench_driver"
MODULES = sorted(PACKAGE.glob("*.py"))


def _sizes(path: Path) -> list[tuple[str, str, int]]:
    """(kind, name, lines) of every class and function in ``path``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            kind = "class" if isinstance(node, ast.ClassDef) else "function"
            out.append((kind, node.name, node.end_lineno - node.lineno + 1))  # type: ignore[operator]  # parsed from source: set
    return out


@pytest.mark.parametrize("path", MODULES, ids=lambda p: p.name)
def test_functions_and_classes_are_small(path: Path) -> None:
    limits = {"class": 300, "function": 60}
    big = [(k, n, size) for k, n, size in _sizes(path) if size > limits[k]]
    assert not big, big
