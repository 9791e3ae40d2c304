"""Every ``# type: ignore`` names its error code and says why (issue: no silent ignores)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
IGNORE = re.compile(r"#\s*type:\s*ignore")
WITH_REASON = re.compile(r"#\s*type:\s*ignore\[[a-z0-9_, -]+\]\s+#\s*\S")


def python_files() -> list[Path]:
    skip = ("build", "install", "log", ".venv")
    return [
        p
        for p in ROOT.rglob("*.py")
        if p != Path(__file__).resolve()  # its examples
        and not any(part in skip or part.startswith(".") for part in p.relative_to(ROOT).parts)
    ]


def unexplained(text: str) -> list[int]:
    """Line numbers of ignores without an error code and a reason comment after it."""
    return [
        n
        for n, line in enumerate(text.splitlines(), 1)
        if IGNORE.search(line) and not WITH_REASON.search(line)
    ]


def test_every_type_ignore_has_a_code_and_a_reason() -> None:
    bad = [f"{p.relative_to(ROOT)}:{n}" for p in python_files() for n in unexplained(p.read_text())]
    assert not bad, bad


def test_the_check_tells() -> None:
    assert unexplained("x = f()  # type: ignore\ny = g()  # type: ignore[attr-defined]\n") == [1, 2]
    assert unexplained("z = h()  # type: ignore[arg-type]  # numpy stubs\n") == []
