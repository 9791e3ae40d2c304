"""The settings of :class:`~doggo_sim.learning.env.DoggoBalanceEnv`, grouped by what they shape.

* :class:`DisturbanceConfig`: the bench's motion (``bench_driver.profiles``);
* :class:`RewardConfig`: Eq. 2's k and the weights of our shaping terms (all 0 by default);
* :class:`NoiseConfig`: the sensing and actuation errors of every episode (fixed);
* :class:`RandomizationConfig`: ranges drawn once per episode (off by default);
* :class:`EpisodeConfig`: length, settling, termination and the robot's trunk mass.

Each validates itself on construction, so a bad setting fails where it is written.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from bench_driver.profiles import DEFAULT_AMPLITUDE_M, MODES

#: Longest observation delay the env can model [control periods].
MAX_LATENCY_STEPS = 7


def _check_non_negative(owner: object, *names: str) -> None:
    for name in names:
        v = getattr(owner, name)
        if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be finite and >= 0, got {v!r}")


def check_latency_steps(name: str, value: object) -> int:
    """``value`` as an observation delay [control periods] in [0, MAX_LATENCY_STEPS]."""
    if isinstance(value, bool) or not isinstance(value, int | float) or int(value) != value:
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if not 0 <= int(value) <= MAX_LATENCY_STEPS:
        raise ValueError(f"{name} must be in [0, {MAX_LATENCY_STEPS}], got {value}")
    return int(value)


@dataclass(frozen=True)
class DisturbanceConfig:
    """The bench's motion: the profile mode and its settings (Table 1's delta / epsilon)."""

    mode: str = "sine"  #: one of ``bench_driver.profiles.MODES``
    delta_deg_s: float = 100.0
    epsilon_deg: float = 90.0
    amplitude_m: float = DEFAULT_AMPLITUDE_M
    noise_m: float = 0.0
    ramp_rate_deg_s: float = 1.0
    ramp_limit_deg: float = 45.0
    random_tilt_deg: float = 5.0
    #: Training only: the share of episodes that are a ramp instead (rate drawn uniformly from
    #: ``ramp_episode_rate_deg_s``, about a uniformly drawn horizontal axis, up to
    #: ``ramp_limit_deg``), so that the policy meets the large static tilts of Figs. 11-12.
    #: Ramp episodes do not move the curriculum; their feet's slip is charged at
    #: ``RewardConfig.ramp_slip_weight``.
    ramp_episode_fraction: float = 0.0
    ramp_episode_rate_deg_s: tuple[float, float] = (2.0, 5.0)
    #: Training only: the tilt a ramp episode stops at and holds [deg], drawn uniformly from
    #: this range (``None``: ``ramp_limit_deg``, and no draw), so that the policy also stands
    #: on a steep platform near the feet's friction angle instead of only passing through it.
    ramp_episode_limit_deg: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"unknown disturbance {self.mode!r}; expected one of {MODES}")
        if not 0.0 <= self.ramp_episode_fraction <= 1.0:
            raise ValueError(
                f"ramp_episode_fraction must be in [0, 1], got {self.ramp_episode_fraction}"
            )
        lo, hi = self.ramp_episode_rate_deg_s
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise ValueError(f"ramp_episode_rate_deg_s must be 0 < low <= high, got {(lo, hi)}")
        if self.ramp_episode_limit_deg is not None:  # the bounds: the profile's own check
            lo, hi = self.ramp_episode_limit_deg
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"ramp_episode_limit_deg must be low <= high, got {(lo, hi)}")


@dataclass(frozen=True)
class RewardConfig:
    """Paper Eq. 2, ``r = 1 - ||o_b - o_b'|| - k ||p_b - p_b'||``, minus shaping terms of ours.

    ``tilt_weight * theta_z``; ``action_rate_weight * ||a - a_prev||^2``; ``drift_weight * d``
    (d: the trunk's horizontal distance from the platform centre [m]); ``slip_weight * s`` (s:
    the feet's summed speed along the platform [m/s]); ``swing_weight * sum_legs (theta -
    theta_stand)^2`` (theta: a leg's virtual leg angle [rad]); ``fall_penalty`` once, on the
    step that ends the episode by a fall or by leaving the platform.  On ramp episodes the slip
    is charged at ``ramp_slip_weight`` instead of ``slip_weight``.

    Where the shaping makes a step's reward negative (``tilt_weight`` 10 does from 5.7 deg of
    robot tilt on, as on a steep ramp), ending the episode pays: its value is 0, staying up's is
    negative.  A ``fall_penalty`` above the discounted return of the worst state that stays up,
    ``(tilt_weight * pi / 2 - 1) / (1 - gamma)`` (73.5 at weight 10 and gamma 0.8), takes that
    reason to fall away.
    """

    k: float = 0.01
    tilt_weight: float = 0.0
    action_rate_weight: float = 0.0
    drift_weight: float = 0.0
    slip_weight: float = 0.0
    swing_weight: float = 0.0
    fall_penalty: float = 0.0
    ramp_slip_weight: float = 0.0

    def __post_init__(self) -> None:
        _check_non_negative(
            self, "k", "tilt_weight", "action_rate_weight", "drift_weight", "slip_weight",
            "swing_weight", "fall_penalty", "ramp_slip_weight",
        )  # fmt: skip


@dataclass(frozen=True)
class NoiseConfig:
    """Errors of every episode: multiplicative Gaussian ``obs_noise`` on the observation and
    additive ``action_noise`` on the action (the paper's 5 %), a fixed observation delay
    [control periods] and fixed factors on the observed joint velocities and torques (Fig. 10's
    e_v, e_t).  The delay applies where randomisation is off (it draws its own)."""

    obs_noise: float = 0.05
    action_noise: float = 0.05
    latency_steps: int = 0
    velocity_scale: float = 1.0
    torque_scale: float = 1.0

    def __post_init__(self) -> None:
        _check_non_negative(self, "obs_noise", "action_noise")
        check_latency_steps("latency_steps", self.latency_steps)


@dataclass(frozen=True)
class RandomizationConfig:
    """Domain randomisation ranges, drawn once per episode (all off by default)."""

    enabled: bool = False
    #: Around the rig-facing model's 4.16 kg: the paper's 3 kg robot to a 5.6 kg real one.
    trunk_mass_kg: tuple[float, float] = (3.0, 5.0)
    foot_friction: tuple[float, float] = (0.6, 1.1)
    #: Real / configured torque constant: 8.27/KV with the MN5212's KV within about +-15 %.
    motor_strength: tuple[float, float] = (0.85, 1.15)
    #: Factor on the rubber foot's contact stiffness (log-uniform): Shore 40A-80A rubber is
    #: E = 1.5-8 MPa against the model's 3.6, and Hertz stiffness goes as E^(2/3).
    foot_stiffness_scale: tuple[float, float] = (0.6, 1.5)
    latency_steps: tuple[int, int] = (0, 2)  #: observation delay in control periods
    imu_mount_error_deg: float = 2.0  #: max roll / pitch error of the IMU mount
    #: Factors on the observed joint velocities and torques (Fig. 10's e_v, e_t: a wrong
    #: encoder scale or torque constant), log-uniform; drawn only where lo < hi.
    velocity_scale: tuple[float, float] = (1.0, 1.0)
    torque_scale: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        lo, hi = self.latency_steps
        if not 0 <= lo <= hi <= MAX_LATENCY_STEPS:
            raise ValueError(
                f"randomization latency_steps must satisfy 0 <= lo <= hi <= "
                f"{MAX_LATENCY_STEPS}, got {self.latency_steps}"
            )
        for name in ("velocity_scale", "torque_scale", "foot_stiffness_scale"):
            lo, hi = getattr(self, name)
            if not 0.0 < lo <= hi:
                raise ValueError(f"randomization {name} must satisfy 0 < lo <= hi, got {(lo, hi)}")


@dataclass(frozen=True)
class EpisodeConfig:
    """One episode: truncated after ``seconds``, started after ``settle_seconds`` on the
    platform held at its t = 0 pose; terminated when the robot falls (theta_z >= pi/2) and,
    where ``max_drift_m`` is set, when the trunk wanders that far from the platform centre.
    ``trunk_mass_kg``: the robot's trunk mass (None: the model's) where randomisation is off."""

    seconds: float = 10.0
    settle_seconds: float = 1.0
    max_drift_m: float | None = None
    trunk_mass_kg: float | None = None

    def __post_init__(self) -> None:
        _check_non_negative(self, "seconds", "settle_seconds")
