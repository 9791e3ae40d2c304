"""How the report's numbers show in a cell, and how a table is written (.csv, .json, .md)."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def fmt(v: float | None, nd: int = 2) -> str:
    """A cell: ``nd`` decimals, ``-`` for a missing or non-finite number."""
    return "-" if v is None or not math.isfinite(v) else f"{v:.{nd}f}"


def clean(v: Any) -> Any:
    """A JSON-safe value: None for a non-finite float."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def mean_of(vals: Sequence[float | None]) -> float | None:
    """Mean of the finite values (None where there are none)."""
    v = [x for x in vals if x is not None and math.isfinite(x)]
    return sum(v) / len(v) if v else None


def md_header(cells: list[str]) -> list[str]:
    """A markdown table's header and rule lines."""
    return ["| " + " | ".join(cells) + " |", "|---" * len(cells) + "|"]


def write_table(out: Path, name: str, header: list[str], rows: list[list[Any]], md: str) -> None:
    """``name.csv``, ``name.json`` (columns and rows) and ``name.md`` in ``out``."""
    with (out / f"{name}.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    (out / f"{name}.json").write_text(
        json.dumps({"columns": header, "rows": rows}, indent=1, allow_nan=False, default=str)
    )
    (out / f"{name}.md").write_text(md + "\n")
