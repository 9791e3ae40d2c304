"""Grid search of the LEVEL baseline's PI gains (kp, ki) at the training condition.

Runs LEVEL at delta = 100 deg/s, epsilon = 90 deg for every (kp, ki) of the grid on tuning
seeds that the report does not use (the report evaluates seed 0; tuning uses 101, 102 by
default), prints the table of mean tilt and eta_PF (mean over the seeds) and the best pair by
eta_PF.  Falls count as eta_PF = -inf.  Run once per observation delay (``--latency-steps``
0-3): the results are ``doggo_sim.control.level.LEVEL_GAINS_BY_LATENCY``.

    . scripts/env.sh && python bench/tune_level.py [--duration-s 20] [--latency-steps 2]
"""

from __future__ import annotations

import argparse
import math
import time

from doggo_sim import cli
from doggo_sim.experiments.evaluate import RunSpec, run_specs

KP = (0.0, 0.5, 1.0, 2.0, 4.0)
KI = (2.0, 4.0, 8.0, 16.0, 32.0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    cli.add_duration(ap, 20.0, "simulated seconds per run")
    ap.add_argument("--seeds", default="101,102")
    ap.add_argument("--kp", default=",".join(map(str, KP)))
    ap.add_argument("--ki", default=",".join(map(str, KI)))
    cli.add_workers(ap)
    cli.add_latency(ap)
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    kps = [float(v) for v in args.kp.split(",")]
    kis = [float(v) for v in args.ki.split(",")]
    specs = [
        RunSpec(
            100.0,
            90.0,
            "LEVEL",
            seed,
            args.duration_s,
            level_kp=kp,
            level_ki=ki,
            latency_steps=args.latency_steps,
        )
        for kp in kps
        for ki in kis
        for seed in seeds
    ]
    t0 = time.perf_counter()
    results = run_specs(specs, args.workers, not args.no_progress, args.ray_address)
    rows = {}
    for s, r in zip(specs, results, strict=True):
        rows.setdefault((s.level_kp, s.level_ki), []).append(r)
    print(
        f"LEVEL grid at delta=100, eps=90, latency {args.latency_steps} periods, seeds {seeds}, "
        f"{args.duration_s:g} s per run"
    )
    print(f"{'kp':>5} {'ki':>5} {'tilt[deg]':>9} {'eta_PF[%]':>9} falls")
    best, best_eta = None, -math.inf
    for (kp, ki), rs in rows.items():
        falls = sum(r.fell for r in rs)
        tilt = sum(r.mean_tilt_deg for r in rs) / len(rs)
        eta = -math.inf if falls else sum(r.eta_pf for r in rs) / len(rs)
        print(f"{kp:5.2f} {ki:5.1f} {tilt:9.3f} {eta:9.2f} {falls}")
        if eta > best_eta:
            best, best_eta = (kp, ki), eta
    if best is None:
        print("every pair of the grid fell: try lower gains")
    else:
        print(f"best kp={best[0]:g} ki={best[1]:g}: eta_PF {best_eta:.2f} %")
    print(f"({len(specs)} runs in {time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
