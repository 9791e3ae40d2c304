"""Held-out acceptance: is a policy file the best controller we have, on seeds no choice used?

EG (the file) against LEVEL (its gains tuned for each delay), at observation delays 0-3, on
evaluation seeds reserved for acceptance (:data:`HELD_OUT_SEEDS`: no screen, selection,
tuning or design choice of this project has run them; keep them out of every screen).  Per
delay, the paper's 5 % noise, every margin reported as the mean and the worst over the seeds:

- ``sine``: the 18 conditions of Table 1: EG's mean eta_PF margin over LEVEL >= 0 at each, no
  EG fall at any seed;
- ``robust``: every Fig. 10 variant of ``report`` (trunk 3 and 5 kg, e_v, e_t 0.5 and 2, at
  delta 100 deg/s, the three epsilons) and the real robot's real10 / real20: mean margin >= 0;
- ``random``: the random bench (Table 5): EG's mean tilt <= LEVEL's (mean over seeds);
- ``ramp``: the 1 and 5 deg/s ramps.  Where both tip over is the feet's friction, not the
  controller, so a fall is judged only as "no earlier than LEVEL" (no seed more than
  :data:`RAMP_FALL_SLACK_DEG` before it); what a controller changes is reported: the bench tilt
  at which the trunk passes 2, 5 and 10 deg, and how far the feet slid by the fall.  At the
  median seed the trunk stays within 2 deg to 20 deg of bench tilt;
- ``hold`` (``--hold-s``): the 18 conditions for that long: no fall, and the feet of the median
  seed within ``--max-moved-cm`` of where they started.

    ros2 run doggo_sim acceptance [--policy FILE] [--delays 0,1,2,3] [--seeds 7001,7002,7003]
        [--duration-s 30] [--hold-s 120] [--engine pybullet|mujoco] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from collections.abc import Iterable
from dataclasses import dataclass, field

from doggo_sim import cli
from doggo_sim.experiments.conditions import PAPER_CONDITIONS
from doggo_sim.experiments.report.plan import RAMP_RATES, plan, robust_name
from doggo_sim.experiments.report.verdicts import bench_tilt_when_robot_exceeds
from doggo_sim.experiments.runner import RunResult, RunSpec, run_specs

#: Evaluation seeds reserved for acceptance: never used by a screen, a selection or tuning.
HELD_OUT_SEEDS = (7001, 7002, 7003, 7004, 7005)
#: Seeds the project's screens and choices have used (the report and the old acceptance 0, the
#: pinned evaluation and real-condition screens 3, screens 1-5, LEVEL's tuning 101 / 102).
SCREENED_SEEDS = (0, 1, 2, 3, 4, 5, 101, 102)
RAMP_FALL_SLACK_DEG = 0.1  #: how far before LEVEL a seed may fall off a ramp
RAMP_BENCH_DEG = 20.0  #: the median seed's trunk stays within 2 deg up to this bench tilt
RAMP_TILTS_DEG = (2.0, 5.0, 10.0)  #: trunk tilts whose bench tilt the ramp check reports
PAIR = ("EG", "LEVEL")


@dataclass
class Check:
    """One check of one delay: its summary line and what failed."""

    delay: int
    name: str
    line: str = ""
    failures: list[str] = field(default_factory=list)
    figures: dict = field(default_factory=dict)


def battery(
    policy: str | None,
    delay: int,
    seeds: Iterable[int],
    seconds: float,
    hold_s: float,
    engine: str = "pybullet",
) -> list[tuple[tuple, RunSpec]]:
    """(key, spec) of every run: the report's plan per seed (EG and LEVEL), plus EG's holds."""
    out: list[tuple[tuple, RunSpec]] = []
    for seed in seeds:
        exps = plan(seconds, seed, policy, False, latency_steps=delay, engine=engine)
        for s in exps["table"]:
            out += [(("sine", s.delta_deg_s, s.epsilon_deg, s.group, seed), s)]
        for s in exps["robust"] + exps["real"]:
            name = s.condition or robust_name(s)
            out += [(("robust", name, s.delta_deg_s, s.epsilon_deg, s.group, seed), s)]
        out += [(("random", s.group, seed), s) for s in exps["random"]]
        out += [(("ramp", s.ramp_rate_deg_s, s.group, seed), s) for s in exps["ramp"]]
        if hold_s > 0:
            out += [
                (
                    ("hold", d, e, seed),
                    RunSpec(
                        d, e, "EG", seed, hold_s, policy=policy, latency_steps=delay, engine=engine
                    ),
                )
                for d, e in PAPER_CONDITIONS
            ]
    return [(k, s) for k, s in out if k[0] == "hold" or s.group in PAIR]


def _margin(eg: RunResult, level: RunResult) -> float:
    """EG's eta_PF minus LEVEL's [pp]; -inf where EG fell."""
    return -math.inf if eg.fell else (eg.eta_pf or -math.inf) - (level.eta_pf or -math.inf)


def _margins(rows: dict, check: Check, keys: list[tuple], seeds: list[int]) -> None:
    """Per key (a condition, or a variant and condition): mean and worst margin over seeds."""
    worst_mean = math.inf
    for key in keys:
        ms = [_margin(rows[(*key, "EG", s)], rows[(*key, "LEVEL", s)]) for s in seeds]
        mean = statistics.fmean(ms)
        worst_mean = min(worst_mean, mean)
        check.figures["/".join(map(_fmt, key[1:]))] = {"mean_pp": mean, "worst_pp": min(ms)}
        if not mean >= 0.0:
            check.failures.append(
                f"{_label(key)}: EG - LEVEL {mean:+.2f} pp (worst {min(ms):+.2f})"
            )
    wins = sum(f["mean_pp"] >= 0 for f in check.figures.values())
    check.line = (
        f"EG >= LEVEL at {wins} of {len(keys)} (mean over {len(seeds)} seeds), "
        f"worst mean margin {worst_mean:+.2f} pp"
    )


def _fmt(v: object) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _label(key: tuple) -> str:
    return " ".join(map(_fmt, key[1:]))


def sine_check(rows: dict, delay: int, seeds: list[int]) -> Check:
    check = Check(delay, "sine")
    _margins(rows, check, [("sine", d, e) for d, e in PAPER_CONDITIONS], seeds)
    return check


def robust_check(rows: dict, delay: int, seeds: list[int]) -> Check:
    check = Check(delay, "robust")
    keys = sorted({k[:4] for k in rows if k[0] == "robust"}, key=str)
    _margins(rows, check, keys, seeds)
    return check


def random_check(rows: dict, delay: int, seeds: list[int]) -> Check:
    tilt = {g: statistics.fmean(rows[("random", g, s)].mean_tilt_deg for s in seeds) for g in PAIR}
    check = Check(delay, "random", figures={"mean_tilt_deg": tilt})
    check.line = f"mean tilt EG {tilt['EG']:.3f} deg, LEVEL {tilt['LEVEL']:.3f} deg"
    if any(rows[("random", "EG", s)].fell for s in seeds) or tilt["EG"] > tilt["LEVEL"]:
        check.failures.append(f"random: EG {tilt['EG']:.3f} deg vs LEVEL {tilt['LEVEL']:.3f}")
    return check


def ramp_figures(run: RunResult) -> dict:
    """What a controller changes on a ramp: bench tilt at each trunk tilt, feet slid, the fall."""
    at = {f"{t:g}": bench_tilt_when_robot_exceeds(run.series, t) for t in RAMP_TILTS_DEG}
    fall = run.bench_tilt_at_fall_deg if run.fell else math.inf
    return {"bench_at_trunk_deg": at, "fall_deg": fall, "feet_slid_m": run.stance_moved_m}


def ramp_check(rows: dict, delay: int, seeds: list[int]) -> Check:
    check = Check(delay, "ramp")
    parts = []
    for rate in RAMP_RATES:
        per = {s: {g: ramp_figures(rows[("ramp", rate, g, s)]) for g in PAIR} for s in seeds}
        gaps = [per[s]["EG"]["fall_deg"] - per[s]["LEVEL"]["fall_deg"] for s in seeds]
        gaps = [0.0 if math.isnan(g) else g for g in gaps]  # both never fell
        past2 = [per[s]["EG"]["bench_at_trunk_deg"]["2"] for s in seeds]
        median2 = statistics.median(math.inf if p is None else p for p in past2)
        check.figures[f"{rate:g}"] = {"per_seed": per, "fall_gap_deg": gaps}
        if min(gaps) < -RAMP_FALL_SLACK_DEG:
            check.failures.append(f"ramp {rate:g}: a seed falls {-min(gaps):.2f} deg before LEVEL")
        if median2 < RAMP_BENCH_DEG:
            check.failures.append(f"ramp {rate:g}: median trunk past 2 deg at bench {median2:.1f}")
        parts.append(
            f"{rate:g} deg/s: fall EG - LEVEL {min(gaps):+.2f} to {max(gaps):+.2f} deg, "
            f"trunk past 2 deg at bench {_deg(median2)} (median)"
        )
    check.line = "; ".join(parts)
    return check


def _deg(v: float) -> str:
    return "never" if math.isinf(v) else f"{v:.1f} deg"


def hold_check(rows: dict, delay: int, seeds: list[int], max_moved_m: float) -> Check:
    holds = {s: [rows[("hold", d, e, s)] for d, e in PAPER_CONDITIONS] for s in seeds}
    worst = {s: max(h.stance_moved_m for h in hs) for s, hs in holds.items()}
    median = statistics.median(worst.values())
    falls = sum(h.fell for hs in holds.values() for h in hs)
    check = Check(delay, "hold", figures={"worst_moved_m": worst, "falls": falls})
    check.line = (
        f"{falls} falls; farthest feet per seed {min(worst.values()) * 100:.1f}-"
        f"{max(worst.values()) * 100:.1f} cm, median {median * 100:.1f} cm"
    )
    if falls:
        check.failures.append(f"hold: {falls} falls")
    if median > max_moved_m:
        check.failures.append(f"hold: the median seed's feet moved {median * 100:.1f} cm")
    return check


def accept(
    policy: str | None,
    delays: list[int],
    seeds: list[int],
    seconds: float,
    hold_s: float = 0.0,
    max_moved_m: float = 0.05,
    workers: int | None = None,
    engine: str = "pybullet",
) -> list[Check]:
    """Every check at every delay on ``engine`` (runs spread over ``workers`` processes)."""
    checks = []
    for delay in delays:
        bat = battery(policy, delay, seeds, seconds, hold_s, engine)
        results = run_specs([s for _, s in bat], workers=workers, progress=False)
        rows = {k: r for (k, _), r in zip(bat, results, strict=True)}
        these = [
            sine_check(rows, delay, seeds),
            robust_check(rows, delay, seeds),
            random_check(rows, delay, seeds),
            ramp_check(rows, delay, seeds),
        ]
        if hold_s > 0:
            these.append(hold_check(rows, delay, seeds, max_moved_m))
        for c in these:
            print(f"delay {delay} {c.name}: {c.line}", flush=True)
            for f in c.failures:
                print(f"delay {delay} {c.name}: FAIL {f}", flush=True)
        checks += these
    return checks


def _seeds(text: str) -> list[int]:
    seeds = [int(s) for s in text.split(",") if s.strip()]
    screened = sorted(set(seeds) & set(SCREENED_SEEDS))
    if not seeds or screened:
        raise argparse.ArgumentTypeError(
            f"seeds {screened} were used by screens: acceptance uses held-out seeds "
            f"(reserved: {list(HELD_OUT_SEEDS)})"
        )
    return seeds


def main(argv: list[str] | None = None) -> int:
    """Console entry point ``acceptance``: exit 0 on PASS, 1 on FAIL, 2 on bad input."""
    ap = argparse.ArgumentParser(prog="acceptance", description=__doc__.split("\n\n")[0])
    cli.add_policy(ap)
    ap.add_argument("--delays", default="0,1,2,3", help="observation delays [control periods]")
    ap.add_argument(
        "--seeds",
        type=_seeds,
        default=list(HELD_OUT_SEEDS[:3]),
        help="held-out evaluation seeds (default: the first three reserved)",
    )
    cli.add_duration(ap, 30.0, "length of each sine and random-bench run [s]")
    ap.add_argument("--hold-s", type=float, default=0.0, help="long runs [s] (0: none)")
    ap.add_argument("--max-moved-cm", type=cli.positive_float, default=5.0)
    ap.add_argument("--json", help="write every figure to this file")
    cli.add_workers(ap)
    cli.add_engine(ap)
    args = ap.parse_args(argv)
    delays = [int(d) for d in args.delays.split(",")]
    from doggo_sim.physics.engine import check_engine

    try:
        check_engine(args.engine)
    except ValueError as exc:
        ap.error(str(exc))
    checks = accept(
        args.policy,
        delays,
        args.seeds,
        args.duration_s,
        args.hold_s,
        args.max_moved_cm / 100.0,
        args.workers,
        args.engine,
    )
    failed = sum(bool(c.failures) for c in checks)
    if args.json:
        doc = {"engine": args.engine, "seeds": args.seeds, "checks": [c.__dict__ for c in checks]}
        with open(args.json, "w") as f:
            json.dump(doc, f, indent=1, default=str)
    print("PASS" if not failed else f"FAIL ({failed} checks)")
    return 0 if not failed else 1


if __name__ == "__main__":
    raise SystemExit(main())
