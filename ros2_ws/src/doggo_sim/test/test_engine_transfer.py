"""The bundled policy, trained on PyBullet, on MuJoCo: no fall, eta_PF within 5 pp.

The full table (18 paper conditions, real10 / real20, delays 0 and 2, EG and LEVEL) and the
command that made it: docs/sim_to_sim.md.
"""

from __future__ import annotations

import pytest

from doggo_sim.experiments.conditions import parse_conditions
from doggo_sim.experiments.evaluate import evaluate


@pytest.mark.parametrize("latency_steps", [0, 2])
def test_bundled_policy_transfers_to_mujoco(latency_steps):
    eta = {}
    for engine in ("pybullet", "mujoco"):
        rows = evaluate(
            parse_conditions("100:90,real10"),
            ["EG"],
            seconds=10.0,
            workers=1,
            progress=False,
            latency_steps=latency_steps,
            engine=engine,
        )
        assert not any(r.fell for r in rows), (engine, rows)
        eta[engine] = [r.eta_pf for r in rows]
    for pb, mj in zip(eta["pybullet"], eta["mujoco"], strict=True):
        assert pb > 50.0, "the policy levels the trunk on its own plant"
        assert abs(mj - pb) < 5.0, eta
