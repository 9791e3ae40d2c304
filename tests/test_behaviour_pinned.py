"""The evaluation of a fixed seed is pinned: refactoring must not change what the project computes.

``tests/data/evaluate_pinned.json`` was written by ``evaluate`` before the doggo_sim layout change
(commit faebc3a): PF, CG, the bundled policy (EG) and LEVEL at 100 deg/s / 90 deg and at real10,
10 s each, seed 3.  The same command today must give the same JSON, number for number, and the
same ``"sim"`` description.  A change that is meant to change behaviour (a retrained bundled
policy, a new physics parameter) rewrites the file with the command in it, and says so in its
commit.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

PINNED = Path(__file__).resolve().parent / "data" / "evaluate_pinned.json"


def _key(row: dict) -> tuple:
    return (row["delta_deg_s"], row["epsilon_deg"], row["group"])


def _set(row: dict) -> dict:
    return {k: v for k, v in row.items() if v is not None}


def test_evaluate_of_a_fixed_seed_is_unchanged(tmp_path: Path) -> None:
    pinned = json.loads(PINNED.read_text())
    out = tmp_path / "now.json"
    cmd = [sys.executable, "-m", "doggo_sim.experiments.evaluate", "--conditions", "100:90,real10"]
    cmd += ["--groups", "PF,CG,EG,LEVEL", "--duration-s", "10", "--seed", "3", "--no-progress"]
    cmd += ["--json", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    now = json.loads(out.read_text())
    assert now["sim"] == pinned["sim"]
    rows = {_key(r): _set(r) for r in now["results"]}
    assert sorted(rows) == sorted(_key(r) for r in pinned["results"])
    for row in pinned["results"]:
        assert rows[_key(row)] == _set(row), _key(row)
