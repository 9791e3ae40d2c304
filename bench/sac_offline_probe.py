"""SAC offline probe: do SAC's actor updates keep the warm start on the warm start's own data?

Builds the trainer's warm start from the default config (LEVEL demonstrations in the replay
buffer, behaviour cloning of the actor, critic-only updates), then runs plain SAC gradient steps
on that buffer alone (no new environment data) and prints, every ``--every`` updates, the
deterministic eta_PF at the training condition and how saturated the actor's mean action is
(share of components with |a| > 0.95, and the mean action's spread over the buffer's states).
About 3-5 minutes on one core: a quick look at the failure mode of issue 4
(docs/experiments/discount-and-collapse.md).  Offline results do not predict online ones: with
gamma 0.8 this probe still degrades, online SAC improves.

Defaults: curriculum and domain randomisation off.  ``--cql-weight`` adds a CQL(H) penalty
(Kumar et al., 2020) to every critic step: ``w * (logsumexp_a Q(s, a) - Q(s, a_data))`` over
uniform and policy actions with importance weights, on a batch of its own.

    . scripts/env.sh && python bench/sac_offline_probe.py [--gamma 0.99] [--critic-warmup 5000]
        [--cql-weight 0] [--rounds 6] [--every 250] [--randomize]
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor

from doggo_sim.learning.export import actor_from_sac
from doggo_sim.learning.sac_model import NormalizedObservation, make_env, new_model
from doggo_sim.learning.selection import evaluate_eta
from doggo_sim.learning.train_config import WARM_START_CONFIG_PATH, load_config
from doggo_sim.learning.warm_start import add_demonstrations


class CQLCriticOptimizer:
    """SB3's critic optimizer with a CQL(H) gradient added before each step."""

    def __init__(self, model: SAC, optimizer: torch.optim.Optimizer, weight: float, n: int) -> None:
        self._model = model
        self._opt = optimizer
        self.weight = weight
        self.n = n
        self.last_gap = float("nan")

    def __getattr__(self, name: str) -> Any:
        return getattr(self._opt, name)

    def step(self, closure: Any = None) -> Any:
        m = self._model
        b = m.replay_buffer.sample(m.batch_size)
        obs, a_data = b.observations, b.actions
        rows, dim = a_data.shape
        rep = obs.repeat_interleave(self.n, 0)
        a_uniform = torch.empty(rows * self.n, dim).uniform_(-1.0, 1.0)
        with torch.no_grad():
            a_pi, logp = m.actor.action_log_prob(rep)
        # Importance weights: the uniform density 2^-dim, the policy's own density.
        q_u = torch.cat(m.critic(rep, a_uniform), 1).view(rows, self.n, -1) + dim * math.log(2)
        q_p = torch.cat(m.critic(rep, a_pi), 1).view(rows, self.n, -1) - logp.view(rows, -1, 1)
        lse = torch.logsumexp(torch.cat([q_u, q_p], 1), dim=1)
        q_d = torch.cat(m.critic(obs, a_data), 1)
        gap = (lse - q_d).mean()
        (self.weight * q_d.shape[1] * gap).backward()
        self.last_gap = float(gap.item())
        return self._opt.step(closure)


def saturation(model: SAC) -> tuple[float, float]:
    """Share of saturated mean-action components, and their spread over buffer states."""
    buf = model.replay_buffer
    obs = torch.as_tensor(buf.observations[: buf.size() : 10, 0])
    with torch.no_grad():
        a = model.actor(obs, deterministic=True).numpy()
    return float((np.abs(a) > 0.95).mean()), float(a.std(axis=0).mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--gamma", type=float)
    ap.add_argument("--critic-warmup", type=int, help="critic-only updates of the warm start")
    ap.add_argument("--cql-weight", type=float, default=0.0)
    ap.add_argument("--cql-actions", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--every", type=int, default=250)
    ap.add_argument("--randomize", action="store_true", help="keep domain randomisation on")
    args = ap.parse_args()
    over: dict[str, Any] = {"env": {"curriculum": False}}
    if not args.randomize:
        over["randomization"] = {"enabled": False}
    if args.gamma is not None:
        over["sac"] = {"gamma": args.gamma}
    if args.critic_warmup is not None:
        over["demonstrations"] = {"critic_warmup_steps": args.critic_warmup}
    cfg = load_config(WARM_START_CONFIG_PATH, over)
    torch.set_num_threads(1)
    env = Monitor(NormalizedObservation(make_env(cfg)))
    model = new_model(cfg, env)
    if args.cql_weight > 0:
        model.critic.optimizer = CQLCriticOptimizer(  # type: ignore[assignment]  # duck-typed: step / zero_grad
            model, model.critic.optimizer, args.cql_weight, args.cql_actions
        )
    t0 = time.time()
    add_demonstrations(model, env, cfg)
    model.set_logger(configure(None, []))  # SAC.train logs
    print(f"warm start: {time.time() - t0:.0f} s, {model.replay_buffer.size()} transitions")
    print("updates  eta_PF[%]  falls  saturated  spread  cql_gap")
    for k in range(args.rounds + 1):
        if k:
            model.train(gradient_steps=args.every, batch_size=model.batch_size)
        res = evaluate_eta(actor_from_sac(model), cfg, seed=cfg.seed)
        eta = math.nan if res["eta_pf"] is None else res["eta_pf"]
        sat, spread = saturation(model)
        gap = getattr(model.critic.optimizer, "last_gap", float("nan"))
        print(
            f"{k * args.every:7d}  {eta:9.1f}  {res['falls']:5d}  {sat:9.3f}"
            f"  {spread:6.3f}  {gap:7.2f}",
            flush=True,
        )
    env.close()


if __name__ == "__main__":
    main()
