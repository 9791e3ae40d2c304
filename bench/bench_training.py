"""Training-time benchmark: wall time until a periodic evaluation first reaches eta_PF >= 70.5 %
(the paper's EG at the training condition) with no fall, for SAC from scratch
(``config/scratch.yaml``) against stock Stable-Baselines3 SAC with the same budget.

The two arms run side by side, one process and one torch thread each, started together:
- ``scratch``: ``train`` with ``scratch.yaml`` (no demonstrations, no cloning);
- ``stock``: SB3's ``SAC`` with its own defaults (gamma 0.99, one update per step, learning
  starts 100, unit initial std) and only the paper's 2x256 network set, on the same env as
  ``scratch`` (same reward shaping, curriculum, 5 % noise, normalised observations).
Both are evaluated the same way: one deterministic 10 s episode at 100/90 every
``--eval-every`` steps, without delay; an arm stops at its first hit or when ``--budget-s``
is spent.  ``--warm-start`` then runs ``warm_start_level.yaml`` (demonstrations of LEVEL, behaviour
cloning, then SAC) alone and reports it on its own line: that figure measures the cloned
start, not learning from scratch.  Prints the curves and the times; asserts nothing.

    . scripts/env.sh && python bench/bench_training.py [--budget-s 600] [--eval-every 5000]
        [--warm-start]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import time
from pathlib import Path
from tempfile import mkdtemp

TARGET = 70.5
CONFIG_DIR = Path(__file__).resolve().parents[1] / "ros2_ws" / "src" / "doggo_sim" / "config"

Row = tuple[float, int, float, int]  # wall_s, steps, eta_PF [%], falls


class _BudgetSpentError(Exception):
    pass


def _hit(eta: float, falls: int) -> bool:
    return eta >= TARGET and falls == 0


def run_config(config: Path, budget_s: float, eval_every: int) -> list[Row]:
    """``train`` with ``config`` until the first hit or the budget; the evaluation rows."""
    import torch

    from doggo_sim.learning import monitor
    from doggo_sim.learning.train import train
    from doggo_sim.learning.train_config import load_config

    torch.set_num_threads(1)
    cfg = load_config(config, {"eval": {"every_steps": eval_every}, "total_steps": 10_000_000})
    start, rows = time.time(), []
    original = monitor.TrainingMonitor.evaluate_now

    def watched(self):
        res = original(self)
        eta = res["eta_pf"] if res["eta_pf"] is not None else float("nan")
        rows.append((time.time() - start, self.num_timesteps, eta, res["falls"]))
        if _hit(eta, res["falls"]) or time.time() - start > budget_s:
            raise _BudgetSpentError
        return res

    monitor.TrainingMonitor.evaluate_now = watched
    try:
        train(cfg, Path(mkdtemp(prefix="bench-train-")), progress=False)
    except _BudgetSpentError:
        pass
    finally:
        monitor.TrainingMonitor.evaluate_now = original
    return rows


def run_stock(config: Path, budget_s: float, eval_every: int) -> list[Row]:
    """Stock SB3 SAC (its defaults, the paper's 2x256) on ``config``'s env, same evaluation."""
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    from doggo_sim.learning.export import actor_from_sac
    from doggo_sim.learning.sac_model import training_env
    from doggo_sim.learning.selection import evaluate_eta
    from doggo_sim.learning.train_config import load_config

    torch.set_num_threads(1)
    cfg = load_config(config, {"sac": {"privileged_critic": False}})
    model = SAC(
        "MlpPolicy",
        training_env(cfg),
        policy_kwargs={"net_arch": [256, 256]},
        seed=cfg.seed,
        device="cpu",
        verbose=0,
    )
    start, rows = time.time(), []

    class Watch(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % eval_every:
                return time.time() - start < budget_s
            res = evaluate_eta(actor_from_sac(self.model), cfg, seed=cfg.seed)
            eta = res["eta_pf"] if res["eta_pf"] is not None else float("nan")
            rows.append((time.time() - start, self.num_timesteps, eta, res["falls"]))
            return not _hit(eta, res["falls"]) and time.time() - start < budget_s

    model.learn(10_000_000, callback=Watch())
    return rows


def _arm(name: str, budget_s: float, eval_every: int, queue: mp.Queue) -> None:
    scratch = CONFIG_DIR / "scratch.yaml"
    if name == "stock":
        queue.put((name, run_stock(scratch, budget_s, eval_every)))
    else:
        queue.put((name, run_config(scratch, budget_s, eval_every)))


def side_by_side(budget_s: float, eval_every: int) -> dict[str, list[Row]]:
    """The scratch and stock arms in two processes started together."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    procs = [
        ctx.Process(target=_arm, args=(n, budget_s, eval_every, queue))
        for n in ("scratch", "stock")
    ]
    for p in procs:
        p.start()
    out = dict(queue.get() for _ in procs)
    for p in procs:
        p.join()
    return out


def first_hit(rows: list[Row]) -> Row | None:
    """The first evaluation at or above the target with no fall."""
    return next((r for r in rows if _hit(r[2], r[3])), None)


def _cell(r: Row | None) -> str:
    return f"{r[0]:7.0f} {r[1]:7d} {r[2]:7.1f} {r[3]:5d}" if r else " " * 29


def print_table(arms: dict[str, list[Row]], budget_s: float) -> None:
    """Both curves side by side, then each arm's first hit."""
    head = f"{'wall_s':>7} {'steps':>7} {'eta%':>7} {'falls':>5}"
    print(f"{'scratch.yaml':^29} | {'stock SB3 SAC':^29}\n{head} | {head}")
    a, b = arms["scratch"], arms["stock"]
    for i in range(max(len(a), len(b))):
        print(f"{_cell(a[i] if i < len(a) else None)} | {_cell(b[i] if i < len(b) else None)}")
    hits = {n: first_hit(rows) for n, rows in arms.items()}
    for name, hit in hits.items():
        when = f"{hit[0]:.0f} s ({hit[1]} steps, {hit[2]:.1f} %)" if hit else "never"
        print(f"{name}: first eta_PF >= {TARGET} % with no fall: {when} (budget {budget_s:.0f} s)")
    if hits["scratch"] and hits["stock"]:
        print(
            f"speed-up of scratch.yaml over stock SB3: {hits['stock'][0] / hits['scratch'][0]:.1f}x"
        )
    elif hits["scratch"]:
        print(
            f"stock SB3 missed the bar in the budget: speed-up > {budget_s / hits['scratch'][0]:.1f}x"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--budget-s", type=float, default=600.0, help="wall-time budget of each arm")
    ap.add_argument("--eval-every", type=int, default=5000, help="env steps between evaluations")
    ap.add_argument(
        "--warm-start", action="store_true", help="also time warm_start_level.yaml, alone"
    )
    args = ap.parse_args()
    print_table(side_by_side(args.budget_s, args.eval_every), args.budget_s)
    if args.warm_start:
        hit = first_hit(
            run_config(CONFIG_DIR / "warm_start_level.yaml", args.budget_s, args.eval_every)
        )
        when = f"{hit[0]:.0f} s ({hit[1]} steps, {hit[2]:.1f} %)" if hit else "never"
        print(
            f"warm start (warm_start_level.yaml: LEVEL demonstrations + cloning, then SAC; not from "
            f"scratch), run alone: first eta_PF >= {TARGET} %: {when}"
        )


if __name__ == "__main__":
    main()
