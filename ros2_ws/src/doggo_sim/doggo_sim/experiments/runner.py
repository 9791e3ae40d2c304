"""Evaluation runs: one group at one vibration condition -> mean tilts and balance efficiencies.

Groups (:data:`GROUPS`): ``PF`` the bench platform itself (its mean theta_z); ``CG`` the robot
with its joints held at the initial pose (no controller); ``EG`` the trained policy (a policy
file, default the bundled one); ``REF19`` our reimplementation of the paper's reference [19]
(:mod:`doggo_sim.experiments.posture_q`); ``LEVEL`` the model-based PI levelling baseline
(:class:`doggo_sim.control.level.LevelController`).

Every run of a condition uses the same disturbance seed, so PF, CG and EG see the same bench
motion; eta_PF of a run compares the robot with the bench of that same run (Eq. 11), eta_CG
compares it with the CG run of the same condition and seed (Eq. 12).  :func:`run_specs` runs
specs in parallel processes (one per core by default) or on Ray, with the same results.  The
command line: :mod:`doggo_sim.experiments.evaluate`; the output: :mod:`doggo_sim.experiments.
results_io`.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import sys
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from doggo_policy import contract
from doggo_policy.metrics import eta_percent
from doggo_sim.experiments.conditions import Condition, as_condition

if TYPE_CHECKING:  # the env (pybullet) is imported where a run starts, not with the specs
    from doggo_sim.learning.env import DoggoBalanceEnv
    from doggo_sim.learning.rollout import Controller

GROUPS = ("PF", "CG", "EG", "REF19", "LEVEL")
#: The min / max tilt of a run skips its first seconds (see ``RunResult.min_tilt_deg``).
EXTREMA_AFTER_S = 2.0


@dataclass(frozen=True)
class RunSpec:
    """One evaluation run."""

    delta_deg_s: float
    epsilon_deg: float
    group: str
    seed: int
    seconds: float
    policy: str | None = None
    disturbance: str = "sine"
    obs_noise: float = 0.05
    action_noise: float = 0.05
    trunk_mass_kg: float | None = None
    velocity_scale: float = 1.0
    torque_scale: float = 1.0
    latency_steps: int = 0  #: observation delay [control periods]
    ramp_rate_deg_s: float = 1.0
    record_series: bool = False
    ref19_model: str | None = None  #: REF19 model file (None: the cached default)
    level_kp: float | None = None  #: LEVEL gains (None: those tuned for ``latency_steps``)
    level_ki: float | None = None
    amplitude_m: float | None = None  #: bench stroke amplitude (None: the calibrated one)
    condition: str | None = None  #: name of a named condition (``real10``, ...)
    noise_m: float | None = None  #: random-mode stroke noise (None: the profile's default)
    engine: str = "pybullet"  #: the physics engine (``doggo_sim.physics.engine.ENGINES``)
    #: An ``identify`` overlay file (``doggo_sim.rig_data.sim_params``): its motor strength,
    #: foot stiffness and IMU mount (its trunk mass and delay come as the fields above).
    sim_params: str | None = None


@dataclass
class RunResult:
    """Outcome of one run (tilts in degrees; eta in percent, None where it does not apply)."""

    delta_deg_s: float
    epsilon_deg: float
    group: str
    seed: int
    seconds: float
    mean_tilt_deg: float
    mean_bench_tilt_deg: float
    eta_pf: float | None
    eta_cg: float | None
    fell: bool
    fell_at_s: float | None = None
    bench_tilt_at_fall_deg: float | None = None
    series: dict[str, list[float]] | None = None
    #: Smallest / largest theta_z of the run (bench for PF) after the first
    #: ``EXTREMA_AFTER_S`` (the robot starts square on the platform's t = 0 pose, tilted with
    #: it, and the controller needs a moment to level it); over the whole run if shorter.
    min_tilt_deg: float | None = None
    max_tilt_deg: float | None = None
    condition: str | None = None  #: the named condition, where the run had one
    amplitude_m: float | None = None  #: the named condition's stroke amplitude
    #: How far the robot's stance walked on the platform over the run [m] (PF: None).
    stance_moved_m: float | None = None


def parse_groups(text: str) -> list[str]:
    """``"PF,CG,EG"`` -> validated list."""
    groups = [g.strip().upper() for g in text.split(",") if g.strip()]
    bad = [g for g in groups if g not in GROUPS]
    if bad or not groups:
        raise ValueError(f"unknown group(s) {bad}; expected some of {GROUPS}")
    return groups


def _controller(spec: RunSpec) -> Controller | None:
    """obs -> absolute joint targets, or None for "hold the initial pose"."""
    if spec.group in ("PF", "CG"):
        return None
    if spec.group == "LEVEL":
        from doggo_sim.control.level import LevelController, level_gains_for

        gains = level_gains_for(spec.latency_steps)
        if spec.level_kp is not None:
            gains = replace(gains, kp=spec.level_kp)
        if spec.level_ki is not None:
            gains = replace(gains, ki=spec.level_ki)
        return LevelController(gains)
    if spec.group == "REF19":
        from doggo_sim.experiments.posture_q import Ref19Controller, Ref19Model, load_or_train

        return Ref19Controller(Ref19Model.load(spec.ref19_model or load_or_train()))
    import torch

    from doggo_policy.policy_file import bundled_policy_path, load_policy
    from doggo_sim.learning.rollout import torch_controller

    torch.set_num_threads(1)
    return torch_controller(load_policy(spec.policy or bundled_policy_path()).module)


def spec_env(spec: RunSpec) -> DoggoBalanceEnv:
    """The env of one run: its condition, noise (no action noise for a held robot), delay and
    Fig. 10's variations."""
    from doggo_sim.learning.env import DoggoBalanceEnv
    from doggo_sim.learning.env_config import DisturbanceConfig, EpisodeConfig, NoiseConfig
    from doggo_sim.physics.world import SimConfig

    held = spec.group in ("PF", "CG")
    optional = {"amplitude_m": spec.amplitude_m, "noise_m": spec.noise_m}
    given = {k: v for k, v in optional.items() if v is not None}
    env = DoggoBalanceEnv(
        DisturbanceConfig(
            mode=spec.disturbance,
            delta_deg_s=spec.delta_deg_s,
            epsilon_deg=spec.epsilon_deg,
            ramp_rate_deg_s=spec.ramp_rate_deg_s,
            **given,  # type: ignore[arg-type]  # amplitude_m and noise_m: floats
        ),
        noise=NoiseConfig(
            obs_noise=spec.obs_noise,
            action_noise=0.0 if held else spec.action_noise,
            latency_steps=spec.latency_steps,
            velocity_scale=spec.velocity_scale,
            torque_scale=spec.torque_scale,
        ),
        episode=EpisodeConfig(seconds=spec.seconds, trunk_mass_kg=spec.trunk_mass_kg),
        sim_config=SimConfig(engine=spec.engine),
    )
    if spec.sim_params is not None:
        from doggo_sim.rig_data.sim_params import apply_to_env, load_sim_params

        apply_to_env(env, load_sim_params(spec.sim_params))
    return env


class _Extrema:
    """Smallest / largest robot and bench theta_z after ``after_s``; the series if asked."""

    def __init__(self, after_s: float, record: bool) -> None:
        self.after_s = after_s
        self.robot = [math.inf, 0.0]
        self.bench = [math.inf, 0.0]
        self.series: dict[str, list[float]] | None = (
            {"t": [], "robot": [], "bench": []} if record else None
        )

    def __call__(self, info: dict[str, Any]) -> None:
        tr, tb = info["tilt_robot_rad"], info["tilt_bench_rad"]
        if info["time_s"] > self.after_s:
            self.robot = [min(self.robot[0], tr), max(self.robot[1], tr)]
            self.bench = [min(self.bench[0], tb), max(self.bench[1], tb)]
        if self.series is not None:
            self.series["t"].append(info["time_s"])
            self.series["robot"].append(math.degrees(tr))
            self.series["bench"].append(math.degrees(tb))


def run_one(spec: RunSpec) -> RunResult:
    """Run one group at one condition in this process."""
    from doggo_sim.learning.rollout import run_episode

    controller = _controller(spec)
    after = EXTREMA_AFTER_S if spec.seconds > 2 * EXTREMA_AFTER_S else 0.0
    extrema = _Extrema(after, spec.record_series)
    env = spec_env(spec)
    try:
        ep = run_episode(env, controller, spec.seed, on_step=extrema)
    finally:
        env.close()
    fell_at = ep.time_s if ep.terminated else None
    is_pf = spec.group == "PF"
    mean_b = ep.tilts.mean_reference
    lo, hi = extrema.bench if is_pf else extrema.robot
    return RunResult(
        delta_deg_s=spec.delta_deg_s,
        epsilon_deg=spec.epsilon_deg,
        group=spec.group,
        seed=spec.seed,
        seconds=ep.steps * contract.CONTROL_PERIOD_S if ep.terminated else spec.seconds,
        mean_tilt_deg=math.degrees(mean_b if is_pf else ep.tilts.mean_robot),
        mean_bench_tilt_deg=math.degrees(mean_b),
        eta_pf=None if is_pf else ep.tilts.eta_percent,
        eta_cg=None,
        fell=ep.terminated,
        fell_at_s=fell_at,
        bench_tilt_at_fall_deg=math.degrees(ep.last_info["tilt_bench_rad"])
        if ep.terminated
        else None,
        series=extrema.series,
        min_tilt_deg=math.degrees(lo),
        max_tilt_deg=math.degrees(hi),
        condition=spec.condition,
        amplitude_m=spec.amplitude_m,
        stance_moved_m=None if is_pf else ep.stance_moved_m,
    )


def add_eta_cg(results: list[RunResult]) -> None:
    """Fill eta_CG of controlled groups from the CG run of the same condition and seed."""
    key = lambda r: (r.delta_deg_s, r.epsilon_deg, r.amplitude_m, r.seed)  # noqa: E731
    cg = {key(r): r.mean_tilt_deg for r in results if r.group == "CG"}
    for r in results:
        if r.group in ("PF", "CG"):
            continue
        ref = cg.get(key(r))
        if ref is not None:
            r.eta_cg = eta_percent(ref, r.mean_tilt_deg)


def _worker_init() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def run_specs(
    specs: list[RunSpec],
    workers: int | None = None,
    progress: bool = True,
    ray_address: str | None = None,
) -> list[RunResult]:
    """Run specs in parallel processes (spawned) or on Ray, keeping their order.

    Every run is a pure function of its spec (seeded disturbance, noise and physics), so the
    local pool and Ray give the same results.  REF19 runs without a model file get the cached
    default here, trained once before any worker starts.
    """
    if any(s.group == "REF19" and s.ref19_model is None for s in specs):
        from doggo_sim.experiments.posture_q import load_or_train

        path = str(load_or_train())
        specs = [
            replace(s, ref19_model=path) if s.group == "REF19" and s.ref19_model is None else s
            for s in specs
        ]
    if ray_address:
        return _run_ray(specs, ray_address, workers, progress)
    workers = workers or os.cpu_count() or 1
    workers = max(1, min(workers, len(specs)))
    if workers == 1:
        results = []
        for s in _progress(specs, progress, len(specs)):
            results.append(run_one(s))
        return results
    ctx = mp.get_context("spawn")
    with ctx.Pool(workers, initializer=_worker_init) as pool:
        it = pool.imap(run_one, specs)
        return list(_progress(it, progress, len(specs)))


def _run_ray(
    specs: list[RunSpec], address: str, workers: int | None, progress: bool
) -> list[RunResult]:
    """Run specs as Ray tasks (one CPU each); ``address="local"`` starts a local instance.

    Cluster nodes need this workspace importable (the same install space on every node, or a
    ``runtime_env`` of the caller's ``ray.init``); a local instance inherits this environment.
    """
    try:
        import ray
    except ImportError:
        raise RuntimeError("--ray-address needs ray (pip install ray==2.60.0)") from None
    started = not ray.is_initialized()
    if started:
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address == "local":
            kwargs["num_cpus"] = workers or os.cpu_count() or 1
        ray.init(address=address, **kwargs)
    try:
        task = ray.remote(num_cpus=1)(run_one)
        refs = [task.remote(s) for s in specs]
        bar = _progress(None, progress, len(specs)) if progress else None
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            if bar is not None:
                bar.update(len(done))
        if bar is not None:
            bar.close()
        return list(ray.get(refs))
    finally:
        if started:
            ray.shutdown()


def _progress(it, enabled: bool, total: int):
    if not enabled:
        return it
    from tqdm import tqdm

    return tqdm(it, total=total, unit="run", file=sys.stderr, dynamic_ncols=True)


def evaluate(
    conditions: list[Condition] | list[tuple[float, float]],
    groups: list[str],
    seconds: float = 30.0,
    seed: int = 0,
    policy: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    ray_address: str | None = None,
    **spec_kwargs: Any,
) -> list[RunResult]:
    """Run every group at every condition; eta_CG needs CG among the groups."""
    specs = [
        RunSpec(
            c.delta_deg_s,
            c.epsilon_deg,
            g,
            seed,
            seconds,
            policy=policy if g == "EG" else None,
            amplitude_m=c.amplitude_m,
            condition=c.name,
            **spec_kwargs,
        )
        for c in map(as_condition, conditions)
        for g in groups
    ]
    results = run_specs(specs, workers, progress, ray_address)
    add_eta_cg(results)
    return results
