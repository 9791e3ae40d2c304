"""Control steps per second of DoggoBalance-v0 on one core, real-time factor, and bullet3's
MinitaurBulletEnv in the same process where it imports.  Prints figures; asserts nothing.

The same script also runs the env with the previous physics default (3 substeps of 3.33 ms)
interleaved with the current one, and prints the ratio: this machine's speed varies by tens of
per cent from hour to hour, the ratio much less.

    . scripts/env.sh && python bench/bench_env_speed.py [--steps 3000] [--repeats 5]

``--engine`` (or ``--engine both``) measures the env on PyBullet and on MuJoCo instead,
interleaved, and prints both rates side by side with their ratio, each beside its engine's own
limit: the control steps/s the time spent inside the engine's step function alone
(``mj_step`` / ``stepSimulation``, every physics substep of the same model, timed on the env's
own run) would allow; and the env's rate with a world that does not step (the env's and the
reads' cost, shared by both engines).  ``--engine mujoco`` the usual figures on MuJoCo alone.
``--cpu-time`` times every rate with this process's CPU time instead of the wall clock.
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
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

#: The clock of every rate: wall time, or with ``--cpu-time`` this process's CPU time (on a
#: shared machine the wall clock also counts the time the process waited for the core).
CLOCK: dict[str, Callable[[], float]] = {"clock": time.perf_counter}


def doggo_rate(
    steps: int,
    physics_substeps: int | None = None,
    engine: str | None = None,
    still: bool = False,
) -> float:
    """Control steps/s of the env on random actions; ``still``: with a world whose ``step``
    only takes the targets (no physics: the env's and the reads' own cost)."""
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
    if still:
        from doggo_sim.physics.world_base import checked_targets

        world = env.world

        def no_physics(targets: Any) -> None:
            world.targets = checked_targets(targets)  # type: ignore[attr-defined]  # both worlds

        world.step = no_physics  # type: ignore[method-assign]  # this env's world only
    rng = np.random.default_rng(0)
    actions = 0.2 * rng.uniform(-1, 1, (steps, 8))
    clock = CLOCK["clock"]
    t0 = clock()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    dt = clock() - t0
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
    clock = CLOCK["clock"]
    t0 = clock()
    for _ in range(steps):
        _, _, done, _ = env.step(rng.uniform(-1, 1, 8))
        if done:
            env.reset()
    dt = clock() - t0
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
        f"import time; m.CLOCK['clock'] = time.{CLOCK['clock'].__name__}; "
        f"print(m.doggo_rate({steps}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


@contextmanager
def engine_time(engine: str) -> Iterator[list[float]]:
    """[seconds, calls] spent inside the engine's own step function while the block runs
    (``mujoco.mj_step`` / ``pybullet.stepSimulation``: both worlds call them through the
    module, so wrapping the module's function times every physics substep)."""
    if engine == "mujoco":
        import mujoco as module
    else:
        import pybullet as module
    name = "mj_step" if engine == "mujoco" else "stepSimulation"
    bare: Callable[..., Any] = getattr(module, name)
    acc = [0.0, 0.0]
    clock = CLOCK["clock"]

    def timed(*args: Any, **kwargs: Any) -> Any:
        t0 = clock()
        out = bare(*args, **kwargs)
        acc[0] += clock() - t0
        acc[1] += 1
        return out

    setattr(module, name, timed)
    try:
        yield acc
    finally:
        setattr(module, name, bare)


def engine_rates(steps: int, engine: str) -> tuple[float, float]:
    """(env control steps/s, the engine's own limit in control steps/s) of one run: the
    limit is the run's steps over the time inside the engine's step function alone."""
    from doggo_sim.physics.world import SimConfig

    with engine_time(engine) as acc:
        env_rate = doggo_rate(steps, engine=engine)
    substeps = SimConfig().physics_substeps
    if acc[1] < steps * substeps:  # a world that no longer calls the module's function
        raise RuntimeError(
            f"{engine}: {acc[1]:.0f} engine steps timed, expected >= {steps * substeps}"
        )
    return env_rate, acc[1] / substeps / acc[0]


def engines_side_by_side(steps: int, repeats: int) -> None:
    """Both engines' env control steps/s, interleaved, beside the engines' own limits, the
    env without physics, and the ratio of the interleaved pairs."""
    runs: dict[str, list[tuple[float, float]]] = {"pybullet": [], "mujoco": []}
    still = []
    for _ in range(repeats):
        for name, rates in runs.items():
            rates.append(engine_rates(steps, name))
        still.append(doggo_rate(steps, engine="mujoco", still=True))
    print(f"{'engine':<10} {'env steps/s':>12} {'engine alone':>13}  env runs")
    for name, rates in runs.items():
        env_runs = ", ".join(f"{r:.0f}" for r, _ in rates)
        env_med = statistics.median(r for r, _ in rates)
        print(
            f"{name:<10} {env_med:12.0f} {statistics.median(e for _, e in rates):13.0f}  {env_runs}"
        )
    print(
        f"env with a world that does not step (MuJoCo's reads): median "
        f"{statistics.median(still):.0f} steps/s ({', '.join(f'{r:.0f}' for r in still)})"
    )
    ratios = [m[0] / p[0] for m, p in zip(runs["mujoco"], runs["pybullet"], strict=True)]
    print(
        f"mujoco / pybullet env, interleaved pairs: median {statistics.median(ratios):.2f}x "
        f"(pairs: {', '.join(f'{r:.2f}' for r in ratios)}); {steps} steps per run"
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
    ap.add_argument(
        "--cpu-time",
        action="store_true",
        help="time with this process's CPU time instead of the wall clock (a shared machine)",
    )
    args = ap.parse_args()
    if args.cpu_time:
        CLOCK["clock"] = time.process_time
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
