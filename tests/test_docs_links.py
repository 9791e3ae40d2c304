"""Every relative link of the user docs resolves: the file exists, and a named anchor is a heading.

Covers README.md, docs/**.md and the package READMEs.  Anchors follow GitHub's heading slugs
(lower case, punctuation dropped, spaces to hyphens, ``-1``, ``-2`` for repeats).  Links inside
code spans and fenced blocks are not links and are skipped.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^\s*(```|~~~)")
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")


def doc_files() -> list[Path]:
    files = [ROOT / "README.md", *sorted(ROOT.glob("docs/**/*.md"))]
    return files + sorted(ROOT.glob("ros2_ws/src/*/README.md"))


def prose_lines(text: str) -> list[str]:
    """The text's lines with fenced blocks and inline code blanked out."""
    out, fenced = [], False
    for line in text.split("\n"):
        if FENCE.match(line):
            fenced = not fenced
            out.append("")
            continue
        out.append("" if fenced else re.sub(r"`[^`]*`", "``", line))
    return out


def slug(text: str) -> str:
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", text)  # a link in a heading: its text
    text = re.sub(r"<[^>]+>", "", text)
    return re.sub(r"[^\w\- ]", "", text.lower()).replace(" ", "-")


def anchors(md: Path) -> set[str]:
    """GitHub's anchors of a markdown file's headings."""
    seen: dict[str, int] = {}
    for line in prose_lines(md.read_text()):
        m = HEADING.match(line)
        if m:
            s = slug(m.group(2))
            seen[s] = seen.get(s, 0) + 1
    out = set()
    for s, n in seen.items():
        out |= {s, *(f"{s}-{i}" for i in range(1, n))}
    return out


def broken_links(md: Path, root: Path = ROOT) -> list[str]:
    bad = []
    for lineno, line in enumerate(prose_lines(md.read_text()), 1):
        for m in LINK.finditer(line):
            target = m.group(1)
            if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # http:, mailto:, ...
                continue
            path, _, anchor = target.partition("#")
            dest = (md.parent / path).resolve() if path else md
            where = f"{md.relative_to(root)}:{lineno}: {target}"
            if not dest.exists():
                bad.append(f"{where}: no such file")
            elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
                bad.append(f"{where}: no such heading")
    return bad


@pytest.mark.parametrize("md", doc_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(md: Path) -> None:
    assert not broken_links(md)


def test_the_checker_finds_a_missing_file_and_a_missing_heading(tmp_path: Path) -> None:
    (tmp_path / "a.md").write_text("# Top\n## Same\n## Same\n[ok](#same-1) [x](#nope) `[c](no)`\n")
    (tmp_path / "b.md").write_text("[gone](missing.md) [ok](a.md#top)\n```\n[f](no.md)\n```\n")
    assert broken_links(tmp_path / "a.md", tmp_path) == ["a.md:4: #nope: no such heading"]
    assert broken_links(tmp_path / "b.md", tmp_path) == ["b.md:1: missing.md: no such file"]
