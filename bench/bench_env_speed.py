"""Control steps per second of DoggoBalance-v0 on one core, real-time factor, and bullet3's
MinitaurBulletEnv in the same process where it imports.  Prints figures; asserts nothing.

The same script also runs the env with the previous physics default (3 substeps of 3.33 ms)
interleaved with the current one, and prints the ratio: this machine's speed varies by tens of
per cent from hour to hour, the ratio much less.

    . scripts/env.sh && python bench/bench_env_speed.py [--steps 3000] [--repeats 5]

``--engine`` (or ``--engine both``) measures the env on PyBullet and on MuJoCo instead,
interleaved, and prints both rates side by side with their ratio; ``--engine mujoco`` the
usual figures on MuJoCo alone.
"""

from __future__ import annotations

import argparse
import os

# One core means one core: OpenBLAS's spinning helper threads would share it.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def doggo_rate(steps: int, physics_substeps: int | None = None, engine: str | None = None) -> float:
    from doggo_sim.learning.env import DoggoBalanceEnv
    from doggo_sim.physics.world import SimConfig

    cfg = SimConfig() if physics_substeps is None else SimConfig(physics_substeps=physics_substeps)
    if engine is not None:  # None: a checkout from before the engine seam (--baseline-source)
        cfg = SimConfig(physics_substeps=cfg.physics_substeps, engine=engine)
    seconds = steps / 100.0 + 1
    try:
        from doggo_sim.learning.env_config import EpisodeConfig
    except ImportError:  # a checkout from before the env's typed configs (--baseline-source)
        env = DoggoBalanceEnv(episode_seconds=seconds, sim_config=cfg)
    else:
        env = DoggoBalanceEnv(episode=EpisodeConfig(seconds=seconds), sim_config=cfg)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = 0.2 * rng.uniform(-1, 1, (steps, 8))
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    dt = time.perf_counter() - t0
    env.close()
    return steps / dt


def minitaur_rate(steps: int) -> float | None:
    try:
        from pybullet_envs.bullet.minitaur_gym_env import MinitaurBulletEnv
    except Exception as exc:  # needs the legacy `gym` package
        print(f"MinitaurBulletEnv unavailable here: {type(exc).__name__}: {exc}")
        return None
    env = MinitaurBulletEnv(render=False)
    env.reset()
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, done, _ = env.step(rng.uniform(-1, 1, 8))
        if done:
            env.reset()
    dt = time.perf_counter() - t0
    env.close()
    return steps / dt


def baseline_rate(steps: int, source: str) -> float:
    """The same measurement in a subprocess that imports the packages of another checkout
    (``source``: its repository root, e.g. a ``git worktree`` of an older commit)."""
    src = Path(source) / "ros2_ws" / "src"
    path = os.pathsep.join(str(src / p) for p in ("doggo_sim", "doggo_policy", "bench_driver"))
    code = f"import sys; sys.path[:0] = {path.split(os.pathsep)!r}; " + (
        "import importlib.util as u; spec = u.spec_from_file_location('b', "
        + repr(__file__)
        + "); "
        "m = u.module_from_spec(spec); spec.loader.exec_module(m); "
        f"print(m.doggo_rate({steps}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def engines_side_by_side(steps: int, repeats: int) -> None:
    """Both engines' env control steps/s, interleaved, and their ratio."""
    pb, mj = [], []
    for _ in range(repeats):
        pb.append(doggo_rate(steps, engine="pybullet"))
        mj.append(doggo_rate(steps, engine="mujoco"))
    ratios = [m / p for m, p in zip(mj, pb, strict=True)]
    print(f"{'engine':<10} {'median steps/s':>15}  runs")
    for name, rates in (("pybullet", pb), ("mujoco", mj)):
        runs = ", ".join(f"{r:.0f}" for r in rates)
        print(f"{name:<10} {statistics.median(rates):15.0f}  {runs}")
    print(
        f"mujoco / pybullet, interleaved pairs: median {statistics.median(ratios):.2f}x "
        f"(pairs: {', '.join(f'{r:.2f}' for r in ratios)})"
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument(
        "--baseline-source",
        help="repository root of another checkout to measure interleaved (git worktree add DIR REV)",
    )
    ap.add_argument(
        "--engine",
        nargs="?",
        const="both",
        choices=("both", "pybullet", "mujoco"),
        help="both (the default of a bare --engine): the two engines side by side",
    )
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    if args.engine == "both":
        engines_side_by_side(args.steps, args.repeats)
        return
    rates, old = [], []
    for _ in range(args.repeats):
        rates.append(doggo_rate(args.steps, engine=args.engine))
        old.append(doggo_rate(args.steps, physics_substeps=3, engine=args.engine))
    med = statistics.median(rates)
    print(
        f"DoggoBalance-v0: median {med:.0f} control steps/s on one core "
        f"(runs: {', '.join(f'{r:.0f}' for r in rates)}); real-time factor {med / 100.0:.1f}x "
        f"at 100 Hz; target >= 2000 steps/s"
    )
    ratio = statistics.median(a / b for a, b in zip(rates, old, strict=True))
    print(
        f"previous default (3 physics substeps), interleaved: median "
        f"{statistics.median(old):.0f} steps/s; current / previous {ratio:.2f}x"
    )
    if args.baseline_source:
        base, rest = [], []
        for _ in rates:
            base.append(baseline_rate(args.steps, args.baseline_source))
            rest.append(doggo_rate(args.steps))
        pairs = [x / y for x, y in zip(rest, base, strict=True)]
        print(
            f"baseline checkout {args.baseline_source}, interleaved: median "
            f"{statistics.median(base):.0f} steps/s against {statistics.median(rest):.0f}; "
            f"current / baseline {statistics.median(pairs):.2f}x "
            f"(pairs: {', '.join(f'{p:.2f}' for p in pairs)})"
        )
    m = minitaur_rate(args.steps)
    if m is not None:
        print(f"MinitaurBulletEnv: {m:.0f} control steps/s; ratio Doggo/Minitaur {med / m:.2f}")


if __name__ == "__main__":
    main()
