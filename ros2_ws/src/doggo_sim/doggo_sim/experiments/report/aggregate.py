"""What the tables and figures show, computed from the runs: group means, the robustness
variants, per-sample eta and the small-tilt bins."""

from __future__ import annotations

import itertools
import math
from typing import Any, cast

import numpy as np

from doggo_policy.metrics import eta_percent
from doggo_sim.experiments.report.plan import (
    CONTROLLED,
    ROBUST_VARIANTS,
    SMALL_TILT_EDGES,
    robust_name,
)
from doggo_sim.experiments.report.table_io import clean, mean_of
from doggo_sim.experiments.runner import GROUPS, RunResult, RunSpec

#: The Table 1 runs by (delta, epsilon, group).
Tab = dict[tuple[float, float, str], RunResult]

SMALL_TILT_COLUMNS = ["group", "bin_lo_deg", "bin_hi_deg", "samples", "mean_bench_deg"]
SMALL_TILT_COLUMNS += ["mean_robot_deg", "eta_PF_of_means", "median_sample_eta_PF"]


def by_condition(runs: list[RunResult]) -> tuple[Tab, list[tuple[float, float]]]:
    """The Table 1 runs by (delta, epsilon, group), and their sorted conditions."""
    tab = {(r.delta_deg_s, r.epsilon_deg, r.group): r for r in runs}
    return tab, sorted({(r.delta_deg_s, r.epsilon_deg) for r in runs})


def group_means(tab: Tab, conds: list[tuple[float, float]]) -> dict[str, dict[str, Any]]:
    """Every group's means over the sine conditions (tilt, eta), its eta_PF range and falls."""
    out = {}
    for g in GROUPS:
        rs = [tab[(d, e, g)] for d, e in conds if (d, e, g) in tab]
        out[g] = {
            "mean_tilt_deg": mean_of([r.mean_tilt_deg for r in rs]),
            "mean_eta_pf": mean_of([r.eta_pf for r in rs]),
            "mean_eta_cg": mean_of([r.eta_cg for r in rs]),
            "min_eta_pf": min((r.eta_pf for r in rs if r.eta_pf is not None), default=None),
            "max_eta_pf": max((r.eta_pf for r in rs if r.eta_pf is not None), default=None),
            "falls": sum(r.fell for r in rs),
        }
    return out


def robust_conditions(runs: list[RunResult]) -> list[tuple[float, float]]:
    """The conditions of the Fig. 10 runs."""
    return sorted({(r.delta_deg_s, r.epsilon_deg) for r in runs}) or [(100.0, 90.0)]


def robustness(
    tab: Tab, specs: list[RunSpec], runs: list[RunResult]
) -> dict[str, dict[str, dict[str, Any]]]:
    """Fig. 10: each variant's means by controller (the baseline: the Table 1 runs)."""
    rconds = robust_conditions(runs)
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for name, _ in ROBUST_VARIANTS:
        out[name] = {}
        for g in CONTROLLED:
            if name == "baseline":
                rs = [tab[(d, e, g)] for d, e in rconds if (d, e, g) in tab]
            else:
                rs = [
                    r
                    for s, r in zip(specs, runs, strict=True)
                    if s.group == g and robust_name(s) == name
                ]
            out[name][g] = {
                "mean_tilt_deg": mean_of([r.mean_tilt_deg for r in rs]),
                "mean_eta_pf": mean_of([r.eta_pf for r in rs]),
                "mean_eta_cg": mean_of([r.eta_cg for r in rs]),
                "falls": sum(r.fell for r in rs),
                "runs": len(rs),
            }
    return out


def logged(r: RunResult) -> dict[str, list[float]]:
    """The time series of a report run (the report logs every run's; None only elsewhere)."""
    return cast(dict[str, list[float]], r.series)


def sample_eta(r: RunResult, ref: RunResult | None = None, min_ref_deg: float = 0.0) -> np.ndarray:
    """Per-sample eta [%] of a run against its bench (ref None) or against a CG run (Eq. 9/10)."""
    rob = np.asarray(logged(r)["robot"])
    base = np.asarray(logged(r)["bench"] if ref is None else logged(ref)["robot"])
    n = min(len(rob), len(base))
    rob, base = rob[:n], base[:n]
    ok = base > max(min_ref_deg, 1e-9)
    return 100.0 * (base[ok] - rob[ok]) / base[ok]


def _pooled(tab: Tab, group: str, key: str) -> np.ndarray:
    return np.concatenate(
        [np.asarray(logged(r)[key]) for k, r in tab.items() if k[2] == group] or [np.zeros(0)]
    )


def _small_tilt_bin(bench: np.ndarray, robot: np.ndarray, lo: float, hi: float) -> list[Any]:
    m = (bench >= lo) & (bench < hi)
    n = int(m.sum())
    if not n:
        return [lo, None if math.isinf(hi) else hi, n, None, None, None, None]
    mb, mr = float(bench[m].mean()), float(robot[m].mean())
    eta = eta_percent(mb, mr)
    pos = m & (bench > 1e-9)
    med = float(np.median(100.0 * (bench[pos] - robot[pos]) / bench[pos])) if pos.any() else None
    return [lo, None if math.isinf(hi) else hi, n, mb, mr, eta, med]


def small_tilt_bins(tab: Tab) -> dict[str, list[dict[str, Any]]]:
    """Per group, the Table 1 samples pooled and binned by bench tilt (SMALL_TILT_COLUMNS)."""
    data = {}
    for g in ("CG", *CONTROLLED):
        bench, robot = _pooled(tab, g, "bench"), _pooled(tab, g, "robot")
        data[g] = [
            dict(
                zip(
                    SMALL_TILT_COLUMNS,
                    [clean(v) for v in [g, *_small_tilt_bin(bench, robot, lo, hi)]],
                    strict=True,
                )
            )
            for lo, hi in itertools.pairwise(SMALL_TILT_EDGES)
        ]
    return data
