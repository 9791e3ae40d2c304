"""The one flag convention of the offline tools (``evaluate``, ``report``, ``train``,
``emulated_rig``, ``rig_table4``, ``analyze``, ``replay``, ``identify``, ``scripts/run_main.sh``).

A flag names the quantity and its SI unit the way the nodes' ROS parameters do, with dashes:
``sim_node -p delta_deg_s:=100`` is ``--delta-deg-s 100`` everywhere else.  One spelling per knob:

=========================  =====================================================================
``--delta-deg-s``          bench tilt speed delta [deg/s] (one condition)
``--epsilon-deg``          bench tilt direction epsilon [deg] (one condition)
``--condition``            a named condition (``real10``, ``real20``; one condition)
``--conditions``           several: ``DELTA:EPS,...``, named ones, ``paper`` (Table 1's 18), ``real``
``--duration-s``           seconds of simulated (or rig) time per run
``--seed``                 disturbance / episode seed
``--latency-steps``        observation delay [control periods]
``--engine``               physics engine: ``pybullet`` (default, trained on) or ``mujoco``
``--policy``               TorchScript policy file (default: the bundled one)
``--json``                 write the tool's result JSON to this file
``--sim-params``           an ``identify`` parameter overlay (``sim_params.yaml``; sim_node's
                           ``sim_params``, train's ``env.sim_params``)
``--out-dir`` / ``--run-dir``  the directory a report / a training run writes
``--workers``, ``--ray-address``, ``--no-progress``  how runs are spread and shown
=========================  =====================================================================

Only the builders below add these flags, so the spellings, types and help texts cannot drift.
"""

from __future__ import annotations

import argparse
import functools
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import ParamSpec, TypeVar

P = ParamSpec("P")
R = TypeVar("R")


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def add_condition(ap: argparse.ArgumentParser, named: tuple[str, ...] = ()) -> None:
    """``--delta-deg-s``, ``--epsilon-deg`` and (where named conditions apply) ``--condition``."""
    ap.add_argument("--delta-deg-s", type=float, default=100.0, help="bench tilt speed [deg/s]")
    ap.add_argument("--epsilon-deg", type=float, default=90.0, help="bench tilt direction [deg]")
    if named:
        ap.add_argument(
            "--condition",
            choices=sorted(named),
            help="a named condition (sets delta, epsilon and the stroke amplitude)",
        )


def add_conditions(ap: argparse.ArgumentParser, default: str = "100:90") -> None:
    """``--conditions``: several vibration conditions."""
    ap.add_argument(
        "--conditions",
        default=default,
        help="DELTA:EPS,..., named ones (real10, real20), 'paper' (Table 1's 18) or 'real' (both)",
    )


def add_duration(ap: argparse.ArgumentParser, default: float | None, what: str) -> None:
    """``--duration-s``."""
    ap.add_argument("--duration-s", type=positive_float, default=default, help=what)


def add_seed(ap: argparse.ArgumentParser, default: int | None = 0) -> None:
    """``--seed``."""
    ap.add_argument("--seed", type=non_negative_int, default=default, help="random seed")


def add_latency(ap: argparse.ArgumentParser) -> None:
    """``--latency-steps``."""
    ap.add_argument(
        "--latency-steps",
        type=non_negative_int,
        default=0,
        help="observation delay [control periods] between sensing and the controller",
    )


def add_engine(ap: argparse.ArgumentParser) -> None:
    """``--engine``: the physics engine (checked by the tool: a one-line error, exit 2)."""
    ap.add_argument(
        "--engine", default="pybullet", help="physics engine: pybullet (default) or mujoco"
    )


def add_policy(ap: argparse.ArgumentParser) -> None:
    """``--policy``."""
    ap.add_argument("--policy", help="TorchScript policy file (default: the bundled one)")


def add_sim_params(ap: argparse.ArgumentParser, what: str = "") -> None:
    """``--sim-params``: an ``identify`` overlay file (the tool loads it with
    :func:`doggo_sim.rig_data.sim_params.load_overlay`: a bad file is one line, exit 2)."""
    ap.add_argument(
        "--sim-params",
        help="identify's sim_params.yaml (trunk mass, motor strength, delay, feet, IMU mount)"
        + (f": {what}" if what else ""),
    )


def add_json(ap: argparse.ArgumentParser, required: bool = False) -> None:
    """``--json``."""
    ap.add_argument("--json", type=Path, required=required, help="write the result JSON here")


def output_dir(text: str) -> Path:
    """argparse type: a directory the tool can write (a clear error if it cannot).  A missing
    one is created to prove it can be, then removed again: the tool makes it when it writes."""
    path = Path(text)
    missing = [p for p in (path, *path.parents) if not p.exists()]
    try:
        path.mkdir(parents=True, exist_ok=True)
        writable = os.access(path, os.W_OK)
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"cannot create {text!r}: {exc.strerror}") from None
    finally:
        for p in missing:  # deepest first
            if p.is_dir():
                p.rmdir()
    if not writable:
        raise argparse.ArgumentTypeError(f"cannot write to {text!r}")
    return path


def add_output_dir(ap: argparse.ArgumentParser, flag: str, default: Path, what: str) -> None:
    """``--out-dir`` (a report) or ``--run-dir`` (a training run): the directory a tool writes."""
    if flag not in ("--out-dir", "--run-dir"):
        raise ValueError(f"output directories are --out-dir or --run-dir, not {flag}")
    ap.add_argument(flag, type=output_dir, default=default, help=what)


def exits_2_on_bad_input(prog: str) -> Callable[[Callable[P, R]], Callable[P, R | int]]:
    """Decorate a tool's ``main``: a bad file given to it (not a policy file, a bad config, one
    that cannot be read) ends in one line on stderr and exit status 2, not a traceback."""
    from doggo_policy.policy_file import PolicyFileError
    from doggo_sim.learning.typed_config import ConfigError

    def wrap(main: Callable[P, R]) -> Callable[P, R | int]:
        @functools.wraps(main)
        def guarded(*args: P.args, **kwargs: P.kwargs) -> R | int:
            try:
                return main(*args, **kwargs)
            except (PolicyFileError, ConfigError, FileNotFoundError, IsADirectoryError) as exc:
                print(f"{prog}: error: {exc}", file=sys.stderr)
                return 2

        return guarded

    return wrap


def add_progress(ap: argparse.ArgumentParser) -> None:
    """``--no-progress``."""
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_workers(ap: argparse.ArgumentParser) -> None:
    """``--workers``, ``--ray-address``, ``--no-progress``."""
    ap.add_argument("--workers", type=int, help="parallel processes (default: all cores)")
    ap.add_argument("--ray-address", help="run on Ray at this address ('local': start one)")
    add_progress(ap)
