"""Benchmark: the report's Table 1-3 grid (18 conditions x 5 groups, 30 s per run) with timing.

    . scripts/env.sh && python bench/bench_report.py [--duration-s 30] [--conditions paper]
        [--workers N] [--ray-address ADDR] [--no-progress] [--policy PATH]

Prints wall time, simulated seconds per wall second and the linear extrapolation to the full
grid (90 runs x 30 s) with the same workers; target: <= 10 min on the 2-core dev machine.
A small version, e.g. ``--conditions 100:90,50:45 --duration-s 5``, measures the rate cheaply.
The REF19 model is trained (and cached) before the clock starts.
"""

from __future__ import annotations

import argparse
import os
import time

from doggo_sim import cli
from doggo_sim.experiments.conditions import parse_conditions
from doggo_sim.experiments.evaluate import GROUPS, RunSpec, run_specs
from doggo_sim.experiments.posture_q import load_or_train

FULL_RUNS = 18 * len(GROUPS)
FULL_SECONDS = 30.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    cli.add_duration(ap, FULL_SECONDS, "seconds of simulated time per run")
    cli.add_conditions(ap, default="paper")
    cli.add_workers(ap)
    cli.add_policy(ap)
    args = ap.parse_args(argv)
    model = str(load_or_train())
    specs = [
        RunSpec(
            d,
            e,
            g,
            0,
            args.duration_s,
            policy=args.policy if g == "EG" else None,
            ref19_model=model,
        )
        for d, e in parse_conditions(args.conditions)
        for g in GROUPS
    ]
    workers = args.workers or os.cpu_count() or 1
    t0 = time.perf_counter()
    results = run_specs(specs, args.workers, not args.no_progress, args.ray_address)
    wall = time.perf_counter() - t0
    sim = sum(r.seconds for r in results)
    full = wall * (FULL_RUNS * FULL_SECONDS) / sim
    print(
        f"{len(specs)} runs x {args.duration_s:g} s on {workers} worker(s)"
        f"{' via Ray ' + args.ray_address if args.ray_address else ''}: {wall:.1f} s wall, "
        f"{sim / wall:.1f} simulated s per wall s"
    )
    print(
        f"extrapolated full grid ({FULL_RUNS} runs x {FULL_SECONDS:g} s): {full:.0f} s "
        f"= {full / 60:.1f} min ({'meets' if full <= 600 else 'misses'} the 10 min target)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
