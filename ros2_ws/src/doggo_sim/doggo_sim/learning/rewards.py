"""The reward of :class:`~doggo_sim.learning.env.DoggoBalanceEnv`, one named function a term.

Paper Eq. 2, ``r = 1 - ||o_b - o_b'|| - k ||p_b - p_b'||``, minus the shaping terms of
:class:`~doggo_sim.learning.env_config.RewardConfig`.  As in legged_gym's ``LeggedRobot``
(``_prepare_reward_function``: each name in the reward scales finds its ``_reward_<name>``
method, ``compute_reward`` adds ``scale * term`` by name), each term is a method
``_reward_<name>`` of :class:`RewardTerms` that returns the term unweighted, and its scale by
name comes from the config's weights; the reward is the sum of ``scale * term`` over
:data:`REWARD_NAMES`, in that order.  A term whose scale is 0 is not computed and adds 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from doggo_policy import contract
from doggo_policy.kinematics import motors_to_leg
from doggo_sim.learning.env_config import RewardConfig

#: The terms by name, in the order they are added.
REWARD_NAMES = (
    "survive",
    "orientation",
    "position",
    "tilt",
    "action_rate",
    "drift",
    "slip",
    "swing",
    "fall",
)
#: The step ``info`` key of each term's signed contribution (``reward_<name>``).
REWARD_TERMS = tuple(f"reward_{name}" for name in REWARD_NAMES)


def leg_swing(q: np.ndarray) -> list[float]:
    """Each leg's virtual leg angle theta [rad] for joint positions ``q`` (contract order)."""
    return [motors_to_leg(float(q[2 * i]), float(q[2 * i + 1]))[0] for i in range(len(q) // 2)]


_NOMINAL_SWING = leg_swing(contract.nominal_array())


@dataclass(frozen=True)
class RewardStep:
    """What one control period's reward terms read."""

    action: np.ndarray  #: the applied action (after noise and clipping)
    prev_action: np.ndarray  #: the previous period's
    positions: tuple[Any, Any]  #: trunk position [m] before and after the period
    eulers: tuple[Any, Any]  #: trunk roll, pitch, yaw [rad] before and after
    tilt: float  #: robot theta_z [rad] after the period
    q: np.ndarray  #: joint positions [rad] after the period (contract order)
    ended: bool  #: the period ends the episode (fall or off the platform)
    foot_slip_speed: Callable[[], float]  #: the feet's summed speed along the platform [m/s]


def reward_scales(w: RewardConfig, *, ramp_episode: bool) -> dict[str, float]:
    """Each term's scale by name: Eq. 2's +1 / -1 / -k, minus each shaping weight.

    On a ramp episode the slip is charged at ``ramp_slip_weight`` instead of ``slip_weight``
    (0 by default: a ramp tests how far the robot stays up, not where it stands).
    """
    return {
        "survive": 1.0,
        "orientation": -1.0,
        "position": -w.k,
        "tilt": -w.tilt_weight,
        "action_rate": -w.action_rate_weight,
        "drift": -w.drift_weight,
        "slip": -(w.ramp_slip_weight if ramp_episode else w.slip_weight),
        "swing": -w.swing_weight,
        "fall": -w.fall_penalty,
    }


class RewardTerms:
    """The reward's terms by name (``_reward_<name>``) and their scaled sum."""

    def __init__(self, weights: RewardConfig) -> None:
        """Find each name's term; the scales of plain and ramp episodes from ``weights``."""
        self._functions: dict[str, Callable[[RewardStep], float]] = {
            name: getattr(self, f"_reward_{name}") for name in REWARD_NAMES
        }
        self._scales = {ramp: reward_scales(weights, ramp_episode=ramp) for ramp in (False, True)}

    def compute(self, s: RewardStep, *, ramp_episode: bool) -> tuple[float, dict[str, float]]:
        """The reward and each term's signed contribution, keyed ``reward_<name>``.

        ``scale * _reward_<name>(s)`` summed by name in :data:`REWARD_NAMES` order; a zero
        scale skips its term (0.0, not computed), and a zero product is reported as 0.0.
        """
        scales = self._scales[ramp_episode]
        reward = 0.0
        terms: dict[str, float] = {}
        for name in REWARD_NAMES:
            scale = scales[name]
            value = scale * self._functions[name](s) if scale else 0.0
            value = value if value else 0.0  # no -0.0 where a cost is 0
            terms[f"reward_{name}"] = value
            reward += value
        return reward, terms

    @staticmethod
    def _reward_survive(s: RewardStep) -> float:
        """1 for every period (Eq. 2's constant)."""
        return 1.0

    @staticmethod
    def _reward_orientation(s: RewardStep) -> float:
        """||o_b - o_b'||: the norm of the period's roll / pitch / yaw change [rad] (wrapped)."""
        (eul0, eul1) = s.eulers
        d_eul = [
            (b - c + math.pi) % (2 * math.pi) - math.pi for b, c in zip(eul1, eul0, strict=True)
        ]
        return math.sqrt(sum(v * v for v in d_eul))

    @staticmethod
    def _reward_position(s: RewardStep) -> float:
        """||p_b - p_b'||: how far the trunk moved in the period [m]."""
        return math.dist(s.positions[1], s.positions[0])

    @staticmethod
    def _reward_tilt(s: RewardStep) -> float:
        """The robot's theta_z [rad]."""
        return s.tilt

    @staticmethod
    def _reward_action_rate(s: RewardStep) -> float:
        """||a - a_prev||^2."""
        return float(np.sum((s.action - s.prev_action) ** 2))

    @staticmethod
    def _reward_drift(s: RewardStep) -> float:
        """The trunk's horizontal distance from the platform centre [m]."""
        pos1 = s.positions[1]
        return math.hypot(pos1[0], pos1[1])

    @staticmethod
    def _reward_slip(s: RewardStep) -> float:
        """The feet's summed slip speed along the platform [m/s]."""
        return s.foot_slip_speed()

    @staticmethod
    def _reward_swing(s: RewardStep) -> float:
        """sum over legs of (theta - theta_stand)^2 [rad^2]."""
        return sum((t - t0) ** 2 for t, t0 in zip(leg_swing(s.q), _NOMINAL_SWING, strict=True))

    @staticmethod
    def _reward_fall(s: RewardStep) -> float:
        """1 on the period that ends the episode, else 0."""
        return 1.0 if s.ended else 0.0
