"""What :class:`~doggo_sim.learning.env.DoggoBalanceEnv` draws for an episode.

The bench profile (the configured disturbance, the curriculum's draw, a ramp episode's rate,
axis and limit) and the robot (trunk mass, foot friction, motor strength, foot stiffness,
observation delay, IMU mount error, sensor scales) where randomisation is on.  Every draw
comes from the env's one generator, in the order listed here, so that a seed gives the same
episodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from bench_driver.profiles import DisturbanceProfile, ProfileConfig
from doggo_policy.orientation import from_rpy
from doggo_sim.learning.curriculum import DisturbanceCurriculum
from doggo_sim.learning.env_config import (
    DisturbanceConfig,
    EpisodeConfig,
    RandomizationConfig,
)
from doggo_sim.physics.engine import World
from doggo_sim.physics.world import SimConfig


def profile_config(dist: DisturbanceConfig, sim_cfg: SimConfig) -> ProfileConfig:
    """The bench profile of ``dist`` on the sim's bench, validated now (not at reset).

    Each ramp limit a ramp episode may draw (``ramp_episode_limit_deg``) is checked too.
    """
    cfg = ProfileConfig(
        mode=dist.mode,
        delta_deg_s=dist.delta_deg_s,
        epsilon_deg=dist.epsilon_deg,
        amplitude_m=dist.amplitude_m,
        noise_m=dist.noise_m,
        ramp_rate_deg_s=dist.ramp_rate_deg_s,
        ramp_limit_deg=dist.ramp_limit_deg,
        random_tilt_deg=dist.random_tilt_deg,
        stroke_limit_m=sim_cfg.bench.stroke_limit_m,
    )
    DisturbanceProfile(cfg)  # raises ValueError on a bad setting
    for limit in dist.ramp_episode_limit_deg or ():
        DisturbanceProfile(replace(cfg, ramp_limit_deg=limit))
    return cfg


def curriculum_profile(
    cfg: ProfileConfig, curriculum: DisturbanceCurriculum | None
) -> ProfileConfig:
    """``cfg`` with the curriculum's draw of amplitude scale, delta and epsilon (None: as is)."""
    if curriculum is None:
        return cfg
    d = curriculum.draw(cfg.delta_deg_s, cfg.epsilon_deg)
    return replace(
        cfg,
        amplitude_m=min(0.08, cfg.amplitude_m * d.amplitude_scale),
        delta_deg_s=d.delta_deg_s,
        epsilon_deg=d.epsilon_deg,
    )


def draw_ramp(
    cfg: ProfileConfig, dist: DisturbanceConfig, rng: np.random.Generator
) -> ProfileConfig | None:
    """This episode's bench as a ramp, drawn with ``ramp_episode_fraction``; None: no ramp
    (and no draw, so the same episodes as before, where the fraction is 0)."""
    fraction = dist.ramp_episode_fraction
    if fraction <= 0.0 or rng.random() >= fraction:
        return None
    lo, hi = dist.ramp_episode_rate_deg_s
    cfg = replace(cfg, mode="ramp", ramp_rate_deg_s=float(rng.uniform(lo, hi)),
                  ramp_axis_deg=float(rng.uniform(0.0, 180.0)))  # fmt: skip
    if dist.ramp_episode_limit_deg is not None:  # drawn last: configs without it keep theirs
        cfg = replace(cfg, ramp_limit_deg=float(rng.uniform(*dist.ramp_episode_limit_deg)))
    return cfg


def log_uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    """A factor drawn log-uniformly from ``bounds`` (checked by the config); no draw (and
    ``lo``) where lo == hi."""
    lo, hi = bounds
    if lo == hi:
        return float(lo)
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def nominal_hidden(episode: EpisodeConfig, sim_cfg: SimConfig) -> tuple[float, ...]:
    """Episode parameters without randomisation: (trunk mass [kg], foot friction, motor
    strength, IMU mount roll [rad], pitch [rad], foot stiffness factor)."""
    mass = episode.trunk_mass_kg or sim_cfg.robot.trunk_mass_kg
    return (mass, sim_cfg.robot.foot_friction, 1.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class RobotDraw:
    """A randomised episode's robot and sensing (put into the world by :func:`draw_robot`)."""

    latency: int  #: observation delay [control periods]
    mount: tuple[float, float, float, float]  #: IMU mount error rotation (quaternion x, y, z, w)
    hidden: tuple[float, ...]  #: as :func:`nominal_hidden` orders them
    scales: tuple[float, float]  #: observed velocity and torque factors


def draw_robot(r: RandomizationConfig, rng: np.random.Generator, world: World) -> RobotDraw:
    """Draw a randomised robot from ``r`` and set its mass, friction, strength and foot
    stiffness in ``world``; the sensing errors are returned for the env to apply."""
    mass = float(rng.uniform(*r.trunk_mass_kg))
    friction = float(rng.uniform(*r.foot_friction))
    strength = float(rng.uniform(*r.motor_strength))
    world.set_trunk_mass(mass)
    world.set_friction(friction)
    world.set_motor_strength(strength)
    foot = log_uniform(rng, r.foot_stiffness_scale)
    world.set_foot_stiffness_scale(foot)
    latency = int(rng.integers(r.latency_steps[0], r.latency_steps[1] + 1))
    err = math.radians(r.imu_mount_error_deg)
    roll, pitch = float(rng.uniform(-err, err)), float(rng.uniform(-err, err))
    return RobotDraw(
        latency=latency,
        mount=from_rpy(roll, pitch, 0.0),
        hidden=(mass, friction, strength, roll, pitch, foot),
        scales=(log_uniform(rng, r.velocity_scale), log_uniform(rng, r.torque_scale)),
    )
