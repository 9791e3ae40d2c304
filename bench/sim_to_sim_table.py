"""The sim-to-sim table of docs/sim_to_sim.md from ``evaluate --json`` files of both engines.

    for eng in mujoco pybullet; do for lat in 0 2; do for cs in paper real; do
      scripts/ros2run doggo_sim evaluate --conditions $cs --groups EG,LEVEL --duration-s 30 \\
        --seed 0 --latency-steps $lat --engine $eng --json DIR/${eng}_${cs}_lat${lat}.json
    done; done; done
    . scripts/env.sh && python bench/sim_to_sim_table.py DIR

Prints markdown: per delay, each condition's eta_PF [%] of EG and LEVEL on each engine, the
MuJoCo - PyBullet gaps, falls; then the worst gaps and EG's wins over LEVEL per engine.  The
table is :mod:`doggo_sim.experiments.report.sim_to_sim`'s, the one ``report --compare-engine``
writes.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from doggo_sim.experiments.report.sim_to_sim import Keyed, compare, keyed, markdown

ENGINES = ("pybullet", "mujoco")


def load(folder: Path, engine: str, latency: int) -> Keyed:
    """(condition label, group) -> result row of one engine at one delay."""
    rows = []
    for part in ("paper", "real"):
        doc = json.loads((folder / f"{engine}_{part}_lat{latency}.json").read_text())
        rows += doc["results"]
    return keyed(rows)


def table(folder: Path, latency: int) -> list[str]:
    """The markdown lines of one delay."""
    pb, mj = (load(folder, e, latency) for e in ENGINES)
    rows, summary = compare(pb, mj, ENGINES)
    return [f"### Delay {latency} control periods", "", *markdown(rows, summary), ""]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--latencies", default="0,2")
    args = ap.parse_args()
    for lat in (int(x) for x in args.latencies.split(",")):
        print("\n".join(table(args.folder, lat)))


if __name__ == "__main__":
    main()
