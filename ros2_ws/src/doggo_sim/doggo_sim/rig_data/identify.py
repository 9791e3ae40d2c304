"""``identify BAG [BAG ...]``: fit the sim's physical parameters to recordings with CMA-ES.

Minimises the replay gap (:func:`doggo_sim.rig_data.gap.gap_cost`: theta_z RMS difference plus
joint position RMS difference, mean over the bags) over the parameters of ``--fit`` within
physical bounds (:data:`BOUNDS`), with ``cma`` (the observation delay an integer variable),
``--restarts`` times from different starts.  Writes ``sim_params.yaml`` (the best restart's
values; ``replay`` and ``evaluate`` take it with ``--sim-params``) and ``identify.json`` (each
restart's values, their spread, and the gap before and after on the fitted bags and on the
``--held-out`` ones) into ``--out-dir``.

A bench recording tells the trunk mass from the motor strength only through their ratio
(docs/rig.md), so measure what can be measured and fit the rest: ``--sim-params MEASURED.yaml``
holds the values that stay fixed (the trunk weighed on a scale, for example) and is the start
and the base of the fit; ``--fit motor_strength,...`` then finds the strength itself.
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from doggo_policy.policy_file import PolicyFileError
from doggo_sim import cli
from doggo_sim.rig_data.bag_reader import BagData, BagError, read_bag
from doggo_sim.rig_data.gap import Recorded, gap_cost, replay_gap
from doggo_sim.rig_data.replay import simulate
from doggo_sim.rig_data.sim_params import SimParams, load_overlay, save_sim_params
from doggo_sim.rig_data.sim_run import Controller, policy_controller

#: Physical bounds of each fitted parameter (SI): the randomisation ranges of the training
#: config widened (mass, strength, feet), the env's delays, a mount error of +-3 deg.
BOUNDS: dict[str, tuple[float, float]] = {
    "trunk_mass_kg": (3.0, 6.0),
    "motor_strength": (0.7, 1.3),
    "latency_steps": (0.0, 7.0),
    "foot_stiffness_scale": (0.5, 2.0),
    "imu_mount_roll_rad": (-0.0524, 0.0524),
    "imu_mount_pitch_rad": (-0.0524, 0.0524),
    # Coulomb friction at the link: up to 0.2 N·m, the torque of about 2.7 A of motor current
    # (8.27 / KV 340 x 3:1), several times what a belt-driven outrunner loses unloaded.
    "joint_friction_nm": (0.0, 0.2),
}
#: Fitted by default: all but the motor strength, which a bench recording cannot tell from the
#: trunk mass (the dynamics go as mass / strength; docs/rig.md), so the mass stands for both.
DEFAULT_FIT = tuple(n for n in BOUNDS if n != "motor_strength")
SKIP_S = 0.5


class Objective:
    """Mean replay gap of ``bags`` for a vector of the fitted parameters."""

    def __init__(self, bags: list[BagData], names: tuple[str, ...], base: SimParams,
                 controller: Controller, skip_s: float) -> None:  # fmt: skip
        self.records = [(b, Recorded.of(b)) for b in bags]
        self.names, self.base, self.controller, self.skip_s = names, base, controller, skip_s
        self.counter = [0]  #: replays so far, shared with the objectives of :meth:`at`

    @property
    def evaluations(self) -> int:
        return self.counter[0]

    def at(self, base: SimParams, names: tuple[str, ...] | None = None) -> Objective:
        """The same bags and counter around other fixed parameters (and fitted names)."""
        o = copy.copy(self)
        o.base, o.names = base, self.names if names is None else names
        return o

    def params(self, x: np.ndarray) -> SimParams:
        return self.base.with_values(**dict(zip(self.names, map(float, x), strict=True)))

    def gaps(self, params: SimParams) -> list[dict[str, Any]]:
        out = []
        for bag, rec in self.records:
            trace, t0 = simulate(bag, params, self.controller)
            out.append(replay_gap(rec, trace, t0, self.skip_s))
        return out

    def __call__(self, x: np.ndarray) -> float:
        self.counter[0] += 1
        return float(np.mean([gap_cost(g) for g in self.gaps(self.params(x))]))


def _bounds(names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    return np.array([BOUNDS[n][0] for n in names]), np.array([BOUNDS[n][1] for n in names])


def cma_fit(obj: Objective, x0: np.ndarray, seed: int, max_evals: int) -> tuple[np.ndarray, float]:
    """One CMA-ES run (``cma``, within :data:`BOUNDS`) from ``x0``; the best point and cost."""
    import cma

    if len(obj.names) == 1:  # CMA-ES needs two dimensions: a 1-D search is bounded Brent
        from scipy.optimize import minimize_scalar

        v_lo, v_hi = BOUNDS[obj.names[0]]
        r = minimize_scalar(lambda v: obj(np.array([v])), bounds=(v_lo, v_hi), method="bounded",
                            options={"maxiter": max_evals, "xatol": 1e-3 * (v_hi - v_lo)})  # fmt: skip
        return np.array([r.x]), float(r.fun)
    lo, hi = _bounds(obj.names)
    opts: dict[str, Any] = {"bounds": [lo.tolist(), hi.tolist()],
                            "CMA_stds": ((hi - lo) * 0.3).tolist(), "seed": seed + 1,
                            "maxfevals": max_evals, "verbose": -9, "tolfun": 1e-6}  # fmt: skip
    es = cma.CMAEvolutionStrategy(np.clip(x0, lo, hi).tolist(), 1.0, opts)
    es.optimize(obj)
    return np.asarray(es.result.xbest, dtype=float), float(es.result.fbest)


def delay_candidates(obj: Objective, base: SimParams, count: int) -> tuple[list[int], dict]:
    """Replay every delay in its bounds at ``base``; the ``count`` best delays and all costs.

    The delay is an integer: a scan of its 8 values, then a continuous fit at each candidate,
    is more reliable than a rounded coordinate of the search.
    """
    lo, hi = (int(v) for v in BOUNDS["latency_steps"])
    scan = obj.at(base, ("latency_steps",))
    costs = {d: scan(np.array([float(d)])) for d in range(lo, hi + 1)}
    return sorted(costs, key=costs.__getitem__)[:count], costs


def starts(names: tuple[str, ...], base: SimParams, restarts: int, seed: int) -> list[np.ndarray]:
    """The first restart from ``base`` (clipped into the bounds), the others drawn uniformly."""
    rng = np.random.default_rng(seed)
    lo, hi = _bounds(names)
    first = np.clip([float(getattr(base, n)) for n in names], lo, hi)
    return [first] + [rng.uniform(lo, hi) for _ in range(restarts - 1)]


def spread(names: tuple[str, ...], runs: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Mean, standard deviation, min and max of each parameter over the restarts."""
    out = {}
    for n in names:
        v = np.array([r["params"][n] for r in runs], dtype=float)
        out[n] = {"mean": float(v.mean()), "std": float(v.std()), "min": float(v.min()),
                  "max": float(v.max())}  # fmt: skip
    return out


def _restart(obj: Objective, x0: np.ndarray, delays: Sequence[int | None], seed: int,
             max_evals: int) -> dict[str, Any]:  # fmt: skip
    """The best of a continuous fit from ``x0`` at each candidate delay."""
    best: dict[str, Any] | None = None
    for d in delays:
        o = obj if d is None else obj.at(obj.base.with_values(latency_steps=d))
        if o.names:
            x, cost = cma_fit(o, x0, seed, max_evals)
        else:
            x, cost = np.zeros(0), o(np.zeros(0))
        if best is None or cost < best["cost"]:
            best = {"params": o.params(x).as_dict(), "cost": cost}
    assert best is not None
    return best


def identify(bags: list[BagData], names: tuple[str, ...], controller: Controller, *,
             base: SimParams | None = None, restarts: int = 3, max_evals: int = 100,
             seed: int = 0, skip_s: float = SKIP_S, delays: int = 3) -> dict[str, Any]:  # fmt: skip
    """Fit ``names`` to ``bags``: every restart, the spread, the best parameters.

    With ``latency_steps`` among ``names``: the ``delays`` best delays of a scan at ``base``,
    then a fit of the other parameters at each (``max_evals`` replays each).
    """
    unknown = [n for n in names if n not in BOUNDS]
    if unknown or not names:
        raise ValueError(f"--fit: unknown parameters {unknown}; fittable: {list(BOUNDS)}")
    base = base or SimParams()
    continuous = tuple(n for n in names if n != "latency_steps")
    obj = Objective(bags, continuous, base, controller, skip_s)
    candidates: Sequence[int | None] = [None]
    scan: dict[int, float] = {}
    if "latency_steps" in names:
        candidates, scan = delay_candidates(obj, base, delays)
    runs = [_restart(obj, x0, candidates, seed + i, max_evals)
            for i, x0 in enumerate(starts(continuous, base, restarts, seed))]  # fmt: skip
    best = min(runs, key=lambda r: r["cost"])
    return {
        "fitted": list(names),
        "bounds": {n: list(BOUNDS[n]) for n in names},
        "delay_scan": {str(d): c for d, c in scan.items()},
        "delay_candidates": [d for d in candidates if d is not None],
        "restarts": runs,
        "spread": spread(names, runs),
        "best": best["params"],
        "evaluations": obj.evaluations,
    }


def gap_table(bags: list[BagData], params: SimParams, controller: Controller,
              skip_s: float) -> list[dict[str, Any]]:  # fmt: skip
    """The gap of each bag under ``params``, with its bag and cost."""
    obj = Objective(bags, (), params, controller, skip_s)
    return [{"bag": str(b.path), "cost": gap_cost(g), **g}
            for b, g in zip(bags, obj.gaps(params), strict=True)]  # fmt: skip


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="identify", description=__doc__.split("\n\n")[0])
    ap.add_argument("bags", nargs="+", type=Path, help="bags to fit (MCAP or sqlite3)")
    ap.add_argument("--held-out", type=Path, nargs="*", default=[], help="bags to check, not fit")
    ap.add_argument("--fit", default=",".join(DEFAULT_FIT), help=f"some of {','.join(BOUNDS)}")
    ap.add_argument("--restarts", type=int, default=3, help="CMA-ES runs from different starts")
    ap.add_argument("--max-evals", type=int, default=100, help="replays per fit")
    ap.add_argument("--delays", type=int, default=3, help="delays of the scan fitted at")
    ap.add_argument("--skip-s", type=float, default=SKIP_S, help="start of each replay to skip [s]")
    ap.add_argument(
        "--sim-params",
        type=Path,
        help="measured values (a sim_params.yaml) held fixed and used as the fit's start",
    )
    cli.add_policy(ap)
    cli.add_seed(ap)
    cli.add_output_dir(ap, "--out-dir", Path("identified"), "sim_params.yaml and identify.json")
    return ap


def run(args: argparse.Namespace) -> dict[str, Any]:
    """The identification document of the flags (BagError / ValueError on bad input)."""
    names = tuple(n.strip() for n in args.fit.split(",") if n.strip())
    controller = policy_controller(args.policy)
    base = SimParams() if args.sim_params is None else load_overlay(args.sim_params)
    fit_bags = [read_bag(p) for p in args.bags]
    held = [read_bag(p) for p in args.held_out]
    doc = identify(fit_bags, names, controller, base=base, restarts=args.restarts,
                   max_evals=args.max_evals, seed=args.seed, skip_s=args.skip_s,
                   delays=args.delays)  # fmt: skip
    best = SimParams().with_values(**doc["best"])
    doc["measured"] = None if args.sim_params is None else str(args.sim_params)
    for label, bags in (("fitted", fit_bags), ("held_out", held)):
        doc[f"gap_before_{label}"] = gap_table(bags, base, controller, args.skip_s)
        doc[f"gap_after_{label}"] = gap_table(bags, best, controller, args.skip_s)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    save_sim_params(best, args.out_dir / "sim_params.yaml",
                    f"identify: fitted {', '.join(names)} to {', '.join(map(str, args.bags))}")  # fmt: skip
    (args.out_dir / "identify.json").write_text(json.dumps(doc, indent=1))
    return doc


def main(argv: list[str] | None = None) -> int:
    """Console entry point ``identify``."""
    args = _parser().parse_args(argv)
    try:
        doc = run(args)
    except (BagError, ValueError, OSError, PolicyFileError) as exc:
        print(f"identify: error: {exc}", file=sys.stderr)
        return 2
    for n, s in doc["spread"].items():
        print(
            f"{n}: {doc['best'][n]:.4g} (restarts {s['min']:.4g}-{s['max']:.4g}, sd {s['std']:.2g})"
        )
    for label in ("fitted", "held_out"):
        for b, a in zip(doc[f"gap_before_{label}"], doc[f"gap_after_{label}"], strict=True):
            print(f"{label} {b['bag']}: gap {b['cost']:.5f} -> {a['cost']:.5f} rad")
    print(f"wrote {args.out_dir / 'sim_params.yaml'}, {args.out_dir / 'identify.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
