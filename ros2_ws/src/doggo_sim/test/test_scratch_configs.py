"""The from-scratch training configs: the paper's method (no demonstrations, no cloning), the
automatic curriculum, and a short run of each through the ``train`` entry point."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import yaml

from doggo_sim.learning.train import main
from doggo_sim.learning.train_config import DEFAULT_CONFIG_PATH, load_config

CONFIG_DIR = DEFAULT_CONFIG_PATH.parent
SCRATCH = ("scratch.yaml", "scratch_rig.yaml")


@pytest.mark.parametrize("name", SCRATCH)
def test_scratch_config_is_the_papers_method(name: str) -> None:
    cfg = load_config(CONFIG_DIR / name)
    assert cfg.demonstrations.controller is None  # no teacher, no cloned actor
    assert cfg.demonstrations.bc_weight == 0.0
    assert cfg.sac.actor_lr_scale == 1.0  # plain SAC: the actor learns at the critic's rate
    assert tuple(cfg.sac.net_arch) == (256, 256)
    assert cfg.env.obs_noise == cfg.env.action_noise == 0.05  # the paper's 5 %
    # Automatic: promotes on success, demotes on a fall, from the bottom.
    assert cfg.env.curriculum and cfg.curriculum.start_level == 0.0
    assert cfg.curriculum.promote_eta > 0.0 and cfg.curriculum.step_down > 0.0


def test_scratch_rig_adds_the_rigs_randomisation_only() -> None:
    plain = load_config(CONFIG_DIR / "scratch.yaml")
    rig = load_config(CONFIG_DIR / "scratch_rig.yaml")
    assert not plain.randomization.enabled and rig.randomization.enabled
    assert tuple(rig.randomization.latency_steps) == (0, 3)
    assert rig.sac.privileged_critic and not plain.sac.privileged_critic
    a, b = plain.as_dict(), rig.as_dict()
    for d in (a, b):
        d.pop("randomization")
        d["sac"].pop("privileged_critic")
    assert a == b


@pytest.mark.parametrize("name", SCRATCH)
def test_scratch_config_trains_from_nothing(tmp_path: Path, name: str) -> None:
    """A few hundred steps of each through ``train``: an evaluation every 200 steps, each with
    the curriculum's level."""
    text = yaml.safe_load((CONFIG_DIR / name).read_text())
    text.update(total_steps=400)
    text["sac"].update(learning_starts=100, buffer_size=2000)
    text["eval"].update(every_steps=200, seconds=2.0)
    text["env"].update(episode_seconds=2.0)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(text))
    run = tmp_path / "run"
    assert main(["--config", str(path), "--run-dir", str(run), "--no-progress"]) == 0
    rows = list(csv.DictReader((run / "eval.csv").open()))
    assert [int(r["steps"]) for r in rows][:3] == [0, 200, 400]
    assert all(0.0 <= float(r["curriculum_level"]) <= 1.0 for r in rows)
