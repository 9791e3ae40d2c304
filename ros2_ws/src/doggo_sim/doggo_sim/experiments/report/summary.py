"""``summary.md``: the settings, the verdict, the group means, every table and the figures."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from doggo_sim.experiments.paper_data import paper_eta_pf_range
from doggo_sim.experiments.report.table_io import fmt


def _paper_ranges() -> str:
    ranges = {g: paper_eta_pf_range(g) for g in ("EG", "REF19")}
    eg, ref19 = (f"{lo:.2f}-{hi:.2f}" for lo, hi in ranges.values())
    return f"Paper (simulation): EG η_PF {eg} %, REF19 {ref19} %."


def write_summary(out: Path, doc: dict[str, Any], md_parts: list[str]) -> None:
    """Write ``out/summary.md`` from the report.json document and the tables' markdown."""
    s = doc["settings"]
    lines = [
        "# Balance report: PF, CG, EG, REF19, LEVEL",
        "",
        f"{s['runs']} simulated runs, {s['seconds']:g} s each (ramp runs: until the ramp ends + 10 s),"
        f" seed {s['seed']}{', QUICK subset' if s['quick'] else ''}; EG policy `{s['policy']}`;"
        f" REF19 model `{s['ref19_model']}`; {s['wall_s']:.0f} s wall"
        + (f" on Ray `{s['ray_address']}`" if s["ray_address"] else "")
        + (f"; plant: the overlay `{s['sim_params']}`" if s.get("sim_params") else "")
        + (
            f"; EG and LEVEL of Tables 1-4 on {s['compare_engine']} as well (sim-to-sim table)"
            if s.get("compare_engine")
            else ""
        )
        + ".",
        "",
        "## Verdict",
        "",
        *[f"* {v}" for v in doc["verdicts"]],
        "",
        "## Group means over the sine conditions",
        "",
        "| group | mean tilt (°) | mean η_PF (%) | mean η_CG (%) | η_PF range (%) | falls |",
        "|---|---|---|---|---|---|",
    ]
    for g, m in doc["group_means"].items():
        lines.append(
            f"| {g} | {fmt(m['mean_tilt_deg'])} | {fmt(m['mean_eta_pf'], 1)} | "
            f"{fmt(m['mean_eta_cg'], 1)} | {fmt(m['min_eta_pf'], 1)} to {fmt(m['max_eta_pf'], 1)} | {m['falls']} |"
        )
    lines += ["", _paper_ranges(), ""]
    lines += ["## Tables", ""]
    for p in md_parts:
        lines += [p, ""]
    lines += ["## Figures", ""]
    for f in sorted(out.glob("*.png")):
        lines.append(f"![{f.stem}]({f.name})")
    (out / "summary.md").write_text("\n".join(lines) + "\n")
