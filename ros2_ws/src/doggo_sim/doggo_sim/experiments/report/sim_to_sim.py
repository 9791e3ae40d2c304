"""The sim-to-sim table: EG's and LEVEL's η_PF at the same conditions on two physics engines.

``report --compare-engine`` writes it (``sim_to_sim``) from its Table 1-3 and Table 4 runs and
their twins on the other engine; ``bench/sim_to_sim_table.py`` from ``evaluate --json`` files
(docs/sim_to_sim.md).  Per condition: η_PF of each group on each engine, the gap (the second
engine's minus the first's, in pp) and each engine's falls; under it the worst |gap| of each
group, EG's mean gap, the falls and EG's wins over LEVEL on each engine.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from doggo_sim.experiments.report.plan import SIM_TO_SIM_GROUPS
from doggo_sim.experiments.report.table_io import clean, fmt, md_header, mean_of, write_table
from doggo_sim.experiments.runner import RunResult
from doggo_sim.physics.sim_config import ENGINES

ENGINE_NAMES = {"pybullet": "PyBullet", "mujoco": "MuJoCo"}

#: (condition label, group) -> a result row (``eta_pf``, ``fell``, the condition's keys).
Keyed = dict[tuple[str, str], Mapping[str, Any]]


def engine_name(engine: str) -> str:
    """How an engine is spelt in the table (``PyBullet``, ``MuJoCo``)."""
    return ENGINE_NAMES.get(engine, engine)


def ordered(a: str, b: str) -> tuple[str, str]:
    """Two engines in :data:`ENGINES`' order (PyBullet first): the table's column order."""
    first, second = sorted((a, b), key=ENGINES.index)
    return first, second


def label(row: Mapping[str, Any]) -> str:
    """A row's condition: its name (``real10``) or ``delta/epsilon`` (``100/90``)."""
    return row.get("condition") or f"{row['delta_deg_s']:g}/{row['epsilon_deg']:g}"


def run_row(r: RunResult) -> dict[str, Any]:
    """What the table reads of one run (as in ``evaluate --json``'s rows)."""
    keys = ("delta_deg_s", "epsilon_deg", "group", "eta_pf", "fell", "condition")
    return {k: getattr(r, k) for k in keys}


def keyed(rows: Iterable[Mapping[str, Any]]) -> Keyed:
    """The EG and LEVEL rows by (condition label, group), in their order."""
    return {(label(r), r["group"]): r for r in rows if r["group"] in SIM_TO_SIM_GROUPS}


def columns(engines: tuple[str, str]) -> list[str]:
    """The .csv / .json columns."""
    cols = ["condition", "delta_deg_s", "epsilon_deg"]
    for g in SIM_TO_SIM_GROUPS:
        cols += [*(f"{g}_eta_PF_{e}" for e in engines), f"{g}_gap_pp"]
    return cols + [f"falls_{e}" for e in engines]


def _eta(row: Mapping[str, Any]) -> float | None:
    v = clean(row.get("eta_pf"))
    return None if v is None else float(v)


def compare(
    first: Keyed, second: Keyed, engines: tuple[str, str]
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Per condition of ``first`` (in its order): η_PF of EG and LEVEL on each engine, the gap
    ``second - first`` (None where either is missing), the falls on each engine (and which
    groups fell); and the summary: worst |gap| and mean gap per group, the falls, EG's wins
    over LEVEL (strictly higher η_PF) on each engine.  KeyError if ``second`` lacks a row."""
    sides = dict(zip(engines, (first, second), strict=True))
    labels = list(dict.fromkeys(c for c, _ in first))
    rows: list[dict[str, Any]] = []
    wins = dict.fromkeys(engines, 0)
    for c in labels:
        ref = first[(c, SIM_TO_SIM_GROUPS[0])]
        row: dict[str, Any] = {"condition": c, "delta_deg_s": ref["delta_deg_s"]}
        row |= {"epsilon_deg": ref["epsilon_deg"], "fell": {}}
        for g in SIM_TO_SIM_GROUPS:
            a, b = (_eta(sides[e][(c, g)]) for e in engines)
            row |= {f"{g}_eta_PF_{engines[0]}": a, f"{g}_eta_PF_{engines[1]}": b}
            row[f"{g}_gap_pp"] = None if a is None or b is None else b - a
        for e, side in sides.items():
            row["fell"][e] = [g for g in SIM_TO_SIM_GROUPS if side[(c, g)]["fell"]]
            row[f"falls_{e}"] = len(row["fell"][e])
            eg, level = (row[f"{g}_eta_PF_{e}"] for g in SIM_TO_SIM_GROUPS)
            wins[e] += eg is not None and level is not None and eg > level
        rows.append(row)
    gaps = {g: [r[f"{g}_gap_pp"] for r in rows if r[f"{g}_gap_pp"] is not None]
            for g in SIM_TO_SIM_GROUPS}  # fmt: skip
    falls = {e: sum(r[f"falls_{e}"] for r in rows) for e in engines}
    summary = {
        "engines": list(engines),
        "conditions": len(rows),
        "worst_abs_gap_pp": {g: max(map(abs, v), default=None) for g, v in gaps.items()},
        "mean_gap_pp": {g: mean_of(v) for g, v in gaps.items()},
        "falls": sum(falls.values()),
        "falls_by_engine": falls,
        "eg_wins": wins,
    }
    return rows, summary


def _eta_cell(row: dict[str, Any], g: str, e: str) -> str:
    return fmt(row[f"{g}_eta_PF_{e}"], 1) + (" (fell)" if g in row["fell"][e] else "")


def _signed(v: float | None) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:+.1f}"


def summary_line(summary: dict[str, Any]) -> str:
    """The line under the table."""
    worst, n = summary["worst_abs_gap_pp"], summary["conditions"]
    a, b = summary["engines"]
    wins = summary["eg_wins"]
    return (
        f"Worst |gap|: EG {fmt(worst['EG'], 1)} pp, LEVEL {fmt(worst['LEVEL'], 1)} pp; mean gap "
        f"EG {_signed(summary['mean_gap_pp']['EG'])} pp; falls {summary['falls']}; EG beats "
        f"LEVEL at {wins[a]}/{n} conditions on {engine_name(a)}, {wins[b]}/{n} on "
        f"{engine_name(b)}."
    )


def markdown(rows: list[dict[str, Any]], summary: dict[str, Any]) -> list[str]:
    """The table's markdown lines and, after a blank line, :func:`summary_line`."""
    engines = tuple(summary["engines"])
    names = [engine_name(e) for e in engines]
    head = ["condition"]
    for g in SIM_TO_SIM_GROUPS:
        head += [*(f"{g} {n}" for n in names), "gap (pp)"]
    out = md_header(head + [f"falls {n}" for n in names])
    for r in rows:
        cells = [r["condition"]]
        for g in SIM_TO_SIM_GROUPS:
            cells += [*(_eta_cell(r, g, e) for e in engines), _signed(r[f"{g}_gap_pp"])]
        cells += [str(r[f"falls_{e}"]) for e in engines]
        out.append("| " + " | ".join(cells) + " |")
    return [*out, "", summary_line(summary)]


def sim_to_sim_table(
    out: Path,
    runs: list[RunResult],
    compare_runs: list[RunResult],
    engines: tuple[str, str],
    latency_steps: int,
) -> tuple[str, dict[str, Any]]:
    """The report's ``sim_to_sim`` table (.csv, .json, .md) of its runs on ``engines[0]`` and
    their twins on ``engines[1]``; its markdown and report.json's ``"sim_to_sim"``."""
    first, second = ordered(*engines)
    sides = {engines[0]: keyed(map(run_row, runs)), engines[1]: keyed(map(run_row, compare_runs))}
    rows, summary = compare(sides[first], sides[second], (first, second))
    a, b = engine_name(first), engine_name(second)
    title = (
        f"**Sim-to-sim.** η_PF (%) of EG and LEVEL on {a} and {b} at the conditions of Tables 2 "
        f"and 4, delay {latency_steps} control periods; gap = {b} − {a} (pp).\n"
    )
    text = "\n".join([title, *markdown(rows, summary)])
    cols = columns((first, second))
    write_table(out, "sim_to_sim", cols, [[clean(r[c]) for c in cols] for r in rows], text)
    return text, {"latency_steps": latency_steps, "rows": rows, "summary": summary}
