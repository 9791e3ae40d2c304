"""Re-score a training run's kept policy files with the trainer's own selection.

``train`` scores each periodic evaluation by its worst eta_PF over the training condition, the
``eval.selection_conditions`` and the ``eval.selection_latency_steps`` of its config, and keeps
the best eligible one (no fall, walk under ``eval.max_drift_mm_s``) as ``best_policy.pt``.  With
``eval.keep_policies`` every evaluated actor is on disk (``RUN/policies/step_*.pt``): this script
applies the same scoring (``doggo_sim.learning.selection.selection_score``, same seeds) to them under another
selection, e.g. delays the run did not select on, and prints the table and the best file.

    . scripts/env.sh && python bench/select_kept_policies.py runs/R --latency-steps 2,3
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
from pathlib import Path

import torch

from doggo_policy.policy_file import load_policy
from doggo_sim.learning.selection import eligible, selection_score
from doggo_sim.learning.train_config import TrainConfig, load_config


def _fmt(eta: float | None, width: int) -> str:
    """An eta_PF [%] for the table ('n/a' where undefined)."""
    return f"{eta:{width}.2f}" if eta is not None else f"{'n/a':>{width}}"


def score(args: tuple[str, TrainConfig]) -> tuple[str, float | None, int, float, float | None]:
    """(file, worst eta_PF, falls, walk mm/s, eta_PF at the training condition)."""
    path, cfg = args
    torch.set_num_threads(1)
    res = selection_score(load_policy(path).module, cfg)
    return path, res["eta_pf_worst"], res["falls_all"], res["drift_mm_s"], res["eta_pf"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--latency-steps", default="", help="selection delays, e.g. 2,3")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    lats = [int(v) for v in args.latency_steps.split(",") if v.strip()]
    cfg = load_config(args.run_dir / "config.yaml", {"eval": {"selection_latency_steps": lats}})
    files = sorted(str(p) for p in (args.run_dir / "policies").glob("step_*.pt"))
    with mp.get_context("spawn").Pool(args.workers) as pool:
        rows = pool.map(score, [(f, cfg) for f in files])
    print(f"selection delays {lats}; file, worst eta_PF [%], falls, walk [mm/s], eta_PF 100/90")
    best = None
    for path, worst, falls, drift, eta in rows:
        ok = eligible(falls, drift, cfg.eval.max_drift_mm_s) and worst is not None
        print(
            f"{Path(path).name} {_fmt(worst, 8)} {falls} {drift:5.2f} {_fmt(eta, 7)}"
            f"{'' if ok else ' x'}"
        )
        if ok and (best is None or worst > best[1]):
            best = (path, worst)
    print(f"best eligible: {best[0]} ({best[1]:.2f} %)" if best else "no eligible file")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
