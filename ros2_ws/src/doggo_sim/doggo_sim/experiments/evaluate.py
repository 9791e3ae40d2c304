"""Evaluation runner: groups x vibration conditions -> mean tilts and balance efficiencies.

``ros2 run doggo_sim evaluate --conditions 100:90,50:45 --groups PF,CG,EG --duration-s 30``
(``scripts/ros2run doggo_sim evaluate`` without a ROS install).  Groups:

* ``PF``: the bench platform itself (its mean theta_z);
* ``CG``: the robot with its joints held at the initial pose (no controller);
* ``EG``: the trained policy (``--policy PATH``, default the bundled policy file);
* ``REF19``: our reimplementation of the paper's reference [19] (:mod:`doggo_sim.experiments.posture_q`: a
  Q-learned table over discretised trunk roll / pitch choosing among 8 kinematic posture moves,
  approximated by an MLP); ``--ref19-model PATH`` (default: trained once and cached);
* ``LEVEL``: the model-based PI levelling baseline (:class:`doggo_sim.control.level.LevelController`).

``--policy`` applies to EG only.  Experiments: ``--disturbance sine|ramp|random|off`` with
``--ramp-rate`` (boundary tests, Figs. 11-12: the run ends when the robot falls and the JSON
gives ``fell_at_s`` and ``bench_tilt_at_fall_deg``), ``--trunk-mass``, ``--velocity-scale`` and
``--torque-scale`` (Fig. 10), ``--series`` (per-sample tilts in the JSON).  ``--ray-address``
runs the same specs on a Ray cluster (``local`` starts a local instance) with the same results.

Every run of a condition uses the same disturbance seed, so PF, CG and EG see the same bench
motion; eta_PF of a run compares the robot with the bench of that same run (Eq. 11), eta_CG
compares it with the CG run of the same condition and seed (Eq. 12).  Runs go to parallel
processes (one per core by default).  Output: a table on stdout and, with ``--json``, the
``{"results": [...]}`` document described in docs/evaluation.md.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from doggo_sim import cli
from doggo_sim.experiments.conditions import (  # noqa: F401  (re-exported: the evaluation's conditions)
    NAMED_CONDITIONS,
    PAPER_CONDITIONS,
    PAPER_DELTAS,
    PAPER_EPSILONS,
    Condition,
    as_condition,
    parse_conditions,
)
from doggo_sim.experiments.results_io import format_table, results_json, sim_description, write_json
from doggo_sim.experiments.runner import (
    EXTREMA_AFTER_S,
    GROUPS,
    RunResult,
    RunSpec,
    _controller,
    add_eta_cg,
    evaluate,
    parse_groups,
    run_one,
    run_specs,
    spec_env,
)

#: The runner's and the output's names, importable from here as before the split.
__all__ = [
    "EXTREMA_AFTER_S",
    "GROUPS",
    "RunResult",
    "RunSpec",
    "_controller",
    "add_eta_cg",
    "evaluate",
    "format_table",
    "main",
    "parse_groups",
    "results_json",
    "run_one",
    "run_specs",
    "sim_description",
    "spec_env",
]


def _parser() -> argparse.ArgumentParser:
    """The flags of ``evaluate`` (the shared ones through :mod:`doggo_sim.cli`)."""
    ap = argparse.ArgumentParser(prog="evaluate", description=__doc__.split("\n\n")[0])
    cli.add_conditions(ap)
    ap.add_argument("--groups", default="PF,CG,EG", help=f"some of {','.join(GROUPS)}")
    cli.add_duration(ap, 30.0, "simulated seconds per run")
    cli.add_seed(ap)
    cli.add_policy(ap)
    cli.add_json(ap)
    cli.add_workers(ap)
    cli.add_latency(ap)
    cli.add_engine(ap)
    ap.add_argument("--obs-noise", type=float, default=0.05)
    ap.add_argument("--action-noise", type=float, default=0.05)
    ap.add_argument("--ref19-model", help="REF19 model file (default: trained once, cached)")
    ap.add_argument(
        "--disturbance",
        default="sine",
        choices=("sine", "ramp", "random", "off"),
        help="bench mode: sine (Tables 1-3), ramp (Figs. 11-12), random (Table 5)",
    )
    ap.add_argument("--ramp-rate", type=float, default=1.0, help="ramp mode tilt rate [deg/s]")
    ap.add_argument("--trunk-mass", type=float, help="trunk mass [kg] (Fig. 10)")
    ap.add_argument("--velocity-scale", type=float, default=1.0, help="e_v (Fig. 10)")
    ap.add_argument("--torque-scale", type=float, default=1.0, help="e_t (Fig. 10)")
    ap.add_argument("--series", action="store_true", help="per-sample tilts in the JSON")
    cli.add_sim_params(ap, "its mass and delay replace --trunk-mass and --latency-steps")
    return ap


def _check(args: argparse.Namespace) -> tuple[list[Condition], list[str]]:
    """The conditions and groups of the flags; ValueError names a bad flag."""
    from doggo_sim.learning.env_config import check_latency_steps

    conditions = parse_conditions(args.conditions)
    groups = parse_groups(args.groups)
    for name in ("ramp_rate", "velocity_scale", "torque_scale"):
        v = getattr(args, name)
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"--{name.replace('_', '-')} must be finite and >= 0")
    if args.trunk_mass is not None and not (args.trunk_mass > 0 and math.isfinite(args.trunk_mass)):
        raise ValueError("--trunk-mass must be > 0")
    check_latency_steps("--latency-steps", args.latency_steps)
    from doggo_sim.physics.engine import check_engine

    check_engine(args.engine)
    if args.sim_params:
        from doggo_sim.rig_data.sim_params import load_overlay

        overlay = load_overlay(args.sim_params)
        args.trunk_mass, args.latency_steps = overlay.trunk_mass_kg, overlay.latency_steps
    if "EG" in groups:
        from doggo_policy.policy_file import PolicyFileError, bundled_policy_path, load_policy

        try:
            load_policy(args.policy or bundled_policy_path())
        except PolicyFileError as exc:
            raise ValueError(str(exc)) from None
    return conditions, groups


def main(argv: list[str] | None = None) -> int:
    """Console entry point ``evaluate``."""
    args = _parser().parse_args(argv)
    try:
        conditions, groups = _check(args)
    except ValueError as exc:
        print(f"evaluate: error: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    results = evaluate(
        conditions,
        groups,
        seconds=args.duration_s,
        seed=args.seed,
        policy=args.policy,
        workers=args.workers,
        progress=not args.no_progress,
        ray_address=args.ray_address,
        obs_noise=args.obs_noise,
        action_noise=args.action_noise,
        disturbance=args.disturbance,
        ramp_rate_deg_s=args.ramp_rate,
        trunk_mass_kg=args.trunk_mass,
        velocity_scale=args.velocity_scale,
        torque_scale=args.torque_scale,
        latency_steps=args.latency_steps,
        record_series=args.series,
        ref19_model=args.ref19_model,
        engine=args.engine,
        sim_params=args.sim_params,
    )
    print(format_table(results))
    print(f"({len(results)} runs in {time.perf_counter() - t0:.1f} s)")
    if args.json:
        write_json(args.json, results, args.engine, args.sim_params)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
