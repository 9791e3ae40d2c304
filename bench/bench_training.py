"""Training-time benchmark: wall time to first reach eta_PF >= 70.5 % at the training condition
with the default config, and stock SB3 SAC (its defaults, the paper's 2x256 network, Eq. 2
reward, the paper's noise and curriculum) on the same env for the whole wall-time budget
(``--budget-s``, default the 20-minute target).
Prints both eta curves side by side, env steps/s and gradient updates/s; asserts nothing.

    . scripts/env.sh && python bench/bench_training.py [--budget-s 1200] [--eval-every 5000]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from tempfile import mkdtemp

import torch

from doggo_sim.learning import monitor
from doggo_sim.learning.selection import evaluate_eta
from doggo_sim.learning.train import train
from doggo_sim.learning.train_config import DEFAULT_CONFIG_PATH, load_config

TARGET = 70.5


class _BudgetSpentError(Exception):
    pass


def ours(budget_s: float, eval_every: int, run_dir: Path) -> list[tuple[float, int, float]]:
    """Our default config; returns (wall_s, steps, eta) rows from eval.csv."""
    # Enough steps that the budget, not the step count, ends the run.
    over = {"eval": {"every_steps": eval_every}, "total_steps": 10_000_000}
    cfg = load_config(DEFAULT_CONFIG_PATH, over)
    start = time.time()
    rows: list[tuple[float, int, float]] = []
    original = monitor.TrainingMonitor.evaluate_now

    def watched(self):
        res = original(self)
        eta = res["eta_pf"] if res["eta_pf"] is not None else float("nan")
        rows.append((time.time() - start, self.num_timesteps, eta))
        if eta >= TARGET or time.time() - start > budget_s:
            raise _BudgetSpentError
        return res

    monitor.TrainingMonitor.evaluate_now = watched
    try:
        train(cfg, run_dir, progress=False)
    except _BudgetSpentError:
        pass
    finally:
        monitor.TrainingMonitor.evaluate_now = original
    return rows


def stock(budget_s: float, eval_every: int) -> tuple[list[tuple[float, int, float]], int, int]:
    """Stock SB3 SAC with the paper's network on the same env (Eq. 2 reward only)."""
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    from doggo_sim.learning.curriculum import CurriculumConfig
    from doggo_sim.learning.env import DoggoBalanceEnv
    from doggo_sim.learning.export import actor_from_sac

    env = DoggoBalanceEnv(curriculum=CurriculumConfig())  # the paper's 5 % noise by default
    model = SAC(
        "MlpPolicy",
        env,
        policy_kwargs={"net_arch": [256, 256]},
        seed=0,
        device="cpu",
        verbose=0,
    )
    # The training condition, the paper's noise, two 10 s episodes without delay.
    eval_cfg = load_config(None, {"eval": {"episodes": 2, "seconds": 10.0, "latency_steps": 0}})
    rows: list[tuple[float, int, float]] = []
    start = time.time()

    class Cb(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % eval_every == 0:
                actor = actor_from_sac(self.model)
                actor.obs_offset.zero_()
                actor.obs_scale.fill_(1.0)  # stock SB3 sees raw observations
                res = evaluate_eta(actor, eval_cfg, seed=0)
                eta = res["eta_pf"] if res["eta_pf"] is not None else float("nan")
                rows.append((time.time() - start, self.num_timesteps, eta))
            return time.time() - start < budget_s

    model.learn(10_000_000, callback=Cb())
    return rows, model.num_timesteps, model._n_updates


def first_hit(rows: list[tuple[float, int, float]]) -> float | None:
    return next((w for w, _, e in rows if e >= TARGET), None)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget-s", type=float, default=1200.0)
    ap.add_argument("--eval-every", type=int, default=5000)
    args = ap.parse_args()
    torch.set_num_threads(1)
    run_dir = Path(mkdtemp(prefix="bench-train-"))
    rows_ours = ours(args.budget_s, args.eval_every, run_dir)
    # Stock SB3 gets the whole budget (the target time), not just the time ours needed.
    budget = args.budget_s
    rows_stock, steps, updates = stock(budget, args.eval_every)
    print(
        f"{'ours wall_s':>11} {'steps':>7} {'eta%':>7} | {'SB3 wall_s':>10} {'steps':>7} {'eta%':>7}"
    )
    for i in range(max(len(rows_ours), len(rows_stock))):
        a = rows_ours[i] if i < len(rows_ours) else None
        b = rows_stock[i] if i < len(rows_stock) else None
        left = f"{a[0]:11.0f} {a[1]:7d} {a[2]:7.1f}" if a else " " * 27
        right = f"{b[0]:10.0f} {b[1]:7d} {b[2]:7.1f}" if b else ""
        print(f"{left} | {right}")
    t_ours, t_stock = first_hit(rows_ours), first_hit(rows_stock)
    print(f"ours: first eta_PF >= {TARGET}% after {t_ours} s (target <= 1200 s)")
    print(f"stock SB3: first eta_PF >= {TARGET}% after {t_stock} s within {budget:.0f} s")
    if t_ours and t_stock:
        print(f"speed-up {t_stock / t_ours:.1f}x (target >= 3x)")
    elif t_ours:
        print(f"stock SB3 never reached the bar in the budget: speed-up > {budget / t_ours:.1f}x")
    wall = rows_stock[-1][0] if rows_stock else float("nan")
    print(f"stock SB3: {steps / wall:.0f} env steps/s, {updates / wall:.0f} gradient updates/s")


if __name__ == "__main__":
    main()
