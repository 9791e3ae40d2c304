"""``replay BAG``: the bench motion of a recording drives the sim; how far the sim's robot is
from the recorded one.

The sim's bench plays the bag's ``/bench/joint_states`` actuator heights (or ``/bench/imu``'s
orientation: ``--bench-source``) as a ``recorded`` disturbance; the same policy file
(``--policy``) runs with the observation delay ``--latency-steps`` on the physics of
``--sim-params FILE`` (an ``identify`` overlay; the sim's own model without); a bag whose every
command is the nominal pose (``balance -p hold_pose:=true``) is replayed with the joints held.  Reported: the
theta_z RMS difference and correlation, eta_PF of both and their difference, the joint
position RMS difference and the lag that best aligns the two tilts, over the replay after
``--skip-s``.  Exit 2 with one line for a bag that cannot be replayed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from doggo_policy import contract
from doggo_policy.policy_file import PolicyFileError
from doggo_sim import cli
from doggo_sim.rig_data.bag_reader import BagData, BagError, read_bag
from doggo_sim.rig_data.gap import Recorded, replay_gap
from doggo_sim.rig_data.recorded_profile import (
    BENCH_SOURCES,
    RecordedProfile,
    strokes_from_orientation,
)
from doggo_sim.rig_data.sim_params import SimParams, load_overlay
from doggo_sim.rig_data.sim_run import Controller, policy_controller, run_sim

DEFAULT_SKIP_S = 1.0


def bench_motion(bag: BagData, source: str = "auto") -> tuple[np.ndarray, np.ndarray]:
    """(times [s], strokes (n, 3) [m]) of the bag's bench: heights, or the IMU's orientation."""
    heights = bag.get("bench_joint_states")
    use_heights = source == "heights" or (source == "auto" and heights is not None)
    if use_heights:
        if heights is None or len(heights) < 2:
            raise BagError(bag.path, f"no {contract.topic('bench_joint_states')} to replay")
        if not np.all(np.isfinite(heights.values)):
            raise BagError(bag.path, "bench heights are missing an actuator")
        return heights.t, heights.values
    imu = bag.require("bench_imu")
    return imu.t, strokes_from_orientation(imu.values)


def held_run(bag: BagData) -> bool:
    """Whether every /joint_commands of the bag is the nominal pose (a ``hold_pose`` run)."""
    cmd = bag.get("joint_commands")
    if cmd is None or len(cmd) == 0:
        return False
    return bool(np.all(np.abs(cmd.values - contract.nominal_array()) < 1e-9))


def simulate(bag: BagData, params: SimParams, controller: Controller,
             source: str = "auto") -> tuple[Any, float]:  # fmt: skip
    """The replay of ``bag`` (a Trace) and the bag time its t = 0 is at; a held run
    (:func:`held_run`) is replayed with the joints held, whatever ``controller``."""
    from doggo_sim.physics.world import DoggoWorld

    controller = None if held_run(bag) else controller
    t, strokes = bench_motion(bag, source)
    world = DoggoWorld()  # a fresh world each time: PyBullet repeats itself only from a new one
    try:
        seconds = float(t[-1] - t[0])
        trace = run_sim(world, RecordedProfile(t - t[0], strokes), params, controller, seconds)
    finally:
        world.close()
    return trace, float(t[0])


def replay_report(bag: BagData, params: SimParams, controller: Controller, skip_s: float,
                  source: str = "auto") -> dict[str, Any]:  # fmt: skip
    """The gap of one bag under ``params``."""
    trace, t0 = simulate(bag, params, controller, source)
    gap = replay_gap(Recorded.of(bag), trace, t0, skip_s)
    return {"bag": str(bag.path), "sim_params": params.as_dict(), **gap}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="replay", description=__doc__.split("\n\n")[0])
    ap.add_argument("bags", nargs="+", type=Path, help="bag directories (MCAP or sqlite3)")
    cli.add_policy(ap)
    cli.add_latency(ap)
    ap.set_defaults(latency_steps=None)
    ap.add_argument(
        "--sim-params", type=Path, help="parameter overlay (identify's sim_params.yaml)"
    )
    ap.add_argument("--skip-s", type=float, default=DEFAULT_SKIP_S, help="start-up to skip [s]")
    ap.add_argument("--bench-source", choices=BENCH_SOURCES, default="auto",
                    help="bench motion from /bench/joint_states heights or /bench/imu")  # fmt: skip
    cli.add_json(ap)
    return ap


def params_of(args: argparse.Namespace) -> SimParams:
    """The overlay file's parameters, with ``--latency-steps`` on top where given."""
    params = load_overlay(args.sim_params) if args.sim_params else SimParams()
    if args.latency_steps is not None:
        params = params.with_values(latency_steps=args.latency_steps)
    return params


def _line(r: dict[str, Any]) -> str:
    f = lambda v, s=1.0: "-" if v is None else f"{v * s:.3f}"  # noqa: E731
    return (
        f"{r['bag']}: theta_z RMS diff {f(r['tilt_rms_diff_rad'], 180 / math.pi)} deg, "
        f"corr {f(r['tilt_correlation'])}, eta_PF {f(r['eta_pf_recorded_percent'])} % recorded "
        f"vs {f(r['eta_pf_sim_percent'])} % sim, joints RMS {f(r['joint_rms_rad'])} rad, "
        f"best lag {f(r['best_lag_s'], 1e3)} ms"
    )


def main(argv: list[str] | None = None) -> int:
    """Console entry point ``replay``."""
    args = _parser().parse_args(argv)
    try:
        params = params_of(args)
        controller = policy_controller(args.policy)
        reports = [
            replay_report(read_bag(p), params, controller, args.skip_s, args.bench_source)
            for p in args.bags
        ]
    except (BagError, ValueError, OSError, PolicyFileError) as exc:
        print(f"replay: error: {exc}", file=sys.stderr)
        return 2
    for r in reports:
        print(_line(r))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"replays": reports}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
