"""Whether a policy file is the best controller we have: EG against LEVEL (its gains tuned for
each delay) at observation delays 0-3, as the bundled file must be.

Per delay it runs, seed 0, the paper's 5 % noise:
- the 18 sine conditions (``--duration-s``, default 30 s): EG's eta_PF >= LEVEL's, no EG fall;
- the random bench (Table 5): EG's robot tilt <= LEVEL's, no EG fall;
- both ramps (1 and 5 deg/s, as ``report``): EG does not fall before LEVEL, and its tilt stays
  within 2 deg until the bench has tilted 20 deg;
- with ``--hold-s`` (e.g. 120) the 18 conditions again for that long: no fall, and the feet
  within ``--max-moved-cm`` (5) of where they started.
Prints one line per delay and check, the failing conditions, and ``PASS`` or ``FAIL``.

    . scripts/env.sh && python bench/policy_acceptance.py [--policy FILE] [--delays 0,1,2,3]
        [--duration-s 30] [--hold-s 120] [--workers 2]
"""

from __future__ import annotations

import argparse
import math

from doggo_policy.contract import CONTROL_PERIOD_S
from doggo_sim import cli
from doggo_sim.experiments.evaluate import PAPER_CONDITIONS, RunResult, RunSpec, run_specs
from doggo_sim.experiments.report.plan import RAMP_RATES, plan
from doggo_sim.experiments.report.verdicts import (
    ROBOT_TILT_LIMIT_DEG,
    bench_tilt_when_robot_exceeds,
)

RAMP_BENCH_DEG = 20.0  #: the bench tilt up to which EG must stay within the tilt limit


def _battery(policy: str | None, delay: int, seconds: float, hold_s: float) -> list[tuple]:
    """(key, spec) pairs: the report's sine, random-bench and ramp runs of EG and LEVEL (its
    plan, so the same lengths and settings), plus EG's holds."""
    exps = plan(seconds, 0, policy, False, latency_steps=delay)
    keep = ("EG", "LEVEL")
    out = [
        (("sine", s.delta_deg_s, s.epsilon_deg, s.group), s)
        for s in exps["table"]
        if s.group in keep
    ]
    out += [(("random", s.group), s) for s in exps["random"] if s.group in keep]
    out += [(("ramp", s.ramp_rate_deg_s, s.group), s) for s in exps["ramp"] if s.group in keep]
    if hold_s > 0:
        out += [
            (("hold", d, e), RunSpec(d, e, "EG", 0, hold_s, policy=policy, latency_steps=delay))
            for d, e in PAPER_CONDITIONS
        ]
    return out


def _sine(rows: dict, failures: list[str]) -> str:
    margins = []
    for d, e in PAPER_CONDITIONS:
        eg, lv = rows[("sine", d, e, "EG")], rows[("sine", d, e, "LEVEL")]
        margin = (eg.eta_pf if not eg.fell else -math.inf) - (lv.eta_pf or -math.inf)
        margins.append(margin)
        if eg.fell or margin < 0:
            failures.append(f"{d:g}/{e:g}: EG {eg.eta_pf:.2f} % vs LEVEL {lv.eta_pf:.2f} %")
    wins = sum(m >= 0 for m in margins)
    return f"sine: EG >= LEVEL at {wins} of 18, worst margin {min(margins):+.2f} pp"


def _random(rows: dict, failures: list[str]) -> str:
    eg, lv = rows[("random", "EG")], rows[("random", "LEVEL")]
    if eg.fell or eg.mean_tilt_deg > lv.mean_tilt_deg:
        failures.append(f"random: EG {eg.mean_tilt_deg:.3f} deg vs LEVEL {lv.mean_tilt_deg:.3f}")
    return f"random: EG {eg.mean_tilt_deg:.3f} deg, LEVEL {lv.mean_tilt_deg:.3f} deg"


def _ramps(rows: dict, failures: list[str]) -> str:
    parts = []
    for r in RAMP_RATES:
        eg, lv = rows[("ramp", r, "EG")], rows[("ramp", r, "LEVEL")]
        eg_fall = eg.bench_tilt_at_fall_deg if eg.fell else math.inf
        lv_fall = lv.bench_tilt_at_fall_deg if lv.fell else math.inf
        at = {
            g: bench_tilt_when_robot_exceeds(x.series, ROBOT_TILT_LIMIT_DEG)
            for g, x in (("EG", eg), ("LEVEL", lv))
        }
        parts.append(
            f"{r:g} deg/s: falls at bench EG {eg_fall:.1f}, LEVEL {lv_fall:.1f} deg; past "
            f"{ROBOT_TILT_LIMIT_DEG:g} deg at bench EG {_deg(at['EG'])}, LEVEL {_deg(at['LEVEL'])}"
        )
        # Within one control period of the ramp (its tilt resolution) counts as the same.
        if eg_fall < lv_fall - r * CONTROL_PERIOD_S:
            failures.append(
                f"ramp {r:g}: EG falls at {eg_fall:.1f} deg, before LEVEL ({lv_fall:.1f})"
            )
        if at["EG"] is not None and at["EG"] < RAMP_BENCH_DEG:
            failures.append(
                f"ramp {r:g}: EG past {ROBOT_TILT_LIMIT_DEG:g} deg at bench "
                f"{at['EG']:.1f} deg, before {RAMP_BENCH_DEG:g}"
            )
    return "ramps: " + "; ".join(parts)


def _deg(v: float | None) -> str:
    return "never" if v is None else f"{v:.1f}"


def _hold(rows: dict, failures: list[str], max_moved_m: float) -> str:
    holds = [rows[("hold", d, e)] for d, e in PAPER_CONDITIONS]
    for (d, e), h in zip(PAPER_CONDITIONS, holds, strict=True):
        if h.fell or h.stance_moved_m > max_moved_m:
            failures.append(
                f"hold {d:g}/{e:g}: fell {h.fell}, moved {h.stance_moved_m * 100:.1f} cm"
            )
    worst = max(holds, key=lambda h: h.stance_moved_m)
    return (
        f"hold {holds[0].seconds:g} s: {sum(h.fell for h in holds)} falls, feet moved at "
        f"most {worst.stance_moved_m * 100:.1f} cm ({worst.delta_deg_s:g}/{worst.epsilon_deg:g}), "
        f"lowest eta_PF {min(h.eta_pf or -math.inf for h in holds):.2f} %"
    )


def check_delay(args: argparse.Namespace, delay: int) -> list[str]:
    """Run one delay's battery and print its lines; returns its failures."""
    battery = _battery(args.policy, delay, args.duration_s, args.hold_s)
    results: list[RunResult] = run_specs(
        [spec for _, spec in battery], workers=args.workers, progress=False
    )
    rows = {key: r for (key, _), r in zip(battery, results, strict=True)}
    failures: list[str] = []
    lines = [_sine(rows, failures), _random(rows, failures), _ramps(rows, failures)]
    if args.hold_s > 0:
        lines.append(_hold(rows, failures, args.max_moved_cm / 100.0))
    for line in lines:
        print(f"delay {delay}: {line}", flush=True)
    for f in failures:
        print(f"delay {delay}: FAIL {f}", flush=True)
    return failures


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    cli.add_policy(ap)
    ap.add_argument("--delays", default="0,1,2,3", help="observation delays [control periods]")
    cli.add_duration(ap, 30.0, "length of each sine and random-bench run [s]")
    ap.add_argument("--hold-s", type=float, default=0.0, help="long runs [s] (0: none)")
    ap.add_argument("--max-moved-cm", type=float, default=5.0)
    cli.add_workers(ap)
    args = ap.parse_args(argv)
    failures = [f for d in args.delays.split(",") for f in check_delay(args, int(d))]
    print("PASS" if not failures else f"FAIL ({len(failures)} checks)")
    return 0 if not failures else 1


if __name__ == "__main__":
    raise SystemExit(main())
