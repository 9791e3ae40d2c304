"""The report's tables, each written as .csv, .json and .md with the paper's numbers beside
ours, and, under each table that compares controllers, which one is best by its numbers."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from doggo_sim.experiments.conditions import PAPER_EPSILONS
from doggo_sim.experiments.paper_data import (
    PAPER_ETA,
    PAPER_FALL_TILT,
    PAPER_TABLE1,
    PAPER_TABLE4,
    PAPER_TABLE4_ETA,
    PAPER_TABLE5,
)
from doggo_sim.experiments.report.aggregate import SMALL_TILT_COLUMNS, Tab, logged
from doggo_sim.experiments.report.plan import CONTROLLED, ROBUST_VARIANTS, TABLE4_GROUPS
from doggo_sim.experiments.report.table_io import clean, fmt, md_header, write_table
from doggo_sim.experiments.report.verdicts import (
    ROBOT_TILT_LIMIT_DEG,
    bench_tilt_when_robot_exceeds,
    best_line,
    ramp_best_line,
)
from doggo_sim.experiments.runner import GROUPS, RunResult, RunSpec
from doggo_sim.physics.world import SimConfig

TILT_RIVALS = ("CG", *CONTROLLED)  #: the robots compared by tilt (PF is the bench itself)


def _with_best(md: list[str], best: str) -> str:
    return "\n".join([*md, "", best])


def table1(out: Path, tab: Tab, conds: list[tuple[float, float]]) -> str:
    """Table 1: mean theta_z of every group at every sine condition."""
    deltas = sorted({d for d, _ in conds})
    header = ["delta_deg_s"]
    for e in PAPER_EPSILONS:
        for g in GROUPS:
            header += [f"eps{e:g}_{g}", f"eps{e:g}_{g}_paper"]
    rows = []
    md = ["**Table 1.** Mean tilt θz (°) under the vibration conditions: ours (paper).\n"]
    md += md_header(["δ (°/s)", *(f"ε={e:g}° {g}" for e in PAPER_EPSILONS for g in GROUPS)])
    for d in deltas:
        row: list[Any] = [d]
        cells = []
        for e in PAPER_EPSILONS:
            paper = PAPER_TABLE1.get((int(d), int(e)), {})
            for g in GROUPS:
                r = tab.get((d, e, g))
                ours = r.mean_tilt_deg if r else None
                row += [clean(ours), paper.get(g)]
                cells.append(f"{fmt(ours)} ({fmt(paper.get(g))})")
        rows.append(row)
        md.append(f"| {d:g} | " + " | ".join(cells) + " |")
    by_group = {g: [tab[(*c, g)].mean_tilt_deg if (*c, g) in tab else None for c in conds]
                for g in TILT_RIVALS}  # fmt: skip
    text = _with_best(md, best_line(by_group, "θz", False, "conditions"))
    write_table(out, "table1_mean_tilts", header, rows, text)
    return text


def table_eta(
    out: Path, tab: Tab, conds: list, group: str, name: str, title: str, best: str | None = None
) -> str:
    """Tables 2, 3 (and our 2L): eta_PF and eta_CG of one controller at every sine condition
    (``best``: a line under the table)."""
    deltas = sorted({d for d, _ in conds})
    paper = PAPER_ETA.get(group, {})
    header = ["delta_deg_s"]
    for e in PAPER_EPSILONS:
        header += [f"eps{e:g}_eta_PF", f"eps{e:g}_eta_PF_paper"]
        header += [f"eps{e:g}_eta_CG", f"eps{e:g}_eta_CG_paper"]
    md = [f"**{title}** Mean balance efficiencies η_PF and η_CG of {group} (%): ours (paper).\n"]
    md += md_header(["δ (°/s)", *(f"ε={e:g}° η_{k}" for e in PAPER_EPSILONS for k in ("PF", "CG"))])
    rows = []
    for d in deltas:
        row: list[Any] = [d]
        cells = []
        for e in PAPER_EPSILONS:
            r = tab.get((d, e, group))
            p = paper.get((int(d), int(e)), (None, None))
            for k, v in enumerate((r.eta_pf if r else None, r.eta_cg if r else None)):
                row += [clean(v), p[k]]
                cells.append(f"{fmt(v)} ({fmt(p[k])})")
        rows.append(row)
        md.append(f"| {d:g} | " + " | ".join(cells) + " |")
    text = _with_best(md, best) if best else "\n".join(md)
    write_table(out, name, header, rows, text)
    return text


def eta_tables(out: Path, tab: Tab, conds: list[tuple[float, float]]) -> list[str]:
    """Tables 2 (EG), 3 (REF19) and 2L (LEVEL); the last says which of the three is best."""
    parts = [
        table_eta(out, tab, conds, "EG", "table2_eta_EG", "Table 2."),
        table_eta(out, tab, conds, "REF19", "table3_eta_REF19", "Table 3."),
    ]
    by_group = {g: [tab[(*c, g)].eta_pf if (*c, g) in tab else None for c in conds]
                for g in CONTROLLED}  # fmt: skip
    best = best_line(by_group, "η_PF", True, "conditions", " of Tables 2, 3 and 2L")
    parts.append(table_eta(out, tab, conds, "LEVEL", "table2L_eta_LEVEL", "Table 2L (ours).", best))
    return parts


def robustness_table(out: Path, robust: dict[str, dict[str, dict[str, Any]]], rconds: list) -> str:
    """Figure 10's data: each variant's mean tilt and eta_PF by controller."""
    header = ["variant", "group", "mean_tilt_deg", "mean_eta_PF", "mean_eta_CG", "falls", "runs"]
    rows = [
        [
            n,
            g,
            *(clean(robust[n][g][k]) for k in ("mean_tilt_deg", "mean_eta_pf", "mean_eta_cg")),
            robust[n][g]["falls"],
            robust[n][g]["runs"],
        ]
        for n, _ in ROBUST_VARIANTS
        for g in CONTROLLED
    ]
    md = [
        "**Figure 10 data.** Mean over δ=100°/s and ε ∈ "
        + ", ".join(f"{e:g}°" for _, e in rconds)
        + f"; baseline m = {SimConfig().robot.trunk_mass_kg:g} kg, e_v = e_t = 1.\n",
        "| variant | " + " | ".join(f"{g} tilt (°) | {g} η_PF (%)" for g in CONTROLLED) + " |",
        "|---" * (1 + 2 * len(CONTROLLED)) + "|",
    ]
    for n, _ in ROBUST_VARIANTS:
        cells = [
            f"{fmt(robust[n][g]['mean_tilt_deg'])} | {fmt(robust[n][g]['mean_eta_pf'], 1)}"
            + (" (fell)" if robust[n][g]["falls"] else "")
            for g in CONTROLLED
        ]
        md.append(f"| {n} | " + " | ".join(cells) + " |")
    by_group = {g: [robust[n][g]["mean_eta_pf"] for n, _ in ROBUST_VARIANTS] for g in CONTROLLED}
    text = _with_best(md, best_line(by_group, "η_PF", True, "variants"))
    write_table(out, "fig10_robustness", header, rows, text)
    return text


def boundary_table(out: Path, specs: list[RunSpec], runs: list[RunResult]) -> tuple[str, list]:
    """Figures 11-12: the ramp runs, whether and at which bench tilt each robot fell."""
    header = ["ramp_rate_deg_s", "group", "seconds", "fell", "fell_at_s", "bench_tilt_at_fall_deg"]
    header += ["max_bench_tilt_deg", "bench_tilt_at_robot_2deg", "paper_EG_fall_tilt_deg"]
    rows = [
        [
            clean(v)
            for v in (
                s.ramp_rate_deg_s,
                r.group,
                s.seconds,
                r.fell,
                r.fell_at_s,
                r.bench_tilt_at_fall_deg,
                max(r.series["bench"]) if r.series and r.series["bench"] else None,
                bench_tilt_when_robot_exceeds(r.series, ROBOT_TILT_LIMIT_DEG),
                PAPER_FALL_TILT.get(s.ramp_rate_deg_s) if r.group == "EG" else None,
            )
        ]
        for s, r in zip(specs, runs, strict=True)
    ]
    boundary = [dict(zip(header, row, strict=True)) for row in rows]
    md = [
        "**Figures 11-12.** Ramp bench: bench tilt at which the robot falls (paper, EG: ~33° at 1°/s, ~25° at 5°/s).\n"
    ]
    md += md_header(
        [
            "ramp (°/s)",
            "group",
            "fell",
            "at (s)",
            "bench tilt at fall (°)",
            "max bench tilt (°)",
            f"bench tilt at robot {ROBOT_TILT_LIMIT_DEG:g}° (°)",
            "paper EG (°)",
        ]
    )
    for b in boundary:
        md.append(
            f"| {b['ramp_rate_deg_s']:g} | {b['group']} | {'yes' if b['fell'] else 'no'} | "
            f"{fmt(b['fell_at_s'])} | {fmt(b['bench_tilt_at_fall_deg'], 1)} | "
            f"{fmt(b['max_bench_tilt_deg'], 1)} | {fmt(b['bench_tilt_at_robot_2deg'], 1)} | "
            f"{fmt(b['paper_EG_fall_tilt_deg'], 0)} |"
        )
    text = _with_best(md, ramp_best_line(boundary))
    write_table(out, "boundary", header, rows, text)
    return text, boundary


def table5(out: Path, runs: list[RunResult]) -> str:
    """Table 5: the random Euler-angle bench, min / mean / max theta_z and eta."""
    header = ["group", "min_tilt_deg", "mean_tilt_deg", "max_tilt_deg", "eta_PF", "eta_CG"]
    header += ["paper_min", "paper_mean", "paper_max", "paper_eta_PF"]
    rows = []
    md = ["**Table 5.** Random Euler-angle bench: θz (°) and η (%), ours (paper, real robot).\n"]
    md += md_header(["group", "θz,min", "mean θz", "θz,max", "η_PF", "η_CG"])
    for r in runs:
        y = np.asarray(logged(r)["bench" if r.group == "PF" else "robot"])
        p = PAPER_TABLE5.get(r.group, (None, None, None, None))
        row: list[Any] = [
            r.group,
            float(y.min()),
            r.mean_tilt_deg,
            float(y.max()),
            r.eta_pf,
            r.eta_cg,
            *p,
        ]
        rows.append([clean(v) for v in row])
        md.append(
            f"| {r.group} | {fmt(row[1])} ({fmt(p[0])}) | {fmt(row[2])} ({fmt(p[1])}) | "
            f"{fmt(row[3])} ({fmt(p[2])}) | {fmt(r.eta_pf)} ({fmt(p[3])}) | {fmt(r.eta_cg)} |"
        )
    tilts = {r.group: r.mean_tilt_deg for r in runs}
    by_group = {g: [tilts[g]] for g in TILT_RIVALS if g in tilts}
    text = _with_best(md, best_line(by_group, "θz", False, "runs"))
    write_table(out, "table5_random", header, rows, text)
    return text


def load_rig_table4(path: Path) -> list[dict[str, Any]]:
    """``rig_table4``'s rows (ValueError with the reason if the file is not one)."""
    try:
        rows = json.loads(path.read_text())["rows"]
        for r in rows:
            _ = (
                r["condition"],
                r["group"],
                r["min_tilt_deg"],
                r["mean_tilt_deg"],
                r["max_tilt_deg"],
            )
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"--rig-table4 {path}: not a rig_table4 JSON ({exc})") from None
    return rows


def _rig_cell(rig: list[dict[str, Any]] | None, cond: str, group: str) -> str:
    row = next((r for r in rig or [] if (r["condition"], r["group"]) == (cond, group)), None)
    if row is None:
        return "-"
    eta = f", η_PF {fmt(row.get('eta_PF'), 1)}" if row.get("eta_PF") is not None else ""
    return f"{fmt(row['min_tilt_deg'])} / {fmt(row['mean_tilt_deg'])} / {fmt(row['max_tilt_deg'])}{eta}"


def _table4_row(r: RunResult, pf_mean: float | None) -> tuple[list[Any], str]:
    """One Table 4 row (values, markdown line) beside the paper's real robot."""
    # Table 4 runs all name their condition (RunResult.condition is None for the others).
    paper = PAPER_TABLE4[r.condition].get(r.group)  # type: ignore[index]  # set: see above
    p_eta = PAPER_TABLE4_ETA[r.condition] if r.group == "EG" else (None, None)  # type: ignore[index]  # set
    p_pf = PAPER_TABLE4[r.condition]["PF"].mean_deg  # type: ignore[index]  # set
    ratio = r.mean_tilt_deg / pf_mean if pf_mean else None
    p = (paper.min_deg, paper.mean_deg, paper.max_deg) if paper else (None, None, None)
    p_ratio = paper.mean_deg / p_pf if paper else None
    row: list[Any] = [r.condition, r.group, r.min_tilt_deg, r.mean_tilt_deg, r.max_tilt_deg]
    row += [r.eta_pf, r.eta_cg, ratio, *p, *p_eta, p_ratio]
    line = (
        f"| {r.condition} | {r.group} | {fmt(row[2])} ({fmt(p[0])}) | {fmt(row[3])} ({fmt(p[1])})"
        f" | {fmt(row[4])} ({fmt(p[2])}) | {fmt(r.eta_pf, 1)} ({fmt(p_eta[0], 1)}) | "
        f"{fmt(r.eta_cg, 1)} ({fmt(p_eta[1], 1)}) | {fmt(ratio, 3)} ({fmt(p_ratio, 3)}) | "
    )
    return [clean(v) for v in row], line


def table4(
    out: Path, runs: list[RunResult], rig: list[dict[str, Any]] | None = None
) -> tuple[str, list[dict[str, Any]]]:
    """Table 4: the named real-robot conditions in the sim (and, where given, on the emulated
    rig) beside the paper's real-world figures."""
    header = ["condition", "group", "min_tilt_deg", "mean_tilt_deg", "max_tilt_deg", "eta_PF"]
    header += ["eta_CG", "ratio_to_PF", "paper_min", "paper_mean", "paper_max"]
    header += ["paper_eta_PF", "paper_eta_CG", "paper_ratio_to_PF"]
    pf = {r.condition: r.mean_tilt_deg for r in runs if r.group == "PF"}
    rows, md = [], ["**Table 4.** Real-robot conditions (sim): θz (°), η (%), θz / θz,PF; "
                    "the paper's real robot in brackets.\n"]  # fmt: skip
    md += md_header(
        [
            "cond.",
            "group",
            "θz,min",
            "mean θz",
            "θz,max",
            "η_PF",
            "η_CG",
            "/ PF",
            "emulated rig: min / mean / max",
        ]
    )
    for r in runs:
        row, line = _table4_row(r, pf.get(r.condition))
        rows.append(row)
        md.append(line + f"{_rig_cell(rig, r.condition, r.group)} |")  # type: ignore[arg-type]  # as above
    if rig:
        md.append(
            "\nEmulated rig: `rig_table4` (the hardware nodes on emulated devices, real time)."
        )
    names = sorted({r.condition for r in runs})  # type: ignore[type-var]  # Table 4 runs
    tilts = {(r.condition, r.group): r.mean_tilt_deg for r in runs}
    by_group = {g: [tilts.get((n, g)) for n in names] for g in TABLE4_GROUPS if g != "PF"}
    text = _with_best(md, best_line(by_group, "θz", False, "conditions", " in the sim"))
    write_table(out, "table4_real", header, rows, text)
    return text, [dict(zip(header, row, strict=True)) for row in rows]


def small_tilts_table(out: Path, data: dict[str, list[dict[str, Any]]]) -> str:
    """The small-tilt bins (:func:`aggregate.small_tilt_bins`) as a table."""
    rows = [list(b.values()) for bins in data.values() for b in bins]
    md = [
        "**Small tilts.** η_PF by bench tilt bin, pooled over the Table 1 runs (per sample, Eq. 9).\n"
    ]
    md += md_header(
        [
            "group",
            "bench tilt bin (°)",
            "samples",
            "mean bench (°)",
            "mean robot (°)",
            "η_PF of means (%)",
            "median sample η_PF (%)",
        ]
    )
    for row in rows:
        hi = "∞" if row[2] is None else f"{row[2]:g}"
        md.append(
            f"| {row[0]} | [{row[1]:g}, {hi}) | {row[3]} | {fmt(row[4])} | {fmt(row[5])} | "
            f"{fmt(row[6], 1)} | {fmt(row[7], 1)} |"
        )
    by_group = {g: [b["eta_PF_of_means"] for b in bins] for g, bins in data.items()}
    text = _with_best(md, best_line(by_group, "η_PF", True, "tilt bins"))
    write_table(out, "small_tilts", header=SMALL_TILT_COLUMNS, rows=rows, md=text)
    return text
