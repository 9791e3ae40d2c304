"""Gymnasium environment ``DoggoBalance-v0``: keep the trunk level on the vibrating bench.

Observation: the contract's 28 numbers (joint positions, velocities, link-side torques, trunk
quaternion with yaw removed).  Action: 8 numbers in [-1, 1]; joint targets are
``nominal + phi * a`` (paper Eq. 3 with the stand pose as offset).  Reward: paper Eq. 2,
``r = 1 - ||o_b - o_b'|| - k ||p_b - p_b'||`` with k = 0.01 (Euler angles and position of the
trunk before / after the action), plus optional shaping terms of ours that are zero by
default: ``- tilt_weight * theta_z``, ``- action_rate_weight * ||a - a_prev||^2`` and
``- drift_weight * d`` (d: horizontal distance of the trunk from the platform centre, m; a
policy that shuffles its feet walks off the bench) and ``- slip_weight * s`` (s: the feet's summed
speed along the platform surface, m/s, the immediate cause of that drift) and
``- swing_weight * sum_legs (theta - theta_stand)^2`` (theta: a leg's virtual leg angle, rad;
levelling needs only the legs' lengths, and swinging them shuffles the feet).
The episode terminates when theta_z of the robot >= pi/2 (and, only where ``max_drift_m`` is
set, when the trunk wanders that far from the platform centre) and is truncated after
``episode_seconds``.  Noise: multiplicative Gaussian ``obs_noise`` on observations and additive
``action_noise`` on actions (5 % each by default, as in the paper).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np

from bench_driver.profiles import DEFAULT_AMPLITUDE_M, MODES, DisturbanceProfile, ProfileConfig
from doggo_policy import contract
from doggo_policy.kinematics import motors_to_leg
from doggo_policy.metrics import tilt_from_quaternion
from doggo_policy.observation import build_observation
from doggo_policy.orientation import from_rpy, multiply, normalize, to_rpy
from doggo_sim.learning.curriculum import (
    CurriculumConfig,
    DisturbanceCurriculum,
    RandomizationConfig,
)
from doggo_sim.physics.world import DoggoWorld, SimConfig

_NOMINAL = contract.nominal_array()
_SCALE = np.array(contract.ACTION_SCALE_RAD)


def leg_swing(q: np.ndarray) -> list[float]:
    """Each leg's virtual leg angle theta [rad] for joint positions ``q`` (contract order)."""
    return [motors_to_leg(float(q[2 * i]), float(q[2 * i + 1]))[0] for i in range(len(q) // 2)]


_NOMINAL_SWING = leg_swing(_NOMINAL)


#: The env observes through the balance node's own observation builder.
observation_vector = build_observation


class DoggoBalanceEnv(gym.Env):
    """Doggo on the 3-DoF bench (see module docstring)."""

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 25}
    #: Longest observation delay the env can model [control periods].
    MAX_LATENCY_STEPS = 7

    def __init__(
        self,
        delta_deg_s: float = 100.0,
        epsilon_deg: float = 90.0,
        disturbance: str = "sine",
        amplitude_m: float = DEFAULT_AMPLITUDE_M,
        noise_m: float = 0.0,
        ramp_rate_deg_s: float = 1.0,
        ramp_limit_deg: float = 45.0,
        random_tilt_deg: float = 5.0,
        episode_seconds: float = 10.0,
        settle_seconds: float = 1.0,
        obs_noise: float = 0.05,
        action_noise: float = 0.05,
        reward_k: float = 0.01,
        tilt_weight: float = 0.0,
        action_rate_weight: float = 0.0,
        drift_weight: float = 0.0,
        slip_weight: float = 0.0,
        swing_weight: float = 0.0,
        max_drift_m: float | None = None,
        curriculum: bool = False,
        curriculum_config: CurriculumConfig | None = None,
        randomization: RandomizationConfig | None = None,
        sim_config: SimConfig | None = None,
        trunk_mass_kg: float | None = None,
        velocity_scale: float = 1.0,
        torque_scale: float = 1.0,
        obs_latency_steps: int = 0,
        render_mode: str | None = None,
    ) -> None:
        super().__init__()
        if disturbance not in MODES:
            raise ValueError(f"unknown disturbance {disturbance!r}; expected one of {MODES}")
        for name, v in (
            ("episode_seconds", episode_seconds),
            ("obs_noise", obs_noise),
            ("action_noise", action_noise),
            ("settle_seconds", settle_seconds),
            ("slip_weight", slip_weight),
            ("swing_weight", swing_weight),
        ):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v}")
        if isinstance(obs_latency_steps, bool) or int(obs_latency_steps) != obs_latency_steps:
            raise ValueError(f"obs_latency_steps must be an integer, got {obs_latency_steps!r}")
        if not 0 <= int(obs_latency_steps) <= self.MAX_LATENCY_STEPS:
            raise ValueError(
                f"obs_latency_steps must be in [0, {self.MAX_LATENCY_STEPS}], got {obs_latency_steps}"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}")
        self.profile_cfg = ProfileConfig(
            mode=disturbance,
            delta_deg_s=delta_deg_s,
            epsilon_deg=epsilon_deg,
            amplitude_m=amplitude_m,
            noise_m=noise_m,
            ramp_rate_deg_s=ramp_rate_deg_s,
            ramp_limit_deg=ramp_limit_deg,
            random_tilt_deg=random_tilt_deg,
            stroke_limit_m=(sim_config or SimConfig()).bench.stroke_limit_m,
        )
        DisturbanceProfile(self.profile_cfg)  # validates every setting now, not at reset
        self.sim_cfg = sim_config or SimConfig()
        self.episode_steps = max(1, int(round(episode_seconds * self.sim_cfg.control_rate_hz)))
        self.settle_steps = int(round(settle_seconds * self.sim_cfg.control_rate_hz))
        self.obs_noise = obs_noise
        self.action_noise = action_noise
        self.reward_k = reward_k
        self.tilt_weight = tilt_weight
        self.action_rate_weight = action_rate_weight
        self.drift_weight = drift_weight
        self.slip_weight = slip_weight
        self.swing_weight = swing_weight
        self.max_drift_m = max_drift_m
        self.randomization = randomization or RandomizationConfig()
        lo, hi = self.randomization.latency_steps
        if not 0 <= lo <= hi <= self.MAX_LATENCY_STEPS:
            raise ValueError(
                f"randomization latency_steps must satisfy 0 <= lo <= hi <= "
                f"{self.MAX_LATENCY_STEPS}, got {self.randomization.latency_steps}"
            )
        for name in ("velocity_scale", "torque_scale", "foot_stiffness_scale"):
            lo, hi = getattr(self.randomization, name)
            if not 0.0 < lo <= hi:
                raise ValueError(f"randomization {name} must satisfy 0 < lo <= hi, got {(lo, hi)}")
        self.trunk_mass_kg = trunk_mass_kg
        self.velocity_scale = velocity_scale
        self.torque_scale = torque_scale
        #: Fixed observation delay [control periods] where randomisation is off.
        self.obs_latency_steps = int(obs_latency_steps)
        self.render_mode = render_mode
        self.curriculum = DisturbanceCurriculum(curriculum_config, seed=0) if curriculum else None
        self.observation_space = gym.spaces.Box(
            -np.inf, np.inf, (contract.OBSERVATION_SIZE,), np.float32
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, (contract.ACTION_SIZE,), np.float32)
        self.world = DoggoWorld(self.sim_cfg, gui=render_mode == "human")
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
        self._obs_queue: deque[np.ndarray] = deque(maxlen=self.MAX_LATENCY_STEPS + 1)
        self._prev_action = np.zeros(contract.ACTION_SIZE)
        self._sum_pf = 0.0
        self._sum_robot = 0.0
        self._episode_disturbance: dict[str, float] = {}
        self._terminated = False
        self._fell = False

    # ----------------------------------------------------------------------------------------
    def _measure(
        self,
        quat: tuple[float, float, float, float],
        joints: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        q, dq, tau = joints if joints is not None else self.world.joint_states()
        if self._mount != (0.0, 0.0, 0.0, 1.0):
            quat = multiply(quat, self._mount)
        if self.sim_cfg.encoder_model:
            dq = dq + self._pll_noise * self._rng.standard_normal(dq.shape)
        obs = observation_vector(
            q,
            dq * (self.velocity_scale * self._scales[0]),
            tau * (self.torque_scale * self._scales[1]),
            quat,
        )
        if self.obs_noise > 0:
            obs = obs * (1.0 + self.obs_noise * self._rng.standard_normal(obs.shape))
            obs[contract.OBS_QUATERNION] = normalize(obs[contract.OBS_QUATERNION])
        return obs.astype(np.float32)

    def _observe(
        self,
        quat: tuple[float, float, float, float],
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
        mass = self.trunk_mass_kg or self.sim_cfg.robot.trunk_mass_kg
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
            "episode_eta_pf": (self._sum_pf - self._sum_robot) / self._sum_pf
            if self._sum_pf > 0
            else None,
            "mean_tilt_robot_rad": self._sum_robot / n,
            "curriculum_level": self.curriculum.level if self.curriculum else None,
            **self._episode_disturbance,
        }

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: new disturbance (curriculum / randomisation), settle, observe."""
        if self.curriculum is not None and self._step > 0:
            fell = self._fell
            eta = (self._sum_pf - self._sum_robot) / self._sum_pf if self._sum_pf > 0 else None
            self.curriculum.update(fell, eta)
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
        cfg = replace(cfg, seed=int(self._rng.integers(2**31)))
        self._episode_disturbance = {
            "delta_deg_s": cfg.delta_deg_s,
            "epsilon_deg": cfg.epsilon_deg,
            "amplitude_m": cfg.amplitude_m,
        }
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
            self._latency = self.obs_latency_steps
            if self.trunk_mass_kg is not None:
                self.world.set_trunk_mass(self.trunk_mass_kg)
            self._hidden = self._nominal_hidden()
        # Settle on the platform held at the profile's t = 0 pose, then start its clock.
        self.world.reset(DisturbanceProfile(cfg), frozen=True)
        hold = _NOMINAL.copy()
        for _ in range(self.settle_steps):
            self.world.step(hold)
        self.world.start_disturbance()
        self._step = 0
        self._terminated = False
        self._fell = False
        self._sum_pf = 0.0
        self._sum_robot = 0.0
        self._prev_action = np.zeros(contract.ACTION_SIZE)
        self._obs_queue.clear()
        self._pose = self.world.trunk_pose()
        self._euler = to_rpy(self._pose[1])
        obs = self._observe(self._pose[1])
        return obs, self._info(tilt_from_quaternion(self._pose[1]), self.world.tilt_bench())

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply one action for one control period."""
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (contract.ACTION_SIZE,):
            raise ValueError(f"action must have {contract.ACTION_SIZE} entries, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action contains non-finite values: {a.tolist()}")
        # np.minimum / np.maximum: np.clip's Python wrapper costs several times more.
        a = np.minimum(np.maximum(a, -1.0), 1.0)
        if self.action_noise > 0:
            a = a + self.action_noise * self._rng.standard_normal(a.shape)
            a = np.minimum(np.maximum(a, -1.0), 1.0)
        pos0 = self._pose[0]
        eul0 = self._euler
        self.world.step(_NOMINAL + _SCALE * a)  # the world clamps to the joint limits
        self._step += 1
        self._pose = pos1, quat1 = self.world.trunk_pose()
        self._euler = eul1 = to_rpy(quat1)
        d_eul = [
            (b - c + math.pi) % (2 * math.pi) - math.pi for b, c in zip(eul1, eul0, strict=True)
        ]
        tilt = tilt_from_quaternion(quat1)
        tilt_bench = self.world.tilt_bench()
        self._sum_pf += tilt_bench
        self._sum_robot += tilt
        reward = 1.0 - math.sqrt(sum(v * v for v in d_eul)) - self.reward_k * math.dist(pos1, pos0)
        if self.tilt_weight:
            reward -= self.tilt_weight * tilt
        if self.action_rate_weight:
            reward -= self.action_rate_weight * float(np.sum((a - self._prev_action) ** 2))
        if self.drift_weight:
            reward -= self.drift_weight * math.hypot(pos1[0], pos1[1])
        if self.slip_weight:
            reward -= self.slip_weight * self.world.foot_slip_speed()
        joints = self.world.joint_states()  # read once: the swing term and the observation
        if self.swing_weight:
            swing = leg_swing(joints[0])
            reward -= self.swing_weight * sum(
                (t - t0) ** 2 for t, t0 in zip(swing, _NOMINAL_SWING, strict=True)
            )
        self._prev_action = a
        fell = tilt >= math.pi / 2
        off_platform = (
            self.max_drift_m is not None and math.hypot(pos1[0], pos1[1]) > self.max_drift_m
        )
        terminated = fell or off_platform
        self._terminated = terminated
        self._fell = fell
        truncated = self._step >= self.episode_steps
        obs = self._observe(quat1, joints)
        info = self._info(tilt, tilt_bench)
        info["fell"] = fell
        info["off_platform"] = off_platform
        return obs, float(reward), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """rgb_array: a 320x240 image of the robot on the bench (TinyRenderer)."""
        if self.render_mode != "rgb_array":
            return None
        p = self.world.bullet
        pos = self.world.trunk_pose()[0]
        view = p.computeViewMatrixFromYawPitchRoll(pos, 1.0, 30, -20, 0, 2)
        proj = p.computeProjectionMatrixFOV(60, 320 / 240, 0.05, 10)
        _, _, rgba, _, _ = p.getCameraImage(320, 240, view, proj, renderer=p.ER_TINY_RENDERER)
        return np.asarray(rgba, dtype=np.uint8).reshape(240, 320, 4)[:, :, :3]

    def close(self) -> None:
        self.world.close()
