"""How far the pinned evaluation moves on the other float paths this machine offers.

Runs the command of ``tests/data/evaluate_pinned.json`` once per variant (environment
variables that select other kernels in torch / MKL / oneDNN / OpenBLAS, or another thread
count) and prints, per variant, the largest deviation from the pinned file of each figure the
pinned test compares, beside the test's tolerance.  Prints figures; asserts nothing.  Run it
before a change of lock file, machine or bundled file to see what CI will see:

    . scripts/env.sh && python bench/float_paths.py [--variants default,MKL_CBWR=COMPATIBLE]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PINNED = ROOT / "tests" / "data" / "evaluate_pinned.json"
COMMAND = ["--conditions", "100:90,real10", "--groups", "PF,CG,EG,LEVEL", "--duration-s", "10"]
COMMAND += ["--seed", "3", "--no-progress"]
#: What each variant changes (the ones tried; see docs/testing.md for their effect).
VARIANTS = {
    "default": {},
    "MKL_CBWR=COMPATIBLE": {"MKL_CBWR": "COMPATIBLE"},
    "MKL_ENABLE_INSTRUCTIONS=SSE4_2": {"MKL_ENABLE_INSTRUCTIONS": "SSE4_2"},
    "ATEN_CPU_CAPABILITY=default": {"ATEN_CPU_CAPABILITY": "default"},
    "ONEDNN_MAX_CPU_ISA=SSE41": {"ONEDNN_MAX_CPU_ISA": "SSE41"},
    "OPENBLAS_CORETYPE=Haswell": {"OPENBLAS_CORETYPE": "Haswell"},
    "OMP_NUM_THREADS=2": {"OMP_NUM_THREADS": "2"},
}
FIGURES = ("mean_tilt_deg", "mean_bench_tilt_deg", "eta_pf", "eta_cg", "stance_moved_m")
FIGURES += ("min_tilt_deg",)


def run(env: dict[str, str], out: Path) -> dict:
    cmd = [sys.executable, "-m", "doggo_sim.experiments.evaluate", *COMMAND, "--json", str(out)]
    subprocess.run(cmd, check=True, capture_output=True, env={**os.environ, **env})
    return json.loads(out.read_text())


def deviations(now: dict, pinned: dict) -> dict[str, float]:
    """Largest |now - pinned| of each figure over the closed-loop rows (PF: bench only)."""
    rows = {(r["delta_deg_s"], r["epsilon_deg"], r["group"]): r for r in now["results"]}
    worst = dict.fromkeys(FIGURES, 0.0)
    for then in pinned["results"]:
        row = rows[(then["delta_deg_s"], then["epsilon_deg"], then["group"])]
        for name in FIGURES:
            if then.get(name) is not None and row.get(name) is not None:
                worst[name] = max(worst[name], abs(row[name] - then[name]))
    return worst


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated names")
    args = parser.parse_args()
    pinned = json.loads(PINNED.read_text())
    names = [n.strip() for n in args.variants.split(",") if n.strip()]
    unknown = sorted(set(names) - set(VARIANTS))
    if unknown:
        parser.error(f"unknown variant(s) {unknown}; expected some of {sorted(VARIANTS)}")
    print("variant".ljust(32) + "".join(f"{f:>22}" for f in FIGURES))
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            worst = deviations(run(VARIANTS[name], Path(tmp) / "now.json"), pinned)
            print(name.ljust(32) + "".join(f"{worst[f]:>22.3g}" for f in FIGURES), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
