"""The output of evaluation runs: the ``{"sim": ..., "results": [...]}`` JSON document
(docs/evaluation.md) and the table on stdout."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

from doggo_sim.experiments.runner import RunResult


def sim_description(engine: str = "pybullet") -> dict[str, Any]:
    """What the runs were measured on: the sim's actuator, rates, model and bench amplitude
    (and the engine with its version, where it is not PyBullet)."""
    from bench_driver.profiles import DEFAULT_AMPLITUDE_M
    from doggo_sim.physics.world import SimConfig

    return {**SimConfig(engine=engine).description(), "bench_amplitude_m": DEFAULT_AMPLITUDE_M}


def results_json(results: list[RunResult], engine: str = "pybullet") -> dict[str, Any]:
    """The JSON document of a list of results (rows drop the keys that do not apply)."""
    rows = []
    for r in results:
        d = asdict(r)
        for k in ("series", "condition", "amplitude_m"):
            if d.get(k) is None:
                d.pop(k, None)
        rows.append(d)
    return {"sim": sim_description(engine), "results": rows}


def format_table(results: list[RunResult]) -> str:
    """Human-readable table."""
    head = f"{'delta':>6} {'eps':>5} {'group':<6} {'tilt[deg]':>9} {'eta_PF[%]':>9} {'eta_CG[%]':>9} fell"
    lines = [head, "-" * len(head)]
    fmt = lambda v: f"{v:9.2f}" if v is not None else f"{'-':>9}"  # noqa: E731
    for r in results:
        lines.append(
            f"{r.delta_deg_s:6.0f} {r.epsilon_deg:5.0f} {r.group:<6} {r.mean_tilt_deg:9.3f} "
            f"{fmt(r.eta_pf)} {fmt(r.eta_cg)} {'yes' if r.fell else 'no'}"
            + (
                f" (at {r.fell_at_s:.2f} s, bench {r.bench_tilt_at_fall_deg:.1f} deg)"
                if r.fell and r.fell_at_s is not None and r.bench_tilt_at_fall_deg is not None
                else ""
            )
        )
    return "\n".join(lines)


def write_json(
    path: Path, results: list[RunResult], engine: str, sim_params: str | None = None
) -> None:
    """Write :func:`results_json` to ``path`` (its folder made); with ``sim_params`` (an
    ``identify`` overlay file), its trunk mass and the whole overlay go into ``"sim"``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = results_json(results, engine)
    doc["sim"] = with_overlay(doc["sim"], sim_params)
    path.write_text(json.dumps(doc, indent=1))


def with_overlay(sim: dict[str, Any], sim_params: str | None) -> dict[str, Any]:
    """A ``"sim"`` block with an ``identify`` overlay file's trunk mass and the whole overlay
    (``sim_params``: the file and its values); as it was without one."""
    if not sim_params:
        return sim
    from doggo_sim.rig_data.sim_params import load_overlay, overlay_record

    overlay = load_overlay(sim_params)
    return {**sim, "trunk_mass_kg": overlay.trunk_mass_kg,
            "sim_params": overlay_record(sim_params, overlay)}  # fmt: skip
