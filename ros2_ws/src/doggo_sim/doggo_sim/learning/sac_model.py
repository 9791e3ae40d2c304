"""SB3 SAC set up for the balance task: the training env, its observation wrappers, the
asymmetric (privileged) critic and :class:`WarmStartSAC`."""

from __future__ import annotations

from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.sac.policies import Actor, SACPolicy

from doggo_policy import contract
from doggo_policy.policy_file import observation_normalization
from doggo_sim.learning.env import DoggoBalanceEnv
from doggo_sim.learning.train_config import TrainConfig


class WarmStartSAC(SAC):
    """SB3 SAC whose actor learns at ``actor_lr_scale`` times the critic's learning rate.

    A warm-started actor is already good; with the critic's rate it follows the young critic's
    extrapolation errors and collapses within a few thousand updates (seen in our runs).
    """

    def __init__(self, *args: Any, actor_lr_scale: float = 1.0, **kwargs: Any) -> None:
        self.actor_lr_scale = float(actor_lr_scale)
        super().__init__(*args, **kwargs)

    def _update_learning_rate(self, optimizers) -> None:
        super()._update_learning_rate(optimizers)
        for group in self.actor.optimizer.param_groups:
            group["lr"] *= self.actor_lr_scale


class NormalizedObservation(gym.ObservationWrapper):
    """The policy's fixed input normalisation (the exported actor applies the same)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        offset, scale = observation_normalization()
        self._offset = np.asarray(offset, dtype=np.float32)
        self._scale = np.asarray(scale, dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return ((observation - self._offset) / self._scale).astype(np.float32)


class PrivilegedObservation(gym.ObservationWrapper):
    """Appends the env's :meth:`~DoggoBalanceEnv.privileged_state` for an asymmetric critic.

    The first 28 numbers stay the policy's (normalised) observation: :class:`AsymmetricSACPolicy`
    gives the actor only those, the critics everything. The undelayed measurement gets the
    policy's normalisation, the episode parameters a fixed one around their nominal values.
    """

    #: Offset and scale of (delay, trunk mass, friction, motor strength, mount roll, pitch,
    #: foot stiffness factor).
    HIDDEN_OFFSET = np.array([1.5, 4.0, 0.85, 1.0, 0.0, 0.0, 1.0], dtype=np.float32)
    HIDDEN_SCALE = np.array([1.5, 1.0, 0.25, 0.15, 0.035, 0.035, 0.5], dtype=np.float32)

    def __init__(self, env: NormalizedObservation) -> None:
        if not isinstance(env, NormalizedObservation):
            raise TypeError("PrivilegedObservation wraps a NormalizedObservation")
        super().__init__(env)
        self._n = env.observation_space.shape[0]  # type: ignore[index]  # a Box: shape is set
        n = self._n * 2 + len(self.HIDDEN_OFFSET)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        priv = self.env.unwrapped.privileged_state()  # type: ignore[attr-defined]  # DoggoBalanceEnv
        latest = self.env.observation(priv[: self._n])  # type: ignore[attr-defined]  # the policy's normalisation (NormalizedObservation, checked in __init__)
        hidden = (priv[self._n :] - self.HIDDEN_OFFSET) / self.HIDDEN_SCALE
        return np.concatenate([observation, latest, hidden]).astype(np.float32)


class FirstObservations(BaseFeaturesExtractor):
    """The actor's features: the policy's own 28 observations, nothing privileged."""

    def __init__(self, observation_space: gym.Space) -> None:
        super().__init__(observation_space, features_dim=contract.OBSERVATION_SIZE)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return observations[..., : self.features_dim]


class AsymmetricSACPolicy(SACPolicy):
    """SB3's SAC policy whose actor sees only the contract observation (deployable as is) and
    whose critics also see :class:`PrivilegedObservation`'s extra state (training only)."""

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> Actor:
        kwargs = self._update_features_extractor(
            self.actor_kwargs, FirstObservations(self.observation_space)
        )
        return Actor(**kwargs).to(self.device)


def policy_observation(obs: np.ndarray) -> np.ndarray:
    """The policy's normalised 28 observations of a (possibly privileged) training observation."""
    return obs[..., : contract.OBSERVATION_SIZE]


def make_env(cfg: TrainConfig, seed_offset: int = 0) -> DoggoBalanceEnv:
    """The training env of a config (shaped reward, curriculum, randomisation, the plant of
    ``env.sim_params``), seeded."""
    e = cfg.env
    env = DoggoBalanceEnv(
        e.training_disturbance_config(),
        reward=e.reward_config(),
        noise=e.noise_config(),
        randomization=cfg.randomization,
        episode=e.episode_config(),
        curriculum=cfg.curriculum if e.curriculum else None,
        sim_config=e.sim_config(),
    )
    e.apply_plant(env)
    env.reset(seed=cfg.seed + seed_offset)
    return env


def training_env(cfg: TrainConfig, seed_offset: int = 0) -> gym.Env:
    """The env SAC trains on: normalised observations, plus the privileged state where
    ``sac.privileged_critic`` is on."""
    env = NormalizedObservation(make_env(cfg, seed_offset))
    if cfg.sac.privileged_critic:
        return PrivilegedObservation(env)
    return env


def mean_layer(model: SAC) -> tuple[torch.nn.Linear, float]:
    """SB3's mean layer and its pre-tanh clip (gSDE wraps it as Linear + Hardtanh)."""
    mu = model.actor.mu
    if isinstance(mu, torch.nn.Linear):
        return mu, 0.0
    layers = cast(torch.nn.Sequential, mu)  # gSDE: Linear + Hardtanh
    linear = next(m for m in layers if isinstance(m, torch.nn.Linear))
    clip = next((float(m.max_val) for m in layers if isinstance(m, torch.nn.Hardtanh)), 0.0)
    return linear, clip


def new_model(cfg: TrainConfig, env: gym.Env, tensorboard_log: str | None = None) -> WarmStartSAC:
    """A fresh :class:`WarmStartSAC` for ``env`` from the config's ``sac`` section.

    The Gaussian head starts calm (``sac.calm_init``): std = exp(initial_log_std) around the
    stand pose instead of SB3's std ~ 1 (tanh-saturated jumps that only teach the robot to fall).
    """
    sac = cfg.sac
    model = WarmStartSAC(
        AsymmetricSACPolicy if sac.privileged_critic else "MlpPolicy",
        env,
        actor_lr_scale=sac.actor_lr_scale,
        seed=cfg.seed,
        policy_kwargs={"net_arch": list(sac.net_arch), "activation_fn": torch.nn.ReLU},
        tensorboard_log=tensorboard_log,
        verbose=0,
        device="cpu",
        **sac.sb3_kwargs(),
    )
    if not sac.calm_init:
        return model
    with torch.no_grad():
        if isinstance(model.actor.log_std, torch.nn.Linear):
            model.actor.log_std.bias.fill_(sac.initial_log_std)
            model.actor.log_std.weight.mul_(0.1)
        else:  # gSDE: log_std is a parameter matrix
            model.actor.log_std.fill_(sac.initial_log_std)
        mu, _ = mean_layer(model)
        mu.weight.mul_(0.1)
        mu.bias.zero_()
    return model


def load_model(
    cfg: TrainConfig, path: Path, env: gym.Env, tensorboard_log: str | None = None
) -> WarmStartSAC:
    """A checkpoint's model (``save_checkpoint``), with its replay buffer beside it; the
    config's SAC settings (:meth:`~.train_config.SacSettings.stage_kwargs`) replace the
    checkpoint's, so a new stage's learning rate or target entropy takes effect."""
    model = WarmStartSAC.load(
        path,
        env=env,
        tensorboard_log=tensorboard_log,
        actor_lr_scale=cfg.sac.actor_lr_scale,
        **cfg.sac.stage_kwargs(),
    )
    model.load_replay_buffer(path.parent / "latest_buffer.pkl")
    return model
