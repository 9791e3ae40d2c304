"""Every run of the report, by experiment, and the experiments' fixed settings."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from doggo_sim.experiments.conditions import NAMED_CONDITIONS, PAPER_CONDITIONS, PAPER_EPSILONS
from doggo_sim.experiments.runner import GROUPS, RunSpec

TABLE4_GROUPS = ("PF", "CG", "EG", "LEVEL")
CONTROLLED = ("EG", "REF19", "LEVEL")
#: The groups of the sim-to-sim table (``report --compare-engine``).
SIM_TO_SIM_GROUPS = ("EG", "LEVEL")
#: The conditions of Tables 1-3 and of Fig. 10 in a ``--quick`` report.
QUICK_CONDITIONS = ((100.0, 90.0), (50.0, 45.0))
QUICK_ROBUST_CONDITIONS = ((100.0, 90.0),)
#: Fig. 10: trunk mass and observed velocity / torque scaling against the baseline robot.
ROBUST_VARIANTS: tuple[tuple[str, dict[str, float]], ...] = (
    ("baseline", {}),
    ("m=3 kg", {"trunk_mass_kg": 3.0}),
    ("m=5 kg", {"trunk_mass_kg": 5.0}),
    ("e_v=0.5", {"velocity_scale": 0.5}),
    ("e_v=2", {"velocity_scale": 2.0}),
    ("e_t=0.5", {"torque_scale": 0.5}),
    ("e_t=2", {"torque_scale": 2.0}),
)
RAMP_RATES = (1.0, 5.0)
RAMP_LIMIT_DEG = 45.0
SMALL_TILT_EDGES = (0.0, 0.5, 1.0, 1.5, 3.0, 6.0, math.inf)


#: Builds one run at a condition: ``spec(delta_deg_s, epsilon_deg, group, seconds, **RunSpec)``.
_Spec = Callable[..., RunSpec]


def _ramp_runs(spec: _Spec, seconds: float, quick: bool) -> list[RunSpec]:
    """The ramp experiment: each rate up to the limit and 10 s on (``--quick``: at most
    ``seconds``), for CG and the controlled groups."""
    runs = []
    for rate in RAMP_RATES:
        secs = RAMP_LIMIT_DEG / rate + 10.0
        secs = min(secs, seconds) if quick else secs
        runs += [
            spec(100.0, 90.0, g, secs, disturbance="ramp", ramp_rate_deg_s=rate, record_series=True)
            for g in ("CG", *CONTROLLED)
        ]
    return runs


def _real_runs(spec: _Spec, seconds: float, quick: bool) -> list[RunSpec]:
    """Table 4's named real-robot conditions, two bench periods each (``--quick``: 5 s)."""
    return [
        spec(
            c.delta_deg_s,
            c.epsilon_deg,
            g,
            min(seconds, 5.0) if quick else 2 * 360.0 / c.delta_deg_s,
            amplitude_m=c.amplitude_m,
            condition=c.name,
        )
        for c in NAMED_CONDITIONS.values()
        for g in TABLE4_GROUPS
    ]


def plan(
    seconds: float,
    seed: int,
    policy: str | None,
    quick: bool,
    ref19_model: str | None = None,
    latency_steps: int = 0,
    engine: str = "pybullet",
    sim_params: str | None = None,
) -> dict[str, list[RunSpec]]:
    """Every run of the report, by experiment (every controller sees its observations
    ``latency_steps`` control periods late; LEVEL uses the gains tuned for that delay).

    ``sim_params`` (an ``identify`` overlay file) is every run's plant: its trunk mass (Fig.
    10's mass variants replace it), motor strength, feet, IMU mount and delay (which replaces
    ``latency_steps``)."""
    conds = list(QUICK_CONDITIONS) if quick else list(PAPER_CONDITIONS)
    robust_conds = QUICK_ROBUST_CONDITIONS if quick else [(100.0, e) for e in PAPER_EPSILONS]
    plant: dict[str, Any] = {"latency_steps": latency_steps}
    if sim_params is not None:
        from doggo_sim.rig_data.sim_params import load_overlay

        overlay = load_overlay(sim_params)
        plant = {"latency_steps": overlay.latency_steps, "sim_params": sim_params,
                 "trunk_mass_kg": overlay.trunk_mass_kg}  # fmt: skip

    def spec(d: float, e: float, g: str, secs: float, **kw: Any) -> RunSpec:
        return RunSpec(
            d,
            e,
            g,
            seed,
            secs,
            policy=policy if g == "EG" else None,
            ref19_model=ref19_model if g == "REF19" else None,
            engine=engine,
            **(plant | kw),
        )

    return {
        "table": [spec(d, e, g, seconds, record_series=True) for d, e in conds for g in GROUPS],
        "robust": [
            spec(d, e, g, seconds, **kw)
            for _, kw in ROBUST_VARIANTS
            if kw
            for d, e in robust_conds
            for g in CONTROLLED
        ],
        "ramp": _ramp_runs(spec, seconds, quick),
        "random": [
            spec(100.0, 90.0, g, seconds, disturbance="random", record_series=True) for g in GROUPS
        ],
        "real": _real_runs(spec, seconds, quick),
    }


def compare_runs(exps: dict[str, list[RunSpec]], engine: str) -> list[RunSpec]:
    """The sim-to-sim runs: every EG and LEVEL run of Tables 1-3 and of Table 4 again on
    ``engine`` (same seed, duration, delay and plant; no series)."""
    return [
        replace(s, engine=engine, record_series=False)
        for name in ("table", "real")
        for s in exps[name]
        if s.group in SIM_TO_SIM_GROUPS
    ]


def robust_name(s: RunSpec) -> str:
    """The Fig. 10 variant a run belongs to."""
    for name, kw in ROBUST_VARIANTS:
        if kw and all(getattr(s, k) == v for k, v in kw.items()):
            return name
    return "baseline"
