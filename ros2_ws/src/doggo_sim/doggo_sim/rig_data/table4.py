"""The paper's Table 4 row of a bag pair (a policy run and a held run), beside the paper.

PF is the bench, EG the trunk of the policy run, CG the trunk of the held run (joints at the
nominal pose); eta_PF and eta_CG are Eq. 11 and 12 of the means, CG/PF the ratio of the mean
tilts.  The paper's numbers (``experiments.paper_data``) are Table 4's for the named real
conditions and Tables 1-2's (means only) for the 18 simulated ones.
"""

from __future__ import annotations

import math
from typing import Any

from doggo_policy.metrics import eta_percent
from doggo_sim.experiments.conditions import NAMED_CONDITIONS, Condition
from doggo_sim.experiments.paper_data import PAPER_ETA, PAPER_TABLE1, PAPER_TABLE4, PAPER_TABLE4_ETA
from doggo_sim.rig_data.bag_reader import BagError
from doggo_sim.rig_data.tilts import BagTilts

#: A held bag's mean bench tilt may differ from the policy bag's by this fraction.
BENCH_MATCH_TOLERANCE = 0.15


def _same(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-6)


def condition_of(settings: dict[str, str], flags: Condition | None) -> Condition | None:
    """The flags' condition, else the one a bag's /diagnostics reports, else None."""
    if flags is not None:
        return flags
    try:
        c = Condition(float(settings["delta_deg_s"]), float(settings["epsilon_deg"]))
    except (KeyError, ValueError):
        return None
    for named in NAMED_CONDITIONS.values():
        if _same(named.delta_deg_s, c.delta_deg_s) and _same(named.epsilon_deg, c.epsilon_deg):
            return named
    return c


def paper_row(cond: Condition | None) -> dict[str, Any] | None:
    """The paper's numbers for ``cond`` (tilts in deg, eta in %), or None where it has none."""
    if cond is None:
        return None
    if cond.name in PAPER_TABLE4:
        rows, (pf, cg) = PAPER_TABLE4[cond.name], PAPER_TABLE4_ETA[cond.name]
        out = {g: {"min_deg": r.min_deg, "mean_deg": r.mean_deg, "max_deg": r.max_deg}
               for g, r in rows.items()}  # fmt: skip
        return {"table": "4", **out, "eta_pf_percent": pf, "eta_cg_percent": cg}
    key = (round(cond.delta_deg_s), round(cond.epsilon_deg))
    if key not in PAPER_TABLE1 or not all(_same(k, v) for k, v in zip(key, cond, strict=True)):
        return None
    means, (pf, cg) = PAPER_TABLE1[key], PAPER_ETA["EG"][key]
    out = {g: {"mean_deg": means[g]} for g in ("PF", "CG", "EG")}
    return {"table": "1-2", **out, "eta_pf_percent": pf, "eta_cg_percent": cg}


def check_held(policy_bag: str, held_bag: str, policy: BagTilts, held: BagTilts,
               conds: tuple[Condition | None, Condition | None]) -> None:  # fmt: skip
    """BagError where the held bag's bench ran another condition than the policy bag's."""
    a, b = conds
    if a is not None and b is not None and a.key() != b.key():
        raise BagError(
            held_bag,
            f"held bag of another condition ({b.delta_deg_s:g}:{b.epsilon_deg:g} deg/s:deg, "
            f"the policy bag {policy_bag} ran {a.delta_deg_s:g}:{a.epsilon_deg:g})",
        )
    pb, hb = policy.bench.mean, held.bench.mean
    if abs(hb - pb) > BENCH_MATCH_TOLERANCE * pb:
        raise BagError(
            held_bag,
            f"held bag of another condition: its bench's mean tilt {math.degrees(hb):.2f} deg "
            f"differs from {policy_bag}'s {math.degrees(pb):.2f} deg by more than "
            f"{BENCH_MATCH_TOLERANCE:.0%}",
        )


def table4_row(policy: BagTilts, held: BagTilts | None, cond: Condition | None) -> dict[str, Any]:
    """Our row (PF, CG, EG, eta_PF, eta_CG, CG/PF) and the paper's beside it."""
    ours: dict[str, Any] = {"PF": policy.bench.as_deg(), "EG": policy.robot.as_deg()}
    ours["eta_pf_percent"] = policy.eta_pf
    if held is not None:
        ours["CG"] = held.robot.as_deg()
        ours["eta_cg_percent"] = eta_percent(held.robot.mean, policy.robot.mean)
        ours["cg_over_pf"] = held.robot.mean / policy.bench.mean if policy.bench.mean else None
    paper = paper_row(cond)
    if paper is not None and "CG" in paper and "PF" in paper:
        paper["cg_over_pf"] = paper["CG"]["mean_deg"] / paper["PF"]["mean_deg"]
    where = None if cond is None else {"delta_deg_s": cond.delta_deg_s,
                                       "epsilon_deg": cond.epsilon_deg, "name": cond.name}  # fmt: skip
    return {
        "condition": where,
        "ours": ours,
        "paper": paper,
    }
