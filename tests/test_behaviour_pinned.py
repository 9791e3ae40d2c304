"""The evaluation of a fixed seed is pinned: refactoring must not change what the project computes.

``tests/data/evaluate_pinned.json`` holds ``evaluate``'s JSON for PF, CG, the bundled policy
(EG) and LEVEL at 100 deg/s / 90 deg and at real10, 10 s each, seed 3 (the command is in the
file).  The same command today must give the same ``"sim"`` description, the same rows and
flags, and the same figures within the tolerances below.  A change that is meant to change
behaviour (a retrained bundled policy, a new physics parameter) rewrites the file with the
command in it, and says so in its commit.

Why tolerances and not ``==``: the same code, seed and lock file take other float paths on
another processor (torch's MKL kernels for the policy's matrix products differ between AVX2
and AVX-512 machines, and ``MKL_CBWR`` forces a third path on one machine).  The closed loop
amplifies the last bit: the policy's mean tilt moves by up to 6.5e-4 deg and eta_PF by up to
0.015 pp between those paths, the smallest tilt of the run by 2x.  Measured on 2-core AMD EPYC
machines (docs/testing.md, "Float paths"):

========================  ===========================  ==========================
figure                    float paths (3 seen)         a real change
========================  ===========================  ==========================
EG mean tilt              <= 6.5e-4 deg                head weights x1.03: 0.026 deg
EG eta_PF / eta_CG        <= 0.015 pp                  x1.03: 0.58 pp
bench tilt under a robot  <= 3.6e-8 deg (rel 8e-9)     x1.01: rel 3e-8
LEVEL / CG                unchanged                    LEVEL kp 4 -> 3.6: 0.012 deg, 0.23 pp
========================  ===========================  ==========================

Seed to seed (seeds 0-5, 10 s) EG's eta_PF spans 0.22 pp at 100/90 and 0.33 pp at real10, so
the tolerances pin this seed's trajectory (about 7x the float paths' spread, a quarter to a half
of the seeds' spread).  Extremes of a chaotic trajectory (a closed-loop row's min / max tilt) are
not compared; the bench's own motion (PF rows) is prescribed kinematics and compared to 1e-9.
``test_the_check_sees_a_real_change`` shows that a 10 % gain change or a 3 % different policy
fails the check; ``test_pinned_figures_hold_on_another_float_path`` runs the check on the
other path this machine offers.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

PINNED = Path(__file__).resolve().parent / "data" / "evaluate_pinned.json"
COMMAND = ["--conditions", "100:90,real10", "--groups", "PF,CG,EG,LEVEL", "--duration-s", "10"]
COMMAND += ["--seed", "3", "--no-progress"]

#: Figures compared exactly: flags and values exact by construction.
EXACT = ("seed", "seconds", "fell", "condition", "amplitude_m")
#: PF rows: the platform's prescribed motion (bench_driver.profiles), float paths only in libm.
PF_REL = 1e-9
#: The bench's tilt under a robot: the robot's contact forces move the driven platform by
#: rel 1e-8 between float paths and 3e-8 for a 1 % different policy; 1e-6 bounds the first.
BENCH_REL = 1e-6
#: Closed-loop figures (absolute), sized above: ~7x the float paths' spread.
CLOSED_LOOP_ABS = {
    "mean_tilt_deg": 0.005,
    "eta_pf": 0.1,
    "eta_cg": 0.1,
    "stance_moved_m": 0.001,  # float paths move it by 0.17 mm, LEVEL kp -10 % by 4.8 mm
    "fell_at_s": 0.05,
    "bench_tilt_at_fall_deg": 0.05,
}
#: Extremes of a chaotic trajectory: not compared in closed-loop rows.
UNCOMPARED = ("min_tilt_deg", "max_tilt_deg", "series")


def _key(row: dict[str, Any]) -> tuple:
    return (row["delta_deg_s"], row["epsilon_deg"], row["group"])


def _close(now: float, then: float, abs_tol: float = 0.0, rel_tol: float = 0.0) -> bool:
    return math.isclose(now, then, abs_tol=abs_tol, rel_tol=rel_tol)


def _field_violation(group: str, name: str, now: Any, then: Any) -> str | None:
    """Why one field of a row is off, or None."""
    if name in ("delta_deg_s", "epsilon_deg", "group") or (name in UNCOMPARED and group != "PF"):
        return None
    if (now is None) != (then is None):
        return f"{name}: {now!r} where the pinned row has {then!r}"
    if now is None or name in EXACT or not isinstance(then, float):
        return None if now == then else f"{name}: {now!r} != {then!r}"
    if group == "PF":
        ok = _close(now, then, rel_tol=PF_REL)
    elif name == "mean_bench_tilt_deg":
        ok = _close(now, then, rel_tol=BENCH_REL)
    elif name in CLOSED_LOOP_ABS:
        ok = _close(now, then, abs_tol=CLOSED_LOOP_ABS[name])
    else:
        return f"{name}: no tolerance is stated for this figure"
    return None if ok else f"{name}: {now!r} vs pinned {then!r} ({now - then:+.3g})"


def violations(now: dict[str, Any], pinned: dict[str, Any]) -> list[str]:
    """Every difference between two ``evaluate`` results beyond the stated tolerances."""
    found = []
    rows = {_key(r): r for r in now["results"]}
    if sorted(rows) != sorted(_key(r) for r in pinned["results"]):
        return [f"rows {sorted(rows)} != pinned {sorted(_key(r) for r in pinned['results'])}"]
    for then in pinned["results"]:
        row = rows[_key(then)]
        for name in sorted(set(row) | set(then)):
            why = _field_violation(then["group"], name, row.get(name), then.get(name))
            if why:
                found.append(f"{_key(then)} {why}")
    return found


def run_pinned_command(tmp_path: Path, extra: list[str] | None = None, **env: str) -> dict:
    """``evaluate`` with the pinned command (plus ``extra`` flags, env overrides) -> its JSON."""
    out = tmp_path / "now.json"
    cmd = [sys.executable, "-m", "doggo_sim.experiments.evaluate", *COMMAND, *(extra or [])]
    done = subprocess.run(
        [*cmd, "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, **env},
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(out.read_text())


def test_evaluate_of_a_fixed_seed_is_unchanged(tmp_path: Path) -> None:
    pinned = json.loads(PINNED.read_text())
    now = run_pinned_command(tmp_path)
    assert now["sim"] == pinned["sim"]
    assert not violations(now, pinned), "\n".join(violations(now, pinned))


def test_pinned_figures_hold_on_another_float_path(tmp_path: Path) -> None:
    """MKL's conditional numerical reproducibility mode takes other kernels for the policy's
    matrix products (on the 2-core AMD EPYC machines: mean tilt -8e-5 / +6.5e-4 deg, eta_PF
    -0.002 / -0.014 pp against the default path): the pinned check must hold there too."""
    pinned = json.loads(PINNED.read_text())
    now = run_pinned_command(tmp_path, MKL_CBWR="COMPATIBLE")
    assert not violations(now, pinned), "\n".join(violations(now, pinned))


def _perturbed_policy(path: Path, scale: float) -> Path:
    """The bundled file with its mean head's weights scaled: a slightly different policy."""
    import torch

    from doggo_policy.policy_file import METADATA_NAME, bundled_policy_path, load_policy

    loaded = load_policy(bundled_policy_path())
    with torch.no_grad():
        list(loaded.module.parameters())[-2].mul_(scale)
    meta = json.dumps(loaded.metadata)
    torch.jit.save(loaded.module, str(path), _extra_files={METADATA_NAME: meta})
    return path


@pytest.mark.parametrize(
    ("name", "change", "expect"),
    [
        ("LEVEL kp 4 -> 3.6", "level", "LEVEL"),
        ("EG head x1.03", "policy", "EG"),
    ],
)
def test_the_check_sees_a_real_change(tmp_path: Path, name: str, change: str, expect: str) -> None:
    """The tolerances are tight enough to fail on a behaviour change, not only on a crash."""
    from doggo_sim.experiments.conditions import parse_conditions
    from doggo_sim.experiments.evaluate import evaluate, results_json

    pinned = json.loads(PINNED.read_text())
    group = "LEVEL" if change == "level" else "EG"
    kwargs: dict[str, Any] = {"level_kp": 3.6} if change == "level" else {}
    if change == "policy":
        kwargs["policy"] = str(_perturbed_policy(tmp_path / "other.pt", 1.03))
    conditions = parse_conditions("100:90,real10")
    rows = evaluate(conditions, ["CG", group], seconds=10.0, seed=3, progress=False, **kwargs)
    now = results_json(rows)
    now["results"] += [r for r in pinned["results"] if r["group"] not in ("CG", group)]
    found = violations(now, pinned)
    assert found and all(f"'{expect}')" in v for v in found), (name, found)
    assert not any("where the pinned row has" in v for v in found), found
