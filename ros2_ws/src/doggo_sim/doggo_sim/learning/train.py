"""Train the SAC balance policy (Stable-Baselines3) and export it as a TorchScript policy file.

``ros2 run doggo_sim train [--config CONFIG.yaml] [--total-steps N] [--run-dir DIR] ...``
(``scripts/ros2run doggo_sim train`` without a ROS install).  A run directory holds the resolved config
(``config.yaml``), TensorBoard logs (``tb/``: SAC's losses, the evaluations, each reward term),
a CSV of periodic deterministic evaluations (``eval.csv``: steps, wall time, eta_PF at the
training condition and, with ``eval.selection_conditions``, the worst eta_PF over those
conditions too), checkpoints (``checkpoints/``: model + replay buffer, so ``--resume``
continues an interrupted run) and the exported ``policy.pt`` / ``best_policy.pt``.
``--init-from RUN`` starts a new stage of training: RUN's last checkpoint (model, replay
buffer, step count) trained on under ``--config`` (another reward, curriculum or selection).

The pieces: :mod:`~doggo_sim.learning.train_config` (the typed config),
:mod:`~doggo_sim.learning.sac_model` (env wrappers, SAC), :mod:`~doggo_sim.learning.warm_start`
(demonstrations), :mod:`~doggo_sim.learning.selection` (evaluations, best file),
:mod:`~doggo_sim.learning.monitor` (the callback), :mod:`~doggo_sim.learning.export`.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import torch
import yaml
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.utils import configure_logger

from doggo_sim import cli
from doggo_sim.learning.export import actor_from_sac, export_policy, save_checkpoint
from doggo_sim.learning.monitor import TrainingMonitor
from doggo_sim.learning.replay_relabel import charge_falls_in_file
from doggo_sim.learning.sac_model import load_model, new_model, training_env
from doggo_sim.learning.train_config import DEFAULT_CONFIG_PATH, TrainConfig, load_config
from doggo_sim.learning.typed_config import ConfigError
from doggo_sim.learning.warm_start import add_demonstrations, install_bc_term


def train(cfg: TrainConfig, run_dir: Path, resume: bool = False, progress: bool = True) -> Path:
    """Run SAC training to ``cfg.total_steps``; returns the exported policy path."""
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.torch_threads)
    (run_dir / "config.yaml").write_text(yaml.safe_dump(cfg.as_dict(), sort_keys=True))
    env = Monitor(training_env(cfg))
    tb = str(run_dir / "tb")
    ck = run_dir / "checkpoints" / "latest_model.zip"
    fresh = not (resume and ck.exists())
    model = new_model(cfg, env, tensorboard_log=tb) if fresh else load_model(cfg, ck, env, tb)
    start = time.time()
    demos_path = run_dir / "checkpoints" / "demonstrations.npz"
    if fresh and cfg.demonstrations.controller:
        add_demonstrations(model, env, cfg, demos_path)
    install_bc_term(model, cfg, demos_path)
    # TensorBoard logger set here, not by learn(): the critic warm-up above installs a silent
    # logger, and SB3 keeps a logger that was set by hand (the run had no tb/ logs at all).
    model.set_logger(configure_logger(0, tb, "sac", fresh))
    cb = TrainingMonitor(cfg, run_dir, start, progress)
    remaining = cfg.total_steps - int(model.num_timesteps)
    if remaining > 0:
        model.learn(
            total_timesteps=remaining,
            callback=cb,
            reset_num_timesteps=fresh,
            tb_log_name="sac",
            progress_bar=False,
        )
    else:  # already at the budget (a finished run resumed): evaluate and export only
        cb.init_callback(model)
    save_checkpoint(model, run_dir)
    res = cb.evaluate_now()
    out = run_dir / "policy.pt"
    export_policy(actor_from_sac(model), out, cfg, model.num_timesteps, None)
    summary = {
        "steps": int(model.num_timesteps),
        "wall_s": round(time.time() - start, 1),
        "final_eval": res,
        "best_eta_pf": cb.best_eta,
    }
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=1))
    env.close()
    return out


def init_from(source: Path, run_dir: Path, fall_penalty: float = 0.0) -> None:
    """Copy ``source``'s checkpoint into the new ``run_dir`` (ValueError if there is none, or
    if ``run_dir`` already has one: use ``--resume`` there).  Where the new stage's
    ``fall_penalty`` differs from the source run's, the copied buffer's falls are re-rewarded
    with the new one (:mod:`~doggo_sim.learning.replay_relabel`)."""
    src, dst = source / "checkpoints", run_dir / "checkpoints"
    names = ("latest_model.zip", "latest_buffer.pkl", "latest.json")
    missing = [n for n in names if not (src / n).is_file()]
    if missing:
        raise ValueError(f"--init-from {source}: no checkpoint ({', '.join(missing)} missing)")
    if (dst / "latest_model.zip").exists():
        raise ValueError(f"{run_dir} already has a checkpoint: continue it with --resume")
    dst.mkdir(parents=True, exist_ok=True)
    for n in names:
        shutil.copy2(src / n, dst / n)
    change = fall_penalty - load_config(source / "config.yaml").env.fall_penalty
    if change:
        falls = charge_falls_in_file(dst / "latest_buffer.pkl", change)
        print(f"init-from: {falls} falls in the buffer re-rewarded by {-change:+g}")


def settings_not_applied(source: Path, cfg: TrainConfig) -> list[str]:
    """The ``sac`` settings of ``cfg`` that a stage started from ``source``'s checkpoint does
    not take (:attr:`~.train_config.SacSettings.CHECKPOINT_KEEPS`) where they differ from the
    source run's, one message each."""
    old = load_config(source / "config.yaml").sac
    return [
        f"sac.{name} {getattr(cfg.sac, name)!r} is not applied: the checkpoint's carries on "
        f"({getattr(old, name)!r} in {source / 'config.yaml'})"
        for name in cfg.sac.CHECKPOINT_KEEPS
        if getattr(cfg.sac, name) != getattr(old, name)
    ]


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="train", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--config",
        type=Path,
        default=DEFAULT_CONFIG_PATH if DEFAULT_CONFIG_PATH.exists() else None,
        help="training config (default: config/scratch_rig.yaml, SAC from scratch)",
    )
    run_dir = Path("runs") / time.strftime("sac-%Y%m%d-%H%M%S")
    cli.add_output_dir(ap, "--run-dir", run_dir, "the directory the run writes")
    ap.add_argument("--total-steps", type=cli.non_negative_int, help="training steps in all")
    cli.add_seed(ap, default=None)
    ap.add_argument(
        "--eval-every", type=cli.non_negative_int, help="steps between deterministic evaluations"
    )
    ap.add_argument("--randomize", action="store_true", help="enable domain randomisation")
    ap.add_argument(
        "--learning-starts",
        type=cli.non_negative_int,
        help="env steps before SAC's first update (sac.learning_starts; the pipeline's smoke "
        "runs scale it with their steps)",
    )
    start = ap.add_mutually_exclusive_group()
    start.add_argument(
        "--resume",
        action="store_true",
        help="continue from run-dir/checkpoints under the run's own config.yaml (--config is "
        "not read; --total-steps and the other flags still apply)",
    )
    start.add_argument(
        "--init-from",
        type=Path,
        help="a run directory whose last checkpoint this run continues under --config",
    )
    cli.add_sim_params(ap, "the plant trained on (needs randomization.enabled: false)")
    cli.add_progress(ap)
    return ap


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    overrides: dict[str, Any] = {}
    if args.total_steps is not None:
        overrides["total_steps"] = args.total_steps
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.eval_every is not None:
        overrides["eval"] = {"every_steps": args.eval_every}
    if args.randomize:
        overrides["randomization"] = {"enabled": True}
    if args.sim_params:
        overrides.setdefault("env", {})["sim_params"] = args.sim_params
    if args.learning_starts is not None:
        overrides["sac"] = {"learning_starts": args.learning_starts}
    return overrides


def main(argv: list[str] | None = None) -> int:
    """Console entry point ``train``; a bad config (a key that does not exist, a value of the
    wrong type) exits with status 2 and names it."""
    args = _parser().parse_args(argv)
    resumed = args.run_dir / "config.yaml"
    resuming = args.resume and resumed.exists()
    path = resumed if resuming else args.config
    if resuming:
        print(f"train: resuming under {resumed}", file=sys.stderr)
    try:
        cfg = load_config(path, _overrides(args))
    except (ConfigError, OSError) as exc:
        print(f"train: error: {exc}", file=sys.stderr)
        return 2
    if args.init_from is not None:
        try:
            init_from(args.init_from, args.run_dir, cfg.env.fall_penalty)
            for notice in settings_not_applied(args.init_from, cfg):
                print(f"train: notice: {notice}", file=sys.stderr)
        except (OSError, ValueError, ConfigError) as exc:
            print(f"train: error: {exc}", file=sys.stderr)
            return 2
    resume = args.resume or args.init_from is not None
    out = train(cfg, args.run_dir, resume=resume, progress=not args.no_progress)
    print(f"policy written to {out}")
    print((args.run_dir / "summary.json").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
