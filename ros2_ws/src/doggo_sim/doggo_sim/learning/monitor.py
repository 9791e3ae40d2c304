"""The training run's callback: progress bar, periodic evaluations (``eval.csv``, TensorBoard,
``best_policy.pt``), the reward terms in TensorBoard, checkpoints."""

from __future__ import annotations

import csv
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from stable_baselines3.common.callbacks import BaseCallback
from tqdm import tqdm

from doggo_sim.learning.export import actor_from_sac, export_policy, save_checkpoint
from doggo_sim.learning.selection import (
    EVAL_CSV_COLUMNS,
    best_eta_in_csv,
    eligible,
    selection_score,
)
from doggo_sim.learning.train_config import TrainConfig

if TYPE_CHECKING:
    from stable_baselines3 import SAC

_REWARD_PREFIX = "reward_"


def _nan(value: float | None) -> float:
    """An undefined eta_PF as the CSV's / TensorBoard's nan."""
    return math.nan if value is None else value


class TrainingMonitor(BaseCallback):
    """Progress bar, periodic deterministic eta_PF evaluation to CSV, reward terms, checkpoints.

    Every step's ``reward_*`` terms of the env's ``info`` go to TensorBoard as their means
    over each logging interval (``reward/tilt``, ``reward/swing``, ...), so the shaping shows.
    """

    model: SAC  # the callback of SAC training only (BaseCallback types it BaseAlgorithm)

    def __init__(
        self, cfg: TrainConfig, run_dir: Path, start_wall: float, progress: bool = True
    ) -> None:
        super().__init__()
        self.cfg = cfg
        self.run_dir = run_dir
        self.start_wall = start_wall
        self.progress = progress
        self.bar: tqdm | None = None
        self.last_eta: float | None = None
        self.best_eta = -float("inf")
        self.csv_path = run_dir / "eval.csv"

    def _on_training_start(self) -> None:
        self.bar = tqdm(
            total=self.cfg.total_steps,
            initial=self.num_timesteps,
            disable=not self.progress,
            unit="step",
            dynamic_ncols=True,
            file=sys.stderr,
        )
        if self.csv_path.exists():
            # Resumed run: the best file so far stays unless a later evaluation beats it.
            self.best_eta = best_eta_in_csv(self.csv_path, self.cfg.eval.max_drift_mm_s)
        else:
            with self.csv_path.open("w", newline="") as f:
                csv.writer(f).writerow(EVAL_CSV_COLUMNS)
            self.evaluate_now()  # the starting point (after any warm start)

    def _on_step(self) -> bool:
        if self.bar is not None:
            self.bar.update(1)
        for info in self.locals.get("infos", ()):
            for key, value in info.items():
                if key.startswith(_REWARD_PREFIX):
                    self.logger.record_mean(f"reward/{key[len(_REWARD_PREFIX) :]}", value)
        n = self.num_timesteps
        if n % self.cfg.eval.every_steps == 0:
            self.evaluate_now()
        if n % self.cfg.checkpoint_every_steps == 0:
            save_checkpoint(self.model, self.run_dir)
        return True

    def evaluate_now(self) -> dict[str, Any]:
        """One periodic evaluation: a row of ``eval.csv``, TensorBoard, the kept / best files."""
        actor = actor_from_sac(self.model)
        res = selection_score(actor, self.cfg)
        worst = res["eta_pf_worst"]
        self.last_eta = res["eta_pf"]
        curriculum = getattr(self.training_env.envs[0].unwrapped, "curriculum", None)  # type: ignore[attr-defined]  # a DummyVecEnv
        level = curriculum.level if curriculum is not None else float("nan")
        self._write_row(res, level)
        self.logger.record("eval/eta_pf", _nan(res["eta_pf"]))
        self.logger.record("eval/tilt_robot_deg", res["tilt_robot_deg"])
        self.logger.record("eval/eta_pf_worst", _nan(worst))
        self.logger.record("eval/drift_mm_s", res["drift_mm_s"])
        self.logger.record("curriculum/level", level)
        step = self.num_timesteps
        if self.cfg.eval.keep_policies:
            keep = self.run_dir / "policies" / f"step_{step:07d}.pt"
            keep.parent.mkdir(exist_ok=True)
            export_policy(actor, keep, self.cfg, step, worst)
        ok = eligible(res["falls_all"], res["drift_mm_s"], self.cfg.eval.max_drift_mm_s)
        if worst is not None and worst > self.best_eta and ok:
            self.best_eta = worst
            export_policy(actor, self.run_dir / "best_policy.pt", self.cfg, step, worst)
        if self.bar is not None:
            self.bar.set_postfix_str(
                f"eta_PF={_nan(res['eta_pf']):.1f}% worst={_nan(worst):.1f}% level={level:.2f}"
            )
        return res

    def _write_row(self, res: dict[str, Any], level: float) -> None:
        wall = time.time() - self.start_wall
        with self.csv_path.open("a", newline="") as f:
            csv.writer(f).writerow(
                [
                    self.num_timesteps,
                    f"{wall:.1f}",
                    f"{_nan(res['eta_pf']):.3f}",
                    f"{res['tilt_bench_deg']:.4f}",
                    f"{res['tilt_robot_deg']:.4f}",
                    res["falls"],
                    f"{level:.2f}",
                    f"{_nan(res['eta_pf_worst']):.3f}",
                    res["falls_all"],
                    f"{res['drift_mm_s']:.3f}",
                ]
            )

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.close()
