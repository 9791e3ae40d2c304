"""A sweep's runs (:class:`SweepRun`, what ``sweep`` returns) and their figures: per run from
its ``eval.csv``, per config over seeds (rliable's interquartile mean with a 95 %
stratified-bootstrap confidence interval, the median and the worst seed), written as
``sweep.json``, ``sweep.md`` and ``curves.png``."""

from __future__ import annotations

import csv
import json
import math
import statistics
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

BOOTSTRAP_REPS = 2000  #: rliable's bootstrap resamples (its default 50,000 is for many tasks)


@dataclass(frozen=True)
class SweepRun:
    """One training of a sweep and how it ended."""

    config: str
    seed: int
    run_dir: str
    returncode: int | None = None
    wall_s: float | None = None
    log_tail: str = ""

    @property
    def died(self) -> bool:
        """The training did not exit 0 (or never ran)."""
        return self.returncode != 0


def read_curve(run_dir: Path) -> list[dict[str, float]]:
    """``eval.csv`` as rows of floats (empty where the run wrote none), one row per step.

    A run's final evaluation repeats its last periodic one's step: the final row is kept.  A
    run continued with ``train --resume`` goes on from its last checkpoint in a new process
    whose wall clock starts again from zero (or whose steps go back): the stopped process's
    rows from the continued run's first step on (actors the checkpoint no longer holds) are
    dropped, and the continued rows' ``wall_s`` counts on from the last row kept."""
    path = run_dir / "eval.csv"
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        rows = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]
    curve: list[dict[str, float]] = []
    offset, last = 0.0, None
    for row in rows:
        if last is not None and (row["wall_s"] < last["wall_s"] or row["steps"] < last["steps"]):
            curve = [r for r in curve if r["steps"] < row["steps"]]
            offset = curve[-1]["wall_s"] if curve else 0.0
        last = row
        row = {**row, "wall_s": row["wall_s"] + offset}
        if curve and curve[-1]["steps"] == row["steps"]:
            curve[-1] = row
        else:
            curve.append(row)
    return curve


def first_at(curve: list[dict[str, float]], bar: float) -> tuple[float, float]:
    """(steps, wall seconds) of the first fall-free evaluation with eta_PF >= bar (inf: none)."""
    for row in curve:
        if row["falls"] == 0 and row["eta_pf"] >= bar:
            return row["steps"], row["wall_s"]
    return math.inf, math.inf


def level_eta(config: str) -> float:
    """LEVEL's eta_PF [%] in the config's own periodic evaluation (condition, length, delay,
    episode seeds of its seed 0 run): the "as good as the model-based controller" bar."""
    from doggo_sim.control.level import LevelController, level_gains_for
    from doggo_sim.learning.selection import controller_eta
    from doggo_sim.learning.train_config import load_config
    from doggo_sim.learning.typed_config import ConfigError

    try:
        cfg = load_config(Path(config))
    except ConfigError:  # its runs died on it: they say why
        return math.nan
    level = LevelController(level_gains_for(cfg.eval.latency_steps))
    eta = controller_eta(level, cfg, seed=cfg.seed)["eta_pf"]
    return math.nan if eta is None else float(eta)


def run_figures(run: SweepRun, bar: float, level: float) -> dict[str, Any]:
    """One run's row: how it ended, its time bars and its final and best eta_PF."""
    curve = read_curve(Path(run.run_dir))
    etas = [r["eta_pf"] for r in curve if not math.isnan(r["eta_pf"])]
    bar_steps, bar_s = first_at(curve, bar)
    level_steps, level_s = first_at(curve, level)
    return {
        **asdict(run),
        "died": run.died,
        "steps": curve[-1]["steps"] if curve else 0.0,
        "final_eta_pf": etas[-1] if etas else math.nan,
        "best_eta_pf": max(etas) if etas else math.nan,
        "steps_to_bar": bar_steps,
        "wall_s_to_bar": bar_s,
        "steps_to_level": level_steps,
        "wall_s_to_level": level_s,
        "curve": [(r["steps"], r["eta_pf"]) for r in curve],
    }


def interval(values: list[float]) -> dict[str, Any]:
    """IQM and its 95 % bootstrap CI (rliable), median and worst of finite values."""
    from rliable import library as rly
    from rliable import metrics

    finite = np.array([v for v in values if math.isfinite(v)], dtype=float)
    out = {"n": len(values), "n_finite": int(finite.size), "median": math.nan, "worst": math.nan}
    if finite.size == 0:
        return out | {"iqm": math.nan, "ci95": [math.nan, math.nan]}
    scores = {"x": finite.reshape(-1, 1)}
    point, ci = rly.get_interval_estimates(
        scores,
        lambda x: np.array([metrics.aggregate_iqm(x)]),
        reps=BOOTSTRAP_REPS,
        random_state=np.random.RandomState(0),
    )
    out.update(median=statistics.median(values), worst=min(finite.tolist()))
    return out | {"iqm": float(point["x"][0]), "ci95": [float(ci["x"][0, 0]), float(ci["x"][1, 0])]}


def config_figures(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Over one config's seeds (a dead run counts as not reaching a bar)."""
    live = [r for r in rows if not r["died"]]
    out: dict[str, Any] = {"seeds": len(rows), "died": len(rows) - len(live)}
    for key in ("final_eta_pf", "best_eta_pf"):
        out[key] = interval([r[key] for r in live])
    for key in ("steps_to_bar", "steps_to_level"):
        vals = [r[key] for r in rows]
        out[key] = {
            "median": statistics.median(vals),
            "worst": max(vals),
            "reached": sum(math.isfinite(v) for v in vals),
        }
    return out


def write_report(runs: list[SweepRun], root: Path, bar: float) -> dict[str, Any]:
    """sweep.json, sweep.md and curves.png under ``root``; returns the JSON document."""
    levels = {c: level_eta(c) for c in dict.fromkeys(r.config for r in runs)}
    rows = [run_figures(r, bar, levels[r.config]) for r in runs]
    by_config = {c: config_figures([r for r in rows if r["config"] == c]) for c in levels}
    doc = {"bar_eta_pf": bar, "level_eta_pf": levels, "runs": rows, "configs": by_config}
    (root / "sweep.json").write_text(json.dumps(doc, indent=1, default=str))
    (root / "sweep.md").write_text(markdown(doc))
    plot_curves(rows, root / "curves.png")
    return doc


def _n(v: float, fmt: str = ".0f") -> str:
    return "never" if math.isinf(v) else ("-" if math.isnan(v) else format(v, fmt))


def markdown(doc: dict[str, Any]) -> str:
    """The sweep's tables: one row per run, one per config."""
    bar = doc["bar_eta_pf"]
    lines = [
        f"# Sweep: time to eta_PF >= {bar:g} % and to LEVEL, final and best eta_PF",
        "",
        "| config | seed | status | steps | final % | best % | steps (s) to bar | "
        "steps (s) to LEVEL |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in doc["runs"]:
        status = "ok" if not r["died"] else f"died ({r['returncode']})"
        lines.append(
            f"| {Path(r['config']).stem} | {r['seed']} | {status} | {r['steps']:.0f} | "
            f"{_n(r['final_eta_pf'], '.2f')} | {_n(r['best_eta_pf'], '.2f')} | "
            f"{_n(r['steps_to_bar'])} ({_n(r['wall_s_to_bar'])}) | "
            f"{_n(r['steps_to_level'])} ({_n(r['wall_s_to_level'])}) |"
        )
    lines += [
        "",
        "| config | LEVEL % | seeds (died) | final: IQM [95 % CI], median, worst | "
        "steps to bar: median, worst (reached) |",
        "|---|---|---|---|---|",
    ]
    for c, f in doc["configs"].items():
        fin, tb = f["final_eta_pf"], f["steps_to_bar"]
        lines.append(
            f"| {Path(c).stem} | {_n(doc['level_eta_pf'][c], '.2f')} | {f['seeds']} ({f['died']}) | "
            f"{_n(fin['iqm'], '.2f')} [{_n(fin['ci95'][0], '.2f')}, {_n(fin['ci95'][1], '.2f')}], "
            f"{_n(fin['median'], '.2f')}, {_n(fin['worst'], '.2f')} | "
            f"{_n(tb['median'])}, {_n(tb['worst'])} ({tb['reached']}/{f['seeds']}) |"
        )
    return "\n".join(lines) + "\n"


def plot_curves(rows: list[dict[str, Any]], path: Path) -> None:
    """eta_PF over steps per config: the median over seeds, the interquartile and full bands."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for config in dict.fromkeys(r["config"] for r in rows):
        curves = [dict(r["curve"]) for r in rows if r["config"] == config and r["curve"]]
        steps = sorted(set.intersection(*(set(c) for c in curves))) if curves else []
        if not steps:
            continue
        y = np.array([[c[s] for s in steps] for c in curves])
        q0, q25, q50, q75, q100 = np.percentile(y, [0, 25, 50, 75, 100], axis=0)
        line = ax.plot(steps, q50, label=f"{Path(config).stem} (median of {len(curves)})")[0]
        ax.fill_between(steps, q25, q75, color=line.get_color(), alpha=0.3)
        ax.fill_between(steps, q0, q100, color=line.get_color(), alpha=0.1)
    ax.set(xlabel="env steps", ylabel="eta_PF at 100/90 [%]", title="SAC from scratch over seeds")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
