"""The one episode loop: a controller on a :class:`DoggoBalanceEnv`, and what the episode gave.

Used by the trainer's periodic evaluation (:func:`doggo_sim.learning.selection.evaluate_eta`),
``evaluate`` (:func:`doggo_sim.experiments.runner.run_one`), the bundled policy's tests and
``bench/policy_returns.py``.  A controller maps an observation (contract units) to absolute
joint targets [rad]; the loop turns them into the env's actions with
``contract.targets_to_actions``.  ``None`` holds the stand pose (zero action).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from doggo_policy import contract
from doggo_policy.metrics import RunningEta
from doggo_sim.learning.env import DoggoBalanceEnv

#: observation (28, contract units) -> joint targets (8) [rad]
Controller = Callable[[np.ndarray], np.ndarray]


def torch_controller(module: Any) -> Controller:
    """A torch / TorchScript actor (``(1, 28) -> (1, 8)`` joint targets) as a Controller."""
    import torch

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            out = module(torch.as_tensor(obs, dtype=torch.float32).reshape(1, -1))
        return out.numpy().reshape(-1)

    return act


@dataclass
class Episode:
    """What one episode gave (tilts in rad, distances in m)."""

    #: Bench (reference) and robot theta_z of every step; shared by several episodes where the
    #: caller passed one accumulator to each.
    tilts: RunningEta
    steps: int = 0
    reward: float = 0.0  #: sum of the env's rewards
    terminated: bool = False  #: fell (or left the platform, where the env ends on that)
    last_info: dict[str, Any] = field(default_factory=dict)
    #: Where the robot stood on the platform at the start and the end (``stance_on_platform``).
    stance_start: tuple[float, float] = (0.0, 0.0)
    stance_end: tuple[float, float] = (0.0, 0.0)

    @property
    def stance_moved_m(self) -> float:
        """How far the robot walked on the platform over the episode."""
        (x0, y0), (x1, y1) = self.stance_start, self.stance_end
        return math.hypot(x1 - x0, y1 - y0)

    @property
    def time_s(self) -> float:
        """Simulated time of the last step."""
        return float(self.last_info.get("time_s", 0.0))


def run_episode(
    env: DoggoBalanceEnv,
    controller: Controller | None,
    seed: int | None,
    tilts: RunningEta | None = None,
    on_step: Callable[[dict[str, Any]], None] | None = None,
) -> Episode:
    """Reset ``env`` with ``seed`` and run ``controller`` until the episode ends.

    ``tilts``: an accumulator to add this episode's tilts to (a new one by default).
    ``on_step``: called with each step's ``info``.  A controller with a ``reset()`` method
    (LEVEL, REF19) is reset first.
    """
    reset = getattr(controller, "reset", None)
    if callable(reset):
        reset()
    obs, _ = env.reset(seed=seed)
    ep = Episode(tilts=tilts if tilts is not None else RunningEta())
    ep.stance_start = env.world.stance_on_platform()
    hold = np.zeros(contract.ACTION_SIZE)
    while True:
        action = hold if controller is None else contract.targets_to_actions(controller(obs))
        obs, reward, term, trunc, info = env.step(action)
        ep.tilts.add(info["tilt_bench_rad"], info["tilt_robot_rad"])
        ep.steps += 1
        ep.reward += reward
        ep.last_info = info
        if on_step is not None:
            on_step(info)
        if term or trunc:
            ep.terminated = bool(term)
            break
    ep.stance_end = env.world.stance_on_platform()
    return ep
