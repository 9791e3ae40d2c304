"""The trainer's configuration: typed sections whose defaults are ``warm_start_level.yaml``'s
values, except that a config without ``demonstrations:`` has none.

``load_config(path, overrides)`` = these defaults <- the YAML file <- overrides, every key at
every level checked (:class:`~doggo_sim.learning.typed_config.ConfigError` names a wrong one).
The sections follow the YAML: ``env`` (the training condition, noise and reward shaping, flat as
in the file, and the plant: ``env.sim_params``, an ``identify`` overlay), ``curriculum``, ``randomization``, ``sac``, ``eval``, ``demonstrations``.
A file may start from another (``extends: PARENT.yaml``) and hold only what it changes.
``tests`` check that ``TrainConfig()`` equals the committed warm-start file but for its
demonstrations, so the two cannot drift.  ``train`` without ``--config`` runs
:data:`DEFAULT_CONFIG_PATH`, the bundled file's from-scratch first stage.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar

import yaml

from doggo_sim.control.level import LevelGains
from doggo_sim.learning import env_config
from doggo_sim.learning.curriculum import CurriculumConfig
from doggo_sim.learning.typed_config import ConfigError, as_dict, merged
from doggo_sim.physics.world import SimConfig
from doggo_sim.rig_data.sim_params import SimParams, apply_to_env, load_overlay

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"
#: What ``train`` runs without ``--config``: SAC from scratch with the rig's randomisation.
DEFAULT_CONFIG_PATH = CONFIG_DIR / "scratch_rig.yaml"
#: The LEVEL warm-start route, every key written out (the dataclass defaults' mirror).
WARM_START_CONFIG_PATH = CONFIG_DIR / "warm_start_level.yaml"


@dataclass(frozen=True)
class EnvSettings:
    """``env:``: the training condition, noise, episode and reward shaping of the env."""

    delta_deg_s: float = 100.0
    epsilon_deg: float = 90.0
    disturbance: str = "sine"
    episode_seconds: float = 10.0
    obs_noise: float = 0.05
    action_noise: float = 0.05
    reward_k: float = 0.01
    tilt_weight: float = 10.0
    action_rate_weight: float = 0.1
    drift_weight: float = 2.0
    slip_weight: float = 0.0
    #: The slip charge on ramp episodes (``RewardConfig.ramp_slip_weight``).
    ramp_slip_weight: float = 0.0
    swing_weight: float = 20.0
    #: Charged once when an episode ends by a fall or off the platform (RewardConfig).
    fall_penalty: float = 0.0
    max_drift_m: float | None = 0.3
    curriculum: bool = True
    #: Share of training episodes that are a ramp (``DisturbanceConfig.ramp_episode_fraction``).
    ramp_episode_fraction: float = 0.0
    ramp_episode_rate_deg_s: tuple[float, float] = (2.0, 5.0)
    #: The tilt ramp episodes hold at (``DisturbanceConfig.ramp_episode_limit_deg``).
    ramp_episode_limit_deg: tuple[float, float] | None = None
    #: The physics engine of the training and evaluation envs (``physics.engine.ENGINES``).
    engine: str = "pybullet"
    #: An ``identify`` overlay file (``doggo_sim.rig_data.sim_params``): the nominal plant of the
    #: training and evaluation envs (trunk mass, motors, feet, IMU mount; its delay is the
    #: training env's, evaluations keep ``eval.latency_steps``).  Needs randomisation off.
    sim_params: str | None = None
    #: The overlay's values, read from :attr:`sim_params` whenever the config is made (so
    #: config.yaml and the policy file's training_config record them); without a file, given
    #: values are the overlay.
    sim_params_values: SimParams | None = None

    def sim_config(self) -> SimConfig:
        """The physics of the envs: the default world on :attr:`engine`."""
        return SimConfig(engine=self.engine)

    def disturbance_config(
        self, condition: tuple[float, float] | None = None
    ) -> env_config.DisturbanceConfig:
        """The bench at the training condition (or at ``condition``: delta, epsilon)."""
        delta, epsilon = condition or (self.delta_deg_s, self.epsilon_deg)
        return env_config.DisturbanceConfig(
            mode=self.disturbance, delta_deg_s=float(delta), epsilon_deg=float(epsilon)
        )

    def training_disturbance_config(self) -> env_config.DisturbanceConfig:
        """The bench of the training episodes: the training condition, plus ramp episodes."""
        return replace(
            self.disturbance_config(),
            ramp_episode_fraction=self.ramp_episode_fraction,
            ramp_episode_rate_deg_s=tuple(self.ramp_episode_rate_deg_s),  # type: ignore[arg-type]  # a pair
            ramp_episode_limit_deg=None  # type: ignore[arg-type]  # a pair, as above
            if self.ramp_episode_limit_deg is None
            else tuple(self.ramp_episode_limit_deg),
        )

    def reward_config(self) -> env_config.RewardConfig:
        return env_config.RewardConfig(
            k=self.reward_k,
            tilt_weight=self.tilt_weight,
            action_rate_weight=self.action_rate_weight,
            drift_weight=self.drift_weight,
            slip_weight=self.slip_weight,
            ramp_slip_weight=self.ramp_slip_weight,
            swing_weight=self.swing_weight,
            fall_penalty=self.fall_penalty,
        )

    def noise_config(self, latency_steps: int | None = None) -> env_config.NoiseConfig:
        """The noise and the delay (None: the overlay's, 0 without one)."""
        if latency_steps is None:
            v = self.sim_params_values
            latency_steps = 0 if v is None else v.latency_steps
        return env_config.NoiseConfig(
            obs_noise=self.obs_noise, action_noise=self.action_noise, latency_steps=latency_steps
        )

    def episode_config(
        self, seconds: float | None = None, trunk_mass_kg: float | None = None
    ) -> env_config.EpisodeConfig:
        """The training episode (``seconds``: an evaluation's length, without the drift limit),
        with ``trunk_mass_kg`` or else the overlay's trunk mass."""
        v = self.sim_params_values
        mass = trunk_mass_kg
        if mass is None and v is not None:
            mass = v.trunk_mass_kg
        if seconds is not None:
            return env_config.EpisodeConfig(seconds=seconds, trunk_mass_kg=mass)
        return env_config.EpisodeConfig(
            seconds=self.episode_seconds, max_drift_m=self.max_drift_m, trunk_mass_kg=mass
        )

    def apply_plant(self, env: Any) -> None:
        """The overlay's world physics and IMU mount into a built env (nothing without one)."""
        if self.sim_params_values is not None:
            apply_to_env(env, self.sim_params_values)

    def __post_init__(self) -> None:
        if self.sim_params is not None:
            path = str(Path(self.sim_params).resolve())
            object.__setattr__(self, "sim_params", path)  # frozen: set once, when made
            object.__setattr__(self, "sim_params_values", load_overlay(path, "sim_params"))
        self.sim_config()
        self.disturbance_config()
        self.reward_config()
        self.noise_config()
        self.episode_config()


@dataclass(frozen=True)
class SacSettings:
    """``sac:``: SB3 SAC's settings, the network and the warm start's actor learning rate."""

    learning_rate: float = 0.0003
    buffer_size: int = 300_000
    learning_starts: int = 500
    batch_size: int = 256
    tau: float = 0.005
    #: 0.8, not 0.99: with 0.99 the critic's action gradient drives the warm-started actor into
    #: a saturated posture within a few thousand updates (docs/experiments.md).
    gamma: float = 0.8
    train_freq: int = 1
    gradient_steps: int = 1
    ent_coef: str | float = "auto_0.005"
    #: The entropy SB3's automatic ent_coef steers the actor to ("auto": -8, minus the number
    #: of actions). Lower lets the tanh-squashed actor reach nearer its bounds.
    target_entropy: str | float = "auto"
    net_arch: tuple[int, ...] = (256, 256)
    #: The Gaussian head's initial log std (SB3's std ~ 1 only teaches the robot to fall).
    initial_log_std: float = -2.0
    #: The actor's calm start: the log std head at ``initial_log_std`` and the mean head's
    #: weights x 0.1 (bias 0); False keeps SB3's own initialisation (an ablation).
    calm_init: bool = True
    #: The actor's learning rate over the critic's (:class:`~.sac_model.WarmStartSAC`).
    actor_lr_scale: float = 0.1
    #: Asymmetric actor-critic: the critics also see the undelayed measurement and the
    #: episode's randomised parameters (PrivilegedObservation); the actor does not.
    privileged_critic: bool = False

    def sb3_kwargs(self) -> dict[str, Any]:
        """The keyword arguments SB3's SAC takes as they are."""
        return {
            "learning_rate": self.learning_rate,
            "buffer_size": self.buffer_size,
            "learning_starts": self.learning_starts,
            "batch_size": self.batch_size,
            "tau": self.tau,
            "gamma": self.gamma,
            "train_freq": self.train_freq,
            "gradient_steps": self.gradient_steps,
            "ent_coef": self.ent_coef,
            "target_entropy": self.target_entropy,
        }

    #: The settings a loaded model keeps from its checkpoint, not from the config: the replay
    #: buffer's size and the entropy coefficient (the buffer and the optimised coefficient).
    CHECKPOINT_KEEPS: ClassVar[tuple[str, ...]] = ("buffer_size", "ent_coef")

    def stage_kwargs(self) -> dict[str, Any]:
        """The settings a loaded model takes from the config (``--resume`` / ``--init-from``):
        all of :meth:`sb3_kwargs` but :attr:`CHECKPOINT_KEEPS`."""
        kwargs = self.sb3_kwargs()
        for kept in self.CHECKPOINT_KEEPS:
            del kwargs[kept]
        return kwargs


def _condition_ok(delta_deg_s: float, epsilon_deg: float) -> bool:
    """A bench condition an evaluation can run: delta > 0 [deg/s], 0 < epsilon < 180 [deg]."""
    return (
        math.isfinite(delta_deg_s)
        and math.isfinite(epsilon_deg)
        and delta_deg_s > 0
        and (0 < epsilon_deg < 180)
    )


@dataclass(frozen=True)
class EvalSettings:
    """``eval:``: the periodic deterministic evaluations and the choice of ``best_policy.pt``."""

    every_steps: int = 1500
    episodes: int = 2
    seconds: float = 10.0
    #: Extra (delta_deg_s, epsilon_deg) conditions evaluated with the training condition (one
    #: episode of ``selection_seconds`` each); best_policy.pt is the fall-free evaluation with
    #: the best worst-case eta_PF over all of them.
    selection_conditions: tuple[tuple[float, float], ...] = (
        (50.0, 45.0),
        (200.0, 45.0),
        (200.0, 120.0),
        (200.0, 90.0),
    )
    selection_seconds: float = 10.0
    #: Observation delays [control periods] at which the training condition is also evaluated
    #: (one episode of ``selection_seconds`` each) for the worst case.
    selection_latency_steps: tuple[int, ...] = ()
    #: (delta_deg_s, epsilon_deg, trunk_mass_kg) conditions evaluated on a robot of that trunk
    #: mass (one episode of ``selection_seconds`` each) for the worst case.
    selection_trunk_mass: tuple[tuple[float, float, float], ...] = ()
    #: Observation delay [control periods] of every evaluation (the rig has 2-3; 0 = none).
    latency_steps: int = 0
    #: An evaluation whose trunk walked faster than this [mm/s] on the platform in any of its
    #: episodes cannot become best_policy.pt (None: no limit).
    max_drift_mm_s: float | None = 3.0
    #: Also export every evaluated actor as policies/step_NNNNNNN.pt (about 330 kB each).
    keep_policies: bool = True

    def __post_init__(self) -> None:
        for d, e in self.selection_conditions:
            if not _condition_ok(d, e):
                raise ValueError(f"selection_conditions: {[d, e]!r} out of range")
        for d, e, m in self.selection_trunk_mass:
            if not (_condition_ok(d, e) and math.isfinite(m) and m > 0):
                raise ValueError(f"selection_trunk_mass: {[d, e, m]!r} out of range")
        for lat in self.selection_latency_steps:
            if not 0 <= lat <= env_config.MAX_LATENCY_STEPS:
                raise ValueError(
                    f"selection_latency_steps: {lat} outside [0, {env_config.MAX_LATENCY_STEPS}]"
                )
        if self.every_steps <= 0 or self.episodes <= 0:
            raise ValueError("every_steps and episodes must be > 0")


#: The warm start's demonstrators (``demonstrations.controller``).
DEMONSTRATORS = ("level", "policy")


@dataclass(frozen=True)
class DemonstrationSettings:
    """``demonstrations:``: the warm start (LEVEL's transitions in the replay buffer before
    SAC starts, behaviour cloning of the actor, critic-only updates)."""

    #: "level", "policy" (a policy file: the actor starts as its copy, and its transitions
    #: fill the buffer: fine-tuning a finished file) or None (no warm start): named, never implied
    controller: str | None = None
    #: The file of ``controller: policy`` ('' = the bundled policy file).
    policy_file: str = ""
    steps: int = 20_000
    action_noise: float = 0.3
    bc_steps: int = 3000
    critic_warmup_steps: int = 5000
    #: LEVEL gains robust to 0-3 periods of latency (bench/tune_level.py).
    level_gains: LevelGains = field(default_factory=lambda: LevelGains(kp=0.25, ki=8.0))
    #: Weight of a behaviour-cloning term kept in every SAC actor update (TD3+BC style,
    #: scaled by the critic's mean |Q| on the demonstrations); 0 = plain SAC.
    bc_weight: float = 0.0

    def __post_init__(self) -> None:
        if self.controller is not None and self.controller not in DEMONSTRATORS:
            raise ValueError(f"unknown demonstration controller {self.controller!r}")
        if self.policy_file and self.controller != "policy":
            raise ValueError("demonstrations.policy_file needs controller: policy")


#: The training's curriculum: amplitude 0.3-1.0 x the calibrated stroke and epsilon within
#: +-50 deg of 90 deg (delta stays); the class defaults are those of a plain env.
TRAINING_CURRICULUM = CurriculumConfig(
    start_level=0.5, promote_eta=0.0, amp_max=1.0, delta_spread=0.0, epsilon_spread_deg=50.0
)
#: The training's domain randomisation (ranges in docs/actuator.md); the class's is off.
TRAINING_RANDOMIZATION = env_config.RandomizationConfig(
    enabled=True,
    latency_steps=(0, 3),
    imu_mount_error_deg=0.5,
    velocity_scale=(0.5, 2.0),
    torque_scale=(0.5, 2.0),
)


@dataclass(frozen=True)
class TrainConfig:
    """The whole training run (the sections' docs say what each holds)."""

    seed: int = 0
    total_steps: int = 45_000
    torch_threads: int = 1
    checkpoint_every_steps: int = 25_000
    env: EnvSettings = field(default_factory=EnvSettings)
    curriculum: CurriculumConfig = field(default_factory=lambda: TRAINING_CURRICULUM)
    randomization: env_config.RandomizationConfig = field(
        default_factory=lambda: TRAINING_RANDOMIZATION
    )
    sac: SacSettings = field(default_factory=SacSettings)
    eval: EvalSettings = field(default_factory=EvalSettings)
    demonstrations: DemonstrationSettings = field(default_factory=DemonstrationSettings)

    def __post_init__(self) -> None:
        if self.env.sim_params_values is not None and self.randomization.enabled:
            raise ValueError(
                "env.sim_params is the plant of an env without domain randomisation: set "
                "randomization.enabled false (docs/training.md)"
            )

    def with_overrides(self, overrides: dict[str, Any]) -> TrainConfig:
        """A copy with the (nested, checked) settings of ``overrides``."""
        return merged(self, overrides)

    def as_dict(self) -> dict[str, Any]:
        """Plain dicts and lists: ``config.yaml`` and the policy file's ``training_config``."""
        return as_dict(self)


def load_config(path: Path | None, overrides: dict[str, Any] | None = None) -> TrainConfig:
    """Defaults <- YAML file (after the files it ``extends``) <- overrides, every key checked
    (ConfigError names a bad one and the file it is in)."""
    cfg = TrainConfig() if path is None else _load_file(Path(path), ())
    return merged(cfg, overrides or {})


def read_config_file(path: Path) -> dict[str, Any]:
    """One config file as a mapping (``extends`` still in it); ConfigError on bad YAML."""
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = f" (line {where.line + 1}, column {where.column + 1})" if where else ""
        raise ConfigError(f"{path}: not valid YAML{at}: {getattr(exc, 'problem', exc)}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a training config must be a mapping")
    return data


def _load_file(path: Path, chain: tuple[Path, ...]) -> TrainConfig:
    """A file's config: ``extends: PARENT`` (a path relative to the file) is resolved first,
    then the file's own keys replace the parent's, so a stage holds only what it changes."""
    resolved = path.resolve()
    if resolved in chain:
        loop = " -> ".join(p.name for p in (*chain, resolved))
        raise ConfigError(f"{path}: 'extends' loops back ({loop})")
    data = read_config_file(path)
    parent = data.pop("extends", None)
    if parent is None:
        base = TrainConfig()
    elif not isinstance(parent, str) or not parent:
        raise ConfigError(f"{path}: 'extends' must name a config file, got {parent!r}")
    elif not (path.parent / parent).is_file():
        raise ConfigError(f"{path}: 'extends' names {parent}, which is not a file")
    else:
        base = _load_file(path.parent / parent, (*chain, resolved))
    try:
        return merged(base, data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
