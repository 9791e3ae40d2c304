"""Gymnasium environment ``DoggoBalance-v0``: keep the trunk level on the vibrating bench.

Observation: the contract's 28 numbers (joint positions, velocities, link-side torques, trunk
quaternion with yaw removed).  Action: 8 numbers in [-1, 1]; joint targets are
``nominal + phi * a`` (paper Eq. 3 with the stand pose as offset, ``contract.actions_to_targets``).
Reward: paper Eq. 2 plus optional shaping terms of ours, zero by default
(:class:`~doggo_sim.learning.env_config.RewardConfig`); each term's signed contribution is in the
step's ``info`` as ``reward_<term>`` (as Gymnasium's MuJoCo envs report theirs), so that the
terms add up to the reward.  Termination, truncation, noise and randomisation: the configs of
:mod:`doggo_sim.learning.env_config` (5 % observation and action noise by default, as in the
paper).  ``info["episode_eta_pf"]``: eta_PF [%] of the episode so far (None before a step).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np

from bench_driver.profiles import DisturbanceProfile, ProfileConfig
from doggo_policy import contract
from doggo_policy.kinematics import motors_to_leg
from doggo_policy.metrics import RunningEta, tilt_from_quaternion
from doggo_policy.observation import build_observation
from doggo_policy.orientation import from_rpy, multiply, normalize, to_rpy
from doggo_sim.learning.curriculum import CurriculumConfig, DisturbanceCurriculum
from doggo_sim.learning.env_config import (
    MAX_LATENCY_STEPS,
    DisturbanceConfig,
    EpisodeConfig,
    NoiseConfig,
    RandomizationConfig,
    RewardConfig,
)
from doggo_sim.physics.engine import make_world
from doggo_sim.physics.world import SimConfig

_NOMINAL = contract.nominal_array()


def leg_swing(q: np.ndarray) -> list[float]:
    """Each leg's virtual leg angle theta [rad] for joint positions ``q`` (contract order)."""
    return [motors_to_leg(float(q[2 * i]), float(q[2 * i + 1]))[0] for i in range(len(q) // 2)]


_NOMINAL_SWING = leg_swing(_NOMINAL)

#: The ``info`` keys of the reward's terms, in the order they are applied.
REWARD_TERMS = (
    "reward_survive",
    "reward_orientation",
    "reward_position",
    "reward_tilt",
    "reward_action_rate",
    "reward_drift",
    "reward_slip",
    "reward_swing",
    "reward_fall",
)


#: The env observes through the balance node's own observation builder.
observation_vector = build_observation


class DoggoBalanceEnv(gym.Env):
    """Doggo on the 3-DoF bench (see module docstring)."""

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 25}
    #: Longest observation delay the env can model [control periods].
    MAX_LATENCY_STEPS = MAX_LATENCY_STEPS

    def __init__(
        self,
        disturbance: DisturbanceConfig | None = None,
        *,
        reward: RewardConfig | None = None,
        noise: NoiseConfig | None = None,
        randomization: RandomizationConfig | None = None,
        episode: EpisodeConfig | None = None,
        curriculum: CurriculumConfig | None = None,
        sim_config: SimConfig | None = None,
        render_mode: str | None = None,
    ) -> None:
        """``curriculum``: the disturbance curriculum's settings (None: no curriculum)."""
        super().__init__()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}")
        dist = disturbance or DisturbanceConfig()
        self.sim_cfg = sim_config or SimConfig()
        self.profile_cfg = ProfileConfig(
            mode=dist.mode,
            delta_deg_s=dist.delta_deg_s,
            epsilon_deg=dist.epsilon_deg,
            amplitude_m=dist.amplitude_m,
            noise_m=dist.noise_m,
            ramp_rate_deg_s=dist.ramp_rate_deg_s,
            ramp_limit_deg=dist.ramp_limit_deg,
            random_tilt_deg=dist.random_tilt_deg,
            stroke_limit_m=self.sim_cfg.bench.stroke_limit_m,
        )
        DisturbanceProfile(self.profile_cfg)  # validates every setting now, not at reset
        for limit in dist.ramp_episode_limit_deg or ():  # and the ramp limits it may draw
            DisturbanceProfile(replace(self.profile_cfg, ramp_limit_deg=limit))
        self._ramp_fraction = dist.ramp_episode_fraction
        self._ramp_rates = dist.ramp_episode_rate_deg_s
        self._ramp_limits = dist.ramp_episode_limit_deg
        self._ramp_episode = False
        self.reward = reward or RewardConfig()
        self.noise = noise or NoiseConfig()
        self.randomization = randomization or RandomizationConfig()
        self.episode = episode or EpisodeConfig()
        rate = self.sim_cfg.control_rate_hz
        self.episode_steps = max(1, int(round(self.episode.seconds * rate)))
        self.settle_steps = int(round(self.episode.settle_seconds * rate))
        self.render_mode = render_mode
        self.curriculum = DisturbanceCurriculum(curriculum, seed=0) if curriculum else None
        self.observation_space = gym.spaces.Box(
            -np.inf, np.inf, (contract.OBSERVATION_SIZE,), np.float32
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, (contract.ACTION_SIZE,), np.float32)
        self.world = make_world(self.sim_cfg, gui=render_mode == "human")
        self._pll_noise = self.sim_cfg.encoder.velocity_noise_rad_s
        self._rng = np.random.default_rng(0)
        self._seeded = False
        self._step = 0
        self._latency = 0
        self._mount = (0.0, 0.0, 0.0, 1.0)
        self._scales = (1.0, 1.0)  #: this episode's randomised velocity and torque factors
        #: This episode's trunk mass, friction, motor strength, IMU mount roll / pitch error.
        self._hidden: tuple[float, ...] = self._nominal_hidden()
        self._pose = self.world.trunk_pose()  #: trunk pose after the last step
        self._euler = to_rpy(self._pose[1])  #: its roll, pitch, yaw
        self._obs_queue: deque[np.ndarray] = deque(maxlen=MAX_LATENCY_STEPS + 1)
        self._prev_action = np.zeros(contract.ACTION_SIZE)
        self._tilts = RunningEta()  #: bench and robot theta_z of this episode's steps
        self._episode_disturbance: dict[str, float] = {}
        self._fell = False

    @property
    def obs_noise(self) -> float:
        """Multiplicative observation noise (``noise.obs_noise``)."""
        return self.noise.obs_noise

    @property
    def action_noise(self) -> float:
        """Additive action noise (``noise.action_noise``)."""
        return self.noise.action_noise

    # ----------------------------------------------------------------------------------------
    def _measure(
        self,
        quat: tuple[float, ...],
        joints: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        q, dq, tau = joints if joints is not None else self.world.joint_states()
        if self._mount != (0.0, 0.0, 0.0, 1.0):
            quat = multiply(quat, self._mount)
        if self.sim_cfg.encoder_model:
            dq = dq + self._pll_noise * self._rng.standard_normal(dq.shape)
        obs = observation_vector(
            q,
            dq * (self.noise.velocity_scale * self._scales[0]),
            tau * (self.noise.torque_scale * self._scales[1]),
            quat,
        )
        if self.obs_noise > 0:
            obs = obs * (1.0 + self.obs_noise * self._rng.standard_normal(obs.shape))
            obs[contract.OBS_QUATERNION] = normalize(obs[contract.OBS_QUATERNION])
        return obs.astype(np.float32)

    def _observe(
        self,
        quat: tuple[float, ...],
        joints: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """Measure (``joints``: this period's joint states, if already read) and delay."""
        self._obs_queue.append(self._measure(quat, joints))
        idx = max(0, len(self._obs_queue) - 1 - self._latency)
        return self._obs_queue[idx].astype(np.float32)

    def _log_uniform(self, bounds: tuple[float, float]) -> float:
        """A factor drawn log-uniformly from ``bounds`` (checked in ``__init__``); no draw
        (and ``lo``) where lo == hi."""
        lo, hi = bounds
        if lo == hi:
            return float(lo)
        return float(math.exp(self._rng.uniform(math.log(lo), math.log(hi))))

    def _nominal_hidden(self) -> tuple[float, ...]:
        """Episode parameters without randomisation: (mass, friction, strength, roll, pitch,
        foot stiffness factor)."""
        mass = self.episode.trunk_mass_kg or self.sim_cfg.robot.trunk_mass_kg
        return (mass, self.sim_cfg.robot.foot_friction, 1.0, 0.0, 0.0, 1.0)

    def privileged_state(self) -> np.ndarray:
        """What the policy cannot observe, for an asymmetric critic (training only).

        The latest measurement without the observation delay (28, contract layout), then the
        delay [control periods], trunk mass [kg], foot friction, motor strength, the IMU
        mount's roll and pitch errors [rad] and the foot stiffness factor of this episode.
        """
        latest = self._obs_queue[-1] if self._obs_queue else np.zeros(contract.OBSERVATION_SIZE)
        return np.concatenate(
            [latest, np.array([float(self._latency), *self._hidden], dtype=np.float32)]
        ).astype(np.float32)

    def _info(self, tilt_robot: float, tilt_bench: float) -> dict[str, Any]:
        n = max(1, self._step)
        return {
            "tilt_robot_rad": tilt_robot,
            "tilt_bench_rad": tilt_bench,
            "time_s": self._step * self.sim_cfg.control_dt,
            "episode_eta_pf": self._tilts.eta_percent,
            "mean_tilt_robot_rad": self._tilts.sum_robot / n,
            "curriculum_level": self.curriculum.level if self.curriculum else None,
            **self._episode_disturbance,
        }

    def _draw_episode_parameters(self) -> None:
        """This episode's robot, sensing errors and delay: drawn where randomisation is on,
        the fixed settings otherwise."""
        r = self.randomization
        if r.enabled:
            mass = float(self._rng.uniform(*r.trunk_mass_kg))
            friction = float(self._rng.uniform(*r.foot_friction))
            strength = float(self._rng.uniform(*r.motor_strength))
            self.world.set_trunk_mass(mass)
            self.world.set_friction(friction)
            self.world.set_motor_strength(strength)
            foot = self._log_uniform(r.foot_stiffness_scale)
            self.world.set_foot_stiffness_scale(foot)
            self._latency = int(self._rng.integers(r.latency_steps[0], r.latency_steps[1] + 1))
            err = math.radians(r.imu_mount_error_deg)
            roll, pitch = float(self._rng.uniform(-err, err)), float(self._rng.uniform(-err, err))
            self._mount = from_rpy(roll, pitch, 0.0)
            self._hidden = (mass, friction, strength, roll, pitch, foot)
            self._scales = (self._log_uniform(r.velocity_scale), self._log_uniform(r.torque_scale))
        else:
            self._latency = self.noise.latency_steps
            if self.episode.trunk_mass_kg is not None:
                self.world.set_trunk_mass(self.episode.trunk_mass_kg)
            self._hidden = self._nominal_hidden()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: new disturbance (curriculum / randomisation), settle, observe."""
        if self.curriculum is not None and self._step > 0 and not self._ramp_episode:
            self.curriculum.update(self._fell, self._tilts.eta_percent)
        super().reset(seed=seed)
        if seed is not None or not self._seeded:
            base = 0 if seed is None else int(seed)
            self._rng = np.random.default_rng(base)
            if self.curriculum is not None:
                self.curriculum = DisturbanceCurriculum(self.curriculum.cfg, seed=base)
            self._seeded = True
        cfg = self.profile_cfg
        if self.curriculum is not None:
            d = self.curriculum.draw(cfg.delta_deg_s, cfg.epsilon_deg)
            cfg = replace(
                cfg,
                amplitude_m=min(0.08, cfg.amplitude_m * d.amplitude_scale),
                delta_deg_s=d.delta_deg_s,
                epsilon_deg=d.epsilon_deg,
            )
        cfg = self._maybe_ramp(cfg)
        cfg = replace(cfg, seed=int(self._rng.integers(2**31)))
        self._episode_disturbance = {
            "delta_deg_s": cfg.delta_deg_s,
            "epsilon_deg": cfg.epsilon_deg,
            "amplitude_m": cfg.amplitude_m,
        }
        if self._ramp_episode:
            self._episode_disturbance["ramp_rate_deg_s"] = cfg.ramp_rate_deg_s
            self._episode_disturbance["ramp_limit_deg"] = cfg.ramp_limit_deg
        self._draw_episode_parameters()
        # Settle on the platform held at the profile's t = 0 pose, then start its clock.
        self.world.reset(DisturbanceProfile(cfg), frozen=True)
        hold = _NOMINAL.copy()
        for _ in range(self.settle_steps):
            self.world.step(hold)
        self.world.start_disturbance()
        self._step = 0
        self._fell = False
        self._tilts = RunningEta()
        self._prev_action = np.zeros(contract.ACTION_SIZE)
        self._obs_queue.clear()
        self._pose = self.world.trunk_pose()
        self._euler = to_rpy(self._pose[1])
        obs = self._observe(self._pose[1])
        return obs, self._info(tilt_from_quaternion(self._pose[1]), self.world.tilt_bench())

    def _slip_cost(self, w: RewardConfig) -> float:
        """The feet's slip speed times ``slip_weight``, or ``ramp_slip_weight`` on a ramp
        episode (0 by default: a ramp tests how far the robot stays up, not where it stands)."""
        weight = w.ramp_slip_weight if self._ramp_episode else w.slip_weight
        return weight * self.world.foot_slip_speed() if weight else 0.0

    def _maybe_ramp(self, cfg: ProfileConfig) -> ProfileConfig:
        """This episode's bench as a ramp, drawn with ``ramp_episode_fraction`` (no draw, and
        the same episodes as before, where the fraction is 0)."""
        self._ramp_episode = False
        if self._ramp_fraction <= 0.0 or self._rng.random() >= self._ramp_fraction:
            return cfg
        self._ramp_episode = True
        lo, hi = self._ramp_rates
        cfg = replace(cfg, mode="ramp", ramp_rate_deg_s=float(self._rng.uniform(lo, hi)),
                      ramp_axis_deg=float(self._rng.uniform(0.0, 180.0)))  # fmt: skip
        if self._ramp_limits is not None:  # drawn last: configs without it keep their episodes
            cfg = replace(cfg, ramp_limit_deg=float(self._rng.uniform(*self._ramp_limits)))
        return cfg

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply one action for one control period."""
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (contract.ACTION_SIZE,):
            raise ValueError(f"action must have {contract.ACTION_SIZE} entries, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action contains non-finite values: {a.tolist()}")
        # np.minimum / np.maximum: np.clip's Python wrapper costs several times more.
        a = np.minimum(np.maximum(a, -1.0), 1.0)
        if self.noise.action_noise > 0:
            a = a + self.noise.action_noise * self._rng.standard_normal(a.shape)
            a = np.minimum(np.maximum(a, -1.0), 1.0)
        pos0, eul0 = self._pose[0], self._euler
        self.world.step(contract.actions_to_targets(a))  # the world clamps to the joint limits
        self._step += 1
        self._pose = pos1, quat1 = self.world.trunk_pose()
        self._euler = to_rpy(quat1)
        tilt = tilt_from_quaternion(quat1)
        tilt_bench = self.world.tilt_bench()
        self._tilts.add(tilt_bench, tilt)
        fell = tilt >= math.pi / 2
        max_drift = self.episode.max_drift_m
        off_platform = max_drift is not None and math.hypot(pos1[0], pos1[1]) > max_drift
        terminated = fell or off_platform
        joints = self.world.joint_states()  # read once: the swing term and the observation
        reward, terms = self._reward(
            a, (pos0, pos1), (eul0, self._euler), tilt, joints[0], terminated
        )
        self._prev_action = a
        self._fell = fell
        truncated = self._step >= self.episode_steps
        obs = self._observe(quat1, joints)
        info = self._info(tilt, tilt_bench)
        info["fell"] = fell
        info["off_platform"] = off_platform
        info.update(terms)
        return obs, float(reward), terminated, truncated, info

    def _reward(
        self,
        a: np.ndarray,
        positions: tuple[Any, Any],
        eulers: tuple[Any, Any],
        tilt: float,
        q: np.ndarray,
        ended: bool,
    ) -> tuple[float, dict[str, float]]:
        """Eq. 2 minus the shaping terms, and each term's signed contribution (``REWARD_TERMS``).

        A term whose weight is 0 costs nothing to compute and contributes exactly 0.
        """
        w = self.reward
        (pos0, pos1), (eul0, eul1) = positions, eulers
        d_eul = [
            (b - c + math.pi) % (2 * math.pi) - math.pi for b, c in zip(eul1, eul0, strict=True)
        ]
        orientation = math.sqrt(sum(v * v for v in d_eul))
        position = w.k * math.dist(pos1, pos0)
        costs = (
            w.tilt_weight * tilt if w.tilt_weight else 0.0,
            w.action_rate_weight * float(np.sum((a - self._prev_action) ** 2))
            if w.action_rate_weight
            else 0.0,
            w.drift_weight * math.hypot(pos1[0], pos1[1]) if w.drift_weight else 0.0,
            self._slip_cost(w),
            w.swing_weight
            * sum((t - t0) ** 2 for t, t0 in zip(leg_swing(q), _NOMINAL_SWING, strict=True))
            if w.swing_weight
            else 0.0,
            w.fall_penalty if ended else 0.0,
        )
        reward = 1.0 - orientation - position
        for cost in costs:
            reward -= cost
        signed = (1.0, -orientation, -position, *(-c if c else 0.0 for c in costs))
        return reward, dict(zip(REWARD_TERMS, signed, strict=True))

    def render(self) -> np.ndarray | None:
        """rgb_array: a 320x240 image of the robot on the bench (TinyRenderer)."""
        if self.render_mode != "rgb_array":
            return None
        if self.sim_cfg.engine != "pybullet":
            raise NotImplementedError(
                f"render needs the pybullet engine, not {self.sim_cfg.engine}"
            )
        p = self.world.bullet  # type: ignore[attr-defined]  # pybullet engine: checked above
        pos = self.world.trunk_pose()[0]
        view = p.computeViewMatrixFromYawPitchRoll(pos, 1.0, 30, -20, 0, 2)
        proj = p.computeProjectionMatrixFOV(60, 320 / 240, 0.05, 10)
        _, _, rgba, _, _ = p.getCameraImage(320, 240, view, proj, renderer=p.ER_TINY_RENDERER)
        return np.asarray(rgba, dtype=np.uint8).reshape(240, 320, 4)[:, :, :3]

    def close(self) -> None:
        self.world.close()
