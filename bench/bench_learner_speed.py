"""Learner speed: env steps and gradient updates per second of SAC variants on DoggoBalance-v0.

What limits training here is the learner, not the env: this script measures the options side by
side, interleaved round by round (the machine's speed drifts from hour to hour), and prints the
median of each and its ratio to stock SB3 SAC (batch 256, one update per env step, one torch
thread).  Each figure is the wall time of ``--steps`` learning steps after ``learning_starts``
random ones, so it measures training (updates included), not the env alone; the env alone is
printed for scale.  sbx-rl (JAX SAC) is measured where it is installed, reported as missing
otherwise.  Prints figures; asserts nothing.

    . scripts/env.sh && python bench/bench_learner_speed.py [--steps 600] [--rounds 3]
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

LEARNING_STARTS = 300


@dataclass(frozen=True)
class Variant:
    """One learner setting."""

    name: str
    batch_size: int = 256
    train_freq: int = 1
    gradient_steps: int = 1
    torch_threads: int = 1
    library: str = "sb3"

    @property
    def updates_per_step(self) -> float:
        return self.gradient_steps / self.train_freq


VARIANTS = (
    Variant("SB3 SAC (stock: batch 256, UTD 1, 1 thread)"),
    Variant("SB3 SAC, 2 torch threads", torch_threads=2),
    Variant("SB3 SAC, batch 128", batch_size=128),
    Variant("SB3 SAC, 2 updates every 2 steps", train_freq=2, gradient_steps=2),
    Variant("SB3 SAC, UTD 0.5 (1 update every 2 steps)", train_freq=2),
    Variant("sbx SAC (JAX), batch 256, UTD 1", library="sbx"),
)


def _env():
    from doggo_sim.learning.env import DoggoBalanceEnv
    from doggo_sim.learning.sac_model import NormalizedObservation

    return NormalizedObservation(DoggoBalanceEnv())


def _model(v: Variant, env) -> object | None:
    kwargs = dict(
        batch_size=v.batch_size,
        train_freq=v.train_freq,
        gradient_steps=v.gradient_steps,
        learning_starts=LEARNING_STARTS,
        gamma=0.8,
        policy_kwargs={"net_arch": [256, 256]},
        seed=0,
        verbose=0,
    )
    if v.library == "sbx":
        try:
            import sbx
        except ImportError:
            return None
        return sbx.SAC("MlpPolicy", env, **kwargs)
    import torch
    from stable_baselines3 import SAC

    torch.set_num_threads(v.torch_threads)
    return SAC("MlpPolicy", env, device="cpu", **kwargs)


def learning_rate(v: Variant, steps: int) -> float | None:
    """Env steps per second while learning (after the random steps), or None if unavailable."""
    model = _model(v, _env())
    if model is None:
        return None
    model.learn(total_timesteps=LEARNING_STARTS + 50)  # warm up: imports, first updates
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - t0)


def env_rate(steps: int) -> float:
    """Env steps per second with random actions (no learner), for scale."""
    env, rng = _env(), np.random.default_rng(0)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 8).astype(np.float32))
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def _interleaved(fns: dict[str, Callable[[], float | None]], rounds: int) -> dict[str, list]:
    out: dict[str, list] = {k: [] for k in fns}
    for r in range(rounds):
        for name, fn in fns.items():
            out[name].append(fn())
            print(f"  round {r + 1}: {name}: {out[name][-1]}", flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=600, help="learning steps per measurement")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    fns: dict[str, Callable[[], float | None]] = {
        v.name: (lambda v=v: learning_rate(v, args.steps)) for v in VARIANTS
    }
    fns["env alone (random actions)"] = lambda: env_rate(args.steps * 3)
    runs = _interleaved(fns, args.rounds)
    base = statistics.median(runs[VARIANTS[0].name])
    print(f"\n{args.steps} learning steps per run, median of {args.rounds} interleaved rounds")
    print(f"{'learner':48s} {'env steps/s':>11s} {'updates/s':>10s} {'vs stock':>9s}")
    for v in VARIANTS:
        if any(r is None for r in runs[v.name]):
            print(f"{v.name:48s} {'not installed':>11s}")
            continue
        med = statistics.median(runs[v.name])
        print(f"{v.name:48s} {med:11.1f} {med * v.updates_per_step:10.1f} {med / base:8.2f}x")
    env_med = statistics.median(runs["env alone (random actions)"])
    print(f"{'env alone (random actions)':48s} {env_med:11.1f} {'-':>10s} {env_med / base:8.2f}x")


if __name__ == "__main__":
    main()
