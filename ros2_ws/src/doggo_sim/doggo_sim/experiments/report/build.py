"""The report's orchestration: plan the runs, run them in one batch, write the tables, the
figures, ``report.json``, ``runs.json`` and ``summary.md``; and the ``report`` command."""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

from doggo_sim import cli
from doggo_sim.experiments.report import figures
from doggo_sim.experiments.report.aggregate import (
    by_condition,
    group_means,
    robust_conditions,
    robustness,
    small_tilt_bins,
)
from doggo_sim.experiments.report.plan import compare_runs, plan
from doggo_sim.experiments.report.sim_to_sim import sim_to_sim_table
from doggo_sim.experiments.report.summary import write_summary
from doggo_sim.experiments.report.table_io import clean
from doggo_sim.experiments.report.tables import (
    boundary_table,
    eta_tables,
    load_rig_table4,
    robustness_table,
    small_tilts_table,
    table1,
    table4,
    table5,
)
from doggo_sim.experiments.report.verdicts import verdicts
from doggo_sim.experiments.results_io import results_json, sim_description, with_overlay
from doggo_sim.experiments.runner import RunResult, RunSpec, add_eta_cg, run_specs

#: The tables (each as .csv, .json, .md) and figures a report folder holds.
TABLE_FILES = (
    "table1_mean_tilts",
    "table2_eta_EG",
    "table3_eta_REF19",
    "table2L_eta_LEVEL",
    "table4_real",
    "table5_random",
    "fig10_robustness",
    "boundary",
    "small_tilts",
)
#: The table ``--compare-engine`` adds.
SIM_TO_SIM_FILE = "sim_to_sim"
FIGURE_FILES = (
    "fig6_timeseries.png",
    "fig7_tilt_vs_bench.png",
    "fig8_9_eta_distributions.png",
    "fig10_robustness.png",
    "fig11_12_ramp.png",
    "fig19_random.png",
    "small_tilts.png",
)
#: Long runs first so that the pool ends together.
RUN_ORDER = ("ramp", "real", "compare", "table", "robust", "random")
MAX_LATENCY_STEPS = 7

Runs = dict[str, list[RunResult]]


def run_all(
    exps: dict[str, list[RunSpec]], workers: int | None, progress: bool, ray_address: str | None
) -> tuple[Runs, list[RunSpec], list[RunResult]]:
    """Every planned run in one batch: results by experiment (eta_CG filled), and the batch."""
    order = [(name, i) for name in RUN_ORDER if name in exps for i in range(len(exps[name]))]
    flat = [exps[name][i] for name, i in order]
    results = run_specs(flat, workers, progress, ray_address)
    by: Runs = {k: [None] * len(v) for k, v in exps.items()}  # type: ignore[list-item]  # all set below
    for (name, i), r in zip(order, results, strict=True):
        by[name][i] = r
    for name in ("table", "random", "real"):
        add_eta_cg(by[name])
    # CG for the robustness runs: the Table 1 CG run of the same condition (unchanged robot).
    add_eta_cg([r for r in by["table"] if r.group == "CG"] + by["robust"])
    return by, flat, results


def write_tables(
    out: Path,
    exps: dict[str, list[RunSpec]],
    by: Runs,
    rig: list[dict[str, Any]] | None,
    engines: tuple[str, str] | None = None,
    latency_steps: int = 0,
) -> tuple[list[str], dict[str, Any]]:
    """Every table; their markdown (in summary order) and the data report.json holds.
    ``engines``: the runs' engine and ``--compare-engine``'s, for the sim-to-sim table."""
    tab, conds = by_condition(by["table"])
    robust = robustness(tab, exps["robust"], by["robust"])
    md = [table1(out, tab, conds), *eta_tables(out, tab, conds)]
    md.append(robustness_table(out, robust, robust_conditions(by["robust"])))
    boundary_md, boundary = boundary_table(out, exps["ramp"], by["ramp"])
    md += [boundary_md, table5(out, by["random"])]
    t4_md, t4_rows = table4(out, by["real"], rig)
    small = small_tilt_bins(tab)
    md += [t4_md, small_tilts_table(out, small)]
    gm = group_means(tab, conds)
    data = {
        "table4": t4_rows,
        "group_means": gm,
        "robustness": robust,
        "boundary": boundary,
        "small_tilts": small,
        "verdicts": verdicts(tab, conds, gm, robust, boundary, by["random"]),
    }
    if engines:
        s2s_md, data["sim_to_sim"] = sim_to_sim_table(
            out, by["table"] + by["real"], by["compare"], engines, latency_steps
        )
        md.append(s2s_md)
    return md, data


def draw_figures(out: Path, exps: dict[str, list[RunSpec]], by: Runs, data: dict[str, Any]) -> None:
    """Every figure (PNG)."""
    tab, conds = by_condition(by["table"])
    figures.fig6(out, tab, (100.0, 90.0) if (100.0, 90.0) in conds else conds[0])
    figures.fig7(out, tab)
    figures.fig8_9(out, tab, conds)
    figures.fig10(out, data["robustness"])
    figures.fig_ramp(out, by["ramp"], exps["ramp"])
    figures.fig_random(out, by["random"])
    figures.fig_small(out, data["small_tilts"])


def results_ref19(specs: list[RunSpec]) -> str | None:
    """The REF19 model file the runs used."""
    from doggo_sim.experiments.posture_q import default_model_path

    paths = {s.ref19_model for s in specs if s.group == "REF19"}
    paths.discard(None)
    return next(iter(paths)) if paths else str(default_model_path())


def build(
    out: Path,
    seconds: float = 30.0,
    policy: str | None = None,
    quick: bool = False,
    seed: int = 0,
    workers: int | None = None,
    ray_address: str | None = None,
    progress: bool = True,
    ref19_model: str | None = None,
    rig_table4: list[dict[str, Any]] | None = None,
    latency_steps: int = 0,
    engine: str = "pybullet",
    sim_params: str | None = None,
    compare_engine: str | None = None,
) -> dict[str, Any]:
    """Run every experiment and write the report folder; returns the report.json document.
    ``sim_params``: an ``identify`` overlay file, every run's plant (:func:`.plan.plan`);
    ``compare_engine``: the EG and LEVEL runs of Tables 1-4 on that engine as well, and the
    ``sim_to_sim`` table (:mod:`.sim_to_sim`)."""
    out.mkdir(parents=True, exist_ok=True)
    if sim_params:
        from doggo_sim.rig_data.sim_params import load_overlay

        latency_steps = load_overlay(sim_params).latency_steps
    t0 = time.perf_counter()
    exps = plan(seconds, seed, policy, quick, ref19_model, latency_steps, engine, sim_params)
    if compare_engine:
        exps["compare"] = compare_runs(exps, compare_engine)
    by, flat, results = run_all(exps, workers, progress, ray_address)
    wall = time.perf_counter() - t0
    engines = (engine, compare_engine) if compare_engine else None
    md_parts, data = write_tables(out, exps, by, rig_table4, engines, latency_steps)
    draw_figures(out, exps, by, data)
    settings = {"seconds": seconds, "seed": seed, "quick": quick, "policy": policy}
    settings |= {"ref19_model": results_ref19(flat), "latency_steps": latency_steps}
    settings |= {"workers": workers, "ray_address": ray_address, "runs": len(flat)}
    if engine != "pybullet":  # the default's settings stay as they were before --engine
        settings["engine"] = engine
    if sim_params:  # as engine: no new key without an overlay
        settings["sim_params"] = sim_params
    sim = with_overlay(sim_description(engine), sim_params)
    compare_sim: dict[str, Any] = {}  # as engine: no new key without --compare-engine
    if compare_engine:
        settings["compare_engine"] = compare_engine
        compare_sim["compare_sim"] = with_overlay(sim_description(compare_engine), sim_params)
    doc = {"settings": {**settings, "wall_s": wall}, "sim": sim, **compare_sim, **data}
    (out / "report.json").write_text(json.dumps(doc, indent=1, default=clean))
    runs: dict[str, Any] = {"specs": [asdict(s) for s in flat]}
    runs |= results_json([replace(r, series=None) for r in results], engine)
    runs["sim"] = sim
    runs |= compare_sim
    (out / "runs.json").write_text(json.dumps(runs, indent=1))
    write_summary(out, doc, md_parts)
    return doc


#: ``report --help``'s description (the package docstring of :mod:`doggo_sim.experiments.report`
#: lists every table and figure).
DESCRIPTION = (
    "The paper's simulation experiments, reproduced for PF, CG, EG, REF19 and LEVEL, in one "
    "folder: Tables 1-5, Figures 6-12 and summary.md."
)


def parser() -> argparse.ArgumentParser:
    """The ``report`` command's flags (:mod:`doggo_sim.cli`'s convention)."""
    ap = argparse.ArgumentParser(prog="report", description=DESCRIPTION)
    cli.add_output_dir(ap, "--out-dir", Path("reports/latest"), "the report folder")
    cli.add_duration(ap, None, "seconds of simulated time per run (default 30, --quick 5)")
    cli.add_policy(ap)
    ap.add_argument("--quick", action="store_true", help="small subset for smoke tests")
    cli.add_seed(ap)
    cli.add_workers(ap)
    cli.add_latency(ap)
    cli.add_engine(ap)
    ap.add_argument(
        "--compare-engine",
        metavar="ENGINE",
        help="the other engine: EG and LEVEL at Table 1's and 4's conditions on it as well, "
        "and the sim_to_sim table",
    )
    cli.add_sim_params(ap, "every run's plant (its delay replaces --latency-steps)")
    ap.add_argument("--ref19-model", help="REF19 model file (default: trained once, cached)")
    ap.add_argument(
        "--rig-table4", type=Path, help="rig_table4's JSON: Table 4 on the emulated rig as well"
    )
    return ap


def _check_compare_engine(name: str) -> None:
    """``--compare-engine``'s value checked as ``--engine``'s is (ValueError naming the flag)."""
    from doggo_sim.physics.engine import check_engine

    try:
        check_engine(name)
    except ValueError as exc:
        raise ValueError(f"--compare-engine: {exc}") from None


def main(argv: list[str] | None = None) -> int:
    """Console entry point ``report``."""
    ap = parser()
    args = ap.parse_args(argv)
    if args.compare_engine is not None and args.compare_engine == args.engine:
        ap.error(f"--compare-engine {args.compare_engine} is the --engine: name the other engine")
    seconds = args.duration_s if args.duration_s is not None else (5.0 if args.quick else 30.0)
    try:
        from doggo_policy.policy_file import PolicyFileError, bundled_policy_path, load_policy

        policy = args.policy or str(bundled_policy_path())
        try:
            load_policy(policy)
        except PolicyFileError as exc:
            raise ValueError(f"{exc} (pass --policy PATH)") from None
        rig = load_rig_table4(args.rig_table4) if args.rig_table4 else None
        if args.latency_steps > MAX_LATENCY_STEPS:
            raise ValueError(f"--latency-steps must be in [0, {MAX_LATENCY_STEPS}]")
        from doggo_sim.physics.engine import check_engine
        from doggo_sim.rig_data.sim_params import load_overlay

        check_engine(args.engine)
        if args.compare_engine is not None:
            _check_compare_engine(args.compare_engine)
        if args.sim_params:
            load_overlay(args.sim_params)
    except ValueError as exc:
        print(f"report: error: {exc}", file=sys.stderr)
        return 2
    doc = build(args.out_dir, seconds, policy, args.quick, args.seed, args.workers,
                args.ray_address, not args.no_progress, args.ref19_model, rig,
                args.latency_steps, args.engine, args.sim_params,
                args.compare_engine)  # fmt: skip
    print((args.out_dir / "summary.md").read_text().split("## Group means")[0])
    s = doc["settings"]
    print(f"report written to {args.out_dir} ({s['runs']} runs, {s['wall_s']:.0f} s)")
    return 0
