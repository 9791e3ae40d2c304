"""``summary.md`` of an ``analyze`` run: one page from its JSON."""

from __future__ import annotations

from typing import Any


def _f(v: Any, fmt: str = ".2f") -> str:
    return "-" if v is None else format(v, fmt)


def _tilt_cells(row: dict[str, Any] | None) -> str:
    if not row:
        return "- | - | -"
    return " | ".join(_f(row.get(k)) for k in ("min_deg", "mean_deg", "max_deg"))


def _table4(t4: dict[str, Any]) -> list[str]:
    ours, paper = t4["ours"], t4.get("paper") or {}
    lines = [
        "| group | min [deg] | mean [deg] | max [deg] | paper min | paper mean | paper max |",
        "|---|---|---|---|---|---|---|",
    ]
    for g in ("PF", "CG", "EG"):
        lines.append(f"| {g} | {_tilt_cells(ours.get(g))} | {_tilt_cells(paper.get(g))} |")
    lines.append("")
    for key, label in (("eta_pf_percent", "eta_PF [%]"), ("eta_cg_percent", "eta_CG [%]"),
                       ("cg_over_pf", "CG/PF")):  # fmt: skip
        lines.append(f"* {label}: {_f(ours.get(key))} (paper: {_f(paper.get(key))})")
    return lines


def _bag_section(b: dict[str, Any]) -> list[str]:
    c, tr, d = b["timing"]["control"], b.get("tracking"), b["diagnostics"]
    lines = [f"## {b['bag']}", ""]
    lines += _table4(b["table4"])
    lat = c["latency_s"]
    per = c["period_s"]
    lines += [
        "",
        f"* control period: median {_f(per['median'] and per['median'] * 1e3)} ms, "
        f"max {_f(per['max'] and per['max'] * 1e3)} ms",
        f"* command latency: median {_f(lat['median'] and lat['median'] * 1e3)} ms, "
        f"p99 {_f(lat['p99'] and lat['p99'] * 1e3)} ms",
        f"* joint tracking RMS: {_f(tr and tr['rms_all_rad'], '.4f')} rad",
        f"* safe-hold entries: {_f(d['safe_hold_entries'], 'd')} (diagnostics), "
        f"{b['hold_commands']['entries']} (commands at the nominal pose)",
        f"* faults on /diagnostics: {len(d['faults'])}",
    ]
    for f in d["faults"][:5]:
        lines.append(f"  * {f['name']}: {f['message']} ({f['count']}x from {f['first_s']:.1f} s)")
    late = {k: v["late"] for k, v in b["timing"]["topics"].items() if v["late"]}
    lines.append(f"* late messages: {late or 'none'}")
    lines += ["", *(f"![{p}]({p})" for p in b["figures"]), ""]
    return lines


def summary_markdown(doc: dict[str, Any]) -> str:
    """The summary page of an ``analyze`` JSON document."""
    lines = ["# Rig recording analysis", ""]
    if doc.get("held"):
        lines += [f"Held (CG) bag: {doc['held']['bag']}", ""]
    for b in doc["bags"]:
        lines += _bag_section(b)
    return "\n".join(lines) + "\n"
