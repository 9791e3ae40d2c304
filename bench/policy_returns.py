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
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from doggo_policy.policy_file import load_policy
from doggo_sim.learning.train import actor_from_sac, env_nominal, env_scale, load_config, make_env


def policy_actor(path: str) -> Callable[[np.ndarray], np.ndarray]:
    """obs (contract units) -> env action in [-1, 1] for a policy file or an SB3 ``.zip``."""
    if path.endswith(".zip"):
        from stable_baselines3 import SAC

        module = actor_from_sac(SAC.load(path, device="cpu"))  # what the export would hold
    else:
        module = load_policy(Path(path)).module

    def act(o: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            tgt = module(torch.as_tensor(o, dtype=torch.float32).reshape(1, -1)).numpy()
        return (tgt.reshape(-1) - env_nominal()) / env_scale()

    return act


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
        act = policy_actor(path)
        env = make_env(cfg, seed_offset=777)
        total = sum_pf = sum_robot = 0.0
        steps = falls = 0
        try:
            for ep in range(args.episodes):
                if env.curriculum is not None:
                    env.curriculum.level = args.level  # the draw at reset uses this level
                obs, _ = env.reset(seed=5000 + ep)
                done = False
                while not done:
                    obs, r, term, trunc, info = env.step(act(obs))
                    total += r
                    steps += 1
                    sum_pf += info["tilt_bench_rad"]
                    sum_robot += info["tilt_robot_rad"]
                    falls += int(term)
                    done = term or trunc
        finally:
            env.close()
        eta = 100.0 * (sum_pf - sum_robot) / sum_pf
        print(f"{path}: mean reward/step {total / steps:.4f}, eta_PF {eta:.2f} %, falls {falls}")


if __name__ == "__main__":
    main()
