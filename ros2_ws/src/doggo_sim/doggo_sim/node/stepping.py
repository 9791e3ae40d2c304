"""Stepping ``sim_node``'s env on the node's sim clock (:class:`EpisodeStepper`): one control
period at a time, a new episode after a fall, at an episode's end and on request.

Sim time runs on across episodes and jumps by the settle time at each reset.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Protocol

import numpy as np
from rclpy.impl.rcutils_logger import RcutilsLogger

from doggo_sim.experiments.runner import spec_env
from doggo_sim.learning.env import DoggoBalanceEnv
from doggo_sim.node.parameters import EVALUATE_DEFAULTS, SimNodeConfig
from doggo_sim.node.summary import RunCounters
from doggo_sim.rig_data.sim_params import SimParams, load_overlay

#: Episode length used when ``episode_seconds`` is 0 (no truncation) [s].
NO_TRUNCATION_S = 1e7


def node_overlay(cfg: SimNodeConfig) -> SimParams | None:
    """The ``sim_params`` overlay (None where the parameter is empty); ValueError in one line
    names a bad file."""
    return load_overlay(cfg.sim_params, "sim_params") if cfg.sim_params else None


def build_env(cfg: SimNodeConfig, overlay: SimParams | None = None) -> DoggoBalanceEnv:
    """The env exactly as ``runner.run_one`` builds it for the EG group (``evaluate
    --sim-params`` with the ``sim_params`` file and its ``overlay``)."""
    seconds = cfg.episode_seconds if cfg.episode_seconds > 0 else NO_TRUNCATION_S
    plant: dict[str, Any] = {}
    if overlay is not None:
        plant = {"sim_params": cfg.sim_params, "trunk_mass_kg": overlay.trunk_mass_kg,
                 "latency_steps": overlay.latency_steps}  # fmt: skip
    spec = replace(
        EVALUATE_DEFAULTS,
        delta_deg_s=cfg.delta_deg_s,
        epsilon_deg=cfg.epsilon_deg,
        disturbance=cfg.disturbance,
        seconds=seconds,
        obs_noise=cfg.obs_noise,
        action_noise=cfg.action_noise,
        amplitude_m=cfg.amplitude_m,
        noise_m=cfg.noise_m,
        engine=cfg.engine,
        **plant,
    )
    return spec_env(spec)


class StepOutputs(Protocol):
    """What the stepper tells the node."""

    def episode_started(self) -> None:
        """The env was reset: a new episode begins at the current sim time."""

    def publish_observation(self) -> None:
        """Publish the current observation."""

    def publish_diagnostics(self) -> None:
        """Publish a status now (an event happened)."""


class EpisodeStepper:
    """The env, its current observation and the run's sim clock (in ``counters``)."""

    def __init__(
        self,
        env: DoggoBalanceEnv,
        counters: RunCounters,
        outputs: StepOutputs,
        logger: RcutilsLogger,
    ) -> None:
        self.env = env
        self._c = counters
        self._outputs = outputs
        self._logger = logger
        self.dt = env.sim_cfg.control_dt
        self.period_ns = int(round(self.dt * 1e9))
        self.settle_ns = env.settle_steps * self.period_ns
        self.duration_steps = 0  #: periods to run; 0 = unbounded
        self.obs: np.ndarray | None = None

    def set_duration(self, duration_s: float) -> None:
        """Run ``duration_s`` of sim time in all (0 = until stopped)."""
        self.duration_steps = int(round(duration_s / self.dt)) if duration_s > 0 else 0

    def done(self) -> bool:
        """Whether the run's ``duration_s`` is stepped."""
        return bool(self.duration_steps) and self._c.steps >= self.duration_steps

    def reset(self, seed: int | None, reason: str) -> None:
        """Start a new episode (settle included); ``seed`` None continues the env's stream."""
        c = self._c
        self.obs, _ = self.env.reset(seed=seed)
        if c.episode > 0:
            c.resets += 1
            c.sim_ns += self.settle_ns
            self._logger.info(
                f"reset ({reason}): episode {c.episode + 1} at sim time {c.sim_ns * 1e-9:.3f} s"
            )
            c.event(f"reset: {reason}")
        c.episode += 1
        c.episode_steps = 0
        self._outputs.episode_started()

    def advance(self, action: np.ndarray) -> None:
        """Step one control period, publish its observation; reset after a fall or an end."""
        c = self._c
        obs, _, terminated, truncated, info = self.env.step(action)
        self.obs = obs
        c.steps += 1
        c.episode_steps += 1
        c.sim_ns += self.period_ns
        c.sum_robot += info["tilt_robot_rad"]
        c.sum_bench += info["tilt_bench_rad"]
        self._outputs.publish_observation()
        if terminated:
            c.falls += 1
            msg = (
                f"FALL: trunk tilt {math.degrees(info['tilt_robot_rad']):.1f} deg at episode "
                f"time {info['time_s']:.2f} s (fall {c.falls}); resetting"
            )
            self._logger.error(msg)
            c.event(msg)
            self._outputs.publish_diagnostics()
        elif truncated:
            self._logger.info(f"episode {c.episode} ended after {info['time_s']:.2f} s")
        if (terminated or truncated) and not self.done():
            self.reset(seed=None, reason="fall" if terminated else "episode end")
