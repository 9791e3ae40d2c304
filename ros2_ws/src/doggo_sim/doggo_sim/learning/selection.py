"""The trainer's periodic evaluation and the choice of ``best_policy.pt``.

Each evaluation runs the actor deterministically at the training condition and, for the score,
at ``eval.selection_conditions``, ``eval.selection_latency_steps`` and
``eval.selection_trunk_mass``: the score is the worst
eta_PF [%] of them all; a fall or a walk faster than ``eval.max_drift_mm_s`` makes it
ineligible.  eta_PF is None where it is undefined (no bench tilt); such an evaluation has no
score (``nan`` in ``eval.csv``).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

from doggo_policy.metrics import RunningEta
from doggo_sim.learning.env import DoggoBalanceEnv
from doggo_sim.learning.rollout import run_episode, torch_controller
from doggo_sim.learning.train_config import TrainConfig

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


def evaluate_eta(actor: Any, cfg: TrainConfig, seed: int, *args: Any, **kw: Any) -> dict[str, Any]:
    """:func:`controller_eta` of a torch actor (its deterministic mean), the same options."""
    return controller_eta(torch_controller(actor), cfg, seed, *args, **kw)


def controller_eta(
    controller: Any,
    cfg: TrainConfig,
    seed: int,
    condition: tuple[float, float] | None = None,
    episodes: int | None = None,
    seconds: float | None = None,
    latency_steps: int | None = None,
    trunk_mass_kg: float | None = None,
) -> dict[str, Any]:
    """Deterministic episodes of a controller (obs -> joint targets: an actor, LEVEL): eta_PF
    [%] (None if undefined), mean tilts [deg], falls and drift.

    ``drift_mm_s``: the largest distance [mm] the robot's stance moved on the platform
    (:meth:`DoggoWorld.stance_on_platform`) per second of episode, over the episodes (a policy
    that shuffles its feet walks off the bench in minutes while its eta_PF over 10 s looks fine).

    At the training condition with ``cfg.eval``'s episodes, length and observation delay on
    the config's robot unless ``condition`` (delta [deg/s], epsilon [deg]), ``episodes``,
    ``seconds``, ``latency_steps`` or ``trunk_mass_kg`` say otherwise.  Episode k is seeded
    ``10_000 + seed + k``.
    """
    ev = cfg.eval
    env = DoggoBalanceEnv(
        cfg.env.disturbance_config(condition),
        noise=cfg.env.noise_config(ev.latency_steps if latency_steps is None else latency_steps),
        episode=cfg.env.episode_config(
            ev.seconds if seconds is None else float(seconds), trunk_mass_kg
        ),
        sim_config=cfg.env.sim_config(),
    )
    cfg.env.apply_plant(env)
    tilts = RunningEta()
    falls = 0
    drift = 0.0
    try:
        for k in range(ev.episodes if episodes is None else int(episodes)):
            ep = run_episode(env, controller, 10_000 + seed + k, tilts=tilts)
            falls += int(ep.terminated)
            drift = max(drift, 1000.0 * ep.stance_moved_m / (ep.steps * env.sim_cfg.control_dt))
    finally:
        env.close()
    return {
        "eta_pf": tilts.eta_percent,
        "tilt_bench_deg": math.degrees(tilts.mean_reference),
        "tilt_robot_deg": math.degrees(tilts.mean_robot),
        "falls": falls,
        "drift_mm_s": drift,
    }


def _worst(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None else min(a, b)


def selection_score(actor: Any, cfg: TrainConfig) -> dict[str, Any]:
    """One periodic evaluation: the training condition's result plus ``eta_pf_worst`` (the
    worst eta_PF over it, the selection conditions, delays and trunk masses), ``falls_all``
    and the worst ``drift_mm_s`` of them all."""
    res = evaluate_eta(actor, cfg, seed=cfg.seed)
    worst, falls_all, drift = res["eta_pf"], res["falls"], res["drift_mm_s"]
    extra: list[dict[str, Any]] = [{"condition": c} for c in cfg.eval.selection_conditions]
    extra += [{"latency_steps": lat} for lat in cfg.eval.selection_latency_steps]
    extra += [
        {"condition": (d, e), "trunk_mass_kg": m} for d, e, m in cfg.eval.selection_trunk_mass
    ]
    for kw in extra:
        r = evaluate_eta(
            actor, cfg, seed=cfg.seed, episodes=1, seconds=cfg.eval.selection_seconds, **kw
        )
        worst, falls_all = _worst(worst, r["eta_pf"]), falls_all + r["falls"]
        drift = max(drift, r["drift_mm_s"])
    res["eta_pf_worst"], res["falls_all"], res["drift_mm_s"] = worst, falls_all, drift
    return res


def eligible(falls: int, drift_mm_s: float, max_drift_mm_s: float | None) -> bool:
    """Whether an evaluation may become ``best_policy.pt``: no fall, drift within the limit."""
    return falls == 0 and (max_drift_mm_s is None or drift_mm_s <= max_drift_mm_s)


def best_eta_in_csv(path: Path, max_drift_mm_s: float | None = None) -> float:
    """Best selection score among the eligible rows of an ``eval.csv`` (-inf when none).

    The score is ``eta_pf_worst`` (falls counted in ``falls_all``); files written before those
    columns existed score by ``eta_pf`` and ``falls``, and rows without ``drift_mm_s`` pass
    any drift limit.
    """
    with path.open(newline="") as f:
        etas = []
        for r in csv.DictReader(f):
            eta = r.get("eta_pf_worst") or r["eta_pf"]
            falls = r.get("falls_all") or r["falls"]
            drift = float(r.get("drift_mm_s") or 0.0)
            if eligible(int(falls), drift, max_drift_mm_s) and math.isfinite(float(eta)):
                etas.append(float(eta))
    return max(etas, default=-float("inf"))
