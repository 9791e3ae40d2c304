"""Train the SAC balance policy (Stable-Baselines3) and export it as a TorchScript policy file.

``python -m doggo_sim.learning.train --config CONFIG.yaml [--total-steps N] [--run-dir DIR] ...``
(``ros2 run doggo_sim train`` on a ROS machine).  A run directory holds the resolved config
(``config.yaml``), TensorBoard logs (``tb/``), a CSV of periodic deterministic evaluations
(``eval.csv``: steps, wall time, eta_PF at the training condition and, with
``eval.selection_conditions``, the worst eta_PF over those conditions too), checkpoints
(``checkpoints/``: model + replay buffer, so ``--resume`` continues an interrupted run) and the
exported ``policy.pt``.
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import yaml
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.utils import configure_logger
from stable_baselines3.sac.policies import Actor, SACPolicy
from tqdm import tqdm

from doggo_policy.policy_file import DeterministicActor, observation_normalization, save_policy
from doggo_sim.learning.curriculum import CurriculumConfig, RandomizationConfig
from doggo_sim.learning.env import DoggoBalanceEnv
from doggo_sim.learning.provenance import training_provenance
from doggo_sim.physics.world import SimConfig

DEFAULT_CONFIG_PATH = Path(__file__).resolve().parents[2] / "config" / "train.yaml"

DEFAULTS: dict[str, Any] = {
    "seed": 0,
    "total_steps": 150_000,
    "torch_threads": 1,
    "env": {
        "delta_deg_s": 100.0,
        "epsilon_deg": 90.0,
        "disturbance": "sine",
        "episode_seconds": 10.0,
        "obs_noise": 0.05,
        "action_noise": 0.05,
        "reward_k": 0.01,
        "tilt_weight": 3.0,
        "action_rate_weight": 0.0,
        "drift_weight": 0.0,
        "max_drift_m": None,
        "curriculum": True,
    },
    "curriculum": {},
    "randomization": {"enabled": False},
    "sac": {
        "learning_rate": 0.0003,
        "buffer_size": 300_000,
        "learning_starts": 500,
        "batch_size": 256,
        "tau": 0.005,
        "gamma": 0.98,
        "train_freq": 1,
        "gradient_steps": 1,
        "ent_coef": "auto_0.1",
        "net_arch": [256, 256],
        "initial_log_std": -2.0,
        "actor_lr_scale": 1.0,
        #: Asymmetric actor-critic: the critics also see the undelayed measurement and the
        #: episode's randomised parameters (PrivilegedObservation); the actor does not.
        "privileged_critic": False,
    },
    "eval": {
        "every_steps": 10_000,
        "episodes": 2,
        "seconds": 10.0,
        #: Extra [delta_deg_s, epsilon_deg] conditions evaluated with the training condition;
        #: when set, ``best_policy.pt`` is the fall-free evaluation with the best worst-case
        #: eta_PF over all of them (one episode of ``selection_seconds`` each).
        "selection_conditions": [],
        "selection_seconds": 10.0,
        #: Observation delays [control periods] at which the training condition is also
        #: evaluated (one episode of ``selection_seconds`` each) for the worst case.
        "selection_latency_steps": [],
        #: Observation delay [control periods] of every evaluation (the rig has 2-3; 0 = none).
        "latency_steps": 0,
        #: An evaluation whose trunk drifted faster than this [mm/s] in any of its episodes
        #: cannot become best_policy.pt (None: no limit).
        "max_drift_mm_s": None,
        #: Also export every evaluated actor as policies/step_NNNNNNN.pt (about 330 kB each).
        "keep_policies": False,
    },
    # Optional warm start (off by default): transitions of a baseline controller put into the
    # replay buffer before SAC starts, and behaviour-cloning steps of the actor on them.
    "demonstrations": {
        "controller": None,
        "steps": 0,
        "action_noise": 0.1,
        "bc_steps": 0,
        "critic_warmup_steps": 0,
        "level_gains": {},
        #: Weight of a behaviour-cloning term kept in every SAC actor update (TD3+BC style,
        #: scaled by the critic's mean |Q| on the demonstrations); 0 = plain SAC.
        "bc_weight": 0.0,
    },
    "checkpoint_every_steps": 25_000,
}


class WarmStartSAC(SAC):
    """SB3 SAC whose actor learns at ``actor_lr_scale`` times the critic's learning rate.

    A warm-started actor is already good; with the critic's rate it follows the young critic's
    extrapolation errors and collapses within a few thousand updates (seen in our runs).
    """

    actor_lr_scale: float = 1.0

    def _update_learning_rate(self, optimizers) -> None:  # type: ignore[override]
        super()._update_learning_rate(optimizers)
        for group in self.actor.optimizer.param_groups:
            group["lr"] *= self.actor_lr_scale


def deep_update(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    """Recursive dict merge (update wins); unknown top-level keys are rejected by callers."""
    out = copy.deepcopy(base)
    for k, v in update.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_update(out[k], v)
        else:
            out[k] = v
    return out


def load_config(path: Path | None, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Defaults <- YAML file <- overrides, validated for unknown keys."""
    cfg = copy.deepcopy(DEFAULTS)
    if path is not None:
        data = yaml.safe_load(Path(path).read_text()) or {}
        if not isinstance(data, dict):
            raise ValueError(f"{path}: a training config must be a mapping")
        unknown = set(data) - set(DEFAULTS)
        if unknown:
            raise ValueError(f"{path}: unknown config keys {sorted(unknown)}")
        cfg = deep_update(cfg, data)
    cfg = deep_update(cfg, overrides or {})
    selection_conditions(cfg)  # a bad list fails here, not after the warm start
    selection_latencies(cfg)
    return cfg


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
        self._n = env.observation_space.shape[0]
        n = self._n * 2 + len(self.HIDDEN_OFFSET)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        priv = self.env.unwrapped.privileged_state()
        latest = self.env.observation(priv[: self._n])  # the policy's normalisation
        hidden = (priv[self._n :] - self.HIDDEN_OFFSET) / self.HIDDEN_SCALE
        return np.concatenate([observation, latest, hidden]).astype(np.float32)


class FirstObservations(BaseFeaturesExtractor):
    """The actor's features: the policy's own 28 observations, nothing privileged."""

    def __init__(self, observation_space: gym.spaces.Box) -> None:
        from doggo_policy import contract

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
    from doggo_policy import contract

    return obs[..., : contract.OBSERVATION_SIZE]


def training_env(cfg: dict[str, Any], seed_offset: int = 0) -> gym.Env:
    """The env SAC trains on: normalised observations, plus the privileged state where
    ``sac.privileged_critic`` is on."""
    env: gym.Env = NormalizedObservation(make_env(cfg, seed_offset))
    if cfg["sac"].get("privileged_critic"):
        env = PrivilegedObservation(env)
    return env


def make_env(cfg: dict[str, Any], seed_offset: int = 0) -> DoggoBalanceEnv:
    """Training env from a resolved config."""
    env_kwargs = dict(cfg["env"])
    env = DoggoBalanceEnv(
        curriculum_config=CurriculumConfig(**cfg["curriculum"]),
        randomization=RandomizationConfig(
            **{k: tuple(v) if isinstance(v, list) else v for k, v in cfg["randomization"].items()}
        ),
        sim_config=SimConfig(),
        **env_kwargs,
    )
    env.reset(seed=int(cfg["seed"]) + seed_offset)
    return env


def actor_from_sac(model: SAC) -> DeterministicActor:
    """Copy SB3's actor mean path (latent_pi -> mu) into a DeterministicActor."""
    widths = [m.out_features for m in model.actor.latent_pi if isinstance(m, torch.nn.Linear)]
    mu, clip = _mean_layer(model)
    actor = DeterministicActor(tuple(widths), normalize=True, mean_clip=clip)
    src = [m for m in model.actor.latent_pi if isinstance(m, torch.nn.Linear)]
    dst = [m for m in actor.latent if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        for s, d in zip(src, dst, strict=True):
            d.weight.copy_(s.weight)
            d.bias.copy_(s.bias)
        actor.mu.weight.copy_(mu.weight)
        actor.mu.bias.copy_(mu.bias)
    return actor.eval()


def _mean_layer(model: SAC) -> tuple[torch.nn.Linear, float]:
    """SB3's mean layer and its pre-tanh clip (gSDE wraps it as Linear + Hardtanh)."""
    mu = model.actor.mu
    if isinstance(mu, torch.nn.Linear):
        return mu, 0.0
    linear = next(m for m in mu if isinstance(m, torch.nn.Linear))
    clip = next((float(m.max_val) for m in mu if isinstance(m, torch.nn.Hardtanh)), 0.0)
    return linear, clip


def evaluate_eta(
    actor: DeterministicActor,
    cfg: dict[str, Any],
    seed: int,
    condition: tuple[float, float] | None = None,
    episodes: int | None = None,
    seconds: float | None = None,
    latency_steps: int | None = None,
) -> dict[str, float]:
    """Deterministic episodes: eta_PF [%], mean tilts [deg], falls and drift.

    ``drift_mm_s``: the largest distance [mm] the robot's stance moved on the platform
    (:meth:`DoggoWorld.stance_on_platform`) per second of episode, over the episodes (a policy
    that shuffles its feet walks off the bench in minutes while its eta_PF over 10 s looks fine).

    At the training condition with ``cfg['eval']``'s episodes, length and observation delay
    unless ``condition`` (delta [deg/s], epsilon [deg]), ``episodes``, ``seconds`` or
    ``latency_steps`` say otherwise.
    """
    ev = cfg["eval"]
    delta, epsilon = condition or (cfg["env"]["delta_deg_s"], cfg["env"]["epsilon_deg"])
    episodes = int(ev["episodes"]) if episodes is None else int(episodes)
    seconds = float(ev["seconds"]) if seconds is None else float(seconds)
    env = DoggoBalanceEnv(
        delta_deg_s=float(delta),
        epsilon_deg=float(epsilon),
        disturbance=cfg["env"]["disturbance"],
        episode_seconds=seconds,
        obs_noise=cfg["env"]["obs_noise"],
        action_noise=cfg["env"]["action_noise"],
        obs_latency_steps=int(ev.get("latency_steps", 0))
        if latency_steps is None
        else latency_steps,
    )
    sum_pf = sum_robot = 0.0
    falls = steps = 0
    drift = 0.0
    try:
        for ep in range(episodes):
            obs, _ = env.reset(seed=10_000 + seed + ep)
            x0, y0 = env.world.stance_on_platform()
            done = False
            ep_steps = 0
            while not done:
                with torch.inference_mode():
                    tgt = actor(torch.as_tensor(obs).reshape(1, -1)).numpy().reshape(-1)
                action = (tgt - env_nominal()) / env_scale()
                obs, _, term, trunc, info = env.step(action)
                sum_pf += info["tilt_bench_rad"]
                sum_robot += info["tilt_robot_rad"]
                steps += 1
                ep_steps += 1
                falls += int(term)
                done = term or trunc
            x1, y1 = env.world.stance_on_platform()
            seconds_run = ep_steps * env.sim_cfg.control_dt
            drift = max(drift, 1000.0 * math.hypot(x1 - x0, y1 - y0) / seconds_run)
    finally:
        env.close()
    eta = 100.0 * (sum_pf - sum_robot) / sum_pf if sum_pf > 0 else float("nan")
    n = max(1, steps)
    return {
        "eta_pf": eta,
        "tilt_bench_deg": math.degrees(sum_pf / n),
        "tilt_robot_deg": math.degrees(sum_robot / n),
        "falls": falls,
        "drift_mm_s": drift,
    }


def env_nominal() -> np.ndarray:
    from doggo_policy import contract

    return contract.nominal_array()


def env_scale() -> np.ndarray:
    from doggo_policy import contract

    return np.array(contract.ACTION_SCALE_RAD)


#: Columns of ``eval.csv``. ``eta_pf_worst`` / ``falls_all`` / ``drift_mm_s``: the worst eta_PF,
#: the falls and the worst drift over the training condition and ``eval.selection_conditions``
#: (the selection score and what makes a row eligible).
EVAL_CSV_COLUMNS = (
    "steps",
    "wall_s",
    "eta_pf",
    "tilt_bench_deg",
    "tilt_robot_deg",
    "falls",
    "curriculum_level",
    "eta_pf_worst",
    "falls_all",
    "drift_mm_s",
)


def eligible(falls: int, drift_mm_s: float, cfg: dict[str, Any]) -> bool:
    """Whether an evaluation may become ``best_policy.pt``: no fall, drift within the limit."""
    limit = cfg["eval"].get("max_drift_mm_s")
    return falls == 0 and (limit is None or drift_mm_s <= float(limit))


def best_eta_in_csv(path: Path, cfg: dict[str, Any] | None = None) -> float:
    """Best selection score among the eligible rows of an ``eval.csv`` (-inf when none).

    The score is ``eta_pf_worst`` (falls counted in ``falls_all``); files written before those
    columns existed score by ``eta_pf`` and ``falls``, and rows without ``drift_mm_s`` pass
    any drift limit of ``cfg``.
    """
    cfg = cfg or {"eval": {}}
    with path.open(newline="") as f:
        etas = []
        for r in csv.DictReader(f):
            eta = r.get("eta_pf_worst") or r["eta_pf"]
            falls = r.get("falls_all") or r["falls"]
            drift = float(r.get("drift_mm_s") or 0.0)
            if eligible(int(falls), drift, cfg) and math.isfinite(float(eta)):
                etas.append(float(eta))
    return max(etas, default=-float("inf"))


def selection_conditions(cfg: dict[str, Any]) -> list[tuple[float, float]]:
    """``eval.selection_conditions`` as (delta [deg/s], epsilon [deg]) pairs, checked."""
    out = []
    for item in cfg["eval"].get("selection_conditions") or []:
        if not (isinstance(item, (list, tuple)) and len(item) == 2):
            raise ValueError(
                f"eval.selection_conditions: expected [delta_deg_s, epsilon_deg] pairs, got {item!r}"
            )
        try:
            d, e = (float(v) for v in item)
        except (TypeError, ValueError):
            d = e = float("nan")
        if not (math.isfinite(d) and math.isfinite(e) and d > 0 and 0 < e < 180):
            raise ValueError(f"eval.selection_conditions: {item!r} out of range")
        out.append((d, e))
    return out


def selection_latencies(cfg: dict[str, Any]) -> list[int]:
    """``eval.selection_latency_steps`` as observation delays [control periods], checked."""
    out = []
    for item in cfg["eval"].get("selection_latency_steps") or []:
        if isinstance(item, bool) or not isinstance(item, int):
            raise ValueError(f"eval.selection_latency_steps: expected integers, got {item!r}")
        if not 0 <= item <= DoggoBalanceEnv.MAX_LATENCY_STEPS:
            raise ValueError(
                f"eval.selection_latency_steps: {item} outside [0, "
                f"{DoggoBalanceEnv.MAX_LATENCY_STEPS}]"
            )
        out.append(item)
    return out


def selection_score(actor: DeterministicActor, cfg: dict[str, Any]) -> dict[str, Any]:
    """One periodic evaluation: the training condition's result plus ``eta_pf_worst`` (the
    worst eta_PF over it, the selection conditions and the selection delays), ``falls_all``
    and the worst ``drift_mm_s`` of them all."""
    seed = int(cfg["seed"])
    res = evaluate_eta(actor, cfg, seed=seed)
    worst, falls_all, drift = res["eta_pf"], res["falls"], res["drift_mm_s"]
    sel_s = float(cfg["eval"].get("selection_seconds", cfg["eval"]["seconds"]))
    extra = [{"condition": c} for c in selection_conditions(cfg)]
    extra += [{"latency_steps": lat} for lat in selection_latencies(cfg)]
    for kw in extra:
        r = evaluate_eta(actor, cfg, seed=seed, episodes=1, seconds=sel_s, **kw)
        worst, falls_all = min(worst, r["eta_pf"]), falls_all + r["falls"]
        drift = max(drift, r["drift_mm_s"])
    res["eta_pf_worst"], res["falls_all"], res["drift_mm_s"] = worst, falls_all, drift
    return res


class TrainingMonitor(BaseCallback):
    """Progress bar, periodic deterministic eta_PF evaluation to CSV, checkpoints."""

    def __init__(self, cfg: dict[str, Any], run_dir: Path, start_wall: float, quiet: bool) -> None:
        super().__init__()
        self.cfg = cfg
        self.run_dir = run_dir
        self.start_wall = start_wall
        self.quiet = quiet
        self.bar: tqdm | None = None
        self.last_eta = float("nan")
        self.best_eta = -float("inf")
        self.csv_path = run_dir / "eval.csv"

    def _on_training_start(self) -> None:
        total = int(self.cfg["total_steps"])
        self.bar = tqdm(
            total=total,
            initial=self.num_timesteps,
            disable=self.quiet,
            unit="step",
            dynamic_ncols=True,
            file=sys.stderr,
        )
        if self.csv_path.exists():
            # Resumed run: the best file so far stays unless a later evaluation beats it.
            self.best_eta = best_eta_in_csv(self.csv_path, self.cfg)
        else:
            with self.csv_path.open("w", newline="") as f:
                csv.writer(f).writerow(EVAL_CSV_COLUMNS)
            self.evaluate_now()  # the starting point (after any warm start)

    def _on_step(self) -> bool:
        if self.bar is not None:
            self.bar.update(1)
        n = self.num_timesteps
        if n % int(self.cfg["eval"]["every_steps"]) == 0:
            self.evaluate_now()
        if n % int(self.cfg["checkpoint_every_steps"]) == 0:
            save_checkpoint(self.model, self.run_dir)
        return True

    def evaluate_now(self) -> dict[str, float]:
        actor = actor_from_sac(self.model)
        res = selection_score(actor, self.cfg)
        worst, falls_all, drift = res["eta_pf_worst"], res["falls_all"], res["drift_mm_s"]
        self.last_eta = res["eta_pf"]
        level = getattr(self.training_env.envs[0].unwrapped, "curriculum", None)
        lv = level.level if level is not None else float("nan")
        wall = time.time() - self.start_wall
        with self.csv_path.open("a", newline="") as f:
            csv.writer(f).writerow(
                [
                    self.num_timesteps,
                    f"{wall:.1f}",
                    f"{res['eta_pf']:.3f}",
                    f"{res['tilt_bench_deg']:.4f}",
                    f"{res['tilt_robot_deg']:.4f}",
                    res["falls"],
                    f"{lv:.2f}",
                    f"{worst:.3f}",
                    falls_all,
                    f"{drift:.3f}",
                ]
            )
        self.logger.record("eval/eta_pf", res["eta_pf"])
        self.logger.record("eval/tilt_robot_deg", res["tilt_robot_deg"])
        self.logger.record("eval/eta_pf_worst", worst)
        self.logger.record("eval/drift_mm_s", drift)
        self.logger.record("curriculum/level", lv)
        if self.cfg["eval"].get("keep_policies"):
            keep = self.run_dir / "policies" / f"step_{self.num_timesteps:07d}.pt"
            keep.parent.mkdir(exist_ok=True)
            save_policy(actor, keep, export_config(self.cfg), self._provenance(worst))
        if worst > self.best_eta and eligible(falls_all, drift, self.cfg):
            self.best_eta = worst
            best = self.run_dir / "best_policy.pt"
            save_policy(actor, best, export_config(self.cfg), self._provenance(worst))
        if self.bar is not None:
            self.bar.set_postfix_str(
                f"eta_PF={res['eta_pf']:.1f}% worst={worst:.1f}% level={lv:.2f}"
            )
        return res

    def _provenance(self, score: float) -> dict[str, Any]:
        return training_provenance(self.num_timesteps, score)

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.close()


class BCRegularizedOptimizer:
    """The actor's optimizer with a behaviour-cloning term added to each SAC actor step.

    SB3's SAC calls ``actor.optimizer.zero_grad()``, back-propagates its actor loss and calls
    ``step()``; before the real step this adds the gradient of
    ``weight * mean|Q(s, a_demo)| * MSE(tanh(mean(s)), a_demo)`` on a demonstration batch, the
    TD3+BC actor objective (Fujimoto & Gu, 2021) with SAC's loss in place of TD3's.  The |Q|
    scale keeps the two terms comparable as the critic's values grow.  Everything else
    (``param_groups``, ``state_dict`` ...) is the wrapped optimizer's, so SB3's learning-rate
    schedule, saving and loading see a plain optimizer.
    """

    def __init__(
        self,
        model: SAC,
        optimizer: torch.optim.Optimizer,
        observations: np.ndarray,
        actions: np.ndarray,
        weight: float,
        batch_size: int = 256,
    ) -> None:
        self._model = model
        self._opt = optimizer
        self._x = torch.as_tensor(observations, dtype=torch.float32)
        self._y = torch.as_tensor(actions, dtype=torch.float32)
        self.weight = float(weight)
        self.batch_size = int(batch_size)
        self.last_bc_loss = float("nan")

    def __getattr__(self, name: str) -> Any:
        return getattr(self._opt, name)

    def step(self, closure: Any = None) -> Any:
        params = [p for g in self._opt.param_groups for p in g["params"]]
        if self.weight > 0.0 and any(p.requires_grad for p in params):
            idx = torch.randint(0, len(self._x), (self.batch_size,))
            x, y = self._x[idx], self._y[idx]
            with torch.no_grad():
                q = torch.cat(self._model.critic(x, y), dim=1).min(dim=1).values.abs().mean()
            mean, _, _ = self._model.actor.get_action_dist_params(x)
            bc = torch.nn.functional.mse_loss(torch.tanh(mean), y)
            (self.weight * q * bc).backward()
            self.last_bc_loss = float(bc.item())
        return self._opt.step(closure)


def install_bc_term(model: SAC, cfg: dict[str, Any], demos_path: Path) -> None:
    """Wrap the actor's optimizer in :class:`BCRegularizedOptimizer` when ``bc_weight`` > 0."""
    weight = float(cfg["demonstrations"].get("bc_weight", 0.0))
    if weight <= 0.0 or not demos_path.exists():
        return
    with np.load(demos_path) as d:
        model.actor.optimizer = BCRegularizedOptimizer(  # type: ignore[assignment]
            model, model.actor.optimizer, d["observations"], d["actions"], weight, model.batch_size
        )


def add_demonstrations(
    model: SAC, env: gym.Env, cfg: dict[str, Any], demos_path: Path | None = None
) -> None:
    """Fill the replay buffer with a baseline controller's transitions; optional BC of the actor.

    With ``demonstrations.bc_weight`` > 0 the clean demonstrations are saved to ``demos_path``
    for :func:`install_bc_term`.
    """
    from doggo_policy import contract
    from doggo_sim.experiments.baselines import LevelController, LevelGains

    demo = cfg["demonstrations"]
    if demo["controller"] != "level":
        raise ValueError(f"unknown demonstration controller {demo['controller']!r}")
    ctrl = LevelController(LevelGains(**demo.get("level_gains", {})))
    rng = np.random.default_rng(int(cfg["seed"]) + 99)
    nominal = contract.nominal_array()
    scale = np.array(contract.ACTION_SCALE_RAD)
    offset, obs_scale = (np.asarray(v, dtype=np.float32) for v in observation_normalization())
    obs, _ = env.reset()
    ctrl.reset()
    actions, observations = [], []
    for _ in range(int(demo["steps"])):
        raw = policy_observation(obs) * obs_scale + offset  # contract units for the controller
        clean = np.clip((ctrl(raw) - nominal) / scale, -0.999, 0.999)
        noise = float(demo["action_noise"]) * rng.standard_normal(clean.shape)
        a = np.clip(clean + noise, -0.999, 0.999)
        nxt, r, term, trunc, info = env.step(a)
        model.replay_buffer.add(
            obs[None],
            nxt[None],
            a[None].astype(np.float32),
            np.array([r]),
            np.array([term]),
            [{"TimeLimit.truncated": trunc and not term}],
        )
        # The buffer holds the executed (noisy) action, so the critic sees the action space
        # around the controller; behaviour cloning regresses onto the clean action.
        observations.append(obs)
        actions.append(clean)
        obs = nxt
        if term or trunc:
            obs, _ = env.reset()
            ctrl.reset()
    model.num_timesteps = 0
    if demos_path is not None and float(demo.get("bc_weight", 0.0)) > 0.0:
        # The clean demonstrations of the behaviour-cloning term (kept for --resume).
        demos_path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(demos_path, observations=np.array(observations), actions=np.array(actions))
    warmup = int(demo.get("critic_warmup_steps", 0))
    steps_bc = int(demo["bc_steps"])
    if steps_bc > 0:
        _behaviour_clone(
            model, observations, actions, steps_bc, float(cfg["sac"].get("initial_log_std", -2.0))
        )
    if warmup > 0:
        # Policy evaluation of the warm-started actor: critic (and entropy) updates only, so
        # the first actor updates follow a critic that already knows these actions.
        from stable_baselines3.common.logger import configure

        model.set_logger(configure(None, []))
        params = list(model.actor.parameters())
        for p in params:
            p.requires_grad_(False)
        try:
            model.train(gradient_steps=warmup, batch_size=model.batch_size)
        finally:
            for p in params:
                p.requires_grad_(True)


def _behaviour_clone(
    model: SAC,
    observations: list[np.ndarray],
    actions: list[np.ndarray],
    steps: int,
    initial_log_std: float = -2.0,
) -> None:
    """Regress the actor's deterministic action onto the demonstrations (MSE)."""
    x = torch.as_tensor(np.array(observations), dtype=torch.float32)
    y = torch.as_tensor(np.array(actions), dtype=torch.float32)
    opt = torch.optim.Adam(model.actor.parameters(), lr=1e-3)
    for _ in range(steps):
        idx = torch.randint(0, len(x), (256,))
        mean, log_std, _ = model.actor.get_action_dist_params(x[idx])
        # The mean follows the controller; the Gaussian head's log std is held at its initial
        # value (otherwise the untouched head drifts with the features BC shapes, and the
        # stochastic policy SAC then evaluates and explores with is far wider than intended).
        loss = torch.nn.functional.mse_loss(torch.tanh(mean), y[idx])
        loss = loss + 0.1 * torch.mean((log_std - initial_log_std) ** 2)
        opt.zero_grad()
        loss.backward()
        opt.step()


def export_config(cfg: dict[str, Any]) -> dict[str, Any]:
    """The part of the config embedded in the policy file."""
    return json.loads(json.dumps(cfg, default=str))


def save_checkpoint(model: SAC, run_dir: Path) -> None:
    """Write model + replay buffer atomically enough to resume."""
    ck = run_dir / "checkpoints"
    ck.mkdir(parents=True, exist_ok=True)
    model.save(ck / "latest_model.zip")
    model.save_replay_buffer(ck / "latest_buffer.pkl")
    (ck / "latest.json").write_text(json.dumps({"steps": int(model.num_timesteps)}))


def new_model(cfg: dict[str, Any], env: gym.Env, tensorboard_log: str | None = None) -> SAC:
    """A fresh :class:`WarmStartSAC` for ``env`` from the resolved config's ``sac`` section.

    The Gaussian head starts calm: std = exp(initial_log_std) around the stand pose instead of
    SB3's std ~ 1 (tanh-saturated jumps that only teach the robot to fall).
    """
    sac = dict(cfg["sac"])
    net_arch = list(sac.pop("net_arch"))
    initial_log_std = float(sac.pop("initial_log_std"))
    WarmStartSAC.actor_lr_scale = float(sac.pop("actor_lr_scale"))
    privileged = bool(sac.pop("privileged_critic"))
    model = WarmStartSAC(
        AsymmetricSACPolicy if privileged else "MlpPolicy",
        env,
        seed=int(cfg["seed"]),
        policy_kwargs={"net_arch": net_arch, "activation_fn": torch.nn.ReLU},
        tensorboard_log=tensorboard_log,
        verbose=0,
        device="cpu",
        **sac,
    )
    with torch.no_grad():
        if isinstance(model.actor.log_std, torch.nn.Linear):
            model.actor.log_std.bias.fill_(initial_log_std)
            model.actor.log_std.weight.mul_(0.1)
        else:  # gSDE: log_std is a parameter matrix
            model.actor.log_std.fill_(initial_log_std)
        mu, _ = _mean_layer(model)
        mu.weight.mul_(0.1)
        mu.bias.zero_()
    return model


def train(cfg: dict[str, Any], run_dir: Path, resume: bool = False, quiet: bool = False) -> Path:
    """Run SAC training to ``cfg['total_steps']``; returns the exported policy path."""
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(int(cfg["torch_threads"]))
    (run_dir / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=True))
    env = Monitor(training_env(cfg))
    ck = run_dir / "checkpoints" / "latest_model.zip"
    if resume and ck.exists():
        WarmStartSAC.actor_lr_scale = float(cfg["sac"]["actor_lr_scale"])
        model = WarmStartSAC.load(ck, env=env, tensorboard_log=str(run_dir / "tb"))
        model.load_replay_buffer(run_dir / "checkpoints" / "latest_buffer.pkl")
        reset = False
    else:
        model = new_model(cfg, env, tensorboard_log=str(run_dir / "tb"))
        reset = True
    start = time.time()
    demos_path = run_dir / "checkpoints" / "demonstrations.npz"
    if reset and cfg["demonstrations"].get("controller"):
        add_demonstrations(model, env, cfg, demos_path)
    install_bc_term(model, cfg, demos_path)
    # TensorBoard logger set here, not by learn(): the critic warm-up above installs a silent
    # logger, and SB3 keeps a logger that was set by hand (the run had no tb/ logs at all).
    model.set_logger(configure_logger(0, str(run_dir / "tb"), "sac", reset))
    cb = TrainingMonitor(cfg, run_dir, start, quiet)
    remaining = int(cfg["total_steps"]) - int(model.num_timesteps)
    if remaining > 0:
        model.learn(
            total_timesteps=remaining,
            callback=cb,
            reset_num_timesteps=reset,
            tb_log_name="sac",
            progress_bar=False,
        )
    save_checkpoint(model, run_dir)
    res = cb.evaluate_now()
    actor = actor_from_sac(model)
    out = run_dir / "policy.pt"
    save_policy(actor, out, export_config(cfg), training_provenance(model.num_timesteps, None))
    summary = {
        "steps": int(model.num_timesteps),
        "wall_s": round(time.time() - start, 1),
        "final_eval": res,
        "best_eta_pf": cb.best_eta,
    }
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=1))
    env.close()
    return out


def main(argv: list[str] | None = None) -> int:
    """Console entry point ``train``."""
    ap = argparse.ArgumentParser(prog="train", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--config", type=Path, default=DEFAULT_CONFIG_PATH if DEFAULT_CONFIG_PATH.exists() else None
    )
    ap.add_argument(
        "--run-dir", type=Path, default=Path("runs") / time.strftime("sac-%Y%m%d-%H%M%S")
    )
    ap.add_argument("--total-steps", type=int)
    ap.add_argument("--seed", type=int)
    ap.add_argument("--eval-every", type=int, help="steps between deterministic evaluations")
    ap.add_argument("--randomize", action="store_true", help="enable domain randomisation")
    ap.add_argument("--resume", action="store_true", help="continue from run-dir/checkpoints")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    overrides: dict[str, Any] = {}
    if args.total_steps is not None:
        overrides["total_steps"] = args.total_steps
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.eval_every is not None:
        overrides["eval"] = {"every_steps": args.eval_every}
    if args.randomize:
        overrides["randomization"] = {"enabled": True}
    if args.resume and (args.run_dir / "config.yaml").exists():
        cfg = load_config(None, yaml.safe_load((args.run_dir / "config.yaml").read_text()))
        cfg = deep_update(cfg, overrides)
    else:
        cfg = load_config(args.config, overrides)
    out = train(cfg, args.run_dir, resume=args.resume, quiet=args.quiet)
    print(f"policy written to {out}")
    print((args.run_dir / "summary.json").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
