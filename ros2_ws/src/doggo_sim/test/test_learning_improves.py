"""SAC learns: a short from-scratch run raises eta_PF by a stated margin (a broken learner that
only runs without crashing fails here).

``scratch.yaml`` (the paper's setting: no demonstrations, the automatic curriculum, the 5 %
noise) for 15,000 env steps, evaluated (one 10 s episode at 100/90) at the start and the end.
Measured on the 2-core development machine (about 185 s of one core per run):

=================================  ==========  ===========  ======
run                                step 0      step 15,000  rise
=================================  ==========  ===========  ======
seed 1                             -9.05 %     +16.19 %     25.2 pp
seed 2                             -9.19 %     +18.43 %     27.6 pp
seed 1, learning rate 1e-9         -9.053 %    -9.051 %     0.002 pp
=================================  ==========  ===========  ======

The bar, a 12 pp rise, is under half the smaller rise seen, so another processor's trajectory
(the same config and seed take other float paths there) has room; a learner whose updates do
nothing (the last row: every optimiser at a learning rate of 1e-9) stays where it started.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import yaml

from doggo_sim.learning.train import main
from doggo_sim.learning.train_config import CONFIG_DIR

STEPS = 15_000
MIN_RISE_PP = 12.0


def _eta_by_step(run: Path) -> dict[int, float]:
    with (run / "eval.csv").open(newline="") as f:
        return {int(r["steps"]): float(r["eta_pf"]) for r in csv.DictReader(f)}


@pytest.mark.slow
def test_sac_from_scratch_raises_eta_pf(tmp_path: Path) -> None:
    cfg = {
        "extends": str(CONFIG_DIR / "scratch.yaml"),
        "seed": 1,
        "total_steps": STEPS,
        "eval": {"every_steps": STEPS},
    }
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(cfg))
    run = tmp_path / "run"
    assert main(["--config", str(path), "--run-dir", str(run), "--no-progress"]) == 0
    eta = _eta_by_step(run)
    assert sorted(eta)[:1] == [0] and max(eta) == STEPS, eta
    rise = eta[STEPS] - eta[0]
    assert rise >= MIN_RISE_PP, f"eta_PF {eta[0]:.2f} % -> {eta[STEPS]:.2f} %: rose {rise:.2f} pp"
