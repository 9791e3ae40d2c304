"""The policy file against LEVEL beyond the ranges it was trained on, one quantity at a time.

Each randomised quantity of the file's own training config (its metadata's
``training_config.randomization``, so the ranges are the ones the file saw) and the observation
noise is set ``--beyond`` (default 25 and 50 %) of its range's width past each end of the range,
log-wise for the log-uniform ones (foot stiffness, observed velocity and torque scales); the
others keep the sim's nominal value.  The delay goes past its top only (it cannot go below 0);
LEVEL runs with its gains tuned for the delay, the top tuned one beyond it.  The noise,
fixed in training at ``obs_noise``, goes that share above and below it.  EG (the file) and LEVEL
run the ``--conditions`` at the held-out ``--seeds``; the table gives the mean eta_PF over the
seeds, EG - LEVEL, and the falls, and says where the issue's bar fails (LEVEL holds, EG falls
or loses by more than 5 pp).

    . scripts/env.sh && python bench/beyond_ranges.py [--policy FILE] [--seeds 7001,7002]
        [--conditions 100:90,200:45] [--duration-s 20] [--beyond 25,50] [--workers 2]
        [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

from doggo_policy import policy_file
from doggo_sim.experiments.acceptance import HELD_OUT_SEEDS
from doggo_sim.experiments.runner import RunResult, RunSpec, run_specs
from doggo_sim.rig_data.sim_params import SimParams, save_sim_params

LOSS_BAR_PP = 5.0  #: the issue's bar: EG may lose to LEVEL by at most this much


@dataclass(frozen=True)
class Variant:
    """One quantity set beyond its range: how a run spec and its overlay file change."""

    quantity: str
    side: str  #: "low" or "high"
    beyond_pct: float
    value: float

    @property
    def label(self) -> str:
        return f"{self.quantity} {self.side} +{self.beyond_pct:g}% ({self.value:.4g})"


#: Where each quantity goes: a RunSpec field or a sim_params overlay field.
SPEC_FIELDS = {"trunk_mass_kg", "latency_steps", "velocity_scale", "torque_scale", "obs_noise"}
LOG_QUANTITIES = {"foot_stiffness_scale", "velocity_scale", "torque_scale"}


def beyond(lo: float, hi: float, pct: float, log: bool) -> tuple[float, float]:
    """The values ``pct`` % of the range's width past each end (in log space if ``log``)."""
    if log:
        w = math.log(hi / lo) * pct / 100.0
        return lo * math.exp(-w), hi * math.exp(w)
    w = (hi - lo) * pct / 100.0
    return lo - w, hi + w


def variants(randomization: dict, obs_noise: float, pcts: list[float]) -> list[Variant]:
    """Every quantity at every ``pcts`` past both ends of its training range."""
    ranges = {
        k: tuple(randomization[k])
        for k in (
            "trunk_mass_kg",
            "foot_friction",
            "motor_strength",
            "foot_stiffness_scale",
            "velocity_scale",
            "torque_scale",
        )
    }
    out = []
    for pct in pcts:
        for q, (lo, hi) in ranges.items():
            low, high = beyond(lo, hi, pct, q in LOG_QUANTITIES)
            out += [Variant(q, "low", pct, low), Variant(q, "high", pct, high)]
        top = randomization["latency_steps"][1]
        width = top - randomization["latency_steps"][0]
        out.append(Variant("latency_steps", "high", pct, top + math.ceil(width * pct / 100.0)))
        err = math.radians(randomization["imu_mount_error_deg"])
        low, high = beyond(-err, err, pct, log=False)
        out += [Variant("imu_mount_pitch_rad", "low", pct, low),
                Variant("imu_mount_pitch_rad", "high", pct, high)]  # fmt: skip
        out += [Variant("obs_noise", "low", pct, obs_noise * (1.0 - pct / 100.0)),
                Variant("obs_noise", "high", pct, obs_noise * (1.0 + pct / 100.0))]  # fmt: skip
    return out


def spec_of(base: RunSpec, v: Variant, folder: Path) -> RunSpec:
    """``base`` with the variant's quantity set (an overlay file in ``folder`` where needed)."""
    if v.quantity in SPEC_FIELDS:
        value = int(v.value) if v.quantity == "latency_steps" else v.value
        return replace(base, **{v.quantity: value})
    path = folder / f"{v.quantity}_{v.side}_{v.beyond_pct:g}.yaml"
    if not path.exists():
        save_sim_params(SimParams().with_values(**{v.quantity: v.value}), path, v.label)
    return replace(base, sim_params=str(path))


def table(rows: dict, vs: list[Variant], conditions: list, seeds: list[int]) -> list[dict]:
    """Per variant and condition: mean eta_PF of EG and LEVEL, the margin, falls, the verdict."""
    out = []
    for v in vs:
        for d, e in conditions:
            runs = {g: [rows[(v, d, e, g, s)] for s in seeds] for g in ("EG", "LEVEL")}
            eta = {g: _mean_eta(rs) for g, rs in runs.items()}
            falls = {g: sum(r.fell for r in rs) for g, rs in runs.items()}
            margin = eta["EG"] - eta["LEVEL"]
            level_holds = falls["LEVEL"] == 0
            fails = level_holds and (falls["EG"] > 0 or margin < -LOSS_BAR_PP)
            out.append({"variant": v.label, "condition": f"{d:g}/{e:g}", "eta_eg": eta["EG"],
                        "eta_level": eta["LEVEL"], "margin_pp": margin, "falls_eg": falls["EG"],
                        "falls_level": falls["LEVEL"], "fails_bar": fails})  # fmt: skip
    return out


def _mean_eta(runs: list[RunResult]) -> float:
    return statistics.fmean(-math.inf if r.fell or r.eta_pf is None else r.eta_pf for r in runs)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", default=None, help="policy file (default: the bundled one)")
    ap.add_argument("--seeds", default=",".join(map(str, HELD_OUT_SEEDS[:2])))
    ap.add_argument("--conditions", default="100:90,200:45", help="delta:epsilon,...")
    ap.add_argument("--duration-s", type=float, default=20.0)
    ap.add_argument("--beyond", default="25,50", help="percent of each range's width past it")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    path = args.policy or str(policy_file.bundled_policy_path())
    cfg = policy_file.load_policy(path).metadata["training_config"]
    seeds = [int(s) for s in args.seeds.split(",")]
    conditions = [tuple(float(x) for x in c.split(":")) for c in args.conditions.split(",")]
    vs = variants(
        cfg["randomization"], cfg["env"]["obs_noise"], [float(p) for p in args.beyond.split(",")]
    )
    keys, specs = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for v in vs:
            for d, e in conditions:
                for g in ("EG", "LEVEL"):
                    for s in seeds:
                        base = RunSpec(d, e, g, s, args.duration_s, policy=path)
                        keys.append((v, d, e, g, s))
                        specs.append(spec_of(base, v, Path(tmp)))
        results = run_specs(specs, workers=args.workers, progress=False)
    rows = dict(zip(keys, results, strict=True))
    out = table(rows, vs, conditions, seeds)
    print(
        "| variant | condition | EG eta_PF | LEVEL eta_PF | EG - LEVEL (pp) | falls EG / LEVEL | bar |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in out:
        bar = "FAIL" if r["fails_bar"] else "ok"
        print(f"| {r['variant']} | {r['condition']} | {r['eta_eg']:.1f} | {r['eta_level']:.1f} | "
              f"{r['margin_pp']:+.1f} | {r['falls_eg']} / {r['falls_level']} | {bar} |")  # fmt: skip
    failed = sum(r["fails_bar"] for r in out)
    print(f"{failed} of {len(out)} rows fail the bar (LEVEL holds; EG falls or loses > {LOSS_BAR_PP:g} pp); "
          f"seeds {seeds}, {args.duration_s:g} s, policy {path}")  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps({"seeds": seeds, "rows": out}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
