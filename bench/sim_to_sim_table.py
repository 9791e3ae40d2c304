"""The sim-to-sim table of docs/sim_to_sim.md from ``evaluate --json`` files of both engines.

    for eng in mujoco pybullet; do for lat in 0 2; do for cs in paper real; do
      scripts/ros2run doggo_sim evaluate --conditions $cs --groups EG,LEVEL --duration-s 30 \\
        --seed 0 --latency-steps $lat --engine $eng --json DIR/${eng}_${cs}_lat${lat}.json
    done; done; done
    . scripts/env.sh && python bench/sim_to_sim_table.py DIR

Prints markdown: per delay, each condition's eta_PF [%] of EG and LEVEL on each engine, the
MuJoCo - PyBullet gaps, falls; then the worst gaps and EG's wins over LEVEL per engine.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def load(folder: Path, engine: str, latency: int) -> dict[tuple[str, str], dict]:
    """(condition label, group) -> result row of one engine at one delay."""
    rows = {}
    for part in ("paper", "real"):
        doc = json.loads((folder / f"{engine}_{part}_lat{latency}.json").read_text())
        for r in doc["results"]:
            label = r.get("condition") or f"{r['delta_deg_s']:g}/{r['epsilon_deg']:g}"
            rows[(label, r["group"])] = r
    return rows


def _eta(r: dict) -> str:
    return f"{r['eta_pf']:.1f}" + (" (fell)" if r["fell"] else "")


def table(folder: Path, latency: int) -> list[str]:
    """The markdown lines of one delay."""
    pb, mj = load(folder, "pybullet", latency), load(folder, "mujoco", latency)
    labels = list(dict.fromkeys(k[0] for k in pb))
    out = [
        f"### Delay {latency} control periods",
        "",
        "| condition | EG PyBullet | EG MuJoCo | gap (pp) | LEVEL PyBullet | LEVEL MuJoCo | gap (pp) |",
        "|---|---|---|---|---|---|---|",
    ]
    gaps = {"EG": [], "LEVEL": []}
    wins = {"pybullet": 0, "mujoco": 0}
    for c in labels:
        cells = []
        for g in ("EG", "LEVEL"):
            a, b = pb[(c, g)], mj[(c, g)]
            gaps[g].append(b["eta_pf"] - a["eta_pf"])
            cells += [_eta(a), _eta(b), f"{gaps[g][-1]:+.1f}"]
        for name, rows in (("pybullet", pb), ("mujoco", mj)):
            wins[name] += rows[(c, "EG")]["eta_pf"] > rows[(c, "LEVEL")]["eta_pf"]
        out.append(f"| {c} | " + " | ".join(cells) + " |")
    falls = sum(r["fell"] for rows in (pb, mj) for r in rows.values())
    out += [
        "",
        f"Worst |gap|: EG {max(map(abs, gaps['EG'])):.1f} pp, LEVEL "
        f"{max(map(abs, gaps['LEVEL'])):.1f} pp; mean gap EG "
        f"{sum(gaps['EG']) / len(labels):+.1f} pp; falls {falls}; EG beats LEVEL at "
        f"{wins['pybullet']}/{len(labels)} conditions on PyBullet, {wins['mujoco']}/{len(labels)} "
        "on MuJoCo.",
        "",
    ]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--latencies", default="0,2")
    args = ap.parse_args()
    for lat in (int(x) for x in args.latencies.split(",")):
        print("\n".join(table(args.folder, lat)))


if __name__ == "__main__":
    main()
