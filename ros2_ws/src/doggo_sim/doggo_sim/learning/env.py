"""Gymnasium environment ``DoggoBalance-v0``: keep the trunk level on the vibrating bench.

Observation: the contract's 28 numbers (joint positions, velocities, link-side torques, trunk
quaternion with yaw removed).  Action: 8 numbers in [-1, 1]; joint targets are
``nominal + phi * a`` (paper Eq. 3 with the stand pose as offset, ``contract.actions_to_targets``).
Reward: paper Eq. 2 plus optional shaping terms of ours, zero by default
(:class:`~doggo_sim.learning.env_config.RewardConfig`), each term a named function of
:mod:`doggo_sim.learning.rewards` summed by name; each term's signed contribution is in the
step's ``info`` as ``reward_<term>`` (as Gymnasium's MuJoCo envs report theirs), so that the
terms add up to the reward.  The episode's draws: :mod:`doggo_sim.learning.env_episode`.  Termination, truncation, noise and randomisation: the configs of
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

from bench_driver.profiles import DisturbanceProfile
from doggo_policy import contract
from doggo_policy.metrics import RunningEta, tilt_from_quaternion
from doggo_policy.observation import build_observation
from doggo_policy.orientation import multiply, normalize, to_rpy
from doggo_sim.learning import env_episode
from doggo_sim.learning.curriculum import CurriculumConfig, DisturbanceCurriculum
from doggo_sim.learning.env_config import (
    MAX_LATENCY_STEPS,
    DisturbanceConfig,
    EpisodeConfig,
    NoiseConfig,
    RandomizationConfig,
    RewardConfig,
)
from doggo_sim.learning.rewards import REWARD_TERMS, RewardStep, RewardTerms
from doggo_sim.physics.engine import make_world
from doggo_sim.physics.world import SimConfig

_NOMINAL = contract.nominal_array()


__all__ = ["REWARD_TERMS", "DoggoBalanceEnv", "observation_vector"]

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
        self.disturbance = disturbance or DisturbanceConfig()
        self.sim_cfg = sim_config or SimConfig()
        self.profile_cfg = env_episode.profile_config(self.disturbance, self.sim_cfg)
        self._ramp_episode = False
        self.reward = reward or RewardConfig()
        self._reward_terms = RewardTerms(self.reward)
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
        self._init_episode_state()

    def _init_episode_state(self) -> None:
        """The per-episode state before the first reset."""
        self._step = 0
        self._latency = 0
        self._mount = (0.0, 0.0, 0.0, 1.0)
        self._scales = (1.0, 1.0)  #: this episode's randomised velocity and torque factors
        #: This episode's trunk mass, friction, motor strength, IMU mount roll / pitch error.
        self._hidden: tuple[float, ...] = env_episode.nominal_hidden(self.episode, self.sim_cfg)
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
        the fixed settings otherwise (the IMU mount and sensor scales then stay as they are)."""
        if self.randomization.enabled:
            d = env_episode.draw_robot(self.randomization, self._rng, self.world)
            self._latency, self._mount, self._hidden, self._scales = (
                d.latency, d.mount, d.hidden, d.scales
            )  # fmt: skip
        else:
            self._latency = self.noise.latency_steps
            if self.episode.trunk_mass_kg is not None:
                self.world.set_trunk_mass(self.episode.trunk_mass_kg)
            self._hidden = env_episode.nominal_hidden(self.episode, self.sim_cfg)

    def _draw_profile(self) -> DisturbanceProfile:
        """This episode's bench profile (curriculum, ramp draw, seed); noted for ``info``."""
        cfg = env_episode.curriculum_profile(self.profile_cfg, self.curriculum)
        ramp = env_episode.draw_ramp(cfg, self.disturbance, self._rng)
        self._ramp_episode = ramp is not None
        cfg = replace(ramp or cfg, seed=int(self._rng.integers(2**31)))
        self._episode_disturbance = {
            "delta_deg_s": cfg.delta_deg_s,
            "epsilon_deg": cfg.epsilon_deg,
            "amplitude_m": cfg.amplitude_m,
        }
        if self._ramp_episode:
            self._episode_disturbance["ramp_rate_deg_s"] = cfg.ramp_rate_deg_s
            self._episode_disturbance["ramp_limit_deg"] = cfg.ramp_limit_deg
        return DisturbanceProfile(cfg)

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
        profile = self._draw_profile()
        self._draw_episode_parameters()
        # Settle on the platform held at the profile's t = 0 pose, then start its clock.
        self.world.reset(profile, frozen=True)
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

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply one action for one control period."""
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (contract.ACTION_SIZE,):
            raise ValueError(f"action must have {contract.ACTION_SIZE} entries, got {a.shape}")
        if not np.isfinite(a).all():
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
        reward, terms = self._reward_terms.compute(
            RewardStep(
                action=a,
                prev_action=self._prev_action,
                positions=(pos0, pos1),
                eulers=(eul0, self._euler),
                tilt=tilt,
                q=joints[0],
                ended=terminated,
                foot_slip_speed=self.world.foot_slip_speed,
            ),
            ramp_episode=self._ramp_episode,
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
