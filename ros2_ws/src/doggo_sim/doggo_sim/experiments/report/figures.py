"""The report's figures (matplotlib, PNG): Figs. 6-12, 19 of the paper and the small tilts."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from doggo_sim.experiments.report.aggregate import Tab, logged, sample_eta
from doggo_sim.experiments.report.plan import CONTROLLED, RAMP_RATES, ROBUST_VARIANTS
from doggo_sim.experiments.runner import GROUPS, RunResult, RunSpec

COLORS = {
    "PF": "k",
    "CG": "tab:gray",
    "EG": "tab:blue",
    "REF19": "tab:orange",
    "LEVEL": "tab:green",
}
DPI = 110


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    _plt().close(fig)


def fig6(out: Path, tab: Tab, cond: tuple[float, float]) -> None:
    """Fig. 6: every group's tilt over time at one condition, and robot against bench tilt."""
    fig, (a, b) = _plt().subplots(1, 2, figsize=(12, 4), gridspec_kw={"width_ratios": [2, 1]})
    for g in GROUPS:
        r = tab.get((*cond, g))
        if r is None:
            continue
        t = np.asarray(logged(r)["t"])
        y = np.asarray(logged(r)["bench" if g == "PF" else "robot"])
        a.plot(t, y, label=g, color=COLORS[g], lw=1)
        if g != "PF":
            b.plot(logged(r)["bench"], logged(r)["robot"], ".", ms=1, color=COLORS[g], label=g)
    lim = max([max(logged(tab[k])["bench"] or [1]) for k in tab if k[:2] == cond] + [1])
    b.plot([0, lim], [0, lim], "k--", lw=0.8)
    a.set(xlabel="t (s)", ylabel="θz (°)", title=f"δ={cond[0]:g}°/s, ε={cond[1]:g}°")
    b.set(xlabel="θz,PF (°)", ylabel="θz,robot (°)", title="balance vs bench tilt")
    a.legend(ncol=5, fontsize=8)
    b.legend(fontsize=8, markerscale=8)
    _save(fig, out / "fig6_timeseries.png")


def _binned(bench: np.ndarray, robot: np.ndarray, edges: np.ndarray) -> tuple[list, list]:
    """Mean bench and robot tilt per bench-tilt bin of at least 20 samples."""
    idx = np.digitize(bench, edges)
    xs, ys = [], []
    for i in np.unique(idx):
        m = idx == i
        if m.sum() >= 20:
            xs.append(bench[m].mean())
            ys.append(robot[m].mean())
    return xs, ys


def fig7(out: Path, tab: Tab) -> None:
    """Fig. 7: robot tilt against bench tilt, over all samples and per condition."""
    fig, (a, b) = _plt().subplots(1, 2, figsize=(11, 4))
    edges = np.arange(0.0, 16.5, 0.5)
    for g in ("CG", *CONTROLLED):
        runs = [r for k, r in tab.items() if k[2] == g]
        if not runs:
            continue
        xs, ys = _binned(
            np.concatenate([logged(r)["bench"] for r in runs]),
            np.concatenate([logged(r)["robot"] for r in runs]),
            edges,
        )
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
    _save(fig, out / "fig7_tilt_vs_bench.png")


def fig8_9(out: Path, tab: Tab, conds: list) -> None:
    """Figs. 8-9: per-sample eta_CG and eta_PF of each controller, by condition."""
    n = len(CONTROLLED)
    fig, axes = _plt().subplots(n, 2, figsize=(14, 3.2 * n), squeeze=False)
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
    _save(fig, out / "fig8_9_eta_distributions.png")


def fig10(out: Path, robust: dict[str, dict[str, dict[str, Any]]]) -> None:
    """Fig. 10: mean eta_PF of each controller under each robustness variant."""
    fig, ax = _plt().subplots(figsize=(10, 4))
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
    _save(fig, out / "fig10_robustness.png")


def fig_ramp(out: Path, ramp: list[RunResult], specs: list[RunSpec]) -> None:
    """Figs. 11-12: the ramp runs' tilts, the bench's and where each robot fell."""
    fig, axes = _plt().subplots(1, len(RAMP_RATES), figsize=(12, 4), squeeze=False)
    for ax, rate in zip(axes[0], sorted(RAMP_RATES, reverse=True), strict=False):
        bench_done = False
        for s, r in zip(specs, ramp, strict=True):
            if s.ramp_rate_deg_s != rate:
                continue
            if not bench_done:
                ax.plot(logged(r)["t"], logged(r)["bench"], "k", lw=1, label="PF (bench)")
                bench_done = True
            ax.plot(logged(r)["t"], logged(r)["robot"], color=COLORS[r.group], lw=1, label=r.group)
            if r.fell and r.fell_at_s is not None:
                ax.plot(r.fell_at_s, r.bench_tilt_at_fall_deg, "x", color=COLORS[r.group], ms=10)
        ax.set(xlabel="t (s)", ylabel="θz (°)", title=f"ramp {rate:g}°/s (x: bench tilt at fall)")
        ax.set_ylim(0, 60)
        ax.legend(fontsize=8)
    _save(fig, out / "fig11_12_ramp.png")


def fig_random(out: Path, runs: list[RunResult]) -> None:
    """Fig. 19: the random Euler-angle bench's runs over time."""
    fig, ax = _plt().subplots(figsize=(11, 3.5))
    for r in runs:
        y = logged(r)["bench" if r.group == "PF" else "robot"]
        ax.plot(logged(r)["t"], y, color=COLORS[r.group], lw=1, label=r.group)
    ax.set(xlabel="t (s)", ylabel="θz (°)", title="random Euler-angle bench (Table 5)")
    ax.legend(ncol=5, fontsize=8)
    _save(fig, out / "fig19_random.png")


def fig_small(out: Path, data: dict[str, list[dict[str, Any]]]) -> None:
    """eta_PF of the bin means by bench tilt bin (the small-tilt table)."""
    fig, ax = _plt().subplots(figsize=(8, 4))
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
    _save(fig, out / "small_tilts.png")
