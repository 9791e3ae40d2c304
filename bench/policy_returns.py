"""Mean reward per step and eta_PF of policies on a training config's own distribution.

Tells "the critic led the actor to a worse policy by SAC's own reward" apart from "the reward
disagrees with eta_PF": each policy runs the same episodes of the config's training env
(curriculum held at ``--level``, its domain randomisation, noise and reward shaping) with
deterministic actions. Policies are TorchScript policy files or SB3 checkpoints (``.zip``).

    . scripts/env.sh && python bench/policy_returns.py --config runs/R/config.yaml \\
        runs/R/best_policy.pt runs/R/policy.pt [--episodes 8] [--level 1.0]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from doggo_policy.metrics import RunningEta
from doggo_policy.policy_file import load_policy
from doggo_sim.learning.export import actor_from_sac
from doggo_sim.learning.rollout import Controller, run_episode, torch_controller
from doggo_sim.learning.sac_model import make_env
from doggo_sim.learning.train_config import load_config


def policy_controller(path: str) -> Controller:
    """obs (contract units) -> joint targets for a policy file or an SB3 ``.zip``."""
    if path.endswith(".zip"):
        from stable_baselines3 import SAC

        return torch_controller(actor_from_sac(SAC.load(path, device="cpu")))  # as exported
    return torch_controller(load_policy(Path(path)).module)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", type=Path, required=True)
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--level", type=float, default=1.0, help="curriculum level held fixed")
    ap.add_argument("policies", nargs="+")
    args = ap.parse_args()
    torch.set_num_threads(1)
    cfg = load_config(args.config)
    for path in args.policies:
        controller = policy_controller(path)
        env = make_env(cfg, seed_offset=777)
        tilts = RunningEta()
        total = 0.0
        steps = falls = 0
        try:
            for ep in range(args.episodes):
                if env.curriculum is not None:
                    env.curriculum.level = args.level  # the draw at reset uses this level
                episode = run_episode(env, controller, 5000 + ep, tilts=tilts)
                total += episode.reward
                steps += episode.steps
                falls += int(episode.terminated)
        finally:
            env.close()
        print(
            f"{path}: mean reward/step {total / steps:.4f}, eta_PF {tilts.eta_percent:.2f} %, "
            f"falls {falls}"
        )


if __name__ == "__main__":
    main()
