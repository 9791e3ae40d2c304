"""The paper's simulation experiments, reproduced for PF, CG, EG, REF19 and LEVEL, in one folder.

    python -m doggo_sim.experiments.report --out reports/latest [--seconds 30] [--policy PATH] [--quick]
                               [--workers N] [--ray-address ADDR]

(``ros2 run doggo_sim report`` on a ROS machine.)  One batch of evaluation runs
(:func:`doggo_sim.experiments.evaluate.run_specs`: every local core by default, or Ray), then:

* Tables 1-3 (``table1_mean_tilts``, ``table2_eta_EG``, ``table3_eta_REF19`` and the same for
  LEVEL, ``table2L_eta_LEVEL``): 18 conditions (delta x epsilon), sine bench, ``--seconds`` per
  run, seed ``--seed``; our number beside the paper's in every cell of the markdown;
* Table 4 (``table4_real``): PF, CG, EG and LEVEL at the named conditions ``real10`` /
  ``real20`` (the paper's real-robot runs, motor period 10 / 20 s; two motor periods each):
  min / mean / max theta_z, eta and CG / PF beside the paper's real-world figures;
* Figure 10 (``fig10_robustness``): EG, REF19 and LEVEL with trunk mass 3 / 5 kg and observed
  velocities / torques scaled by e_v, e_t = 0.5 / 2 against the baseline (4.16 kg, e = 1), at
  delta = 100 and every epsilon; the baseline runs are the Table 1 runs;
* Figures 11-12 (``boundary``): ramp bench at 1 and 5 deg/s up to 45 deg, each run lasting until
  the ramp has ended plus 10 s (``--quick``: at most ``--seconds``); the bench tilt at the fall;
* Table 5 (``table5_random``): random Euler-angle bench, min / mean / max theta_z and eta;
* small tilts (``small_tilts``): per-sample eta_PF of the Table 1 runs binned by bench tilt
  (bins from 0 to 0.5, 1, 1.5 deg and up): how the controllers behave below 1.5 deg;
* figures (PNG): ``fig6_timeseries``, ``fig7_tilt_vs_bench``, ``fig8_9_eta_distributions``,
  ``fig10_robustness``, ``fig11_12_ramp``, ``fig19_random``, ``small_tilts``;
* ``summary.md`` (every table, the figures and the plain statement of where LEVEL or REF19
  beat EG), ``report.json`` (everything, machine-readable) and ``runs.json`` (every run).

Each table is written as ``.csv``, ``.json`` and ``.md``.  The paper's Table 4/5 numbers are
from its real robot; ours are simulated and are put beside them only for scale.
``--quick``: 2 conditions of Tables 1-3, one robustness condition, 5 s runs unless
``--seconds`` is given (for tests and smoke runs).
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import math
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from doggo_sim.experiments.conditions import NAMED_CONDITIONS, PAPER_TABLE4, PAPER_TABLE4_ETA
from doggo_sim.experiments.evaluate import (
    PAPER_CONDITIONS,
    PAPER_EPSILONS,
    RunResult,
    RunSpec,
    add_eta_cg,
    results_json,
    run_specs,
    sim_description,
)
from doggo_sim.physics.world import SimConfig

GROUPS = ("PF", "CG", "EG", "REF19", "LEVEL")
TABLE4_GROUPS = ("PF", "CG", "EG", "LEVEL")
CONTROLLED = ("EG", "REF19", "LEVEL")
COLORS = {
    "PF": "k",
    "CG": "tab:gray",
    "EG": "tab:blue",
    "REF19": "tab:orange",
    "LEVEL": "tab:green",
}

#: Table 1 of the paper: mean theta_z [deg] of PF, CG, REF19, EG.
PAPER_TABLE1: dict[tuple[int, int], dict[str, float]] = {
    (d, e): dict(zip(("PF", "CG", "REF19", "EG"), v, strict=True))
    for (d, e), v in {
        (50, 45): (4.11, 5.27, 2.21, 2.08),
        (50, 90): (5.45, 6.87, 3.20, 2.32),
        (50, 120): (6.94, 8.08, 3.69, 2.53),
        (80, 45): (4.01, 5.06, 2.75, 1.87),
        (80, 90): (5.34, 6.94, 3.07, 1.50),
        (80, 120): (6.70, 8.22, 3.72, 2.29),
        (100, 45): (4.01, 5.13, 2.52, 1.78),
        (100, 90): (5.25, 7.21, 3.02, 1.55),
        (100, 120): (6.59, 8.07, 4.08, 2.27),
        (120, 45): (3.74, 4.89, 2.38, 1.67),
        (120, 90): (5.74, 7.13, 3.27, 2.20),
        (120, 120): (6.63, 8.45, 3.87, 2.23),
        (160, 45): (4.03, 6.10, 3.17, 1.80),
        (160, 90): (6.38, 8.86, 4.25, 2.25),
        (160, 120): (6.69, 9.02, 3.83, 2.04),
        (200, 45): (3.72, 5.96, 2.53, 1.67),
        (200, 90): (6.39, 8.13, 3.55, 2.16),
        (200, 120): (6.75, 8.85, 3.99, 2.13),
    }.items()
}
#: Tables 2 (EG) and 3 (REF19) of the paper: (eta_PF, eta_CG) [%].
PAPER_ETA: dict[str, dict[tuple[int, int], tuple[float, float]]] = {
    "EG": {
        (50, 45): (49.37, 60.47),
        (50, 90): (57.47, 66.31),
        (50, 120): (63.58, 68.71),
        (80, 45): (53.49, 63.15),
        (80, 90): (71.89, 78.38),
        (80, 120): (65.85, 72.17),
        (100, 45): (55.52, 65.26),
        (100, 90): (70.54, 78.53),
        (100, 120): (65.56, 71.89),
        (120, 45): (55.32, 65.85),
        (120, 90): (61.72, 69.19),
        (120, 120): (66.36, 73.61),
        (160, 45): (55.32, 70.48),
        (160, 90): (64.70, 74.56),
        (160, 120): (69.46, 77.36),
        (200, 45): (55.18, 72.03),
        (200, 90): (66.21, 73.45),
        (200, 120): (68.48, 75.88),
    },
    "REF19": {
        (50, 45): (46.33, 58.14),
        (50, 90): (41.20, 53.35),
        (50, 120): (46.19, 54.29),
        (80, 45): (31.32, 45.57),
        (80, 90): (42.45, 55.72),
        (80, 120): (44.41, 54.69),
        (100, 45): (37.07, 50.81),
        (100, 90): (42.41, 58.06),
        (100, 120): (38.15, 49.49),
        (120, 45): (36.30, 51.28),
        (120, 90): (42.96, 54.08),
        (120, 120): (41.60, 54.18),
        (160, 45): (31.23, 47.96),
        (160, 90): (33.33, 51.99),
        (160, 120): (42.81, 57.58),
        (200, 45): (32.02, 57.57),
        (200, 90): (44.46, 56.35),
        (200, 120): (40.92, 54.94),
    },
}
#: Table 5 of the paper (real robot, random Euler-angle bench): min, mean, max theta_z, eta_PF.
PAPER_TABLE5: dict[str, tuple[float, float, float, float | None]] = {
    "PF": (0.02, 4.30, 9.30, None),
    "EG": (0.04, 1.84, 5.66, 57.27),
}
#: Figs. 11-12: bench tilt [deg] at which EG falls, by ramp rate [deg/s] (text of Sec. 4.1).
PAPER_FALL_TILT = {1.0: 33.0, 5.0: 25.0}

ROBUST_VARIANTS: tuple[tuple[str, dict[str, float]], ...] = (
    ("baseline", {}),
    ("m=3 kg", {"trunk_mass_kg": 3.0}),
    ("m=5 kg", {"trunk_mass_kg": 5.0}),
    ("e_v=0.5", {"velocity_scale": 0.5}),
    ("e_v=2", {"velocity_scale": 2.0}),
    ("e_t=0.5", {"torque_scale": 0.5}),
    ("e_t=2", {"torque_scale": 2.0}),
)
RAMP_RATES = (1.0, 5.0)
RAMP_LIMIT_DEG = 45.0
SMALL_TILT_EDGES = (0.0, 0.5, 1.0, 1.5, 3.0, 6.0, math.inf)


# ------------------------------------------------------------------------------------------
# Plan
# ------------------------------------------------------------------------------------------
def plan(
    seconds: float,
    seed: int,
    policy: str | None,
    quick: bool,
    ref19_model: str | None = None,
    latency_steps: int = 0,
) -> dict[str, list[RunSpec]]:
    """Every run of the report, by experiment (every controller sees its observations
    ``latency_steps`` control periods late; LEVEL uses the gains tuned for that delay)."""
    conds = [(100.0, 90.0), (50.0, 45.0)] if quick else list(PAPER_CONDITIONS)
    robust_conds = [(100.0, 90.0)] if quick else [(100.0, e) for e in PAPER_EPSILONS]

    def spec(d, e, g, secs, **kw) -> RunSpec:
        return RunSpec(
            d,
            e,
            g,
            seed,
            secs,
            policy=policy if g == "EG" else None,
            ref19_model=ref19_model if g == "REF19" else None,
            latency_steps=latency_steps,
            **kw,
        )

    out: dict[str, list[RunSpec]] = {}
    out["table"] = [spec(d, e, g, seconds, record_series=True) for d, e in conds for g in GROUPS]
    out["robust"] = [
        spec(d, e, g, seconds, **kw)
        for name, kw in ROBUST_VARIANTS
        if kw
        for d, e in robust_conds
        for g in CONTROLLED
    ]
    out["ramp"] = []
    for rate in RAMP_RATES:
        secs = RAMP_LIMIT_DEG / rate + 10.0
        if quick:
            secs = min(secs, seconds)
        for g in ("CG", *CONTROLLED):
            out["ramp"].append(
                spec(
                    100.0,
                    90.0,
                    g,
                    secs,
                    disturbance="ramp",
                    ramp_rate_deg_s=rate,
                    record_series=True,
                )
            )
    out["random"] = [
        spec(100.0, 90.0, g, seconds, disturbance="random", record_series=True) for g in GROUPS
    ]
    out["real"] = [
        spec(
            c.delta_deg_s,
            c.epsilon_deg,
            g,
            min(seconds, 5.0) if quick else 2 * 360.0 / c.delta_deg_s,
            amplitude_m=c.amplitude_m,
            condition=c.name,
        )
        for c in NAMED_CONDITIONS.values()
        for g in TABLE4_GROUPS
    ]
    return out


def _robust_name(s: RunSpec) -> str:
    for name, kw in ROBUST_VARIANTS:
        if kw and all(getattr(s, k) == v for k, v in kw.items()):
            return name
    return "baseline"


# ------------------------------------------------------------------------------------------
# Tables
# ------------------------------------------------------------------------------------------
def _f(v: float | None, nd: int = 2) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.{nd}f}"


def _write(out: Path, name: str, header: list[str], rows: list[list[Any]], md: str) -> None:
    with (out / f"{name}.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    (out / f"{name}.json").write_text(
        json.dumps({"columns": header, "rows": rows}, indent=1, allow_nan=False, default=str)
    )
    (out / f"{name}.md").write_text(md + "\n")


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def table1(out: Path, tab: dict, conds: list) -> str:
    deltas = sorted({d for d, _ in conds})
    header = ["delta_deg_s"]
    for e in PAPER_EPSILONS:
        for g in GROUPS:
            header += [f"eps{e:g}_{g}", f"eps{e:g}_{g}_paper"]
    rows, md = [], []
    md.append("**Table 1.** Mean tilt θz (°) under the vibration conditions: ours (paper).\n")
    md.append(
        "| δ (°/s) | " + " | ".join(f"ε={e:g}° {g}" for e in PAPER_EPSILONS for g in GROUPS) + " |"
    )
    md.append("|---" * (1 + len(PAPER_EPSILONS) * len(GROUPS)) + "|")
    for d in deltas:
        row: list[Any] = [d]
        cells = []
        for e in PAPER_EPSILONS:
            paper = PAPER_TABLE1.get((int(d), int(e)), {})
            for g in GROUPS:
                r = tab.get((d, e, g))
                ours = r.mean_tilt_deg if r else None
                row += [_clean(ours), paper.get(g)]
                cells.append(f"{_f(ours)} ({_f(paper.get(g))})")
        rows.append(row)
        md.append(f"| {d:g} | " + " | ".join(cells) + " |")
    text = "\n".join(md)
    _write(out, "table1_mean_tilts", header, rows, text)
    return text


def table_eta(out: Path, tab: dict, conds: list, group: str, name: str, title: str) -> str:
    deltas = sorted({d for d, _ in conds})
    paper = PAPER_ETA.get(group, {})
    header = ["delta_deg_s"]
    for e in PAPER_EPSILONS:
        header += [f"eps{e:g}_eta_PF", f"eps{e:g}_eta_PF_paper"]
        header += [f"eps{e:g}_eta_CG", f"eps{e:g}_eta_CG_paper"]
    md = [f"**{title}** Mean balance efficiencies η_PF and η_CG of {group} (%): ours (paper).\n"]
    md.append(
        "| δ (°/s) | "
        + " | ".join(f"ε={e:g}° η_{k}" for e in PAPER_EPSILONS for k in ("PF", "CG"))
        + " |"
    )
    md.append("|---" * (1 + 2 * len(PAPER_EPSILONS)) + "|")
    rows = []
    for d in deltas:
        row: list[Any] = [d]
        cells = []
        for e in PAPER_EPSILONS:
            r = tab.get((d, e, group))
            p = paper.get((int(d), int(e)), (None, None))
            for k, v in enumerate((r.eta_pf if r else None, r.eta_cg if r else None)):
                row += [_clean(v), p[k]]
                cells.append(f"{_f(v)} ({_f(p[k])})")
        rows.append(row)
        md.append(f"| {d:g} | " + " | ".join(cells) + " |")
    text = "\n".join(md)
    _write(out, name, header, rows, text)
    return text


# ------------------------------------------------------------------------------------------
# Per-sample series
# ------------------------------------------------------------------------------------------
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
    eta = f", η_PF {_f(row.get('eta_PF'), 1)}" if row.get("eta_PF") is not None else ""
    return (
        f"{_f(row['min_tilt_deg'])} / {_f(row['mean_tilt_deg'])} / {_f(row['max_tilt_deg'])}{eta}"
    )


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
    md += ["| cond. | group | θz,min | mean θz | θz,max | η_PF | η_CG | / PF | emulated rig: "
           "min / mean / max |", "|---" * 9 + "|"]  # fmt: skip
    for r in runs:
        paper = PAPER_TABLE4[r.condition].get(r.group)
        p_eta = PAPER_TABLE4_ETA[r.condition] if r.group == "EG" else (None, None)
        p_pf = PAPER_TABLE4[r.condition]["PF"].mean_deg
        ratio = r.mean_tilt_deg / pf[r.condition] if pf.get(r.condition) else None
        p = (paper.min_deg, paper.mean_deg, paper.max_deg) if paper else (None, None, None)
        p_ratio = paper.mean_deg / p_pf if paper else None
        row = [r.condition, r.group, r.min_tilt_deg, r.mean_tilt_deg, r.max_tilt_deg]
        row += [r.eta_pf, r.eta_cg, ratio, *p, *p_eta, p_ratio]
        rows.append([_clean(v) for v in row])
        md.append(
            f"| {r.condition} | {r.group} | {_f(row[2])} ({_f(p[0])}) | {_f(row[3])} ({_f(p[1])})"
            f" | {_f(row[4])} ({_f(p[2])}) | {_f(r.eta_pf, 1)} ({_f(p_eta[0], 1)}) | "
            f"{_f(r.eta_cg, 1)} ({_f(p_eta[1], 1)}) | {_f(ratio, 3)} ({_f(p_ratio, 3)}) | "
            f"{_rig_cell(rig, r.condition, r.group)} |"
        )
    if rig:
        md.append(
            "\nEmulated rig: `rig_table4` (the hardware nodes on emulated devices, real time)."
        )
    _write(out, "table4_real", header, rows, "\n".join(md))
    return "\n".join(md), [dict(zip(header, row, strict=True)) for row in rows]


def sample_eta(r: RunResult, ref: RunResult | None = None, min_ref_deg: float = 0.0) -> np.ndarray:
    """Per-sample eta [%] of a run against its bench (ref None) or against a CG run (Eq. 9/10)."""
    rob = np.asarray(r.series["robot"])
    base = np.asarray(r.series["bench"] if ref is None else ref.series["robot"])
    n = min(len(rob), len(base))
    rob, base = rob[:n], base[:n]
    ok = base > max(min_ref_deg, 1e-9)
    return 100.0 * (base[ok] - rob[ok]) / base[ok]


def small_tilts(out: Path, tab: dict) -> tuple[str, dict]:
    edges = SMALL_TILT_EDGES
    header = ["group", "bin_lo_deg", "bin_hi_deg", "samples", "mean_bench_deg", "mean_robot_deg"]
    header += ["eta_PF_of_means", "median_sample_eta_PF"]
    rows, data = [], {}
    for g in ("CG", *CONTROLLED):
        bench = np.concatenate(
            [np.asarray(r.series["bench"]) for k, r in tab.items() if k[2] == g] or [np.zeros(0)]
        )
        robot = np.concatenate(
            [np.asarray(r.series["robot"]) for k, r in tab.items() if k[2] == g] or [np.zeros(0)]
        )
        data[g] = []
        for lo, hi in itertools.pairwise(edges):
            m = (bench >= lo) & (bench < hi)
            n = int(m.sum())
            if n:
                mb, mr = float(bench[m].mean()), float(robot[m].mean())
                eta = 100.0 * (mb - mr) / mb if mb > 0 else None
                pos = m & (bench > 1e-9)
                med = (
                    float(np.median(100.0 * (bench[pos] - robot[pos]) / bench[pos]))
                    if pos.any()
                    else None
                )
            else:
                mb = mr = eta = med = None
            row = [g, lo, None if math.isinf(hi) else hi, n, mb, mr, eta, med]
            rows.append([_clean(v) for v in row])
            data[g].append(dict(zip(header, rows[-1], strict=True)))
    md = [
        "**Small tilts.** η_PF by bench tilt bin, pooled over the Table 1 runs (per sample, Eq. 9).\n"
    ]
    md.append(
        "| group | bench tilt bin (°) | samples | mean bench (°) | mean robot (°) | η_PF of means (%) | median sample η_PF (%) |"
    )
    md.append("|---|---|---|---|---|---|---|")
    for row in rows:
        hi = "∞" if row[2] is None else f"{row[2]:g}"
        md.append(
            f"| {row[0]} | [{row[1]:g}, {hi}) | {row[3]} | {_f(row[4])} | {_f(row[5])} | "
            f"{_f(row[6], 1)} | {_f(row[7], 1)} |"
        )
    text = "\n".join(md)
    _write(out, "small_tilts", header, rows, text)
    return text, data


# ------------------------------------------------------------------------------------------
# Figures
# ------------------------------------------------------------------------------------------
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def fig6(out: Path, tab: dict, cond: tuple[float, float]) -> None:
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4), gridspec_kw={"width_ratios": [2, 1]})
    for g in GROUPS:
        r = tab.get((*cond, g))
        if r is None:
            continue
        t = np.asarray(r.series["t"])
        y = np.asarray(r.series["bench" if g == "PF" else "robot"])
        a.plot(t, y, label=g, color=COLORS[g], lw=1)
        if g != "PF":
            b.plot(r.series["bench"], r.series["robot"], ".", ms=1, color=COLORS[g], label=g)
    lim = max([max(tab[k].series["bench"] or [1]) for k in tab if k[:2] == cond] + [1])
    b.plot([0, lim], [0, lim], "k--", lw=0.8)
    a.set(xlabel="t (s)", ylabel="θz (°)", title=f"δ={cond[0]:g}°/s, ε={cond[1]:g}°")
    b.set(xlabel="θz,PF (°)", ylabel="θz,robot (°)", title="balance vs bench tilt")
    a.legend(ncol=5, fontsize=8)
    b.legend(fontsize=8, markerscale=8)
    fig.tight_layout()
    fig.savefig(out / "fig6_timeseries.png", dpi=110)
    plt.close(fig)


def fig7(out: Path, tab: dict) -> None:
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    edges = np.arange(0.0, 16.5, 0.5)
    for g in ("CG", *CONTROLLED):
        runs = [r for k, r in tab.items() if k[2] == g]
        if not runs:
            continue
        bench = np.concatenate([r.series["bench"] for r in runs])
        robot = np.concatenate([r.series["robot"] for r in runs])
        idx = np.digitize(bench, edges)
        xs, ys = [], []
        for i in np.unique(idx):
            m = idx == i
            if m.sum() >= 20:
                xs.append(bench[m].mean())
                ys.append(robot[m].mean())
        a.plot(xs, ys, "o-", ms=3, color=COLORS[g], label=g)
        b.plot(
            [r.mean_bench_tilt_deg for r in runs],
            [r.mean_tilt_deg for r in runs],
            "o",
            color=COLORS[g],
            label=g,
        )
    for ax in (a, b):
        lo, hi = ax.get_xlim()
        ax.plot([0, hi], [0, hi], "k--", lw=0.8)
        ax.legend(fontsize=8)
    a.set(
        xlabel="bench tilt θz,PF (°), 0.5° bins", ylabel="mean robot tilt (°)", title="all samples"
    )
    b.set(xlabel="mean bench tilt (°)", ylabel="mean robot tilt (°)", title="per condition")
    fig.tight_layout()
    fig.savefig(out / "fig7_tilt_vs_bench.png", dpi=110)
    plt.close(fig)


def fig8_9(out: Path, tab: dict, conds: list) -> None:
    plt = _plt()
    fig, axes = plt.subplots(len(CONTROLLED), 2, figsize=(14, 3.2 * len(CONTROLLED)), squeeze=False)
    labels = [f"{d:g}/{e:g}" for d, e in conds]
    for i, g in enumerate(CONTROLLED):
        for j, kind in enumerate(("CG", "PF")):
            data = []
            for d, e in conds:
                r = tab.get((d, e, g))
                ref = tab.get((d, e, "CG")) if kind == "CG" else None
                if r is None or (kind == "CG" and ref is None):
                    data.append(np.zeros(0))
                    continue
                data.append(sample_eta(r, ref))
            ax = axes[i][j]
            ax.boxplot([x if len(x) else [np.nan] for x in data], showfliers=False)
            ax.set_xticks(range(1, len(labels) + 1), labels, rotation=60, fontsize=7)
            ax.set_ylim(-100, 100)
            ax.axhline(0, color="k", lw=0.5)
            ax.set_title(f"{g}: per-sample η_{kind} (%)", fontsize=9)
    axes[-1][0].set_xlabel("δ (°/s) / ε (°)")
    fig.tight_layout()
    fig.savefig(out / "fig8_9_eta_distributions.png", dpi=110)
    plt.close(fig)


def fig10(out: Path, robust: dict) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(10, 4))
    names = [n for n, _ in ROBUST_VARIANTS]
    w = 0.8 / len(CONTROLLED)
    for k, g in enumerate(CONTROLLED):
        vals = [robust.get(n, {}).get(g, {}).get("mean_eta_pf") for n in names]
        ax.bar(
            np.arange(len(names)) + (k - 1) * w,
            [v if v is not None else np.nan for v in vals],
            w,
            label=g,
            color=COLORS[g],
        )
    ax.set_xticks(range(len(names)), names)
    ax.set_ylabel("mean η_PF (%)")
    ax.set_title("Robustness: trunk mass and observed velocity / torque scaling (δ=100°/s)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fig10_robustness.png", dpi=110)
    plt.close(fig)


def fig_ramp(out: Path, ramp: list[RunResult], specs: list[RunSpec]) -> None:
    plt = _plt()
    fig, axes = plt.subplots(1, len(RAMP_RATES), figsize=(12, 4), squeeze=False)
    for ax, rate in zip(axes[0], sorted(RAMP_RATES, reverse=True), strict=False):
        bench_done = False
        for s, r in zip(specs, ramp, strict=True):
            if s.ramp_rate_deg_s != rate:
                continue
            if not bench_done:
                ax.plot(r.series["t"], r.series["bench"], "k", lw=1, label="PF (bench)")
                bench_done = True
            ax.plot(r.series["t"], r.series["robot"], color=COLORS[r.group], lw=1, label=r.group)
            if r.fell and r.fell_at_s is not None:
                ax.plot(r.fell_at_s, r.bench_tilt_at_fall_deg, "x", color=COLORS[r.group], ms=10)
        ax.set(xlabel="t (s)", ylabel="θz (°)", title=f"ramp {rate:g}°/s (x: bench tilt at fall)")
        ax.set_ylim(0, 60)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig11_12_ramp.png", dpi=110)
    plt.close(fig)


def fig_random(out: Path, runs: list[RunResult]) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(11, 3.5))
    for r in runs:
        y = r.series["bench" if r.group == "PF" else "robot"]
        ax.plot(r.series["t"], y, color=COLORS[r.group], lw=1, label=r.group)
    ax.set(xlabel="t (s)", ylabel="θz (°)", title="random Euler-angle bench (Table 5)")
    ax.legend(ncol=5, fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig19_random.png", dpi=110)
    plt.close(fig)


def fig_small(out: Path, data: dict) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4))
    for g, rows in data.items():
        labels = [
            f"[{r['bin_lo_deg']:g},{'∞' if r['bin_hi_deg'] is None else format(r['bin_hi_deg'], 'g')})"
            for r in rows
        ]
        vals = [r["eta_PF_of_means"] if r["eta_PF_of_means"] is not None else np.nan for r in rows]
        ax.plot(labels, vals, "o-", color=COLORS[g], label=g)
    ax.axhline(0, color="k", lw=0.5)
    ax.set(xlabel="bench tilt bin (°)", ylabel="η_PF of bin means (%)", title="small tilts")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "small_tilts.png", dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------------------
# Report
# ------------------------------------------------------------------------------------------
def _mean(vals: list[float | None]) -> float | None:
    v = [x for x in vals if x is not None and math.isfinite(x)]
    return sum(v) / len(v) if v else None


def build(
    out: Path,
    seconds: float = 30.0,
    policy: str | None = None,
    quick: bool = False,
    seed: int = 0,
    workers: int | None = None,
    ray_address: str | None = None,
    progress: bool = True,
    ref19_model: str | None = None,
    rig_table4: list[dict[str, Any]] | None = None,
    latency_steps: int = 0,
) -> dict[str, Any]:
    """Run every experiment and write the report folder; returns the report.json document."""
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    exps = plan(seconds, seed, policy, quick, ref19_model, latency_steps)
    # Long runs first so that the pool ends together; results come back in spec order.
    order = [
        (name, i)
        for name in ("ramp", "real", "table", "robust", "random")
        for i in range(len(exps[name]))
    ]
    flat = [exps[name][i] for name, i in order]
    results = run_specs(flat, workers, progress, ray_address)
    by: dict[str, list[RunResult]] = {k: [None] * len(v) for k, v in exps.items()}  # type: ignore[misc]
    for (name, i), r in zip(order, results, strict=True):
        by[name][i] = r
    wall = time.perf_counter() - t0
    for name in ("table", "random", "real"):
        add_eta_cg(by[name])
    # CG for the robustness runs: the Table 1 CG run of the same condition (unchanged robot).
    add_eta_cg([r for r in by["table"] if r.group == "CG"] + by["robust"])
    tab = {(r.delta_deg_s, r.epsilon_deg, r.group): r for r in by["table"]}
    conds = sorted({(r.delta_deg_s, r.epsilon_deg) for r in by["table"]})

    md_parts: list[str] = []
    md_parts.append(table1(out, tab, conds))
    md_parts.append(table_eta(out, tab, conds, "EG", "table2_eta_EG", "Table 2."))
    md_parts.append(table_eta(out, tab, conds, "REF19", "table3_eta_REF19", "Table 3."))
    md_parts.append(table_eta(out, tab, conds, "LEVEL", "table2L_eta_LEVEL", "Table 2L (ours)."))

    # Group means over the conditions.
    group_means = {}
    for g in GROUPS:
        rs = [tab[(d, e, g)] for d, e in conds if (d, e, g) in tab]
        group_means[g] = {
            "mean_tilt_deg": _mean([r.mean_tilt_deg for r in rs]),
            "mean_eta_pf": _mean([r.eta_pf for r in rs]),
            "mean_eta_cg": _mean([r.eta_cg for r in rs]),
            "min_eta_pf": min((r.eta_pf for r in rs if r.eta_pf is not None), default=None),
            "max_eta_pf": max((r.eta_pf for r in rs if r.eta_pf is not None), default=None),
            "falls": sum(r.fell for r in rs),
        }

    # Robustness (Fig. 10).
    robust: dict[str, dict[str, dict[str, Any]]] = {}
    rconds = sorted({(r.delta_deg_s, r.epsilon_deg) for r in by["robust"]}) or [(100.0, 90.0)]
    for name, _ in ROBUST_VARIANTS:
        robust[name] = {}
        for g in CONTROLLED:
            if name == "baseline":
                rs = [tab[(d, e, g)] for d, e in rconds if (d, e, g) in tab]
            else:
                rs = [
                    r
                    for s, r in zip(exps["robust"], by["robust"], strict=True)
                    if s.group == g and _robust_name(s) == name
                ]
            robust[name][g] = {
                "mean_tilt_deg": _mean([r.mean_tilt_deg for r in rs]),
                "mean_eta_pf": _mean([r.eta_pf for r in rs]),
                "mean_eta_cg": _mean([r.eta_cg for r in rs]),
                "falls": sum(r.fell for r in rs),
                "runs": len(rs),
            }
    header = ["variant", "group", "mean_tilt_deg", "mean_eta_PF", "mean_eta_CG", "falls", "runs"]
    rows = [
        [
            n,
            g,
            *(_clean(robust[n][g][k]) for k in ("mean_tilt_deg", "mean_eta_pf", "mean_eta_cg")),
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
        md.append(
            f"| {n} | "
            + " | ".join(
                f"{_f(robust[n][g]['mean_tilt_deg'])} | {_f(robust[n][g]['mean_eta_pf'], 1)}"
                + (" (fell)" if robust[n][g]["falls"] else "")
                for g in CONTROLLED
            )
            + " |"
        )
    md_parts.append("\n".join(md))
    _write(out, "fig10_robustness", header, rows, md_parts[-1])

    # Boundary tests (Figs. 11-12).
    header = ["ramp_rate_deg_s", "group", "seconds", "fell", "fell_at_s", "bench_tilt_at_fall_deg"]
    header += ["max_bench_tilt_deg", "paper_EG_fall_tilt_deg"]
    rows, boundary = [], []
    for s, r in zip(exps["ramp"], by["ramp"], strict=True):
        row = [
            s.ramp_rate_deg_s,
            r.group,
            s.seconds,
            r.fell,
            r.fell_at_s,
            r.bench_tilt_at_fall_deg,
            max(r.series["bench"]) if r.series and r.series["bench"] else None,
            PAPER_FALL_TILT.get(s.ramp_rate_deg_s) if r.group == "EG" else None,
        ]
        rows.append([_clean(v) for v in row])
        boundary.append(dict(zip(header, rows[-1], strict=True)))
    md = [
        "**Figures 11-12.** Ramp bench: bench tilt at which the robot falls (paper, EG: ~33° at 1°/s, ~25° at 5°/s).\n"
    ]
    md.append(
        "| ramp (°/s) | group | fell | at (s) | bench tilt at fall (°) | max bench tilt (°) | paper EG (°) |"
    )
    md.append("|---|---|---|---|---|---|---|")
    for b in boundary:
        md.append(
            f"| {b['ramp_rate_deg_s']:g} | {b['group']} | {'yes' if b['fell'] else 'no'} | "
            f"{_f(b['fell_at_s'])} | {_f(b['bench_tilt_at_fall_deg'], 1)} | "
            f"{_f(b['max_bench_tilt_deg'], 1)} | {_f(b['paper_EG_fall_tilt_deg'], 0)} |"
        )
    md_parts.append("\n".join(md))
    _write(out, "boundary", header, rows, md_parts[-1])

    # Table 5 (random bench).
    header = ["group", "min_tilt_deg", "mean_tilt_deg", "max_tilt_deg", "eta_PF", "eta_CG"]
    header += ["paper_min", "paper_mean", "paper_max", "paper_eta_PF"]
    rows = []
    md = ["**Table 5.** Random Euler-angle bench: θz (°) and η (%), ours (paper, real robot).\n"]
    md.append("| group | θz,min | mean θz | θz,max | η_PF | η_CG |")
    md.append("|---|---|---|---|---|---|")
    for r in by["random"]:
        y = np.asarray(r.series["bench" if r.group == "PF" else "robot"])
        p = PAPER_TABLE5.get(r.group, (None, None, None, None))
        row = [r.group, float(y.min()), r.mean_tilt_deg, float(y.max()), r.eta_pf, r.eta_cg, *p]
        rows.append([_clean(v) for v in row])
        md.append(
            f"| {r.group} | {_f(row[1])} ({_f(p[0])}) | {_f(row[2])} ({_f(p[1])}) | "
            f"{_f(row[3])} ({_f(p[2])}) | {_f(r.eta_pf)} ({_f(p[3])}) | {_f(r.eta_cg)} |"
        )
    md_parts.append("\n".join(md))
    _write(out, "table5_random", header, rows, md_parts[-1])

    t4_md, t4_rows = table4(out, by["real"], rig_table4)
    md_parts.append(t4_md)

    small_md, small_data = small_tilts(out, tab)
    md_parts.append(small_md)

    # Figures.
    fig6(out, tab, (100.0, 90.0) if (100.0, 90.0) in conds else conds[0])
    fig7(out, tab)
    fig8_9(out, tab, conds)
    fig10(out, robust)
    fig_ramp(out, by["ramp"], exps["ramp"])
    fig_random(out, by["random"])
    fig_small(out, small_data)

    verdicts = _verdicts(tab, conds, group_means, robust, boundary, by["random"])
    doc = {
        "settings": {
            "seconds": seconds,
            "seed": seed,
            "quick": quick,
            "policy": policy,
            "ref19_model": results_ref19(flat),
            "latency_steps": latency_steps,
            "workers": workers,
            "ray_address": ray_address,
            "runs": len(flat),
            "wall_s": wall,
        },
        "sim": sim_description(),
        "table4": t4_rows,
        "group_means": group_means,
        "robustness": robust,
        "boundary": boundary,
        "small_tilts": small_data,
        "verdicts": verdicts,
    }
    (out / "report.json").write_text(json.dumps(doc, indent=1, default=_clean))
    (out / "runs.json").write_text(
        json.dumps(
            {
                "specs": [asdict(replace(s)) for s in flat],
                **results_json([_strip(r) for r in results]),
            },
            indent=1,
        )
    )
    _summary(out, doc, md_parts)
    return doc


def results_ref19(specs: list[RunSpec]) -> str | None:
    from doggo_sim.experiments.posture_q import default_model_path

    paths = {s.ref19_model for s in specs if s.group == "REF19"}
    paths.discard(None)
    return next(iter(paths)) if paths else str(default_model_path())


def _strip(r: RunResult) -> RunResult:
    return replace(r, series=None)


def _verdicts(tab, conds, gm, robust, boundary, random_runs) -> list[str]:
    out = []
    eg = gm["EG"]
    for g in ("LEVEL", "REF19"):
        wins = [
            (d, e)
            for d, e in conds
            if (d, e, g) in tab
            and (d, e, "EG") in tab
            and not tab[(d, e, g)].fell
            and (
                tab[(d, e, "EG")].fell
                or tab[(d, e, g)].mean_tilt_deg < tab[(d, e, "EG")].mean_tilt_deg
            )
        ]
        mg = gm[g]
        if wins:
            out.append(
                f"{g} BEATS EG (lower mean tilt) at {len(wins)} of {len(conds)} sine conditions"
                f" ({', '.join(f'{d:g}/{e:g}' for d, e in wins)}); mean η_PF {g} "
                f"{_f(mg['mean_eta_pf'], 1)} % vs EG {_f(eg['mean_eta_pf'], 1)} %, mean tilt "
                f"{_f(mg['mean_tilt_deg'])}° vs {_f(eg['mean_tilt_deg'])}°."
            )
        else:
            out.append(
                f"{g} does not beat EG at any of the {len(conds)} sine conditions (mean η_PF "
                f"{_f(mg['mean_eta_pf'], 1)} % vs EG {_f(eg['mean_eta_pf'], 1)} %)."
            )
    rnd = {r.group: r for r in random_runs}
    if "EG" in rnd:
        better = [
            g
            for g in ("LEVEL", "REF19")
            if g in rnd and rnd[g].mean_tilt_deg < rnd["EG"].mean_tilt_deg and not rnd[g].fell
        ]
        out.append(
            "Random bench (Table 5): "
            + ", ".join(f"{g} {rnd[g].mean_tilt_deg:.2f}°" for g in GROUPS if g in rnd)
            + (
                f"; {' and '.join(better)} beat(s) EG."
                if better
                else "; EG has the lowest robot tilt of the controllers."
            )
        )
    for rate in RAMP_RATES:
        rows = [b for b in boundary if b["ramp_rate_deg_s"] == rate]
        parts = []
        for b in rows:
            if b["fell"]:
                parts.append(f"{b['group']} falls at bench {b['bench_tilt_at_fall_deg']:.1f}°")
            else:
                parts.append(
                    f"{b['group']} does not fall (bench up to {_f(b['max_bench_tilt_deg'], 1)}°)"
                )
        top = max((b["max_bench_tilt_deg"] or 0.0 for b in rows), default=0.0)
        note = ""
        if rows and not any(b["fell"] for b in rows) and top < PAPER_FALL_TILT[rate]:
            note = (
                f" The bench tops out at {top:.1f}° (ramp not finished, or the bench's stroke limit"
                f" caps its tilt) below the paper's {PAPER_FALL_TILT[rate]:g}°: no fall to compare."
            )
        out.append(
            f"Ramp {rate:g}°/s (paper EG ~{PAPER_FALL_TILT[rate]:g}°): "
            + "; ".join(parts)
            + "."
            + note
        )
    base = robust.get("baseline", {})
    for g in ("LEVEL", "REF19"):
        wins = [
            n
            for n in robust
            if n != "baseline"
            and robust[n][g]["mean_eta_pf"] is not None
            and robust[n]["EG"]["mean_eta_pf"] is not None
            and robust[n][g]["mean_eta_pf"] > robust[n]["EG"]["mean_eta_pf"]
        ]
        if base and wins:
            out.append(
                f"Robustness (Fig. 10): {g} has a higher η_PF than EG under {', '.join(wins)}."
            )
    return out


def _summary(out: Path, doc: dict, md_parts: list[str]) -> None:
    s = doc["settings"]
    gm = doc["group_means"]
    lines = [
        "# Balance report: PF, CG, EG, REF19, LEVEL",
        "",
        f"{s['runs']} simulated runs, {s['seconds']:g} s each (ramp runs: until the ramp ends + 10 s),"
        f" seed {s['seed']}{', QUICK subset' if s['quick'] else ''}; EG policy `{s['policy']}`;"
        f" REF19 model `{s['ref19_model']}`; {s['wall_s']:.0f} s wall"
        + (f" on Ray `{s['ray_address']}`" if s["ray_address"] else "")
        + ".",
        "",
        "## Verdict",
        "",
        *[f"* {v}" for v in doc["verdicts"]],
        "",
        "## Group means over the sine conditions",
        "",
        "| group | mean tilt (°) | mean η_PF (%) | mean η_CG (%) | η_PF range (%) | falls |",
        "|---|---|---|---|---|---|",
    ]
    for g, m in gm.items():
        lines.append(
            f"| {g} | {_f(m['mean_tilt_deg'])} | {_f(m['mean_eta_pf'], 1)} | "
            f"{_f(m['mean_eta_cg'], 1)} | {_f(m['min_eta_pf'], 1)} to {_f(m['max_eta_pf'], 1)} | {m['falls']} |"
        )
    lines += ["", "Paper (simulation): EG η_PF 49.37-71.89 %, REF19 31.23-46.33 %.", ""]
    lines += ["## Tables", ""]
    for p in md_parts:
        lines += [p, ""]
    lines += ["## Figures", ""]
    for f in sorted(out.glob("*.png")):
        lines.append(f"![{f.stem}]({f.name})")
    (out / "summary.md").write_text("\n".join(lines) + "\n")


TABLE_FILES = (
    "table1_mean_tilts",
    "table2_eta_EG",
    "table3_eta_REF19",
    "table2L_eta_LEVEL",
    "table4_real",
    "table5_random",
    "fig10_robustness",
    "boundary",
    "small_tilts",
)
FIGURE_FILES = (
    "fig6_timeseries.png",
    "fig7_tilt_vs_bench.png",
    "fig8_9_eta_distributions.png",
    "fig10_robustness.png",
    "fig11_12_ramp.png",
    "fig19_random.png",
    "small_tilts.png",
)


def main(argv: list[str] | None = None) -> int:
    """Console entry point ``report``."""
    ap = argparse.ArgumentParser(prog="report", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("reports/latest"))
    ap.add_argument("--seconds", type=float, help="seconds per run (default 30, --quick 5)")
    ap.add_argument("--policy", help="EG policy file (default: the bundled one)")
    ap.add_argument("--quick", action="store_true", help="small subset for smoke tests")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, help="parallel processes (default: all cores)")
    ap.add_argument("--ray-address", help="run on Ray at this address ('local': start one)")
    ap.add_argument("--ref19-model", help="REF19 model file (default: trained once, cached)")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument(
        "--rig-table4", type=Path, help="rig_table4's JSON: Table 4 on the emulated rig as well"
    )
    ap.add_argument(
        "--latency-steps",
        type=int,
        default=0,
        help="observation delay [control periods] for every controller (LEVEL: gains per delay)",
    )
    args = ap.parse_args(argv)
    seconds = args.seconds if args.seconds is not None else (5.0 if args.quick else 30.0)
    try:
        if not (seconds > 0 and math.isfinite(seconds)):
            raise ValueError("--seconds must be > 0")
        from doggo_policy.policy_file import PolicyFileError, bundled_policy_path, load_policy

        policy = args.policy or str(bundled_policy_path())
        try:
            load_policy(policy)
        except PolicyFileError as exc:
            raise ValueError(f"{exc} (pass --policy PATH)") from None
        rig = load_rig_table4(args.rig_table4) if args.rig_table4 else None
        if not 0 <= args.latency_steps <= 7:
            raise ValueError("--latency-steps must be in [0, 7]")
    except ValueError as exc:
        print(f"report: error: {exc}", file=sys.stderr)
        return 2
    doc = build(
        args.out,
        seconds,
        policy,
        args.quick,
        args.seed,
        args.workers,
        args.ray_address,
        not args.no_progress,
        args.ref19_model,
        rig,
        args.latency_steps,
    )
    print((args.out / "summary.md").read_text().split("## Group means")[0])
    print(
        f"report written to {args.out} ({doc['settings']['runs']} runs, {doc['settings']['wall_s']:.0f} s)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
