"""``analyze BAG [BAG ...]``: a rig recording back to numbers, figures and a summary page.

For each bag (MCAP or sqlite3; written by ``doggo_policy record`` or ``ros2 bag record`` of the
topics of docs/rig.md), over the window from ``--skip-s`` after both IMUs started: bench and
trunk theta_z (min / mean / max) and eta_PF; with ``--held BAG`` (a run with the joints held
at the nominal pose, ``balance -p hold_pose:=true``) the CG row, eta_CG and CG/PF beside the
paper's numbers for the bag's condition (from its /diagnostics or ``--delta-deg-s`` /
``--epsilon-deg`` / ``--condition``); joint tracking, the control period and command latency,
safe holds, /diagnostics faults and late messages.  Writes ``analysis.json``, ``summary.md``
and PNG figures into ``--out-dir``.  Exit 2 with one line naming the bag for a bag that cannot
be analysed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from doggo_sim import cli
from doggo_sim.experiments.conditions import NAMED_CONDITIONS, Condition
from doggo_sim.rig_data import figures, health, table4, timing
from doggo_sim.rig_data.bag_reader import BagData, BagError, read_bag
from doggo_sim.rig_data.summary import summary_markdown
from doggo_sim.rig_data.tilts import BagTilts, bag_tilts

DEFAULT_SKIP_S = 2.0  #: as ``evaluate``'s extrema: the robot levels itself after the start


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="analyze", description=__doc__.split("\n\n")[0])
    ap.add_argument("bags", nargs="+", type=Path, help="bag directories (MCAP or sqlite3)")
    ap.add_argument("--held", type=Path, help="a bag of the same condition with the joints held")
    ap.add_argument("--skip-s", type=float, default=DEFAULT_SKIP_S, help="start-up to skip [s]")
    ap.add_argument("--max-gap-s", type=cli.positive_float, default=timing.DEFAULT_MAX_GAP_S,
                    help="longest tolerated silence of /imu/data or /bench/imu [s]")  # fmt: skip
    cli.add_condition(ap, named=tuple(NAMED_CONDITIONS))
    ap.set_defaults(delta_deg_s=None, epsilon_deg=None)
    cli.add_output_dir(ap, "--out-dir", Path("rig_analysis"), "where the report goes")
    ap.add_argument("--no-figures", action="store_true", help="numbers only")
    return ap


def flag_condition(args: argparse.Namespace) -> Condition | None:
    """The condition the flags name, or None (then each bag's own)."""
    if args.condition:
        return NAMED_CONDITIONS[args.condition]
    if (args.delta_deg_s is None) != (args.epsilon_deg is None):
        raise ValueError("give both --delta-deg-s and --epsilon-deg, or neither")
    if args.delta_deg_s is None:
        return None
    return Condition(args.delta_deg_s, args.epsilon_deg)


def load(path: Path, skip_s: float, max_gap_s: float) -> tuple[BagData, BagTilts]:
    """Read a bag, its tilts, and check its IMUs for gaps (BagError)."""
    bag = read_bag(path)
    tilts = bag_tilts(bag, skip_s)
    timing.check_gaps(bag, tilts.window, max_gap_s)
    return bag, tilts


def bag_report(bag: BagData, tilts: BagTilts, row: dict[str, Any]) -> dict[str, Any]:
    """Every number of one bag."""
    w = tilts.window
    return {
        "bag": str(bag.path),
        "topics": bag.counts,
        "settings": health.bag_settings(bag),
        "tilts": tilts.as_json(),
        "table4": row,
        "tracking": health.tracking(bag, w),
        "timing": timing.timing_report(bag, w),
        "hold_commands": health.hold_commands(bag, w),
        "diagnostics": health.diagnostics_report(bag),
        "figures": [],
    }


def write_figures(bag: BagData, tilts: BagTilts, out_dir: Path, stem: str) -> list[str]:
    """The bag's PNGs in ``out_dir``; their names."""
    made = [
        figures.tilt_figure(tilts, out_dir / f"{stem}_tilt.png", f"{stem}: theta_z"),
        figures.tracking_figure(bag, out_dir / f"{stem}_tracking.png", stem),
        figures.latency_figure(bag, tilts.window, out_dir / f"{stem}_latency.png", stem),
    ]
    return [p.name for p in made if p is not None]


def analyze(args: argparse.Namespace) -> dict[str, Any]:
    """The analysis document of the flags (BagError / ValueError on bad input)."""
    flags = flag_condition(args)
    loaded = [load(p, args.skip_s, args.max_gap_s) for p in args.bags]
    held = load(args.held, args.skip_s, args.max_gap_s) if args.held else None
    held_cond = table4.condition_of(health.bag_settings(held[0]), flags) if held else None
    doc: dict[str, Any] = {"skip_s": args.skip_s, "bags": [], "held": None}
    if held is not None:
        doc["held"] = {"bag": str(args.held), "tilts": held[1].as_json()}
    args.out_dir.mkdir(parents=True, exist_ok=True)
    for i, (bag, tilts) in enumerate(loaded):
        cond = table4.condition_of(health.bag_settings(bag), flags)
        if held is not None:
            table4.check_held(str(bag.path), str(args.held), tilts, held[1], (cond, held_cond))
        row = table4.table4_row(tilts, held[1] if held else None, cond or held_cond)
        rep = bag_report(bag, tilts, row)
        if not args.no_figures:
            rep["figures"] = write_figures(bag, tilts, args.out_dir, f"bag{i}_{bag.path.name}")
        doc["bags"].append(rep)
    return doc


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f} %"


def main(argv: list[str] | None = None) -> int:
    """Console entry point ``analyze``."""
    args = _parser().parse_args(argv)
    try:
        doc = analyze(args)
    except (BagError, ValueError) as exc:
        print(f"analyze: error: {exc}", file=sys.stderr)
        return 2
    (args.out_dir / "analysis.json").write_text(json.dumps(doc, indent=1))
    (args.out_dir / "summary.md").write_text(summary_markdown(doc))
    for b in doc["bags"]:
        t, ours = b["tilts"], b["table4"]["ours"]
        line = (
            f"{b['bag']}: bench {t['bench']['mean_deg']:.2f} deg, robot "
            f"{t['robot']['mean_deg']:.2f} deg, eta_PF {_pct(t['eta_pf_percent'])}"
        )
        print(line + (f", eta_CG {_pct(ours.get('eta_cg_percent'))}" if doc["held"] else ""))
    print(f"wrote {args.out_dir / 'analysis.json'}, {args.out_dir / 'summary.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
