"""The warm start: a demonstrator's transitions in SAC's replay buffer (LEVEL, or a policy
file), the actor cloned from it (behaviour cloning of LEVEL; the file's weights copied), critic-only
updates, and an optional behaviour-cloning term kept in every actor update."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC

from doggo_policy import contract
from doggo_policy.policy_file import bundled_policy_path, load_policy, observation_normalization
from doggo_sim.control.level import LevelController
from doggo_sim.learning.rollout import torch_controller
from doggo_sim.learning.sac_model import mean_layer, policy_observation
from doggo_sim.learning.train_config import DEMONSTRATORS, TrainConfig


class BCRegularizedOptimizer:
    """The actor's optimizer with a behaviour-cloning term added to each SAC actor step.

    SB3's SAC calls ``actor.optimizer.zero_grad()``, back-propagates its actor loss and calls
    ``step()``; before the real step this adds the gradient of
    ``weight * mean|Q(s, a_demo)| * MSE(tanh(mean(s)), a_demo)`` on a demonstration batch, the
    TD3+BC actor objective (Fujimoto & Gu, 2021) with SAC's loss in place of TD3's.  The |Q|
    scale keeps the two terms comparable as the critic's values grow.  Everything else
    (``param_groups``, ``state_dict`` ...) is the wrapped optimizer's, so SB3's learning-rate
    schedule, saving and loading see a plain optimizer.
    """

    def __init__(
        self,
        model: SAC,
        optimizer: torch.optim.Optimizer,
        observations: np.ndarray,
        actions: np.ndarray,
        weight: float,
        batch_size: int = 256,
    ) -> None:
        self._model = model
        self._opt = optimizer
        self._x = torch.as_tensor(observations, dtype=torch.float32)
        self._y = torch.as_tensor(actions, dtype=torch.float32)
        self.weight = float(weight)
        self.batch_size = int(batch_size)
        self.last_bc_loss = float("nan")

    def __getattr__(self, name: str) -> Any:
        return getattr(self._opt, name)

    def step(self, closure: Any = None) -> Any:
        params = [p for g in self._opt.param_groups for p in g["params"]]
        if self.weight > 0.0 and any(p.requires_grad for p in params):
            idx = torch.randint(0, len(self._x), (self.batch_size,))
            x, y = self._x[idx], self._y[idx]
            with torch.no_grad():
                q = torch.cat(self._model.critic(x, y), dim=1).min(dim=1).values.abs().mean()
            mean, _, _ = self._model.actor.get_action_dist_params(x)
            bc = torch.nn.functional.mse_loss(torch.tanh(mean), y)
            (self.weight * q * bc).backward()
            self.last_bc_loss = float(bc.item())
        return self._opt.step(closure)


def install_bc_term(model: SAC, cfg: TrainConfig, demos_path: Path) -> None:
    """Wrap the actor's optimizer in :class:`BCRegularizedOptimizer` when ``bc_weight`` > 0."""
    weight = cfg.demonstrations.bc_weight
    if weight <= 0.0 or not demos_path.exists():
        return
    with np.load(demos_path) as d:
        model.actor.optimizer = BCRegularizedOptimizer(  # type: ignore[assignment]  # a wrapper with the Optimizer interface
            model, model.actor.optimizer, d["observations"], d["actions"], weight, model.batch_size
        )


def demonstration_file(cfg: TrainConfig) -> Path:
    """The policy file of ``demonstrations.controller: policy`` ('' = the bundled file)."""
    return Path(cfg.demonstrations.policy_file or bundled_policy_path())


def _demonstrator(
    cfg: TrainConfig,
) -> tuple[Callable[[np.ndarray], np.ndarray], Callable[[], None]]:
    """(contract-unit observation -> joint targets [rad], reset) of the config's controller."""
    demo = cfg.demonstrations
    if demo.controller == "policy":
        return torch_controller(load_policy(demonstration_file(cfg)).module), lambda: None
    ctrl = LevelController(demo.level_gains)
    return ctrl, ctrl.reset


def _collect(
    model: SAC, env: gym.Env, cfg: TrainConfig
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The demonstrator's noisy transitions into the replay buffer; returns (observations,
    clean actions)."""
    demo = cfg.demonstrations
    ctrl, ctrl_reset = _demonstrator(cfg)
    rng = np.random.default_rng(cfg.seed + 99)
    offset, obs_scale = (np.asarray(v, dtype=np.float32) for v in observation_normalization())
    obs, _ = env.reset()
    ctrl_reset()
    actions, observations = [], []
    for _ in range(demo.steps):
        raw = policy_observation(obs) * obs_scale + offset  # contract units for the controller
        clean = np.clip(contract.targets_to_actions(ctrl(raw)), -0.999, 0.999)
        noise = demo.action_noise * rng.standard_normal(clean.shape)
        a = np.clip(clean + noise, -0.999, 0.999)
        nxt, r, term, trunc, _ = env.step(a)
        model.replay_buffer.add(  # type: ignore[union-attr]  # SAC made its buffer in __init__
            obs[None],
            nxt[None],
            a[None].astype(np.float32),
            np.array([r]),
            np.array([term]),
            [{"TimeLimit.truncated": trunc and not term}],
        )
        # The buffer holds the executed (noisy) action, so the critic sees the action space
        # around the controller; behaviour cloning regresses onto the clean action.
        observations.append(obs)
        actions.append(clean)
        obs = nxt
        if term or trunc:
            obs, _ = env.reset()
            ctrl_reset()
    return observations, actions


def add_demonstrations(
    model: SAC, env: gym.Env, cfg: TrainConfig, demos_path: Path | None = None
) -> None:
    """Fill the replay buffer with a baseline controller's transitions; optional BC of the actor
    and critic-only updates.

    With ``demonstrations.bc_weight`` > 0 the clean demonstrations are saved to ``demos_path``
    for :func:`install_bc_term`.
    """
    demo = cfg.demonstrations
    if demo.controller not in DEMONSTRATORS:
        raise ValueError(f"unknown demonstration controller {demo.controller!r}")
    if demo.controller == "policy":
        copy_actor_from_file(model, demonstration_file(cfg))
    observations, actions = _collect(model, env, cfg)
    model.num_timesteps = 0
    if demos_path is not None and demo.bc_weight > 0.0:
        # The clean demonstrations of the behaviour-cloning term (kept for --resume).
        demos_path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(demos_path, observations=np.array(observations), actions=np.array(actions))
    if demo.bc_steps > 0 and demo.controller == "level":  # a file's actor is already exact
        behaviour_clone(model, observations, actions, demo.bc_steps, cfg.sac.initial_log_std)
    if demo.critic_warmup_steps > 0:
        warm_up_critic(model, demo.critic_warmup_steps)


def copy_actor_from_file(model: SAC, path: Path) -> None:
    """SB3's actor mean path (latent_pi -> mu) set to a policy file's (``actor_from_sac`` in
    reverse); the Gaussian head's log std keeps its initial value.  ValueError where the file's
    layers or its observation normalisation differ from the model's."""
    state = load_policy(path).module.state_dict()
    offset, scale = (torch.tensor(v, dtype=torch.float32) for v in observation_normalization())
    if not (torch.equal(state["obs_offset"], offset) and torch.equal(state["obs_scale"], scale)):
        raise ValueError(f"{path}: its observation normalisation is not the env's")
    dst = [m for m in model.actor.latent_pi if isinstance(m, torch.nn.Linear)]
    dst.append(mean_layer(model)[0])
    src = [k.removesuffix(".weight") for k in state if k.endswith(".weight")]  # latent.*, mu
    shapes = [tuple(state[f"{k}.weight"].shape) for k in src]
    if shapes != [tuple(d.weight.shape) for d in dst]:
        raise ValueError(f"{path}: layers {shapes} do not fit the model's actor")
    with torch.no_grad():
        for k, d in zip(src, dst, strict=True):
            d.weight.copy_(state[f"{k}.weight"])
            d.bias.copy_(state[f"{k}.bias"])


def warm_up_critic(model: SAC, steps: int) -> None:
    """Policy evaluation of the warm-started actor: critic (and entropy) updates only, so the
    first actor updates follow a critic that already knows these actions."""
    from stable_baselines3.common.logger import configure

    model.set_logger(configure(None, []))
    params = list(model.actor.parameters())
    for p in params:
        p.requires_grad_(False)
    try:
        model.train(gradient_steps=steps, batch_size=model.batch_size)
    finally:
        for p in params:
            p.requires_grad_(True)


def behaviour_clone(
    model: SAC,
    observations: list[np.ndarray],
    actions: list[np.ndarray],
    steps: int,
    initial_log_std: float = -2.0,
) -> None:
    """Regress the actor's deterministic action onto the demonstrations (MSE)."""
    x = torch.as_tensor(np.array(observations), dtype=torch.float32)
    y = torch.as_tensor(np.array(actions), dtype=torch.float32)
    opt = torch.optim.Adam(model.actor.parameters(), lr=1e-3)
    for _ in range(steps):
        idx = torch.randint(0, len(x), (256,))
        mean, log_std, _ = model.actor.get_action_dist_params(x[idx])
        # The mean follows the controller; the Gaussian head's log std is held at its initial
        # value (otherwise the untouched head drifts with the features BC shapes, and the
        # stochastic policy SAC then evaluates and explores with is far wider than intended).
        loss = torch.nn.functional.mse_loss(torch.tanh(mean), y[idx])
        loss = loss + 0.1 * torch.mean((log_std - initial_log_std) ** 2)
        opt.zero_grad()
        loss.backward()
        opt.step()
