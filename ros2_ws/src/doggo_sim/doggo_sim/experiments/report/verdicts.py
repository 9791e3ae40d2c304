"""What the report concludes: which controller is best in each table, and where LEVEL or
REF19 beat EG (the ``Verdict`` of summary.md and report.json)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from doggo_sim.experiments.paper_data import PAPER_FALL_TILT
from doggo_sim.experiments.report.aggregate import Tab
from doggo_sim.experiments.report.plan import RAMP_RATES
from doggo_sim.experiments.report.table_io import fmt, mean_of
from doggo_sim.experiments.runner import GROUPS, RunResult

RIVALS = ("LEVEL", "REF19")  #: the controllers each verdict sets against EG
#: Robot tilt [deg] that counts as "no longer level" on the ramps.
ROBOT_TILT_LIMIT_DEG = 2.0


def bench_tilt_when_robot_exceeds(
    series: dict[str, list[float]] | None, limit_deg: float
) -> float | None:
    """The bench tilt [deg] at the first sample where the robot's tilt exceeds ``limit_deg``
    (None: never, or no series)."""
    if not series:
        return None
    pairs = zip(series["robot"], series["bench"], strict=True)
    return next((bench for robot, bench in pairs if robot > limit_deg), None)


def _ramp_key(b: dict[str, Any]) -> tuple[float, float]:
    """Larger is better: the bench tilt reached before falling (inf: no fall), then the bench
    tilt at which the robot passed the tilt limit (inf: never)."""
    inf = math.inf
    fell_at = b["bench_tilt_at_fall_deg"] if b["fell"] else inf
    tilt_at = b["bench_tilt_at_robot_2deg"]
    return (inf if fell_at is None else fell_at, inf if tilt_at is None else tilt_at)


def ramp_best_line(boundary: list[dict[str, Any]]) -> str:
    """``best (...): G at k of n ramps``: per ramp the controller that falls last (or not at
    all) and, among those, stays within ROBOT_TILT_LIMIT_DEG the longest."""
    rates = sorted({b["ramp_rate_deg_s"] for b in boundary})
    scope = f"latest fall, then latest robot tilt > {ROBOT_TILT_LIMIT_DEG:g}°"
    winners: dict[str, int] = {}
    for rate in rates:
        rows = [b for b in boundary if b["ramp_rate_deg_s"] == rate]
        top = max(_ramp_key(b) for b in rows)
        for b in rows:
            if _ramp_key(b) == top:
                winners[b["group"]] = winners.get(b["group"], 0) + 1
    if not winners:
        return f"best ({scope}): - (no ramps)"
    best = max(winners, key=lambda g: winners[g])
    return f"best ({scope}): {best} at {winners[best]} of {len(rates)} ramps"


def best_line(
    by_group: Mapping[str, Sequence[float | None]],
    quantity: str,
    higher_is_better: bool,
    items: str,
    where: str = "",
) -> str:
    """``best{where} (...): G (mean Q V) at k of n ITEMS``: the group with the best mean of a
    table's numbers (one list per group, one value per item, None where missing) and at how
    many items it is the best of the groups.

    ``quantity`` is ``"η_PF"`` (shown in %, one decimal) or ``"θz"`` (in degrees).
    """
    sign = 1.0 if higher_is_better else -1.0
    means = {g: mean_of(v) for g, v in by_group.items()}
    scope = f"{'highest' if higher_is_better else 'lowest'} {quantity} of {', '.join(by_group)}"
    ranked = [g for g, m in means.items() if m is not None]
    if not ranked:
        return f"best{where} ({scope}): - (no numbers)"
    best = max(ranked, key=lambda g: sign * means[g])  # type: ignore[operator]  # ranked: not None
    columns = [
        {g: v for g, v in zip(by_group, item, strict=True) if v is not None and math.isfinite(v)}
        for item in zip(*by_group.values(), strict=True)
    ]
    columns = [c for c in columns if c]  # the items with a number
    wins = sum(best in c and sign * c[best] >= max(sign * x for x in c.values()) for c in columns)
    value = f"{fmt(means[best], 1)} %" if quantity.startswith("η") else f"{fmt(means[best])}°"
    return f"best{where} ({scope}): {best} (mean {quantity} {value}) at {wins} of {len(columns)} {items}"


def _sine_verdicts(tab: Tab, conds: list, gm: dict[str, dict[str, Any]]) -> list[str]:
    out = []
    eg = gm["EG"]
    for g in RIVALS:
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
                f"{fmt(mg['mean_eta_pf'], 1)} % vs EG {fmt(eg['mean_eta_pf'], 1)} %, mean tilt "
                f"{fmt(mg['mean_tilt_deg'])}° vs {fmt(eg['mean_tilt_deg'])}°."
            )
        else:
            out.append(
                f"{g} does not beat EG at any of the {len(conds)} sine conditions (mean η_PF "
                f"{fmt(mg['mean_eta_pf'], 1)} % vs EG {fmt(eg['mean_eta_pf'], 1)} %)."
            )
    return out


def _random_verdict(random_runs: list[RunResult]) -> list[str]:
    rnd = {r.group: r for r in random_runs}
    if "EG" not in rnd:
        return []
    better = [
        g
        for g in RIVALS
        if g in rnd and rnd[g].mean_tilt_deg < rnd["EG"].mean_tilt_deg and not rnd[g].fell
    ]
    return [
        "Random bench (Table 5): "
        + ", ".join(f"{g} {rnd[g].mean_tilt_deg:.2f}°" for g in GROUPS if g in rnd)
        + (
            f"; {' and '.join(better)} beat(s) EG."
            if better
            else "; EG has the lowest robot tilt of the controllers."
        )
    ]


def _ramp_verdict(boundary: list[dict[str, Any]], rate: float) -> str:
    rows = [b for b in boundary if b["ramp_rate_deg_s"] == rate]
    parts = [
        f"{b['group']} falls at bench {b['bench_tilt_at_fall_deg']:.1f}°"
        if b["fell"]
        else f"{b['group']} does not fall (bench up to {fmt(b['max_bench_tilt_deg'], 1)}°)"
        for b in rows
    ]
    top = max((b["max_bench_tilt_deg"] or 0.0 for b in rows), default=0.0)
    paper = PAPER_FALL_TILT[rate]
    note = ""
    if rows and not any(b["fell"] for b in rows) and top < paper:
        note = (
            f" The bench tops out at {top:.1f}° (ramp not finished, or the bench's stroke limit"
            f" caps its tilt) below the paper's {paper:g}°: no fall to compare."
        )
    return f"Ramp {rate:g}°/s (paper EG ~{paper:g}°): " + "; ".join(parts) + "." + note


def _robust_verdicts(robust: dict[str, dict[str, dict[str, Any]]]) -> list[str]:
    if not robust.get("baseline"):
        return []
    out = []
    for g in RIVALS:
        wins = [
            n
            for n in robust
            if n != "baseline"
            and robust[n][g]["mean_eta_pf"] is not None
            and robust[n]["EG"]["mean_eta_pf"] is not None
            and robust[n][g]["mean_eta_pf"] > robust[n]["EG"]["mean_eta_pf"]
        ]
        if wins:
            out.append(
                f"Robustness (Fig. 10): {g} has a higher η_PF than EG under {', '.join(wins)}."
            )
    return out


def verdicts(
    tab: Tab,
    conds: list,
    gm: dict[str, dict[str, Any]],
    robust: dict[str, dict[str, dict[str, Any]]],
    boundary: list[dict[str, Any]],
    random_runs: list[RunResult],
) -> list[str]:
    """The report's plain statements: sine conditions, random bench, ramps, robustness."""
    return [
        *_sine_verdicts(tab, conds, gm),
        *_random_verdict(random_runs),
        *(_ramp_verdict(boundary, rate) for rate in RAMP_RATES),
        *_robust_verdicts(robust),
    ]
